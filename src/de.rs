//! Differential Evolution, DE/rand/1/bin (Storn & Price 1997), shaped like argmin's solvers: a
//! parameter struct checked at construction, an injected seeded RNG (same seed, same result), a
//! whole-population cost call, and a [`StopReason`].
//!
//! Each generation builds one trial per target: mutant `v = x_r1 + F (x_r2 - x_r3)` with r1, r2,
//! r3 and the target index mutually distinct, binomial crossover with rate CR and one forced index,
//! evaluates the trials and keeps each trial that is no worse than its target (greedy selection).
//!
//! Randomness of the paper's variant: one number drawn from the injected RNG keys the run; each
//! trial's indices, crossover coins and bounces come from its own wyrand stream keyed by
//! (run key, generation, member). A generation's trials are therefore made, evaluated and
//! selected in chunks in any order and on any number of threads ([`Problem::shared`]: the
//! calling thread and workers kept spinning for the whole run, `team`), with the same result
//! bits. A shared cost may also offer a cheap lower bound ([`SharedCost::lower_bounds`]): a
//! trial bounded above its target's cost loses without being costed, one whose bound is its
//! cost (the bound says so) is selected by it, and the rest are costed together in full SIMD
//! groups (given their bounds, and what each left open, for the cost to finish from:
//! [`SharedCost::costs_after_bounds`]), so the result is the same bits with or without one.
//! jDE and SHADE draw from the injected RNG in order and evaluate whole generations through
//! [`Problem::cost_population`].
//!
//! Bounds: a mutant coordinate outside `[lo, hi]` is "bounced back" to a uniformly random point
//! between the base vector's coordinate and the violated bound (`x_r1 + U(0,1) (lo - x_r1)`), as
//! in Price, Storn & Lampinen, *Differential Evolution* (2005), sec. 4.4. It keeps the trial
//! inside without piling the population on the bound (as clipping does) and without throwing
//! away the base's information (as a uniform re-draw does). On the paper's experiment 1 it gave
//! the smallest worst-case slot error of the three (see the note of issue 2).

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use rand::Rng;
use thiserror::Error;

mod evolve;
mod jde;
mod shade;
mod simd;
mod team;

/// Which DE variant [`minimize`] runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Algorithm {
    /// DE/rand/1/bin with the configured F and CR (the paper; default).
    #[default]
    Paper,
    /// jDE (Brest et al. 2006): DE/rand/1/bin, each member carrying its own F and CR,
    /// re-drawn with probability 0.1 per trial and kept when the trial wins.
    Jde,
    /// SHADE (Tanabe & Fukunaga 2013): current-to-pbest/1/bin with an archive, F and CR drawn
    /// around a success-history memory.
    Shade,
}

/// A box-bounded minimization problem.
pub trait Problem {
    /// Lower and upper bound of every coordinate (equal lengths: the dimension).
    fn bounds(&self) -> (&[f64], &[f64]);

    /// Cost of one candidate.
    fn cost(&mut self, x: &[f64]) -> f64;

    /// Cost of a whole population stored row-major (`out.len()` rows of `dim` numbers). Override
    /// it to share work between candidates or to run them in parallel.
    fn cost_population(&mut self, population: &[f64], out: &mut [f64]) {
        let dim = self.bounds().0.len();
        for (row, o) in population.chunks_exact(dim).zip(out.iter_mut()) {
            *o = self.cost(row);
        }
    }

    /// A cost that several threads may evaluate at once, and how many the problem asks for
    /// (DE/rand/1/bin then runs each generation on that many threads; the result is the same
    /// bits for any count). `None` (the default): every cost through
    /// [`cost_population`](Self::cost_population) on the calling thread.
    fn shared(&self) -> Option<(&dyn SharedCost, usize)> {
        None
    }
}

/// A cost evaluated by several threads at once (see [`Problem::shared`]).
pub trait SharedCost: Sync {
    /// Costs of `rows` (row-major, `out.len()` rows) into `out`, as worker `worker` (below the
    /// thread count of [`Problem::shared`]; one thread at a time per worker index). The same
    /// bits as [`Problem::cost_population`] of the same rows.
    fn cost_rows(&self, worker: usize, rows: &[f64], out: &mut [f64]);

    /// A lower bound of each row's cost into `out`, cheaper to compute than the cost, and
    /// when `open` (as long as `out`) is given, into it 0 where the bound is the cost itself,
    /// bit for bit, else what the bound left open (the problem's own words, for
    /// [`costs_after_bounds`](Self::costs_after_bounds)); or false (the default) when the
    /// problem has none. DE/rand/1/bin then costs only the trials whose bound does not exceed
    /// their target's cost and is not exact: the others lose the selection whatever their
    /// cost, or are selected by the cost the bound gave, so the run is the same bits.
    fn lower_bounds(
        &self,
        _worker: usize,
        _rows: &[f64],
        _out: &mut [f64],
        _open: Option<&mut [u64]>,
    ) -> bool {
        false
    }

    /// The costs of `rows` as [`cost_rows`](Self::cost_rows) gives them (the same bits),
    /// knowing their lower bounds `bounds` and what [`lower_bounds`](Self::lower_bounds) left
    /// open of each, `open` (`u64::MAX` where it was not asked): a problem may compute only
    /// that. By default, [`cost_rows`](Self::cost_rows).
    fn costs_after_bounds(
        &self,
        worker: usize,
        rows: &[f64],
        _bounds: &[f64],
        _open: &[u64],
        out: &mut [f64],
    ) {
        self.cost_rows(worker, rows, out)
    }
}

/// Why a solver run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum StopReason {
    /// All generations ran.
    Generations,
    /// The best cost reached the target.
    Target,
    /// The caller's deadline said stop; the best so far is returned.
    Deadline,
}

impl std::fmt::Display for StopReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            StopReason::Generations => "generations",
            StopReason::Target => "target",
            StopReason::Deadline => "deadline",
        })
    }
}

#[derive(Debug, Error, PartialEq)]
pub enum DeError {
    #[error("population size np = {0} is too small: DE/rand/1 needs at least 4")]
    PopulationTooSmall(usize),
    #[error("mutation factor f = {0} must be finite and in (0, 2]")]
    BadF(f64),
    #[error("crossover rate cr = {0} must be in [0, 1]")]
    BadCr(f64),
    #[error("bounds have different lengths ({0} lower, {1} upper) or are empty")]
    BoundsShape(usize, usize),
    #[error("bound {index} is empty or inverted: lower {lo} > upper {hi}")]
    BadBound { index: usize, lo: f64, hi: f64 },
    #[error("initial member {index} has length {len}, expected {dim}")]
    SeedShape {
        index: usize,
        len: usize,
        dim: usize,
    },
}

/// DE control parameters, checked by [`DeParams::new`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DeParams {
    np: usize,
    f: f64,
    cr: f64,
    generations: usize,
    target_cost: Option<f64>,
    algorithm: Algorithm,
}

impl DeParams {
    /// `np` members, mutation factor `f`, crossover rate `cr`, `generations` generations.
    pub fn new(np: usize, f: f64, cr: f64, generations: usize) -> Result<Self, DeError> {
        if np < 4 {
            return Err(DeError::PopulationTooSmall(np));
        }
        if !(f.is_finite() && f > 0.0 && f <= 2.0) {
            return Err(DeError::BadF(f));
        }
        if !(0.0..=1.0).contains(&cr) {
            return Err(DeError::BadCr(cr));
        }
        Ok(Self {
            np,
            f,
            cr,
            generations,
            target_cost: None,
            algorithm: Algorithm::Paper,
        })
    }

    /// Stop as soon as the best cost is at or below `target`.
    pub fn with_target(mut self, target: Option<f64>) -> Self {
        self.target_cost = target;
        self
    }

    /// Run this variant (default [`Algorithm::Paper`]; `f` and `cr` are then only the
    /// adaptive variants' starting values where they have one).
    pub fn with_algorithm(mut self, algorithm: Algorithm) -> Self {
        self.algorithm = algorithm;
        self
    }

    pub fn algorithm(&self) -> Algorithm {
        self.algorithm
    }

    pub fn np(&self) -> usize {
        self.np
    }
    pub fn generations(&self) -> usize {
        self.generations
    }
}

/// The outcome of a run.
#[derive(Debug, Clone, PartialEq)]
pub struct DeResult {
    pub best: Vec<f64>,
    pub best_cost: f64,
    /// Best cost after each generation; index 0 is the initial population.
    pub history: Vec<f64>,
    pub stop: StopReason,
    /// Number of cost evaluations.
    pub evaluations: usize,
}

/// Minimize `problem` with DE/rand/1/bin.
///
/// `seeds` are initial members (warm start); the rest of the population is uniform in the bounds.
/// Seeds outside the bounds are clipped into them, and NaN coordinates set to the lower bound.
/// `should_stop` is asked once per generation (e.g. a wall-clock deadline kept by the caller:
/// the solver itself never reads a clock).
pub fn minimize<P: Problem + ?Sized, R: Rng + ?Sized>(
    params: &DeParams,
    problem: &mut P,
    rng: &mut R,
    seeds: &[Vec<f64>],
    should_stop: &mut dyn FnMut() -> bool,
) -> Result<DeResult, DeError> {
    let (lo, hi) = problem.bounds();
    let (lo, hi) = (lo.to_vec(), hi.to_vec());
    let dim = lo.len();
    if dim == 0 || hi.len() != dim {
        return Err(DeError::BoundsShape(lo.len(), hi.len()));
    }
    for (index, (&l, &h)) in lo.iter().zip(&hi).enumerate() {
        if !(l.is_finite() && h.is_finite() && l <= h) {
            return Err(DeError::BadBound {
                index,
                lo: l,
                hi: h,
            });
        }
    }
    for (index, s) in seeds.iter().enumerate() {
        if s.len() != dim {
            return Err(DeError::SeedShape {
                index,
                len: s.len(),
                dim,
            });
        }
    }
    let np = params.np;
    let mut pop = vec![0.0; np * dim];
    for (m, row) in pop.chunks_exact_mut(dim).enumerate() {
        match seeds.get(m) {
            Some(seed) => {
                for d in 0..dim {
                    // A NaN coordinate takes the lower bound: the population stays finite.
                    row[d] = if seed[d].is_nan() {
                        lo[d]
                    } else {
                        seed[d].clamp(lo[d], hi[d])
                    };
                }
            }
            None => {
                for d in 0..dim {
                    row[d] = lo[d] + rng.random::<f64>() * (hi[d] - lo[d]);
                }
            }
        }
    }
    let mut cost = vec![0.0; np];
    // DE/rand/1/bin costs the initial population itself (with its workers, if it has any).
    if params.algorithm != Algorithm::Paper {
        problem.cost_population(&pop, &mut cost);
    }
    let start = Start {
        lo,
        hi,
        dim,
        pop,
        cost,
        evaluations: np,
    };
    match params.algorithm {
        Algorithm::Paper => Ok(rand1bin(params, problem, rng, start, should_stop)),
        Algorithm::Jde => Ok(jde::run(params, problem, rng, start, should_stop)),
        Algorithm::Shade => Ok(shade::run(params, problem, rng, start, should_stop)),
    }
}

/// The checked bounds and the initial population with its costs (for DE/rand/1/bin, which
/// costs them itself, zeros).
struct Start {
    lo: Vec<f64>,
    hi: Vec<f64>,
    dim: usize,
    pop: Vec<f64>,
    cost: Vec<f64>,
    evaluations: usize,
}

/// A trial's stream, r1, r2, r3 and forced coordinate (see [`Generations::picks`]).
type Pick = (TrialStream, usize, usize, usize, usize);

/// Rows generated, evaluated and selected together: one SIMD lane group of the formation cost
/// ([`crate::model::lanes::LANES`]), and the unit of work a thread claims.
const CHUNK: usize = 8;

/// The SplitMix64 finalizer (Steele, Lea & Flood, "Fast splittable pseudorandom number
/// generators", OOPSLA 2014; the constants are Vigna's): a bijection of `u64` whose outputs
/// for consecutive inputs pass BigCrush.
#[inline(always)]
fn mix64(z: u64) -> u64 {
    let z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    let z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// The random numbers of one trial: the wyrand generator (Wang Yi's wyhash family; passes
/// BigCrush and PractRand), whose `k`-th output is a function of its seed and `k` alone, from a
/// seed that SplitMix64 mixes out of (run key, generation, member). So any thread can make any
/// trial and the run's result does not depend on which did, or on how many there are.
#[derive(Clone, Copy)]
struct TrialStream(u64);

impl TrialStream {
    const P0: u64 = 0xa076_1d64_78bd_642f;
    const P1: u64 = 0xe703_7ed1_a0b4_28db;

    #[inline(always)]
    fn new(key: u64, generation: u64, member: usize) -> Self {
        Self(mix64(key ^ mix64((generation << 32) ^ member as u64)))
    }

    /// Output `k` (0, 1, ...).
    #[inline(always)]
    fn word(self, k: u64) -> u64 {
        let s = self.0.wrapping_add((k + 1).wrapping_mul(Self::P0));
        let t = u128::from(s) * u128::from(s ^ Self::P1);
        (t as u64) ^ ((t >> 64) as u64)
    }
}

/// An index in `0..n` from 32 random bits (Lemire's multiply-shift; bias below `n / 2^32`).
#[inline(always)]
fn below(bits: u64, n: usize) -> usize {
    (((bits & 0xffff_ffff) * n as u64) >> 32) as usize
}

/// Ask for the cache lines of `row` (a hint: it changes no value): those of its first, middle
/// and last numbers, which are all its lines when it is at most two [`SPAN`]s long (the
/// paper's problem), and a start on longer rows.
#[inline(always)]
fn prefetch(row: &[f64]) {
    #[cfg(target_arch = "x86_64")]
    if let (Some(first), Some(last)) = (row.first(), row.last()) {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        for x in [first, &row[row.len() / 2], last] {
            // SAFETY: a prefetch of a valid address; it reads nothing architecturally.
            unsafe { _mm_prefetch::<_MM_HINT_T0>((x as *const f64).cast::<i8>()) };
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = row;
}

/// `a` if `m`, else `b`, by a conditional move of the bits (LLVM turns a select of floats
/// into a branch, mispredicted half the time on these coin flips).
#[inline(always)]
fn pick(m: bool, a: f64, b: f64) -> f64 {
    f64::from_bits(std::hint::select_unpredictable(m, a.to_bits(), b.to_bits()))
}

/// `a.max(b)` as one instruction, for numbers that are never NaN (the bounds are checked
/// finite and the population is kept finite); equal operands (+0 and -0) give `a`, as
/// `f64::max` does here.
#[inline(always)]
fn max(a: f64, b: f64) -> f64 {
    if b > a {
        b
    } else {
        a
    }
}

/// `a.min(b)`, as [`max`].
#[inline(always)]
fn min(a: f64, b: f64) -> f64 {
    if b < a {
        b
    } else {
        a
    }
}

/// Coordinates of one trial made together (one vector of the AVX-512 build); the population's
/// rows are padded to whole spans.
const SPAN: usize = 8;

/// Rounds between tries of a lower bound that stopped paying (see
/// [`Generations::review_bound`]).
const PROBE: usize = 8;

/// A lower bound of a chunk's trials (see [`SharedCost::lower_bounds`]): `bound(rows, out,
/// open)`, false when there is none.
trait Bound: FnMut(&[f64], &mut [f64], Option<&mut [u64]>) -> bool {}
impl<F: FnMut(&[f64], &mut [f64], Option<&mut [u64]>) -> bool> Bound for F {}

/// What a lower bound gave rows that still need their costs: their bounds and what each left
/// open (see [`SharedCost::costs_after_bounds`]).
type After<'a> = Option<(&'a [f64], &'a [u64])>;

/// The costs of rows: `eval(rows, after, out)` (see [`SharedCost::cost_rows`]).
trait Eval: FnMut(&[f64], After, &mut [f64]) {}
impl<F: FnMut(&[f64], After, &mut [f64])> Eval for F {}

/// [`Eval`] by a shared cost, as worker `worker`.
fn shared_eval(cost: &dyn SharedCost, worker: usize) -> impl Eval + '_ {
    move |rows: &[f64], after: After, out: &mut [f64]| match after {
        Some((bounds, open)) => cost.costs_after_bounds(worker, rows, bounds, open, out),
        None => cost.cost_rows(worker, rows, out),
    }
}

/// Trials whose lower bound did not decide their selection, waiting to be costed together,
/// and what it did in the thread's chunks of the round so far.
struct Pending {
    members: [usize; CHUNK],
    /// [`CHUNK`] rows of `dim`.
    rows: Vec<f64>,
    /// Their lower bounds, and what each left open.
    bounds: [f64; CHUNK],
    open: [u64; CHUNK],
    count: usize,
    tally: Tally,
}

/// What a lower bound did with a round's trials.
#[derive(Debug, Clone, Copy, Default)]
struct Tally {
    /// Decided: rejected, or given the cost of.
    decided: u64,
    /// Not rejected.
    survived: u64,
    /// Given the cost of (exact).
    exact: u64,
}

impl Tally {
    fn add(&mut self, o: Tally) {
        self.decided += o.decided;
        self.survived += o.survived;
        self.exact += o.exact;
    }
}

impl Pending {
    fn new(dim: usize) -> Self {
        Self {
            members: [0; CHUNK],
            rows: vec![0.0; CHUNK * dim],
            bounds: [0.0; CHUNK],
            open: [0; CHUNK],
            count: 0,
            tally: Tally::default(),
        }
    }
}

/// The population and costs of two generations (the one read, the one written, by round
/// parity) as bits, so that several threads may fill disjoint rows without locks; a round's
/// rows are read only after the round is over.
struct Generations {
    /// Bounds, padded with zeros to `stride`.
    lo: Vec<f64>,
    hi: Vec<f64>,
    dim: usize,
    /// Row length of `pop`: `dim` padded with zeros to whole [`SPAN`]s.
    stride: usize,
    np: usize,
    f: f64,
    /// Crossover when the 32 random bits are below this (`cr * 2^32`).
    cr_below: u64,
    key: u64,
    /// The build that makes the trials (the same bits in each).
    build: simd::Build,
    /// Per span of a row, `(k + 1) * P0` for the eight words `k` of a trial's stream that
    /// make its coins and bounces (see [`simd::trials_avx512`]).
    keys: Vec<[u64; SPAN]>,
    pop: [Vec<AtomicU64>; 2],
    cost: [Vec<AtomicU64>; 2],
    /// Per member, by chunk: whether the last round's selection took its trial (then the
    /// generation the next round writes holds an older member; see [`Self::select`]).
    /// Written in a round by the thread that selects the member, read in the next.
    changed: Vec<Flags>,
    /// Whether this round judges trials by the cost's lower bound, and how many it decided
    /// (see [`Self::review_bound`]).
    bound: BoundUse,
}

/// The flags of one chunk's members, on a cache line of their own: each chunk's are written
/// by the thread that does it.
#[repr(align(128))]
struct Flags([AtomicBool; CHUNK]);

/// Written by every thread while the rest of [`Generations`] is only read: on a cache line of
/// its own (beside the numbers every trial reads, it made two threads 8 % slower).
#[repr(align(128))]
struct BoundUse {
    on: AtomicBool,
    /// Whether the bound is asked where it is the cost.
    exact: AtomicBool,
    decided: AtomicU64,
    survived: AtomicU64,
    exact_count: AtomicU64,
}

impl Generations {
    /// Generation 0: `pop` (rows of `lo.len()`) at costs `cost`, for a run of `params` whose
    /// trials are keyed by `key`.
    fn new(params: &DeParams, lo: &[f64], hi: &[f64], pop: &[f64], cost: &[f64], key: u64) -> Self {
        let dim = lo.len();
        let stride = dim.next_multiple_of(SPAN);
        let padded = |v: &[f64]| -> Vec<f64> {
            v.chunks_exact(dim)
                .flat_map(|row| {
                    row.iter()
                        .copied()
                        .chain(std::iter::repeat_n(0.0, stride - dim))
                })
                .collect()
        };
        let atomics = |v: &[f64]| -> Vec<AtomicU64> {
            v.iter().map(|x| AtomicU64::new(x.to_bits())).collect()
        };
        // Word k of a trial's stream holds coins (k = 2 + d / 2) or bounces (k = 2 + half +
        // d / 2) of coordinates d and d + 1: a span's four of each.
        let half = dim.div_ceil(2) as u64;
        let keys = (0..stride / SPAN)
            .map(|span| {
                std::array::from_fn(|j| {
                    let (j, base) = (j as u64 % 4, if j < 4 { 2 } else { 2 + half });
                    let k = base + (span * SPAN / 2) as u64 + j;
                    (k + 1).wrapping_mul(TrialStream::P0)
                })
            })
            .collect();
        Self {
            lo: padded(lo),
            hi: padded(hi),
            dim,
            stride,
            np: params.np,
            f: params.f,
            cr_below: (params.cr * 4_294_967_296.0) as u64,
            key,
            build: simd::Build::detect(),
            keys,
            pop: [atomics(&padded(pop)), atomics(&padded(pop))],
            cost: [atomics(cost), atomics(cost)],
            changed: (0..params.np.div_ceil(CHUNK))
                .map(|_| Flags(std::array::from_fn(|_| AtomicBool::new(false))))
                .collect(),
            bound: BoundUse {
                on: AtomicBool::new(true),
                exact: AtomicBool::new(true),
                decided: AtomicU64::new(0),
                survived: AtomicU64::new(0),
                exact_count: AtomicU64::new(0),
            },
        }
    }

    #[inline(always)]
    fn load(v: &AtomicU64) -> f64 {
        f64::from_bits(v.load(Ordering::Relaxed))
    }

    /// The population of generation `round` as numbers. Only for the generation a round
    /// reads: nobody writes it during the round.
    fn view(&self, round: usize) -> &[f64] {
        let v = &self.pop[round % 2];
        // SAFETY: `AtomicU64` has the size and alignment of `u64`, and so of `f64`. Rows of
        // generation g are written only in round g (selection writes the round's own
        // generation) and read in round g + 1, after the round's end has been synchronized
        // (team::Rounds: the workers' Release increments of `done`, the caller's Acquire
        // loads, then its Release store of the next round that the workers Acquire), so
        // these non-atomic reads never race with a write.
        unsafe { std::slice::from_raw_parts(v.as_ptr().cast::<f64>(), v.len()) }
    }

    /// The random picks of the trials of `count` members from `first` in round `round`, which
    /// reads `src` (generation `round - 1`): each trial's stream, its r1, r2, r3 and the
    /// coordinate that crosses whatever its coin. The four rows each mixes are prefetched:
    /// with several threads half of them were just written by another core, and their loads
    /// then overlap instead of waiting one trial at a time.
    #[inline(always)]
    fn picks(&self, round: u64, first: usize, count: usize, src: &[f64]) -> [Pick; CHUNK] {
        let (np, dim, stride) = (self.np, self.dim, self.stride);
        let mut picks = [(TrialStream(0), 0, 0, 0, 0); CHUNK];
        for (l, p) in picks.iter_mut().enumerate().take(count) {
            let member = first + l;
            let s = TrialStream::new(self.key, round, member);
            let (w0, w1) = (s.word(0), s.word(1));
            // r1, r2, r3 uniform among the others, distinct: each drawn from what is left and
            // mapped past the excluded indices in increasing order.
            let mut r1 = below(w0 >> 32, np - 1);
            r1 += (r1 >= member) as usize;
            let (a, b) = (member.min(r1), member.max(r1));
            let mut r2 = below(w0, np - 2);
            r2 += (r2 >= a) as usize;
            r2 += (r2 >= b) as usize;
            let (mut e0, mut e1, mut e2) = (a, b, r2);
            if e2 < e1 {
                (e1, e2) = (e2, e1);
                if e1 < e0 {
                    (e0, e1) = (e1, e0);
                }
            }
            let mut r3 = below(w1 >> 32, np - 3);
            r3 += (r3 >= e0) as usize;
            r3 += (r3 >= e1) as usize;
            r3 += (r3 >= e2) as usize;
            *p = (s, r1, r2, r3, below(w1, dim));
            for m in [member, r1, r2, r3] {
                prefetch(&src[m * stride..][..stride]);
            }
        }
        picks
    }

    /// The trials of `count` members from `first` in round `round` (which reads generation
    /// `round - 1`) into `out` (rows of `dim`): each trial's picks, then its coordinates
    /// [`SPAN`] at a time from the four padded rows it mixes (the loop over a span is what
    /// vectorizes). The vector builds of [`simd`] make the same bits.
    fn trials(&self, round: u64, first: usize, count: usize, out: &mut [f64]) {
        let (dim, stride) = (self.dim, self.stride);
        let src = self.view(round as usize + 1);
        let half = dim.div_ceil(2);
        let picks = self.picks(round, first, count, src);
        for (l, row) in out.chunks_exact_mut(dim).take(count).enumerate() {
            let (s, r1, r2, r3, forced) = picks[l];
            let member = first + l;
            let rows = [member, r1, r2, r3].map(|m| &src[m * stride..][..stride]);
            for d0 in (0..dim).step_by(SPAN) {
                // 32 bits a number: word 2 + d / 2 holds the crossover coins of coordinates d
                // and d + 1 (d even; the low half is d's), word 2 + half + d / 2 their bounces.
                let (mut coins, mut bounces) = ([0u32; SPAN], [0u32; SPAN]);
                for j in 0..SPAN / 2 {
                    let k = d0 / 2 + j;
                    if k < half {
                        let (c, b) = (s.word(2 + k as u64), s.word((2 + half + k) as u64));
                        (coins[2 * j], coins[2 * j + 1]) = (c as u32, (c >> 32) as u32);
                        (bounces[2 * j], bounces[2 * j + 1]) = (b as u32, (b >> 32) as u32);
                    }
                }
                let part = |r: &[f64]| -> [f64; SPAN] {
                    r[d0..d0 + SPAN]
                        .try_into()
                        .expect("rows are padded to whole spans")
                };
                let (t0, t1, t2, t3) = (part(rows[0]), part(rows[1]), part(rows[2]), part(rows[3]));
                let (lo, hi) = (part(&self.lo), part(&self.hi));
                let span = Span {
                    t: [&t0, &t1, &t2, &t3],
                    lo: &lo,
                    hi: &hi,
                    coins: &coins,
                    bounces: &bounces,
                    forced: forced.wrapping_sub(d0),
                    f: self.f,
                    cr_below: self.cr_below,
                };
                let v = mix_span(&span);
                for (o, x) in row[d0..].iter_mut().zip(v) {
                    *o = x;
                }
            }
        }
    }

    /// Round 0, with workers: the initial costs of chunk `chunk`'s members, by `eval`, into
    /// both generations' costs (the members are in both). `rows` holds [`CHUNK`] rows.
    fn initial(&self, chunk: usize, rows: &mut [f64], eval: &mut impl Eval) -> u64 {
        let (dim, first) = (self.dim, chunk * CHUNK);
        let count = CHUNK.min(self.np - first);
        let src = self.view(0);
        for (k, row) in rows.chunks_exact_mut(dim).take(count).enumerate() {
            row.copy_from_slice(&src[(first + k) * self.stride..][..dim]);
        }
        let mut costs = [0.0; CHUNK];
        eval(&rows[..count * dim], None, &mut costs[..count]);
        for (k, c) in costs[..count].iter().enumerate() {
            for cost in &self.cost {
                cost[first + k].store(c.to_bits(), Ordering::Relaxed);
            }
        }
        count as u64
    }

    /// Round `round`'s chunk `chunk`: its trials and their selection into the generation it
    /// writes. With a lower bound from `bound` (see [`SharedCost::lower_bounds`]), trials
    /// bounded above their target's cost lose at once, those whose bound is exact are
    /// selected by it, and the others wait in `pending` for their cost by `eval`, [`CHUNK`] at
    /// a time (a full SIMD group, [`Self::flush`] for the rest); without one, every trial is
    /// costed. Returns how many members were selected.
    /// `trials` holds [`CHUNK`] rows.
    fn chunk(
        &self,
        round: u64,
        chunk: usize,
        trials: &mut [f64],
        pending: &mut Pending,
        eval: &mut impl Eval,
        bound: &mut impl Bound,
    ) -> u64 {
        let dim = self.dim;
        let first = chunk * CHUNK;
        let count = CHUNK.min(self.np - first);
        simd::trials(self, round, first, count, trials);
        let trials = &trials[..count * dim];
        let mut values = [0.0; CHUNK];
        let mut open = [u64::MAX; CHUNK];
        let on = self.bound.on.load(Ordering::Relaxed);
        let ask = self.bound.exact.load(Ordering::Relaxed);
        if !on
            || !bound(
                trials,
                &mut values[..count],
                ask.then_some(&mut open[..count]),
            )
        {
            eval(trials, None, &mut values[..count]);
            for (k, (row, &c)) in trials.chunks_exact(dim).zip(&values).enumerate() {
                self.select(round, first + k, row, c);
            }
            return count as u64;
        }
        let src = (round as usize + 1) % 2;
        let mut selected = 0;
        let mut tally = Tally::default();
        for (k, (row, &b)) in trials.chunks_exact(dim).zip(&values).enumerate() {
            let i = first + k;
            let rejected = b > Self::load(&self.cost[src][i]);
            let exact = open[k] == 0;
            tally.survived += !rejected as u64;
            tally.exact += (!rejected && exact) as u64;
            if rejected || exact {
                // Decided by the bound: the trial loses (`b` is above the target's cost), or
                // `b` is its cost.
                self.select(round, i, row, b);
                selected += 1;
                tally.decided += 1;
            } else {
                pending.rows[pending.count * dim..][..dim].copy_from_slice(row);
                pending.members[pending.count] = i;
                pending.bounds[pending.count] = b;
                pending.open[pending.count] = open[k];
                pending.count += 1;
                if pending.count == CHUNK {
                    selected += self.flush(round, pending, eval);
                }
            }
        }
        pending.tally.add(tally);
        selected
    }

    /// The end of a thread's part of round `round`: its waiting trials costed and selected
    /// (returns how many), its tally added to the round's (once a round: each addition
    /// moves a cache line between the threads).
    fn finish(&self, round: u64, pending: &mut Pending, eval: &mut impl Eval) -> u64 {
        let n = self.flush(round, pending, eval);
        let t = std::mem::take(&mut pending.tally);
        if t.decided + t.survived > 0 {
            let b = &self.bound;
            b.decided.fetch_add(t.decided, Ordering::Relaxed);
            b.survived.fetch_add(t.survived, Ordering::Relaxed);
            b.exact_count.fetch_add(t.exact, Ordering::Relaxed);
        }
        n
    }

    /// Between rounds (after round `round`): go on judging by the lower bound while it
    /// decides at least half the trials, below which computing it costs more than it saves
    /// (N = 50 at p = 3 was slower with it), and try it again every [`PROBE`] rounds. The
    /// same for asking it where it is the cost, while it is for at least a quarter of the
    /// trials it does not reject (in fleets of 50 and 100 it almost never was, and asking
    /// made the solve 4 to 9 % slower). Either way the selections are the same.
    fn review_bound(&self, round: usize) {
        let b = &self.bound;
        let decided = b.decided.swap(0, Ordering::Relaxed);
        let survived = b.survived.swap(0, Ordering::Relaxed);
        let exact = b.exact_count.swap(0, Ordering::Relaxed);
        let probe = round.is_multiple_of(PROBE);
        let on = b.on.load(Ordering::Relaxed);
        let ask = b.exact.load(Ordering::Relaxed);
        b.exact.store(
            if on && ask {
                4 * exact >= survived
            } else {
                probe
            },
            Ordering::Relaxed,
        );
        b.on.store(
            if on {
                2 * decided >= self.np as u64
            } else {
                probe
            },
            Ordering::Relaxed,
        );
    }

    /// Cost the trials waiting in `pending` and select them; returns how many.
    fn flush(&self, round: u64, pending: &mut Pending, eval: &mut impl Eval) -> u64 {
        let (n, dim) = (pending.count, self.dim);
        if n == 0 {
            return 0;
        }
        let mut costs = [0.0; CHUNK];
        let after = Some((&pending.bounds[..n], &pending.open[..n]));
        eval(&pending.rows[..n * dim], after, &mut costs[..n]);
        let rows = pending.rows.chunks_exact(dim);
        for ((row, &i), &c) in rows.zip(&pending.members[..n]).zip(&costs[..n]) {
            self.select(round, i, row, c);
        }
        pending.count = 0;
        n as u64
    }

    /// Member `i` of the generation round `round` writes: `trial` at cost `c` if that is no
    /// worse than the target's, else the target. The generation written holds the member of
    /// two generations back, which is the target unless the target won its own selection
    /// last round: most members lose most rounds and are not written at all (with two
    /// threads, each write of a row the other core has read takes its cache line back).
    #[inline(always)]
    fn select(&self, round: u64, i: usize, trial: &[f64], c: f64) {
        let dim = self.dim;
        let (src, dst) = ((round as usize + 1) % 2, round as usize % 2);
        let old = Self::load(&self.cost[src][i]);
        // NaN costs never win: `<=` is false for NaN.
        let win = c <= old || old.is_nan();
        let to = &self.pop[dst][i * self.stride..][..dim];
        if win {
            for (t, o) in trial.iter().zip(to) {
                o.store(t.to_bits(), Ordering::Relaxed);
            }
            self.cost[dst][i].store(c.to_bits(), Ordering::Relaxed);
        } else if self.changed[i / CHUNK].0[i % CHUNK].load(Ordering::Relaxed) {
            let from = &self.pop[src][i * self.stride..][..dim];
            for (f, o) in from.iter().zip(to) {
                o.store(f.load(Ordering::Relaxed), Ordering::Relaxed);
            }
            self.cost[dst][i].store(old.to_bits(), Ordering::Relaxed);
        }
        self.changed[i / CHUNK].0[i % CHUNK].store(win, Ordering::Relaxed);
    }

    /// Cost of member `i` of generation `round` (0 = the initial population).
    fn cost(&self, round: usize, i: usize) -> f64 {
        Self::load(&self.cost[round % 2][i])
    }

    /// The best member of generation `round` (between rounds, while the workers wait: read
    /// in place, not copied).
    fn best(&self, round: usize) -> usize {
        argmin(self.cost[round % 2].iter().map(Self::load))
    }

    fn member(&self, round: usize, i: usize) -> Vec<f64> {
        self.pop[round % 2][i * self.stride..][..self.dim]
            .iter()
            .map(Self::load)
            .collect()
    }
}

/// What one span of a trial is made from: the spans of its target `t[0]`, base `t[1]` and
/// difference `t[2] - t[3]`, the bounds, the crossover coins and bounces; coordinate `forced`
/// of the span (if it is in it) crosses whatever its coin; `f` is F, `cr_below` CR times 2^32.
struct Span<'a> {
    t: [&'a [f64; SPAN]; 4],
    lo: &'a [f64; SPAN],
    hi: &'a [f64; SPAN],
    coins: &'a [u32; SPAN],
    bounces: &'a [u32; SPAN],
    forced: usize,
    f: f64,
    cr_below: u64,
}

/// One span of a trial.
#[inline(always)]
fn mix_span(s: &Span) -> [f64; SPAN] {
    let Span {
        t: [t0, t1, t2, t3],
        lo,
        hi,
        coins,
        bounces,
        forced,
        f,
        cr_below,
    } = *s;
    let mut v = [0.0; SPAN];
    for j in 0..SPAN {
        // Every coordinate's mutant and bounce are computed and the crossover only
        // selects: branches on these coin flips would be mispredicted half the time.
        let cross = (j == forced) | (u64::from(coins[j]) < cr_below);
        let base = t1[j];
        let m = base + f * (t2[j] - t3[j]);
        // Bounce back from the violated bound, with min/max and arithmetic only:
        // `bound` is the bound or, inside, `m` itself, and the step from the base
        // then `u` or 1 (a mutant inside stays, within an ulp, and the last clamp
        // keeps that ulp inside too).
        let bound = min(max(m, lo[j]), hi[j]);
        let u = max(
            // A uniform [0, 1): steps of 2^-32 of the span bounced into.
            f64::from(bounces[j]) * (1.0 / 4_294_967_296.0),
            f64::from(u8::from(bound == m)),
        );
        let m = min(max(base + u * (bound - base), lo[j]), hi[j]);
        v[j] = pick(cross, m, t0[j]);
    }
    v
}

/// The paper's DE/rand/1/bin from the initial population. Each trial's random numbers come
/// from its own stream ([`TrialStream`]) keyed by one number drawn from `rng`, and the
/// generation's trials are made, evaluated and selected in chunks: on the calling thread
/// alone, or with workers when the problem is [`Problem::shared`] with more than one thread.
/// The result is the same bits either way.
fn rand1bin<P: Problem + ?Sized, R: Rng + ?Sized>(
    params: &DeParams,
    problem: &mut P,
    rng: &mut R,
    start: Start,
    should_stop: &mut dyn FnMut() -> bool,
) -> DeResult {
    let Start {
        lo,
        hi,
        dim,
        pop,
        mut cost,
        mut evaluations,
    } = start;
    let np = params.np;
    let threads = problem.shared().map(|(_, t)| t).filter(|&t| t > 1);
    let pool = threads.and_then(|t| crate::pool::workers(t - 1));
    // With workers, they cost the initial population with this thread as round 0, so that
    // the one that has to wake up does it while this thread works (through the cost's own
    // pool scope, that waited for the sleeping worker and took twice as long as this thread
    // alone).
    if pool.is_none() {
        problem.cost_population(&pop, &mut cost);
    }
    let g = Generations::new(params, &lo, &hi, &pop, &cost, rng.next_u64());
    let chunks = np.div_ceil(CHUNK);
    let mut best = 0;
    let mut history = Vec::with_capacity(params.generations + 1);
    if pool.is_none() {
        best = g.best(0);
        history.push(g.cost(0, best));
    }
    let mut stop = StopReason::Generations;
    let mut round = 0;
    // Between rounds: the best so far, and whether to go on (if not for a target or a
    // deadline, `stop` says so).
    let mut next = |round: usize, best: &mut usize, history: &mut Vec<f64>| -> bool {
        if round > 0 {
            g.review_bound(round);
            *best = g.best(round);
            history.push(g.cost(round, *best));
        }
        let b = history[history.len() - 1];
        if round == params.generations {
            return false;
        }
        if params.target_cost.is_some_and(|t| b <= t) {
            stop = StopReason::Target;
        } else if should_stop() {
            stop = StopReason::Deadline;
        }
        stop == StopReason::Generations
    };
    let shared = problem.shared().filter(|(_, t)| *t > 1);
    let ran = match (shared, pool) {
        (Some((cost_fn, threads)), Some(pool)) => {
            let rounds = team::Rounds::new(chunks, np, threads.min(chunks));
            let g = &g;
            let rounds = &rounds;
            pool.in_place_scope(|scope| {
                for worker in 1..threads.min(chunks) {
                    scope.spawn(move |_| {
                        let mut trials = vec![0.0; CHUNK * dim];
                        let mut pending = Pending::new(dim);
                        let mut eval = shared_eval(cost_fn, worker);
                        let mut bound =
                            |rows: &[f64], out: &mut [f64], open: Option<&mut [u64]>| {
                                cost_fn.lower_bounds(worker, rows, out, open)
                            };
                        rounds.serve(worker, &mut |r, c| match c {
                            Some(c) if r == 0 => g.initial(c, &mut trials, &mut eval),
                            Some(c) => {
                                g.chunk(r, c, &mut trials, &mut pending, &mut eval, &mut bound)
                            }
                            None => g.finish(r, &mut pending, &mut eval),
                        });
                    });
                }
                let mut trials = vec![0.0; CHUNK * dim];
                let mut pending = Pending::new(dim);
                let mut eval = shared_eval(cost_fn, 0);
                let mut bound = |rows: &[f64], out: &mut [f64], open: Option<&mut [u64]>| {
                    cost_fn.lower_bounds(0, rows, out, open)
                };
                let mut work = |r, c| match c {
                    Some(c) if r == 0 => g.initial(c, &mut trials, &mut eval),
                    Some(c) => g.chunk(r, c, &mut trials, &mut pending, &mut eval, &mut bound),
                    None => g.finish(r, &mut pending, &mut eval),
                };
                rounds.run(0, &mut work);
                best = g.best(0);
                history.push(g.cost(0, best));
                while next(round, &mut best, &mut history) {
                    round += 1;
                    rounds.run(round as u64, &mut work);
                    evaluations += np;
                }
                rounds.stop();
            });
            true
        }
        _ => false,
    };
    if !ran {
        let mut trials = vec![0.0; CHUNK * dim];
        let mut pending = Pending::new(dim);
        // A shared cost on this thread alone (for its lower bound), else the problem's own.
        let mut one = |mut eval: &mut dyn Eval, mut bound: &mut dyn Bound| {
            while next(round, &mut best, &mut history) {
                round += 1;
                for c in 0..chunks {
                    let r = round as u64;
                    g.chunk(r, c, &mut trials, &mut pending, &mut eval, &mut bound);
                }
                g.finish(round as u64, &mut pending, &mut eval);
                evaluations += np;
            }
        };
        match problem.shared() {
            Some((cost_fn, _)) => one(&mut shared_eval(cost_fn, 0), &mut |rows, out, open| {
                cost_fn.lower_bounds(0, rows, out, open)
            }),
            None => {
                let mut no_bound = |_: &[f64], _: &mut [f64], _: Option<&mut [u64]>| false;
                one(
                    &mut |rows: &[f64], _: After, out: &mut [f64]| {
                        problem.cost_population(rows, out)
                    },
                    &mut no_bound,
                )
            }
        }
    }
    let best_cost = history[history.len() - 1];
    if stop == StopReason::Generations && params.target_cost.is_some_and(|t| best_cost <= t) {
        stop = StopReason::Target;
    }
    DeResult {
        best: g.member(round, best),
        best_cost,
        history,
        stop,
        evaluations,
    }
}

/// Index of the smallest cost, NaN treated as worst.
fn argmin(cost: impl IntoIterator<Item = f64>) -> usize {
    let mut cost = cost.into_iter().enumerate();
    let Some((mut best, mut b)) = cost.next() else {
        return 0;
    };
    for (i, c) in cost {
        if c < b || b.is_nan() {
            (best, b) = (i, c);
        }
    }
    best
}

/// Three indices in `0..np`, distinct from each other and from `i` (needs np >= 4).
fn distinct_three<R: Rng + ?Sized>(rng: &mut R, np: usize, i: usize) -> (usize, usize, usize) {
    let pick = |rng: &mut R, not: &[usize]| loop {
        let r = rng.random_range(0..np);
        if !not.contains(&r) {
            return r;
        }
    };
    let r1 = pick(rng, &[i]);
    let r2 = pick(rng, &[i, r1]);
    let r3 = pick(rng, &[i, r1, r2]);
    (r1, r2, r3)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use std::sync::atomic::AtomicUsize;

    struct Sphere {
        lo: Vec<f64>,
        hi: Vec<f64>,
        centre: Vec<f64>,
    }
    impl Problem for Sphere {
        fn bounds(&self) -> (&[f64], &[f64]) {
            (&self.lo, &self.hi)
        }
        fn cost(&mut self, x: &[f64]) -> f64 {
            x.iter()
                .zip(&self.centre)
                .map(|(a, c)| (a - c) * (a - c))
                .sum()
        }
    }

    struct Rosenbrock {
        lo: Vec<f64>,
        hi: Vec<f64>,
    }
    impl Problem for Rosenbrock {
        fn bounds(&self) -> (&[f64], &[f64]) {
            (&self.lo, &self.hi)
        }
        fn cost(&mut self, x: &[f64]) -> f64 {
            x.windows(2)
                .map(|w| 100.0 * (w[1] - w[0] * w[0]).powi(2) + (1.0 - w[0]).powi(2))
                .sum()
        }
    }

    fn never() -> impl FnMut() -> bool {
        || false
    }

    #[test]
    fn sphere_optimum_found() {
        let mut p = Sphere {
            lo: vec![-5.0; 6],
            hi: vec![5.0; 6],
            centre: vec![1.0, -2.0, 0.5, 3.0, -4.0, 0.0],
        };
        let params = DeParams::new(40, 0.7, 0.9, 400).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let r = minimize(&params, &mut p, &mut rng, &[], &mut never()).unwrap();
        assert!(r.best_cost < 1e-10, "{r:?}");
        for (b, c) in r.best.iter().zip(&p.centre) {
            assert!((b - c).abs() < 1e-5);
        }
        assert_eq!(r.stop, StopReason::Generations);
        assert_eq!(r.history.len(), 401);
        assert!(
            r.history.windows(2).all(|w| w[1] <= w[0]),
            "best never gets worse"
        );
    }

    #[test]
    fn rosenbrock_optimum_found() {
        let mut p = Rosenbrock {
            lo: vec![-2.0; 4],
            hi: vec![2.0; 4],
        };
        let params = DeParams::new(60, 0.8, 0.9, 1500).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let r = minimize(&params, &mut p, &mut rng, &[], &mut never()).unwrap();
        assert!(r.best_cost < 1e-6, "{r:?}");
        for b in &r.best {
            assert!((b - 1.0).abs() < 1e-2, "{r:?}");
        }
    }

    #[test]
    fn optimum_on_the_bound_is_reached() {
        // The sphere's centre lies outside the box: the optimum is the corner.
        let mut p = Sphere {
            lo: vec![0.0; 3],
            hi: vec![1.0; 3],
            centre: vec![2.0, -1.0, 0.5],
        };
        let params = DeParams::new(20, 0.9, 0.5, 300).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let r = minimize(&params, &mut p, &mut rng, &[], &mut never()).unwrap();
        assert!(
            (r.best[0] - 1.0).abs() < 1e-6 && r.best[1].abs() < 1e-6,
            "{r:?}"
        );
        assert!(r.best.iter().zip(&p.lo).all(|(b, l)| b >= l));
    }

    #[test]
    fn same_seed_same_result() {
        let run = |seed| {
            let mut p = Rosenbrock {
                lo: vec![-2.0; 3],
                hi: vec![2.0; 3],
            };
            let params = DeParams::new(10, 0.9, 0.5, 50).unwrap();
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            minimize(&params, &mut p, &mut rng, &[], &mut never()).unwrap()
        };
        let (a, b, c) = (run(9), run(9), run(10));
        assert_eq!(
            a.best.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
            b.best.iter().map(|x| x.to_bits()).collect::<Vec<_>>()
        );
        assert_eq!(a.history, b.history);
        assert_ne!(a.best, c.best);
    }

    #[test]
    fn target_and_deadline_stop() {
        let mut p = Sphere {
            lo: vec![-5.0; 2],
            hi: vec![5.0; 2],
            centre: vec![0.0; 2],
        };
        let params = DeParams::new(20, 0.9, 0.5, 10_000)
            .unwrap()
            .with_target(Some(1e-3));
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let r = minimize(&params, &mut p, &mut rng, &[], &mut never()).unwrap();
        assert_eq!(r.stop, StopReason::Target);
        assert!(r.best_cost <= 1e-3 && r.history.len() < 10_000);

        let params = DeParams::new(20, 0.9, 0.5, 10_000).unwrap();
        let mut calls = 0;
        let mut stop_after_5 = || {
            calls += 1;
            calls > 5
        };
        let r = minimize(&params, &mut p, &mut rng, &[], &mut stop_after_5).unwrap();
        assert_eq!(r.stop, StopReason::Deadline);
        assert_eq!(r.history.len(), 6);
    }

    #[test]
    fn seeds_are_used_and_bad_params_rejected() {
        let mut p = Sphere {
            lo: vec![-5.0; 2],
            hi: vec![5.0; 2],
            centre: vec![1.0, 1.0],
        };
        let params = DeParams::new(4, 0.9, 0.5, 0).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let r = minimize(&params, &mut p, &mut rng, &[vec![1.0, 1.0]], &mut never()).unwrap();
        assert_eq!(r.best_cost, 0.0);
        // A NaN coordinate in a seed takes the lower bound: no candidate is ever NaN.
        struct Watch(Vec<f64>, Vec<f64>, usize);
        impl Problem for Watch {
            fn bounds(&self) -> (&[f64], &[f64]) {
                (&self.0, &self.1)
            }
            fn cost(&mut self, x: &[f64]) -> f64 {
                self.2 += usize::from(x.iter().any(|v| v.is_nan()));
                x.iter().map(|v| v * v).sum()
            }
        }
        let mut w = Watch(vec![-5.0; 2], vec![5.0; 2], 0);
        let nan_seed = [vec![f64::NAN, 1.0]];
        let r = minimize(
            &DeParams::new(8, 0.9, 0.5, 30).unwrap(),
            &mut w,
            &mut rng,
            &nan_seed,
            &mut never(),
        );
        assert_eq!(w.2, 0, "candidates with a NaN: {r:?}");
        assert_eq!(
            DeParams::new(3, 0.9, 0.5, 1),
            Err(DeError::PopulationTooSmall(3))
        );
        assert_eq!(DeParams::new(10, 0.9, 1.5, 1), Err(DeError::BadCr(1.5)));
        assert!(matches!(
            DeParams::new(10, f64::NAN, 0.5, 1),
            Err(DeError::BadF(_))
        ));
        let mut bad = Sphere {
            lo: vec![1.0],
            hi: vec![0.0],
            centre: vec![0.0],
        };
        assert!(matches!(
            minimize(&params, &mut bad, &mut rng, &[], &mut never()),
            Err(DeError::BadBound { index: 0, .. })
        ));
        assert!(matches!(
            minimize(&params, &mut p, &mut rng, &[vec![1.0]], &mut never()),
            Err(DeError::SeedShape {
                index: 0,
                len: 1,
                dim: 2
            })
        ));
    }

    #[test]
    fn a_member_that_loses_keeps_its_last_row_and_cost() {
        let params = DeParams::new(9, 0.9, 0.5, 1).unwrap();
        let (lo, hi) = (vec![0.0; 3], vec![1.0; 3]);
        let pop: Vec<f64> = (0..27).map(|k| k as f64 / 27.0).collect();
        let g = Generations::new(&params, &lo, &hi, &pop, &[5.0; 9], 1);
        // Member 4 (of the second chunk): wins, loses twice, wins, loses; a tie wins.
        let mut want = (pop[12..15].to_vec(), 5.0);
        for (round, c) in (1..).zip([1.0, 9.0, 9.0, 1.0, 3.0]) {
            let trial = [round as f64 / 10.0; 3];
            g.select(round, 4, &trial, c);
            if c <= want.1 {
                want = (trial.to_vec(), c);
            }
            let r = round as usize;
            assert_eq!(g.member(r, 4), want.0, "round {round}");
            assert_eq!(g.cost(r, 4), want.1, "round {round}");
        }
    }

    #[test]
    fn a_lower_bound_skips_costs_but_not_a_bit_of_the_result() {
        let run = |threads, bound, useless| {
            let mut p = Bounded::new(threads, bound, useless);
            let r = p.minimize();
            (r, p.costed.into_inner(), p.bounded.into_inner())
        };
        let (plain, all, _) = run(1, false, false);
        let same = |r: &DeResult| {
            assert_eq!(
                r.best.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
                plain.best.iter().map(|x| x.to_bits()).collect::<Vec<_>>()
            );
            assert_eq!(r.history, plain.history);
            assert_eq!(r.evaluations, plain.evaluations);
        };
        for threads in [1, 2, 3] {
            let (r, costed, _) = run(threads, true, false);
            same(&r);
            assert!(
                costed < all / 2,
                "{threads} threads: {costed} of {all} costed"
            );
            // A bound that rejects nothing is asked for in one generation of eight or so.
            let (r, costed, bounded) = run(threads, true, true);
            same(&r);
            assert_eq!(costed, all, "{threads} threads");
            assert!(
                bounded < all / 4,
                "{threads} threads: {bounded} of {all} bounded"
            );
        }
    }

    /// A bound that says where it is the cost: the trials it marks are selected by it, never
    /// costed, and the run is the same bits. One that never is the cost is asked in one
    /// generation of eight or so.
    #[test]
    fn a_bound_that_is_the_cost_is_not_costed_again() {
        let plain = Bounded::new(1, false, false).minimize();
        let same = |r: &DeResult| {
            assert_eq!(
                r.best.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
                plain.best.iter().map(|x| x.to_bits()).collect::<Vec<_>>()
            );
            assert_eq!(r.history, plain.history);
        };
        for threads in [1, 2, 3] {
            let mut bound = Bounded::new(threads, true, false);
            same(&bound.minimize());
            let mut exact = Bounded::new(threads, true, false);
            exact.exact_below = 0.25;
            same(&exact.minimize());
            // Each costed after its bound, with its own bound and open word (asserted there).
            assert!(exact.after.load(Ordering::Relaxed) > 0, "{threads} threads");
            let (with, without) = (exact.costed.into_inner(), bound.costed.into_inner());
            assert!(
                with < without * 3 / 4,
                "{threads} threads: {with} against {without}"
            );
            let (asked, all) = (exact.asked.into_inner(), exact.bounded.into_inner());
            assert!(asked > all / 2, "{threads} threads: asked {asked} of {all}");
            let mut never = Bounded::new(threads, true, false);
            never.exact_below = -1.0;
            same(&never.minimize());
            let (asked, all) = (never.asked.into_inner(), never.bounded.into_inner());
            assert!(asked < all / 4, "{threads} threads: asked {asked} of {all}");
        }
    }

    // Cost: a bowl plus a weighted penalty that is never negative; bound: the bowl alone.
    struct Bounded {
        lo: Vec<f64>,
        hi: Vec<f64>,
        threads: usize,
        bound: bool,
        /// A bound that never rejects (zero), which the run should stop asking for.
        useless: bool,
        /// Say that the bound is the cost where the first coordinate is at most this (at
        /// 0.25 and below the penalty is zero; never when negative).
        exact_below: f64,
        /// Rows for which the bound was asked whether it is the cost.
        asked: AtomicUsize,
        costed: AtomicUsize,
        bounded: AtomicUsize,
        /// Rows costed after their bound.
        after: AtomicUsize,
    }
    fn bowl(row: &[f64]) -> f64 {
        row.iter().map(|x| (x - 0.3) * (x - 0.3)).sum()
    }
    impl SharedCost for Bounded {
        fn cost_rows(&self, _worker: usize, rows: &[f64], out: &mut [f64]) {
            for (row, o) in rows.chunks_exact(self.lo.len()).zip(out.iter_mut()) {
                *o = bowl(row) + 10.0 * (row[0] - 0.25).max(0.0);
                self.costed.fetch_add(1, Ordering::Relaxed);
            }
        }
        fn lower_bounds(
            &self,
            _worker: usize,
            rows: &[f64],
            out: &mut [f64],
            mut open: Option<&mut [u64]>,
        ) -> bool {
            for (k, (row, o)) in rows.chunks_exact(self.lo.len()).zip(out).enumerate() {
                *o = if self.useless { 0.0 } else { bowl(row) };
                if let Some(e) = open.as_deref_mut() {
                    // A word of the row's own, to come back with it.
                    e[k] = if row[0] <= self.exact_below {
                        0
                    } else {
                        row[0].to_bits()
                    };
                    self.asked.fetch_add(1, Ordering::Relaxed);
                }
                self.bounded.fetch_add(1, Ordering::Relaxed);
            }
            self.bound
        }
        /// Each row comes back with its own bound and what it left open.
        fn costs_after_bounds(
            &self,
            worker: usize,
            rows: &[f64],
            bounds: &[f64],
            open: &[u64],
            out: &mut [f64],
        ) {
            let dim = self.lo.len();
            for ((row, &b), &o) in rows.chunks_exact(dim).zip(bounds).zip(open) {
                let expected = if self.useless { 0.0 } else { bowl(row) };
                assert_eq!(b.to_bits(), expected.to_bits());
                assert!(o == u64::MAX || o == row[0].to_bits(), "{o:x}");
                self.after.fetch_add(1, Ordering::Relaxed);
            }
            self.cost_rows(worker, rows, out)
        }
    }
    impl Problem for Bounded {
        fn bounds(&self) -> (&[f64], &[f64]) {
            (&self.lo, &self.hi)
        }
        fn cost(&mut self, x: &[f64]) -> f64 {
            let mut out = [0.0];
            self.cost_rows(0, x, &mut out);
            out[0]
        }
        fn shared(&self) -> Option<(&dyn SharedCost, usize)> {
            Some((self, self.threads))
        }
    }

    impl Bounded {
        fn new(threads: usize, bound: bool, useless: bool) -> Self {
            Self {
                lo: vec![0.0; 7],
                hi: vec![1.0; 7],
                threads,
                bound,
                useless,
                exact_below: -1.0,
                asked: AtomicUsize::new(0),
                costed: AtomicUsize::new(0),
                bounded: AtomicUsize::new(0),
                after: AtomicUsize::new(0),
            }
        }

        /// 37 members: chunks of 8 leave trials over for the last flush of a round.
        fn minimize(&mut self) -> DeResult {
            let params = DeParams::new(37, 0.9, 0.5, 60).unwrap();
            let mut rng = ChaCha8Rng::seed_from_u64(11);
            minimize(&params, self, &mut rng, &[], &mut never()).unwrap()
        }
    }

    /// The paper's variant on a problem evaluated by 1, 2 or 3 threads: the same bits, and
    /// every member inside the bounds.
    #[test]
    fn any_thread_count_gives_the_same_bits() {
        let run = |threads| Bounded::new(threads, false, false).minimize();
        let one = run(1);
        assert!(one.best.iter().all(|x| (0.0..=1.0).contains(x)));
        assert!(one.best_cost < 1e-2, "{one:?}");
        for threads in [2, 3] {
            let r = run(threads);
            assert_eq!(
                r.best.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
                one.best.iter().map(|x| x.to_bits()).collect::<Vec<_>>()
            );
            assert_eq!(r.history, one.history);
            assert_eq!(r.evaluations, one.evaluations);
        }
    }

    #[test]
    fn any_thread_count_stops_at_the_same_generation() {
        let full = Bounded::new(1, false, false).minimize();
        let target = full.history[25];
        let bits = |r: &DeResult| r.best.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        let mut first: Option<(DeResult, DeResult)> = None;
        for threads in [1, 2, 3] {
            let mut p = Bounded::new(threads, true, false);
            let params = DeParams::new(37, 0.9, 0.5, 60).unwrap();
            let mut rng = ChaCha8Rng::seed_from_u64(11);
            let on_target = params.with_target(Some(target));
            let t = minimize(&on_target, &mut p, &mut rng, &[], &mut never()).unwrap();
            assert_eq!(t.stop, StopReason::Target);
            assert!(t.history.len() <= 26);
            assert_eq!(t.history[..], full.history[..t.history.len()]);
            let mut calls = 0;
            let mut after_ten = || {
                calls += 1;
                calls > 10
            };
            let mut rng = ChaCha8Rng::seed_from_u64(11);
            let d = minimize(&params, &mut p, &mut rng, &[], &mut after_ten).unwrap();
            assert_eq!(d.stop, StopReason::Deadline);
            assert_eq!(d.history[..], full.history[..11]);
            match &first {
                None => first = Some((t, d)),
                Some((t1, d1)) => {
                    assert_eq!((bits(&t), t.evaluations), (bits(t1), t1.evaluations));
                    assert_eq!((bits(&d), d.evaluations), (bits(d1), d1.evaluations));
                }
            }
        }
    }

    /// jDE and SHADE find the sphere's and Rosenbrock's optima, stop on target and deadline
    /// like the paper's variant, and give the same bits for the same seed.
    #[test]
    fn adaptive_variants_converge_and_are_deterministic() {
        for alg in [Algorithm::Jde, Algorithm::Shade] {
            let mut p = Sphere {
                lo: vec![-5.0; 10],
                hi: vec![5.0; 10],
                centre: (0..10).map(|i| 0.4 * i as f64 - 2.0).collect(),
            };
            let params = DeParams::new(40, 0.5, 0.5, 400)
                .unwrap()
                .with_algorithm(alg);
            let mut rng = ChaCha8Rng::seed_from_u64(1);
            let r = minimize(&params, &mut p, &mut rng, &[], &mut never()).unwrap();
            assert!(r.best_cost < 1e-10, "{alg:?}: {}", r.best_cost);
            assert!(r.history.windows(2).all(|w| w[1] <= w[0]), "{alg:?}");
            assert_eq!(r.evaluations, 40 * 401);

            let mut rb = Rosenbrock {
                lo: vec![-2.0; 4],
                hi: vec![2.0; 4],
            };
            let params = DeParams::new(60, 0.5, 0.5, 1500)
                .unwrap()
                .with_algorithm(alg);
            let mut run = |seed| {
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                minimize(&params, &mut rb, &mut rng, &[], &mut never()).unwrap()
            };
            let (a, b) = (run(3), run(3));
            assert!(a.best_cost < 1e-6, "{alg:?}: {a:?}");
            assert_eq!(
                a.best.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
                b.best.iter().map(|x| x.to_bits()).collect::<Vec<_>>()
            );
            assert_eq!(a.history, b.history);

            let params = DeParams::new(20, 0.5, 0.5, 10_000)
                .unwrap()
                .with_algorithm(alg)
                .with_target(Some(1e-3));
            let mut rng = ChaCha8Rng::seed_from_u64(1);
            let r = minimize(&params, &mut p, &mut rng, &[], &mut never()).unwrap();
            assert_eq!(r.stop, StopReason::Target, "{alg:?}");
            let params = DeParams::new(20, 0.5, 0.5, 10_000)
                .unwrap()
                .with_algorithm(alg);
            let mut calls = 0;
            let mut stop_after_5 = || {
                calls += 1;
                calls > 5
            };
            let r = minimize(&params, &mut p, &mut rng, &[], &mut stop_after_5).unwrap();
            assert_eq!(r.stop, StopReason::Deadline, "{alg:?}");
            assert_eq!(r.history.len(), 6);
        }
        assert_eq!(
            DeParams::new(10, 0.9, 0.5, 1).unwrap().algorithm(),
            Algorithm::Paper
        );
    }
}
