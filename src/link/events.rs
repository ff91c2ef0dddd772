//! What the link layer reports to the controller: events on a channel, and a health snapshot
//! per vehicle that can be polled at any time.

use super::ownership::ControlState;
use crate::vehicle::{Setpoint, SysId, Telemetry};

/// One report from the link layer.
#[derive(Debug, Clone, PartialEq)]
pub enum LinkEvent {
    /// First HEARTBEAT heard from a configured vehicle (again after it went stale or rebooted);
    /// the telemetry request (SET_MESSAGE_INTERVAL) has been started.
    Connected { sys_id: SysId },
    /// A validated state report.
    Telemetry(Telemetry),
    /// Something was rejected (already logged with `warn!`): bytes that are no frame, a frame
    /// from an unknown system id, or a telemetry value out of range.
    Rejected {
        sys_id: Option<SysId>,
        reason: String,
    },
    /// The vehicle's mode from its HEARTBEAT, on the first heartbeat and on every change.
    Mode {
        sys_id: SysId,
        base_mode: u8,
        custom_mode: u32,
    },
    /// No accepted telemetry for `telemetry_timeout_s`: setpoints stop until it comes back.
    Stale {
        sys_id: SysId,
        last_telemetry_s: Option<f64>,
    },
    /// The vehicle's `time_boot_ms` went backwards: it rebooted; its track was reset.
    Rebooted { sys_id: SysId },
}

/// Health and statistics of one vehicle.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct VehicleHealth {
    /// A HEARTBEAT was heard (reset when stale or rebooted).
    pub connected: bool,
    /// No accepted telemetry within `telemetry_timeout_s` (or none yet).
    pub stale: bool,
    /// `time_s` of the last accepted telemetry, mission s.
    pub last_telemetry_s: Option<f64>,
    /// When the last accepted telemetry arrived, mission s.
    pub last_arrival_s: Option<f64>,
    /// Typical time between accepted telemetry arrivals, mission s (a running mean of the
    /// intervals, each at most `telemetry_timeout_s`; none before the second arrival).
    pub arrival_interval_s: Option<f64>,
    /// How much longer than that interval the vehicle has now been silent, s (0 when not).
    pub overdue_s: f64,
    /// `(base_mode, custom_mode)` from the last HEARTBEAT.
    pub mode: Option<(u8, u32)>,
    /// Valid frames received from this vehicle.
    pub frames_received: u64,
    /// Telemetry messages accepted.
    pub telemetry_accepted: u64,
    /// Messages rejected.
    pub rejected: u64,
    /// SET_ATTITUDE_TARGET frames queued for sending.
    pub setpoints_sent: u64,
    /// The (clamped) setpoint being streamed, if any.
    pub setpoint: Option<Setpoint>,
    /// The latest accepted telemetry, if any.
    pub telemetry: Option<Telemetry>,
    /// Who controls it ([`super::ownership`]).
    pub control: ControlState,
    /// Estimated one-way delay of its link, s (TIMESYNC, else `latency_bound_s`): a setpoint
    /// sent now takes effect this much later.
    pub latency_s: f64,
}
