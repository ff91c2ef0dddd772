//! Error types: [`ConfigError`] for a bad fleet description (always naming the field and value)
//! and [`SitlError`] for failures while spawning or driving a running fleet.

use thiserror::Error;

/// A fleet configuration that cannot be used.
#[derive(Debug, Clone, Error, PartialEq)]
pub enum ConfigError {
    #[error("cannot read config {path}: {message}")]
    Io { path: String, message: String },
    #[error("cannot parse config: {0}")]
    Parse(String),
    #[error("invalid config: {field} = {value}: {reason}")]
    Invalid {
        field: String,
        value: String,
        reason: String,
    },
}

/// Errors of a running (or starting) fleet.
#[derive(Debug, Error)]
pub enum SitlError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error("vehicle {sys_id}: cannot bind {endpoint}: {source}")]
    Bind {
        sys_id: u8,
        endpoint: String,
        #[source]
        source: std::io::Error,
    },
    #[error("no vehicle with sys_id {0}")]
    UnknownVehicle(u8),
    #[error("invalid faults for vehicle {sys_id}: {field} = {value}: {reason}")]
    InvalidFaults {
        sys_id: u8,
        field: &'static str,
        value: f64,
        reason: &'static str,
    },
}
