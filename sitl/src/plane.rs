//! The plant of the `ardupilot-plane` personality: a small fixed-wing plane as ArduPlane flies it,
//! seen from its attitude and throttle demands. Integrated with RK4 at the fleet's fixed step.
//!
//! State (v, psi, x, y, phi) with
//!
//! - roll: a first-order lag towards the demand, delayed by `roll_delay_s`, with time constant
//!   `roll_tau_s` and a rate limit: `phi' = clamp((phi_d(t - delay) - phi) / tau, -p_max,
//!   p_max)`; `|phi_d| <= roll_max_rad`;
//! - airspeed: `W/g v' = u T_max - k v^2` with throttle `u` in [0, 1] and quadratic drag
//!   `D = k v^2`, so the trim airspeed at throttle `u` is `sqrt(u T_max / k)` and a small speed
//!   step relaxes with the time constant `W / (2 g k v)`; `v >= speed_min_mps`;
//! - turn: `psi' = turn_rate_factor · g tan(phi) / v` (1 = a coordinated turn);
//! - `x' = v cos psi + wind_n`, `y' = v sin psi + wind_e` (altitude is held by the autopilot).
//!
//! `psi` is continuous (not wrapped). The throttle follows its demand at most
//! `throttle_slew_per_s` per second (ArduPlane THR_SLEWRATE; 0 = at once).

use std::collections::VecDeque;

/// Parameters of the plane (see `[ardupilot_plane]` in the fleet config).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlaneParams {
    pub g_mps2: f64,
    pub weight_n: f64,
    pub thrust_max_n: f64,
    /// k in D = k v², N/(m/s)².
    pub drag_coeff_n_per_mps2: f64,
    pub roll_tau_s: f64,
    pub roll_rate_max_rad_s: f64,
    pub roll_max_rad: f64,
    pub speed_min_mps: f64,
    /// Dead time from a roll demand to the start of the roll response, s (0 = none).
    pub roll_delay_s: f64,
    /// psi' = turn_rate_factor · g tan(phi) / v.
    pub turn_rate_factor: f64,
    /// Largest throttle change per second, fraction/s (0 = at once).
    pub throttle_slew_per_s: f64,
}

impl PlaneParams {
    /// Airspeed at which throttle `u` balances the drag, m/s: `sqrt(u T_max / k)`.
    pub fn trim_airspeed_mps(&self, throttle_frac: f64) -> f64 {
        (throttle_frac.clamp(0.0, 1.0) * self.thrust_max_n / self.drag_coeff_n_per_mps2).sqrt()
    }

    /// Throttle that holds airspeed `v`: `k v² / T_max`, clamped to [0, 1].
    pub fn trim_throttle_frac(&self, v_mps: f64) -> f64 {
        (self.drag_coeff_n_per_mps2 * v_mps * v_mps / self.thrust_max_n).clamp(0.0, 1.0)
    }

    /// Time constant of a small airspeed change around `v`, s: `W / (2 g k v)`.
    pub fn speed_tau_s(&self, v_mps: f64) -> f64 {
        self.weight_n / (2.0 * self.g_mps2 * self.drag_coeff_n_per_mps2 * v_mps)
    }
}

/// Physical state of the plane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlaneState {
    pub v_mps: f64,
    pub psi_rad: f64,
    pub x_m: f64,
    pub y_m: f64,
    pub roll_rad: f64,
}

/// Time derivatives of [`PlaneState`].
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PlaneDerivative {
    pub v: f64,
    pub psi: f64,
    pub x: f64,
    pub y: f64,
    pub roll: f64,
}

/// The plane: parameters, wind, state and the current demands.
#[derive(Debug, Clone)]
pub struct PlanePlant {
    params: PlaneParams,
    wind_north_mps: f64,
    wind_east_mps: f64,
    pub state: PlaneState,
    /// The latest roll demand.
    roll_cmd_rad: f64,
    /// The demand the roll follows now (the latest one, `roll_delay_s` ago).
    roll_active_rad: f64,
    /// Demands not yet active: (simulated time they become active, roll).
    roll_pending: VecDeque<(f64, f64)>,
    /// The plant's own time, s (sum of the steps).
    time_s: f64,
    /// The throttle demand and the throttle now (slewing towards it).
    throttle_cmd_frac: f64,
    throttle_frac: f64,
}

impl PlanePlant {
    /// A plane at `(v, psi, x, y)`, wings level, at the throttle that trims `v`.
    pub fn new(params: PlaneParams, wind_mps: (f64, f64), initial: [f64; 4]) -> Self {
        let v = initial[0].max(params.speed_min_mps);
        Self {
            params,
            wind_north_mps: wind_mps.0,
            wind_east_mps: wind_mps.1,
            state: PlaneState {
                v_mps: v,
                psi_rad: initial[1],
                x_m: initial[2],
                y_m: initial[3],
                roll_rad: 0.0,
            },
            roll_cmd_rad: 0.0,
            roll_active_rad: 0.0,
            roll_pending: VecDeque::new(),
            time_s: 0.0,
            throttle_cmd_frac: params.trim_throttle_frac(v),
            throttle_frac: params.trim_throttle_frac(v),
        }
    }

    pub fn params(&self) -> &PlaneParams {
        &self.params
    }

    /// Sets the demands: roll clamped to ±roll_max_rad (acting `roll_delay_s` later), throttle
    /// to [0, 1] (slewing at `throttle_slew_per_s`).
    pub fn command(&mut self, roll_rad: f64, throttle_frac: f64) {
        let r = self.params.roll_max_rad;
        let roll = roll_rad.clamp(-r, r);
        self.throttle_cmd_frac = throttle_frac.clamp(0.0, 1.0);
        if self.params.throttle_slew_per_s <= 0.0 {
            self.throttle_frac = self.throttle_cmd_frac;
        }
        if roll == self.roll_cmd_rad {
            return;
        }
        self.roll_cmd_rad = roll;
        if self.params.roll_delay_s > 0.0 {
            let at = self.time_s + self.params.roll_delay_s;
            self.roll_pending.push_back((at, roll));
        } else {
            self.roll_active_rad = roll;
        }
    }

    pub fn roll_cmd_rad(&self) -> f64 {
        self.roll_cmd_rad
    }

    /// The throttle now (after the slew), 0..1.
    pub fn throttle_frac(&self) -> f64 {
        self.throttle_frac
    }

    /// The throttle demand, 0..1.
    pub fn throttle_cmd_frac(&self) -> f64 {
        self.throttle_cmd_frac
    }

    /// Thrust now, N.
    pub fn thrust_n(&self) -> f64 {
        self.throttle_frac * self.params.thrust_max_n
    }

    /// Ground velocity (North, East), m/s.
    pub fn ground_velocity(&self) -> (f64, f64) {
        let s = &self.state;
        (
            s.v_mps * s.psi_rad.cos() + self.wind_north_mps,
            s.v_mps * s.psi_rad.sin() + self.wind_east_mps,
        )
    }

    /// Derivative at the current state.
    pub fn derivative_now(&self) -> PlaneDerivative {
        self.derivative(&self.state)
    }

    fn derivative(&self, s: &PlaneState) -> PlaneDerivative {
        let p = &self.params;
        let v = s.v_mps.max(p.speed_min_mps);
        let mut dv = p.g_mps2 * (self.thrust_n() - p.drag_coeff_n_per_mps2 * v * v) / p.weight_n;
        if s.v_mps <= p.speed_min_mps && dv < 0.0 {
            dv = 0.0;
        }
        let droll = ((self.roll_active_rad - s.roll_rad) / p.roll_tau_s)
            .clamp(-p.roll_rate_max_rad_s, p.roll_rate_max_rad_s);
        PlaneDerivative {
            v: dv,
            psi: p.turn_rate_factor * p.g_mps2 * s.roll_rad.tan() / v,
            x: v * s.psi_rad.cos() + self.wind_north_mps,
            y: v * s.psi_rad.sin() + self.wind_east_mps,
            roll: droll,
        }
    }

    /// One RK4 step of `dt` seconds with the demands held constant.
    pub fn step(&mut self, dt: f64) {
        while let Some(&(at, roll)) = self.roll_pending.front() {
            if at > self.time_s + 1e-9 {
                break;
            }
            self.roll_active_rad = roll;
            self.roll_pending.pop_front();
        }
        let slew = self.params.throttle_slew_per_s;
        if slew > 0.0 {
            let du = (self.throttle_cmd_frac - self.throttle_frac).clamp(-slew * dt, slew * dt);
            self.throttle_frac += du;
        }
        let s0 = self.state;
        let add = |s: &PlaneState, d: &PlaneDerivative, h: f64| PlaneState {
            v_mps: s.v_mps + h * d.v,
            psi_rad: s.psi_rad + h * d.psi,
            x_m: s.x_m + h * d.x,
            y_m: s.y_m + h * d.y,
            roll_rad: s.roll_rad + h * d.roll,
        };
        let k1 = self.derivative(&s0);
        let k2 = self.derivative(&add(&s0, &k1, dt / 2.0));
        let k3 = self.derivative(&add(&s0, &k2, dt / 2.0));
        let k4 = self.derivative(&add(&s0, &k3, dt));
        let comb = |a: f64, b: f64, c: f64, d: f64| (a + 2.0 * b + 2.0 * c + d) / 6.0;
        let d = PlaneDerivative {
            v: comb(k1.v, k2.v, k3.v, k4.v),
            psi: comb(k1.psi, k2.psi, k3.psi, k4.psi),
            x: comb(k1.x, k2.x, k3.x, k4.x),
            y: comb(k1.y, k2.y, k3.y, k4.y),
            roll: comb(k1.roll, k2.roll, k3.roll, k4.roll),
        };
        let mut s = add(&s0, &d, dt);
        s.v_mps = s.v_mps.max(self.params.speed_min_mps);
        let r = self.params.roll_max_rad;
        s.roll_rad = s.roll_rad.clamp(-r, r);
        self.state = s;
        self.time_s += dt;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> PlaneParams {
        PlaneParams {
            g_mps2: 9.80665,
            weight_n: 20.0,
            thrust_max_n: 12.0,
            drag_coeff_n_per_mps2: 6.0 / 484.0,
            roll_tau_s: 0.5,
            roll_rate_max_rad_s: 1.0,
            roll_max_rad: std::f64::consts::FRAC_PI_4,
            speed_min_mps: 9.0,
            roll_delay_s: 0.0,
            turn_rate_factor: 1.0,
            throttle_slew_per_s: 0.0,
        }
    }

    fn run(p: &mut PlanePlant, seconds: f64) {
        let n = (seconds / 0.005).round() as usize;
        for _ in 0..n {
            p.step(0.005);
        }
    }

    #[test]
    fn small_roll_step_is_a_first_order_lag() {
        // 0.2 rad: the initial rate 0.2 / 0.5 = 0.4 rad/s stays below the 1 rad/s limit.
        let mut p = PlanePlant::new(params(), (0.0, 0.0), [22.0, 0.0, 0.0, 0.0]);
        p.command(0.2, p.throttle_frac());
        run(&mut p, 0.5);
        let expect = 0.2 * (1.0 - (-1.0f64).exp());
        assert!(
            (p.state.roll_rad - expect).abs() < 1e-6,
            "{}",
            p.state.roll_rad
        );
        run(&mut p, 2.5);
        assert!((p.state.roll_rad - 0.2).abs() < 1e-3);
    }

    #[test]
    fn large_roll_step_is_rate_limited_then_lags() {
        // 0.7 rad: (0.7 - phi) / 0.5 > 1 rad/s until phi = 0.2, reached after 0.2 s at 1 rad/s;
        // from there on the lag: phi = 0.7 - 0.5 exp(-(t - 0.2) / 0.5).
        let mut p = PlanePlant::new(params(), (0.0, 0.0), [22.0, 0.0, 0.0, 0.0]);
        p.command(0.7, p.throttle_frac());
        run(&mut p, 0.1);
        assert!(
            (p.state.roll_rad - 0.1).abs() < 1e-9,
            "{}",
            p.state.roll_rad
        );
        assert!((p.derivative_now().roll - 1.0).abs() < 1e-12);
        run(&mut p, 0.1);
        assert!(
            (p.state.roll_rad - 0.2).abs() < 1e-3,
            "{}",
            p.state.roll_rad
        );
        run(&mut p, 0.5);
        let expect = 0.7 - 0.5 * (-1.0f64).exp();
        assert!(
            (p.state.roll_rad - expect).abs() < 2e-3,
            "{}",
            p.state.roll_rad
        );
        // The demand is limited to ROLL_LIMIT (45°).
        p.command(1.2, 0.5);
        assert!((p.roll_cmd_rad() - std::f64::consts::FRAC_PI_4).abs() < 1e-12);
        run(&mut p, 5.0);
        assert!((p.state.roll_rad - std::f64::consts::FRAC_PI_4).abs() < 1e-4);
    }

    #[test]
    fn roll_demand_acts_after_the_delay() {
        let a = PlaneParams {
            roll_delay_s: 0.25,
            ..params()
        };
        let mut p = PlanePlant::new(a, (0.0, 0.0), [22.0, 0.0, 0.0, 0.0]);
        p.command(0.2, 0.5);
        run(&mut p, 0.25);
        assert_eq!(p.state.roll_rad, 0.0, "nothing during the dead time");
        run(&mut p, 0.5);
        let expect = 0.2 * (1.0 - (-1.0f64).exp());
        assert!(
            (p.state.roll_rad - expect).abs() < 1e-6,
            "{}",
            p.state.roll_rad
        );
        // A demand repeated every step does not restart the delay.
        for _ in 0..200 {
            p.command(-0.1, 0.5);
            p.step(0.005);
        }
        assert!(p.state.roll_rad < 0.0, "{}", p.state.roll_rad);
    }

    #[test]
    fn throttle_slews() {
        let a = PlaneParams {
            throttle_slew_per_s: 1.0,
            ..params()
        };
        let mut p = PlanePlant::new(a, (0.0, 0.0), [22.0, 0.0, 0.0, 0.0]);
        p.command(0.0, 0.9);
        run(&mut p, 0.2);
        assert!(
            (p.throttle_frac() - 0.7).abs() < 1e-9,
            "{}",
            p.throttle_frac()
        );
        run(&mut p, 0.3);
        assert_eq!(p.throttle_frac(), 0.9);
        assert_eq!(p.throttle_cmd_frac(), 0.9);
    }

    #[test]
    fn airspeed_trims_with_throttle() {
        let a = params();
        assert!((a.trim_airspeed_mps(0.5) - 22.0).abs() < 1e-12);
        for u in [0.3, 0.5, 0.8, 1.0] {
            let mut p = PlanePlant::new(a, (0.0, 0.0), [22.0, 0.0, 0.0, 0.0]);
            p.command(0.0, u);
            run(&mut p, 60.0);
            let want = (u * 12.0 / (6.0 / 484.0)).sqrt();
            assert!(
                (p.state.v_mps - want).abs() < 1e-3 * want,
                "u {u}: v {} want {want}",
                p.state.v_mps
            );
            assert!((a.trim_throttle_frac(want) - u).abs() < 1e-9);
        }
    }

    #[test]
    fn small_speed_step_relaxes_with_the_speed_time_constant() {
        let a = params();
        let tau = a.speed_tau_s(22.0);
        let v1 = 22.5;
        let mut p = PlanePlant::new(a, (0.0, 0.0), [22.0, 0.0, 0.0, 0.0]);
        p.command(0.0, a.trim_throttle_frac(v1));
        run(&mut p, tau);
        // Linearised: 63 % of the way after one time constant.
        let frac = (p.state.v_mps - 22.0) / (v1 - 22.0);
        assert!((frac - 0.632).abs() < 0.02, "{frac} after {tau} s");
    }

    /// The default `[ardupilot_plane]` plant against the ArduPlane SITL measurements it was
    /// fitted to (/work/notes/arduplane_steps.md): roll t63 and peak rate, trim speed per
    /// throttle (ground speed), speed time constant, turn rate.
    #[test]
    fn defaults_reproduce_the_arduplane_sitl_measurements() {
        let a = crate::config::ArdupilotPlaneConfig::default().plane_params();
        // (from deg, to deg, measured t63 s)
        for (from, to, t63) in [
            (0.0f64, 30.0f64, 0.42),
            (0.0, 45.0, 0.54),
            (30.0, -30.0, 0.63),
        ] {
            let mut p = PlanePlant::new(a, (0.0, 0.0), [23.5, 0.0, 0.0, 0.0]);
            // Settled at `from` (the demand active, past the dead time), then the step.
            p.command(from.to_radians(), 0.476);
            run(&mut p, 0.5);
            p.state.roll_rad = from.to_radians();
            p.command(to.to_radians(), 0.476);
            let target = from + 0.632 * (to - from);
            let (mut t, mut peak) = (0.0f64, 0.0f64);
            while (p.state.roll_rad.to_degrees() - target) * (to - from).signum() < 0.0 {
                p.step(0.005);
                t += 0.005;
                peak = peak.max(p.derivative_now().roll.abs().to_degrees());
            }
            assert!(
                (t - t63).abs() < 0.03,
                "{from} -> {to}: t63 {t} s, measured {t63}"
            );
            assert!((84.0..=94.0).contains(&peak), "peak roll rate {peak} deg/s");
        }
        // Settled ground speed per throttle (throttle 0.45..0.9).
        for (u, v) in [
            (0.45, 22.61),
            (0.5, 23.9),
            (0.6, 26.48),
            (0.75, 29.40),
            (0.9, 32.25),
        ] {
            let m = a.trim_airspeed_mps(u);
            assert!((m - v).abs() < 0.3, "throttle {u}: {m} m/s, measured {v}");
        }
        // Speed time constant: measured 2.0-2.7 s on throttle-up steps (22.6..32.2 m/s).
        for v in [23.5, 29.4] {
            let tau = a.speed_tau_s(v);
            assert!((2.0..=3.0).contains(&tau), "{v} m/s: {tau} s");
        }
        // Turn: 0.75 g tan(phi) / V, e.g. 10.0 deg/s at 30 deg and 23.9 m/s.
        let mut p = PlanePlant::new(a, (0.0, 0.0), [23.9, 0.0, 0.0, 0.0]);
        p.state.roll_rad = 30f64.to_radians();
        let rate = p.derivative_now().psi.to_degrees();
        assert!((rate - 10.1).abs() < 0.2, "{rate} deg/s");
    }

    #[test]
    fn coordinated_turn_and_speed_floor() {
        let mut p = PlanePlant::new(params(), (0.0, 0.0), [22.0, 0.0, 0.0, 0.0]);
        p.state.roll_rad = 0.5;
        p.command(0.5, 0.5);
        let rate = p.derivative_now().psi;
        assert!((rate - 9.80665 * 0.5f64.tan() / 22.0).abs() < 1e-12);
        p.params.turn_rate_factor = 0.75;
        let slower = p.derivative_now().psi;
        assert!((slower - 0.75 * rate).abs() < 1e-12);
        p.command(0.0, 0.0);
        run(&mut p, 120.0);
        assert!((p.state.v_mps - 9.0).abs() < 1e-12);
    }
}
