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
//! [`super`], the loop [`super::evolve`]'s; this module is only the variant's mutation,
//! crossover and adaptation.

use rand::Rng;

use super::evolve::{evolve, Variant};
use super::{DeParams, DeResult, Problem, Start};

const MEMORY: usize = 6;
const P_MAX: f64 = 0.2;

fn normal<R: Rng + ?Sized>(rng: &mut R) -> f64 {
    // Box-Muller; 1 - U avoids ln(0).
    let u1 = 1.0 - rng.random::<f64>();
    let u2 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

struct Shade {
    np: usize,
    m_cr: [f64; MEMORY],
    m_f: [f64; MEMORY],
    /// The memory slot the next update goes to.
    slot: usize,
    /// Replaced targets, `dim` numbers each, at most `np` of them.
    archive: Vec<f64>,
    /// The F and CR each current trial was made with.
    trial_f: Vec<f64>,
    trial_cr: Vec<f64>,
    /// Member indices, best first (sorted each generation).
    order: Vec<usize>,
    /// This generation's successful F, CR and improvement weights.
    s_f: Vec<f64>,
    s_cr: Vec<f64>,
    s_w: Vec<f64>,
}

impl Variant for Shade {
    fn make_trials<R: Rng + ?Sized>(
        &mut self,
        pop: &[f64],
        cost: &[f64],
        (lo, hi): (&[f64], &[f64]),
        trials: &mut [f64],
        rng: &mut R,
    ) {
        let (dim, np) = (lo.len(), self.np);
        let archive = &self.archive;
        self.order.sort_by(|&a, &b| cost[a].total_cmp(&cost[b]));
        let archived = archive.len() / dim;
        for i in 0..np {
            let r = rng.random_range(0..MEMORY);
            self.trial_cr[i] = (self.m_cr[r] + 0.1 * normal(rng)).clamp(0.0, 1.0);
            self.trial_f[i] = loop {
                let u: f64 = rng.random();
                let f = self.m_f[r] + 0.1 * (std::f64::consts::PI * (u - 0.5)).tan();
                if f > 0.0 {
                    break f.min(1.0);
                }
            };
            let p = 2.0 / np as f64 + rng.random::<f64>() * (P_MAX - 2.0 / np as f64).max(0.0);
            let top = ((p * np as f64).round() as usize).clamp(1, np);
            let pbest = self.order[rng.random_range(0..top)];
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
            let (fi, cri) = (self.trial_f[i], self.trial_cr[i]);
            for d in 0..dim {
                let x = pop[i * dim + d];
                trials[i * dim + d] = if d == forced || rng.random::<f64>() < cri {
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
        self.s_f.clear();
        self.s_cr.clear();
        self.s_w.clear();
    }

    fn replacing<R: Rng + ?Sized>(
        &mut self,
        i: usize,
        old: &[f64],
        old_cost: f64,
        trial_cost: f64,
        rng: &mut R,
    ) {
        if trial_cost >= old_cost || old_cost.is_nan() {
            return; // an equal trial replaces its target but teaches nothing
        }
        self.s_f.push(self.trial_f[i]);
        self.s_cr.push(self.trial_cr[i]);
        let gain = old_cost - trial_cost;
        self.s_w
            .push(if gain.is_finite() { gain } else { f64::MAX });
        // The replaced target goes to the archive (a random one leaves when full).
        let dim = old.len();
        if self.archive.len() / dim < self.np {
            self.archive.extend_from_slice(old);
        } else {
            let k = rng.random_range(0..self.np);
            self.archive[k * dim..(k + 1) * dim].copy_from_slice(old);
        }
    }

    fn generation_done(&mut self) {
        let (s_f, s_cr, s_w) = (&self.s_f, &self.s_cr, &self.s_w);
        let total: f64 = s_w.iter().sum();
        if !s_f.is_empty() && total > 0.0 && total.is_finite() {
            let w = |k: usize| s_w[k] / total;
            self.m_cr[self.slot] = (0..s_cr.len()).map(|k| w(k) * s_cr[k]).sum();
            let num: f64 = (0..s_f.len()).map(|k| w(k) * s_f[k] * s_f[k]).sum();
            let den: f64 = (0..s_f.len()).map(|k| w(k) * s_f[k]).sum();
            if den > 0.0 {
                self.m_f[self.slot] = num / den;
            }
            self.slot = (self.slot + 1) % MEMORY;
        }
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
    let mut shade = Shade {
        np,
        m_cr: [params.cr; MEMORY],
        m_f: [params.f.min(1.0); MEMORY],
        slot: 0,
        archive: Vec::with_capacity(np * start.dim),
        trial_f: vec![0.0; np],
        trial_cr: vec![0.0; np],
        order: (0..np).collect(),
        s_f: Vec::new(),
        s_cr: Vec::new(),
        s_w: Vec::new(),
    };
    evolve(params, problem, rng, start, should_stop, &mut shade)
}
