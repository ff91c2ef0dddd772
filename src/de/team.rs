//! Rounds of work shared by the calling thread and workers kept busy for one whole DE run
//! (DE/rand/1/bin with [`super::Problem::shared`]): round 0 costs the initial population, then
//! one round per generation, each split into chunks that any thread may claim (each thread's
//! own first, see [`Rounds`]), so a worker the OS has not scheduled holds up nobody and what a
//! chunk computes never depends on which thread ran it. Between rounds the workers spin (then
//! yield) instead of sleeping: waking a parked thread costs more than a whole generation of the
//! paper's problem.

use std::hint::spin_loop;
use std::sync::atomic::{AtomicU64, Ordering};

/// The round number that tells the workers to return.
const STOP: u64 = u32::MAX as u64;
const LOW: u64 = u32::MAX as u64;
/// Spins before a waiting thread starts yielding its core.
const SPINS: u32 = 1 << 12;

/// One run's rounds. The chunks are cut into one run of consecutive chunks (a segment) per
/// thread; `segments[s]` holds `round << 32 | next chunk` of segment `s`, and `done` the units
/// of the current round finished. A thread claims from its own segment first, then from the
/// others': so each thread mostly keeps the same members from round to round, and their rows
/// and costs stay in its own cache instead of moving to the other core's at every round (with
/// one counter for all chunks, a chunk went to either thread at random). Each counter has a
/// cache line of its own.
pub(super) struct Rounds {
    segments: Vec<Line>,
    done: Line,
    chunks: u64,
    units: u64,
}

#[repr(align(128))]
struct Line(AtomicU64);

/// The work of a round: `work(round, Some(chunk))` does a chunk, `work(round, None)` finishes
/// what the thread's chunks left over once none is left to claim; each returns how many of
/// the round's units it finished.
pub(super) trait Work: FnMut(u64, Option<usize>) -> u64 {}
impl<F: FnMut(u64, Option<usize>) -> u64> Work for F {}

impl Rounds {
    /// Rounds of `chunks` chunks and `units` units of work each, for `threads` threads (the
    /// caller is thread 0); none has started.
    pub fn new(chunks: usize, units: usize, threads: usize) -> Self {
        let n = threads.clamp(1, chunks.max(1));
        let chunks = chunks as u64;
        Self {
            // Each segment past its end: no round has started.
            segments: (0..n)
                .map(|s| Line(AtomicU64::new(first(chunks, s + 1, n))))
                .collect(),
            done: Line(AtomicU64::new(0)),
            chunks,
            units: units as u64,
        }
    }

    /// The chunk after segment `s`.
    fn end(&self, s: usize) -> u64 {
        first(self.chunks, s + 1, self.segments.len())
    }

    /// On the calling thread: start round `round` (0, 1, 2, ...), do chunks of it with the
    /// workers, and return once every unit is done (its writes are then visible here).
    pub fn run(&self, round: u64, work: &mut impl Work) {
        self.done.0.store(0, Ordering::Relaxed);
        let n = self.segments.len();
        for (s, seg) in self.segments.iter().enumerate().rev() {
            // Release: the workers that claim from this value see everything written before.
            seg.0
                .store(round << 32 | first(self.chunks, s, n), Ordering::Release);
        }
        let (_, n) = self.help(0, work);
        self.finish(round, n, work);
        let mut spins = 0;
        while self.done.0.load(Ordering::Acquire) < self.units {
            backoff(&mut spins);
        }
    }

    /// The thread's leftovers of round `round`, then its count of the round's units: those of
    /// its chunks, `n`, and of the leftovers (one count a round: each would move a cache line).
    fn finish(&self, round: u64, n: u64, work: &mut impl Work) {
        let n = n + work(round, None);
        // Release: the caller's Acquire load of `done` sees the writes.
        self.done.0.fetch_add(n, Ordering::Release);
    }

    /// End the run: the workers return from [`serve`](Self::serve).
    pub fn stop(&self) {
        for seg in &self.segments {
            seg.0.store(STOP << 32, Ordering::Release);
        }
    }

    /// On worker `me` (1, 2, ...): help with every round until [`stop`](Self::stop).
    pub fn serve(&self, me: usize, work: &mut impl Work) {
        let Some(own) = self.segments.get(me) else {
            return;
        };
        let end = self.end(me);
        let mut spins = 0;
        loop {
            let c = own.0.load(Ordering::Acquire);
            if c >> 32 == STOP {
                return;
            }
            if c & LOW < end {
                spins = 0;
                // The round help last claimed from: the other rounds may have ended
                // meanwhile, but not that one while this thread's leftovers from it wait.
                let (Some(round), n) = self.help(me, work) else {
                    return;
                };
                self.finish(round, n, work);
            } else {
                backoff(&mut spins);
            }
        }
    }

    /// Claim and do chunks, from segment `me` on, until none is left in the current round:
    /// the round of the last it claimed, or of the last it found none left in (`None` once
    /// stopped), and the units its chunks finished, not yet counted in `done`. Every chunk it
    /// claims is of the same round: the next cannot start before this thread has counted.
    fn help(&self, me: usize, work: &mut impl Work) -> (Option<u64>, u64) {
        let segs = self.segments.len();
        let (mut n, mut round) = (0, None);
        for k in 0..segs {
            let s = (me + k) % segs;
            let (seg, end) = (&self.segments[s].0, self.end(s));
            loop {
                // Claim only when one seems left, so the counter never runs into the round
                // bits.
                let c = seg.load(Ordering::Acquire);
                if c >> 32 == STOP {
                    return (None, n);
                }
                if c & LOW >= end {
                    round = round.or(Some(c >> 32));
                    break;
                }
                let c = seg.fetch_add(1, Ordering::AcqRel);
                if c >> 32 == STOP {
                    return (None, n);
                }
                if c & LOW >= end {
                    round = round.or(Some(c >> 32));
                    break;
                }
                round = Some(c >> 32);
                n += work(c >> 32, Some((c & LOW) as usize));
            }
        }
        (round, n)
    }
}

/// The first chunk of segment `s` of `n` (of `chunks`; `s = n` gives `chunks`).
fn first(chunks: u64, s: usize, n: usize) -> u64 {
    chunks * s as u64 / n as u64
}

fn backoff(spins: &mut u32) {
    if *spins < SPINS {
        *spins += 1;
        spin_loop();
    } else {
        std::thread::yield_now();
    }
}
