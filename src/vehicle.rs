//! What the controller knows of a vehicle, in its own types: the link module turns MAVLink into
//! [`Telemetry`] and [`Setpoint`] into MAVLink, so the controller never sees a MAVLink type and the
//! same loop runs against the bundled simulator, ArduPilot, PX4, or a test with no sockets.

use crate::model::{Control, State};

/// A vehicle's MAVLink system id.
pub type SysId = u8;

/// One validated state report of one vehicle, in the shared local frame (x North, y East, m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Telemetry {
    /// Which vehicle.
    pub sys_id: SysId,
    /// When the state was true, in seconds on the companion's mission clock (the link maps the
    /// vehicle's `time_boot_ms` onto it).
    pub time_s: f64,
    /// Speed, course, position; psi is the direction of motion.
    pub state: State,
    /// Current roll, rad, if the vehicle reported it.
    pub roll_rad: Option<f64>,
}

/// What the controller asks one vehicle to fly: thrust in N and roll in rad. The link clamps it to
/// the vehicle's limits and encodes it for the vehicle's autopilot profile.
pub type Setpoint = Control;
