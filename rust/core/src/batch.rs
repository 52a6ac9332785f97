//! Batches of independent closed loops, run in parallel (rayon) and, where
//! runs share a clock, in SIMD lanes ([`crate::lanes`]): each run's trace
//! is bitwise the one [`crate::sim::simulate`] gives it alone.

use std::sync::atomic::AtomicBool;

use crate::error::{CoreError, Result};
use crate::lanes::{SimdPath, Workers};
use crate::model::State;

use crate::sim::{Record, Row, Setup, Trace, MAX_RECORDED};

/// Most runs one batch call takes (each run's setup is ~1.4 kB, its result
/// more): past that, split the sweep.
pub const MAX_RUNS: usize = 1_000_000;

/// Refuse a batch of `runs` runs keeping `kept` trace samples in all (runs
/// recorded with `record_every`), before anything is allocated for it.
pub fn check_batch_size(runs: usize, kept: usize, record_every: usize) -> Result<()> {
    if runs > MAX_RUNS {
        return Err(CoreError::arg("n", runs as f64, format!("at most {MAX_RUNS} runs per call: split the sweep")));
    }
    if kept > MAX_RECORDED {
        return Err(CoreError::arg(
            "record_every",
            record_every as f64,
            format!(
                "large enough that the batch keeps at most {MAX_RECORDED} samples in all (it would keep {kept}): \
                 thin the traces, or use 0 to keep only the final states"
            ),
        ));
    }
    Ok(())
}

/// Run independent closed loops in parallel (rayon), each exactly as
/// [`simulate`](crate::sim::simulate) would run it alone (bitwise: the runs share nothing).
///
/// `threads`: `None` uses rayon's global pool (one thread per core);
/// `Some(n)` runs on a pool of `n >= 1` threads made for this call.
pub fn simulate_batch(setups: &[Setup], threads: Option<usize>) -> Result<Vec<Result<Trace>>> {
    let mut traces: Vec<Option<Trace>> = vec![None; setups.len()];
    let go = AtomicBool::new(true);
    let done = simulate_batch_into(
        setups,
        &mut traces,
        threads,
        |tr, slot| {
            *slot = Some(tr);
            Ok(())
        },
        &go,
    )?;
    Ok(done
        .into_iter()
        .zip(traces)
        .map(|(r, tr)| r.and_then(|()| tr.ok_or_else(|| CoreError::arg("run", 0.0, "a run that completes"))))
        .collect())
}

/// [`simulate_batch`], handing each run's trace to `sink` together with that
/// run's own `sinks[i]`, on the worker thread that ran it.
///
/// A caller that wants the traces stacked (the Python bindings: one (N, T)
/// array per channel) passes each run's rows of the output as its sink, so
/// the copy happens in parallel, right after the run, while the trace is in
/// cache, and the trace is freed on the same worker: nothing is left to do
/// serially after the parallel part. The result for run i is `sink`'s (or the
/// run's error).
///
/// `go` is read between slices of every run (and before each run starts):
/// once it is false, every run stops with [`CoreError::Interrupted`], so a
/// caller on another thread (the Python binding, on Ctrl-C) can cancel the
/// whole batch within a few milliseconds.
pub fn simulate_batch_into<S, F>(
    setups: &[Setup],
    sinks: &mut [S],
    threads: Option<usize>,
    sink: F,
    go: &AtomicBool,
) -> Result<Vec<Result<()>>>
where
    S: Send,
    F: Fn(Trace, &mut S) -> Result<()> + Sync,
{
    simulate_batch_into_with(setups, sinks, threads, sink, go, SimdPath::from_env()?)
}

/// [`simulate_batch_into`] on SIMD path `path` (see [`crate::lanes`]):
/// every path gives every run bitwise the same trace.
pub fn simulate_batch_into_with<S, F>(
    setups: &[Setup],
    sinks: &mut [S],
    threads: Option<usize>,
    sink: F,
    go: &AtomicBool,
    path: SimdPath,
) -> Result<Vec<Result<()>>>
where
    S: Send,
    F: Fn(Trace, &mut S) -> Result<()> + Sync,
{
    if sinks.len() != setups.len() {
        return Err(CoreError::arg("sinks", sinks.len() as f64, format!("one per setup ({})", setups.len())));
    }
    let ns = check_batch(setups)?;
    let mut outs: Vec<Collect<'_, S, F>> = sinks
        .iter_mut()
        .zip(setups.iter().zip(&ns))
        .map(|(out, (s, &n))| Collect { trace: None, cap: s.recorded(n), out, sink: &sink })
        .collect();
    crate::lanes::batch(setups, &ns, &mut outs, Workers::Pool(threads), go, path)
}

/// Run independent closed loops in parallel (as [`simulate_batch_into`],
/// on SIMD path `path`), run i writing its recorded samples straight into
/// `recs[i]` (a caller's rows of stacked arrays: nothing is copied after
/// the run). Run i's result is what `recs[i]` makes of its end
/// ([`Record::finish`]); a recorder whose run failed may hold some samples.
pub fn simulate_batch_record<R: Record + Send>(
    setups: &[Setup],
    recs: &mut [R],
    threads: Option<usize>,
    go: &AtomicBool,
    path: SimdPath,
) -> Result<Vec<Result<()>>> {
    record_on(setups, recs, Workers::Pool(threads), go, path)
}

/// [`simulate_batch_record`] on the calling thread alone, the runs' units
/// (groups of runs in lanes, runs alone) one after the other: for callers
/// that bring their own threads.
pub fn simulate_batch_here<R: Record + Send>(
    setups: &[Setup],
    recs: &mut [R],
    go: &AtomicBool,
    path: SimdPath,
) -> Result<Vec<Result<()>>> {
    record_on(setups, recs, Workers::Here, go, path)
}

/// [`simulate_batch_record`] on `workers`.
fn record_on<R: Record + Send>(
    setups: &[Setup],
    recs: &mut [R],
    workers: Workers,
    go: &AtomicBool,
    path: SimdPath,
) -> Result<Vec<Result<()>>> {
    if recs.len() != setups.len() {
        return Err(CoreError::arg("recs", recs.len() as f64, format!("one per setup ({})", setups.len())));
    }
    let ns = check_batch(setups)?;
    crate::lanes::batch(setups, &ns, recs, workers, go, path)
}

/// Check every setup of a batch and the batch's size; each run's number of
/// controller samples.
fn check_batch(setups: &[Setup]) -> Result<Vec<usize>> {
    let ns = setups.iter().map(Setup::check).collect::<Result<Vec<usize>>>()?;
    let kept = setups.iter().zip(&ns).fold(0usize, |k, (s, &n)| k.saturating_add(s.recorded(n)));
    check_batch_size(setups.len(), kept, setups.first().map_or(1, |s| s.record_every))?;
    Ok(ns)
}

/// A run's trace, collected and handed to the caller's sink when it ends
/// (on the worker that ran it).
struct Collect<'a, S, F> {
    trace: Option<Trace>,
    /// samples the run records
    cap: usize,
    out: &'a mut S,
    sink: &'a F,
}

impl<S, F: Fn(Trace, &mut S) -> Result<()>> Record for Collect<'_, S, F> {
    #[inline]
    fn record(&mut self, rows: &[Row]) {
        let cap = self.cap;
        let extended = rows.first().is_some_and(|r| r.ext.is_some());
        self.trace.get_or_insert_with(|| Trace::with_capacity(cap, extended)).record(rows);
    }

    fn restart(&mut self) {
        self.trace = None;
    }

    fn finish(&mut self, end: Result<State>) -> Result<()> {
        let mut tr = self.trace.take().unwrap_or_else(|| Trace::with_capacity(0, false));
        tr.finish(end)?;
        (self.sink)(tr, self.out)
    }
}
