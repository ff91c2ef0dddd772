//! `wingman fit`: estimate the lagged aircraft model's parameters ([`crate::model::lagged`])
//! from a recorded flight (`.tlog`) and print them as an `[aircraft]` config fragment.
//!
//! # Data
//!
//! The tlog is read record by record ([`read`]; frames decoded by
//! [`crate::link::framing::Decoder`]). For the chosen vehicle (`--sys-id`, or the only system
//! that sent ATTITUDE) it takes ATTITUDE.roll, the ground speed from GLOBAL_POSITION_INT vx, vy
//! (what the companion's model flies; else VFR_HUD.airspeed), and the SET_ATTITUDE_TARGET
//! frames addressed to it: roll from the quaternion (ZYX), throttle = thrust (the companion sends
//! `thrust = T / thrust_max_n` for generic and PX4, the throttle itself for ArduPlane, so it is
//! the throttle either way; VFR_HUD.throttle when no command carries one). Everything is put on
//! the vehicle's own clock (`time_boot_ms`): messages without a vehicle stamp (VFR_HUD, the
//! commands) by the least-delay fit of the vehicle's stamps to the log's stamps ([`series`]). Commands become *holds*: runs of the same
//! value, each starting at its first frame.
//!
//! # Roll: after `roll_delay_s`, `phi' = clamp((phi_c - phi) / roll_tau_s, ±roll_rate_max_rad_s)`
//!
//! For every roll hold the model's roll (closed form: held for the dead time, then a ramp at the
//! rate limit while the lag would turn faster, then the exponential lag) is started from the
//! measured roll at the hold's start and compared with ATTITUDE.roll until the hold ends. The
//! dead time, `roll_tau_s` and `roll_rate_max_rad_s` minimise the sum of squares over all holds:
//! a grid (dead times 0-0.5 s, log grids in the other two), then alternating golden-section
//! searches. The fit without a limit is made too; a limit is reported only if it cuts the
//! squared residual by more than 2 % and is reached in at least two steps (one late command
//! looks like a limit), else `roll_rate_max_rad_s = 0`, unlimited. The best fit without a dead
//! time is printed as a comment, for a model without one.
//!
//! # Speed: `v' = g (T - D(v)) / W`, `D = drag_n (v / drag_ref_speed_mps)^2`, `T = throttle thrust_max_n`
//!
//! 1. Trim: a throttle hold of at least 3 s whose speed, over its last 40 %, drifted less than
//!    1.5 % (beyond what the noise explains) and scattered about its trend by less than 2.5 %
//!    (a phugoid is no trim) has settled; its trim speed is the mean over its last 20 %. Least squares through the origin of `v_trim^2 = c throttle` gives
//!    `c = (thrust_max_n / drag_n) drag_ref_speed_mps^2`; the RMS of `v_trim - sqrt(c throttle)`
//!    is reported. At least two distinct settled throttles are needed.
//! 2. Scale: thrust and drag are identifiable only relative to the mass, from the speed's time
//!    constant. With `k = drag_n / drag_ref_speed_mps^2` the model is `v' = a (c throttle - v^2)`,
//!    `a = g k / W` (linearised time constant `W / (2 g k v) = 1 / (2 a v)`). Each settled
//!    throttle hold is predicted in closed form (tanh / coth) from the measured speed at its
//!    start; `a` minimises the squared residual (log grid, then golden-section). Holds that did
//!    not settle are left out: there the trim law itself does not hold.
//! 3. With `W` as given (`--weight-n`, default 20 N) and `g`: `k = a W / g`,
//!    `drag_ref_speed_mps = sqrt(c * mean held throttle)` (the trim speed at the mean throttle),
//!    `drag_n = k drag_ref_speed_mps^2`, `thrust_max_n = c k`, `thrust_min_n` = the lowest held
//!    throttle times `thrust_max_n`.
//!
//! # The rest
//!
//! `turn_law`: the course rate over half a second of GLOBAL_POSITION_INT velocities against
//! `g tan(phi) / v` and `g sin(phi) / v` in steady banks of 0.1 rad or more (roll within 0.05
//! rad of its mean over the span); the smaller RMS wins.
//! `roll_max_rad`: the largest commanded roll. `speed_min_mps`: the slowest speed seen (a floor
//! for the model, not a stall speed). `g_mps2` and `weight_n` are not fitted.
//!
//! Not modelled, so absorbed into the fit and visible in the residuals: roll overshoot or
//! steady-state error, climb or descent with throttle, wind, and commands the
//! vehicle ignored (e.g. sent before it was in GUIDED).

pub mod read;
pub mod roll;
pub mod search;
pub mod series;
pub mod speed;
pub mod turn;

use std::fmt::Write as _;
use std::path::Path;

use crate::model::{AircraftParams, DragLaw, TurnLaw};

pub use roll::RollFit;
pub use speed::{NotIdentified, SpeedFit};
pub use turn::TurnFit;

/// Why a tlog could not be fitted.
#[derive(Debug, thiserror::Error)]
pub enum FitError {
    #[error("cannot read {path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("tlog byte offset {offset}: record {record} is truncated: it needs {need} bytes for {what}, the file has {have} left")]
    Truncated {
        offset: usize,
        record: usize,
        what: &'static str,
        need: usize,
        have: usize,
    },
    #[error("tlog byte offset {offset}: record {record} (at byte offset {record_offset}) does not hold a MAVLink frame: found {found:#04x} after its 8-byte timestamp, not 0xfe or 0xfd")]
    NotAFrame {
        offset: usize,
        record: usize,
        record_offset: usize,
        found: u8,
    },
    #[error("the tlog holds several vehicles (system ids {0:?}): choose one with --sys-id")]
    Ambiguous(Vec<u8>),
    #[error("{0}")]
    NoData(String),
}

/// What the fit assumes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitOptions {
    /// The vehicle; `None`: the only one in the log.
    pub sys_id: Option<u8>,
    /// Weight, N (not identifiable: thrust and drag scale with it).
    pub weight_n: f64,
    pub g_mps2: f64,
}

impl Default for FitOptions {
    fn default() -> Self {
        Self {
            sys_id: None,
            weight_n: 20.0,
            g_mps2: 9.8,
        }
    }
}

/// Everything fitted from one vehicle's flight.
#[derive(Debug, Clone)]
pub struct Fit {
    pub options: FitOptions,
    pub sys_id: u8,
    pub records: usize,
    pub skipped: usize,
    pub skipped_unknown: usize,
    pub commands: usize,
    pub speed_source: &'static str,
    pub throttle_source: &'static str,
    pub roll: Option<RollFit>,
    pub speed: Result<SpeedFit, NotIdentified>,
    pub turn: Result<TurnFit, String>,
    /// Largest commanded and measured |roll|, rad.
    pub roll_cmd_max_rad: Option<f64>,
    pub roll_measured_max_rad: f64,
    /// Lowest held throttle.
    pub throttle_min: Option<f64>,
    /// Slowest speed seen, m/s.
    pub speed_min_mps: Option<f64>,
}

/// The scale of the speed law for weight `w`: `(k, drag_ref_speed_mps, drag_n, thrust_max_n)`.
fn scale(s: &SpeedFit, w: f64, g: f64) -> (f64, f64, f64, f64) {
    let k = s.a * w / g;
    let mean = s.trims.iter().map(|t| t.throttle).sum::<f64>() / s.trims.len() as f64;
    let v_ref = (s.c * mean).sqrt();
    (k, v_ref, k * v_ref * v_ref, s.c * k)
}

impl Fit {
    /// The fitted parameters, if roll and speed were both identified (else `None`).
    pub fn params(&self) -> Option<AircraftParams> {
        let (roll, speed) = (self.roll?, self.speed.as_ref().ok()?);
        let o = &self.options;
        let (_, v_ref, drag_n, thrust_max) = scale(speed, o.weight_n, o.g_mps2);
        Some(AircraftParams {
            g_mps2: o.g_mps2,
            weight_n: o.weight_n,
            drag: DragLaw::Quadratic,
            drag_n,
            drag_ref_speed_mps: v_ref,
            thrust_min_n: self.throttle_min.unwrap_or(0.0) * thrust_max,
            thrust_max_n: thrust_max,
            roll_max_rad: self.roll_cmd_max_rad.unwrap_or(self.roll_measured_max_rad),
            roll_tau_s: roll.model.tau_s,
            roll_rate_max_rad_s: roll.model.rate_max_rad_s,
            roll_delay_s: roll.model.delay_s,
            turn_gain: self.turn.as_ref().map(|t| t.gain).unwrap_or(1.0),
            speed_min_mps: self.speed_min_mps.unwrap_or(1.0).max(0.1),
            turn_law: self.turn.as_ref().map(|t| t.law).unwrap_or(TurnLaw::Tan),
        })
    }

    /// The `[aircraft]` fragment, a comment on every value.
    pub fn fragment(&self) -> String {
        let o = &self.options;
        let mut s = String::new();
        let deg = f64::to_degrees;
        let mut head = format!(
            "# wingman fit: lagged aircraft model of system id {} from {} tlog records",
            self.sys_id, self.records
        );
        if self.skipped > 0 {
            let _ = write!(
                head,
                " ({} frames skipped, {} of them message ids outside the common dialect)",
                self.skipped, self.skipped_unknown
            );
        }
        let mut out = format!(
            "{head}\n# {} SET_ATTITUDE_TARGET to it; throttle from {}, speed from {}\n[aircraft]\n",
            self.commands, self.throttle_source, self.speed_source
        );
        line(
            &mut s,
            "g_mps2",
            num(o.g_mps2),
            "not fitted: the model's gravity".into(),
        );
        line(
            &mut s,
            "weight_n",
            num(o.weight_n),
            "not fitted: as given (--weight-n); drag_n and thrust_max_n scale with it".into(),
        );
        match &self.speed {
            Ok(sp) => {
                let (k, v_ref, drag_n, thrust_max) = scale(sp, o.weight_n, o.g_mps2);
                let mean_thr = v_ref * v_ref / sp.c;
                line(
                    &mut s,
                    "drag",
                    "\"quadratic\"".into(),
                    format!(
                        "v_trim^2 = {} throttle fitted to {} settled throttle holds, RMS {} m/s",
                        num(sp.c),
                        sp.trims.len(),
                        num(sp.trim_rms_mps)
                    ),
                );
                line(
                    &mut s,
                    "drag_ref_speed_mps",
                    num(v_ref),
                    format!(
                        "trim speed at the mean held throttle {} (that fit)",
                        num(mean_thr)
                    ),
                );
                line(
&mut s,
                    "drag_n",
                    num(drag_n),
                    format!(
                        "k v_ref^2, k = {} N s^2/m^2 from the speed response of the {} settled holds ({} steps, {} samples): linearised tau {} s at v_ref, RMS {} m/s",
                        num(k),
                        sp.response_holds,
                        sp.response_steps,
                        sp.response_samples,
                        num(1.0 / (2.0 * sp.a * v_ref)),
                        num(sp.response_rms_mps)
                    ),
                );
                line(
                    &mut s,
                    "thrust_max_n",
                    num(thrust_max),
                    format!(
                        "c k: throttle 1 trims at {} m/s (same fits)",
                        num(sp.c.sqrt())
                    ),
                );
                if let Some(tmin) = self.throttle_min {
                    line(
                        &mut s,
                        "thrust_min_n",
                        num(tmin * thrust_max),
                        format!("lowest held throttle {} times thrust_max_n", num(tmin)),
                    );
                }
            }
            Err(NotIdentified(why)) => {
                let _ = writeln!(s, "# drag, drag_n, drag_ref_speed_mps, thrust_max_n, thrust_min_n: not identified: {why}");
            }
        }
        match (&self.roll, self.roll_cmd_max_rad) {
            (Some(r), _) => {
                let m = r.model;
                let fitted = format!(
                    "{} roll holds ({} steps, largest {} deg; {} ATTITUDE samples)",
                    r.holds,
                    r.steps,
                    num(deg(r.largest_step_rad)),
                    r.samples
                );
                line(
                    &mut s,
                    "roll_delay_s",
                    num(m.delay_s),
                    format!("dead time, fitted with the lag and limit to {fitted}"),
                );
                line(
                    &mut s,
                    "roll_tau_s",
                    num(m.tau_s),
                    format!("first-order lag, same fit: RMS {} deg", num(deg(m.rms_rad))),
                );
                if m.rate_max_rad_s > 0.0 {
                    line(
                        &mut s,
                        "roll_rate_max_rad_s",
                        num(m.rate_max_rad_s),
                        format!(
                            "same fit; reached in {} of {} steps (without a limit RMS {} deg)",
                            m.limited_steps,
                            r.steps,
                            num(deg(m.rms_unlimited_rad))
                        ),
                    );
                } else {
                    line(
                        &mut s,
                        "roll_rate_max_rad_s",
                        "0.0".into(),
                        format!(
                            "unlimited: a limit does not improve the fit (the lag alone turns at most {} rad/s in these steps)",
                            num(r.largest_lag_rate_rad_s)
                        ),
                    );
                }
                let w = r.without_delay;
                let _ = writeln!(
                    s,
                    "# without a dead time (roll_delay_s = 0): roll_tau_s = {}, roll_rate_max_rad_s = {}, RMS {} deg",
                    num(w.tau_s),
                    num(w.rate_max_rad_s),
                    num(deg(w.rms_rad))
                );
            }
            (None, _) => {
                let _ = writeln!(
                    s,
                    "# roll_delay_s, roll_tau_s, roll_rate_max_rad_s: not identified: no roll command step of {} rad or more with ATTITUDE after it",
                    roll::MIN_STEP_RAD
                );
            }
        }
        match self.roll_cmd_max_rad {
            Some(r) => line(
                &mut s,
                "roll_max_rad",
                num(r),
                format!(
                    "largest commanded roll ({} deg; largest measured {} deg)",
                    num(deg(r)),
                    num(deg(self.roll_measured_max_rad))
                ),
            ),
            None => line(
                &mut s,
                "roll_max_rad",
                num(self.roll_measured_max_rad),
                "largest measured roll (no roll commands)".into(),
            ),
        }
        if let Some(v) = self.speed_min_mps {
            line(
                &mut s,
                "speed_min_mps",
                num(v),
                format!(
                    "slowest speed seen ({}); a floor, not a stall speed",
                    self.speed_source
                ),
            );
        }
        match &self.turn {
            Ok(t) => {
                let (name, other) = if t.law == TurnLaw::Tan {
                    ("tan", "sin")
                } else {
                    ("sin", "tan")
                };
                let (rms, rms_other, gain_other) = if t.law == TurnLaw::Tan {
                    (t.rms_tan, t.rms_sin, t.gain_sin)
                } else {
                    (t.rms_sin, t.rms_tan, t.gain_tan)
                };
                line(
                    &mut s,
                    "turn_law",
                    format!("\"{name}\""),
                    format!(
                        "course rate vs turn_gain g {name}(roll) / v over {} half-second spans in a steady bank: RMS {} rad/s ({other}: RMS {} with gain {})",
                        t.samples,
                        num(rms),
                        num(rms_other),
                        num(gain_other)
                    ),
                );
                line(
                    &mut s,
                    "turn_gain",
                    num(t.gain),
                    format!(
                        "same fit (1: the law exactly; measured / (g tan(roll) / v) = {})",
                        num(t.gain_tan)
                    ),
                );
            }
            Err(why) => {
                line(
                    &mut s,
                    "turn_law",
                    "\"tan\"".into(),
                    format!("not identified, the coordinated turn assumed: {why}"),
                );
                line(
                    &mut s,
                    "turn_gain",
                    "1.0".into(),
                    "not identified (see turn_law)".into(),
                );
            }
        }
        if let Ok(sp) = &self.speed {
            let _ = writeln!(s, "# trims (throttle: settled speed, law):");
            for t in &sp.trims {
                let _ = writeln!(
                    s,
                    "#   {}: {} m/s ({} m/s), held {}..{} s",
                    num(t.throttle),
                    num(t.speed_mps),
                    num((sp.c * t.throttle).sqrt()),
                    num(t.t0),
                    num(t.t1)
                );
            }
        }
        out.push_str(&s);
        out
    }
}

/// One `key = value  # note` line.
fn line(s: &mut String, key: &str, value: String, note: String) {
    let kv = format!("{key} = {value}");
    let _ = writeln!(s, "{kv:<36} # {note}");
}

/// A TOML float with four significant digits (below 1e-6: 0).
pub fn num(x: f64) -> String {
    if x.abs() < 1e-6 || !x.is_finite() {
        return if x.is_finite() {
            "0.0".into()
        } else {
            format!("{x}")
        };
    }
    let digits = (3 - x.abs().log10().floor() as i32).max(0) as usize;
    let mut s = format!("{x:.digits$}");
    if s.contains('.') {
        while s.ends_with('0') {
            s.pop();
        }
    }
    if s.ends_with('.') || !s.contains('.') {
        s.push_str(if s.ends_with('.') { "0" } else { ".0" });
    }
    s
}

/// Fit a tlog's bytes.
pub fn fit_bytes(bytes: &[u8], options: FitOptions) -> Result<Fit, FitError> {
    let log = read::parse(bytes)?;
    let ids = series::vehicles(&log.records);
    let sys_id = match options.sys_id {
        Some(id) if ids.contains(&id) => id,
        Some(id) => {
            return Err(FitError::NoData(format!(
                "no ATTITUDE from system id {id} in the tlog (vehicles: {ids:?})"
            )))
        }
        None => match ids.as_slice() {
            [id] => *id,
            [] => {
                return Err(FitError::NoData(
                    "no vehicle in the tlog: no ATTITUDE from any system".into(),
                ))
            }
            _ => return Err(FitError::Ambiguous(ids)),
        },
    };
    let s = series::extract(&log.records, sys_id)?;
    let roll = roll::fit(&s.roll, &s.roll_holds);
    let speed = speed::fit(&s.speed, &s.throttle_holds);
    let turn = turn::fit(&s.velocity, &s.roll, options.g_mps2);
    let fold_max = |it: &mut dyn Iterator<Item = f64>| {
        it.fold(None, |m: Option<f64>, x| Some(m.map_or(x, |m| m.max(x))))
    };
    Ok(Fit {
        options: FitOptions {
            sys_id: Some(sys_id),
            ..options
        },
        sys_id,
        records: log.records.len(),
        skipped: log.skipped.len(),
        skipped_unknown: log.skipped_unknown(),
        commands: s.commands,
        speed_source: s.speed_source,
        throttle_source: s.throttle_source,
        roll,
        speed,
        turn,
        roll_cmd_max_rad: fold_max(&mut s.roll_holds.iter().map(|h| h.value.abs())),
        roll_measured_max_rad: fold_max(&mut s.roll.iter().map(|p| p.1.abs())).unwrap_or(0.0),
        throttle_min: s
            .throttle_holds
            .iter()
            .map(|h| h.value)
            .fold(None, |m: Option<f64>, x| Some(m.map_or(x, |m| m.min(x)))),
        speed_min_mps: s
            .speed
            .iter()
            .map(|p| p.1)
            .fold(None, |m: Option<f64>, x| Some(m.map_or(x, |m| m.min(x)))),
    })
}

/// Fit a tlog file.
pub fn fit_file(path: &Path, options: FitOptions) -> Result<Fit, FitError> {
    let bytes = std::fs::read(path).map_err(|e| FitError::Io {
        path: path.display().to_string(),
        source: e,
    })?;
    fit_bytes(&bytes, options)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_are_toml_floats() {
        assert_eq!(num(20.0), "20.0");
        assert_eq!(num(0.40123), "0.4012");
        assert_eq!(num(1452.3), "1452.0");
        assert_eq!(num(22.06), "22.06");
        assert_eq!(num(0.0), "0.0");
        assert_eq!(num(5e-15), "0.0");
        assert_eq!(num(-0.5), "-0.5");
    }
}
