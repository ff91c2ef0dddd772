//! The simulated aircraft: the paper's point-mass model, integrated with RK4 at a fixed step.
//!
//! State (v, psi, x, y) with `v' = g (T - D) / W`, `psi' = g sin(phi) / v` (or `tan`),
//! `x' = v cos psi + wind_n`, `y' = v sin psi + wind_e`. Optional difficulty beyond the
//! controller's model: first-order lags from commanded to actual roll and thrust, a constant wind,
//! and drag/weight errors (true D and W differ from the nominal ones). The speed never drops
//! below `speed_min_mps`. `psi` is kept continuous (not wrapped); telemetry wraps it.

use serde::Deserialize;

/// Which turn law `psi' = g f(phi) / v` uses.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TurnLaw {
    #[default]
    Sin,
    Tan,
}

/// Nominal aircraft parameters (what the controller believes).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aircraft {
    pub g_mps2: f64,
    pub drag_n: f64,
    pub weight_n: f64,
    pub thrust_max_n: f64,
    pub roll_max_rad: f64,
    pub speed_min_mps: f64,
    pub turn_law: TurnLaw,
}

/// Plant difficulty; all zero = exactly the controller's model.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PlantOptions {
    pub roll_tau_s: f64,
    pub thrust_tau_s: f64,
    pub wind_north_mps: f64,
    pub wind_east_mps: f64,
    pub drag_error_fraction: f64,
    pub weight_error_fraction: f64,
}

/// Physical state of one aircraft.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantState {
    pub v_mps: f64,
    pub psi_rad: f64,
    pub x_m: f64,
    pub y_m: f64,
    /// Actual roll (follows the command through the optional lag).
    pub roll_rad: f64,
    /// Actual thrust (follows the command through the optional lag).
    pub thrust_n: f64,
}

/// Time derivatives, used for telemetry rates too.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Derivative {
    pub v: f64,
    pub psi: f64,
    pub x: f64,
    pub y: f64,
    pub roll: f64,
    pub thrust: f64,
}

/// The aircraft being flown: parameters, state and the current command.
#[derive(Debug, Clone)]
pub struct Plant {
    aircraft: Aircraft,
    options: PlantOptions,
    drag_true_n: f64,
    weight_true_n: f64,
    pub state: PlantState,
    roll_cmd_rad: f64,
    thrust_cmd_n: f64,
}

impl Plant {
    /// A plant at `(v, psi, x, y)`, wings level at trim thrust.
    pub fn new(aircraft: Aircraft, options: PlantOptions, initial: [f64; 4]) -> Self {
        let drag_true_n = aircraft.drag_n * (1.0 + options.drag_error_fraction);
        let weight_true_n = aircraft.weight_n * (1.0 + options.weight_error_fraction);
        let trim = drag_true_n.clamp(0.0, aircraft.thrust_max_n);
        Self {
            aircraft,
            options,
            drag_true_n,
            weight_true_n,
            state: PlantState {
                v_mps: initial[0].max(aircraft.speed_min_mps),
                psi_rad: initial[1],
                x_m: initial[2],
                y_m: initial[3],
                roll_rad: 0.0,
                thrust_n: trim,
            },
            roll_cmd_rad: 0.0,
            thrust_cmd_n: trim,
        }
    }

    pub fn aircraft(&self) -> &Aircraft {
        &self.aircraft
    }

    /// Thrust that holds the speed (the true drag): what cruise mode commands.
    pub fn trim_thrust_n(&self) -> f64 {
        self.drag_true_n.clamp(0.0, self.aircraft.thrust_max_n)
    }

    /// Sets the command; roll and thrust are clamped to the aircraft's limits.
    pub fn command(&mut self, roll_rad: f64, thrust_n: f64) {
        let rmax = self.aircraft.roll_max_rad;
        self.roll_cmd_rad = roll_rad.clamp(-rmax, rmax);
        self.thrust_cmd_n = thrust_n.clamp(0.0, self.aircraft.thrust_max_n);
        // Without lag the actuators follow at once.
        if self.options.roll_tau_s <= 0.0 {
            self.state.roll_rad = self.roll_cmd_rad;
        }
        if self.options.thrust_tau_s <= 0.0 {
            self.state.thrust_n = self.thrust_cmd_n;
        }
    }

    pub fn roll_cmd_rad(&self) -> f64 {
        self.roll_cmd_rad
    }

    pub fn thrust_cmd_n(&self) -> f64 {
        self.thrust_cmd_n
    }

    /// Ground velocity (North, East), m/s.
    pub fn ground_velocity(&self) -> (f64, f64) {
        let s = &self.state;
        (
            s.v_mps * s.psi_rad.cos() + self.options.wind_north_mps,
            s.v_mps * s.psi_rad.sin() + self.options.wind_east_mps,
        )
    }

    /// Derivative at the current state.
    pub fn derivative_now(&self) -> Derivative {
        self.derivative(&self.state)
    }

    fn derivative(&self, s: &PlantState) -> Derivative {
        let a = &self.aircraft;
        let o = &self.options;
        // Instant actuators when there is no lag: the command is the actual value.
        let (roll, droll) = if o.roll_tau_s > 0.0 {
            (s.roll_rad, (self.roll_cmd_rad - s.roll_rad) / o.roll_tau_s)
        } else {
            (self.roll_cmd_rad, 0.0)
        };
        let (thrust, dthrust) = if o.thrust_tau_s > 0.0 {
            (
                s.thrust_n,
                (self.thrust_cmd_n - s.thrust_n) / o.thrust_tau_s,
            )
        } else {
            (self.thrust_cmd_n, 0.0)
        };
        let v = s.v_mps.max(a.speed_min_mps);
        let turn = match a.turn_law {
            TurnLaw::Sin => roll.sin(),
            TurnLaw::Tan => roll.tan(),
        };
        let mut dv = a.g_mps2 * (thrust - self.drag_true_n) / self.weight_true_n;
        if s.v_mps <= a.speed_min_mps && dv < 0.0 {
            dv = 0.0;
        }
        Derivative {
            v: dv,
            psi: a.g_mps2 * turn / v,
            x: v * s.psi_rad.cos() + o.wind_north_mps,
            y: v * s.psi_rad.sin() + o.wind_east_mps,
            roll: droll,
            thrust: dthrust,
        }
    }

    /// One RK4 step of `dt` seconds with the command held constant.
    pub fn step(&mut self, dt: f64) {
        let s0 = self.state;
        let add = |s: &PlantState, d: &Derivative, h: f64| PlantState {
            v_mps: s.v_mps + h * d.v,
            psi_rad: s.psi_rad + h * d.psi,
            x_m: s.x_m + h * d.x,
            y_m: s.y_m + h * d.y,
            roll_rad: s.roll_rad + h * d.roll,
            thrust_n: s.thrust_n + h * d.thrust,
        };
        let k1 = self.derivative(&s0);
        let k2 = self.derivative(&add(&s0, &k1, dt / 2.0));
        let k3 = self.derivative(&add(&s0, &k2, dt / 2.0));
        let k4 = self.derivative(&add(&s0, &k3, dt));
        let comb = |a: f64, b: f64, c: f64, d: f64| (a + 2.0 * b + 2.0 * c + d) / 6.0;
        let d = Derivative {
            v: comb(k1.v, k2.v, k3.v, k4.v),
            psi: comb(k1.psi, k2.psi, k3.psi, k4.psi),
            x: comb(k1.x, k2.x, k3.x, k4.x),
            y: comb(k1.y, k2.y, k3.y, k4.y),
            roll: comb(k1.roll, k2.roll, k3.roll, k4.roll),
            thrust: comb(k1.thrust, k2.thrust, k3.thrust, k4.thrust),
        };
        let mut s = add(&s0, &d, dt);
        s.v_mps = s.v_mps.max(self.aircraft.speed_min_mps);
        if self.options.roll_tau_s <= 0.0 {
            s.roll_rad = self.roll_cmd_rad;
        }
        if self.options.thrust_tau_s <= 0.0 {
            s.thrust_n = self.thrust_cmd_n;
        }
        self.state = s;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper() -> Aircraft {
        Aircraft {
            g_mps2: 9.8,
            drag_n: 2000.0,
            weight_n: 10000.0,
            thrust_max_n: 6000.0,
            roll_max_rad: std::f64::consts::FRAC_PI_3,
            speed_min_mps: 0.5,
            turn_law: TurnLaw::Sin,
        }
    }

    #[test]
    fn cruise_holds_speed_and_heading() {
        let mut p = Plant::new(paper(), PlantOptions::default(), [2.0, 0.0, 0.0, 20.0]);
        for _ in 0..200 {
            p.step(0.005);
        }
        assert!((p.state.v_mps - 2.0).abs() < 1e-12);
        assert!((p.state.x_m - 2.0).abs() < 1e-9);
        assert!((p.state.y_m - 20.0).abs() < 1e-12);
    }

    #[test]
    fn constant_turn_matches_closed_form() {
        let mut p = Plant::new(paper(), PlantOptions::default(), [20.0, 0.0, 0.0, 0.0]);
        let phi = 30f64.to_radians();
        p.command(phi, 2000.0);
        let t = 3.0;
        for _ in 0..600 {
            p.step(0.005);
        }
        let w = 9.8 * phi.sin() / 20.0;
        assert!((p.state.psi_rad - w * t).abs() < 1e-9);
        let r = 20.0 / w;
        assert!((p.state.x_m - r * (w * t).sin()).abs() < 1e-6);
        assert!((p.state.y_m - r * (1.0 - (w * t).cos())).abs() < 1e-6);
    }

    #[test]
    fn speed_floor_holds() {
        let mut p = Plant::new(paper(), PlantOptions::default(), [1.0, 0.0, 0.0, 0.0]);
        p.command(0.0, 0.0);
        for _ in 0..1000 {
            p.step(0.005);
        }
        assert!((p.state.v_mps - 0.5).abs() < 1e-12);
    }

    #[test]
    fn roll_lag_is_first_order() {
        let opts = PlantOptions {
            roll_tau_s: 0.5,
            ..PlantOptions::default()
        };
        let mut p = Plant::new(paper(), opts, [20.0, 0.0, 0.0, 0.0]);
        p.command(0.5, 2000.0);
        for _ in 0..100 {
            p.step(0.005);
        }
        let expect = 0.5 * (1.0 - (-0.5f64 / 0.5).exp());
        assert!((p.state.roll_rad - expect).abs() < 1e-6);
    }
}
