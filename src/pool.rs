//! The worker threads that work beside the calling thread with `threads` > 1: for a whole
//! DE/rand/1/bin run (one rayon job per worker per run, see `de::team`), or per generation for
//! jDE and SHADE ([`crate::cost::FormationCost`]'s `cost_population`). One rayon pool per
//! worker count, built on first use and kept for the life of the process. After work, its
//! workers stay awake for a short while ([`Workers::in_place_scope`]), as OpenMP runtimes' do. Only
//! where work runs; what is computed never depends on it.

use std::hint::spin_loop;
use std::ops::Deref;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, OnceLock};
use std::time::{Duration, Instant};

use rayon::{ThreadPool, ThreadPoolBuilder, Yield};

/// How long the workers stay awake after the work they were given. Waking a worker that has
/// gone to sleep cost as much as a whole solve of the paper's problem on the two-core VM of
/// BENCHMARKS.md in a slow spell: a two-thread solve's worker started 0.7 ms into it at the
/// mean with a core of its own, and where the kernel woke it on the caller's core it ran only
/// as the solve ended (1.1 ms), so two threads took as long as one. Back-to-back solves
/// (`wingman plan`, sweeps, the benchmark) keep it awake; a live loop that solves once a
/// horizon spends this much of a core per solve. OpenMP runtimes do the same for longer:
/// LLVM's (`KMP_BLOCKTIME`) 200 ms by default, GNU's (`GOMP_SPINCOUNT`) 300 000 spins.
const LINGER: Duration = Duration::from_millis(2);

/// Spins between two looks for work while lingering.
const SPINS: u32 = 32;

/// A pool of worker threads, and how long they stay awake after work.
pub struct Workers {
    pool: ThreadPool,
    /// How long they stay awake after work, ns ([`LINGER`]).
    linger_ns: u64,
    /// Until when (nanoseconds since [`epoch`]) the workers stay awake.
    awake_until_ns: AtomicU64,
    /// Workers in the loop of `Workers::linger` (or about to enter it).
    lingering: AtomicUsize,
}

impl Deref for Workers {
    type Target = ThreadPool;

    fn deref(&self) -> &ThreadPool {
        &self.pool
    }
}

impl Workers {
    /// The pool's `in_place_scope` (rayon's: `op` and the jobs it spawns, all done on return),
    /// then `linger` (below): the one way work is given to the workers, so each run
    /// leaves them awake for the next.
    pub fn in_place_scope<'scope, OP, R>(self: &Arc<Self>, op: OP) -> R
    where
        OP: FnOnce(&rayon::Scope<'scope>) -> R,
    {
        let r = self.pool.in_place_scope(op);
        self.linger();
        r
    }

    /// Keep every worker awake for [`LINGER`] from now: each runs whatever work the pool is
    /// given meanwhile (its next run) at once, instead of being woken for it. A second call
    /// while they linger only moves the end.
    fn linger(self: &Arc<Self>) {
        let until = now_ns().saturating_add(self.linger_ns);
        // SeqCst here and in `stay_awake`: either this call sees a worker still lingering,
        // and that worker then sees the new end, or it sees none and starts them again.
        self.awake_until_ns.store(until, Ordering::SeqCst);
        if self.lingering.load(Ordering::SeqCst) > 0 {
            return;
        }
        self.lingering
            .fetch_add(self.pool.current_num_threads(), Ordering::SeqCst);
        let me = Arc::clone(self);
        self.pool.spawn_broadcast(move |_| me.stay_awake());
    }

    /// On each worker: run the pool's jobs as they come until the end set by `linger`, and
    /// on again if a `linger` moved the end as this worker was leaving.
    fn stay_awake(&self) {
        loop {
            while now_ns() < self.awake_until_ns.load(Ordering::Relaxed) {
                if rayon::yield_now() != Some(Yield::Executed) {
                    for _ in 0..SPINS {
                        spin_loop();
                    }
                }
            }
            self.lingering.fetch_sub(1, Ordering::SeqCst);
            if now_ns() >= self.awake_until_ns.load(Ordering::SeqCst) {
                return;
            }
            self.lingering.fetch_add(1, Ordering::SeqCst);
        }
    }

    /// How many workers are lingering now.
    pub fn lingering(&self) -> usize {
        self.lingering.load(Ordering::Relaxed)
    }
}

/// The instant the lingering clock counts from.
fn epoch() -> Instant {
    static EPOCH: OnceLock<Instant> = OnceLock::new();
    *EPOCH.get_or_init(Instant::now)
}

fn now_ns() -> u64 {
    u64::try_from(epoch().elapsed().as_nanos()).unwrap_or(u64::MAX)
}

/// The pools built so far, by worker count.
type Pools = Mutex<Vec<(usize, Arc<Workers>)>>;

/// A pool of `count` worker threads, or `None` if it cannot be built (then the caller works
/// alone, with the same results).
pub fn workers(count: usize) -> Option<Arc<Workers>> {
    static POOLS: OnceLock<Pools> = OnceLock::new();
    let mut pools = POOLS.get_or_init(|| Mutex::new(Vec::new())).lock().ok()?;
    if let Some((_, p)) = pools.iter().find(|(c, _)| *c == count) {
        return Some(p.clone());
    }
    let pool = ThreadPoolBuilder::new()
        .num_threads(count)
        .thread_name(|i| format!("wingman-cost-{i}"))
        .build()
        .ok()?;
    let workers = Arc::new(Workers {
        pool,
        linger_ns: u64::try_from(LINGER.as_nanos()).unwrap_or(u64::MAX),
        awake_until_ns: AtomicU64::new(0),
        lingering: AtomicUsize::new(0),
    });
    pools.push((count, workers.clone()));
    Some(workers)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A job given to a lingering pool runs inside the lingering loop of a worker that was
    /// awake for it (rayon's `yield_now` ran it), not after the loop, woken from sleep; once
    /// the end has passed the worker leaves the loop.
    #[test]
    fn a_lingering_worker_runs_the_next_job_itself() {
        // A pool of its own (not `workers`), so that no other test's work is in it, lingering
        // far longer than a worker can take to wake up (on a busy VM, milliseconds).
        let w = Arc::new(Workers {
            pool: ThreadPoolBuilder::new()
                .num_threads(1)
                .build()
                .expect("a pool of one"),
            linger_ns: 600_000_000_000,
            awake_until_ns: AtomicU64::new(0),
            lingering: AtomicUsize::new(0),
        });
        w.linger();
        assert_eq!(w.lingering(), 1);
        let (tx, rx) = std::sync::mpsc::channel();
        let seen = Arc::clone(&w);
        // Injected after the loop's broadcast, which a worker takes first.
        w.spawn(move || {
            let _ = tx.send(seen.lingering());
        });
        let during = rx
            .recv_timeout(Duration::from_secs(10))
            .expect("the job runs");
        assert_eq!(during, 1, "the job ran inside the lingering loop");
        // The end, brought forward to now.
        w.awake_until_ns.store(0, Ordering::SeqCst);
        let start = Instant::now();
        while w.lingering() > 0 && start.elapsed() < Duration::from_secs(10) {
            std::thread::yield_now();
        }
        assert_eq!(w.lingering(), 0, "the worker stopped lingering");
    }
}
