//! Fine-grained fork–join for one solve: a single helper thread that spins
//! between jobs.
//!
//! An evaluation of the discrete Lagrangian takes ≈ 100 µs at N = 200, and
//! the factorisation and solve between two evaluations another ≈ 100 µs. A
//! sleeping worker (rayon's, after its short spin) takes longer than that to
//! wake (measured: the segment terms on rayon's two threads were slower than
//! serial, docs/method.md §3). The helper here spins, yielding its core to
//! any other runnable thread, for `SPIN` after each job and parks only
//! then; a job it has not claimed by the time the caller finishes its own
//! half is run by the caller. Who runs a job never changes its result.
//!
//! Joins made from inside a rayon pool (the sweeps, which are parallel over
//! grid points already), on a machine with one core, with
//! `FLOATDROP_THREADS=1`, or while the helper is busy with another caller's
//! job run both halves serially.

use std::sync::OnceLock;
use std::sync::atomic::{AtomicBool, AtomicU8, Ordering};
use std::thread::Thread;
use std::time::{Duration, Instant};

/// How long the helper spins for a next job before it parks.
const SPIN: Duration = Duration::from_millis(2);

const IDLE: u8 = 0;
/// A caller is writing its job.
const POSTING: u8 = 1;
/// A job is waiting to be claimed.
const POSTED: u8 = 2;
/// The helper runs the job.
const RUNNING: u8 = 3;
/// The helper has finished the job.
const DONE: u8 = 4;

/// A type-erased `FnOnce` on the caller's stack.
#[derive(Clone, Copy)]
struct Job {
    data: *mut (),
    run: unsafe fn(*mut ()),
}

struct Helper {
    state: AtomicU8,
    /// Written by the poster between POSTING and POSTED, read by the helper
    /// after it has claimed the job.
    job: std::sync::Mutex<Option<Job>>,
    panicked: AtomicBool,
    parked: AtomicBool,
    thread: Thread,
}

// SAFETY: the raw job pointer is only dereferenced by the thread that
// claimed the job (state POSTED → RUNNING), while its owner waits in `join`.
unsafe impl Send for Job {}

static HELPER: OnceLock<Option<&'static Helper>> = OnceLock::new();

fn helper() -> Option<&'static Helper> {
    *HELPER.get_or_init(|| {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        let wanted = std::env::var("FLOATDROP_THREADS").ok().and_then(|v| v.parse::<usize>().ok()).unwrap_or(cores);
        if cores < 2 || wanted < 2 {
            return None;
        }
        let (tx, rx) = std::sync::mpsc::channel::<&'static Helper>();
        std::thread::Builder::new()
            .name("floatdrop-helper".into())
            .spawn(move || {
                let helper: &'static Helper = Box::leak(Box::new(Helper {
                    state: AtomicU8::new(IDLE),
                    job: std::sync::Mutex::new(None),
                    panicked: AtomicBool::new(false),
                    parked: AtomicBool::new(false),
                    thread: std::thread::current(),
                }));
                tx.send(helper).expect("the spawning thread waits for the helper");
                helper.serve();
            })
            .ok()?;
        rx.recv().ok()
    })
}

impl Helper {
    fn serve(&self) {
        let mut idle_since = Instant::now();
        let mut spins = 0u32;
        loop {
            if self.state.compare_exchange(POSTED, RUNNING, Ordering::Acquire, Ordering::Relaxed).is_ok() {
                let job = self.job.lock().unwrap_or_else(|e| e.into_inner()).take().expect("a posted job");
                // SAFETY: the poster keeps the closure alive until DONE.
                let ok = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| unsafe { (job.run)(job.data) }));
                self.panicked.store(ok.is_err(), Ordering::Relaxed);
                self.state.store(DONE, Ordering::Release);
                idle_since = Instant::now();
                spins = 0;
                continue;
            }
            if spin(&mut spins) {
                if idle_since.elapsed() > SPIN {
                    self.parked.store(true, Ordering::SeqCst);
                    if self.state.load(Ordering::SeqCst) != POSTED {
                        std::thread::park_timeout(Duration::from_millis(100));
                    }
                    self.parked.store(false, Ordering::SeqCst);
                    idle_since = Instant::now();
                } else {
                    // Give the core to any other runnable thread.
                    std::thread::yield_now();
                }
            }
        }
    }
}

/// One turn of a busy wait: a spin-loop hint, except every 64th turn,
/// which returns true for the caller to yield its core (or check a clock).
fn spin(spins: &mut u32) -> bool {
    *spins = spins.wrapping_add(1);
    let turn = spins.is_multiple_of(64);
    if !turn {
        std::hint::spin_loop();
    }
    turn
}

/// Threads one solve uses outside a rayon pool: 2 with the helper, else 1.
pub fn threads_per_solve() -> usize {
    if helper().is_some() { 2 } else { 1 }
}

unsafe fn run_once<B: FnOnce()>(data: *mut ()) {
    // SAFETY: `data` points to the caller's `Option<B>`, alive until DONE.
    let b = unsafe { &mut *(data as *mut Option<B>) };
    if let Some(b) = b.take() {
        b();
    }
}

/// Run `a` here and `b` on the helper thread if it is free, or both here;
/// return when both have finished. A panic in either is resumed here.
pub fn join<A: FnOnce() + Send, B: FnOnce() + Send>(a: A, b: B) {
    let Some(h) = helper().filter(|_| rayon::current_thread_index().is_none()) else {
        a();
        b();
        return;
    };
    if h.state.compare_exchange(IDLE, POSTING, Ordering::Acquire, Ordering::Relaxed).is_err() {
        a();
        b();
        return;
    }
    let mut slot = Some(b);
    let job = Job { data: &mut slot as *mut Option<B> as *mut (), run: run_once::<B> };
    *h.job.lock().unwrap_or_else(|e| e.into_inner()) = Some(job);
    h.state.store(POSTED, Ordering::SeqCst);
    if h.parked.load(Ordering::SeqCst) {
        h.thread.unpark();
    }
    // Whatever happens to `a`, `slot` must outlive the helper's use of it.
    let result_a = std::panic::catch_unwind(std::panic::AssertUnwindSafe(a));
    if h.state.compare_exchange(POSTED, POSTING, Ordering::Acquire, Ordering::Relaxed).is_ok() {
        // Not claimed: run it here.
        h.job.lock().unwrap_or_else(|e| e.into_inner()).take();
        h.state.store(IDLE, Ordering::Release);
        if let Err(p) = result_a {
            std::panic::resume_unwind(p);
        }
        if let Some(b) = slot.take() {
            b();
        }
        return;
    }
    // Yield now and then: on a loaded machine the helper may be waiting for
    // this core.
    let mut spins = 0u32;
    while h.state.load(Ordering::Acquire) != DONE {
        if spin(&mut spins) {
            std::thread::yield_now();
        }
    }
    let panicked = h.panicked.load(Ordering::Relaxed);
    h.state.store(IDLE, Ordering::Release);
    if let Err(p) = result_a {
        std::panic::resume_unwind(p);
    }
    if panicked {
        panic!("a job on the floatdrop helper thread panicked");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn both_halves_run_exactly_once_whoever_runs_them() {
        for round in 0..2000u64 {
            let (mut x, mut y) = (0u64, 0u64);
            join(|| x += round + 1, || y += 2 * round + 1);
            assert_eq!((x, y), (round + 1, 2 * round + 1));
        }
    }

    #[test]
    fn joins_from_several_threads_at_once_are_serialised_or_shared() {
        std::thread::scope(|s| {
            for t in 0..4u64 {
                s.spawn(move || {
                    for round in 0..500u64 {
                        let (mut x, mut y) = (0u64, 0u64);
                        join(|| x = t * round, || y = t + round);
                        assert_eq!((x, y), (t * round, t + round));
                    }
                });
            }
        });
    }

    #[test]
    fn a_panic_in_the_second_half_reaches_the_caller() {
        let r = std::panic::catch_unwind(|| join(|| (), || panic!("b")));
        assert!(r.is_err());
        // The helper is usable afterwards.
        let mut y = 0;
        join(|| (), || y = 1);
        assert_eq!(y, 1);
    }
}
