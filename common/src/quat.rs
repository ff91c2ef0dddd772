//! Quaternions in MAVLink's `[w, x, y, z]` order and ZYX Euler angles (yaw, then pitch, then
//! roll; body FRD to NED), the one convention both crates encode and decode SET_ATTITUDE_TARGET
//! with. Plain f64 arithmetic, no linear-algebra crate.

/// `[w, x, y, z]` from ZYX Euler angles, rad.
pub fn from_euler(roll: f64, pitch: f64, yaw: f64) -> [f64; 4] {
    let (sr, cr) = (roll / 2.0).sin_cos();
    let (sp, cp) = (pitch / 2.0).sin_cos();
    let (sy, cy) = (yaw / 2.0).sin_cos();
    [
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    ]
}

/// ZYX Euler `(roll, pitch, yaw)` of a unit `[w, x, y, z]`, rad (normalized first); `None` if
/// not finite or zero.
pub fn to_euler(q: [f64; 4]) -> Option<(f64, f64, f64)> {
    let n = q.iter().map(|c| c * c).sum::<f64>().sqrt();
    if !n.is_finite() || n < 1e-9 {
        return None;
    }
    let [w, x, y, z] = q.map(|c| c / n);
    let roll = (2.0 * (w * x + y * z)).atan2(1.0 - 2.0 * (x * x + y * y));
    let pitch = (2.0 * (w * y - z * x)).clamp(-1.0, 1.0).asin();
    let yaw = (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z));
    Some((roll, pitch, yaw))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip() {
        for (r, p, y) in [(0.5, 0.0, 2.0), (-0.3, 0.1, -2.5), (0.0, -0.7, 3.0)] {
            let (r2, p2, y2) = to_euler(from_euler(r, p, y)).expect("unit");
            assert!((r - r2).abs() < 1e-12 && (p - p2).abs() < 1e-12 && (y - y2).abs() < 1e-12);
        }
        assert_eq!(from_euler(0.0, 0.0, 0.0), [1.0, 0.0, 0.0, 0.0]);
        assert!(to_euler([0.0; 4]).is_none() && to_euler([f64::NAN, 0.0, 0.0, 1.0]).is_none());
    }
}
