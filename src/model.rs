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

use serde::{Deserialize, Serialize};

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
}

impl State {
    pub const fn new(v_mps: f64, psi_rad: f64, x_m: f64, y_m: f64) -> Self {
        Self { v_mps, psi_rad, x_m, y_m }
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
    /// Aerodynamic drag, N (constant).
    pub drag_n: f64,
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
    /// Longitudinal acceleration for thrust `t`, m/s^2.
    #[inline]
    pub fn accel(&self, thrust_n: f64) -> f64 {
        self.g_mps2 * (thrust_n - self.drag_n) / self.weight_n
    }

    /// The turn law's numerator `c`, so that `psi' = c / v`.
    #[inline]
    pub fn turn_numerator(&self, roll_rad: f64) -> f64 {
        match self.turn_law {
            TurnLaw::Sin => self.g_mps2 * roll_rad.sin(),
            TurnLaw::Tan => self.g_mps2 * roll_rad.tan(),
        }
    }

    /// Thrust that holds speed (T = D), N.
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

/// The closed-form trajectory of one aircraft under one constant control: everything that does
/// not depend on the time is computed once here, so sampling it many times is cheap.
#[derive(Debug, Clone, Copy)]
pub struct Arc {
    v0: f64,
    psi0: f64,
    x0: f64,
    y0: f64,
    /// Acceleration until the floor is met.
    a: f64,
    /// Turn-law numerator.
    c: f64,
    /// Speed floor.
    v_min: f64,
    /// Time at which the speed meets the floor (infinite if never).
    t_floor: f64,
    /// `1 / (2a + ic)` as (re, im), or NaN if the series is used.
    inv_re: f64,
    inv_im: f64,
    /// `v0^2 e^{i psi0}`.
    w0_re: f64,
    w0_im: f64,
}

/// Below this `|2a + ic|` the closed form's division loses precision; use the series.
const SERIES_EPS: f64 = 1e-6;

impl Arc {
    pub fn new(p: &AircraftParams, s: &State, u: &Control) -> Self {
        let v0 = s.v_mps.max(p.speed_min_mps);
        let a = p.accel(u.thrust_n);
        let c = p.turn_numerator(u.roll_rad);
        let t_floor = if a < 0.0 { ((p.speed_min_mps - v0) / a).max(0.0) } else { f64::INFINITY };
        let (sn, cs) = s.psi_rad.sin_cos();
        let den = 4.0 * a * a + c * c;
        let (inv_re, inv_im) = if den.sqrt() < SERIES_EPS {
            (f64::NAN, f64::NAN)
        } else {
            (2.0 * a / den, -c / den)
        };
        Self {
            v0,
            psi0: s.psi_rad,
            x0: s.x_m,
            y0: s.y_m,
            a,
            c,
            v_min: p.speed_min_mps,
            t_floor,
            inv_re,
            inv_im,
            w0_re: v0 * v0 * cs,
            w0_im: v0 * v0 * sn,
        }
    }

    /// State at time `t` (s) after the start of the arc.
    #[inline]
    pub fn at(&self, t: f64) -> State {
        if t <= self.t_floor {
            self.accelerating(t)
        } else {
            // Flying at the floor speed after t_floor: a constant-speed turn from there.
            let s1 = self.accelerating(self.t_floor);
            let tail = Arc {
                v0: self.v_min,
                psi0: s1.psi_rad,
                x0: s1.x_m,
                y0: s1.y_m,
                a: 0.0,
                c: self.c,
                v_min: self.v_min,
                t_floor: f64::INFINITY,
                inv_re: if self.c.abs() < SERIES_EPS { f64::NAN } else { 0.0 },
                inv_im: if self.c.abs() < SERIES_EPS { f64::NAN } else { -1.0 / self.c },
                w0_re: self.v_min * self.v_min * s1.psi_rad.cos(),
                w0_im: self.v_min * self.v_min * s1.psi_rad.sin(),
            };
            tail.accelerating(t - self.t_floor)
        }
    }

    /// The closed form without the floor (valid for `t <= t_floor`).
    #[inline]
    fn accelerating(&self, t: f64) -> State {
        let v = self.v0 + self.a * t;
        let dpsi = if self.a == 0.0 {
            self.c * t / self.v0
        } else {
            (self.c / self.a) * (v / self.v0).ln()
        };
        let psi = self.psi0 + dpsi;
        if self.inv_re.is_nan() {
            // |2a + ic| tiny: z' = v e^{i psi} with psi - psi0 ~ c t / v0, to second order.
            let (sn, cs) = self.psi0.sin_cos();
            let along = self.v0 * t + 0.5 * self.a * t * t;
            let across = 0.5 * self.c * t * t;
            return State::new(
                v,
                psi,
                self.x0 + along * cs - across * sn,
                self.y0 + along * sn + across * cs,
            );
        }
        let (sn, cs) = psi.sin_cos();
        let num_re = v * v * cs - self.w0_re;
        let num_im = v * v * sn - self.w0_im;
        State::new(
            v,
            psi,
            self.x0 + num_re * self.inv_re - num_im * self.inv_im,
            self.y0 + num_re * self.inv_im + num_im * self.inv_re,
        )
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
        [x[0] + w * k[0], x[1] + w * k[1], x[2] + w * k[2], x[3] + w * k[3]]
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
