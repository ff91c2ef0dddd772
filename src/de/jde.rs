//! jDE (Brest, Greiner, Boskovic, Mernik & Zumer, "Self-adapting control parameters in
//! differential evolution", IEEE TEC 2006): DE/rand/1/bin in which every member carries its
//! own F and CR. Before each trial, with probability 0.1 each, F is re-drawn uniformly from
//! [0.1, 1.0] and CR from [0, 1]; the trial is built with them, and they replace the member's
//! own only if the trial wins selection. The configured F and CR are every member's starting
//! values. Bounds, selection and stop rules are the paper variant's (see [`super`]); the loop is
//! [`super::evolve`]'s. It is not a different cost or a different stop rule: only the mutation
//! and crossover rates adapt.

use rand::Rng;

use super::evolve::{evolve, Variant};
use super::{distinct_three, DeParams, DeResult, Problem, Start};

/// Probability of re-drawing F, and of re-drawing CR, per trial (the paper's tau1 = tau2).
const TAU: f64 = 0.1;
/// F is re-drawn from [F_LOW, F_LOW + F_SPAN].
const F_LOW: f64 = 0.1;
const F_SPAN: f64 = 0.9;

struct Jde {
    /// Each member's own F and CR, and those its current trial was made with.
    f: Vec<f64>,
    cr: Vec<f64>,
    trial_f: Vec<f64>,
    trial_cr: Vec<f64>,
}

impl Variant for Jde {
    fn make_trials<R: Rng + ?Sized>(
        &mut self,
        pop: &[f64],
        _cost: &[f64],
        (lo, hi): (&[f64], &[f64]),
        trials: &mut [f64],
        rng: &mut R,
    ) {
        let (dim, np) = (lo.len(), self.f.len());
        for i in 0..np {
            self.trial_f[i] = if rng.random::<f64>() < TAU {
                F_LOW + F_SPAN * rng.random::<f64>()
            } else {
                self.f[i]
            };
            self.trial_cr[i] = if rng.random::<f64>() < TAU {
                rng.random::<f64>()
            } else {
                self.cr[i]
            };
            let (fi, cri) = (self.trial_f[i], self.trial_cr[i]);
            let (r1, r2, r3) = distinct_three(rng, np, i);
            let forced = rng.random_range(0..dim);
            let trial = &mut trials[i * dim..(i + 1) * dim];
            for d in 0..dim {
                trial[d] = if d == forced || rng.random::<f64>() < cri {
                    let base = pop[r1 * dim + d];
                    let v = base + fi * (pop[r2 * dim + d] - pop[r3 * dim + d]);
                    if v < lo[d] {
                        base + rng.random::<f64>() * (lo[d] - base)
                    } else if v > hi[d] {
                        base + rng.random::<f64>() * (hi[d] - base)
                    } else {
                        v
                    }
                } else {
                    pop[i * dim + d]
                };
            }
        }
    }

    fn replacing<R: Rng + ?Sized>(&mut self, i: usize, _: &[f64], _: f64, _: f64, _: &mut R) {
        self.f[i] = self.trial_f[i];
        self.cr[i] = self.trial_cr[i];
    }
}

pub(super) fn run<P: Problem + ?Sized, R: Rng + ?Sized>(
    params: &DeParams,
    problem: &mut P,
    rng: &mut R,
    start: Start,
    should_stop: &mut dyn FnMut() -> bool,
) -> DeResult {
    let np = params.np;
    let mut jde = Jde {
        f: vec![params.f; np],
        cr: vec![params.cr; np],
        trial_f: vec![0.0; np],
        trial_cr: vec![0.0; np],
    };
    evolve(params, problem, rng, start, should_stop, &mut jde)
}
