//! Flight modes: what MAV_CMD_DO_SET_MODE to send for a mode request under each autopilot
//! profile, and mode names from config (a name or a custom-mode number).

use serde::{Deserialize, Serialize};

use super::config::Profile;
use super::error::LinkError;
use crate::vehicle::SysId;

/// MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.
pub const CUSTOM_MODE_ENABLED: f32 = 1.0;

/// A mode as written in config: a name (`"GUIDED"`, `"CRUISE"`, `"AUTO.LOITER"`...) or the
/// profile's custom mode number.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum ModeSpec {
    Number(u32),
    Name(String),
}

impl std::fmt::Display for ModeSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ModeSpec::Number(n) => write!(f, "{n}"),
            ModeSpec::Name(s) => f.write_str(s),
        }
    }
}

/// What to ask a vehicle for.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ModeRequest {
    /// The profile's external-control mode: GUIDED (generic, ArduPlane) or OFFBOARD (PX4).
    Guided,
    /// A named or numbered mode (e.g. the hand-back mode from config).
    Mode(ModeSpec),
}

/// DO_SET_MODE parameters `(param1 base mode, param2 custom mode, param3 custom sub mode)`.
pub type ModeParams = (f32, f32, f32);

fn by_name(profile: Profile, name: &str) -> Option<(u32, u32)> {
    let n = name.trim().to_ascii_uppercase();
    let table: &[(&str, u32, u32)] = match profile {
        Profile::Generic => &[("MANUAL", 0, 0), ("CRUISE", 1, 0), ("GUIDED", 2, 0)],
        Profile::Px4 => &[
            ("MANUAL", 1, 0),
            ("ALTCTL", 2, 0),
            ("POSCTL", 3, 0),
            ("AUTO", 4, 0),
            ("AUTO.LOITER", 4, 3),
            ("AUTO.MISSION", 4, 4),
            ("AUTO.RTL", 4, 5),
            ("ACRO", 5, 0),
            ("OFFBOARD", 6, 0),
            ("STABILIZED", 7, 0),
        ],
        Profile::ArdupilotPlane => &[
            ("MANUAL", 0, 0),
            ("CIRCLE", 1, 0),
            ("STABILIZE", 2, 0),
            ("TRAINING", 3, 0),
            ("ACRO", 4, 0),
            ("FBWA", 5, 0),
            ("FBWB", 6, 0),
            ("CRUISE", 7, 0),
            ("AUTOTUNE", 8, 0),
            ("AUTO", 10, 0),
            ("RTL", 11, 0),
            ("LOITER", 12, 0),
            ("TAKEOFF", 13, 0),
            ("GUIDED", 15, 0),
        ],
    };
    table
        .iter()
        .find(|(k, _, _)| *k == n)
        .map(|&(_, m, s)| (m, s))
}

/// DO_SET_MODE parameters for a request under a profile.
pub fn do_set_mode_params(
    sys_id: SysId,
    profile: Profile,
    req: &ModeRequest,
) -> Result<ModeParams, LinkError> {
    let (main, sub) = match req {
        ModeRequest::Guided => match profile {
            Profile::Generic => (2, 0),
            Profile::Px4 => (6, 0),
            Profile::ArdupilotPlane => (15, 0),
        },
        ModeRequest::Mode(ModeSpec::Number(n)) => (*n, 0),
        ModeRequest::Mode(ModeSpec::Name(s)) => {
            by_name(profile, s).ok_or_else(|| LinkError::UnknownMode {
                sys_id,
                profile: profile.to_string(),
                mode: s.clone(),
            })?
        }
    };
    Ok((CUSTOM_MODE_ENABLED, main as f32, sub as f32))
}

/// True if a HEARTBEAT `custom_mode` is the profile's external-control mode (GUIDED, or PX4
/// OFFBOARD: main mode 6 in bits 16-23).
pub fn is_guided(profile: Profile, custom_mode: u32) -> bool {
    match profile {
        Profile::Generic => custom_mode == 2,
        Profile::Px4 => (custom_mode >> 16) & 0xFF == 6,
        Profile::ArdupilotPlane => custom_mode == 15,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn guided_per_profile() {
        let g = |p| do_set_mode_params(1, p, &ModeRequest::Guided).expect("guided");
        assert_eq!(g(Profile::Generic), (1.0, 2.0, 0.0));
        assert_eq!(g(Profile::Px4), (1.0, 6.0, 0.0));
        assert_eq!(g(Profile::ArdupilotPlane), (1.0, 15.0, 0.0));
    }

    #[test]
    fn heartbeat_guided_per_profile() {
        assert!(is_guided(Profile::Generic, 2) && !is_guided(Profile::Generic, 1));
        assert!(is_guided(Profile::Px4, 6 << 16) && !is_guided(Profile::Px4, 4 << 16 | 3 << 24));
        assert!(is_guided(Profile::ArdupilotPlane, 15) && !is_guided(Profile::ArdupilotPlane, 7));
    }

    #[test]
    fn names_numbers_and_unknown() {
        let m = |p, s: &str| do_set_mode_params(1, p, &ModeRequest::Mode(ModeSpec::Name(s.into())));
        assert_eq!(
            m(Profile::ArdupilotPlane, "fbwa").ok(),
            Some((1.0, 5.0, 0.0))
        );
        assert_eq!(
            m(Profile::ArdupilotPlane, "CRUISE").ok(),
            Some((1.0, 7.0, 0.0))
        );
        assert_eq!(m(Profile::Generic, "CRUISE").ok(), Some((1.0, 1.0, 0.0)));
        assert_eq!(m(Profile::Px4, "AUTO.LOITER").ok(), Some((1.0, 4.0, 3.0)));
        let e = m(Profile::Generic, "WARP").expect_err("unknown");
        assert!(e.to_string().contains("WARP") && e.to_string().contains("generic"));
        let n = do_set_mode_params(1, Profile::Px4, &ModeRequest::Mode(ModeSpec::Number(3)));
        assert_eq!(n.ok(), Some((1.0, 3.0, 0.0)));
        #[derive(Deserialize)]
        struct C {
            a: ModeSpec,
            b: ModeSpec,
        }
        let c: C = toml::from_str("a = 7\nb = \"FBWA\"").expect("toml");
        assert_eq!(
            (c.a, c.b),
            (ModeSpec::Number(7), ModeSpec::Name("FBWA".into()))
        );
    }
}
