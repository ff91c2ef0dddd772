//! Roll: the lagged model's dead time, first-order lag and rate limit, fitted by least squares
//! to the measured roll after every roll command.

use super::search::{golden, log_grid};
use super::series::{interp, window, Hold};

/// A step's error below this is no step (rad).
pub const MIN_STEP_RAD: f64 = 0.02;
/// A rate limit must cut the residual by this fraction to be reported (else: unlimited).
const LIMIT_GAIN: f64 = 0.02;

/// Roll of the model `t` s after a command `target` from `phi0`: a ramp at `rate` while the
/// lag alone would turn faster, then the exponential lag (as [`crate::model::lagged`]).
pub fn response(phi0: f64, target: f64, tau: f64, rate: f64, t: f64) -> f64 {
    let e0 = target - phi0;
    let (t_ramp, signed) = if rate > 0.0 {
        (((e0.abs() - rate * tau) / rate).max(0.0), rate.copysign(e0))
    } else {
        (0.0, 0.0)
    };
    if t <= t_ramp {
        return phi0 + signed * t;
    }
    let e1 = e0 - signed * t_ramp;
    if tau > 0.0 {
        target - e1 * (-(t - t_ramp) / tau).exp()
    } else {
        target
    }
}

/// One fitted roll response: dead time, lag, limit (0: unlimited).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RollModel {
    pub delay_s: f64,
    pub tau_s: f64,
    pub rate_max_rad_s: f64,
    pub rms_rad: f64,
    /// RMS of the best fit of the same kind without a rate limit.
    pub rms_unlimited_rad: f64,
    /// Steps in which the limit is reached.
    pub limited_steps: usize,
}

/// The fitted roll response.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RollFit {
    /// The model's fit: dead time, lag and limit.
    pub model: RollModel,
    /// The same without a dead time (for a model without `roll_delay_s`).
    pub without_delay: RollModel,
    /// Holds used, steps among them (error > [`MIN_STEP_RAD`]), samples.
    pub holds: usize,
    pub steps: usize,
    pub samples: usize,
    /// Largest step, rad, and the largest rate the lag alone asks for in these steps, rad/s.
    pub largest_step_rad: f64,
    pub largest_lag_rate_rad_s: f64,
}

struct Case<'a> {
    phi0: f64,
    target: f64,
    t0: f64,
    samples: &'a [(f64, f64)],
}

/// The model's roll `t` s after the command with a dead time `delay` (roll holds until then).
pub fn response_delayed(phi0: f64, target: f64, delay: f64, tau: f64, rate: f64, t: f64) -> f64 {
    if t <= delay {
        phi0
    } else {
        response(phi0, target, tau, rate, t - delay)
    }
}

/// The squared residual with the response `delay` s late (roll held until then).
fn cost_delayed(cases: &[Case], delay: f64, tau: f64, rate: f64) -> f64 {
    cases
        .iter()
        .map(|c| {
            c.samples
                .iter()
                .map(|&(t, phi)| {
                    let model = response_delayed(c.phi0, c.target, delay, tau, rate, t - c.t0);
                    (model - phi) * (model - phi)
                })
                .sum::<f64>()
        })
        .sum()
}

/// Least squares in (dead time, lag) without a limit, or in (dead time, lag, limit): a grid
/// (dead times 0-0.5 s, or 0 only), then alternating golden-section searches.
fn search(cases: &[Case], delays: bool, limit: bool) -> (f64, f64, f64, f64) {
    let ds: Vec<f64> = if delays {
        (0..=25).map(|i| 0.02 * f64::from(i)).collect()
    } else {
        vec![0.0]
    };
    let taus = log_grid(0.01, 5.0, if limit { 24 } else { 48 });
    let rates = if limit {
        log_grid(0.05, 20.0, 24)
    } else {
        vec![0.0]
    };
    let mut best = (f64::INFINITY, 0.0, taus[0], rates[0]);
    for &d in &ds {
        for &tau in &taus {
            for &r in &rates {
                let j = cost_delayed(cases, d, tau, r);
                if j < best.0 {
                    best = (j, d, tau, r);
                }
            }
        }
    }
    let (_, mut d, mut tau, mut r) = best;
    let tstep = (taus[1] / taus[0]).ln();
    // The dead time and the limit trade off against each other: enough rounds to walk the
    // valley.
    for _ in 0..12 {
        if delays {
            d = golden(
                |x| cost_delayed(cases, x, tau, r),
                (d - 0.04).max(0.0),
                d + 0.04,
            );
        }
        tau = golden(
            |lt| cost_delayed(cases, d, lt.exp(), r),
            tau.ln() - 2.0 * tstep,
            tau.ln() + 2.0 * tstep,
        )
        .exp();
        if limit {
            let rstep = (rates[1] / rates[0]).ln();
            r = golden(
                |lr| cost_delayed(cases, d, tau, lr.exp()),
                r.ln() - 2.0 * rstep,
                r.ln() + 2.0 * rstep,
            )
            .exp();
        }
    }
    (cost_delayed(cases, d, tau, r), d, tau, r)
}

/// The best model with or without a dead time; a limit only if it earns its place.
fn best_model(cases: &[Case], steps: &[&Case], n: f64, delays: bool) -> RollModel {
    let limited = |tau: f64, r: f64| {
        steps
            .iter()
            .filter(|c| (c.target - c.phi0).abs() > r * tau)
            .count()
    };
    let (j_u, d_u, tau_u, _) = search(cases, delays, false);
    let (j_l, d_l, tau_l, r_l) = search(cases, delays, true);
    // One step alone is no evidence of a limit (one late command looks the same).
    let use_limit = j_l < (1.0 - LIMIT_GAIN) * j_u && limited(tau_l, r_l) >= 2;
    let (j, d, tau, r) = if use_limit {
        (j_l, d_l, tau_l, r_l)
    } else {
        (j_u, d_u, tau_u, 0.0)
    };
    RollModel {
        delay_s: d,
        tau_s: tau,
        rate_max_rad_s: r,
        rms_rad: (j / n).sqrt(),
        rms_unlimited_rad: (j_u / n).sqrt(),
        limited_steps: if use_limit { limited(tau, r) } else { 0 },
    }
}

/// Fit `roll_delay_s`, `roll_tau_s` and `roll_rate_max_rad_s`; `None` without a roll step.
pub fn fit(roll: &[(f64, f64)], holds: &[Hold]) -> Option<RollFit> {
    let cases: Vec<Case> = holds
        .iter()
        .filter_map(|h| {
            let samples = window(roll, h.t0, h.t1);
            let phi0 = interp(roll, h.t0)?;
            (!samples.is_empty()).then_some(Case {
                phi0,
                target: h.value,
                t0: h.t0,
                samples,
            })
        })
        .collect();
    let steps: Vec<&Case> = cases
        .iter()
        .filter(|c| (c.target - c.phi0).abs() > MIN_STEP_RAD)
        .collect();
    if steps.is_empty() {
        return None;
    }
    let samples: usize = cases.iter().map(|c| c.samples.len()).sum();
    let n = samples as f64;
    let largest_step = steps
        .iter()
        .map(|c| (c.target - c.phi0).abs())
        .fold(0.0, f64::max);
    let model = best_model(&cases, &steps, n, true);
    let without_delay = best_model(&cases, &steps, n, false);
    Some(RollFit {
        model,
        without_delay,
        holds: cases.len(),
        steps: steps.len(),
        samples,
        largest_step_rad: largest_step,
        largest_lag_rate_rad_s: if model.tau_s > 0.0 {
            largest_step / model.tau_s
        } else {
            f64::INFINITY
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{lagged::Flight, AircraftParams, Control, State};

    #[test]
    fn response_is_the_lagged_models_roll() {
        let p = AircraftParams {
            roll_tau_s: 0.4,
            roll_rate_max_rad_s: 1.2,
            drag_n: 4.0,
            weight_n: 20.0,
            thrust_max_n: 12.0,
            speed_min_mps: 8.0,
            ..AircraftParams::default()
        };
        for (phi0, target) in [(0.0, 0.6), (0.3, -0.5), (0.1, 0.15), (-0.7, 0.7)] {
            let s = State::new(22.0, 0.0, 0.0, 0.0).with_roll(phi0);
            let u = Control::new(4.0, target);
            for t in [0.01, 0.1, 0.3, 0.7, 1.5] {
                let want = Flight::new(&p, &s, &u).at(t).roll_rad;
                let got = response(phi0, target, 0.4, 1.2, t);
                assert!(
                    (got - want).abs() < 1e-9,
                    "{phi0} {target} {t}: {got} {want}"
                );
            }
        }
        // The dead time, as the model holds roll through it.
        let p = AircraftParams {
            roll_delay_s: 0.2,
            ..p
        };
        let s = State::new(22.0, 0.0, 0.0, 0.0).with_roll(0.1);
        for t in [0.1, 0.25, 0.6, 1.5] {
            let want = Flight::new(&p, &s, &Control::new(4.0, 0.6)).at(t).roll_rad;
            let got = response_delayed(0.1, 0.6, 0.2, 0.4, 1.2, t);
            assert!((got - want).abs() < 1e-9, "{t}: {got} {want}");
        }
        assert_eq!(response(0.0, 0.5, 0.0, 0.0, 0.1), 0.5);
        assert!((response(0.0, 0.5, 0.0, 1.0, 0.1) - 0.1).abs() < 1e-12);
    }

    fn steps(delay: f64, tau: f64, rate: f64) -> (Vec<(f64, f64)>, Vec<Hold>) {
        let cmds = [0.0, 0.6, -0.6, 0.1, 0.4, 0.0];
        let mut holds = Vec::new();
        let mut roll = Vec::new();
        let mut phi = 0.0;
        for (k, &c) in cmds.iter().enumerate() {
            let t0 = k as f64 * 3.0;
            holds.push(Hold {
                t0,
                t1: t0 + 3.0,
                value: c,
            });
            for i in 1..=75 {
                let t = i as f64 * 0.04;
                roll.push((t0 + t, response_delayed(phi, c, delay, tau, rate, t)));
            }
            phi = response_delayed(phi, c, delay, tau, rate, 3.0);
        }
        roll.insert(0, (0.0, 0.0));
        (roll, holds)
    }

    #[test]
    fn recovers_lag_and_limit() {
        let (roll, holds) = steps(0.0, 0.4, 1.2);
        let m = fit(&roll, &holds).expect("fits").model;
        assert!((m.tau_s - 0.4).abs() < 1e-3, "{m:?}");
        assert!((m.rate_max_rad_s - 1.2).abs() < 1e-2, "{m:?}");
        assert!(
            m.limited_steps >= 2 && m.rms_rad < 1e-4 && m.delay_s < 1e-3,
            "{m:?}"
        );
        // Behind a dead time.
        let (roll, holds) = steps(0.15, 0.4, 1.2);
        let f = fit(&roll, &holds).expect("fits");
        let m = f.model;
        assert!((m.delay_s - 0.15).abs() < 2e-3, "{m:?}");
        assert!((m.tau_s - 0.4).abs() < 2e-3, "{m:?}");
        assert!((m.rate_max_rad_s - 1.2).abs() < 1e-2, "{m:?}");
        assert!(f.without_delay.rms_rad > 10.0 * m.rms_rad, "{f:?}");
        // The lag alone: no limit reported.
        let (roll, holds) = steps(0.0, 0.5, 0.0);
        let m = fit(&roll, &holds).expect("fits").model;
        assert!((m.tau_s - 0.5).abs() < 1e-3, "{m:?}");
        assert_eq!(m.rate_max_rad_s, 0.0, "{m:?}");
    }
}
