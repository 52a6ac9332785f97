//! The real-time loop's pacing: absolute deadlines on `CLOCK_MONOTONIC`
//! and a ring of timing records, for `pneuctl.rt.Loop` (which adds the
//! statistics, the plots and the scheduling options in Python).
//!
//! Why sleep, then spin: `clock_nanosleep` alone wakes late by the timer
//! slack (50 us by default for a normal thread) plus the scheduler's
//! wake-up latency (tens of us on a stock kernel, more under load);
//! spinning on the clock for the whole period would meet the deadline but
//! burn a core and starve the other threads (on a 2-core machine, the
//! plant's). So the wait sleeps with an absolute deadline (`TIMER_ABSTIME`:
//! no drift, however late a wake-up was) until `spin_us` before the
//! deadline, then spins on the clock for the rest: the wake-up latency is
//! absorbed by the spin, at the cost of `spin_us` of CPU per tick. The
//! thread's timer slack is set to 1 ns while the loop runs (restored at
//! the end). The GIL is released throughout the wait.

use nix::errno::Errno;
use nix::sys::prctl;
use nix::sys::time::TimeSpec;
use nix::time::{clock_nanosleep, ClockId, ClockNanosleepFlags};
use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::errors::{input_error, type_error};
use crate::interrupt::polled;

/// Highest rate a loop takes, Hz: 100 kHz, a 10 us period (a Python loop
/// body alone takes a few us).
pub const MAX_RATE_HZ: f64 = 1.0e5;
/// Longest spin before a deadline, us (a whole 1 Hz period).
pub const MAX_SPIN_US: f64 = 1.0e6;
/// Most timing records a ring holds (16 Mi ticks: 4.6 h at 1 kHz, 400 MB).
pub const MAX_RECORDS: usize = 1 << 24;
/// The longest one sleep lasts before the wait polls Python for signals:
/// Ctrl-C stops a loop within this (or at once, when the signal interrupts the sleep).
const POLL_NS: i64 = 5_000_000;

/// What a tick that starts after its deadline does.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Policy {
    /// Skip the deadlines already past: the next tick is the next one on the grid.
    Skip,
    /// Run the late ticks at once, back to back, until the loop is on time again.
    CatchUp,
}

/// `CLOCK_MONOTONIC` now, ns (the clock of Python's `time.monotonic`).
fn now_ns() -> i64 {
    // CLOCK_MONOTONIC exists on every Linux; the error arm is unreachable there.
    ClockId::CLOCK_MONOTONIC.now().map_or(0, |t| t.tv_sec() * 1_000_000_000 + t.tv_nsec())
}

/// Sleep until `deadline_ns` (absolute, `CLOCK_MONOTONIC`); false when a
/// signal interrupted the sleep.
fn sleep_until(deadline_ns: i64) -> bool {
    let ts = TimeSpec::new(deadline_ns.div_euclid(1_000_000_000), deadline_ns.rem_euclid(1_000_000_000));
    !matches!(clock_nanosleep(ClockId::CLOCK_MONOTONIC, ClockNanosleepFlags::TIMER_ABSTIME, &ts), Err(Errno::EINTR))
}

/// The pacing of `pneuctl.rt.Loop` (private: use the Python class).
///
/// Tick k is due at ``epoch + k / rate_hz`` on ``CLOCK_MONOTONIC``. Each
/// ``wait`` records the previous tick's body time (from its wake-up to
/// this call) and whether it overran (this call came after the next
/// deadline), sleeps and spins to the next deadline with the GIL released,
/// records the wake-up latency (wake-up minus deadline), and returns
/// ``(k, k / rate_hz)``; ``None`` once ``ticks`` ticks have run. The
/// records go into a ring of ``capacity`` entries allocated here, once.
#[pyclass(module = "pneuctl._core", name = "_Pacer")]
pub struct PyPacer {
    /// Period, ns.
    period_ns: f64,
    /// Period, s.
    period_s: f64,
    /// Spin before each deadline, ns.
    spin_ns: i64,
    /// Ticks to run, or None: until the caller stops.
    limit: Option<u64>,
    policy: Policy,
    /// Deadline of tick 0, ns on `CLOCK_MONOTONIC`.
    epoch_ns: i64,
    /// Grid index of the next tick.
    next: u64,
    /// Wake-up time of the last tick, ns.
    wake_ns: i64,
    /// Ring slot of the last tick while its body runs.
    pending: Option<usize>,
    running: bool,
    /// Timer slack to restore at the end, ns.
    slack: Option<i32>,
    ticks: u64,
    overruns: u64,
    missed: u64,
    streak: u64,
    longest: u64,
    /// The ring: grid index, wake-up latency s, body time s (NaN: not
    /// finished), overran.
    index: Vec<u64>,
    latency: Vec<f64>,
    compute: Vec<f64>,
    overran: Vec<bool>,
}

impl PyPacer {
    fn deadline(&self, k: u64) -> i64 {
        // exact to the ns for 2^53 ns (104 days) of ticks
        #[allow(clippy::cast_precision_loss, clippy::cast_possible_truncation)]
        let offset = (k as f64 * self.period_ns).round() as i64;
        self.epoch_ns + offset
    }

    /// Close the last tick's record at time `now`: its body time, and
    /// whether it overran (`now` past the next deadline).
    fn close_tick(&mut self, now: i64) -> bool {
        let Some(slot) = self.pending.take() else { return false };
        #[allow(clippy::cast_precision_loss)]
        let body = (now - self.wake_ns) as f64 * 1e-9;
        self.compute[slot] = body;
        let late = now > self.deadline(self.next);
        self.overran[slot] = late;
        if late {
            self.overruns += 1;
            self.streak += 1;
            self.longest = self.longest.max(self.streak);
        } else {
            self.streak = 0;
        }
        late
    }

    fn restore_slack(&mut self) {
        if let Some(ns) = self.slack.take() {
            let _ = prctl::set_timerslack(std::os::raw::c_ulong::try_from(ns).unwrap_or(50_000));
        }
    }
}

#[pymethods]
impl PyPacer {
    /// Highest rate a loop takes, Hz.
    #[classattr]
    const MAX_RATE_HZ: f64 = MAX_RATE_HZ;
    /// Longest spin, us.
    #[classattr]
    const MAX_SPIN_US: f64 = MAX_SPIN_US;
    /// Most records a ring holds.
    #[classattr]
    const MAX_RECORDS: usize = MAX_RECORDS;

    #[new]
    #[pyo3(signature = (rate_hz, spin_us, ticks, on_overrun, capacity))]
    fn new(rate_hz: f64, spin_us: f64, ticks: Option<u64>, on_overrun: &str, capacity: usize) -> PyResult<Self> {
        if !(rate_hz > 0.0 && rate_hz <= MAX_RATE_HZ) {
            return Err(input_error(format!("rate_hz = {rate_hz}: a loop rate must lie within (0, {MAX_RATE_HZ}] Hz")));
        }
        if !(0.0..=MAX_SPIN_US).contains(&spin_us) {
            return Err(input_error(format!("spin_us = {spin_us}: the spin must lie within [0, {MAX_SPIN_US}] us")));
        }
        if !(1..=MAX_RECORDS).contains(&capacity) {
            return Err(input_error(format!("capacity = {capacity}: the ring holds 1 to {MAX_RECORDS} records")));
        }
        let policy = match on_overrun {
            "skip" => Policy::Skip,
            "catch_up" => Policy::CatchUp,
            other => return Err(input_error(format!("on_overrun = {other:?}: one of \"skip\", \"catch_up\""))),
        };
        #[allow(clippy::cast_possible_truncation)]
        let spin_ns = (spin_us * 1e3).round() as i64;
        Ok(Self {
            period_ns: 1e9 / rate_hz,
            period_s: 1.0 / rate_hz,
            spin_ns,
            limit: ticks,
            policy,
            epoch_ns: 0,
            next: 0,
            wake_ns: 0,
            pending: None,
            running: false,
            slack: None,
            ticks: 0,
            overruns: 0,
            missed: 0,
            streak: 0,
            longest: 0,
            index: vec![0; capacity],
            latency: vec![f64::NAN; capacity],
            compute: vec![f64::NAN; capacity],
            overran: vec![false; capacity],
        })
    }

    /// Start (or restart) the run: tick 0 is due one period from now;
    /// the counters and the ring start empty.
    fn start(&mut self) {
        self.restore_slack();
        // A thread may lower its own timer slack; when it may not, the spin covers it.
        if let Ok(old) = prctl::get_timerslack() {
            if prctl::set_timerslack(1).is_ok() {
                self.slack = Some(old);
            }
        }
        #[allow(clippy::cast_possible_truncation)]
        let first = self.period_ns.round() as i64;
        self.epoch_ns = now_ns() + first;
        self.next = 0;
        self.pending = None;
        self.running = true;
        (self.ticks, self.overruns, self.missed, self.streak, self.longest) = (0, 0, 0, 0, 0);
        self.latency.fill(f64::NAN);
        self.compute.fill(f64::NAN);
        self.overran.fill(false);
    }

    /// Wait for the next tick (see the class); ``None`` once the run's
    /// ticks are done. Raises KeyboardInterrupt on Ctrl-C (the run ends).
    fn wait(&mut self, py: Python<'_>) -> PyResult<Option<(u64, f64)>> {
        if !self.running {
            return Ok(None);
        }
        let now = now_ns();
        if self.close_tick(now) && self.policy == Policy::Skip {
            // the first grid point not yet past
            #[allow(clippy::cast_precision_loss, clippy::cast_possible_truncation, clippy::cast_sign_loss)]
            let k = ((now - self.epoch_ns) as f64 / self.period_ns).ceil() as u64;
            let k = k.max(self.next);
            self.missed += k - self.next;
            self.next = k;
        }
        if self.limit.is_some_and(|n| self.next >= n) {
            self.finish();
            return Ok(None);
        }
        let deadline = self.deadline(self.next);
        let spin_from = deadline - self.spin_ns;
        // One detached section for the whole wait: sleep in slices of at
        // most POLL_NS, polling for Ctrl-C (and a sweep's stop request)
        // between them the way every long call of the binding does, then
        // spin to the deadline.
        let waited = polled(py, |poll| {
            loop {
                let t = now_ns();
                if t >= spin_from {
                    break;
                }
                let until = spin_from.min(t + POLL_NS);
                let slept = sleep_until(until);
                if (!slept || until < spin_from) && !poll() {
                    return Err(pneuctl_core::CoreError::Interrupted);
                }
            }
            let mut t = now_ns();
            while t < deadline {
                std::hint::spin_loop();
                t = now_ns();
            }
            Ok(t)
        });
        let wake = match waited {
            Ok(t) => t,
            Err(e) => {
                self.finish();
                return Err(e);
            }
        };
        #[allow(clippy::cast_possible_truncation)]
        let slot = (self.ticks % self.index.len() as u64) as usize;
        self.index[slot] = self.next;
        #[allow(clippy::cast_precision_loss)]
        let lat = (wake - deadline) as f64 * 1e-9;
        self.latency[slot] = lat;
        self.compute[slot] = f64::NAN;
        self.overran[slot] = false;
        self.pending = Some(slot);
        self.wake_ns = wake;
        self.ticks += 1;
        let k = self.next;
        self.next += 1;
        #[allow(clippy::cast_precision_loss)]
        Ok(Some((k, k as f64 * self.period_s)))
    }

    /// End the run (the last body, if still running, keeps a NaN body
    /// time) and restore the thread's timer slack.
    fn finish(&mut self) {
        self.pending = None;
        self.running = false;
        self.restore_slack();
    }

    /// The records in tick order (the ring's last ``capacity`` ticks):
    /// ``index``, ``latency`` (s), ``compute`` (s, NaN while a body runs),
    /// ``overrun`` (bool), and the run's counters.
    fn records<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let cap = self.index.len();
        #[allow(clippy::cast_possible_truncation)]
        let n = (self.ticks.min(cap as u64)) as usize;
        #[allow(clippy::cast_possible_truncation)]
        let start = if self.ticks > cap as u64 { (self.ticks % cap as u64) as usize } else { 0 };
        let order = |i: usize| (start + i) % cap;
        let d = PyDict::new(py);
        d.set_item("index", PyArray1::from_iter(py, (0..n).map(|i| self.index[order(i)])))?;
        d.set_item("latency", PyArray1::from_iter(py, (0..n).map(|i| self.latency[order(i)])))?;
        d.set_item("compute", PyArray1::from_iter(py, (0..n).map(|i| self.compute[order(i)])))?;
        d.set_item("overrun", PyArray1::from_iter(py, (0..n).map(|i| self.overran[order(i)])))?;
        d.set_item("ticks", self.ticks)?;
        d.set_item("overruns", self.overruns)?;
        d.set_item("missed", self.missed)?;
        d.set_item("longest_streak", self.longest)?;
        Ok(d)
    }

    /// Deadline of tick 0, s on ``CLOCK_MONOTONIC`` (``time.monotonic()``'s clock).
    #[getter]
    fn epoch(&self) -> f64 {
        #[allow(clippy::cast_precision_loss)]
        let e = self.epoch_ns as f64 * 1e-9;
        e
    }

    /// Ticks run so far.
    #[getter]
    fn ticks(&self) -> u64 {
        self.ticks
    }

    /// Bodies that overran their period so far.
    #[getter]
    fn overruns(&self) -> u64 {
        self.overruns
    }

    /// Whether a run is under way.
    #[getter]
    fn running(&self) -> bool {
        self.running
    }

    #[allow(clippy::unused_self)] // a method: pickle looks it up on the instance
    fn __reduce__(&self) -> PyResult<()> {
        Err(type_error(
            "a pacer cannot be pickled or copied: its deadlines are instants on this machine's monotonic clock; \
             make a new one in the other process",
        ))
    }
}

impl Drop for PyPacer {
    fn drop(&mut self) {
        self.restore_slack();
    }
}
