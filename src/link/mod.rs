//! The MAVLink link layer: the only module that speaks MAVLink.
