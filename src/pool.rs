//! The worker threads that work beside the calling thread with `threads` > 1: for a whole
//! DE/rand/1/bin run (one rayon job per worker per run, see `de::team`), or per generation for
//! jDE and SHADE ([`crate::cost::FormationCost`]'s `cost_population`). One rayon pool per
//! worker count, built on first use and kept for the life of the process. Only where work
//! runs; what is computed never depends on it.

use std::sync::{Arc, Mutex, OnceLock};

use rayon::{ThreadPool, ThreadPoolBuilder};

/// The pools built so far, by worker count.
type Pools = Mutex<Vec<(usize, Arc<ThreadPool>)>>;

/// A pool of `count` worker threads, or `None` if it cannot be built (then the caller works
/// alone, with the same results).
pub fn workers(count: usize) -> Option<Arc<ThreadPool>> {
    static POOLS: OnceLock<Pools> = OnceLock::new();
    let mut pools = POOLS.get_or_init(|| Mutex::new(Vec::new())).lock().ok()?;
    if let Some((_, p)) = pools.iter().find(|(c, _)| *c == count) {
        return Some(p.clone());
    }
    let pool = Arc::new(
        ThreadPoolBuilder::new()
            .num_threads(count)
            .thread_name(|i| format!("wingman-cost-{i}"))
            .build()
            .ok()?,
    );
    pools.push((count, pool.clone()));
    Some(pool)
}
