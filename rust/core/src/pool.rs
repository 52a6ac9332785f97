//! Where parallel work runs: rayon's global pool, or a pool of a set size.
//!
//! rayon's global pool is made once per process, and its threads are not
//! copied by `fork`: a child forked after the parent used the pool sees a
//! pool whose workers do not exist, and its first parallel call waits
//! forever (`multiprocessing` with the "fork" start method, a Dask nanny, a
//! web server's pre-fork workers all do this). So the global pool is used
//! only in the process that first used it; a forked child gets a pool of
//! its own, made on its first call and kept for the next ones.

use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::{Arc, Mutex};

use crate::error::{CoreError, Result};

/// Most worker threads a call may ask for.
pub const MAX_THREADS: usize = 1024;

/// The process that first ran work on rayon's global pool (0: none yet).
static GLOBAL_OWNER: AtomicU32 = AtomicU32::new(0);
/// A forked child's own pool, with the process it was made in.
static CHILD_POOL: Mutex<Option<(u32, Arc<rayon::ThreadPool>)>> = Mutex::new(None);

/// Run `work` on `threads` worker threads: `None`, one per core (rayon's
/// global pool in the process that first used it, else a pool of this
/// process's own); `Some(n)`, a pool of `n` threads made for this call
/// (`n` within [1, [`MAX_THREADS`]]).
pub fn install<R: Send>(threads: Option<usize>, work: impl FnOnce() -> R + Send) -> Result<R> {
    match threads {
        Some(n) if n == 0 || n > MAX_THREADS => {
            Err(CoreError::arg("threads", n as f64, format!("an integer within [1, {MAX_THREADS}]")))
        }
        Some(n) => Ok(build(n)?.install(work)),
        None => {
            let pid = std::process::id();
            let owner = match GLOBAL_OWNER.compare_exchange(0, pid, Ordering::AcqRel, Ordering::Acquire) {
                Ok(_) => pid,
                Err(owner) => owner,
            };
            if owner == pid {
                return Ok(work());
            }
            Ok(child_pool(pid)?.install(work))
        }
    }
}

fn build(n: usize) -> Result<rayon::ThreadPool> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .build()
        .map_err(|e| CoreError::arg("threads", n as f64, format!("a thread count the system can start ({e})")))
}

/// This (forked) process's own pool, one thread per core.
fn child_pool(pid: u32) -> Result<Arc<rayon::ThreadPool>> {
    let mut slot = CHILD_POOL.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
    if let Some((owner, pool)) = slot.as_ref() {
        if *owner == pid {
            return Ok(Arc::clone(pool));
        }
    }
    // A pool inherited from the parent (forked twice) has no threads here
    // either: it is forgotten, not dropped (dropping would signal threads
    // that are not there).
    if let Some(old) = slot.take() {
        std::mem::forget(old);
    }
    let n = std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get);
    let pool = Arc::new(build(n)?);
    *slot = Some((pid, Arc::clone(&pool)));
    Ok(pool)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rayon::prelude::*;

    #[test]
    fn work_runs_on_the_threads_asked_for() {
        let sum = || (0..1000u64).into_par_iter().sum::<u64>();
        assert_eq!(install(None, sum).unwrap(), 499_500);
        assert_eq!(install(Some(3), rayon::current_num_threads).unwrap(), 3);
        assert!(install(Some(0), || ()).is_err());
        assert!(install(Some(MAX_THREADS + 1), || ()).is_err());
        // In the process that owns the global pool, None is the global pool.
        assert_eq!(GLOBAL_OWNER.load(Ordering::Acquire), std::process::id());
        assert_eq!(install(None, rayon::current_num_threads).unwrap(), rayon::current_num_threads());
    }

    #[test]
    fn a_process_that_does_not_own_the_global_pool_gets_its_own() {
        // As a forked child sees it: the owner is another process.
        let pool = child_pool(u32::MAX - 1).unwrap();
        let again = child_pool(u32::MAX - 1).unwrap();
        assert!(Arc::ptr_eq(&pool, &again), "made once, kept");
        assert_eq!(pool.install(|| (0..100u32).into_par_iter().sum::<u32>()), 4950);
    }
}
