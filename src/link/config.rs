//! Typed link config: the companion's identity and rates, the telemetry checks, and each
//! vehicle's link (system id, connection string, autopilot profile, control limits). Every struct
//! is serde with `deny_unknown_fields`, units are in the field names, and [`LinkConfig::validate`]
//! names the field and value that is wrong.

use std::collections::HashSet;
use std::path::PathBuf;

use serde::de::IgnoredAny;
use serde::{Deserialize, Serialize};
use wingman_common::signing_key::{SigningKey, COMPANION_KEY_ENV};

use super::conn::Connection;
use super::error::LinkError;
use crate::vehicle::SysId;

/// How a vehicle's autopilot reads SET_ATTITUDE_TARGET and DO_SET_MODE.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, Hash)]
#[serde(rename_all = "kebab-case")]
pub enum Profile {
    /// common.xml semantics (and the bundled `wingman-sitl`): type_mask 7, thrust = T / T_max,
    /// custom modes GUIDED = 2, CRUISE = 1.
    #[default]
    Generic,
    /// PX4 fixed-wing offboard: as generic; OFFBOARD = custom main mode 6.
    Px4,
    /// ArduPlane: type_mask 134, throttle = thrust x 100 %; GUIDED = 15, CRUISE = 7, FBWA = 5.
    ArdupilotPlane,
}

impl Profile {
    /// How long the autopilot keeps flying the last setpoint once the stream of setpoints
    /// stops, before its own fallback takes over, s: PX4 leaves offboard after COM_OF_LOSS_T
    /// (default 1 s), as the bundled fleet does after its `setpoint_timeout_s` (default 1 s);
    /// ArduPlane holds a GUIDED attitude target for 3 s (`ArduPlane/mode_guided.cpp`).
    pub fn setpoint_hold_s(self) -> f64 {
        match self {
            Profile::Generic | Profile::Px4 => 1.0,
            Profile::ArdupilotPlane => 3.0,
        }
    }

    /// The rolls the autopilot's fallback may then fly, as fractions of its bank (the
    /// mission's `fallback_roll_rad`), positive right: the bundled fleet and PX4's offboard
    /// loss level the wings (CRUISE; PX4's hold is a wide loiter, about level for the seconds
    /// an obstacle is predicted);
    /// ArduPlane's GUIDED turns back to where GUIDED was entered, hard (about 55 degrees on
    /// SITL, whose ROLL_LIMIT_DEG is 65), to loiter there (`sitl/src/ardupilot.rs`), a turn
    /// to either side for all the companion knows of that point.
    pub fn fallback_rolls_frac(self) -> &'static [f64] {
        match self {
            Profile::Generic | Profile::Px4 => &[0.0],
            Profile::ArdupilotPlane => &[-1.0, 1.0],
        }
    }
}

impl std::fmt::Display for Profile {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Profile::Generic => "generic",
            Profile::Px4 => "px4",
            Profile::ArdupilotPlane => "ardupilot-plane",
        })
    }
}

/// A geodetic origin for the shared local frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Origin {
    pub lat_deg: f64,
    pub lon_deg: f64,
    /// Altitude (AMSL), m; informational (the frame is horizontal).
    #[serde(default)]
    pub alt_m: f64,
}

/// Telemetry rates requested with MAV_CMD_SET_MESSAGE_INTERVAL, Hz (of the vehicle's clock).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TelemetryRates {
    pub global_position_int_hz: f64,
    pub attitude_hz: f64,
}

impl Default for TelemetryRates {
    fn default() -> Self {
        Self {
            global_position_int_hz: 10.0,
            attitude_hz: 10.0,
        }
    }
}

/// MAVLink 2 message signing (optional): every frame sent is signed; received frames must be
/// signed with the same key unless `allow_unsigned_in`. The key is never in the TOML: it is read
/// from `key_file` or, without one, from the `WINGMAN_SIGNING_KEY` environment variable
/// ([`wingman_common::signing_key`]).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SigningSettings {
    /// A file holding the 32-byte key (32 raw bytes or 64 hex digits, one trailing newline
    /// allowed), readable by its owner only (mode 600); relative to the working directory.
    /// Default: none, the key comes from `WINGMAN_SIGNING_KEY` (64 hex digits).
    #[serde(default)]
    pub key_file: Option<PathBuf>,
    /// The signature's link id (default 0).
    #[serde(default)]
    pub link_id: u8,
    /// Accept unsigned frames too (e.g. while migrating a fleet; default false).
    #[serde(default)]
    pub allow_unsigned_in: bool,
    /// No longer accepted (a key in the TOML is a key in plain text): present, it is an error
    /// that says where the key goes instead. Its value is never kept or shown.
    #[serde(default, skip_serializing)]
    pub secret_key_hex: Option<IgnoredAny>,
    /// A key given by the program itself (library use and tests), before `key_file` and the
    /// environment. Never read from or written to a config file.
    #[serde(skip)]
    pub key: Option<SigningKey>,
}

impl SigningSettings {
    /// Signing with a key the caller holds.
    pub fn with_key(key: SigningKey) -> Self {
        Self {
            key: Some(key),
            ..Self::default()
        }
    }

    /// The key: the one given, else `key_file`, else `WINGMAN_SIGNING_KEY`. The error names the
    /// field, file or variable, never the key.
    pub fn secret_key(&self) -> Result<SigningKey, LinkError> {
        if self.secret_key_hex.is_some() {
            return Err(LinkError::config(
                "signing.secret_key_hex",
                "<not shown>",
                &format!(
                    "keys are not read from the config any more: put the key in a file only you can read and set signing.key_file, or set the {COMPANION_KEY_ENV} environment variable (64 hex digits); then remove secret_key_hex and change the key, it was in plain text"
                ),
            ));
        }
        if let Some(k) = &self.key {
            return Ok(k.clone());
        }
        SigningKey::load(self.key_file.as_deref(), COMPANION_KEY_ENV).map_err(|e| {
            let value = match &self.key_file {
                Some(p) => p.display().to_string(),
                None => "(none)".to_string(),
            };
            LinkError::config("signing.key_file", value, &e.to_string())
        })
    }
}

/// The link layer's config (one per companion).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LinkConfig {
    /// The companion's own MAVLink system id (component is always 191, onboard computer).
    pub companion_sys_id: SysId,
    /// HEARTBEAT rate on every link, mission-clock Hz.
    pub heartbeat_rate_hz: f64,
    /// SET_ATTITUDE_TARGET streaming rate per vehicle, mission-clock Hz.
    pub setpoint_rate_hz: f64,
    /// Requested telemetry rates.
    pub telemetry_rates_hz: TelemetryRates,
    /// Origin of the shared frame; if absent, the first fix of `reference_sys_id`.
    pub origin: Option<Origin>,
    /// The vehicle whose first fix is the origin when `origin` is absent (default: the first
    /// configured vehicle).
    pub reference_sys_id: Option<SysId>,
    /// Below this ground speed the course comes from `hdg` (or ATTITUDE.yaw), m/s.
    pub min_course_speed_mps: f64,
    /// Optional: a position jump implying more than this ground speed is rejected, m/s.
    /// Default none: fixes are judged against the track predicted from the last one and the
    /// aircraft's `max_accel_mps2`, whatever its speed.
    pub max_speed_mps: Option<f64>,
    /// The aircraft's largest acceleration, along and across its track together, m/s²: a fix
    /// farther off the predicted track than this allows is rejected. Default: derived from the
    /// mission's `[aircraft]` (thrust, drag, weight, roll limit), else 50.
    pub max_accel_mps2: Option<f64>,
    /// One-way link delay assumed for a vehicle that does not answer TIMESYNC, mission s:
    /// telemetry is dated this much before its fastest arrival and setpoints are planned to take
    /// effect this much after they are sent. Default 0 (at most 5).
    pub latency_bound_s: f64,
    /// TIMESYNC requests per second on every link, to measure each vehicle's delay and clock
    /// offset, mission-clock Hz. Default 2; 0 = never (then `latency_bound_s` is used).
    pub timesync_rate_hz: f64,
    /// A vehicle with no accepted telemetry for this long is stale (no setpoints), mission s.
    pub telemetry_timeout_s: f64,
    /// Wait this long for a COMMAND_ACK before retrying, wall-clock s.
    pub command_ack_timeout_s: f64,
    /// Send a command this many times before giving up.
    pub command_attempts: u32,
    /// MAVLink 2 signing; absent = unsigned (signed frames in are accepted unverified).
    pub signing: Option<SigningSettings>,
}

impl Default for LinkConfig {
    fn default() -> Self {
        Self {
            companion_sys_id: 250,
            heartbeat_rate_hz: 1.0,
            setpoint_rate_hz: 10.0,
            telemetry_rates_hz: TelemetryRates::default(),
            origin: None,
            reference_sys_id: None,
            min_course_speed_mps: 0.5,
            max_speed_mps: None,
            max_accel_mps2: None,
            latency_bound_s: 0.0,
            timesync_rate_hz: 2.0,
            telemetry_timeout_s: 1.0,
            command_ack_timeout_s: 0.5,
            command_attempts: 3,
            signing: None,
        }
    }
}

fn default_component_id() -> u8 {
    1
}

/// One vehicle on one link.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleLink {
    /// The vehicle's MAVLink system id.
    pub sys_id: SysId,
    /// Its autopilot's component id (default 1).
    #[serde(default = "default_component_id")]
    pub component_id: u8,
    /// Connection string: `udpin:HOST:PORT`, `udpout:HOST:PORT`, `tcpout:HOST:PORT`,
    /// `tcpin:HOST:PORT`, `serial:PATH:BAUD`. Vehicles with the same string share one link.
    pub connection: String,
    /// Autopilot profile.
    #[serde(default)]
    pub profile: Profile,
    /// Thrust at full throttle, N (thrust field = T / thrust_max_n).
    pub thrust_max_n: f64,
    /// Roll limit, rad.
    pub roll_max_rad: f64,
}

/// `v` finite and in `[lo, hi]` (no subnormal rate, no 1e20 timeout).
fn within(field: &str, v: f64, lo: f64, hi: f64) -> Result<(), LinkError> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(())
    } else {
        Err(LinkError::config(
            field,
            v,
            &format!("must be in [{lo}, {hi}]"),
        ))
    }
}

impl LinkConfig {
    /// Check every field of the config and of the vehicle list.
    pub fn validate(&self, vehicles: &[VehicleLink]) -> Result<(), LinkError> {
        if self.companion_sys_id == 0 {
            return Err(LinkError::config("companion_sys_id", 0, "must be 1..=255"));
        }
        within("heartbeat_rate_hz", self.heartbeat_rate_hz, 0.01, 100.0)?;
        within("setpoint_rate_hz", self.setpoint_rate_hz, 0.1, 1000.0)?;
        within(
            "telemetry_rates_hz.global_position_int_hz",
            self.telemetry_rates_hz.global_position_int_hz,
            0.01,
            1000.0,
        )?;
        within(
            "telemetry_rates_hz.attitude_hz",
            self.telemetry_rates_hz.attitude_hz,
            0.01,
            1000.0,
        )?;
        if let Some(v) = self.max_speed_mps {
            within("max_speed_mps", v, 0.1, 1e4)?;
        }
        if let Some(a) = self.max_accel_mps2 {
            within("max_accel_mps2", a, 0.01, 1e4)?;
        }
        within("latency_bound_s", self.latency_bound_s, 0.0, 5.0)?;
        within("timesync_rate_hz", self.timesync_rate_hz, 0.0, 100.0)?;
        within(
            "telemetry_timeout_s",
            self.telemetry_timeout_s,
            0.01,
            3600.0,
        )?;
        within(
            "command_ack_timeout_s",
            self.command_ack_timeout_s,
            1e-3,
            3600.0,
        )?;
        within("min_course_speed_mps", self.min_course_speed_mps, 0.0, 1e4)?;
        if !(1..=100).contains(&self.command_attempts) {
            return Err(LinkError::config(
                "command_attempts",
                self.command_attempts,
                "must be in [1, 100]",
            ));
        }
        if let Some(o) = &self.origin {
            if !(o.lat_deg.is_finite() && o.lat_deg.abs() <= 90.0) {
                return Err(LinkError::config(
                    "origin.lat_deg",
                    o.lat_deg,
                    "must be in [-90, 90]",
                ));
            }
            if !(o.lon_deg.is_finite() && o.lon_deg.abs() <= 180.0) {
                return Err(LinkError::config(
                    "origin.lon_deg",
                    o.lon_deg,
                    "must be in [-180, 180]",
                ));
            }
            within("origin.alt_m", o.alt_m, -1e5, 1e6)?;
        }
        if let Some(sg) = &self.signing {
            sg.secret_key()?;
        }
        if vehicles.is_empty() {
            return Err(LinkError::config(
                "vehicles",
                "[]",
                "at least one vehicle is needed",
            ));
        }
        let mut seen = HashSet::new();
        for (i, v) in vehicles.iter().enumerate() {
            let f = |name: &str| format!("vehicles[{i}].{name}");
            if v.sys_id == 0 || v.sys_id == self.companion_sys_id {
                return Err(LinkError::config(
                    &f("sys_id"),
                    v.sys_id,
                    "must be 1..=255 and differ from companion_sys_id",
                ));
            }
            if !seen.insert(v.sys_id) {
                return Err(LinkError::config(
                    &f("sys_id"),
                    v.sys_id,
                    "duplicate system id",
                ));
            }
            within(&f("thrust_max_n"), v.thrust_max_n, 1e-3, 1e9)?;
            if !(v.roll_max_rad.is_finite()
                && v.roll_max_rad >= 1e-3
                && v.roll_max_rad < std::f64::consts::FRAC_PI_2)
            {
                return Err(LinkError::config(
                    &f("roll_max_rad"),
                    v.roll_max_rad,
                    "must be in (0, pi/2)",
                ));
            }
            v.connection
                .parse::<Connection>()
                .map_err(|e| LinkError::config(&f("connection"), &v.connection, &e.to_string()))?;
        }
        if let Some(r) = self.reference_sys_id {
            if !seen.contains(&r) {
                return Err(LinkError::config(
                    "reference_sys_id",
                    r,
                    "is not one of the configured vehicles",
                ));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn vehicle(sys_id: u8) -> VehicleLink {
        VehicleLink {
            sys_id,
            component_id: 1,
            connection: "udpin:127.0.0.1:14550".into(),
            profile: Profile::Generic,
            thrust_max_n: 6000.0,
            roll_max_rad: 1.0,
        }
    }

    #[test]
    fn toml_defaults_and_unknown_fields() {
        let c: LinkConfig =
            toml::from_str("setpoint_rate_hz = 20.0\n[origin]\nlat_deg = 1.0\nlon_deg = 2.0\n")
                .expect("parse");
        assert_eq!(c.setpoint_rate_hz, 20.0);
        assert_eq!(c.companion_sys_id, 250);
        assert_eq!(c.origin.map(|o| o.lon_deg), Some(2.0));
        assert!(toml::from_str::<LinkConfig>("setpoint_rate = 20.0").is_err());
        let v: VehicleLink = toml::from_str(
            "sys_id = 3\nconnection = \"udpout:127.0.0.1:5\"\nprofile = \"ardupilot-plane\"\nthrust_max_n = 10.0\nroll_max_rad = 0.5\n",
        )
        .expect("vehicle");
        assert_eq!(v.component_id, 1);
        assert_eq!(v.profile, Profile::ArdupilotPlane);
    }

    #[test]
    fn validation_names_field_and_value() {
        let c = LinkConfig::default();
        assert!(c.validate(&[vehicle(1), vehicle(2)]).is_ok());
        let e = c.validate(&[vehicle(1), vehicle(1)]).expect_err("dup");
        assert!(e.to_string().contains("vehicles[1].sys_id") && e.to_string().contains('1'));
        let mut v = vehicle(1);
        v.roll_max_rad = 2.0;
        let e = c.validate(&[v]).expect_err("roll");
        assert!(e.to_string().contains("vehicles[0].roll_max_rad") && e.to_string().contains('2'));
        let mut v = vehicle(1);
        v.connection = "udp:1.2.3.4".into();
        assert!(c
            .validate(&[v])
            .expect_err("conn")
            .to_string()
            .contains("connection"));
        let mut c2 = c.clone();
        c2.origin = Some(Origin {
            lat_deg: 91.0,
            lon_deg: 0.0,
            alt_m: 0.0,
        });
        assert!(c2
            .validate(&[vehicle(1)])
            .expect_err("lat")
            .to_string()
            .contains("origin.lat_deg"));
        // A key in the TOML is refused with a sentence saying where it goes, without echoing it.
        let toml_key = format!("[signing]\nsecret_key_hex = \"{}\"\n", "ab".repeat(32));
        let mut c4: LinkConfig = toml::from_str(&toml_key).expect("parses, to be refused");
        let e = c4.validate(&[vehicle(1)]).expect_err("key").to_string();
        assert!(
            e.contains("signing.secret_key_hex")
                && e.contains("key_file")
                && e.contains("WINGMAN_SIGNING_KEY")
                && !e.contains("abab"),
            "{e}"
        );
        assert!(!format!("{c4:?}").contains("abab"));
        c4.signing = Some(SigningSettings {
            key_file: Some("/nonexistent/wingman.key".into()),
            ..SigningSettings::default()
        });
        let e = c4.validate(&[vehicle(1)]).expect_err("file").to_string();
        assert!(
            e.contains("signing.key_file") && e.contains("/nonexistent/wingman.key"),
            "{e}"
        );
        let good = SigningSettings::with_key(SigningKey::from_bytes([0x0f; 32]));
        assert_eq!(
            good.secret_key().ok(),
            Some(SigningKey::from_bytes([0x0f; 32]))
        );
        assert!(!format!("{good:?}").contains("15"), "{good:?}");
        let mut c3 = c;
        c3.setpoint_rate_hz = f64::NAN;
        assert!(c3
            .validate(&[vehicle(1)])
            .expect_err("nan")
            .to_string()
            .contains("setpoint_rate_hz"));
    }
}
