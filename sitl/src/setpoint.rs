//! Decoding SET_ATTITUDE_TARGET into a (roll, thrust fraction) setpoint.
//!
//! Roll comes from the quaternion `q = [w, x, y, z]` (MAVLink order) by ZYX Euler decomposition,
//! so a quaternion that also carries a yaw (or pitch) still yields its roll. Thrust is the
//! normalised 0..1 value. `type_mask` is honoured as common.xml defines it: ATTITUDE_IGNORE (128)
//! keeps the last roll, THROTTLE_IGNORE (64) keeps the last thrust; body-rate bits are irrelevant
//! to this model. A non-finite value, a quaternion whose norm is off by more than 1e-3, or a
//! thrust outside [0, 1] rejects the whole message (the last valid setpoint stays).
//!
//! This is the generic personality's reading; `ardupilot-plane` reads type_mask ArduPlane's way
//! (see [`crate::ardupilot::decode`]) with the same validity checks.

use mavlink::dialects::common::{AttitudeTargetTypemask, SET_ATTITUDE_TARGET_DATA};

/// Why a stamped setpoint comes too late to be applied (generic personality), if it does:
/// `stamp_ms` is its `time_boot_ms`, the vehicle time it was meant to take effect (0 = not
/// stamped: always on time); it is late when it arrives (`now_s`) more than `max_late_s` after
/// that, or when it is older than the last one applied (overtaken on the way). A stamp more
/// than `max_late_s` ahead of the vehicle's clock was made with a wrong idea of it (a sender
/// that has not yet seen a reboot): it is treated as unstamped (see [`plausible_stamp`]).
pub fn lateness(
    stamp_ms: u32,
    now_s: f64,
    last_ms: Option<u32>,
    max_late_s: f64,
) -> Option<&'static str> {
    if !plausible_stamp(stamp_ms, now_s, max_late_s) {
        return None;
    }
    if last_ms.is_some_and(|l| stamp_ms < l) {
        return Some("older than the setpoint being flown");
    }
    (now_s - f64::from(stamp_ms) / 1000.0 > max_late_s).then_some("arrived too late")
}

/// Whether `stamp_ms` is a stamp to judge and remember: set, and not further ahead of the
/// vehicle's clock `now_s` than `max_late_s`.
pub fn plausible_stamp(stamp_ms: u32, now_s: f64, max_late_s: f64) -> bool {
    stamp_ms != 0 && f64::from(stamp_ms) / 1000.0 - now_s <= max_late_s
}

/// Largest accepted deviation of |q| from 1.
pub const QUATERNION_NORM_TOLERANCE: f64 = 1.0e-3;

/// Why a setpoint was refused.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SetpointError {
    NonFiniteQuaternion,
    NonUnitQuaternion { norm: f64 },
    NonFiniteThrust,
    ThrustOutOfRange { thrust: f32 },
}

impl std::fmt::Display for SetpointError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::NonFiniteQuaternion => write!(f, "quaternion has a non-finite component"),
            Self::NonUnitQuaternion { norm } => write!(f, "quaternion norm {norm} is not 1"),
            Self::NonFiniteThrust => write!(f, "thrust is not finite"),
            Self::ThrustOutOfRange { thrust } => write!(f, "thrust {thrust} outside [0, 1]"),
        }
    }
}

/// Roll (rad) of `q = [w, x, y, z]` by ZYX Euler decomposition: the convention the companion
/// encodes with, from `wingman_common::quat` (0 for a quaternion that is no rotation; those are
/// refused by [`check_quaternion`] first).
pub fn roll_from_quaternion(q: [f32; 4]) -> f64 {
    wingman_common::quat::to_euler(q.map(f64::from)).map_or(0.0, |(roll, _, _)| roll)
}

/// Quaternion `[w, x, y, z]` from ZYX Euler angles (a helper for clients and tests).
pub fn quaternion_from_euler(roll: f64, pitch: f64, yaw: f64) -> [f32; 4] {
    wingman_common::quat::from_euler(roll, pitch, yaw).map(|c| c as f32)
}

/// Refuses a quaternion with a non-finite component or a norm off 1 by more than the tolerance.
pub fn check_quaternion(q: [f32; 4]) -> Result<(), SetpointError> {
    if q.iter().any(|c| !c.is_finite()) {
        return Err(SetpointError::NonFiniteQuaternion);
    }
    let norm = q.iter().map(|&c| f64::from(c).powi(2)).sum::<f64>().sqrt();
    if (norm - 1.0).abs() > QUATERNION_NORM_TOLERANCE {
        return Err(SetpointError::NonUnitQuaternion { norm });
    }
    Ok(())
}

/// The thrust fraction, refused when not finite or outside [0, 1].
pub fn check_thrust(thrust: f32) -> Result<f64, SetpointError> {
    if !thrust.is_finite() {
        return Err(SetpointError::NonFiniteThrust);
    }
    if !(0.0..=1.0).contains(&thrust) {
        return Err(SetpointError::ThrustOutOfRange { thrust });
    }
    Ok(f64::from(thrust))
}

/// The new (roll rad, thrust fraction) from a message and the last valid setpoint.
pub fn decode(
    d: &SET_ATTITUDE_TARGET_DATA,
    last_roll_rad: f64,
    last_thrust_frac: f64,
) -> Result<(f64, f64), SetpointError> {
    let mut roll = last_roll_rad;
    let mut thrust = last_thrust_frac;
    if !d
        .type_mask
        .contains(AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE)
    {
        check_quaternion(d.q)?;
        roll = roll_from_quaternion(d.q);
    }
    if !d
        .type_mask
        .contains(AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE)
    {
        thrust = check_thrust(d.thrust)?;
    }
    Ok((roll, thrust))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stamps_from_the_future_are_not_judged_or_remembered() {
        // On time, late, overtaken.
        assert_eq!(lateness(2000, 2.1, None, 0.5), None);
        assert_eq!(lateness(1400, 2.0, None, 0.5), Some("arrived too late"));
        assert!(lateness(1900, 2.0, Some(1950), 0.5).is_some());
        // 12 s ahead of the vehicle's clock (a sender that missed its reboot): applied as if
        // unstamped, and not kept as the stamp later ones must beat.
        assert!(!plausible_stamp(14_000, 2.0, 0.5));
        assert_eq!(lateness(14_000, 2.0, Some(1950), 0.5), None);
        assert!(plausible_stamp(2400, 2.0, 0.5) && !plausible_stamp(0, 2.0, 0.5));
    }

    fn msg(q: [f32; 4], thrust: f32, mask: u8) -> SET_ATTITUDE_TARGET_DATA {
        SET_ATTITUDE_TARGET_DATA {
            q,
            thrust,
            type_mask: AttitudeTargetTypemask::from_bits_retain(mask),
            ..SET_ATTITUDE_TARGET_DATA::default()
        }
    }

    #[test]
    fn roll_survives_yaw() {
        let q = quaternion_from_euler(0.5, 0.0, 2.0);
        assert!((roll_from_quaternion(q) - 0.5).abs() < 1e-6);
        let q = quaternion_from_euler(-0.3, 0.1, -2.5);
        assert!((roll_from_quaternion(q) + 0.3).abs() < 1e-6);
    }

    #[test]
    fn masks_and_rejects() {
        let q = quaternion_from_euler(0.4, 0.0, 0.0);
        assert_eq!(decode(&msg(q, 0.5, 0), 0.0, 0.1).map(|r| r.1), Ok(0.5));
        let (r, t) = decode(&msg(q, 0.5, 64), 0.0, 0.1).unwrap_or((9.0, 9.0));
        assert!((r - 0.4).abs() < 1e-6 && (t - 0.1).abs() < 1e-12);
        let (r, t) = decode(&msg([2.0, 0.0, 0.0, 0.0], 0.5, 128), 0.2, 0.1).unwrap_or((9.0, 9.0));
        assert!((r - 0.2).abs() < 1e-12 && (t - 0.5).abs() < 1e-12);
        assert!(matches!(
            decode(&msg([1.1, 0.0, 0.0, 0.0], 0.5, 0), 0.0, 0.0),
            Err(SetpointError::NonUnitQuaternion { .. })
        ));
        assert!(matches!(
            decode(&msg(q, 1.5, 0), 0.0, 0.0),
            Err(SetpointError::ThrustOutOfRange { .. })
        ));
        assert!(matches!(
            decode(&msg([f32::NAN, 0.0, 0.0, 0.0], 0.5, 0), 0.0, 0.0),
            Err(SetpointError::NonFiniteQuaternion)
        ));
    }
}
