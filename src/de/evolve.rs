//! The generation loop that jDE and SHADE share: stop on the target or the deadline, make the
//! generation's trials, evaluate them with one whole-population cost call, let each trial that
//! is no worse replace its target, record the best. A [`Variant`] says only how trials are
//! made and what it learns from each replacement. Not the paper's DE/rand/1/bin, whose
//! generations run in chunks across threads (see [`super`]).

use rand::Rng;

use super::{argmin, DeParams, DeResult, Problem, Start, StopReason};

/// How one adaptive DE makes trials and adapts.
pub(super) trait Variant {
    /// Fill `trials` (`np * dim`) from the population and its costs, within `bounds` (the
    /// lower and the upper bound of each of the `dim` coordinates).
    fn make_trials<R: Rng + ?Sized>(
        &mut self,
        pop: &[f64],
        cost: &[f64],
        bounds: (&[f64], &[f64]),
        trials: &mut [f64],
        rng: &mut R,
    );
    /// Trial `i` (cost `trial_cost`) is about to replace member `old` (cost `old_cost`).
    fn replacing<R: Rng + ?Sized>(
        &mut self,
        i: usize,
        old: &[f64],
        old_cost: f64,
        trial_cost: f64,
        rng: &mut R,
    );
    /// Every replacement of the generation has been made.
    fn generation_done(&mut self) {}
}

/// Run `variant` from `start` for at most `params.generations` generations.
pub(super) fn evolve<V: Variant, P: Problem + ?Sized, R: Rng + ?Sized>(
    params: &DeParams,
    problem: &mut P,
    rng: &mut R,
    start: Start,
    should_stop: &mut dyn FnMut() -> bool,
    variant: &mut V,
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
    let mut best = argmin(cost.iter().copied());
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
        variant.make_trials(&pop, &cost, (&lo, &hi), &mut trials, rng);
        problem.cost_population(&trials, &mut trial_cost);
        evaluations += np;
        for i in 0..np {
            if trial_cost[i] <= cost[i] || cost[i].is_nan() {
                let member = i * dim..(i + 1) * dim;
                variant.replacing(i, &pop[member.clone()], cost[i], trial_cost[i], rng);
                cost[i] = trial_cost[i];
                pop[member.clone()].copy_from_slice(&trials[member]);
            }
        }
        variant.generation_done();
        best = argmin(cost.iter().copied());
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
