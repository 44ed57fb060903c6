//! The thread pool of dexwm_py's parallel calls: an explicit size
//! (`set_num_threads`), built lazily per process so that a forked worker
//! (PyTorch DataLoader, multiprocessing) gets its own pool instead of
//! waiting on threads that did not survive the fork.

use pyo3::exceptions::PyRuntimeError;
use pyo3::prelude::*;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

static THREADS: AtomicUsize = AtomicUsize::new(0);
static POOL: Mutex<Option<(u32, usize, Arc<rayon::ThreadPool>)>> = Mutex::new(None);

fn pool() -> PyResult<Arc<rayon::ThreadPool>> {
    let threads = THREADS.load(Ordering::SeqCst);
    let pid = std::process::id();
    let mut guard = POOL.lock().map_err(|_| PyRuntimeError::new_err("dexwm_py thread pool lock poisoned"))?;
    if let Some((p, t, pool)) = guard.as_ref()
        && *p == pid
        && *t == threads
    {
        return Ok(pool.clone());
    }
    let pool = Arc::new(
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .thread_name(|i| format!("dexwm-{i}"))
            .build()
            .map_err(|e| PyRuntimeError::new_err(format!("cannot start {threads} threads: {e}")))?,
    );
    *guard = Some((pid, threads, pool.clone()));
    Ok(pool)
}

/// Runs `f` on dexwm_py's pool, with the GIL released.
pub fn run<R: Send>(py: Python<'_>, f: impl FnOnce() -> R + Send) -> PyResult<R> {
    let pool = pool()?;
    Ok(py.detach(|| pool.install(f)))
}

/// Runs `f` on dexwm_py's pool with the GIL released, looking for Ctrl-C (any
/// pending Python signal) every 50 ms. A signal sets the flag `f` watches; the
/// call waits for `f` to wind down (a collector finishes its episode in flight,
/// a planner its update) and then raises the signal's exception.
pub fn run_stoppable<R: Send>(py: Python<'_>, f: impl FnOnce(&AtomicBool) -> R + Send) -> PyResult<R> {
    let pool = pool()?;
    let (stop, done) = (AtomicBool::new(false), AtomicBool::new(false));
    let caller = std::thread::current();
    std::thread::scope(|scope| {
        let (stop, done, caller) = (&stop, &done, &caller);
        let worker = scope.spawn(move || {
            let r = pool.install(|| f(stop));
            done.store(true, Ordering::SeqCst);
            caller.unpark();
            r
        });
        let mut interrupted: Option<PyErr> = None;
        while !done.load(Ordering::SeqCst) {
            py.detach(|| std::thread::park_timeout(Duration::from_millis(50)));
            if interrupted.is_none()
                && let Err(e) = py.check_signals()
            {
                stop.store(true, Ordering::SeqCst);
                interrupted = Some(e);
            }
        }
        let r = worker.join().unwrap_or_else(|panic| std::panic::resume_unwind(panic));
        interrupted.map_or(Ok(r), Err)
    })
}

/// Sets the number of threads of dexwm_py's parallel calls (0: one per core).
#[pyfunction]
pub fn set_num_threads(n: usize) {
    THREADS.store(n, Ordering::SeqCst);
}

/// The number of threads parallel calls use.
#[pyfunction]
pub fn get_num_threads() -> PyResult<usize> {
    Ok(pool()?.current_num_threads())
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(set_num_threads, m)?)?;
    m.add_function(wrap_pyfunction!(get_num_threads, m)?)?;
    Ok(())
}
