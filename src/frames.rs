//! Frames and quaternions on the companion's side: the conversions between NED/FRD, geodetic
//! coordinates and MAVLink's (w, x, y, z) quaternion order, built on the definitions shared with
//! the simulator in `wingman_common` (tangent plane, angle wrapping, quaternions), so both sides
//! use one of each.
//!
//! * The shared local frame is a local tangent plane on WGS-84 around an origin: x North, y East
//!   (NED without the D), metres ([`TangentPlane`]).
//! * Body frame is FRD; attitude is ZYX Euler (yaw, then pitch, then roll), yaw clockwise from
//!   North, roll positive right wing down.
//! * MAVLink orders quaternions `[w, x, y, z]`; [`attitude_target_quaternion`] is the only place
//!   that builds a SET_ATTITUDE_TARGET attitude.

pub use wingman_common::angle::{unwrap_near, wrap_pi};
pub use wingman_common::geo::{
    meridian_radius_m, prime_vertical_radius_m, wgs84_e2, TangentPlane, WGS84_A_M, WGS84_F,
};

/// Ground speed (m/s) and course (rad, clockwise from North, in (-pi, pi]) of a NED velocity.
pub fn speed_course(v_north_mps: f64, v_east_mps: f64) -> (f64, f64) {
    (v_north_mps.hypot(v_east_mps), v_east_mps.atan2(v_north_mps))
}

/// ZYX Euler angles (rad) to a MAVLink `[w, x, y, z]` quaternion (body FRD to NED).
pub fn quaternion_from_euler(roll_rad: f64, pitch_rad: f64, yaw_rad: f64) -> [f64; 4] {
    wingman_common::quat::from_euler(roll_rad, pitch_rad, yaw_rad)
}

/// MAVLink `[w, x, y, z]` quaternion to ZYX Euler `(roll, pitch, yaw)`, rad; `None` if not
/// finite or zero.
pub fn euler_from_quaternion(q: [f64; 4]) -> Option<(f64, f64, f64)> {
    wingman_common::quat::to_euler(q)
}

/// The SET_ATTITUDE_TARGET attitude: roll as commanded, pitch 0, yaw the vehicle's current
/// heading (or 0 if unknown), as MAVLink `[w, x, y, z]` in f32.
pub fn attitude_target_quaternion(roll_rad: f64, yaw_rad: Option<f64>) -> [f32; 4] {
    let yaw = yaw_rad.filter(|y| y.is_finite()).unwrap_or(0.0);
    let q = quaternion_from_euler(roll_rad, 0.0, wrap_pi(yaw));
    [q[0] as f32, q[1] as f32, q[2] as f32, q[3] as f32]
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};

    #[test]
    fn radii_at_equator_and_pole() {
        assert!((prime_vertical_radius_m(0.0) - WGS84_A_M).abs() < 1e-6);
        // M at the equator = a (1 - e2).
        assert!((meridian_radius_m(0.0) - WGS84_A_M * (1.0 - wgs84_e2())).abs() < 1e-6);
        // At the pole M = N = a / sqrt(1 - e2).
        let p = WGS84_A_M / (1.0 - wgs84_e2()).sqrt();
        assert!((meridian_radius_m(FRAC_PI_2) - p).abs() < 1e-3);
        assert!((prime_vertical_radius_m(FRAC_PI_2) - p).abs() < 1e-3);
    }

    #[test]
    fn tangent_plane_round_trip_and_formula() {
        let tp = TangentPlane::new(47.397742, 8.545594);
        let (x, y) = tp.to_local(47.398742, 8.546594);
        let lat0 = 47.397742_f64.to_radians();
        let ex = 0.001_f64.to_radians() * meridian_radius_m(lat0);
        let ey = 0.001_f64.to_radians() * prime_vertical_radius_m(lat0) * lat0.cos();
        assert!((x - ex).abs() < 1e-9 && (y - ey).abs() < 1e-9, "{x} {y}");
        assert!((x - 111.2).abs() < 1.0, "{x}");
        let (lat, lon) = tp.to_geodetic(x, y);
        assert!((lat - 47.398742).abs() < 1e-12 && (lon - 8.546594).abs() < 1e-12);
        for &(n, e) in &[(0.0, 0.0), (-1234.5, 987.25), (5000.0, -4000.0)] {
            let (la, lo) = tp.to_geodetic(n, e);
            let (n2, e2) = tp.to_local(la, lo);
            assert!((n - n2).abs() < 1e-6 && (e - e2).abs() < 1e-6);
        }
    }

    #[test]
    fn tangent_plane_across_the_date_line() {
        let tp = TangentPlane::new(0.0, 179.9999);
        let (_, y) = tp.to_local(0.0, -179.9999);
        assert!(y > 0.0 && y < 30.0, "{y}");
    }

    #[test]
    fn quaternion_order_is_w_first() {
        let q = quaternion_from_euler(0.0, 0.0, 0.0);
        assert_eq!(q, [1.0, 0.0, 0.0, 0.0]);
        // Pure roll of 90 deg: q = (cos 45, sin 45, 0, 0).
        let q = quaternion_from_euler(FRAC_PI_2, 0.0, 0.0);
        assert!((q[0] - FRAC_PI_4.cos()).abs() < 1e-12 && (q[1] - FRAC_PI_4.sin()).abs() < 1e-12);
        assert!(q[2].abs() < 1e-12 && q[3].abs() < 1e-12);
        // Pure yaw: rotation about z.
        let q = quaternion_from_euler(0.0, 0.0, 1.0);
        assert!(q[1].abs() < 1e-12 && q[2].abs() < 1e-12 && (q[3] - 0.5_f64.sin()).abs() < 1e-12);
    }

    #[test]
    fn roll_round_trips_through_the_attitude_target_quaternion() {
        for &roll in &[-1.2, -0.5, 0.0, 0.1, 0.7, 1.047] {
            for &yaw in &[None, Some(0.0), Some(1.0), Some(-2.5), Some(3.0 * PI)] {
                let q = attitude_target_quaternion(roll, yaw);
                let qd = [q[0] as f64, q[1] as f64, q[2] as f64, q[3] as f64];
                let (r, p, y) = euler_from_quaternion(qd).expect("finite");
                assert!((r - roll).abs() < 1e-6, "roll {roll} yaw {yaw:?}: {r}");
                assert!(p.abs() < 1e-6);
                let want = wrap_pi(yaw.unwrap_or(0.0));
                assert!(wrap_pi(y - want).abs() < 1e-6, "{y} vs {want}");
            }
        }
    }

    #[test]
    fn euler_round_trip_general() {
        let (r, p, y) = (0.3, -0.2, 2.0);
        let (r2, p2, y2) = euler_from_quaternion(quaternion_from_euler(r, p, y)).expect("q");
        assert!((r - r2).abs() < 1e-12 && (p - p2).abs() < 1e-12 && (y - y2).abs() < 1e-12);
        assert!(euler_from_quaternion([f64::NAN, 0.0, 0.0, 0.0]).is_none());
        assert!(euler_from_quaternion([0.0; 4]).is_none());
    }

    #[test]
    fn course_and_unwrap() {
        let (v, c) = speed_course(0.0, 10.0);
        assert!((v - 10.0).abs() < 1e-12 && (c - FRAC_PI_2).abs() < 1e-12);
        let (_, c) = speed_course(-10.0, -0.0001);
        assert!((c + PI).abs() < 1e-3);
        assert!((unwrap_near(3.0, -3.0) - (2.0 * PI - 3.0)).abs() < 1e-12);
        assert!((unwrap_near(10.0 * PI, 0.1) - (10.0 * PI + 0.1)).abs() < 1e-9);
        assert!((wrap_pi(3.0 * PI) - PI).abs() < 1e-12);
    }
}
