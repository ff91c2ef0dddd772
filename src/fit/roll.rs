//! Roll: the lagged model's first-order lag with a rate limit, fitted by least squares to the
//! measured roll after every roll command.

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

/// The fitted roll response.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RollFit {
    pub tau_s: f64,
    /// 0: no limit seen (the lag alone explains the steps).
    pub rate_max_rad_s: f64,
    pub rms_rad: f64,
    /// RMS residual of the best fit without a rate limit.
    pub rms_unlimited_rad: f64,
    /// Holds used, steps among them (error > [`MIN_STEP_RAD`]), samples.
    pub holds: usize,
    pub steps: usize,
    pub samples: usize,
    /// Largest step, rad, and the largest rate the lag alone asks for in these steps, rad/s.
    pub largest_step_rad: f64,
    pub largest_lag_rate_rad_s: f64,
    /// Steps in which the fitted limit is reached.
    pub limited_steps: usize,
    /// Diagnostic, not in the model: the same fit with a dead time before the response.
    pub with_dead_time: DeadTimeFit,
}

/// The lag and limit fitted behind a dead time (the model has none; this shows how much of the
/// fitted lag is delay).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DeadTimeFit {
    pub dead_time_s: f64,
    pub tau_s: f64,
    /// 0: unlimited.
    pub rate_max_rad_s: f64,
    pub rms_rad: f64,
}

struct Case<'a> {
    phi0: f64,
    target: f64,
    t0: f64,
    samples: &'a [(f64, f64)],
}

fn cost(cases: &[Case], tau: f64, rate: f64) -> f64 {
    cost_delayed(cases, 0.0, tau, rate)
}

/// The squared residual with the response `delay` s late (roll held until then).
fn cost_delayed(cases: &[Case], delay: f64, tau: f64, rate: f64) -> f64 {
    cases
        .iter()
        .map(|c| {
            c.samples
                .iter()
                .map(|&(t, phi)| {
                    let dt = t - c.t0 - delay;
                    let model = if dt <= 0.0 {
                        c.phi0
                    } else {
                        response(c.phi0, c.target, tau, rate, dt)
                    };
                    (model - phi) * (model - phi)
                })
                .sum::<f64>()
        })
        .sum()
}

/// Dead time, lag and limit: a scan of dead times with a coarse grid in the other two, then
/// alternating golden-section searches in all three.
fn fit_dead_time(cases: &[Case], n: f64) -> DeadTimeFit {
    let taus = log_grid(0.01, 2.0, 16);
    let mut rates = log_grid(0.1, 10.0, 16);
    rates.push(0.0);
    let mut best = (f64::INFINITY, 0.0, taus[0], 0.0);
    for i in 0..=25 {
        let d = 0.02 * i as f64;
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
    for _ in 0..4 {
        d = golden(
            |x| cost_delayed(cases, x, tau, r),
            (d - 0.04).max(0.0),
            d + 0.04,
        );
        tau = golden(
            |lt| cost_delayed(cases, d, lt.exp(), r),
            (tau * 0.5).ln(),
            (tau * 2.0).ln(),
        )
        .exp();
        if r > 0.0 {
            r = golden(
                |lr| cost_delayed(cases, d, tau, lr.exp()),
                (r * 0.6).ln(),
                (r * 1.6).ln(),
            )
            .exp();
        }
    }
    DeadTimeFit {
        dead_time_s: d,
        tau_s: tau,
        rate_max_rad_s: r,
        rms_rad: (cost_delayed(cases, d, tau, r) / n).sqrt(),
    }
}

/// Fit `roll_tau_s` and `roll_rate_max_rad_s`; `None` without a roll step.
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

    // Without a limit: tau alone, a log grid then golden-section.
    let taus = log_grid(0.01, 5.0, 48);
    let lt = |tau: f64| cost(&cases, tau, 0.0);
    let tau_u = refine_1d(&taus, lt);
    let j_u = lt(tau_u);

    // With a limit: the grid in (tau, rate), then alternate golden-section on each.
    let rates = log_grid(0.05, 20.0, 48);
    let mut best = (f64::INFINITY, tau_u, rates[rates.len() - 1]);
    for &tau in &taus {
        for &r in &rates {
            let j = cost(&cases, tau, r);
            if j < best.0 {
                best = (j, tau, r);
            }
        }
    }
    let (mut tau_l, mut rate_l) = (best.1, best.2);
    let step = (taus[1] / taus[0]).ln();
    let rstep = (rates[1] / rates[0]).ln();
    for _ in 0..4 {
        tau_l = golden(
            |lt| cost(&cases, lt.exp(), rate_l),
            tau_l.ln() - 2.0 * step,
            tau_l.ln() + 2.0 * step,
        )
        .exp();
        rate_l = golden(
            |lr| cost(&cases, tau_l, lr.exp()),
            rate_l.ln() - 2.0 * rstep,
            rate_l.ln() + 2.0 * rstep,
        )
        .exp();
    }
    let j_l = cost(&cases, tau_l, rate_l);
    let lag_rate = |tau: f64| {
        if tau > 0.0 {
            largest_step / tau
        } else {
            f64::INFINITY
        }
    };
    let limited = |tau: f64, r: f64| {
        steps
            .iter()
            .filter(|c| (c.target - c.phi0).abs() > r * tau)
            .count()
    };
    // A limit that is not needed once a dead time is allowed for stands in for that delay.
    let delayed = fit_dead_time(&cases, n);
    let delayed_limit =
        delayed.rate_max_rad_s > 0.0 && limited(delayed.tau_s, delayed.rate_max_rad_s) > 0;
    // And one step alone is no evidence of a limit (one late command looks the same).
    let use_limit = j_l < (1.0 - LIMIT_GAIN) * j_u && limited(tau_l, rate_l) >= 2 && delayed_limit;
    let (tau, rate, j) = if use_limit {
        (tau_l, rate_l, j_l)
    } else {
        (tau_u, 0.0, j_u)
    };
    Some(RollFit {
        tau_s: tau,
        rate_max_rad_s: rate,
        rms_rad: (j / n).sqrt(),
        rms_unlimited_rad: (j_u / n).sqrt(),
        holds: cases.len(),
        steps: steps.len(),
        samples,
        largest_step_rad: largest_step,
        largest_lag_rate_rad_s: lag_rate(tau),
        limited_steps: if use_limit { limited(tau, rate) } else { 0 },
        with_dead_time: delayed,
    })
}

/// Best point of `f` over a log grid, refined by golden-section between its neighbours.
fn refine_1d(grid: &[f64], f: impl Fn(f64) -> f64) -> f64 {
    let mut i_best = 0;
    let mut j_best = f64::INFINITY;
    for (i, &x) in grid.iter().enumerate() {
        let j = f(x);
        if j < j_best {
            (i_best, j_best) = (i, j);
        }
    }
    let lo = grid[i_best.saturating_sub(1)].ln();
    let hi = grid[(i_best + 1).min(grid.len() - 1)].ln();
    golden(|l| f(l.exp()), lo, hi).exp()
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
        assert_eq!(response(0.0, 0.5, 0.0, 0.0, 0.1), 0.5);
        assert!((response(0.0, 0.5, 0.0, 1.0, 0.1) - 0.1).abs() < 1e-12);
    }

    fn steps(tau: f64, rate: f64) -> (Vec<(f64, f64)>, Vec<Hold>) {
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
                roll.push((t0 + t, response(phi, c, tau, rate, t)));
            }
            phi = response(phi, c, tau, rate, 3.0);
        }
        roll.insert(0, (0.0, 0.0));
        (roll, holds)
    }

    #[test]
    fn recovers_lag_and_limit() {
        let (roll, holds) = steps(0.4, 1.2);
        let f = fit(&roll, &holds).expect("fits");
        assert!((f.tau_s - 0.4).abs() < 1e-3, "{f:?}");
        assert!((f.rate_max_rad_s - 1.2).abs() < 1e-2, "{f:?}");
        assert!(f.limited_steps >= 2 && f.rms_rad < 1e-4, "{f:?}");
        // The lag alone: no limit reported.
        let (roll, holds) = steps(0.5, 0.0);
        let f = fit(&roll, &holds).expect("fits");
        assert!((f.tau_s - 0.5).abs() < 1e-3, "{f:?}");
        assert_eq!(f.rate_max_rad_s, 0.0, "{f:?}");
    }
}
