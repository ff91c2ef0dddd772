//! Angle wrapping, the one definition both crates use (the controller's cost calls it per
//! candidate, so it is branch-light and inlinable).

/// Wrap an angle to (-pi, pi].
#[inline]
pub fn wrap_pi(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    // Subtract the nearest multiple of 2 pi (rounding by the 1.5 * 2^52 shifter: `rem_euclid`
    // and `round` are library calls, and this runs once per UAV per candidate), then fix the
    // ends of the interval, which rounding of a near-odd multiple of pi can leave just outside.
    const SHIFTER: f64 = 6_755_399_441_055_744.0;
    let n = (a * (1.0 / TAU) + SHIFTER) - SHIFTER;
    let mut r = a - n * TAU;
    if r <= -PI {
        r += TAU;
    } else if r > PI {
        r -= TAU;
    }
    r
}

/// The representative of `angle` (mod 2 pi) nearest to `reference`: keeps a heading continuous
/// through turns.
pub fn unwrap_near(reference: f64, angle: f64) -> f64 {
    reference + wrap_pi(angle - reference)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn wraps_into_the_half_open_interval() {
        for k in -5..=5 {
            let a = 0.3 + f64::from(k) * std::f64::consts::TAU;
            assert!((wrap_pi(a) - 0.3).abs() < 1e-12, "{a}");
        }
        assert_eq!(wrap_pi(PI), PI);
        assert_eq!(wrap_pi(-PI), PI);
        assert!((unwrap_near(10.0, 0.1) - (0.1 + 2.0 * std::f64::consts::TAU)).abs() < 1e-12);
    }
}
