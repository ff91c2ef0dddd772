//! Fleet configuration: the typed TOML schema (`#[serde(deny_unknown_fields)]`, units in field
//! names) and its one-time validation. Every error names the offending field and value.
//!
//! All times in the config are simulated seconds. Defaults reproduce the paper's aircraft and an
//! easy plant (no lag, wind, noise or parameter error); see `configs/fleet_paper_exp1.toml`.

use std::net::SocketAddr;
use std::path::Path;

use serde::Deserialize;

use crate::error::ConfigError;
use crate::plant::{Aircraft, PlantOptions, TurnLaw};

/// A whole fleet: shared clock, origin, default rates and the vehicles.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FleetConfig {
    /// Simulated time runs this many times faster than the wall clock.
    #[serde(default = "one")]
    pub speedup: f64,
    /// Guided mode reverts to cruise when no valid setpoint arrived for this long (PX4 COM_OF_LOSS_T).
    #[serde(default = "one")]
    pub setpoint_timeout_s: f64,
    /// When true vehicles start disarmed and must be armed (MAV_CMD_COMPONENT_ARM_DISARM) before GUIDED.
    #[serde(default)]
    pub require_arming: bool,
    /// Fixed integration step of the plant, simulated seconds (at most 0.01).
    #[serde(default = "default_physics_dt")]
    pub physics_dt_s: f64,
    /// Seed for noise and packet-drop random streams (each vehicle mixes in its sys_id).
    #[serde(default)]
    pub seed: u64,
    pub origin: OriginConfig,
    #[serde(default)]
    pub rates_hz: RatesConfig,
    /// Fleet-wide aircraft parameters (each vehicle may override single fields).
    #[serde(default)]
    pub aircraft: AircraftConfig,
    /// Fleet-wide plant difficulty (all off by default).
    #[serde(default)]
    pub plant: PlantConfig,
    #[serde(rename = "vehicle")]
    pub vehicles: Vec<VehicleConfig>,
}

/// Geodetic origin of the shared local North-East frame.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OriginConfig {
    pub lat_deg: f64,
    pub lon_deg: f64,
    /// Altitude AMSL of the origin, metres.
    pub alt_m: f64,
}

/// Default stream rates; 0 disables a stream. Changeable at run time by MAV_CMD_SET_MESSAGE_INTERVAL.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RatesConfig {
    #[serde(default = "one")]
    pub heartbeat: f64,
    #[serde(default = "ten")]
    pub global_position_int: f64,
    #[serde(default = "ten")]
    pub local_position_ned: f64,
    #[serde(default = "twenty")]
    pub attitude: f64,
    #[serde(default = "four")]
    pub vfr_hud: f64,
    #[serde(default = "one")]
    pub sys_status: f64,
}

impl Default for RatesConfig {
    fn default() -> Self {
        Self {
            heartbeat: 1.0,
            global_position_int: 10.0,
            local_position_ned: 10.0,
            attitude: 20.0,
            vfr_hud: 4.0,
            sys_status: 1.0,
        }
    }
}

/// Aircraft parameters of the point-mass model (the paper's values by default).
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AircraftConfig {
    #[serde(default = "default_g")]
    pub g_mps2: f64,
    #[serde(default = "default_drag")]
    pub drag_n: f64,
    #[serde(default = "default_weight")]
    pub weight_n: f64,
    #[serde(default = "default_thrust_max")]
    pub thrust_max_n: f64,
    #[serde(default = "default_roll_max")]
    pub roll_max_rad: f64,
    #[serde(default = "default_speed_min")]
    pub speed_min_mps: f64,
    #[serde(default)]
    pub turn_law: TurnLaw,
}

impl Default for AircraftConfig {
    fn default() -> Self {
        Self {
            g_mps2: default_g(),
            drag_n: default_drag(),
            weight_n: default_weight(),
            thrust_max_n: default_thrust_max(),
            roll_max_rad: default_roll_max(),
            speed_min_mps: default_speed_min(),
            turn_law: TurnLaw::default(),
        }
    }
}

/// Per-vehicle override of single aircraft fields.
#[derive(Debug, Clone, Copy, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AircraftOverride {
    pub g_mps2: Option<f64>,
    pub drag_n: Option<f64>,
    pub weight_n: Option<f64>,
    pub thrust_max_n: Option<f64>,
    pub roll_max_rad: Option<f64>,
    pub speed_min_mps: Option<f64>,
    pub turn_law: Option<TurnLaw>,
}

/// Plant difficulty beyond the controller's model; every field defaults to "off".
#[derive(Debug, Clone, Copy, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantConfig {
    /// First-order roll lag time constant (0 = roll follows the command instantly).
    #[serde(default)]
    pub roll_tau_s: f64,
    /// First-order thrust lag time constant (0 = instant).
    #[serde(default)]
    pub thrust_tau_s: f64,
    /// Constant wind, the velocity of the air mass (towards North / East).
    #[serde(default)]
    pub wind_north_mps: f64,
    #[serde(default)]
    pub wind_east_mps: f64,
    /// Standard deviation of Gaussian noise on reported North/East position.
    #[serde(default)]
    pub position_noise_std_m: f64,
    /// Standard deviation of Gaussian noise on reported heading.
    #[serde(default)]
    pub heading_noise_std_rad: f64,
    /// True drag = drag_n × (1 + drag_error_fraction): the controller's model is off by this much.
    #[serde(default)]
    pub drag_error_fraction: f64,
    /// True weight = weight_n × (1 + weight_error_fraction).
    #[serde(default)]
    pub weight_error_fraction: f64,
}

/// One simulated vehicle.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleConfig {
    pub sys_id: u8,
    /// Initial state in the paper's order: [v m/s, psi rad (clockwise from North), x North m, y East m].
    pub state: [f64; 4],
    /// Fixed altitude above the origin, metres.
    #[serde(default = "default_altitude")]
    pub altitude_m: f64,
    /// `udp:IP:PORT` (default `udp:127.0.0.1:0`) or `tcp:IP:PORT` (TCP server); port 0 = any free port.
    #[serde(default = "default_endpoint")]
    pub endpoint: String,
    #[serde(default)]
    pub aircraft: AircraftOverride,
    #[serde(default)]
    pub faults: FaultsConfig,
}

/// Fault injection of one vehicle, from the config (the library can change the first four later).
#[derive(Debug, Clone, Copy, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultsConfig {
    #[serde(default)]
    pub drop_out_fraction: f64,
    #[serde(default)]
    pub drop_in_fraction: f64,
    #[serde(default)]
    pub latency_s: f64,
    #[serde(default)]
    pub lost: bool,
    /// The vehicle is lost from this simulated time on ...
    pub lost_at_s: Option<f64>,
    /// ... until this simulated time (absent = for good).
    pub resume_at_s: Option<f64>,
}

/// A parsed vehicle endpoint.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Endpoint {
    Udp(SocketAddr),
    Tcp(SocketAddr),
}

impl Endpoint {
    /// Parses `udp:IP:PORT` / `tcp:IP:PORT` (IP literal, IPv6 in brackets).
    pub fn parse(s: &str) -> Option<Endpoint> {
        let (kind, addr) = s.split_once(':')?;
        let addr: SocketAddr = addr.parse().ok()?;
        match kind {
            "udp" => Some(Endpoint::Udp(addr)),
            "tcp" => Some(Endpoint::Tcp(addr)),
            _ => None,
        }
    }
}

fn one() -> f64 {
    1.0
}
fn four() -> f64 {
    4.0
}
fn ten() -> f64 {
    10.0
}
fn twenty() -> f64 {
    20.0
}
fn default_physics_dt() -> f64 {
    0.005
}
fn default_g() -> f64 {
    9.8
}
fn default_drag() -> f64 {
    2000.0
}
fn default_weight() -> f64 {
    10000.0
}
fn default_thrust_max() -> f64 {
    6000.0
}
fn default_roll_max() -> f64 {
    std::f64::consts::FRAC_PI_3
}
fn default_speed_min() -> f64 {
    0.5
}
fn default_altitude() -> f64 {
    100.0
}
fn default_endpoint() -> String {
    "udp:127.0.0.1:0".to_string()
}

impl FleetConfig {
    /// Parses and validates a TOML fleet description.
    pub fn from_toml_str(s: &str) -> Result<FleetConfig, ConfigError> {
        let cfg: FleetConfig = toml::from_str(s).map_err(|e| ConfigError::Parse(e.to_string()))?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Reads, parses and validates a TOML file.
    pub fn from_file(path: impl AsRef<Path>) -> Result<FleetConfig, ConfigError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError::Io {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
        Self::from_toml_str(&text)
    }

    /// The aircraft of vehicle `v` (fleet parameters with its overrides applied).
    pub fn aircraft_of(&self, v: &VehicleConfig) -> Aircraft {
        let a = Aircraft::from(self.aircraft);
        let o = &v.aircraft;
        Aircraft {
            g_mps2: o.g_mps2.unwrap_or(a.g_mps2),
            drag_n: o.drag_n.unwrap_or(a.drag_n),
            weight_n: o.weight_n.unwrap_or(a.weight_n),
            thrust_max_n: o.thrust_max_n.unwrap_or(a.thrust_max_n),
            roll_max_rad: o.roll_max_rad.unwrap_or(a.roll_max_rad),
            speed_min_mps: o.speed_min_mps.unwrap_or(a.speed_min_mps),
            turn_law: o.turn_law.unwrap_or(a.turn_law),
        }
    }

    /// The plant options (difficulty) shared by the fleet.
    pub fn plant_options(&self) -> PlantOptions {
        let p = &self.plant;
        PlantOptions {
            roll_tau_s: p.roll_tau_s,
            thrust_tau_s: p.thrust_tau_s,
            wind_north_mps: p.wind_north_mps,
            wind_east_mps: p.wind_east_mps,
            drag_error_fraction: p.drag_error_fraction,
            weight_error_fraction: p.weight_error_fraction,
        }
    }

    /// Checks every value once; the error names the field and the value.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check(
            "speedup",
            self.speedup,
            |x| x > 0.0 && x <= 1000.0,
            "must be in (0, 1000]",
        )?;
        check(
            "setpoint_timeout_s",
            self.setpoint_timeout_s,
            |x| x > 0.0 && x <= 3600.0,
            "must be in (0, 3600]",
        )?;
        check(
            "physics_dt_s",
            self.physics_dt_s,
            |x| x > 0.0 && x <= 0.01,
            "must be in (0, 0.01]",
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
                |x| (0.0..=1000.0).contains(&x),
                "must be in [0, 1000] (0 = off)",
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
                |x| (0.0..=1000.0).contains(&x),
                "must be in [0, 1000]",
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
            check(
                &f("faults.drop_out_fraction"),
                fl.drop_out_fraction,
                |x| (0.0..=1.0).contains(&x),
                "must be in [0, 1]",
            )?;
            check(
                &f("faults.drop_in_fraction"),
                fl.drop_in_fraction,
                |x| (0.0..=1.0).contains(&x),
                "must be in [0, 1]",
            )?;
            check(
                &f("faults.latency_s"),
                fl.latency_s,
                |x| (0.0..=60.0).contains(&x),
                "must be in [0, 60]",
            )?;
            if let Some(t) = fl.lost_at_s {
                check(&f("faults.lost_at_s"), t, |x| x >= 0.0, "must be >= 0")?;
            }
            if let Some(t) = fl.resume_at_s {
                check(&f("faults.resume_at_s"), t, |x| x >= 0.0, "must be >= 0")?;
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

impl From<AircraftConfig> for Aircraft {
    fn from(a: AircraftConfig) -> Aircraft {
        Aircraft {
            g_mps2: a.g_mps2,
            drag_n: a.drag_n,
            weight_n: a.weight_n,
            thrust_max_n: a.thrust_max_n,
            roll_max_rad: a.roll_max_rad,
            speed_min_mps: a.speed_min_mps,
            turn_law: a.turn_law,
        }
    }
}

fn check_aircraft(prefix: &str, a: &Aircraft) -> Result<(), ConfigError> {
    let f = |name: &str| format!("{prefix}.{name}");
    check(
        &f("g_mps2"),
        a.g_mps2,
        |x| x > 0.0 && x < 100.0,
        "must be in (0, 100)",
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
        |x| x > 0.0 && x < 1.0e8,
        "must be in (0, 1e8)",
    )?;
    check(
        &f("thrust_max_n"),
        a.thrust_max_n,
        |x| x > 0.0 && x < 1.0e8,
        "must be in (0, 1e8)",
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
        |x| x > 0.0 && x < 1.5,
        "must be in (0, 1.5)",
    )?;
    check(
        &f("speed_min_mps"),
        a.speed_min_mps,
        |x| x > 0.0 && x < 1000.0,
        "must be in (0, 1000)",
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

fn invalid(field: &str, value: &str, reason: &str) -> ConfigError {
    ConfigError::Invalid {
        field: field.to_string(),
        value: value.to_string(),
        reason: reason.to_string(),
    }
}
