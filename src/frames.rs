//! Frames and quaternions: the one place that converts between NED/FRD, geodetic coordinates and
//! MAVLink's (w, x, y, z) quaternion order.
