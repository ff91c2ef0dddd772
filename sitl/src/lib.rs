//! wingman-sitl: a fleet of simulated fixed-wing UAVs that speak MAVLink 2 like real autopilots.
//!
//! Each vehicle flies the Zhang & Duan point-mass model ([`plant`]) and talks MAVLink 2 over its
//! own UDP port (or TCP server) as system `sys_id`, component 1. What it emulates:
//!
//! - **HEARTBEAT** (1 Hz by default): MAV_TYPE_FIXED_WING, MAV_AUTOPILOT_GENERIC, system_status
//!   ACTIVE, base_mode = CUSTOM_MODE_ENABLED (+ SAFETY_ARMED when armed, + GUIDED_ENABLED in
//!   guided), custom_mode 1 = CRUISE, 2 = GUIDED.
//! - **Telemetry**: GLOBAL_POSITION_INT, LOCAL_POSITION_NED, ATTITUDE, VFR_HUD, SYS_STATUS at the
//!   `[rates_hz]` rates, each changeable by MAV_CMD_SET_MESSAGE_INTERVAL (see [`telemetry`]).
//!   `time_boot_ms` is *simulated* time: clients must use it as their time base, since simulated
//!   time runs `speedup` times faster than the wall clock ([`clock`]).
//! - **Modes** (PX4 offboard / ArduPilot guided style): the vehicle starts in CRUISE (wings level,
//!   trim thrust, speed held). MAV_CMD_DO_SET_MODE (param1 base mode with CUSTOM_MODE_ENABLED,
//!   param2 custom mode) or SET_MODE switches, answered by COMMAND_ACK. With `require_arming` the
//!   vehicle starts disarmed and refuses GUIDED until armed by MAV_CMD_COMPONENT_ARM_DISARM.
//!   In GUIDED, no valid setpoint for `setpoint_timeout_s` (PX4's COM_OF_LOSS_T, default 1 s)
//!   makes it fall back to CRUISE, visible in the next HEARTBEAT.
//! - **SET_ATTITUDE_TARGET** (to its sys_id or broadcast 0): roll from the quaternion, thrust
//!   0..1 × thrust_max_n, type_mask honoured; invalid setpoints are rejected ([`setpoint`]).
//! - **Commands** other than those in [`commands`] get COMMAND_ACK MAV_RESULT_UNSUPPORTED.
//! - **Robust parsing** ([`frame`]): garbage, bad CRC, truncated frames, unknown ids are skipped.
//! - **Signing** ([`signing`], `[signing]` in the config): with a key every frame sent is signed
//!   and every frame received must be signed with it (no replay, no stale timestamp), or it is
//!   ignored, counted in `frames_unauthenticated` and reported at a rate-limited warning.
//! - **Peers**: telemetry goes to every UDP address that has sent the vehicle anything, and to
//!   every connected TCP client ([`link`]).
//! - **Fault injection** ([`faults`]): packet drop in/out, latency with jitter, duplication,
//!   reordering, lost vehicle, loss window.
//!
//! - **Personality** (`personality = "generic" | "ardupilot-plane"`): the above is `generic`
//!   (the default). `ardupilot-plane` ([`ardupilot`], plant [`plane`]) speaks like ArduPlane
//!   4.7: MAV_AUTOPILOT_ARDUPILOTMEGA, ArduPlane's mode numbers and base_mode, FBWA / CRUISE /
//!   RTL / LOITER / GUIDED, SET_ATTITUDE_TARGET with ArduPlane's type_mask reading and a 3 s
//!   per-axis GUIDED fallback that keeps the mode GUIDED.
//!
//! Use it in-process with [`FleetConfig::from_toml_str`] and [`spawn`], or run the
//! `wingman-sitl <fleet.toml>` binary.

pub mod ardupilot;
pub mod clock;
pub mod commands;
pub mod config;
pub mod error;
pub mod faults;
pub mod fleet;
pub mod frame;
pub mod geo;
mod link;
pub mod observe;
pub mod plane;
pub mod plant;
pub mod setpoint;
pub mod signing;
pub mod sim;
pub mod telemetry;
pub mod timesync;
mod validate;
mod vehicle;
mod warn;

pub use config::{ArdupilotPlaneConfig, FleetConfig, Personality};
pub use error::{ConfigError, SitlError};
pub use faults::Faults;
pub use fleet::{spawn, Fleet, Transport};
pub use geo::TangentPlane;
pub use observe::{Mode, TrueState, VehicleStats};
pub use plant::TurnLaw;

/// HEARTBEAT custom_mode of CRUISE (wings level, trim thrust).
pub const CUSTOM_MODE_CRUISE: u32 = 1;
/// HEARTBEAT custom_mode of GUIDED (follows SET_ATTITUDE_TARGET).
pub const CUSTOM_MODE_GUIDED: u32 = 2;
