//! The MAVLink link layer: the only module that speaks MAVLink.
//!
//! [`Links::open`] takes the typed [`LinkConfig`], the [`VehicleLink`]s and a [`MissionClock`];
//! it opens one transport per distinct connection string (several system ids may share one, as
//! behind mavlink-router), identifies the companion as MAV_TYPE_ONBOARD_CONTROLLER component 191
//! with a 1 Hz HEARTBEAT, requests telemetry on connect, and reports validated
//! [`crate::vehicle::Telemetry`] and everything else as [`LinkEvent`]s. Setpoints given with
//! [`Links::set_setpoint`] are clamped, encoded per autopilot [`Profile`] as
//! SET_ATTITUDE_TARGET, and streamed at `setpoint_rate_hz` while the vehicle is fresh. An
//! optional `.tlog` records every frame sent and received.

pub mod clock;
pub mod config;
pub mod conn;
pub mod error;
pub mod events;
pub mod framing;
pub mod latency;
pub mod links;
pub mod mode;
pub mod ownership;
pub mod protocol;
pub mod serial;
pub mod setpoint;
pub mod telemetry;
pub mod tlog;
pub mod transport;

pub use clock::MissionClock;
pub use config::{LinkConfig, Origin, Profile, SigningSettings, TelemetryRates, VehicleLink};
pub use conn::Connection;
pub use error::LinkError;
pub use events::{LinkEvent, VehicleHealth};
pub use links::{HealthProbe, Links, COMPANION_COMPONENT_ID};
pub use mode::{is_guided, ModeRequest, ModeSpec};
pub use ownership::{ControlState, Reacquire};
