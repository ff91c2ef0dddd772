//! Frames and quaternions: the one place that converts between NED/FRD, geodetic coordinates and
//! MAVLink's (w, x, y, z) quaternion order.
//!
//! * The shared local frame is a local tangent plane on WGS-84 around an origin: x North, y East
//!   (NED without the D), metres. The projection is the small-area one the bundled simulator uses
//!   as well: `x = (lat - lat0) M`, `y = (lon - lon0) N cos(lat0)` (radians), with the meridian
//!   radius `M` and the prime-vertical radius `N` taken at the origin latitude.
//! * Body frame is FRD; attitude is ZYX Euler (yaw, then pitch, then roll), yaw clockwise from
//!   North, roll positive right wing down.
//! * MAVLink orders quaternions `[w, x, y, z]`; nalgebra stores `[x, y, z, w]`. Only
//!   [`wxyz_from_unit`] and [`unit_from_wxyz`] convert between the two, and
//!   [`attitude_target_quaternion`] is the only place that builds a SET_ATTITUDE_TARGET attitude.

use nalgebra::{Quaternion, UnitQuaternion};

/// WGS-84 semi-major axis, m.
pub const WGS84_A_M: f64 = 6_378_137.0;
/// WGS-84 flattening.
pub const WGS84_F: f64 = 1.0 / 298.257_223_563;

/// WGS-84 first eccentricity squared.
pub fn wgs84_e2() -> f64 {
    WGS84_F * (2.0 - WGS84_F)
}

/// Meridian radius of curvature M at a latitude (rad), m.
pub fn meridian_radius_m(lat_rad: f64) -> f64 {
    let e2 = wgs84_e2();
    let s = lat_rad.sin();
    WGS84_A_M * (1.0 - e2) / (1.0 - e2 * s * s).powf(1.5)
}

/// Prime-vertical radius of curvature N at a latitude (rad), m.
pub fn prime_vertical_radius_m(lat_rad: f64) -> f64 {
    let e2 = wgs84_e2();
    let s = lat_rad.sin();
    WGS84_A_M / (1.0 - e2 * s * s).sqrt()
}

/// Wrap an angle into (-pi, pi].
pub fn wrap_pi(a: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let mut r = a.rem_euclid(two_pi);
    if r > std::f64::consts::PI {
        r -= two_pi;
    }
    r
}

/// The representative of `angle` (mod 2 pi) nearest to `reference`: keeps a heading continuous
/// through turns (the model's psi accumulates instead of wrapping).
pub fn unwrap_near(reference: f64, angle: f64) -> f64 {
    reference + wrap_pi(angle - reference)
}

/// A local tangent plane around a geodetic origin.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TangentPlane {
    lat0_rad: f64,
    lon0_rad: f64,
    /// Meridian radius at the origin, m.
    m_m: f64,
    /// `N cos(lat0)`, m.
    n_cos_m: f64,
}

impl TangentPlane {
    /// The plane around `(lat0_deg, lon0_deg)`. The caller validates the range.
    pub fn new(lat0_deg: f64, lon0_deg: f64) -> Self {
        let lat0 = lat0_deg.to_radians();
        Self {
            lat0_rad: lat0,
            lon0_rad: lon0_deg.to_radians(),
            m_m: meridian_radius_m(lat0),
            n_cos_m: prime_vertical_radius_m(lat0) * lat0.cos(),
        }
    }

    /// Origin latitude and longitude, degrees.
    pub fn origin_deg(&self) -> (f64, f64) {
        (self.lat0_rad.to_degrees(), self.lon0_rad.to_degrees())
    }

    /// Geodetic (degrees) to local `(x_north_m, y_east_m)`. The longitude difference is wrapped
    /// into (-180, 180] degrees.
    pub fn to_local(&self, lat_deg: f64, lon_deg: f64) -> (f64, f64) {
        let dlat = lat_deg.to_radians() - self.lat0_rad;
        let dlon = wrap_pi(lon_deg.to_radians() - self.lon0_rad);
        (dlat * self.m_m, dlon * self.n_cos_m)
    }

    /// Local `(x_north_m, y_east_m)` to geodetic `(lat_deg, lon_deg)`, the exact inverse of
    /// [`TangentPlane::to_local`].
    pub fn to_geodetic(&self, x_north_m: f64, y_east_m: f64) -> (f64, f64) {
        let lat = self.lat0_rad + x_north_m / self.m_m;
        let lon = wrap_pi(self.lon0_rad + y_east_m / self.n_cos_m);
        (lat.to_degrees(), lon.to_degrees())
    }
}

/// Ground speed (m/s) and course (rad, clockwise from North, in (-pi, pi]) of a NED velocity.
pub fn speed_course(v_north_mps: f64, v_east_mps: f64) -> (f64, f64) {
    (v_north_mps.hypot(v_east_mps), v_east_mps.atan2(v_north_mps))
}

/// nalgebra unit quaternion to MAVLink order `[w, x, y, z]`.
pub fn wxyz_from_unit(q: &UnitQuaternion<f64>) -> [f64; 4] {
    [q.w, q.i, q.j, q.k]
}

/// MAVLink `[w, x, y, z]` to a nalgebra unit quaternion (normalized). `None` if not finite or
/// zero.
pub fn unit_from_wxyz(q: [f64; 4]) -> Option<UnitQuaternion<f64>> {
    if q.iter().any(|c| !c.is_finite()) {
        return None;
    }
    let raw = Quaternion::new(q[0], q[1], q[2], q[3]);
    if raw.norm() < 1e-9 {
        return None;
    }
    Some(UnitQuaternion::from_quaternion(raw))
}

/// ZYX Euler angles (rad) to a MAVLink `[w, x, y, z]` quaternion (body FRD to NED).
pub fn quaternion_from_euler(roll_rad: f64, pitch_rad: f64, yaw_rad: f64) -> [f64; 4] {
    // nalgebra's from_euler_angles(roll, pitch, yaw) is R = Rz(yaw) Ry(pitch) Rx(roll): ZYX.
    wxyz_from_unit(&UnitQuaternion::from_euler_angles(
        roll_rad, pitch_rad, yaw_rad,
    ))
}

/// MAVLink `[w, x, y, z]` quaternion to ZYX Euler `(roll, pitch, yaw)`, rad.
pub fn euler_from_quaternion(q: [f64; 4]) -> Option<(f64, f64, f64)> {
    unit_from_wxyz(q).map(|u| u.euler_angles())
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
        assert!(unit_from_wxyz([f64::NAN, 0.0, 0.0, 0.0]).is_none());
        assert!(unit_from_wxyz([0.0; 4]).is_none());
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
