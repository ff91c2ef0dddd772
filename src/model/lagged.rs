//! The realistic aircraft model (opt-in, never the paper's configs): how a fixed-wing autopilot
//! flying a roll and throttle target actually answers. Roll follows the command with a
//! first-order lag of time constant `roll_tau_s`, no faster than `roll_rate_max_rad_s`; drag may
//! rise with the square of the speed, so each throttle settles at its own trim airspeed; the
//! state carries the current roll from one horizon to the next.
//!
//! ```text
//! phi'  = clamp((phi_c - phi) / tau, -r, r)      (exact: a ramp at rate r, then the lag),
//!         after a dead time of roll_delay_s during which phi holds
//! v'    = g (T - D(v)) / W,  v >= speed_min
//! psi'  = k g tan(phi) / v   (or sin, see TurnLaw; k = turn_gain, default 1)
//! x', y' = v cos(psi), v sin(psi)
//! ```
//!
//! Roll has a closed form in time (a ramp until the remaining error is `r tau`, then an
//! exponential decay); speed, heading and position are integrated by classic RK4 in steps of at
//! most [`MAX_STEP_S`], which keeps positions within 1e-3 m of a 0.1 ms integration over a
//! horizon (tested below). One generic routine serves a single aircraft ([`Flight`]) and
//! up to [`LANES`](super::lanes::LANES) DE candidates at once ([`sample_lanes`], for the
//! cost), so both give the same bits.
//! It is not the paper's model and has no closed form: [`super::ClosedArc`] stays for that.

// Index loops over lanes are the point: they are what the vectorizer packs.
#![allow(clippy::needless_range_loop)]

use super::lanes::Lanes;
use super::{AircraftParams, Control, State, TurnLaw};
use crate::fastmath::{exp, sin_cos};

/// Longest RK4 step, s.
pub const MAX_STEP_S: f64 = 0.034;

/// The roll profile of `L` aircraft from `phi0` towards `target`, per lane.
#[derive(Debug, Clone, Copy)]
struct Roll<const L: usize> {
    phi0: [f64; L],
    target: [f64; L],
    /// Signed ramp rate, rad/s (0 without a rate limit).
    rate: [f64; L],
    /// End of the ramp, s.
    t_ramp: [f64; L],
    /// Error left at the end of the ramp, rad.
    e1: [f64; L],
    inv_tau: f64,
    lagged: bool,
    delay: f64,
}

impl<const L: usize> Roll<L> {
    fn new(p: &AircraftParams, phi0: [f64; L], target: [f64; L]) -> Self {
        let r = p.roll_rate_max_rad_s;
        let tau = p.roll_tau_s;
        let mut rate = [0.0; L];
        let mut t_ramp = [0.0; L];
        let mut e1 = [0.0; L];
        for l in 0..L {
            let e0 = target[l] - phi0[l];
            if r > 0.0 {
                // The lag alone would turn faster than r while |error| > r tau.
                t_ramp[l] = ((e0.abs() - r * tau) / r).max(0.0);
                rate[l] = if e0 < 0.0 { -r } else { r };
            }
            e1[l] = e0 - rate[l] * t_ramp[l];
        }
        Self {
            phi0,
            target,
            rate,
            t_ramp,
            e1,
            inv_tau: if tau > 0.0 { 1.0 / tau } else { 0.0 },
            lagged: tau > 0.0,
            delay: p.roll_delay_s,
        }
    }

    #[inline(always)]
    fn at(&self, t: f64) -> [f64; L] {
        let t = (t - self.delay).max(0.0);
        let mut phi = [0.0; L];
        for l in 0..L {
            let ramp = self.phi0[l] + self.rate[l] * t.min(self.t_ramp[l]);
            let decay = if self.lagged {
                exp(-(t - self.t_ramp[l]).max(0.0) * self.inv_tau)
            } else {
                0.0
            };
            let after = self.target[l] - self.e1[l] * decay;
            phi[l] = if t <= self.t_ramp[l] { ramp } else { after };
        }
        phi
    }
}

/// `(v, psi, x, y)` of `L` aircraft.
type Y<const L: usize> = [[f64; L]; 4];

#[inline(always)]
fn derivative<const L: usize>(
    p: &AircraftParams,
    y: &Y<L>,
    phi: &[f64; L],
    thrust: &[f64; L],
) -> Y<L> {
    let mut d = [[0.0; L]; 4];
    let k = p.g_mps2 / p.weight_n;
    for l in 0..L {
        let (sp, cp) = sin_cos(phi[l]);
        let turn = p.turn_gain
            * p.g_mps2
            * if p.turn_law == TurnLaw::Tan {
                sp / cp
            } else {
                sp
            };
        let v = y[0][l].max(p.speed_min_mps);
        let a = k * (thrust[l] - p.drag_at(v));
        let (sn, cs) = sin_cos(y[1][l]);
        d[0][l] = if y[0][l] <= p.speed_min_mps && a < 0.0 {
            0.0
        } else {
            a
        };
        d[1][l] = turn / v;
        d[2][l] = v * cs;
        d[3][l] = v * sn;
    }
    d
}

#[inline(always)]
fn axpy<const L: usize>(y: &Y<L>, k: &Y<L>, w: f64) -> Y<L> {
    let mut o = *y;
    for i in 0..4 {
        for l in 0..L {
            o[i][l] += w * k[i][l];
        }
    }
    o
}

/// Fly `L` aircraft from `start` under `u` for `count` intervals of `dt`, each in
/// `ceil(dt / MAX_STEP_S)` RK4 steps; `sample(q, &y)` sees the state after interval `q`
/// (1-based). Returns the end states, with their roll.
#[inline(always)]
fn fly<const L: usize>(
    p: &AircraftParams,
    start: &[State; L],
    u: &[Control; L],
    dt: f64,
    count: usize,
    mut sample: impl FnMut(usize, &Y<L>),
) -> [State; L] {
    let roll = Roll::new(
        p,
        std::array::from_fn(|l| start[l].roll_rad),
        std::array::from_fn(|l| u[l].roll_rad),
    );
    let thrust: [f64; L] = std::array::from_fn(|l| u[l].thrust_n);
    let mut y: Y<L> = [
        std::array::from_fn(|l| start[l].v_mps.max(p.speed_min_mps)),
        std::array::from_fn(|l| start[l].psi_rad),
        std::array::from_fn(|l| start[l].x_m),
        std::array::from_fn(|l| start[l].y_m),
    ];
    let sub = (dt / MAX_STEP_S).ceil().max(1.0) as usize;
    let h = dt / sub as f64;
    let mut t = 0.0;
    let mut phi_t = roll.at(0.0);
    for q in 1..=count {
        for _ in 0..sub {
            let phi_mid = roll.at(t + 0.5 * h);
            let phi_end = roll.at(t + h);
            let k1 = derivative(p, &y, &phi_t, &thrust);
            let k2 = derivative(p, &axpy(&y, &k1, 0.5 * h), &phi_mid, &thrust);
            let k3 = derivative(p, &axpy(&y, &k2, 0.5 * h), &phi_mid, &thrust);
            let k4 = derivative(p, &axpy(&y, &k3, h), &phi_end, &thrust);
            for i in 0..4 {
                for l in 0..L {
                    y[i][l] += h / 6.0 * (k1[i][l] + 2.0 * (k2[i][l] + k3[i][l]) + k4[i][l]);
                }
            }
            for l in 0..L {
                y[0][l] = y[0][l].max(p.speed_min_mps);
            }
            t += h;
            phi_t = phi_end;
        }
        sample(q, &y);
    }
    std::array::from_fn(|l| State::new(y[0][l], y[1][l], y[2][l], y[3][l]).with_roll(phi_t[l]))
}

/// One aircraft flying one constant command with the lagged model.
#[derive(Debug, Clone, Copy)]
pub struct Flight {
    p: AircraftParams,
    start: State,
    u: Control,
}

impl Flight {
    pub fn new(p: &AircraftParams, s: &State, u: &Control) -> Self {
        Self {
            p: *p,
            start: *s,
            u: *u,
        }
    }

    /// State `t` s after the start (integrated from the start on every call).
    pub fn at(&self, t: f64) -> State {
        if t <= 0.0 {
            return self.start;
        }
        let [end] = fly(&self.p, &[self.start], &[self.u], t, 1, |_, _| {});
        end
    }
}

/// Fly `W` (at most [`LANES`](super::lanes::LANES)) candidates' aircraft from `start` under
/// `u` and sample each at `t = q dt`, `q = 1..=count`, into the first `W` lanes of
/// `xs[q - 1]`, `ys[q - 1]`; returns the end states.
#[inline(always)]
pub fn sample_lanes<const W: usize>(
    p: &AircraftParams,
    start: &[State; W],
    u: &[Control; W],
    dt: f64,
    count: usize,
    xs: &mut [Lanes],
    ys: &mut [Lanes],
) -> [State; W] {
    fly(p, start, u, dt, count, |q, y| {
        for l in 0..W {
            (xs[q - 1][l], ys[q - 1][l]) = (y[2][l], y[3][l]);
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::lanes::LANES;
    use crate::model::DragLaw;
    use rand::{Rng, SeedableRng};

    /// A 2 kg plane: 22 m/s trim at 4 N, roll lag 0.4 s, 1.2 rad/s roll-rate limit.
    fn plane() -> AircraftParams {
        AircraftParams {
            g_mps2: 9.8,
            drag_n: 4.0,
            drag: DragLaw::Quadratic,
            drag_ref_speed_mps: 22.0,
            roll_tau_s: 0.4,
            roll_rate_max_rad_s: 1.2,
            roll_delay_s: 0.0,
            turn_gain: 1.0,
            weight_n: 20.0,
            thrust_min_n: 0.0,
            thrust_max_n: 12.0,
            roll_max_rad: 0.785,
            speed_min_mps: 10.0,
            turn_law: TurnLaw::Tan,
        }
    }

    /// The reference: all five states (roll included, as its own ODE) by RK4 at 0.1 ms.
    fn reference(p: &AircraftParams, s: &State, u: &Control, t: f64) -> State {
        let h = 1e-4;
        let n = (t / h).round() as usize;
        let f = |t: f64, y: [f64; 5]| {
            // Without a lag, roll meets the command within one reference step; nothing moves
            // it during the dead time.
            let lag = if t < p.roll_delay_s {
                0.0
            } else {
                (u.roll_rad - y[4]) / p.roll_tau_s.max(h)
            };
            let dphi = if p.roll_rate_max_rad_s > 0.0 {
                lag.clamp(-p.roll_rate_max_rad_s, p.roll_rate_max_rad_s)
            } else {
                lag
            };
            let v = y[0].max(p.speed_min_mps);
            let a = p.g_mps2 * (u.thrust_n - p.drag_at(v)) / p.weight_n;
            let a = if y[0] <= p.speed_min_mps && a < 0.0 {
                0.0
            } else {
                a
            };
            [
                a,
                p.turn_gain * p.g_mps2 * y[4].tan() / v,
                v * y[1].cos(),
                v * y[1].sin(),
                dphi,
            ]
        };
        let add = |y: [f64; 5], k: [f64; 5], w: f64| std::array::from_fn(|i| y[i] + w * k[i]);
        let mut y = [s.v_mps, s.psi_rad, s.x_m, s.y_m, s.roll_rad];
        if p.roll_tau_s == 0.0 && p.roll_rate_max_rad_s == 0.0 && p.roll_delay_s == 0.0 {
            y[4] = u.roll_rad;
        }
        for q in 0..n {
            let t = q as f64 * h;
            let k1 = f(t, y);
            let k2 = f(t + h / 2.0, add(y, k1, h / 2.0));
            let k3 = f(t + h / 2.0, add(y, k2, h / 2.0));
            let k4 = f(t + h, add(y, k3, h));
            y = std::array::from_fn(|i| y[i] + h / 6.0 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]));
            y[0] = y[0].max(p.speed_min_mps);
        }
        State::new(y[0], y[1], y[2], y[3]).with_roll(y[4])
    }

    #[test]
    fn matches_a_fine_integration_over_a_horizon() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let mut worst: f64 = 0.0;
        for case in 0..200 {
            let mut p = plane();
            // Also the lag alone, the rate limit alone, and neither (roll applied at once).
            match case % 6 {
                1 => p.roll_rate_max_rad_s = 0.0,
                2 => p.roll_tau_s = 0.0,
                3 => p.drag = DragLaw::Constant,
                4 => p.turn_gain = 0.745,
                // ArduPlane SITL's roll: 0.21 s dead time, 0.08 s lag, 1.55 rad/s.
                5 => (p.roll_delay_s, p.roll_tau_s, p.roll_rate_max_rad_s) = (0.21, 0.08, 1.55),
                _ => {}
            }
            let s = State::new(
                rng.random_range(12.0..30.0),
                rng.random_range(-3.0..3.0),
                rng.random_range(-50.0..50.0),
                rng.random_range(-50.0..50.0),
            )
            .with_roll(rng.random_range(-0.7..0.7));
            let u = Control::new(rng.random_range(0.0..12.0), rng.random_range(-0.78..0.78));
            // Over one horizon (1 s) and a shorter interval.
            for t in [0.3, 1.0] {
                let got = Flight::new(&p, &s, &u).at(t);
                let want = reference(&p, &s, &u, t);
                let err = (got.x_m - want.x_m).hypot(got.y_m - want.y_m);
                worst = worst.max(err);
                assert!(err < 1e-3, "case {case} t {t}: {got:?} vs {want:?}");
                assert!((got.v_mps - want.v_mps).abs() < 1e-4, "{got:?} {want:?}");
                assert!(
                    (got.psi_rad - want.psi_rad).abs() < 1e-4,
                    "{got:?} {want:?}"
                );
                assert!(
                    (got.roll_rad - want.roll_rad).abs() < 1e-4,
                    "{got:?} {want:?}"
                );
            }
        }
        eprintln!("largest position difference from the 0.1 ms integration: {worst:.2e} m");
    }

    #[test]
    fn roll_lags_and_is_rate_limited() {
        let p = plane();
        let s = State::new(22.0, 0.0, 0.0, 0.0);
        let u = Control::new(4.0, 0.6);
        // Rate limited at first: 1.2 rad/s for (0.6 - 1.2 * 0.4) / 1.2 = 0.1 s.
        let a = Flight::new(&p, &s, &u).at(0.05);
        assert!((a.roll_rad - 0.06).abs() < 1e-12, "{a:?}");
        // Then the lag: r tau = 0.48 rad left at 0.1 s, e^-1 of it one time constant later.
        let b = Flight::new(&p, &s, &u).at(0.5);
        assert!(
            (b.roll_rad - (0.6 - 0.48 * (-1.0f64).exp())).abs() < 1e-12,
            "{b:?}"
        );
    }

    #[test]
    fn speed_settles_at_the_trim_of_its_thrust() {
        let p = plane();
        let s = State::new(22.0, 0.0, 0.0, 0.0);
        // 9 N trims at 22 sqrt(9 / 4) = 33 m/s.
        let e = Flight::new(&p, &s, &Control::new(9.0, 0.0)).at(120.0);
        assert!((e.v_mps - 33.0).abs() < 1e-3, "{e:?}");
        assert!((p.drag_at(33.0) - 9.0).abs() < 1e-12);
        // No thrust: it slows to the floor and stays there.
        let e = Flight::new(&p, &s, &Control::new(0.0, 0.0)).at(60.0);
        assert_eq!(e.v_mps, p.speed_min_mps);
    }

    #[test]
    fn lanes_agree_with_one_aircraft() {
        let p = plane();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
        let start: [State; LANES] = std::array::from_fn(|_| {
            State::new(
                rng.random_range(12.0..30.0),
                rng.random_range(-3.0..3.0),
                1.0,
                2.0,
            )
            .with_roll(rng.random_range(-0.7..0.7))
        });
        let u: [Control; LANES] = std::array::from_fn(|_| {
            Control::new(rng.random_range(0.0..12.0), rng.random_range(-0.78..0.78))
        });
        let (mut xs, mut ys) = ([[0.0; LANES]; 10], [[0.0; LANES]; 10]);
        let end = sample_lanes(&p, &start, &u, 0.1, 10, &mut xs, &mut ys);
        for l in 0..LANES {
            let one = Flight::new(&p, &start[l], &u[l]).at(1.0);
            // Same step length (0.1 s in three steps ten times vs. one second in thirty): the
            // arithmetic is the same but time is accumulated differently; agree to 1e-9.
            assert!((one.x_m - end[l].x_m).abs() < 1e-9, "{one:?} {:?}", end[l]);
            assert!((xs[9][l] - end[l].x_m).abs() == 0.0 && (ys[9][l] - end[l].y_m).abs() == 0.0);
        }
    }
}
