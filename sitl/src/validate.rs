//! One-time validation of a parsed [`FleetConfig`]: every numeric value is range-checked, ids
//! are unique, endpoints parse and fault windows are ordered. Each error names the field (with
//! the vehicle index, e.g. `vehicle[2].faults.latency_s`) and the offending value.

use crate::config::AircraftOverride;
use crate::config::{AircraftConfig, Endpoint, FleetConfig, Personality};
use crate::error::ConfigError;
use crate::plant::Aircraft;

impl FleetConfig {
    /// Checks every value once; the error names the field and the value.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check(
            "speedup",
            self.speedup,
            |x| (0.001..=1000.0).contains(&x),
            "must be in [0.001, 1000]",
        )?;
        check(
            "setpoint_timeout_s",
            self.setpoint_timeout_s,
            |x| (0.01..=3600.0).contains(&x),
            "must be in [0.01, 3600]",
        )?;
        check(
            "setpoint_max_late_s",
            self.setpoint_max_late_s,
            |x| x > 0.0 && x <= 3600.0,
            "must be in (0, 3600]",
        )?;
        check(
            "physics_dt_s",
            self.physics_dt_s,
            |x| (1e-5..=0.01).contains(&x),
            "must be in [1e-5, 0.01]",
        )?;
        let o = &self.origin;
        check(
            "origin.lat_deg",
            o.lat_deg,
            |x| x.abs() < 89.0,
            "must be in (-89, 89)",
        )?;
        check(
            "origin.lon_deg",
            o.lon_deg,
            |x| x.abs() <= 180.0,
            "must be in [-180, 180]",
        )?;
        check(
            "origin.alt_m",
            o.alt_m,
            |x| x.abs() < 1.0e5,
            "must be finite, |alt| < 1e5",
        )?;
        let r = &self.rates_hz;
        for (name, rate) in [
            ("rates_hz.heartbeat", r.heartbeat),
            ("rates_hz.global_position_int", r.global_position_int),
            ("rates_hz.local_position_ned", r.local_position_ned),
            ("rates_hz.attitude", r.attitude),
            ("rates_hz.vfr_hud", r.vfr_hud),
            ("rates_hz.sys_status", r.sys_status),
        ] {
            check(
                name,
                rate,
                |x| x == 0.0 || (0.01..=1000.0).contains(&x),
                "must be 0 (off) or in [0.01, 1000]",
            )?;
        }
        check_aircraft("aircraft", &Aircraft::from(self.aircraft))?;
        let p = &self.plant;
        for (name, value) in [
            ("plant.roll_tau_s", p.roll_tau_s),
            ("plant.thrust_tau_s", p.thrust_tau_s),
            ("plant.position_noise_std_m", p.position_noise_std_m),
            ("plant.heading_noise_std_rad", p.heading_noise_std_rad),
        ] {
            check(
                name,
                value,
                |x| x == 0.0 || (1e-3..=1000.0).contains(&x),
                "must be 0 (off) or in [0.001, 1000]",
            )?;
        }
        for (name, value) in [
            ("plant.wind_north_mps", p.wind_north_mps),
            ("plant.wind_east_mps", p.wind_east_mps),
        ] {
            check(
                name,
                value,
                |x| x.abs() <= 1000.0,
                "must be finite, |wind| <= 1000",
            )?;
        }
        for (name, value) in [
            ("plant.drag_error_fraction", p.drag_error_fraction),
            ("plant.weight_error_fraction", p.weight_error_fraction),
        ] {
            check(
                name,
                value,
                |x| x > -0.9 && x < 10.0,
                "must be in (-0.9, 10)",
            )?;
        }
        if let Some(sg) = &self.signing {
            sg.load_key()?;
        }
        self.check_personality()?;
        if self.vehicles.is_empty() {
            return Err(invalid(
                "vehicle",
                "[]",
                "at least one [[vehicle]] is required",
            ));
        }
        let mut seen = [false; 256];
        for (i, v) in self.vehicles.iter().enumerate() {
            let f = |name: &str| format!("vehicle[{i}].{name}");
            if v.sys_id == 0 {
                return Err(invalid(&f("sys_id"), "0", "must be in 1..=255"));
            }
            if seen[usize::from(v.sys_id)] {
                return Err(invalid(
                    &f("sys_id"),
                    &v.sys_id.to_string(),
                    "duplicate sys_id",
                ));
            }
            seen[usize::from(v.sys_id)] = true;
            let a = self.aircraft_of(v);
            check_aircraft(&f("aircraft"), &a)?;
            let [speed, psi, x, y] = v.state;
            check(
                &f("state[0] (v)"),
                speed,
                |s| s >= a.speed_min_mps && s < 1000.0,
                "must be in [speed_min_mps, 1000)",
            )?;
            if self.personality == Personality::ArdupilotPlane {
                check(
                    &f("state[0] (v)"),
                    speed,
                    |s| s >= self.ardupilot_plane().speed_min_mps,
                    "must be >= ardupilot_plane.speed_min_mps",
                )?;
                if v.aircraft != AircraftOverride::default() {
                    return Err(invalid(
                        &f("aircraft"),
                        &format!("{:?}", v.aircraft),
                        "not used by personality ardupilot-plane (set [ardupilot_plane] instead)",
                    ));
                }
            }
            check(
                &f("state[1] (psi)"),
                psi,
                |p| p.abs() <= 100.0,
                "must be finite, |psi| <= 100 rad",
            )?;
            check(
                &f("state[2] (x)"),
                x,
                |p| p.abs() <= 1.0e6,
                "must be finite, |x| <= 1e6 m",
            )?;
            check(
                &f("state[3] (y)"),
                y,
                |p| p.abs() <= 1.0e6,
                "must be finite, |y| <= 1e6 m",
            )?;
            check(
                &f("altitude_m"),
                v.altitude_m,
                |h| h.abs() < 1.0e5,
                "must be finite, |alt| < 1e5",
            )?;
            if Endpoint::parse(&v.endpoint).is_none() {
                return Err(invalid(
                    &f("endpoint"),
                    &format!("{:?}", v.endpoint),
                    "expected udp:IP:PORT or tcp:IP:PORT, e.g. udp:127.0.0.1:0",
                ));
            }
            let fl = &v.faults;
            crate::faults::Faults::from(fl)
                .check()
                .map_err(|(field, value, reason)| {
                    invalid(&f(&format!("faults.{field}")), &value.to_string(), reason)
                })?;
            if let Some(t) = fl.lost_at_s {
                check(
                    &f("faults.lost_at_s"),
                    t,
                    |x| (0.0..=1.0e9).contains(&x),
                    "must be in [0, 1e9]",
                )?;
            }
            if let Some(t) = fl.reboot_at_s {
                check(&f("faults.reboot_at_s"), t, |x| x >= 0.0, "must be >= 0")?;
            }
            check(
                &f("faults.reboot_silent_s"),
                fl.reboot_silent_s,
                |x| (0.0..=600.0).contains(&x),
                "must be in [0, 600]",
            )?;
            if let Some(m) = fl.mode_change {
                check(
                    &f("faults.mode_change.at_s"),
                    m.at_s,
                    |x| x >= 0.0,
                    "must be >= 0",
                )?;
            }
            if let Some(t) = fl.resume_at_s {
                check(
                    &f("faults.resume_at_s"),
                    t,
                    |x| (0.0..=1.0e9).contains(&x),
                    "must be in [0, 1e9]",
                )?;
                match fl.lost_at_s {
                    None => {
                        return Err(invalid(
                            &f("faults.resume_at_s"),
                            &t.to_string(),
                            "needs faults.lost_at_s",
                        ))
                    }
                    Some(l) if t <= l => {
                        return Err(invalid(
                            &f("faults.resume_at_s"),
                            &t.to_string(),
                            "must be after faults.lost_at_s",
                        ))
                    }
                    _ => {}
                }
            }
        }
        Ok(())
    }
}

impl FleetConfig {
    /// The personality's own keys, and generic keys that it would silently ignore.
    fn check_personality(&self) -> Result<(), ConfigError> {
        let Some(ap) = (match self.personality {
            Personality::ArdupilotPlane => Some(self.ardupilot_plane()),
            Personality::Generic => None,
        }) else {
            if self.ardupilot_plane.is_some() {
                return Err(invalid(
                    "ardupilot_plane",
                    "[ardupilot_plane]",
                    "only allowed with personality = \"ardupilot-plane\"",
                ));
            }
            return Ok(());
        };
        let unused = "not used by personality ardupilot-plane";
        if self.setpoint_timeout_s != 1.0 {
            return Err(invalid(
                "setpoint_timeout_s",
                &self.setpoint_timeout_s.to_string(),
                &format!("{unused} (use ardupilot_plane.guided_timeout_s)"),
            ));
        }
        if self.setpoint_max_late_s != default_max_late() {
            return Err(invalid(
                "setpoint_max_late_s",
                &self.setpoint_max_late_s.to_string(),
                &format!("{unused} (ArduPlane ignores SET_ATTITUDE_TARGET.time_boot_ms)"),
            ));
        }
        let p = &self.plant;
        for (name, value, instead) in [
            (
                "plant.roll_tau_s",
                p.roll_tau_s,
                "ardupilot_plane.roll_tau_s",
            ),
            (
                "plant.thrust_tau_s",
                p.thrust_tau_s,
                "nothing: throttle acts at once",
            ),
            (
                "plant.drag_error_fraction",
                p.drag_error_fraction,
                "ardupilot_plane.drag_coeff_n_per_mps2",
            ),
            (
                "plant.weight_error_fraction",
                p.weight_error_fraction,
                "ardupilot_plane.weight_n",
            ),
        ] {
            if value != 0.0 {
                return Err(invalid(
                    name,
                    &value.to_string(),
                    &format!("{unused} (use {instead})"),
                ));
            }
        }
        let (a, d) = (self.aircraft, AircraftConfig::default());
        for (name, value, default) in [
            ("aircraft.g_mps2", a.g_mps2, d.g_mps2),
            ("aircraft.drag_n", a.drag_n, d.drag_n),
            ("aircraft.weight_n", a.weight_n, d.weight_n),
            ("aircraft.thrust_max_n", a.thrust_max_n, d.thrust_max_n),
            ("aircraft.roll_max_rad", a.roll_max_rad, d.roll_max_rad),
            ("aircraft.speed_min_mps", a.speed_min_mps, d.speed_min_mps),
        ] {
            if value.to_bits() != default.to_bits() {
                return Err(invalid(
                    name,
                    &value.to_string(),
                    &format!("{unused} (set [ardupilot_plane] instead)"),
                ));
            }
        }
        if a.turn_law != d.turn_law {
            return Err(invalid(
                "aircraft.turn_law",
                &format!("{:?}", a.turn_law),
                &format!("{unused} (it always turns with tan)"),
            ));
        }
        let f = |name: &str| format!("ardupilot_plane.{name}");
        check(
            &f("guided_timeout_s"),
            ap.guided_timeout_s,
            |x| (0.01..=3600.0).contains(&x),
            "must be in [0.01, 3600]",
        )?;
        check(
            &f("roll_tau_s"),
            ap.roll_tau_s,
            |x| (1e-3..=10.0).contains(&x),
            "must be in [0.001, 10]",
        )?;
        check(
            &f("roll_rate_max_rad_s"),
            ap.roll_rate_max_rad_s,
            |x| (1e-3..=100.0).contains(&x),
            "must be in [0.001, 100]",
        )?;
        check(
            &f("throttle_slew_per_s"),
            ap.throttle_slew_per_s,
            |x| x == 0.0 || (1e-3..=100.0).contains(&x),
            "must be 0 (at once) or in [0.001, 100]",
        )?;
        check(
            &f("hud_airspeed_ratio"),
            ap.hud_airspeed_ratio,
            |x| (0.5..=1.5).contains(&x),
            "must be in [0.5, 1.5]",
        )?;
        check(
            &f("roll_delay_s"),
            ap.roll_delay_s,
            |x| (0.0..=2.0).contains(&x),
            "must be in [0, 2]",
        )?;
        check(
            &f("turn_rate_factor"),
            ap.turn_rate_factor,
            |x| x > 0.1 && x <= 2.0,
            "must be in (0.1, 2]",
        )?;
        check(
            &f("roll_max_rad"),
            ap.roll_max_rad,
            |x| (1e-3..1.5).contains(&x),
            "must be in [0.001, 1.5)",
        )?;
        check(
            &f("g_mps2"),
            ap.g_mps2,
            |x| (0.1..100.0).contains(&x),
            "must be in [0.1, 100)",
        )?;
        for (name, value) in [
            ("weight_n", ap.weight_n),
            ("thrust_max_n", ap.thrust_max_n),
            ("drag_coeff_n_per_mps2", ap.drag_coeff_n_per_mps2),
        ] {
            check(
                &f(name),
                value,
                |x| (1e-6..1.0e8).contains(&x),
                "must be in [1e-6, 1e8)",
            )?;
        }
        check(
            &f("trim_throttle_frac"),
            ap.trim_throttle_frac,
            |x| (1e-3..=1.0).contains(&x),
            "must be in [0.001, 1]",
        )?;
        check(
            &f("speed_min_mps"),
            ap.speed_min_mps,
            |x| (0.01..1000.0).contains(&x),
            "must be in [0.01, 1000)",
        )?;
        let params = ap.plane_params();
        let v_trim = params.trim_airspeed_mps(ap.trim_throttle_frac);
        if v_trim < ap.speed_min_mps {
            return Err(invalid(
                &f("trim_throttle_frac"),
                &ap.trim_throttle_frac.to_string(),
                &format!("trims to {v_trim:.2} m/s, below ardupilot_plane.speed_min_mps"),
            ));
        }
        // A radius too tight for the roll limit is widened in flight, as ArduPlane does.
        check(
            &f("loiter_radius_m"),
            ap.loiter_radius_m,
            |x| (1.0..=1.0e5).contains(&x),
            "must be in [1, 1e5]",
        )?;
        if crate::ardupilot::mode_by_name(&ap.initial_mode).is_none() {
            return Err(invalid(
                &f("initial_mode"),
                &format!("{:?}", ap.initial_mode),
                "must be one of LOITER, CRUISE, FBWA, RTL, GUIDED",
            ));
        }
        Ok(())
    }
}

fn check_aircraft(prefix: &str, a: &Aircraft) -> Result<(), ConfigError> {
    let f = |name: &str| format!("{prefix}.{name}");
    check(
        &f("g_mps2"),
        a.g_mps2,
        |x| (0.1..100.0).contains(&x),
        "must be in [0.1, 100)",
    )?;
    check(
        &f("drag_n"),
        a.drag_n,
        |x| (0.0..1.0e7).contains(&x),
        "must be in [0, 1e7)",
    )?;
    check(
        &f("weight_n"),
        a.weight_n,
        |x| (1e-3..1.0e8).contains(&x),
        "must be in [0.001, 1e8)",
    )?;
    check(
        &f("thrust_max_n"),
        a.thrust_max_n,
        |x| (1e-3..1.0e8).contains(&x),
        "must be in [0.001, 1e8)",
    )?;
    if a.thrust_max_n < a.drag_n {
        return Err(invalid(
            &f("thrust_max_n"),
            &a.thrust_max_n.to_string(),
            "must be >= drag_n (trim thrust T = D)",
        ));
    }
    check(
        &f("roll_max_rad"),
        a.roll_max_rad,
        |x| (1e-3..1.5).contains(&x),
        "must be in [0.001, 1.5)",
    )?;
    check(
        &f("speed_min_mps"),
        a.speed_min_mps,
        |x| (0.01..1000.0).contains(&x),
        "must be in [0.01, 1000)",
    )?;
    Ok(())
}

fn check(
    field: &str,
    value: f64,
    ok: impl Fn(f64) -> bool,
    reason: &str,
) -> Result<(), ConfigError> {
    if value.is_finite() && ok(value) {
        Ok(())
    } else {
        Err(invalid(field, &value.to_string(), reason))
    }
}

fn default_max_late() -> f64 {
    FleetConfig::default_setpoint_max_late_s()
}

fn invalid(field: &str, value: &str, reason: &str) -> ConfigError {
    ConfigError::Invalid {
        field: field.to_string(),
        value: value.to_string(),
        reason: reason.to_string(),
    }
}
