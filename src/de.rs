//! Differential Evolution, DE/rand/1/bin (Storn & Price 1997), shaped like argmin's solvers: a
//! parameter struct checked at construction, an injected seeded RNG (same seed, same result), a
//! whole-population cost call, and a [`StopReason`].
//!
//! Each generation builds one trial per target: mutant `v = x_r1 + F (x_r2 - x_r3)` with r1, r2,
//! r3 and the target index mutually distinct, binomial crossover with rate CR and one forced index,
//! then evaluates all trials in one [`Problem::cost_population`] call and keeps each trial that is
//! no worse than its target (greedy selection).
//!
//! Bounds: a mutant coordinate outside `[lo, hi]` is "bounced back" to a uniformly random point
//! between the base vector's coordinate and the violated bound (`x_r1 + U(0,1) (lo - x_r1)`), as
//! in Price, Storn & Lampinen, *Differential Evolution* (2005), sec. 4.4. It keeps the trial
//! inside without piling the population on the bound (as clipping does) and without throwing
//! away the base's information (as a uniform re-draw does). On the paper's experiment 1 it gave
//! the smallest worst-case slot error of the three (see the note of issue 2).

use rand::Rng;
use thiserror::Error;

mod jde;
mod shade;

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
/// Seeds outside the bounds are clipped into them. `should_stop` is asked once per generation
/// (e.g. a wall-clock deadline kept by the caller: the solver itself never reads a clock).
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
                    row[d] = seed[d].clamp(lo[d], hi[d]);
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
    problem.cost_population(&pop, &mut cost);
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

/// The checked bounds and the evaluated initial population.
struct Start {
    lo: Vec<f64>,
    hi: Vec<f64>,
    dim: usize,
    pop: Vec<f64>,
    cost: Vec<f64>,
    evaluations: usize,
}

/// The paper's DE/rand/1/bin from the initial population.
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
        mut pop,
        mut cost,
        mut evaluations,
    } = start;
    let np = params.np;
    let mut best = argmin(&cost);
    let mut history = Vec::with_capacity(params.generations + 1);
    history.push(cost[best]);

    let mut trials = vec![0.0; np * dim];
    let mut trial_cost = vec![0.0; np];
    let mut stop = StopReason::Generations;
    for _generation in 0..params.generations {
        if params.target_cost.is_some_and(|t| cost[best] <= t) {
            stop = StopReason::Target;
            break;
        }
        if should_stop() {
            stop = StopReason::Deadline;
            break;
        }
        for i in 0..np {
            let (r1, r2, r3) = distinct_three(rng, np, i);
            let forced = rng.random_range(0..dim);
            let trial = &mut trials[i * dim..(i + 1) * dim];
            for d in 0..dim {
                let x = pop[i * dim + d];
                trial[d] = if d == forced || rng.random::<f64>() < params.cr {
                    let base = pop[r1 * dim + d];
                    let v = base + params.f * (pop[r2 * dim + d] - pop[r3 * dim + d]);
                    if v < lo[d] {
                        base + rng.random::<f64>() * (lo[d] - base)
                    } else if v > hi[d] {
                        base + rng.random::<f64>() * (hi[d] - base)
                    } else {
                        v
                    }
                } else {
                    x
                };
            }
        }
        problem.cost_population(&trials, &mut trial_cost);
        evaluations += np;
        for i in 0..np {
            // NaN costs never win: `<=` is false for NaN.
            if trial_cost[i] <= cost[i] || cost[i].is_nan() {
                cost[i] = trial_cost[i];
                pop[i * dim..(i + 1) * dim].copy_from_slice(&trials[i * dim..(i + 1) * dim]);
            }
        }
        best = argmin(&cost);
        history.push(cost[best]);
    }
    if stop == StopReason::Generations && params.target_cost.is_some_and(|t| cost[best] <= t) {
        stop = StopReason::Target;
    }
    DeResult {
        best: pop[best * dim..(best + 1) * dim].to_vec(),
        best_cost: cost[best],
        history,
        stop,
        evaluations,
    }
}

/// Index of the smallest cost, NaN treated as worst.
fn argmin(cost: &[f64]) -> usize {
    let mut best = 0;
    for (i, &c) in cost.iter().enumerate() {
        if c < cost[best] || cost[best].is_nan() {
            best = i;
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
