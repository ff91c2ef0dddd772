//! SHADE (Tanabe & Fukunaga, "Success-history based parameter adaptation for differential
//! evolution", IEEE CEC 2013): current-to-pbest/1/bin with an external archive. Each trial
//! draws a memory slot r; CR ~ N(M_CR[r], 0.1) clipped to [0, 1], F ~ Cauchy(M_F[r], 0.1)
//! re-drawn until positive and capped at 1; the mutant is `x_i + F (x_pbest - x_i) + F (x_r1 -
//! x_r2)` with pbest among the best `p NP` members (p uniform in [2/NP, 0.2]), r1 from the
//! population and r2 from the population and the archive. A mutant coordinate outside the box
//! is set halfway between the target's coordinate and the bound (the paper's rule). The F and
//! CR of winning trials, weighted by their improvement, update one memory slot per generation
//! (weighted Lehmer mean for F, weighted mean for CR). Memory size H = 6, every slot starting
//! at the configured F (at most 1) and CR (the paper's SHADE starts at 0.5 and 0.5); archive
//! size NP. Selection and stop rules are those of
//! [`super`]; this module is only the variant's mutation, crossover and adaptation.

use rand::Rng;

use super::{argmin, DeParams, DeResult, Problem, Start, StopReason};

const MEMORY: usize = 6;
const P_MAX: f64 = 0.2;

fn normal<R: Rng + ?Sized>(rng: &mut R) -> f64 {
    // Box-Muller; 1 - U avoids ln(0).
    let u1 = 1.0 - rng.random::<f64>();
    let u2 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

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
    let mut m_cr = [params.cr; MEMORY];
    let mut m_f = [params.f.min(1.0); MEMORY];
    let mut slot = 0;
    let mut archive: Vec<f64> = Vec::with_capacity(np * dim);
    let mut trial_f = vec![0.0; np];
    let mut trial_cr = vec![0.0; np];
    let mut order: Vec<usize> = (0..np).collect();
    let mut best = argmin(&cost);
    let mut history = Vec::with_capacity(params.generations + 1);
    history.push(cost[best]);
    let mut trials = vec![0.0; np * dim];
    let mut trial_cost = vec![0.0; np];
    let (mut s_f, mut s_cr, mut s_w) = (Vec::new(), Vec::new(), Vec::new());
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
        order.sort_by(|&a, &b| cost[a].total_cmp(&cost[b]));
        let archived = archive.len() / dim;
        for i in 0..np {
            let r = rng.random_range(0..MEMORY);
            trial_cr[i] = (m_cr[r] + 0.1 * normal(rng)).clamp(0.0, 1.0);
            trial_f[i] = loop {
                let u: f64 = rng.random();
                let f = m_f[r] + 0.1 * (std::f64::consts::PI * (u - 0.5)).tan();
                if f > 0.0 {
                    break f.min(1.0);
                }
            };
            let p = 2.0 / np as f64 + rng.random::<f64>() * (P_MAX - 2.0 / np as f64).max(0.0);
            let top = ((p * np as f64).round() as usize).clamp(1, np);
            let pbest = order[rng.random_range(0..top)];
            let r1 = loop {
                let r = rng.random_range(0..np);
                if r != i {
                    break r;
                }
            };
            let r2 = loop {
                let r = rng.random_range(0..np + archived);
                if r != i && r != r1 {
                    break r;
                }
            };
            let x2 = |d: usize| {
                if r2 < np {
                    pop[r2 * dim + d]
                } else {
                    archive[(r2 - np) * dim + d]
                }
            };
            let forced = rng.random_range(0..dim);
            let fi = trial_f[i];
            for d in 0..dim {
                let x = pop[i * dim + d];
                trials[i * dim + d] = if d == forced || rng.random::<f64>() < trial_cr[i] {
                    let v = x + fi * (pop[pbest * dim + d] - x) + fi * (pop[r1 * dim + d] - x2(d));
                    if v < lo[d] {
                        0.5 * (lo[d] + x)
                    } else if v > hi[d] {
                        0.5 * (hi[d] + x)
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
        s_f.clear();
        s_cr.clear();
        s_w.clear();
        for i in 0..np {
            if trial_cost[i] <= cost[i] || cost[i].is_nan() {
                if trial_cost[i] < cost[i] {
                    s_f.push(trial_f[i]);
                    s_cr.push(trial_cr[i]);
                    let gain = cost[i] - trial_cost[i];
                    s_w.push(if gain.is_finite() { gain } else { f64::MAX });
                    // The replaced target goes to the archive (a random one leaves when full).
                    if archive.len() / dim < np {
                        archive.extend_from_slice(&pop[i * dim..(i + 1) * dim]);
                    } else {
                        let k = rng.random_range(0..np);
                        archive[k * dim..(k + 1) * dim]
                            .copy_from_slice(&pop[i * dim..(i + 1) * dim]);
                    }
                }
                cost[i] = trial_cost[i];
                pop[i * dim..(i + 1) * dim].copy_from_slice(&trials[i * dim..(i + 1) * dim]);
            }
        }
        let total: f64 = s_w.iter().sum();
        if !s_f.is_empty() && total > 0.0 && total.is_finite() {
            let w = |k: usize| s_w[k] / total;
            m_cr[slot] = (0..s_cr.len()).map(|k| w(k) * s_cr[k]).sum();
            let num: f64 = (0..s_f.len()).map(|k| w(k) * s_f[k] * s_f[k]).sum();
            let den: f64 = (0..s_f.len()).map(|k| w(k) * s_f[k]).sum();
            if den > 0.0 {
                m_f[slot] = num / den;
            }
            slot = (slot + 1) % MEMORY;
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
