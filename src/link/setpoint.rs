//! Setpoints to SET_ATTITUDE_TARGET, per autopilot profile: clamp roll and thrust to the
//! vehicle's limits, then encode roll in the quaternion (pitch 0, yaw = current heading) and
//! thrust as T / T_max with the profile's type_mask.

use mavlink::dialects::common::{AttitudeTargetTypemask, SET_ATTITUDE_TARGET_DATA};

use super::config::{Profile, VehicleLink};
use super::error::LinkError;
use crate::frames::attitude_target_quaternion;
use crate::vehicle::Setpoint;

/// type_mask for generic and PX4: body roll, pitch and yaw rates ignored.
pub const TYPE_MASK_GENERIC: u8 = 7;
/// type_mask for ArduPlane: ATTITUDE_IGNORE (128) plus pitch and yaw rate ignore (2 | 4), which
/// ArduPlane reads as "roll from the quaternion, throttle from thrust".
pub const TYPE_MASK_ARDUPILOT_PLANE: u8 = 134;

/// The profile's type_mask.
pub fn type_mask(profile: Profile) -> u8 {
    match profile {
        Profile::Generic | Profile::Px4 => TYPE_MASK_GENERIC,
        Profile::ArdupilotPlane => TYPE_MASK_ARDUPILOT_PLANE,
    }
}

/// Clamp a setpoint into `[0, thrust_max_n]` x `[-roll_max_rad, roll_max_rad]`. Returns the
/// clamped setpoint and a description of what was clamped (empty if nothing). A non-finite
/// component is an error.
pub fn clamp(v: &VehicleLink, sp: Setpoint) -> Result<(Setpoint, Vec<String>), LinkError> {
    for (field, value) in [("thrust_n", sp.thrust_n), ("roll_rad", sp.roll_rad)] {
        if !value.is_finite() {
            return Err(LinkError::InvalidSetpoint {
                sys_id: v.sys_id,
                field,
                value,
            });
        }
    }
    let mut notes = Vec::new();
    let thrust = sp.thrust_n.clamp(0.0, v.thrust_max_n);
    if thrust != sp.thrust_n {
        notes.push(format!(
            "thrust_n {} clamped to {} (limit [0, {}])",
            sp.thrust_n, thrust, v.thrust_max_n
        ));
    }
    let roll = sp.roll_rad.clamp(-v.roll_max_rad, v.roll_max_rad);
    if roll != sp.roll_rad {
        notes.push(format!(
            "roll_rad {} clamped to {} (limit ±{})",
            sp.roll_rad, roll, v.roll_max_rad
        ));
    }
    Ok((Setpoint::new(thrust, roll), notes))
}

/// Encode an already-clamped setpoint for the vehicle's profile.
pub fn attitude_target(
    v: &VehicleLink,
    sp: Setpoint,
    yaw_rad: Option<f64>,
    time_boot_ms: u32,
) -> SET_ATTITUDE_TARGET_DATA {
    let thrust = (sp.thrust_n / v.thrust_max_n).clamp(0.0, 1.0) as f32;
    SET_ATTITUDE_TARGET_DATA {
        time_boot_ms,
        q: attitude_target_quaternion(sp.roll_rad, yaw_rad),
        body_roll_rate: 0.0,
        body_pitch_rate: 0.0,
        body_yaw_rate: 0.0,
        thrust,
        target_system: v.sys_id,
        target_component: v.component_id,
        type_mask: AttitudeTargetTypemask::from_bits_retain(type_mask(v.profile)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frames::euler_from_quaternion;

    fn vehicle(profile: Profile) -> VehicleLink {
        VehicleLink {
            sys_id: 4,
            component_id: 1,
            connection: "udpin:127.0.0.1:0".into(),
            profile,
            thrust_max_n: 6000.0,
            roll_max_rad: 1.0,
        }
    }

    fn roll_of(m: &SET_ATTITUDE_TARGET_DATA) -> f64 {
        let q = m.q.map(f64::from);
        euler_from_quaternion(q).map(|e| e.0).unwrap_or(f64::NAN)
    }

    #[test]
    fn generic_and_px4_encoding() {
        for p in [Profile::Generic, Profile::Px4] {
            let v = vehicle(p);
            let m = attitude_target(&v, Setpoint::new(3000.0, 0.4), Some(1.0), 99);
            assert_eq!(m.type_mask.bits(), 7);
            assert!((m.thrust - 0.5).abs() < 1e-6);
            assert!((roll_of(&m) - 0.4).abs() < 1e-6);
            assert_eq!(
                (m.target_system, m.target_component, m.time_boot_ms),
                (4, 1, 99)
            );
        }
    }

    #[test]
    fn ardupilot_plane_encoding() {
        let v = vehicle(Profile::ArdupilotPlane);
        let m = attitude_target(&v, Setpoint::new(1500.0, -0.3), None, 0);
        assert_eq!(m.type_mask.bits(), 134);
        assert!((m.thrust - 0.25).abs() < 1e-6);
        assert!((roll_of(&m) + 0.3).abs() < 1e-6);
    }

    #[test]
    fn clamping_and_nan() {
        let v = vehicle(Profile::Generic);
        let (sp, notes) = clamp(&v, Setpoint::new(9000.0, -2.0)).expect("finite");
        assert_eq!(sp, Setpoint::new(6000.0, -1.0));
        assert_eq!(notes.len(), 2);
        let (sp, notes) = clamp(&v, Setpoint::new(-5.0, 0.2)).expect("finite");
        assert_eq!(sp, Setpoint::new(0.0, 0.2));
        assert_eq!(notes.len(), 1);
        assert!(clamp(&v, Setpoint::new(100.0, 0.1))
            .expect("ok")
            .1
            .is_empty());
        let e = clamp(&v, Setpoint::new(f64::NAN, 0.0)).expect_err("nan");
        assert!(e.to_string().contains("thrust_n"));
    }
}
