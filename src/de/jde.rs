//! jDE (Brest, Greiner, Boskovic, Mernik & Zumer, "Self-adapting control parameters in
//! differential evolution", IEEE TEC 2006): DE/rand/1/bin in which every member carries its
//! own F and CR. Before each trial, with probability 0.1 each, F is re-drawn uniformly from
//! [0.1, 1.0] and CR from [0, 1]; the trial is built with them, and they replace the member's
//! own only if the trial wins selection. The configured F and CR are every member's starting
//! values. Bounds, selection and stop rules are the paper variant's (see [`super`]). It is not
//! a different cost or a different stop rule: only the mutation and crossover rates adapt.

use rand::Rng;

use super::{argmin, distinct_three, DeParams, DeResult, Problem, Start, StopReason};

/// Probability of re-drawing F, and of re-drawing CR, per trial (the paper's tau1 = tau2).
const TAU: f64 = 0.1;
/// F is re-drawn from [F_LOW, F_LOW + F_SPAN].
const F_LOW: f64 = 0.1;
const F_SPAN: f64 = 0.9;

pub(super) fn run<P: Problem + ?Sized, R: Rng + ?Sized>(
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
    let mut f = vec![params.f; np];
    let mut cr = vec![params.cr; np];
    let mut trial_f = vec![0.0; np];
    let mut trial_cr = vec![0.0; np];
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
            trial_f[i] = if rng.random::<f64>() < TAU {
                F_LOW + F_SPAN * rng.random::<f64>()
            } else {
                f[i]
            };
            trial_cr[i] = if rng.random::<f64>() < TAU {
                rng.random::<f64>()
            } else {
                cr[i]
            };
            let (r1, r2, r3) = distinct_three(rng, np, i);
            let forced = rng.random_range(0..dim);
            let trial = &mut trials[i * dim..(i + 1) * dim];
            for d in 0..dim {
                trial[d] = if d == forced || rng.random::<f64>() < trial_cr[i] {
                    let base = pop[r1 * dim + d];
                    let v = base + trial_f[i] * (pop[r2 * dim + d] - pop[r3 * dim + d]);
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
        problem.cost_population(&trials, &mut trial_cost);
        evaluations += np;
        for i in 0..np {
            if trial_cost[i] <= cost[i] || cost[i].is_nan() {
                cost[i] = trial_cost[i];
                pop[i * dim..(i + 1) * dim].copy_from_slice(&trials[i * dim..(i + 1) * dim]);
                f[i] = trial_f[i];
                cr[i] = trial_cr[i];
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
