//! Ctrl-C and stop requests for every long call of the binding (simulate,
//! simulate_batch, Plant.step, FidelityPlant.step, EnvBatch.step): the
//! work runs with the GIL released and in slices, and between slices it
//! asks Python for signals ([`polled`]), or a worker thread does the work
//! while the calling thread watches ([`sliced`]). The exception a signal
//! handler raised (KeyboardInterrupt) is the one the call raises. Threads
//! Ctrl-C never reaches (a thread pool's) are stopped by request
//! ([`_request_stop`], what `pneuctl.sweep` uses).

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Mutex;
use std::time::Duration;

use pyo3::exceptions::PyKeyboardInterrupt;
use pyo3::prelude::*;

/// Run `work` with the GIL released, handing it a poll to call between
/// slices: the poll is false once a signal handler raised or a stop was
/// requested for this thread, and the work then returns
/// `CoreError::Interrupted`, raised here as the handler's exception.
pub fn polled<T: Send>(
    py: Python<'_>,
    work: impl FnOnce(&mut dyn FnMut() -> bool) -> pneuctl_core::Result<T> + Send,
) -> PyResult<T> {
    let slot = Mutex::new(None);
    let r = py.detach(|| work(&mut || signals_ok(&slot)));
    r.map_err(|e| interrupted(e, &slot))
}

/// Run `work` on a worker thread, the GIL released, while the calling
/// thread polls for signals every 20 ms ([`watched`]); on a signal the
/// flag `work` gets is cleared (the work stops within a slice) and the
/// call raises the handler's exception, also when the work had just
/// finished (a Ctrl-C is never lost). A panic in the work is the core's
/// error on the argument `blame` (name, what it must be).
pub fn sliced<T: Send>(
    py: Python<'_>,
    blame: (&'static str, &'static str),
    work: impl FnOnce(&AtomicBool) -> pneuctl_core::Result<T> + Send,
) -> PyResult<T> {
    let go = AtomicBool::new(true);
    let slot = Mutex::new(None);
    let r = py.detach(|| {
        watched(&go, &slot, || work(&go)).unwrap_or_else(|| Err(pneuctl_core::CoreError::arg(blame.0, 0.0, blame.1)))
    });
    let r = r.map_err(|e| interrupted(e, &slot))?;
    if let Some(e) = slot.lock().ok().and_then(|mut s| s.take()) {
        return Err(e);
    }
    Ok(r)
}

/// Stop requests for long calls on threads Ctrl-C never reaches (Python
/// runs signal handlers on the main thread only): the tokens of the threads
/// asked to stop. `pneuctl.sweep` asks this of the threads of a thread pool
/// that run its chunks when it is interrupted or fails.
static STOP_REQUESTS: Mutex<Vec<u64>> = Mutex::new(Vec::new());
/// The next thread's token.
static NEXT_TOKEN: AtomicU64 = AtomicU64::new(1);
thread_local! {
    /// This thread's token: a number no other thread of the process gets.
    static TOKEN: u64 = NEXT_TOKEN.fetch_add(1, Ordering::Relaxed);
}

/// Whether a stop was requested for the calling thread.
fn stop_requested() -> bool {
    let me = TOKEN.with(|t| *t);
    STOP_REQUESTS.lock().is_ok_and(|s| s.contains(&me))
}

/// The calling thread's stop token, for :func:`_request_stop`: a number
/// unique in the process.
#[pyfunction]
pub fn _stop_token() -> u64 {
    TOKEN.with(|t| *t)
}

/// Ask the long calls (simulate, simulate_batch, Plant.step, ...) of the
/// thread with this token to stop, ``stop=True``: the running one raises
/// KeyboardInterrupt within its next poll (~20 ms), and so does every later
/// one on that thread until the request is cleared (``stop=False``).
#[pyfunction]
pub fn _request_stop(
    #[pyo3(from_py_with = crate::convert::arg_seed)] token: u64,
    #[pyo3(from_py_with = crate::convert::arg_bool)] stop: bool,
) {
    let mut s = STOP_REQUESTS.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
    s.retain(|&t| t != token);
    if stop {
        s.push(token);
    }
}

/// Poll Python for signals from inside a detached section: false (and the
/// exception kept in `slot`) when a handler raised, e.g. KeyboardInterrupt,
/// or when a stop was requested for this thread (`_request_stop`).
fn signals_ok(slot: &Mutex<Option<PyErr>>) -> bool {
    Python::attach(|py| {
        let polled = if stop_requested() {
            Err(PyKeyboardInterrupt::new_err(
                "stopped on request: pneuctl.sweep stops the chunks in flight when it is interrupted or fails",
            ))
        } else {
            py.check_signals()
        };
        match polled {
            Ok(()) => true,
            Err(e) => {
                if let Ok(mut s) = slot.lock() {
                    *s = Some(e);
                }
                false
            }
        }
    })
}

/// Run `work` on a scoped worker thread while the calling thread (the GIL
/// released) checks for Ctrl-C every 20 ms; a signal clears `go`, which the
/// work reads between slices, and its Python error is kept in `slot`.
/// Returns the work's result (`None` if it panicked). The caller wakes the
/// moment the work ends: the worker raises a flag before it unparks the
/// caller, so a wake-up is never missed for the 20 ms of a park.
fn watched<R: Send>(go: &AtomicBool, slot: &Mutex<Option<PyErr>>, work: impl FnOnce() -> R + Send) -> Option<R> {
    /// Raises `done` and wakes the caller when the work ends, by return or by panic.
    struct Done<'a>(&'a AtomicBool, std::thread::Thread);
    impl Drop for Done<'_> {
        fn drop(&mut self) {
            self.0.store(true, Ordering::Release);
            self.1.unpark();
        }
    }
    let done = AtomicBool::new(false);
    std::thread::scope(|sc| {
        let guard = Done(&done, std::thread::current());
        let worker = sc.spawn(move || {
            let _guard = guard;
            work()
        });
        while !done.load(Ordering::Acquire) {
            std::thread::park_timeout(Duration::from_millis(20));
            if !done.load(Ordering::Acquire) && go.load(Ordering::Relaxed) && !signals_ok(slot) {
                go.store(false, Ordering::Relaxed);
            }
        }
        worker.join().ok()
    })
}

/// The core error of an interruptible call as a Python exception: the
/// exception a signal handler raised, if that is what stopped it.
fn interrupted(e: pneuctl_core::CoreError, slot: &Mutex<Option<PyErr>>) -> PyErr {
    if matches!(e, pneuctl_core::CoreError::Interrupted) {
        if let Some(err) = slot.lock().ok().and_then(|mut s| s.take()) {
            return err;
        }
    }
    crate::errors::to_py(e)
}
