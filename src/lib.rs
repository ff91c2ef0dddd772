//! wingman: Differential-Evolution receding-horizon control (Zhang & Duan 2010) that flies a
//! formation of UAVs from one shape into another over MAVLink.
//!
//! The core ([`model`], [`cost`], [`de`], [`rhc`]) is plain synchronous Rust: it takes time as an
//! argument and never touches a socket, the clock or a MAVLink type. [`link`] is the only module
//! that speaks MAVLink; the controller sees vehicles through [`vehicle`]'s own types.

pub mod bench;
pub mod closest;
pub mod comm;
pub mod companion;
pub mod config;
pub mod cost;
pub mod de;
#[cfg(feature = "demo")]
pub mod demo;
pub mod driver;
pub mod fastmath;
pub mod fit;
pub mod formation;
pub mod frames;
pub mod horizon;
pub mod link;
pub mod live;
pub mod mission;
pub mod model;
pub mod obstacle;
pub mod plan;
pub mod plot;
pub mod pool;
pub mod progress;
pub mod record;
pub mod recorder;
pub mod reform;
pub mod rhc;
pub mod sweep;
pub mod table;
pub mod transition;
pub mod vehicle;
pub mod verdict;
