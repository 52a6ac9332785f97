//! `pneuctl._core.simulate` and `simulate_batch`: closed loops run in Rust
//! with the GIL released, stoppable with Ctrl-C. Their arguments are parsed
//! by [`crate::run_args`] (one table, one parser for both calls), the
//! Ctrl-C slicing is [`crate::interrupt`]'s.
//!
//! A single run polls Python for signals every few milliseconds of work
//! (reattaching briefly); a batch runs on its worker threads while the
//! calling thread waits with the GIL released and polls for signals, and on
//! Ctrl-C clears the batch's flag so that every run stops within a slice.
//! Result arrays are built only after the loop, never with an exception
//! pending.

use numpy::{PyArray1, PyArrayMethods};
use pneuctl_core::batch::{check_batch_size, simulate_batch_record};
use pneuctl_core::plant::Wall;
use pneuctl_core::sim::{simulate_polled, Record, Row, Setup, Trace, ValveController};
use pneuctl_core::{Mode, SimdPath, State};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::control::PyPosition;
use crate::convert::{arg_class, arg_int, arg_opt_class, arg_opt_dict, arg_opt_int, arg_opt_wall, arg_real, type_name};
use crate::errors::{input_error, type_error, IntoPyResult};
use crate::fidelity::PyFidelity;
use crate::interrupt::{polled, sliced};
use crate::params::PyParams;
use crate::run_args::{in_run, RunArgs, Runs, Size};
use crate::sensors::PySensors;

/// The trace's columns, passed to `$put` as `f64 columns; bool columns`.
macro_rules! trace_columns {
    ($put:ident) => {
        $put!(
            t, x, v, p_a, p_b, x_d, f, f_d, k, k_d, k_min, k_max, area_a, area_b, mdot_a, mdot_b, f_env, x_meas,
            v_meas, f_meas, f_env_peak, contact_losses; saturated, infeasible
        )
    };
}

/// The trace as a dict of numpy arrays (moved, not copied).
fn trace_dict<'py>(py: Python<'py>, tr: Trace, dt_sample: f64) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let fs = tr.final_state;
    macro_rules! put {
        ($($f:ident),*; $($b:ident),*) => {
            $( d.set_item(stringify!($f), PyArray1::from_vec(py, tr.$f))?; )*
            $( d.set_item(stringify!($b), PyArray1::from_vec(py, tr.$b))?; )*
        };
    }
    if !tr.k_true.is_empty() {
        d.set_item("t_a", PyArray1::from_vec(py, tr.t_a))?;
        d.set_item("t_b", PyArray1::from_vec(py, tr.t_b))?;
        d.set_item("z", PyArray1::from_vec(py, tr.z))?;
        d.set_item("k_true", PyArray1::from_vec(py, tr.k_true))?;
    }
    trace_columns!(put);
    d.set_item("final_state", (fs.x, fs.v, fs.p_a, fs.p_b))?;
    d.set_item("dt_sample", dt_sample)?;
    Ok(d)
}

/// Run one closed loop in Rust (GIL released, Ctrl-C stops it); see
/// ``pneuctl.simulate``.
#[pyfunction]
#[pyo3(signature = (params, controller, *, duration, k_ref = None, x_ref = None, f_ref = None, force_law = None,
                    position = None, dt_control = 1e-3, substeps = 10, state = None, f_ext = None, wall = None,
                    sensors = None, valve_time_constant = None, fidelity = None, record_every = 1))]
#[allow(clippy::too_many_arguments)]
pub fn simulate<'py>(
    py: Python<'py>,
    #[pyo3(from_py_with = arg_class::<PyParams>)] params: Bound<'_, PyParams>,
    controller: &Bound<'py, PyAny>,
    #[pyo3(from_py_with = arg_real)] duration: f64,
    k_ref: Option<&Bound<'py, PyAny>>,
    x_ref: Option<&Bound<'py, PyAny>>,
    f_ref: Option<&Bound<'py, PyAny>>,
    force_law: Option<&Bound<'py, PyAny>>,
    #[pyo3(from_py_with = arg_opt_class::<PyPosition>)] position: Option<Bound<'py, PyPosition>>,
    #[pyo3(from_py_with = arg_real)] dt_control: f64,
    #[pyo3(from_py_with = arg_int)] substeps: i64,
    state: Option<&Bound<'py, PyAny>>,
    f_ext: Option<&Bound<'py, PyAny>>,
    #[pyo3(from_py_with = arg_opt_wall)] wall: Option<Wall>,
    #[pyo3(from_py_with = arg_opt_class::<PySensors>)] sensors: Option<Bound<'py, PySensors>>,
    valve_time_constant: Option<&Bound<'py, PyAny>>,
    #[pyo3(from_py_with = arg_opt_class::<PyFidelity>)] fidelity: Option<Bound<'py, PyFidelity>>,
    #[pyo3(from_py_with = arg_int)] record_every: i64,
) -> PyResult<Bound<'py, PyDict>> {
    let params = params.get();
    let args = RunArgs {
        controller,
        duration,
        k_ref,
        x_ref,
        f_ref,
        force_law,
        position: position.as_ref(),
        dt_control,
        substeps,
        state,
        states: None,
        plant: None,
        model: None,
        k: None,
        phi: None,
        f_ext,
        wall,
        walls: None,
        sensors: sensors.as_ref().map(Bound::as_any),
        seeds: None,
        valve_time_constant,
        fidelity: fidelity.as_ref().map(Bound::as_any),
        record_every,
    };
    let runs = args.parse(py, &mut Some((1, "simulate")), true)?;
    let slipped = runs.warn_stroke(py, &params.0)?;
    let s = runs.setup(&params.0, 0)?;
    warn_duration(py, s.duration, s.dt_control)?;
    let dt_sample = s.dt_control * s.record_every.max(1) as f64;
    let tr = polled(py, |poll| simulate_polled(&s, poll))?;
    if let Some(msg) = band_slip(&tr.k_d, &tr.k_min, &tr.k_max).filter(|_| !slipped && tracks(&s)) {
        crate::errors::warn(py, &msg)?;
    }
    trace_dict(py, tr, dt_sample)
}

/// Longest plausible run, s of simulated time: the project's runs last
/// seconds; a duration past this is most likely milliseconds given as
/// seconds (6000 for 6 s is six million samples at 1 kHz).
pub const DURATION_PLAUSIBLE: f64 = 1000.0;

/// A `PneuctlWarning` for a run longer than [`DURATION_PLAUSIBLE`].
fn warn_duration(py: Python<'_>, duration: f64, dt_control: f64) -> PyResult<()> {
    use pneuctl_core::error::fmt_g;
    if duration > DURATION_PLAUSIBLE {
        let msg = format!(
            "duration = {} s is {} controller samples, more than {} s of simulated time: ms given as s?",
            fmt_g(duration),
            fmt_g((duration / dt_control).round()),
            fmt_g(DURATION_PLAUSIBLE)
        );
        return crate::errors::warn(py, &msg);
    }
    Ok(())
}

/// Whether run `s` follows a stiffness demand (an independent-valve
/// controller in mode "track"; the other modes and the 4-way valve set no
/// k_d of the user's).
fn tracks(s: &Setup) -> bool {
    matches!(&s.ctrl, ValveController::Independent(c) if c.mode() == Mode::Track)
}

/// The likely slip behind a stiffness demand outside the feasible band at
/// every recorded sample (`k_d`, `k_min`, `k_max` of one run, N/m): the
/// controller then only ever clamps it to the band, so the demand is most
/// likely in the wrong unit or beyond this actuator. None when the demand
/// was inside the band at least once, or there is no band (NaN: a 4-way
/// valve, or the min/max stiffness modes' k_d) or no sample.
fn band_slip(k_d: &[f64], k_min: &[f64], k_max: &[f64]) -> Option<String> {
    use pneuctl_core::error::fmt_g;
    let n = k_d.len().min(k_min.len()).min(k_max.len());
    if n == 0 {
        return None;
    }
    let (mut d_lo, mut d_hi, mut b_lo, mut b_hi) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for i in 0..n {
        let (d, lo, hi) = (k_d[i], k_min[i], k_max[i]);
        // NaN anywhere (no band, no demand) or the demand inside: no slip.
        if !(d.is_finite() && lo.is_finite() && hi.is_finite()) || (d >= lo && d <= hi) {
            return None;
        }
        (d_lo, d_hi, b_lo, b_hi) = (d_lo.min(d), d_hi.max(d), b_lo.min(lo), b_hi.max(hi));
    }
    let slip = if d_lo > b_hi {
        "above anything this actuator reaches on this run (the band rises with the chamber pressures)"
    } else if d_hi < b_lo {
        "below anything this actuator reaches on this run: kN/m given as N/m?"
    } else {
        "outside it whenever it was demanded"
    };
    Some(format!(
        "k_d (within [{}, {}] N/m) was outside the feasible stiffness band [k_min, k_max] (within [{}, {}] N/m) at \
         every recorded sample, so the controller only ever clamped it to the band: {slip}",
        fmt_g(d_lo),
        fmt_g(d_hi),
        fmt_g(b_lo),
        fmt_g(b_hi)
    ))
}

/// The SIMD path a batch takes: `simd` if given (a name, see
/// [`SimdPath::parse`]; a path this CPU lacks is an error), else the default
/// ([`SimdPath::from_env`]).
pub(crate) fn simd_path(simd: Option<&Bound<'_, PyAny>>) -> PyResult<SimdPath> {
    match simd {
        None => SimdPath::from_env().py(),
        Some(o) if o.is_none() => SimdPath::from_env().py(),
        Some(o) => {
            let name: String = o.extract().map_err(|_| {
                type_error(format!("argument 'simd': expected a path name (str), got {}", type_name(o)))
            })?;
            SimdPath::parse(&name).and_then(SimdPath::checked).py()
        }
    }
}

/// The SIMD paths ``simulate_batch`` can take on this CPU.
///
/// Returns:
///     dict: ``"available"``, the path names narrowest first (``"scalar"``,
///     ``"sse2"``, then ``"avx2"`` and ``"avx512"`` where the CPU has them);
///     ``"default"``, the one a batch takes unless told (the
///     ``PNEUCTL_SIMD`` environment variable, else the widest);
///     ``"runs"``, for each path, how many runs it steps side by side.
#[pyfunction]
pub fn simd_paths(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    let available: Vec<SimdPath> = SimdPath::ALL.into_iter().filter(|p| p.available()).collect();
    let d = PyDict::new(py);
    d.set_item("available", available.iter().map(|p| p.name()).collect::<Vec<_>>())?;
    d.set_item("default", SimdPath::from_env().py()?.name())?;
    let runs = PyDict::new(py);
    for p in &available {
        runs.set_item(p.name(), p.group())?;
    }
    d.set_item("runs", runs)?;
    Ok(d)
}

/// The cores this process may run on (1 if unknown): the most worker
/// threads a batch starts.
pub(crate) fn available_cores() -> usize {
    std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get)
}

/// Run N independent closed loops in parallel (rayon, GIL released,
/// Ctrl-C stops them all); see ``pneuctl.simulate_batch``.
#[pyfunction]
#[pyo3(signature = (params, controller, *, duration, k_ref = None, x_ref = None, f_ref = None, force_law = None,
                    position = None, dt_control = 1e-3, substeps = 10, states = None, plant = None, model = None,
                    k = None, phi = None, f_ext = None, wall = None, walls = None, sensors = None, seeds = None,
                    valve_time_constant = None, fidelity = None, record_every = 1, n = None, threads = None,
                    simd = None))]
#[allow(clippy::too_many_arguments, clippy::too_many_lines)]
pub fn simulate_batch<'py>(
    py: Python<'py>,
    #[pyo3(from_py_with = arg_class::<PyParams>)] params: Bound<'_, PyParams>,
    controller: &Bound<'py, PyAny>,
    #[pyo3(from_py_with = arg_real)] duration: f64,
    k_ref: Option<&Bound<'py, PyAny>>,
    x_ref: Option<&Bound<'py, PyAny>>,
    f_ref: Option<&Bound<'py, PyAny>>,
    force_law: Option<&Bound<'py, PyAny>>,
    #[pyo3(from_py_with = arg_opt_class::<PyPosition>)] position: Option<Bound<'py, PyPosition>>,
    #[pyo3(from_py_with = arg_real)] dt_control: f64,
    #[pyo3(from_py_with = arg_int)] substeps: i64,
    states: Option<&Bound<'py, PyAny>>,
    #[pyo3(from_py_with = arg_opt_dict)] plant: Option<Bound<'py, PyDict>>,
    #[pyo3(from_py_with = arg_opt_dict)] model: Option<Bound<'py, PyDict>>,
    k: Option<&Bound<'py, PyAny>>,
    phi: Option<&Bound<'py, PyAny>>,
    f_ext: Option<&Bound<'py, PyAny>>,
    #[pyo3(from_py_with = arg_opt_wall)] wall: Option<Wall>,
    walls: Option<&Bound<'py, PyAny>>,
    sensors: Option<&Bound<'py, PyAny>>,
    seeds: Option<&Bound<'py, PyAny>>,
    valve_time_constant: Option<&Bound<'py, PyAny>>,
    fidelity: Option<&Bound<'py, PyAny>>,
    #[pyo3(from_py_with = arg_int)] record_every: i64,
    #[pyo3(from_py_with = arg_opt_int)] n: Option<i64>,
    #[pyo3(from_py_with = arg_opt_int)] threads: Option<i64>,
    simd: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    let params = params.get();
    let path = simd_path(simd)?;
    let n = n.map(|m| crate::convert::count(m, "n")).transpose()?;
    let threads = threads
        .map(|m| {
            crate::convert::count(m, "threads").and_then(|t| {
                if t > pneuctl_core::sim::MAX_THREADS {
                    Err(input_error(format!(
                        "argument threads = {t} is invalid: must be an integer within [1, {}]",
                        pneuctl_core::sim::MAX_THREADS
                    )))
                } else {
                    Ok(t)
                }
            })
        })
        .transpose()?;
    let args = RunArgs {
        controller,
        duration,
        k_ref,
        x_ref,
        f_ref,
        force_law,
        position: position.as_ref(),
        dt_control,
        substeps,
        state: None,
        states,
        plant: plant.as_ref(),
        model: model.as_ref(),
        k,
        phi,
        f_ext,
        wall,
        walls,
        sensors,
        seeds,
        valve_time_constant,
        fidelity,
        record_every,
    };
    let mut size: Size = n.map(|m| (m, "n"));
    let runs = args.parse(py, &mut size, false)?;
    let count = Runs::count(size)?;
    // The shared arguments are checked once, on run 0, before anything is
    // allocated for the outputs; an error there is not blamed on a run.
    let probe = runs.probe(&params.0)?;
    let t_len = probe.recorded(probe.check().py()?);
    check_batch_size(count, count.saturating_mul(t_len), runs.record_every).py()?;
    // One warning per slip: a reference past the stroke puts the piston on
    // an end stop, whose stiffness band then says nothing more.
    let slipped = runs.warn_stroke(py, &params.0)?;
    warn_duration(py, runs.duration, runs.dt_control)?;
    let mut setups = Vec::with_capacity(count);
    for i in 0..count {
        setups.push(runs.setup(&params.0, i).map_err(in_run(i))?);
    }
    let dt_sample = runs.dt_control * runs.record_every.max(1) as f64;
    // The fidelity columns, for every run, when any run has an option on.
    let extended = setups.iter().any(|s| !s.fidelity.is_off());
    let temps: Vec<f64> = setups.iter().map(|s| s.plant.t).collect();
    let mut out = Stacked::zeros(setups.len(), t_len, extended)?;
    let mut rows = out.rows(&temps);
    // No more threads than runs or cores: more would only wait (1,024
    // threads for 4 runs started about 880 OS threads).
    let threads = threads.map(|t| t.min(count).min(available_cores()));
    let results = sliced(py, ("threads", "worker threads that do not panic"), |go| {
        simulate_batch_record(&setups, &mut rows, threads, go, path)
    });
    drop(rows);
    let results = results?;
    for (i, r) in results.into_iter().enumerate() {
        r.py().map_err(in_run(i))?;
    }
    for i in (0..count).filter(|&i| !slipped && tracks(&setups[i])) {
        if let Some(msg) = band_slip(out.column("k_d", i), out.column("k_min", i), out.column("k_max", i)) {
            crate::errors::warn(py, &format!("run {i}: {msg}"))?;
            break;
        }
    }
    out.into_dict(py, dt_sample)
}

macro_rules! f64_names {
    ($($f:ident),*; $($b:ident),*) => { [$(stringify!($f)),*] };
}
macro_rules! bool_names {
    ($($f:ident),*; $($b:ident),*) => { [$(stringify!($b)),*] };
}
/// Names of the f64 and the bool trace columns, in `trace_columns!` order.
const F64_COLUMNS: &[&str] = &trace_columns!(f64_names);
const BOOL_COLUMNS: &[&str] = &trace_columns!(bool_names);
/// The fidelity runs' extra columns (the batch has them when any run does).
const EXT_COLUMNS: [&str; 4] = ["t_a", "t_b", "z", "k_true"];

/// The batch's output: one flat (N x T) buffer per trace column and the
/// (N x 4) final states, filled in place by the runs (in parallel) and then
/// handed to numpy without a copy.
struct Stacked {
    n: usize,
    t: usize,
    f64s: Vec<Vec<f64>>,
    bools: Vec<Vec<bool>>,
    /// [`EXT_COLUMNS`], or empty
    ext: Vec<Vec<f64>>,
    finals: Vec<f64>,
}

/// One run's rows of [`Stacked`], written by the run as it records.
struct RunRows<'a> {
    f64s: Vec<&'a mut [f64]>,
    bools: Vec<&'a mut [bool]>,
    ext: Vec<&'a mut [f64]>,
    /// the run's plant temperature T, K: a default-plant run's T_a, T_b
    temp: f64,
    fin: &'a mut [f64],
    /// samples recorded so far
    next: usize,
}

impl Stacked {
    /// Zeroed buffers (the allocator maps zero pages lazily: the pages are
    /// first touched by the worker that fills them), allocated fallibly: a
    /// `MemoryError` when they do not fit (a memory-capped worker), never
    /// an abort.
    fn zeros(n: usize, t: usize, extended: bool) -> PyResult<Self> {
        fn zeroed<T: Clone + Default>(len: usize) -> PyResult<Vec<T>> {
            let mut v = crate::convert::try_vec(len, Some("duration"))?;
            v.resize(len, T::default());
            Ok(v)
        }
        let cells = n.saturating_mul(t);
        let f64s = F64_COLUMNS.iter().map(|_| zeroed(cells)).collect::<PyResult<_>>()?;
        let bools = BOOL_COLUMNS.iter().map(|_| zeroed(cells)).collect::<PyResult<_>>()?;
        let ext =
            if extended { EXT_COLUMNS.iter().map(|_| zeroed(cells)).collect::<PyResult<_>>()? } else { Vec::new() };
        Ok(Self { n, t, f64s, bools, ext, finals: zeroed(n.saturating_mul(4))? })
    }

    /// Run `i`'s recorded samples of the f64 column `name`.
    fn column(&self, name: &str, i: usize) -> &[f64] {
        let j = F64_COLUMNS.iter().position(|c| *c == name).unwrap_or(0);
        self.f64s.get(j).and_then(|c| c.get(i * self.t..(i + 1) * self.t)).unwrap_or(&[])
    }

    /// Each run's disjoint rows, in run order (`temps`: each run's plant T).
    fn rows(&mut self, temps: &[f64]) -> Vec<RunRows<'_>> {
        fn split<'a, T>(
            rows: &mut [RunRows<'a>],
            col: &'a mut [T],
            t: usize,
            pick: for<'r> fn(&'r mut RunRows<'a>) -> &'r mut Vec<&'a mut [T]>,
        ) {
            if t == 0 {
                for r in rows.iter_mut() {
                    pick(r).push(&mut []);
                }
            } else {
                for (r, c) in rows.iter_mut().zip(col.chunks_mut(t)) {
                    pick(r).push(c);
                }
            }
        }
        let t = self.t;
        let mut rows: Vec<RunRows<'_>> = self
            .finals
            .chunks_mut(4)
            .zip(temps)
            .map(|(fin, &temp)| RunRows {
                f64s: Vec::with_capacity(F64_COLUMNS.len()),
                bools: Vec::with_capacity(BOOL_COLUMNS.len()),
                ext: Vec::with_capacity(EXT_COLUMNS.len()),
                temp,
                fin,
                next: 0,
            })
            .collect();
        for col in &mut self.f64s {
            split(&mut rows, col, t, |r| &mut r.f64s);
        }
        for col in &mut self.bools {
            split(&mut rows, col, t, |r| &mut r.bools);
        }
        for col in &mut self.ext {
            split(&mut rows, col, t, |r| &mut r.ext);
        }
        rows
    }

    /// The dict `simulate_batch` returns: (N, T) arrays and (N, 4) final states.
    fn into_dict(self, py: Python<'_>, dt_sample: f64) -> PyResult<Bound<'_, PyDict>> {
        let d = PyDict::new(py);
        let shape = [self.n, self.t];
        for (name, col) in F64_COLUMNS.iter().zip(self.f64s) {
            d.set_item(name, PyArray1::from_vec(py, col).reshape(shape)?)?;
        }
        for (name, col) in BOOL_COLUMNS.iter().zip(self.bools) {
            d.set_item(name, PyArray1::from_vec(py, col).reshape(shape)?)?;
        }
        for (name, col) in EXT_COLUMNS.iter().zip(self.ext) {
            d.set_item(name, PyArray1::from_vec(py, col).reshape(shape)?)?;
        }
        d.set_item("final_state", PyArray1::from_vec(py, self.finals).reshape([self.n, 4])?)?;
        d.set_item("dt_sample", dt_sample)?;
        Ok(d)
    }
}

impl Record for RunRows<'_> {
    /// Write a block of samples into this run's rows of every column (on
    /// the worker that runs it); samples past the rows' length (a run
    /// longer than the batch's first) are counted, not written.
    fn record(&mut self, rows: &[Row]) {
        let (at, n) = (self.next, rows.len());
        self.next += n;
        let Some(end) = Some(at + n).filter(|&e| self.fin.len() == 4 && e <= self.f64s.first().map_or(0, |c| c.len()))
        else {
            return;
        };
        macro_rules! put {
            ($($f:ident),*; $($b:ident),*) => {
                let mut cols = self.f64s.iter_mut();
                $(
                    if let Some(c) = cols.next() {
                        for (d, r) in c[at..end].iter_mut().zip(rows) {
                            *d = r.$f;
                        }
                    }
                )*
                let mut cols = self.bools.iter_mut();
                $(
                    if let Some(c) = cols.next() {
                        for (d, r) in c[at..end].iter_mut().zip(rows) {
                            *d = r.$b;
                        }
                    }
                )*
            };
        }
        trace_columns!(put);
        if !self.ext.is_empty() {
            // A default-plant run in a batch with fidelity runs: its chambers
            // stay at T, no bristles, and K_true is Eq. (18).
            let temp = self.temp;
            for (j, col) in self.ext.iter_mut().enumerate() {
                for (d, r) in col[at..end].iter_mut().zip(rows) {
                    *d = r.ext.map_or([temp, temp, 0.0, r.k][j], |e| e[j]);
                }
            }
        }
    }

    fn restart(&mut self) {
        self.next = 0;
    }

    fn finish(&mut self, end: pneuctl_core::Result<State>) -> pneuctl_core::Result<()> {
        let s = end?;
        let len = self.f64s.first().map_or(0, |c| c.len());
        if self.next != len {
            return Err(pneuctl_core::CoreError::arg(
                "duration",
                self.next as f64,
                format!("the same number of samples in every run ({len})"),
            ));
        }
        self.fin.copy_from_slice(&s.to_array());
        Ok(())
    }
}
