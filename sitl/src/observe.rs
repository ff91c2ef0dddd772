//! What a test can read about a vehicle from outside: its ground-truth [`TrueState`] and its
//! [`VehicleStats`] counters. Both are snapshots published by the vehicle task at every wake-up.

/// Flight mode. The generic personality flies only CRUISE and GUIDED (HEARTBEAT custom_mode
/// 1 / 2); `ardupilot-plane` flies all five, numbered as ArduPlane does.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Wings level at trim thrust (speed held): the generic start mode and setpoint-timeout
    /// fallback; ArduPlane CRUISE (7).
    Cruise,
    /// Follows SET_ATTITUDE_TARGET.
    Guided,
    /// ArduPlane LOITER (12): circles around where it was entered (`ardupilot-plane` only).
    Loiter,
    /// ArduPlane RTL (11): circles around home, the origin (`ardupilot-plane` only).
    Rtl,
    /// ArduPlane FBWA (5): wings level, throttle held (`ardupilot-plane` only).
    Fbwa,
}

impl Mode {
    /// HEARTBEAT custom_mode value of the generic personality (1 CRUISE, 2 GUIDED); it never
    /// enters the ArduPlane-only modes, reported as CRUISE here. For `ardupilot-plane` see
    /// [`crate::ardupilot::custom_mode`].
    pub fn custom_mode(self) -> u32 {
        match self {
            Mode::Guided => crate::CUSTOM_MODE_GUIDED,
            Mode::Cruise | Mode::Loiter | Mode::Rtl | Mode::Fbwa => crate::CUSTOM_MODE_CRUISE,
        }
    }
}

/// Ground truth of one vehicle (not the noisy telemetry).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrueState {
    /// Airspeed, m/s.
    pub v_mps: f64,
    /// Heading, rad clockwise from North, continuous (not wrapped).
    pub psi_rad: f64,
    /// North, m.
    pub x_m: f64,
    /// East, m.
    pub y_m: f64,
    /// Actual roll, rad (+ = right wing down, right turn).
    pub roll_rad: f64,
    /// Actual thrust, N.
    pub thrust_n: f64,
    pub mode: Mode,
    /// Simulated time of this snapshot, s.
    pub sim_time_s: f64,
}

/// Counters of one vehicle since spawn.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct VehicleStats {
    /// Every SET_ATTITUDE_TARGET addressed to this vehicle (or broadcast) that reached its
    /// socket, counted even while lost or dropped by `drop_in_fraction`.
    pub setpoints_received: u64,
    /// Setpoints applied.
    pub setpoints_accepted: u64,
    /// Setpoints refused (invalid, or not in GUIDED); includes `setpoints_rejected_not_guided`.
    pub setpoints_rejected: u64,
    /// Of the rejected: refused only because the vehicle was not in GUIDED (or not armed).
    pub setpoints_rejected_not_guided: u64,
    /// Setpoints dropped because their `time_boot_ms` was too old or out of order (generic;
    /// included in `setpoints_rejected`).
    pub setpoints_late: u64,
    /// Frame candidates that failed CRC / length / decoding checks.
    pub frames_bad: u64,
    /// CRC-valid frames with a message id outside the common dialect.
    pub frames_unknown: u64,
    /// With `[signing]`: CRC-valid frames ignored because they were not signed with the key
    /// (unsigned, MAVLink 1, wrong key, replayed or stale timestamp).
    pub frames_unauthenticated: u64,
    /// Valid messages received (before drop/lost filtering).
    pub messages_in: u64,
    /// Frames sent (per peer).
    pub frames_out: u64,
    /// Incoming messages discarded by `drop_in_fraction`.
    pub dropped_in: u64,
    /// Outgoing frames discarded by `drop_out_fraction`.
    pub dropped_out: u64,
    /// Times the vehicle fell back from GUIDED to CRUISE because setpoints stopped (generic).
    /// `ardupilot-plane`: times an axis (roll or throttle) fell back, the mode staying GUIDED.
    pub setpoint_timeouts: u64,
    /// `ardupilot-plane`: times the roll fell back to the GUIDED loiter.
    pub roll_fallbacks: u64,
    /// `ardupilot-plane`: times the throttle fell back to the trim throttle (TECS).
    pub throttle_fallbacks: u64,
    /// Commands (COMMAND_LONG / COMMAND_INT / SET_MODE) handled.
    pub commands: u64,
    /// Autopilot reboots injected (`faults.reboot_at_s`).
    pub reboots: u64,
    /// Mode changes by "another ground station" injected (`faults.mode_change`).
    pub external_mode_changes: u64,
}
