//! COMMAND_LONG handling: the commands a real autopilot answers and this one emulates.
//!
//! - MAV_CMD_DO_SET_MODE: param1 = base mode with MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, param2 =
//!   custom mode (1 CRUISE, 2 GUIDED; `ardupilot-plane`: ArduPlane's numbers, FBWA 5, CRUISE 7,
//!   RTL 11, LOITER 12, GUIDED 15, others DENIED). GUIDED is DENIED while disarmed if
//!   `require_arming`.
//! - MAV_CMD_COMPONENT_ARM_DISARM: param1 1 = arm, 0 = disarm (disarming leaves GUIDED).
//! - MAV_CMD_SET_MESSAGE_INTERVAL: param1 message id, param2 interval µs (-1 off, 0 default).
//! - MAV_CMD_REQUEST_MESSAGE: param1 message id of a telemetry stream; sent once.
//!
//! Every other command is answered with MAV_RESULT_UNSUPPORTED; a bad parameter with DENIED.

use mavlink::dialects::common::{MavCmd, MavMessage, MavModeFlag, MavResult, COMMAND_ACK_DATA};

use crate::config::Personality;
use crate::observe::Mode;
use crate::sim::VehicleSim;
use crate::telemetry::Stream;
use crate::{CUSTOM_MODE_CRUISE, CUSTOM_MODE_GUIDED};

/// COMMAND_ACK for `command`.
pub fn ack(command: MavCmd, result: MavResult) -> MavMessage {
    MavMessage::COMMAND_ACK(COMMAND_ACK_DATA { command, result })
}

impl VehicleSim {
    /// Executes a COMMAND_LONG; extra messages (REQUEST_MESSAGE) go to `out` before the ack.
    pub(crate) fn command(
        &mut self,
        cmd: MavCmd,
        p: [f32; 7],
        out: &mut Vec<MavMessage>,
    ) -> MavResult {
        match cmd {
            MavCmd::MAV_CMD_DO_SET_MODE => self.set_mode_request(p[0], p[1]),
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => {
                if p[0] == 1.0 {
                    self.armed = true;
                    MavResult::MAV_RESULT_ACCEPTED
                } else if p[0] == 0.0 {
                    self.armed = false;
                    self.set_mode(Mode::Cruise);
                    MavResult::MAV_RESULT_ACCEPTED
                } else {
                    MavResult::MAV_RESULT_DENIED
                }
            }
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => {
                match message_id(p[0]).and_then(Stream::from_message_id) {
                    Some(s) => {
                        let now = self.time_s();
                        if self.streams.set_interval_us(s, p[1], now) {
                            MavResult::MAV_RESULT_ACCEPTED
                        } else {
                            MavResult::MAV_RESULT_DENIED
                        }
                    }
                    None => MavResult::MAV_RESULT_DENIED,
                }
            }
            MavCmd::MAV_CMD_REQUEST_MESSAGE => {
                match message_id(p[0]).and_then(Stream::from_message_id) {
                    Some(s) => {
                        let m = self.message_now(s);
                        out.push(m);
                        MavResult::MAV_RESULT_ACCEPTED
                    }
                    None => MavResult::MAV_RESULT_DENIED,
                }
            }
            _ => MavResult::MAV_RESULT_UNSUPPORTED,
        }
    }

    /// DO_SET_MODE / SET_MODE with (base mode, custom mode) as floats.
    pub(crate) fn set_mode_request(&mut self, base_mode: f32, custom_mode: f32) -> MavResult {
        let custom_enabled = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits();
        let base_ok = base_mode.is_finite()
            && (0.0..=255.0).contains(&base_mode)
            && (base_mode as u8) & custom_enabled != 0;
        if !base_ok || !custom_mode.is_finite() {
            return MavResult::MAV_RESULT_DENIED;
        }
        let mode = if self.personality == Personality::ArdupilotPlane {
            let number = (custom_mode >= 0.0 && custom_mode.fract() == 0.0 && custom_mode < 256.0)
                .then_some(custom_mode as u32);
            match number.and_then(crate::ardupilot::mode_of) {
                Some(m) => m,
                None => return MavResult::MAV_RESULT_DENIED,
            }
        } else if custom_mode == CUSTOM_MODE_CRUISE as f32 {
            Mode::Cruise
        } else if custom_mode == CUSTOM_MODE_GUIDED as f32 {
            Mode::Guided
        } else {
            return MavResult::MAV_RESULT_DENIED;
        };
        if mode == Mode::Guided && self.require_arming && !self.armed {
            return MavResult::MAV_RESULT_DENIED;
        }
        self.set_mode(mode);
        MavResult::MAV_RESULT_ACCEPTED
    }
}

fn message_id(p: f32) -> Option<u32> {
    (p.is_finite() && p >= 0.0 && p.fract() == 0.0 && p < 16_777_216.0).then_some(p as u32)
}
