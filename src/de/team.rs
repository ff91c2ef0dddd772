//! Rounds of work shared by the calling thread and workers kept busy for one whole DE run
//! (DE/rand/1/bin with [`super::Problem::shared`]): one round per generation, split into
//! chunks that any thread claims from one counter, so a worker the OS has not scheduled holds
//! up nobody and what a chunk computes never depends on which thread ran it. Between rounds
//! the workers spin (then yield) instead of sleeping: waking a parked thread costs more than a
//! whole generation of the paper's problem.

use std::hint::spin_loop;
use std::sync::atomic::{AtomicU64, Ordering};

/// The round number that tells the workers to return.
const STOP: u64 = u32::MAX as u64;
const LOW: u64 = u32::MAX as u64;
/// Spins before a waiting thread starts yielding its core.
const SPINS: u32 = 1 << 12;

/// One run's rounds: `claim` holds `round << 32 | next chunk`, `done` the units of the
/// current round finished.
pub(super) struct Rounds {
    claim: AtomicU64,
    done: AtomicU64,
    chunks: u64,
    units: u64,
}

/// The work of a round: `work(round, Some(chunk))` does a chunk, `work(round, None)` finishes
/// what the thread's chunks left over once none is left to claim; each returns how many of
/// the round's units it finished.
pub(super) trait Work: FnMut(u64, Option<usize>) -> u64 {}
impl<F: FnMut(u64, Option<usize>) -> u64> Work for F {}

impl Rounds {
    /// Rounds of `chunks` chunks and `units` units of work each; none has started.
    pub fn new(chunks: usize, units: usize) -> Self {
        Self {
            claim: AtomicU64::new(chunks as u64),
            done: AtomicU64::new(0),
            chunks: chunks as u64,
            units: units as u64,
        }
    }

    /// On the calling thread: start round `round` (1, 2, ...), do chunks of it with the
    /// workers, and return once every unit is done (its writes are then visible here).
    pub fn run(&self, round: u64, work: &mut impl Work) {
        self.done.store(0, Ordering::Relaxed);
        // Release: the workers that claim from this value see everything written before.
        self.claim.store(round << 32, Ordering::Release);
        self.help(work);
        self.finish(round, work);
        let mut spins = 0;
        while self.done.load(Ordering::Acquire) < self.units {
            backoff(&mut spins);
        }
    }

    /// The thread's leftovers of round `round`.
    fn finish(&self, round: u64, work: &mut impl Work) {
        let n = work(round, None);
        // Release: the caller's Acquire load of `done` sees the writes.
        self.done.fetch_add(n, Ordering::Release);
    }

    /// End the run: the workers return from [`serve`](Self::serve).
    pub fn stop(&self) {
        self.claim.store(STOP << 32, Ordering::Release);
    }

    /// On a worker: help with every round until [`stop`](Self::stop).
    pub fn serve(&self, work: &mut impl Work) {
        let mut spins = 0;
        loop {
            let c = self.claim.load(Ordering::Acquire);
            if c >> 32 == STOP {
                return;
            }
            if c & LOW < self.chunks {
                spins = 0;
                // The round help last claimed from: the other rounds may have ended
                // meanwhile, but not that one while this thread's leftovers from it wait.
                let Some(round) = self.help(work) else {
                    return;
                };
                self.finish(round, work);
            } else {
                backoff(&mut spins);
            }
        }
    }

    /// Claim and do chunks until none is left in the current round; the round it found with
    /// none left, or `None` once stopped.
    fn help(&self, work: &mut impl Work) -> Option<u64> {
        loop {
            // Claim only when one seems left, so the counter never runs into the round bits.
            let c = self.claim.load(Ordering::Acquire);
            if c >> 32 == STOP {
                return None;
            }
            if c & LOW >= self.chunks {
                return Some(c >> 32);
            }
            let c = self.claim.fetch_add(1, Ordering::AcqRel);
            if c >> 32 == STOP {
                return None;
            }
            let chunk = c & LOW;
            if chunk >= self.chunks {
                return Some(c >> 32);
            }
            let n = work(c >> 32, Some(chunk as usize));
            // Release: the caller's Acquire load of `done` sees the chunk's writes.
            self.done.fetch_add(n, Ordering::Release);
        }
    }
}

fn backoff(spins: &mut u32) {
    if *spins < SPINS {
        *spins += 1;
        spin_loop();
    } else {
        std::thread::yield_now();
    }
}
