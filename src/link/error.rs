//! The link layer's error type: every variant names what was wrong and with which value, so a
//! bad config or a refused command reads as a sentence in the log.

use crate::vehicle::SysId;

/// Errors of the link layer.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    /// A config field failed validation.
    #[error("invalid link config: `{field}` = {value}: {reason}")]
    Config {
        field: String,
        value: String,
        reason: String,
    },
    /// A connection string could not be parsed.
    #[error("bad connection string `{conn}`: {reason}")]
    Connection { conn: String, reason: String },
    /// Opening a socket, serial port or file failed.
    #[error("{what}: {source}")]
    Io {
        what: String,
        #[source]
        source: std::io::Error,
    },
    /// The system id is not one of the configured vehicles.
    #[error("unknown vehicle: system id {0} is not configured")]
    UnknownVehicle(SysId),
    /// A setpoint had a non-finite component.
    #[error("vehicle {sys_id}: setpoint field `{field}` = {value} is not finite")]
    InvalidSetpoint {
        sys_id: SysId,
        field: &'static str,
        value: f64,
    },
    /// The vehicle answered COMMAND_ACK with something other than ACCEPTED.
    #[error("vehicle {sys_id}: {command} refused with {result}")]
    CommandRefused {
        sys_id: SysId,
        command: String,
        result: String,
    },
    /// No COMMAND_ACK after all attempts.
    #[error("vehicle {sys_id}: {command} not acknowledged after {attempts} attempts")]
    CommandTimeout {
        sys_id: SysId,
        command: String,
        attempts: u32,
    },
    /// The mode name is not known for the vehicle's autopilot profile.
    #[error("vehicle {sys_id}: mode `{mode}` is not known for profile {profile}")]
    UnknownMode {
        sys_id: SysId,
        profile: String,
        mode: String,
    },
    /// The links were closed.
    #[error("links are closed")]
    Closed,
}

impl LinkError {
    pub(crate) fn config(field: &str, value: impl std::fmt::Display, reason: &str) -> Self {
        LinkError::Config {
            field: field.to_string(),
            value: value.to_string(),
            reason: reason.to_string(),
        }
    }
}
