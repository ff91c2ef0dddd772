//! wingman-common: the few definitions that the companion (`wingman`) and the fake autopilot
//! fleet (`wingman-sitl`) must agree on, kept once so they cannot drift apart. Not a utility
//! crate: nothing goes here that only one side uses, and neither side's plant or protocol logic.

pub mod clock;

pub use clock::{lockstep_runtime, pace, Clock, ScaledClock};
