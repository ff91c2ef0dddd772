//! wingman-common: the few definitions that the companion (`wingman`) and the fake autopilot
//! fleet (`wingman-sitl`) must agree on, kept once so they cannot drift apart: the clock, the
//! tangent plane, angle wrapping, quaternions, MAVLink framing, the signing key and how repeated
//! warnings are rate-limited. Not a utility crate: nothing goes here that only one side uses, and
//! neither side's plant or protocol logic.

pub mod angle;
pub mod clock;
pub mod geo;
pub mod mavframe;
pub mod quat;
pub mod ratelimit;
pub mod signing_key;

pub use angle::{unwrap_near, wrap_pi};
pub use clock::{lockstep_runtime, pace, Clock, ScaledClock, PACE_STEP_S};
pub use geo::TangentPlane;
pub use ratelimit::WarnLimiter;
pub use signing_key::SigningKey;
