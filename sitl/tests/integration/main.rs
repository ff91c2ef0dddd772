//! Integration tests of wingman-sitl over real loopback sockets (one test binary, several
//! modules). Simulated time is accelerated (speedup) so the suite runs in seconds.

mod ardupilot;
mod common;
mod config_errors;
mod faults;
mod fuzz;
mod guided;
mod interop;
mod robustness;
mod signing;
mod telemetry;
