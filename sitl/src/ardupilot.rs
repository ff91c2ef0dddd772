//! The `ardupilot-plane` personality: what ArduPlane 4.7 does that a companion computer sees.
//!
//! - HEARTBEAT: MAV_TYPE_FIXED_WING, MAV_AUTOPILOT_ARDUPILOTMEGA, custom_mode = ArduPlane's mode
//!   number ([`MODE_NAMES`], as in ArduPlane's `Mode::Number`), base_mode as ArduPlane's
//!   `GCS_MAVLINK_Plane::base_mode()` computes it with default parameters ([`base_mode`]).
//! - Modes flown: FBWA (wings level, throttle held), CRUISE (wings level, trim throttle), LOITER
//!   (circle around where it was entered), RTL (circle around home = the origin), GUIDED. Other
//!   ArduPlane mode numbers are DENIED.
//! - SET_ATTITUDE_TARGET, only in GUIDED, with ArduPlane's reading of type_mask ([`decode`]):
//!   bit 7 clear: roll, pitch, yaw all from q; bit 7 set: bit 0 / 1 / 2 clear selects roll /
//!   pitch / yaw from q; bit 6 clear: thrust (throttle = thrust · 100 %). Body rates are never
//!   used. The plant has no pitch or yaw axis (altitude is held), so only roll and throttle act.
//! - Each GUIDED axis falls back `guided_timeout_s` after its last target: roll to the GUIDED
//!   loiter around the point where GUIDED was entered (the plane turns back to it, as hard as
//!   its roll limit allows when far), throttle to the trim throttle (TECS). The mode stays
//!   GUIDED. Measured on ArduPlane SITL 4.7.0-dev: 10 s banked at -20 degrees, 160 and 245 m
//!   from where GUIDED was entered, then no more targets: -20 degrees held 3 s, then about
//!   -55 degrees (its roll limit is 65) back towards that point, and a circle around it.
//!
//! Measured behaviour this follows: `/work/shared/ardupilot/README.md` (see `sitl/README.md`).

use mavlink::dialects::common::{MavModeFlag, SET_ATTITUDE_TARGET_DATA};

use crate::config::ArdupilotPlaneConfig;
use crate::observe::Mode;
use crate::plane::{PlaneParams, PlanePlant, PlaneState};
use crate::setpoint::{check_quaternion, check_thrust, roll_from_quaternion, SetpointError};

pub const MODE_MANUAL: u32 = 0;
pub const MODE_CIRCLE: u32 = 1;
pub const MODE_STABILIZE: u32 = 2;
pub const MODE_TRAINING: u32 = 3;
pub const MODE_ACRO: u32 = 4;
pub const MODE_FBWA: u32 = 5;
pub const MODE_FBWB: u32 = 6;
pub const MODE_CRUISE: u32 = 7;
pub const MODE_AUTOTUNE: u32 = 8;
pub const MODE_AUTO: u32 = 10;
pub const MODE_RTL: u32 = 11;
pub const MODE_LOITER: u32 = 12;
pub const MODE_TAKEOFF: u32 = 13;
pub const MODE_GUIDED: u32 = 15;

/// ArduPlane's fixed-wing mode numbers and the names ground stations show for them.
pub const MODE_NAMES: [(u32, &str); 14] = [
    (MODE_MANUAL, "MANUAL"),
    (MODE_CIRCLE, "CIRCLE"),
    (MODE_STABILIZE, "STABILIZE"),
    (MODE_TRAINING, "TRAINING"),
    (MODE_ACRO, "ACRO"),
    (MODE_FBWA, "FBWA"),
    (MODE_FBWB, "FBWB"),
    (MODE_CRUISE, "CRUISE"),
    (MODE_AUTOTUNE, "AUTOTUNE"),
    (MODE_AUTO, "AUTO"),
    (MODE_RTL, "RTL"),
    (MODE_LOITER, "LOITER"),
    (MODE_TAKEOFF, "TAKEOFF"),
    (MODE_GUIDED, "GUIDED"),
];

/// The ArduPlane custom_mode of a mode this fake flies.
pub fn custom_mode(mode: Mode) -> u32 {
    match mode {
        Mode::Fbwa => MODE_FBWA,
        Mode::Cruise => MODE_CRUISE,
        Mode::Rtl => MODE_RTL,
        Mode::Loiter => MODE_LOITER,
        Mode::Guided => MODE_GUIDED,
    }
}

/// The mode this fake flies for an ArduPlane custom_mode (None: not flown, DENIED).
pub fn mode_of(custom_mode: u32) -> Option<Mode> {
    match custom_mode {
        MODE_FBWA => Some(Mode::Fbwa),
        MODE_CRUISE => Some(Mode::Cruise),
        MODE_RTL => Some(Mode::Rtl),
        MODE_LOITER => Some(Mode::Loiter),
        MODE_GUIDED => Some(Mode::Guided),
        _ => None,
    }
}

/// A mode by the name ground stations show (`"LOITER"`, case-insensitive); only flown modes.
pub fn mode_by_name(name: &str) -> Option<Mode> {
    let n = name.trim().to_ascii_uppercase();
    MODE_NAMES
        .iter()
        .find(|(_, s)| *s == n)
        .and_then(|&(m, _)| mode_of(m))
}

/// HEARTBEAT base_mode as `GCS_MAVLINK_Plane::base_mode()` builds it with default parameters:
/// CUSTOM_MODE_ENABLED always; STABILIZE_ENABLED in every mode but MANUAL/INITIALISING (all
/// flown modes); MANUAL_INPUT_ENABLED because STICK_MIXING defaults to FBW; GUIDED_ENABLED in
/// AUTO, RTL, LOITER, GUIDED, CIRCLE, TAKEOFF (ArduPlane never sets AUTO_ENABLED); SAFETY_ARMED
/// when armed. E.g. 217 armed in GUIDED, 209 armed in CRUISE / FBWA.
pub fn base_mode(mode: Mode, armed: bool) -> MavModeFlag {
    let mut m = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        | MavModeFlag::MAV_MODE_FLAG_STABILIZE_ENABLED
        | MavModeFlag::MAV_MODE_FLAG_MANUAL_INPUT_ENABLED;
    if matches!(mode, Mode::Rtl | Mode::Loiter | Mode::Guided) {
        m |= MavModeFlag::MAV_MODE_FLAG_GUIDED_ENABLED;
    }
    if armed {
        m |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
    }
    m
}

/// What one SET_ATTITUDE_TARGET sets (None = that axis is not targeted by this message).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct AttitudeTarget {
    pub roll_rad: Option<f64>,
    /// Decoded for completeness; this plant holds altitude and has no pitch axis.
    pub pitch_rad: Option<f64>,
    pub throttle_frac: Option<f64>,
}

const IGNORE_ROLL: u8 = 1;
const IGNORE_PITCH: u8 = 2;
const IGNORE_ATTITUDE: u8 = 128;
const IGNORE_THROTTLE: u8 = 64;

/// Decodes SET_ATTITUDE_TARGET the way ArduPlane reads it. A non-finite or non-unit quaternion
/// (when used) or a thrust outside [0, 1] (when used) rejects the whole message, as in the
/// generic personality.
pub fn decode(d: &SET_ATTITUDE_TARGET_DATA) -> Result<AttitudeTarget, SetpointError> {
    let mask = d.type_mask.bits();
    let (use_roll, use_pitch) = if mask & IGNORE_ATTITUDE == 0 {
        (true, true)
    } else {
        (mask & IGNORE_ROLL == 0, mask & IGNORE_PITCH == 0)
    };
    let mut t = AttitudeTarget::default();
    if use_roll || use_pitch {
        check_quaternion(d.q)?;
        let [w, x, y, z] = d.q.map(f64::from);
        if use_roll {
            t.roll_rad = Some(roll_from_quaternion(d.q));
        }
        if use_pitch {
            t.pitch_rad = Some((2.0 * (w * y - z * x)).clamp(-1.0, 1.0).asin());
        }
    }
    if mask & IGNORE_THROTTLE == 0 {
        t.throttle_frac = Some(check_thrust(d.thrust)?);
    }
    Ok(t)
}

/// Lookahead of the loiter's radial correction, m.
const LOITER_LOOKAHEAD_M: f64 = 60.0;
/// Gain from course error to lateral acceleration, 1/s (times airspeed).
const LOITER_COURSE_GAIN_PER_S: f64 = 1.0;

/// Roll that flies a clockwise circle of `radius_m` around `centre` (x North, y East): the
/// circle's centripetal acceleration `v² / R` plus a course correction towards the circle
/// (tangent course, bent inwards / outwards by atan((d - R) / lookahead)). A stand-in for
/// ArduPlane's L1 loiter: from any start it settles on the circle. Like ArduPlane, a radius
/// too tight for the speed within the roll limit is widened: the circle's bank stays within
/// [`LOITER_BANK_FRACTION`] of `roll_max_rad`, leaving the rest for corrections.
pub fn loiter_roll_rad(
    s: &PlaneState,
    centre: (f64, f64),
    radius_m: f64,
    params: &PlaneParams,
) -> f64 {
    use std::f64::consts::{FRAC_PI_2, PI, TAU};
    let v = s.v_mps;
    let turn = params.turn_rate_factor * params.g_mps2;
    let radius_m = radius_m.max(loiter_min_radius_m(v, params));
    let (rx, ry) = (s.x_m - centre.0, s.y_m - centre.1);
    let d = rx.hypot(ry);
    let bearing = ry.atan2(rx);
    let course = bearing + FRAC_PI_2 + ((d - radius_m) / LOITER_LOOKAHEAD_M).atan();
    let err = (course - s.psi_rad + PI).rem_euclid(TAU) - PI;
    let accel = v * v / radius_m + LOITER_COURSE_GAIN_PER_S * v * err;
    // The autopilot knows how its plane turns: psi' = factor · g tan(phi) / v.
    (accel / turn).atan()
}

/// Fraction of the roll limit the bank of a loiter circle may use.
pub const LOITER_BANK_FRACTION: f64 = 0.9;

/// The tightest loiter circle at speed `v`: bank `LOITER_BANK_FRACTION · roll_max_rad`.
pub fn loiter_min_radius_m(v_mps: f64, params: &PlaneParams) -> f64 {
    let bank = LOITER_BANK_FRACTION * params.roll_max_rad;
    v_mps * v_mps / (params.turn_rate_factor * params.g_mps2 * bank.tan())
}

/// The ArduPlane autopilot of one vehicle (sans-IO): its plant, the targets of each mode and the
/// per-axis GUIDED targets with their times.
#[derive(Debug, Clone)]
pub struct ArduPlane {
    pub plant: PlanePlant,
    guided_timeout_s: f64,
    loiter_radius_m: f64,
    trim_throttle_frac: f64,
    /// VFR_HUD.airspeed / v.
    pub hud_airspeed_ratio: f64,
    /// Centre of the LOITER / RTL circle, or of the GUIDED loiter.
    loiter_centre: (f64, f64),
    /// Throttle held in FBWA (the throttle when FBWA was entered).
    fbwa_throttle_frac: f64,
    /// Last GUIDED roll target (rad) and when it arrived (simulated s).
    roll_target: Option<(f64, f64)>,
    /// Last GUIDED throttle target (0..1) and when it arrived.
    throttle_target: Option<(f64, f64)>,
}

/// Which axes fell back in one [`ArduPlane::step`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Fallbacks {
    pub roll: bool,
    pub throttle: bool,
}

impl ArduPlane {
    pub fn new(cfg: &ArdupilotPlaneConfig, wind_mps: (f64, f64), initial: [f64; 4]) -> Self {
        let plant = PlanePlant::new(cfg.plane_params(), wind_mps, initial);
        Self {
            loiter_centre: (plant.state.x_m, plant.state.y_m),
            fbwa_throttle_frac: plant.throttle_frac(),
            plant,
            guided_timeout_s: cfg.guided_timeout_s,
            loiter_radius_m: cfg.loiter_radius_m,
            trim_throttle_frac: cfg.trim_throttle_frac,
            hud_airspeed_ratio: cfg.hud_airspeed_ratio,
            roll_target: None,
            throttle_target: None,
        }
    }

    fn here(&self) -> (f64, f64) {
        (self.plant.state.x_m, self.plant.state.y_m)
    }

    /// Entering `mode` (from another one): LOITER circles around here, RTL around home (the
    /// origin), FBWA holds the current throttle, GUIDED starts without targets, loitering
    /// around here as ArduPlane's GUIDED does until a target arrives.
    pub fn enter(&mut self, mode: Mode) {
        match mode {
            Mode::Loiter => self.loiter_centre = self.here(),
            Mode::Rtl => self.loiter_centre = (0.0, 0.0),
            Mode::Fbwa => self.fbwa_throttle_frac = self.plant.throttle_cmd_frac(),
            Mode::Guided => {
                self.loiter_centre = self.here();
                self.roll_target = None;
                self.throttle_target = None;
            }
            Mode::Cruise => {}
        }
        self.apply(mode);
    }

    /// A decoded SET_ATTITUDE_TARGET in GUIDED at simulated time `now_s`.
    pub fn on_target(&mut self, t: AttitudeTarget, now_s: f64, mode: Mode) {
        if let Some(r) = t.roll_rad {
            self.roll_target = Some((r, now_s));
        }
        if let Some(u) = t.throttle_frac {
            self.throttle_target = Some((u, now_s));
        }
        self.apply(mode);
    }

    /// Checks the GUIDED per-axis timeouts at `now_s`, then steps the plant by `dt_s`.
    pub fn step(&mut self, mode: Mode, now_s: f64, dt_s: f64) -> Fallbacks {
        let mut fell = Fallbacks::default();
        if mode == Mode::Guided {
            let stale = |t: Option<(f64, f64)>| {
                t.is_some_and(|(_, t0)| now_s - t0 >= self.guided_timeout_s - 1e-9)
            };
            if stale(self.roll_target) {
                self.roll_target = None;
                fell.roll = true;
            }
            if stale(self.throttle_target) {
                self.throttle_target = None;
                fell.throttle = true;
            }
        }
        self.apply(mode);
        self.plant.step(dt_s);
        fell
    }

    /// The next simulated time a GUIDED axis falls back (None: nothing pending).
    pub fn next_fallback_s(&self, mode: Mode, dt_s: f64) -> Option<f64> {
        if mode != Mode::Guided {
            return None;
        }
        [self.roll_target, self.throttle_target]
            .into_iter()
            .flatten()
            .map(|(_, t0)| t0 + self.guided_timeout_s + dt_s)
            .reduce(f64::min)
    }

    /// Whether GUIDED currently follows a roll / throttle target (not fallen back).
    pub fn guided_targets(&self) -> (Option<f64>, Option<f64>) {
        (
            self.roll_target.map(|r| r.0),
            self.throttle_target.map(|u| u.0),
        )
    }

    /// Sets the plant's demands for `mode`.
    fn apply(&mut self, mode: Mode) {
        let loiter = |s: &Self| {
            loiter_roll_rad(
                &s.plant.state,
                s.loiter_centre,
                s.loiter_radius_m,
                s.plant.params(),
            )
        };
        let trim = self.trim_throttle_frac;
        let (roll, throttle) = match mode {
            Mode::Fbwa => (0.0, self.fbwa_throttle_frac),
            Mode::Cruise => (0.0, trim),
            Mode::Loiter | Mode::Rtl => (loiter(self), trim),
            Mode::Guided => (
                self.roll_target.map_or_else(|| loiter(self), |r| r.0),
                self.throttle_target.map_or(trim, |u| u.0),
            ),
        };
        self.plant.command(roll, throttle);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::setpoint::quaternion_from_euler;
    use mavlink::dialects::common::AttitudeTargetTypemask;

    fn msg(q: [f32; 4], thrust: f32, mask: u8) -> SET_ATTITUDE_TARGET_DATA {
        SET_ATTITUDE_TARGET_DATA {
            q,
            thrust,
            type_mask: AttitudeTargetTypemask::from_bits_retain(mask),
            ..SET_ATTITUDE_TARGET_DATA::default()
        }
    }

    #[test]
    fn type_mask_is_read_the_arduplane_way() {
        let q = quaternion_from_euler(0.3, 0.1, 1.0);
        let near = |a: Option<f64>, b: f64| a.is_some_and(|a| (a - b).abs() < 1e-5);
        // 0x86: roll + thrust.
        let t = decode(&msg(q, 0.7, 0x86)).unwrap_or_default();
        assert!(near(t.roll_rad, 0.3) && t.pitch_rad.is_none());
        assert!(near(t.throttle_frac, 0.7));
        // 0x84: roll + pitch + thrust.
        let t = decode(&msg(q, 0.7, 0x84)).unwrap_or_default();
        assert!(near(t.roll_rad, 0.3) && near(t.pitch_rad, 0.1));
        // Bit 7 clear: everything from q, whatever bits 0..2 say.
        let t = decode(&msg(q, 0.7, 0x07)).unwrap_or_default();
        assert!(near(t.roll_rad, 0.3) && near(t.pitch_rad, 0.1));
        // 0x87: nothing from q (even a bad one), thrust only; 0xC7: nothing at all.
        let t = decode(&msg([9.0, 0.0, 0.0, 0.0], 0.2, 0x87)).unwrap_or_default();
        assert!(t.roll_rad.is_none() && t.pitch_rad.is_none() && near(t.throttle_frac, 0.2));
        assert_eq!(decode(&msg(q, 3.0, 0xC7)), Ok(AttitudeTarget::default()));
        // 0xC6: roll only.
        let t = decode(&msg(q, 3.0, 0xC6)).unwrap_or_default();
        assert!(near(t.roll_rad, 0.3) && t.throttle_frac.is_none());
        assert!(decode(&msg(q, 1.5, 0x86)).is_err());
        assert!(decode(&msg([1.2, 0.0, 0.0, 0.0], 0.5, 0x86)).is_err());
    }

    #[test]
    fn mode_numbers_and_base_mode() {
        assert_eq!(mode_by_name("guided"), Some(Mode::Guided));
        assert_eq!(mode_by_name("AUTO"), None);
        for m in [
            Mode::Fbwa,
            Mode::Cruise,
            Mode::Rtl,
            Mode::Loiter,
            Mode::Guided,
        ] {
            assert_eq!(mode_of(custom_mode(m)), Some(m));
        }
        assert_eq!(base_mode(Mode::Guided, true).bits(), 217);
        assert_eq!(base_mode(Mode::Cruise, true).bits(), 209);
        assert_eq!(base_mode(Mode::Loiter, false).bits(), 89);
    }

    #[test]
    fn loiter_settles_on_the_circle_from_the_centre() {
        let params = PlaneParams {
            g_mps2: 9.80665,
            weight_n: 20.0,
            thrust_max_n: 12.0,
            drag_coeff_n_per_mps2: 6.0 / 484.0,
            roll_tau_s: 0.5,
            roll_rate_max_rad_s: 1.0,
            roll_max_rad: 65f64.to_radians(),
            speed_min_mps: 9.0,
            roll_delay_s: 0.25,
            turn_rate_factor: 0.75,
            throttle_slew_per_s: 1.0,
        };
        // With a dead time and a plane that turns slower than a coordinated turn (the
        // autopilot knows it): 60 m within 65° of bank; 45° widens the circle to 77 m.
        for roll_max_deg in [65.0f64, 45.0] {
            let params = PlaneParams {
                roll_max_rad: roll_max_deg.to_radians(),
                ..params
            };
            let radius = loiter_min_radius_m(22.0, &params).max(60.0);
            assert_eq!(radius > 60.0, roll_max_deg == 45.0, "{radius}");
            for start in [[22.0, 0.0, 0.0, 0.0], [22.0, 2.0, 300.0, -200.0]] {
                let mut p = PlanePlant::new(params, (0.0, 0.0), start);
                let mut worst: f64 = 0.0;
                for i in 0..(120.0 / 0.005) as usize {
                    let roll = loiter_roll_rad(&p.state, (0.0, 0.0), 60.0, &params);
                    p.command(roll, 0.5);
                    p.step(0.005);
                    if i as f64 * 0.005 > 90.0 {
                        worst = worst.max((p.state.x_m.hypot(p.state.y_m) - radius).abs());
                    }
                }
                assert!(worst < 3.0, "from {start:?}: off the circle by {worst} m");
                assert!(p.derivative_now().psi > 0.0, "clockwise");
            }
        }
    }
}
