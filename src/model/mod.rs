//! The paper's point-mass aircraft model (Zhang & Duan, eq. 1) and its exact propagation.
//!
//! State `(v, psi, x, y)`: horizontal speed (m/s), heading (rad, clockwise from North, the MAVLink
//! yaw), and position (m) in a local frame with x = North and y = East. Controls `(T, phi)`: thrust
//! (N) and roll (rad, positive turns right).
//!
//! ```text
//! v'   = g (T - D) / W
//! psi' = g sin(phi) / v        (or g tan(phi) / v, see [`TurnLaw`])
//! x'   = v cos(psi)
//! y'   = v sin(psi)
//! ```
//!
//! Speed floor: the turn rate is singular at v = 0, so the speed never goes below
//! [`AircraftParams::speed_min_mps`]. While the aircraft decelerates it follows `v' = a` until it
//! meets the floor, then flies on at the floor speed (thrust below drag cannot slow it further).
//!
//! With (T, phi) constant the model has an exact closed form. Writing `z = x + i y`,
//! `a = g (T - D) / W` and `c = g sin(phi)` (the turn law's numerator):
//!
//! ```text
//! v(t)   = v0 + a t
//! psi(t) = psi0 + (c / a) ln(v(t) / v0)            (psi0 + c t / v0 when a = 0)
//! z(t)   = z0 + (v(t)^2 e^{i psi(t)} - v0^2 e^{i psi0}) / (2 a + i c)
//! ```
//!
//! The last line follows from `dz/dv = v e^{i psi} / a` with `dpsi/dv = c / (a v)`. When
//! `|2a + ic|` is tiny the division loses precision, and a second-order series is used instead.
//!
//! Beyond the paper (opt-in, [`lagged`]): drag rising with the square of the speed, and roll
//! following the command with a first-order lag and a rate limit, as a real autopilot's roll
//! loop does. That model has no closed form for position; it is integrated numerically, and
//! [`Arc`] picks the closed form only when the parameters are the paper's.

use serde::{Deserialize, Serialize};

pub mod lagged;
pub mod lanes;

/// Which law turns roll into turn rate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum TurnLaw {
    /// `psi' = g sin(phi) / v`, as the paper writes it.
    #[default]
    Sin,
    /// `psi' = g tan(phi) / v`, the usual coordinated turn.
    Tan,
}

/// How drag depends on speed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum DragLaw {
    /// `D = drag_n` whatever the speed, as the paper writes it.
    #[default]
    Constant,
    /// `D = drag_n (v / drag_ref_speed_mps)^2`: the airspeed settles where thrust meets drag,
    /// so each throttle has its trim speed.
    Quadratic,
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

/// One aircraft's state.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct State {
    /// Horizontal speed, m/s.
    pub v_mps: f64,
    /// Heading, rad, clockwise from North. Not wrapped: it accumulates through turns.
    pub psi_rad: f64,
    /// North position, m.
    pub x_m: f64,
    /// East position, m.
    pub y_m: f64,
    /// Current roll, rad: used only by the lagged model (with the paper's model roll is the
    /// command itself). Default 0; left out of serialized records when 0.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub roll_rad: f64,
}

impl State {
    pub const fn new(v_mps: f64, psi_rad: f64, x_m: f64, y_m: f64) -> Self {
        Self {
            v_mps,
            psi_rad,
            x_m,
            y_m,
            roll_rad: 0.0,
        }
    }

    /// The same state with the given current roll.
    pub const fn with_roll(mut self, roll_rad: f64) -> Self {
        self.roll_rad = roll_rad;
        self
    }

    /// `[v, psi, x, y]`, the paper's ordering.
    pub fn to_array(self) -> [f64; 4] {
        [self.v_mps, self.psi_rad, self.x_m, self.y_m]
    }

    pub fn from_array(a: [f64; 4]) -> Self {
        Self::new(a[0], a[1], a[2], a[3])
    }

    /// True if every component is finite.
    pub fn is_finite(&self) -> bool {
        self.to_array().iter().all(|v| v.is_finite())
    }
}

/// One aircraft's control, held constant over a horizon.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct Control {
    /// Thrust, N.
    pub thrust_n: f64,
    /// Roll angle, rad, positive right.
    pub roll_rad: f64,
}

impl Control {
    pub const fn new(thrust_n: f64, roll_rad: f64) -> Self {
        Self { thrust_n, roll_rad }
    }
}

/// Physical constants and control limits of one aircraft type (paper section 5 defaults).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AircraftParams {
    /// Gravity, m/s^2.
    pub g_mps2: f64,
    /// Aerodynamic drag, N: constant (paper), or at `drag_ref_speed_mps` with quadratic drag.
    /// Default 2000.
    pub drag_n: f64,
    /// Drag law: `"constant"` (default, the paper) or `"quadratic"`.
    pub drag: DragLaw,
    /// Speed at which quadratic drag equals `drag_n`, m/s (default 1; unused with constant
    /// drag). With quadratic drag, thrust `T` trims at `drag_ref_speed_mps * sqrt(T / drag_n)`.
    pub drag_ref_speed_mps: f64,
    /// Time constant of the roll response to a roll command, s (default 0: roll follows the
    /// command at once, as in the paper).
    pub roll_tau_s: f64,
    /// Largest roll rate, rad/s (default 0: unlimited).
    pub roll_rate_max_rad_s: f64,
    /// Dead time before roll answers a new command, s (default 0); roll holds its value
    /// meanwhile.
    pub roll_delay_s: f64,
    /// Turn rate relative to the turn law's, `psi' = turn_gain g f(phi) / v` (default 1). A
    /// real airframe may turn slower than the coordinated-turn law at a given bank (ArduPlane
    /// SITL's default plane: 0.745).
    pub turn_gain: f64,
    /// Weight, N.
    pub weight_n: f64,
    /// Thrust lower bound, N.
    pub thrust_min_n: f64,
    /// Thrust upper bound, N.
    pub thrust_max_n: f64,
    /// Roll bound, rad: roll is limited to `[-roll_max_rad, roll_max_rad]`.
    pub roll_max_rad: f64,
    /// Speed floor, m/s: the model never flies slower (the turn rate is singular at 0).
    pub speed_min_mps: f64,
    /// Turn law.
    pub turn_law: TurnLaw,
}

impl Default for AircraftParams {
    fn default() -> Self {
        Self {
            g_mps2: 9.8,
            drag_n: 2000.0,
            drag: DragLaw::Constant,
            drag_ref_speed_mps: 1.0,
            roll_tau_s: 0.0,
            roll_rate_max_rad_s: 0.0,
            roll_delay_s: 0.0,
            turn_gain: 1.0,
            weight_n: 10000.0,
            thrust_min_n: 0.0,
            thrust_max_n: 6000.0,
            roll_max_rad: std::f64::consts::FRAC_PI_3,
            speed_min_mps: 0.5,
            turn_law: TurnLaw::Sin,
        }
    }
}

impl AircraftParams {
    /// True for the paper's model (constant drag, roll applied at once), which has the exact
    /// closed form; otherwise the [`lagged`] model is integrated numerically.
    pub fn is_paper_model(&self) -> bool {
        self.drag == DragLaw::Constant
            && self.roll_tau_s == 0.0
            && self.roll_rate_max_rad_s == 0.0
            && self.roll_delay_s == 0.0
            && self.turn_gain == 1.0
    }

    /// Drag at speed `v`, N.
    #[inline(always)]
    pub fn drag_at(&self, v_mps: f64) -> f64 {
        match self.drag {
            DragLaw::Constant => self.drag_n,
            DragLaw::Quadratic => {
                let r = v_mps / self.drag_ref_speed_mps;
                self.drag_n * r * r
            }
        }
    }

    /// Longitudinal acceleration for thrust `t`, m/s^2 (constant drag).
    #[inline]
    pub fn accel(&self, thrust_n: f64) -> f64 {
        self.g_mps2 * (thrust_n - self.drag_n) / self.weight_n
    }

    /// The turn law's numerator `c`, so that `psi' = c / v`.
    #[inline]
    pub fn turn_numerator(&self, roll_rad: f64) -> f64 {
        let (s, c) = crate::fastmath::sin_cos(roll_rad);
        match self.turn_law {
            TurnLaw::Sin => self.g_mps2 * s,
            TurnLaw::Tan => self.g_mps2 * s / c,
        }
    }

    /// Thrust that holds speed (T = D), N; with quadratic drag, the one that holds
    /// `drag_ref_speed_mps`.
    pub fn trim_thrust_n(&self) -> f64 {
        self.drag_n
    }

    /// Clamp a control into the limits.
    pub fn clamp(&self, u: Control) -> Control {
        Control::new(
            u.thrust_n.clamp(self.thrust_min_n, self.thrust_max_n),
            u.roll_rad.clamp(-self.roll_max_rad, self.roll_max_rad),
        )
    }

    /// Right-hand side of the model, with the speed floor applied to `v'`.
    pub fn derivative(&self, s: &State, u: &Control) -> [f64; 4] {
        let mut a = self.accel(u.thrust_n);
        if s.v_mps <= self.speed_min_mps && a < 0.0 {
            a = 0.0;
        }
        let v = s.v_mps.max(self.speed_min_mps);
        let c = self.turn_numerator(u.roll_rad);
        [a, c / v, v * s.psi_rad.cos(), v * s.psi_rad.sin()]
    }

    /// Exact state after `dt_s` seconds of constant control `u` from `s`.
    pub fn propagate(&self, s: &State, u: &Control, dt_s: f64) -> State {
        Arc::new(self, s, u).at(dt_s)
    }
}

/// Wrap an angle to (-pi, pi] (the definition shared with the simulator).
pub use wingman_common::angle::wrap_pi;

/// The trajectory of one aircraft under one constant control: the paper's closed form
/// ([`ClosedArc`]) when the parameters are the paper's, else the lagged model integrated
/// numerically ([`lagged::Flight`]).
#[derive(Debug, Clone, Copy)]
pub enum Arc {
    Closed(ClosedArc),
    Lagged(lagged::Flight),
}

impl Arc {
    pub fn new(p: &AircraftParams, s: &State, u: &Control) -> Self {
        if p.is_paper_model() {
            Self::Closed(ClosedArc::new(p, s, u))
        } else {
            Self::Lagged(lagged::Flight::new(p, s, u))
        }
    }

    /// State at time `t` (s) after the start of the arc.
    #[inline]
    pub fn at(&self, t: f64) -> State {
        match self {
            Self::Closed(a) => a.at(t),
            Self::Lagged(f) => f.at(t),
        }
    }
}

/// The closed-form trajectory of one aircraft under one constant control: everything that does
/// not depend on the time is computed once here, so sampling it many times is cheap.
#[derive(Debug, Clone, Copy)]
pub struct ClosedArc {
    /// The motion until the speed meets the floor (or for ever).
    first: Segment,
    /// Time at which the speed meets the floor (infinite if never).
    t_floor: f64,
    /// The constant-speed motion at the floor after `t_floor`.
    tail: Option<Segment>,
}

/// Closed form of the model without the floor, from one initial state.
#[derive(Debug, Clone, Copy)]
struct Segment {
    v0: f64,
    psi0: f64,
    x0: f64,
    y0: f64,
    /// Acceleration.
    a: f64,
    /// Turn-law numerator.
    c: f64,
    /// `c / a`, or `c / v0` when `a == 0` (then psi is linear in t).
    k: f64,
    /// `1 / (2a + ic)` as (re, im); `series` when `|2a + ic|` is too small to divide by.
    inv_re: f64,
    inv_im: f64,
    series: bool,
    /// `e^{i psi0}`.
    cos0: f64,
    sin0: f64,
}

/// Below this `|2a + ic|` the closed form's division loses precision; the series is used.
/// The division's rounding error is about `v^2 * 1e-16 / |2a + ic|` m, the series' truncation
/// error about `|a c| t^3` m: both stay below 1e-9 m for the speeds this model flies.
const SERIES_EPS: f64 = 1e-6;

impl Segment {
    fn new(v0: f64, psi0: f64, x0: f64, y0: f64, a: f64, c: f64) -> Self {
        let (sin0, cos0) = crate::fastmath::sin_cos(psi0);
        let den = 4.0 * a * a + c * c;
        let series = den < SERIES_EPS * SERIES_EPS;
        let (inv_re, inv_im) = if series {
            (0.0, 0.0)
        } else {
            (2.0 * a / den, -c / den)
        };
        let k = if a == 0.0 { c / v0 } else { c / a };
        Self {
            v0,
            psi0,
            x0,
            y0,
            a,
            c,
            k,
            inv_re,
            inv_im,
            series,
            cos0,
            sin0,
        }
    }

    #[inline]
    fn at(&self, t: f64) -> State {
        let v = self.v0 + self.a * t;
        let dpsi = if self.a == 0.0 {
            self.k * t
        } else {
            self.k * (v / self.v0).ln()
        };
        let psi = self.psi0 + dpsi;
        if self.series {
            // |2a + ic| tiny: z' = v e^{i psi} with psi - psi0 ~ c t / v0, to second order.
            let along = self.v0 * t + 0.5 * self.a * t * t;
            let across = 0.5 * self.c * t * t;
            return State::new(
                v,
                psi,
                self.x0 + along * self.cos0 - across * self.sin0,
                self.y0 + along * self.sin0 + across * self.cos0,
            );
        }
        let (sn, cs) = crate::fastmath::sin_cos(psi);
        let v2 = v * v;
        let w2 = self.v0 * self.v0;
        let num_re = v2 * cs - w2 * self.cos0;
        let num_im = v2 * sn - w2 * self.sin0;
        State::new(
            v,
            psi,
            self.x0 + num_re * self.inv_re - num_im * self.inv_im,
            self.y0 + num_re * self.inv_im + num_im * self.inv_re,
        )
    }
}

impl ClosedArc {
    pub fn new(p: &AircraftParams, s: &State, u: &Control) -> Self {
        let v0 = s.v_mps.max(p.speed_min_mps);
        let mut a = p.accel(u.thrust_n);
        let c = p.turn_numerator(u.roll_rad);
        if a < 0.0 && v0 <= p.speed_min_mps {
            a = 0.0; // already at the floor: it stays there
        }
        let first = Segment::new(v0, s.psi_rad, s.x_m, s.y_m, a, c);
        if a < 0.0 {
            let t_floor = (p.speed_min_mps - v0) / a;
            let at_floor = first.at(t_floor);
            let tail = Segment::new(
                p.speed_min_mps,
                at_floor.psi_rad,
                at_floor.x_m,
                at_floor.y_m,
                0.0,
                c,
            );
            Self {
                first,
                t_floor,
                tail: Some(tail),
            }
        } else {
            Self {
                first,
                t_floor: f64::INFINITY,
                tail: None,
            }
        }
    }

    /// State at time `t` (s) after the start of the arc.
    #[inline]
    pub fn at(&self, t: f64) -> State {
        match &self.tail {
            Some(tail) if t > self.t_floor => tail.at(t - self.t_floor),
            _ => self.first.at(t),
        }
    }
}

/// Fourth-order Runge-Kutta integration of the model with step `h_s`: the reference that the
/// closed form is tested against, and a plant for anyone who wants one.
pub fn integrate_rk4(p: &AircraftParams, s: &State, u: &Control, dt_s: f64, h_s: f64) -> State {
    let steps = (dt_s / h_s).ceil().max(1.0) as usize;
    let h = dt_s / steps as f64;
    let mut x = s.to_array();
    let f = |x: [f64; 4]| p.derivative(&State::from_array(x), u);
    let add = |x: [f64; 4], k: [f64; 4], w: f64| {
        [
            x[0] + w * k[0],
            x[1] + w * k[1],
            x[2] + w * k[2],
            x[3] + w * k[3],
        ]
    };
    for _ in 0..steps {
        let k1 = f(x);
        let k2 = f(add(x, k1, h / 2.0));
        let k3 = f(add(x, k2, h / 2.0));
        let k4 = f(add(x, k3, h));
        for i in 0..4 {
            x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
        x[0] = x[0].max(p.speed_min_mps);
    }
    State::from_array(x)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use std::f64::consts::PI;

    fn close(a: &State, b: &State, pos_tol: f64, ang_tol: f64) -> bool {
        (a.x_m - b.x_m).abs() <= pos_tol
            && (a.y_m - b.y_m).abs() <= pos_tol
            && (a.v_mps - b.v_mps).abs() <= pos_tol
            && (a.psi_rad - b.psi_rad).abs() <= ang_tol
    }

    #[test]
    fn closed_form_matches_rk4_over_one_horizon() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for law in [TurnLaw::Sin, TurnLaw::Tan] {
            let p = AircraftParams {
                turn_law: law,
                ..Default::default()
            };
            for _ in 0..300 {
                let s = State::new(
                    rng.random_range(0.5..20.0),
                    rng.random_range(-PI..PI),
                    rng.random_range(-50.0..50.0),
                    rng.random_range(-50.0..50.0),
                );
                let u = Control::new(
                    rng.random_range(0.0..6000.0),
                    rng.random_range(-PI / 3.0..PI / 3.0),
                );
                let exact = p.propagate(&s, &u, 1.0);
                let reference = integrate_rk4(&p, &s, &u, 1.0, 1e-3);
                let floored = p.accel(u.thrust_n) < 0.0
                    && s.v_mps + p.accel(u.thrust_n) * 1.0 < p.speed_min_mps;
                let (pt, at) = if floored { (1e-3, 1e-3) } else { (1e-6, 1e-8) };
                assert!(
                    close(&exact, &reference, pt, at),
                    "{law:?} s={s:?} u={u:?}\n exact={exact:?}\n   rk4={reference:?}"
                );
            }
        }
    }

    #[test]
    fn special_cases_are_exact() {
        let p = AircraftParams::default();
        let s = State::new(2.0, 0.3, 1.0, -1.0);
        // T = D, phi = 0: a straight line at constant speed.
        let e = p.propagate(&s, &Control::new(2000.0, 0.0), 2.0);
        assert!((e.x_m - (1.0 + 4.0 * 0.3f64.cos())).abs() < 1e-12);
        assert!((e.y_m - (-1.0 + 4.0 * 0.3f64.sin())).abs() < 1e-12);
        // T = D, phi != 0: a circle of radius v^2 / (g sin phi) at constant speed.
        let u = Control::new(2000.0, 0.5);
        let r = 4.0 / (9.8 * 0.5f64.sin());
        for t in [0.1, 0.7, 3.0] {
            let e = p.propagate(&s, &u, t);
            let rk = integrate_rk4(&p, &s, &u, t, 1e-3);
            assert!(close(&e, &rk, 1e-6, 1e-8), "{e:?} {rk:?}");
            // Distance from the turn centre (to the right of the heading) stays r.
            let cx = 1.0 - r * 0.3f64.sin();
            let cy = -1.0 + r * 0.3f64.cos();
            assert!(((e.x_m - cx).hypot(e.y_m - cy) - r).abs() < 1e-9);
        }
        // Nearly T = D and phi = 0 (the series branch) agrees with RK4 too.
        let u = Control::new(2000.0 + 1e-5, 1e-8);
        let e = p.propagate(&s, &u, 1.0);
        let rk = integrate_rk4(&p, &s, &u, 1.0, 1e-3);
        assert!(close(&e, &rk, 1e-6, 1e-8), "{e:?} {rk:?}");
    }

    #[test]
    fn speed_never_goes_below_the_floor() {
        let p = AircraftParams::default();
        let s = State::new(2.0, 0.0, 0.0, 0.0);
        let u = Control::new(0.0, 0.4);
        for t in [0.1, 0.5, 1.0, 3.0] {
            let e = p.propagate(&s, &u, t);
            assert!(e.v_mps >= p.speed_min_mps - 1e-12, "{e:?}");
            let rk = integrate_rk4(&p, &s, &u, t, 1e-3);
            assert!(close(&e, &rk, 1e-3, 1e-3), "{e:?} {rk:?}");
        }
        // Starting at the floor with thrust below drag: stays at the floor.
        let s = State::new(0.5, 0.0, 0.0, 0.0);
        let e = p.propagate(&s, &Control::new(0.0, 0.0), 1.0);
        assert_eq!(e.v_mps, 0.5);
        assert!((e.x_m - 0.5).abs() < 1e-12);
    }

    #[test]
    fn positive_roll_turns_right() {
        let p = AircraftParams::default();
        let s = State::new(10.0, 0.0, 0.0, 0.0); // heading North
        let e = p.propagate(&s, &Control::new(2000.0, 0.3), 1.0);
        assert!(e.psi_rad > 0.0 && e.y_m > 0.0, "{e:?}");
    }

    #[test]
    fn wrap_pi_range() {
        for (a, w) in [
            (0.0, 0.0),
            (PI, PI),
            (-PI, PI),
            (3.0 * PI, PI),
            (2.5 * PI, 0.5 * PI),
        ] {
            assert!((wrap_pi(a) - w).abs() < 1e-12, "{a} -> {}", wrap_pi(a));
        }
        assert!((wrap_pi(-0.5 * PI) + 0.5 * PI).abs() < 1e-12);
        assert!((wrap_pi(1.5 * PI) + 0.5 * PI).abs() < 1e-12);
        for i in -100..100 {
            let w = wrap_pi(i as f64 * 0.37);
            assert!(w > -PI && w <= PI);
        }
    }
}
