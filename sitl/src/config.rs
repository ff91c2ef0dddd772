//! Fleet configuration: the typed TOML schema (`#[serde(deny_unknown_fields)]`, units in field
//! names) and loading. Loading validates once (see `validate.rs`); every error names the
//! offending field and value.
//!
//! All times in the config are simulated seconds. Defaults reproduce the paper's aircraft and an
//! easy plant (no lag, wind, noise or parameter error); see `configs/fleet_paper_exp1.toml`.

use std::net::SocketAddr;
use std::path::Path;

use serde::Deserialize;

use crate::error::ConfigError;
use crate::plane::PlaneParams;
use crate::plant::{Aircraft, PlantOptions, TurnLaw};

/// Which autopilot the fleet emulates (`personality = "generic" | "ardupilot-plane"`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Personality {
    /// The paper's point-mass plant with a PX4-offboard-like GUIDED (custom modes 1 / 2). Default.
    #[default]
    Generic,
    /// ArduPlane 4.7: its mode numbers, its SET_ATTITUDE_TARGET semantics and a plane-like plant
    /// (see [`crate::ardupilot`] and [`crate::plane`]); parameters in `[ardupilot_plane]`.
    ArdupilotPlane,
}

impl std::fmt::Display for Personality {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Personality::Generic => "generic",
            Personality::ArdupilotPlane => "ardupilot-plane",
        })
    }
}

/// A whole fleet: shared clock, origin, default rates and the vehicles.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FleetConfig {
    /// Which autopilot the vehicles emulate; default `"generic"`.
    #[serde(default)]
    pub personality: Personality,
    /// Simulated time runs this many times faster than the wall clock.
    #[serde(default = "one")]
    pub speedup: f64,
    /// Guided mode reverts to cruise when no valid setpoint arrived for this long (PX4 COM_OF_LOSS_T).
    #[serde(default = "one")]
    pub setpoint_timeout_s: f64,
    /// Generic personality: a SET_ATTITUDE_TARGET whose `time_boot_ms` (the vehicle time it was
    /// meant to take effect; 0 = not stamped) is more than this many simulated s in the past when
    /// it arrives, or older than the last one applied, is dropped (counted in `setpoints_late`).
    /// Default 0.5. `ardupilot-plane` ignores `time_boot_ms`, as ArduPlane does.
    #[serde(default = "default_setpoint_max_late")]
    pub setpoint_max_late_s: f64,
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
    /// Parameters of the `ardupilot-plane` personality (only allowed with it; defaults if absent).
    pub ardupilot_plane: Option<ArdupilotPlaneConfig>,
    /// MAVLink 2 signing (default: off, signatures are not checked).
    #[serde(default)]
    pub signing: Option<SigningConfig>,
    #[serde(rename = "vehicle")]
    pub vehicles: Vec<VehicleConfig>,
}

/// `[signing]`: every vehicle signs what it sends and ignores every frame not signed with the
/// key (unsigned, MAVLink 1, wrong key, replayed or stale timestamp). The key is never in the
/// TOML: `key_file`, or without it the `WINGMAN_SITL_SIGNING_KEY` environment variable.
#[derive(Debug, Clone, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SigningConfig {
    /// A file holding the 32-byte key (32 raw bytes or 64 hex digits, one trailing newline
    /// allowed), readable by its owner only (mode 600); relative to the working directory.
    /// Default: none, the key comes from `WINGMAN_SITL_SIGNING_KEY` (64 hex digits).
    #[serde(default)]
    pub key_file: Option<std::path::PathBuf>,
    /// The link id the vehicles sign with (default 0).
    #[serde(default)]
    pub link_id: u8,
    /// A key given by the program (library use and tests), before `key_file` and the
    /// environment; never read from the TOML.
    #[serde(skip)]
    pub key: Option<wingman_common::SigningKey>,
}

impl SigningConfig {
    /// Signing with a key the caller holds.
    pub fn with_key(key: wingman_common::SigningKey) -> Self {
        Self {
            key: Some(key),
            ..Self::default()
        }
    }

    /// The key: the one given, else `key_file`, else `WINGMAN_SITL_SIGNING_KEY`. The error
    /// names the file or variable, never the key.
    pub fn load_key(&self) -> Result<wingman_common::SigningKey, ConfigError> {
        if let Some(k) = &self.key {
            return Ok(k.clone());
        }
        let env = wingman_common::signing_key::SITL_KEY_ENV;
        wingman_common::SigningKey::load(self.key_file.as_deref(), env).map_err(|e| {
            ConfigError::Invalid {
                field: "signing.key_file".into(),
                value: match &self.key_file {
                    Some(p) => p.display().to_string(),
                    None => "(none)".into(),
                },
                reason: e.to_string(),
            }
        })
    }
}

/// The `ardupilot-plane` personality: autopilot behaviour and plant, fleet-wide.
///
/// Plant: roll is a first-order lag (`roll_tau_s`) whose rate is limited to
/// `roll_rate_max_rad_s`, roll within ±`roll_max_rad`; `W/g v' = u T_max - k v^2` (throttle
/// `u` 0..1, `k` = `drag_coeff_n_per_mps2`), so the trim airspeed at throttle `u` is
/// `sqrt(u T_max / k)`; `psi' = g tan(phi) / v`; `v >= speed_min_mps`. Which measurement of real
/// ArduPlane SITL each default comes from is in `sitl/README.md`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArdupilotPlaneConfig {
    /// Each GUIDED axis (roll, throttle) falls back this long after its last SET_ATTITUDE_TARGET,
    /// simulated s. Default 3.0 (measured, `/work/shared/ardupilot/README.md`).
    #[serde(default = "default_guided_timeout")]
    pub guided_timeout_s: f64,
    /// Dead time from a roll target to the start of the roll response, s. Default 0.21 (fitted).
    #[serde(default = "default_plane_roll_delay")]
    pub roll_delay_s: f64,
    /// Roll time constant after the dead time, s. Default 0.08 (fitted).
    #[serde(default = "default_plane_roll_tau")]
    pub roll_tau_s: f64,
    /// Roll-rate limit, rad/s. Default 1.55 = 89 °/s (fitted; RLL2SRV_RMAX 90 °/s).
    #[serde(default = "default_plane_roll_rate_max")]
    pub roll_rate_max_rad_s: f64,
    /// Roll limit, rad (ArduPlane ROLL_LIMIT_DEG). Default 45° = 0.7853981633974483.
    #[serde(default = "default_plane_roll_max")]
    pub roll_max_rad: f64,
    /// Turn rate relative to a coordinated turn: psi' = turn_rate_factor · g tan(phi) / v.
    /// Default 0.75 (measured: ArduPlane SITL's plane sideslips).
    #[serde(default = "default_plane_turn_rate_factor")]
    pub turn_rate_factor: f64,
    /// Gravity, m/s². Default 9.80665.
    #[serde(default = "default_plane_g")]
    pub g_mps2: f64,
    /// Weight, N. Default 20 (2 kg; a scale: only thrust_max_n / k and weight_n / k matter).
    #[serde(default = "default_plane_weight")]
    pub weight_n: f64,
    /// Thrust at full throttle, N. Default 16.9 (fitted: trim speed per throttle).
    #[serde(default = "default_plane_thrust_max")]
    pub thrust_max_n: f64,
    /// Quadratic drag coefficient k in D = k v², N/(m/s)². Default 0.0146 (fitted: speed time
    /// constant).
    #[serde(default = "default_plane_drag_coeff")]
    pub drag_coeff_n_per_mps2: f64,
    /// Largest throttle change, fraction/s (ArduPlane THR_SLEWRATE). Default 1.0 (100 %/s).
    #[serde(default = "one")]
    pub throttle_slew_per_s: f64,
    /// Throttle TECS falls back to (CRUISE, LOITER, RTL, GUIDED without a throttle target),
    /// fraction 0..1. Default 0.476: trims AIRSPEED_CRUISE = 22 m/s (VFR_HUD), 23.47 m/s.
    #[serde(default = "default_plane_trim_throttle")]
    pub trim_throttle_frac: f64,
    /// VFR_HUD.airspeed = hud_airspeed_ratio · v (v is the speed through the air, = the ground
    /// speed without wind; ArduPlane SITL reports an airspeed 1.067 times lower). Default 0.937.
    #[serde(default = "default_plane_hud_airspeed_ratio")]
    pub hud_airspeed_ratio: f64,
    /// Speed floor, m/s (no stall model). Default 10.67: AIRSPEED_MIN 10 (VFR_HUD) / 0.937.
    #[serde(default = "default_plane_speed_min")]
    pub speed_min_mps: f64,
    /// Radius of LOITER, RTL and the GUIDED loiter, m, clockwise; widened if the roll limit
    /// cannot hold it. Default 97 (measured radius of ArduPlane SITL's own loiter).
    #[serde(default = "default_plane_loiter_radius")]
    pub loiter_radius_m: f64,
    /// Mode at spawn: `"LOITER"` (default; around the spawn point), `"CRUISE"`, `"FBWA"`,
    /// `"RTL"` or `"GUIDED"`.
    #[serde(default = "default_plane_initial_mode")]
    pub initial_mode: String,
}

impl Default for ArdupilotPlaneConfig {
    fn default() -> Self {
        Self {
            guided_timeout_s: default_guided_timeout(),
            roll_delay_s: default_plane_roll_delay(),
            roll_tau_s: default_plane_roll_tau(),
            roll_rate_max_rad_s: default_plane_roll_rate_max(),
            roll_max_rad: default_plane_roll_max(),
            turn_rate_factor: default_plane_turn_rate_factor(),
            g_mps2: default_plane_g(),
            weight_n: default_plane_weight(),
            thrust_max_n: default_plane_thrust_max(),
            drag_coeff_n_per_mps2: default_plane_drag_coeff(),
            throttle_slew_per_s: one(),
            trim_throttle_frac: default_plane_trim_throttle(),
            hud_airspeed_ratio: default_plane_hud_airspeed_ratio(),
            speed_min_mps: default_plane_speed_min(),
            loiter_radius_m: default_plane_loiter_radius(),
            initial_mode: default_plane_initial_mode(),
        }
    }
}

impl ArdupilotPlaneConfig {
    /// The plant parameters.
    pub fn plane_params(&self) -> PlaneParams {
        PlaneParams {
            g_mps2: self.g_mps2,
            weight_n: self.weight_n,
            thrust_max_n: self.thrust_max_n,
            drag_coeff_n_per_mps2: self.drag_coeff_n_per_mps2,
            roll_tau_s: self.roll_tau_s,
            roll_rate_max_rad_s: self.roll_rate_max_rad_s,
            roll_max_rad: self.roll_max_rad,
            speed_min_mps: self.speed_min_mps,
            roll_delay_s: self.roll_delay_s,
            turn_rate_factor: self.turn_rate_factor,
            throttle_slew_per_s: self.throttle_slew_per_s,
        }
    }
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
#[derive(Debug, Clone, Copy, Default, PartialEq, Deserialize)]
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

/// Fault injection of one vehicle, from the config (the library can change all but the loss
/// window later, `Fleet::set_faults`). Times are simulated s; see `crate::faults`.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultsConfig {
    /// Fraction of outgoing frames dropped, 0..=1. Default 0.
    #[serde(default)]
    pub drop_out_fraction: f64,
    /// Fraction of incoming messages dropped, 0..=1. Default 0.
    #[serde(default)]
    pub drop_in_fraction: f64,
    /// One-way latency, s, each way. Default 0.
    #[serde(default)]
    pub latency_s: f64,
    /// Uniform jitter of each frame's latency, ± s, each way, at most `latency_s`. Default 0.
    #[serde(default)]
    pub jitter_s: f64,
    /// Fraction of frames delivered twice, each way, 0..=1. Default 0.
    #[serde(default)]
    pub duplicate_fraction: f64,
    /// Fraction of frames held back by `reorder_delay_s` (overtaken by later ones), each way,
    /// 0..=1. Default 0.
    #[serde(default)]
    pub reorder_fraction: f64,
    /// Extra delay of a held-back frame, s. Default 0.2.
    #[serde(default = "default_reorder_delay")]
    pub reorder_delay_s: f64,
    /// Sends nothing, ignores everything received. Default false.
    #[serde(default)]
    pub lost: bool,
    /// The vehicle is lost from this simulated time on ...
    pub lost_at_s: Option<f64>,
    /// ... until this simulated time (absent = for good).
    pub resume_at_s: Option<f64>,
    /// The autopilot reboots at this simulated time (default never); see
    /// [`crate::faults::Scheduled`].
    pub reboot_at_s: Option<f64>,
    /// After the reboot it is silent this long (booting), simulated s (default 0).
    #[serde(default)]
    pub reboot_silent_s: f64,
    /// Another ground station sets a mode at a simulated time (default never).
    pub mode_change: Option<crate::faults::ModeChange>,
}

impl Default for FaultsConfig {
    fn default() -> Self {
        Self {
            drop_out_fraction: 0.0,
            drop_in_fraction: 0.0,
            latency_s: 0.0,
            jitter_s: 0.0,
            duplicate_fraction: 0.0,
            reorder_fraction: 0.0,
            reorder_delay_s: default_reorder_delay(),
            lost: false,
            lost_at_s: None,
            resume_at_s: None,
            reboot_at_s: None,
            reboot_silent_s: 0.0,
            mode_change: None,
        }
    }
}

fn default_reorder_delay() -> f64 {
    crate::faults::DEFAULT_REORDER_DELAY_S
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
fn default_setpoint_max_late() -> f64 {
    FleetConfig::default_setpoint_max_late_s()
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
// Defaults of the `ardupilot-plane` personality, fitted to ArduPlane 4.7.0-dev SITL step
// responses (/work/notes/arduplane_steps.md, fit: sitl/bench/fit_arduplane_steps.py); see
// sitl/README.md for which measurement each comes from.
fn default_guided_timeout() -> f64 {
    3.0
}
fn default_plane_roll_delay() -> f64 {
    0.21
}
fn default_plane_roll_tau() -> f64 {
    0.08
}
fn default_plane_roll_rate_max() -> f64 {
    1.55
}
fn default_plane_roll_max() -> f64 {
    std::f64::consts::FRAC_PI_4
}
fn default_plane_turn_rate_factor() -> f64 {
    0.75
}
fn default_plane_g() -> f64 {
    9.80665
}
fn default_plane_weight() -> f64 {
    20.0
}
fn default_plane_thrust_max() -> f64 {
    16.9
}
fn default_plane_drag_coeff() -> f64 {
    0.0146
}
fn default_plane_trim_throttle() -> f64 {
    0.476
}
fn default_plane_hud_airspeed_ratio() -> f64 {
    0.937
}
fn default_plane_speed_min() -> f64 {
    10.67
}
fn default_plane_loiter_radius() -> f64 {
    97.0
}
fn default_plane_initial_mode() -> String {
    "LOITER".to_string()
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

    /// The default of `setpoint_max_late_s`, s.
    pub fn default_setpoint_max_late_s() -> f64 {
        0.5
    }

    /// The `[ardupilot_plane]` parameters (defaults when the table is absent).
    pub fn ardupilot_plane(&self) -> ArdupilotPlaneConfig {
        self.ardupilot_plane.clone().unwrap_or_default()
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
