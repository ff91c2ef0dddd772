//! Telemetry to the model's state: validate GLOBAL_POSITION_INT and ATTITUDE, project the
//! position on the shared tangent plane, derive speed and course from (vx, vy) (falling back to
//! `hdg`, then ATTITUDE.yaw, when slow), keep the course continuous through turns, reject jumps
//! no aircraft could make, and map the vehicle's `time_boot_ms` onto the mission clock.

use mavlink::dialects::common::{ATTITUDE_DATA, GLOBAL_POSITION_INT_DATA};

use super::latency::{LinkDelay, MAX_RTT_S};
use crate::frames::{speed_course, unwrap_near, wrap_pi, TangentPlane};
use crate::model::State;
use crate::vehicle::{SysId, Telemetry};
use wingman_common::{ratelimit::Verdict, WarnLimiter};

/// Why a message was rejected: the field, its value and the reason.
#[derive(Debug, Clone, PartialEq)]
pub struct Reject {
    pub field: &'static str,
    pub value: String,
    pub reason: String,
    /// Nothing is wrong with the input (a repeated fix, or one that arrived before the origin
    /// was known): it is dropped at debug level instead of warned about.
    pub benign: bool,
}

impl std::fmt::Display for Reject {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} = {}: {}", self.field, self.value, self.reason)
    }
}

fn reject(field: &'static str, value: impl std::fmt::Display, reason: impl Into<String>) -> Reject {
    Reject {
        field,
        value: value.to_string(),
        reason: reason.into(),
        benign: false,
    }
}

/// A backwards step of `time_boot_ms` larger than this is a reboot, ms.
const REBOOT_STEP_MS: u32 = 1000;
/// How fast the offset estimate may relax upwards (clock drift allowance), s per s.
const DRIFT_RELAX: f64 = 1e-4;
/// A sample may be dated at most this much after it arrived (the spread of the link's delay
/// and of the offset estimate); more is a forward jump of `time_boot_ms`, s.
pub const FUTURE_TOLERANCE_S: f64 = 0.25;
/// How much longer one frame may take over the link than another, s (bounds the time between
/// two fixes by their arrivals).
pub const MAX_DELAY_SPREAD_S: f64 = 1.0;
/// What a fix may be off the track predicted from the last one besides the aircraft's own
/// acceleration (GNSS noise and glitches), m.
pub const POSITION_SLACK_M: f64 = 5.0;
/// The same for the reported velocity, m/s, and for the drift of the position per second of
/// prediction, m/s.
pub const VELOCITY_SLACK_MPS: f64 = 2.0;

/// Maps a vehicle's `time_boot_ms` onto the mission clock, `mission = boot + offset`, dating a
/// sample by when it was true. The offset is the TIMESYNC measurement ([`LinkDelay`]) when the
/// autopilot answers and the answer agrees with the arrivals (nothing arrives before it was
/// sent), else the minimum of `arrival - boot` seen (the least delayed sample) less the
/// configured one-way bound. The minimum relaxes slowly upwards for drift and is reset when the
/// vehicle reboots. Only accepted samples move it: a sample dated more than
/// [`FUTURE_TOLERANCE_S`] after it arrived is refused (a forward jump), unless
/// [`RECOVER_AFTER`] in a row agree, when the time base was the one that was wrong.
#[derive(Debug, Clone, Default)]
pub struct TimeSync {
    arrival_offset_s: Option<f64>,
    last_arrival_s: f64,
    max_boot_ms: Option<u32>,
    delay: LinkDelay,
    /// Refused future-dated samples that agree with each other: (their `arrival - boot`, count).
    future_run: Option<(f64, u32)>,
}

impl TimeSync {
    /// True if `boot_ms` went backwards by more than a second (the vehicle rebooted).
    pub fn is_reboot(&self, boot_ms: u32) -> bool {
        self.max_boot_ms
            .is_some_and(|m| boot_ms.saturating_add(REBOOT_STEP_MS) < m)
    }

    /// Forget everything (after a reboot).
    pub fn reset(&mut self) {
        *self = Self::default();
    }

    fn relaxed_arrival_offset(&self, arrival_s: f64) -> Option<f64> {
        self.arrival_offset_s
            .map(|o| o + DRIFT_RELAX * (arrival_s - self.last_arrival_s).max(0.0))
    }

    /// The offset (mission - vehicle time), s: TIMESYNC's if it agrees with the arrivals, else
    /// the least delayed arrival's less `bound_s`.
    pub fn offset_s(&self, bound_s: f64) -> Option<f64> {
        let arrivals = self.arrival_offset_s;
        match (self.delay.offset_s(), arrivals) {
            (Some(t), Some(a)) if t <= a + FUTURE_TOLERANCE_S && t >= a - MAX_RTT_S => Some(t),
            (_, Some(a)) => Some(a - bound_s),
            (t, None) => t,
        }
    }

    /// The one-way delay of the link, s: TIMESYNC's measure, else `bound_s`.
    pub fn one_way_s(&self, bound_s: f64) -> f64 {
        self.delay.one_way_s().unwrap_or(bound_s)
    }

    /// A TIMESYNC reply (see [`LinkDelay::on_reply`]).
    pub fn on_timesync(&mut self, tc1_ns: i64, ts1_ns: i64, now_s: f64) -> bool {
        self.delay.on_reply(tc1_ns, ts1_ns, now_s)
    }

    /// Date a sample stamped `boot_ms` that arrived at `arrival_s` (nothing is changed):
    /// refused when it is dated after its arrival by more than the tolerance.
    fn date(
        &mut self,
        field: &'static str,
        boot_ms: u32,
        arrival_s: f64,
        bound_s: f64,
        warns: &mut WarnLimiter<&'static str>,
    ) -> Result<f64, Reject> {
        let boot_s = f64::from(boot_ms) / 1000.0;
        let sample = arrival_s - boot_s;
        let Some(relaxed) = self.relaxed_arrival_offset(arrival_s) else {
            return Ok(boot_s + self.delay.offset_s().unwrap_or(sample - bound_s));
        };
        let ahead = relaxed - sample;
        if ahead > FUTURE_TOLERANCE_S {
            let run = match self.future_run {
                Some((s, n)) if (s - sample).abs() <= FUTURE_TOLERANCE_S => n + 1,
                _ => 1,
            };
            self.future_run = Some((sample, run));
            if run < RECOVER_AFTER {
                return Err(reject(
                    field,
                    boot_ms,
                    format!("dated {ahead:.3} s after it arrived (a forward jump of the vehicle's clock)"),
                ));
            }
            if let Verdict::Write { suppressed } = warns.check(&"time base", arrival_s) {
                tracing::warn!(
                    suppressed,
                    "{RECOVER_AFTER} samples in a row agree on a later clock; the time base restarts from them"
                );
            }
            self.arrival_offset_s = Some(sample);
            self.delay.reset();
        }
        let offset = self.offset_s(bound_s).unwrap_or(sample - bound_s);
        Ok(boot_s + offset)
    }

    /// Take an accepted sample into the time base.
    fn accept(&mut self, boot_ms: u32, arrival_s: f64) {
        let sample = arrival_s - f64::from(boot_ms) / 1000.0;
        let offset = match self.relaxed_arrival_offset(arrival_s) {
            None => sample,
            Some(o) => o.min(sample),
        };
        self.arrival_offset_s = Some(offset);
        self.last_arrival_s = arrival_s;
        self.future_run = None;
        self.max_boot_ms = Some(self.max_boot_ms.map_or(boot_ms, |m| m.max(boot_ms)));
    }

    /// Add a sample and return the mission time of `boot_ms` (dated without checks; for tests
    /// and tools that trust the source).
    pub fn map(&mut self, boot_ms: u32, arrival_s: f64) -> f64 {
        self.accept(boot_ms, arrival_s);
        let boot_s = f64::from(boot_ms) / 1000.0;
        boot_s + self.offset_s(0.0).unwrap_or(arrival_s - boot_s)
    }
}

/// Thresholds for the conversion.
#[derive(Debug, Clone, Copy)]
pub struct TrackLimits {
    pub min_course_speed_mps: f64,
    /// An optional absolute cap on the speed a jump implies, m/s.
    pub max_speed_mps: Option<f64>,
    /// The aircraft's largest acceleration (along and across the track together), m/s².
    pub max_accel_mps2: f64,
    /// The one-way delay assumed without TIMESYNC, s.
    pub latency_bound_s: f64,
}

#[derive(Debug, Clone, Copy)]
struct Fix {
    boot_ms: u32,
    /// When it arrived, mission s.
    arrival_s: f64,
    x_m: f64,
    y_m: f64,
    vn_mps: f64,
    ve_mps: f64,
}

/// The time from `prev` to `fix` for the track check, s: by the vehicle's clock, but never more
/// than the arrivals allow (plus the spread of the link's delay), so a corrupt `time_boot_ms`
/// cannot widen the check.
fn elapsed_s(prev: &Fix, fix: &Fix) -> f64 {
    let boot = f64::from(fix.boot_ms.saturating_sub(prev.boot_ms)) / 1000.0;
    let arrivals = (fix.arrival_s - prev.arrival_s).max(0.0) + MAX_DELAY_SPREAD_S;
    boot.min(arrivals)
}

/// Reject a fix `dt` seconds after `prev` that is farther from the track dead-reckoned from
/// `prev` (its position and velocity) than the aircraft could fly off it, or whose velocity
/// changed more than it could.
fn check_jump(
    prev: &Fix,
    fix: &Fix,
    dt: f64,
    lat_lon_deg: (f64, f64),
    limits: TrackLimits,
) -> Result<(), Reject> {
    let (px, py) = (prev.x_m + prev.vn_mps * dt, prev.y_m + prev.ve_mps * dt);
    let off = (fix.x_m - px).hypot(fix.y_m - py);
    let allowed =
        POSITION_SLACK_M + VELOCITY_SLACK_MPS * dt + 0.5 * limits.max_accel_mps2 * dt * dt;
    if off > allowed {
        return Err(reject(
            "GLOBAL_POSITION_INT.lat/lon",
            format!("{:.7}, {:.7}", lat_lon_deg.0, lat_lon_deg.1),
            format!(
                "{off:.1} m off the track predicted from the fix {dt:.3} s earlier; the aircraft can be at most {allowed:.1} m off (max_accel_mps2 {})",
                limits.max_accel_mps2
            ),
        ));
    }
    let dv = (fix.vn_mps - prev.vn_mps).hypot(fix.ve_mps - prev.ve_mps);
    let dv_allowed = VELOCITY_SLACK_MPS + limits.max_accel_mps2 * dt;
    if dv > dv_allowed {
        return Err(reject(
            "GLOBAL_POSITION_INT.vx/vy",
            format!("{:.2}, {:.2} m/s", fix.vn_mps, fix.ve_mps),
            format!("velocity changed by {dv:.1} m/s in {dt:.3} s; the aircraft can change it by at most {dv_allowed:.1} m/s"),
        ));
    }
    if let Some(vmax) = limits.max_speed_mps {
        let d = (fix.x_m - prev.x_m).hypot(fix.y_m - prev.y_m);
        let implied = d / dt;
        if implied > vmax {
            return Err(reject(
                "GLOBAL_POSITION_INT.lat/lon",
                format!("{:.7}, {:.7}", lat_lon_deg.0, lat_lon_deg.1),
                format!(
                    "jump of {d:.1} m in {dt:.3} s implies {implied:.0} m/s > max_speed_mps {vmax}"
                ),
            ));
        }
    }
    Ok(())
}

/// Validate the geodetic part of a GLOBAL_POSITION_INT: `(lat_deg, lon_deg)`.
pub fn check_position(gp: &GLOBAL_POSITION_INT_DATA) -> Result<(f64, f64), Reject> {
    let lat = f64::from(gp.lat) * 1e-7;
    let lon = f64::from(gp.lon) * 1e-7;
    if lat.abs() > 90.0 {
        return Err(reject(
            "GLOBAL_POSITION_INT.lat",
            format!("{lat} deg"),
            "out of range [-90, 90]",
        ));
    }
    if lon.abs() > 180.0 {
        return Err(reject(
            "GLOBAL_POSITION_INT.lon",
            format!("{lon} deg"),
            "out of range [-180, 180]",
        ));
    }
    if gp.lat == 0 && gp.lon == 0 {
        return Err(reject(
            "GLOBAL_POSITION_INT.lat/lon",
            "0, 0",
            "no position fix",
        ));
    }
    Ok((lat, lon))
}

/// Consistent fixes in a row, all jumps from the last accepted one, that make it the outlier.
pub const RECOVER_AFTER: u32 = 3;

/// One vehicle's telemetry state.
#[derive(Debug, Clone, Default)]
pub struct Track {
    sync: TimeSync,
    last_fix: Option<Fix>,
    /// The last fix before a reboot: an aircraft that restarts its autopilot in flight is still
    /// where it was, so the first fix after the reboot is checked against this one by arrival
    /// time. (Otherwise a single frame with an old `time_boot_ms` would reset the jump check and
    /// let a teleport through.)
    before_reboot: Option<Fix>,
    /// Fixes rejected as jumps from `last_fix` that agree with each other: when
    /// [`RECOVER_AFTER`] in a row do, `last_fix` was the bad one (a stale or corrupt fix that
    /// got in) and the track starts again from them.
    rejected_run: Option<(Fix, u32)>,
    psi_rad: Option<f64>,
    roll_rad: Option<f64>,
    yaw_rad: Option<f64>,
    /// `time_boot_ms` of the last ATTITUDE taken.
    attitude_ms: Option<u32>,
    /// Budget of this vehicle's warning lines (kept through a reboot).
    warns: WarnLimiter<&'static str>,
}

impl Track {
    /// Best known heading for the setpoint quaternion: ATTITUDE.yaw, else the course.
    pub fn heading_rad(&self) -> Option<f64> {
        self.yaw_rad.or(self.psi_rad.map(wrap_pi))
    }

    /// Last reported roll, rad.
    pub fn roll_rad(&self) -> Option<f64> {
        self.roll_rad
    }

    /// The vehicle's time base (offset, delay).
    pub fn sync(&self) -> &TimeSync {
        &self.sync
    }

    /// A TIMESYNC reply from the vehicle; false if it was not plausible.
    pub fn on_timesync(&mut self, tc1_ns: i64, ts1_ns: i64, now_s: f64) -> bool {
        self.sync.on_timesync(tc1_ns, ts1_ns, now_s)
    }

    /// Handle a reboot: returns true if `boot_ms` says the vehicle restarted (track reset).
    fn check_reboot(&mut self, boot_ms: u32) -> bool {
        if self.sync.is_reboot(boot_ms) {
            let before_reboot = self.last_fix.or(self.before_reboot);
            let warns = std::mem::take(&mut self.warns);
            *self = Self {
                before_reboot,
                warns,
                ..Self::default()
            };
            true
        } else {
            false
        }
    }

    /// Take an ATTITUDE (roll and yaw). Returns true if a reboot was detected. An ATTITUDE
    /// older than the last one (overtaken on the way) is dropped as benign.
    pub fn on_attitude(
        &mut self,
        att: &ATTITUDE_DATA,
        arrival_s: f64,
        limits: TrackLimits,
    ) -> Result<bool, Reject> {
        for (field, v) in [
            ("ATTITUDE.roll", att.roll),
            ("ATTITUDE.pitch", att.pitch),
            ("ATTITUDE.yaw", att.yaw),
        ] {
            if !v.is_finite() {
                return Err(reject(field, v, "not finite"));
            }
            if v.abs() > 7.0 {
                return Err(reject(field, v, "not an angle in rad"));
            }
        }
        let rebooted = self.check_reboot(att.time_boot_ms);
        self.sync.date(
            "ATTITUDE.time_boot_ms",
            att.time_boot_ms,
            arrival_s,
            limits.latency_bound_s,
            &mut self.warns,
        )?;
        if self.attitude_ms.is_some_and(|m| att.time_boot_ms < m) {
            return Err(Reject {
                benign: true,
                ..reject(
                    "ATTITUDE.time_boot_ms",
                    att.time_boot_ms,
                    "older than the last ATTITUDE (reordered)",
                )
            });
        }
        self.sync.accept(att.time_boot_ms, arrival_s);
        self.attitude_ms = Some(att.time_boot_ms);
        self.roll_rad = Some(f64::from(att.roll));
        self.yaw_rad = Some(wrap_pi(f64::from(att.yaw)));
        Ok(rebooted)
    }

    /// Convert a GLOBAL_POSITION_INT (already range-checked by [`check_position`]) into
    /// telemetry dated by when it was true. Returns the telemetry and whether a reboot was
    /// detected. A fix is refused when it is dated after its arrival (a forward jump of
    /// `time_boot_ms`), is not newer than the last one, or is off the track dead-reckoned from
    /// the last accepted fix by more than the aircraft's acceleration allows; [`RECOVER_AFTER`]
    /// refused fixes in a row that agree with each other replace a bad accepted one.
    pub fn on_global_position(
        &mut self,
        sys_id: SysId,
        gp: &GLOBAL_POSITION_INT_DATA,
        lat_lon_deg: (f64, f64),
        plane: &TangentPlane,
        limits: TrackLimits,
        arrival_s: f64,
    ) -> Result<(Telemetry, bool), Reject> {
        let rebooted = self.check_reboot(gp.time_boot_ms);
        let (x, y) = plane.to_local(lat_lon_deg.0, lat_lon_deg.1);
        let fix = Fix {
            boot_ms: gp.time_boot_ms,
            arrival_s,
            x_m: x,
            y_m: y,
            vn_mps: f64::from(gp.vx) / 100.0,
            ve_mps: f64::from(gp.vy) / 100.0,
        };
        if let Some(prev) = self.last_fix {
            if gp.time_boot_ms == prev.boot_ms {
                // The same fix again (a stream restarted by SET_MESSAGE_INTERVAL, or a frame
                // that reached us by two routes): nothing new, and nothing wrong.
                return Err(Reject {
                    benign: true,
                    ..reject(
                        "GLOBAL_POSITION_INT.time_boot_ms",
                        gp.time_boot_ms,
                        "duplicate of the previous fix",
                    )
                });
            }
            if gp.time_boot_ms < prev.boot_ms {
                return Err(reject(
                    "GLOBAL_POSITION_INT.time_boot_ms",
                    gp.time_boot_ms,
                    format!(
                        "not after the previous fix's {} (duplicate or out of order)",
                        prev.boot_ms
                    ),
                ));
            }
        }
        let time_s = self.sync.date(
            "GLOBAL_POSITION_INT.time_boot_ms",
            gp.time_boot_ms,
            arrival_s,
            limits.latency_bound_s,
            &mut self.warns,
        )?;
        if let Some(prev) = self.last_fix {
            let dt = elapsed_s(&prev, &fix);
            if let Err(jump) = check_jump(&prev, &fix, dt, lat_lon_deg, limits) {
                let run = match self.rejected_run {
                    Some((p, n)) if gp.time_boot_ms > p.boot_ms => {
                        let dt = elapsed_s(&p, &fix);
                        let agrees = check_jump(&p, &fix, dt, lat_lon_deg, limits).is_ok();
                        if agrees {
                            n + 1
                        } else {
                            1
                        }
                    }
                    _ => 1,
                };
                self.rejected_run = Some((fix, run));
                if run < RECOVER_AFTER {
                    return Err(jump);
                }
                if let Verdict::Write { suppressed } = self.warns.check(&"track", arrival_s) {
                    tracing::warn!(
                        sys_id,
                        suppressed,
                        "vehicle {sys_id}: {RECOVER_AFTER} consistent fixes disagree with the last accepted one; that one was wrong, the track restarts from them"
                    );
                }
            }
        } else if let Some(prev) = self.before_reboot {
            // First fix after a reboot: the vehicle's clock restarted, ours did not.
            let dt = (arrival_s - prev.arrival_s).max(1e-3);
            check_jump(&prev, &fix, dt, lat_lon_deg, limits)?;
        }
        let (v, course) = speed_course(fix.vn_mps, fix.ve_mps);
        let psi_raw = if v >= limits.min_course_speed_mps {
            course
        } else if gp.hdg != u16::MAX && gp.hdg <= 36000 {
            (f64::from(gp.hdg) / 100.0).to_radians()
        } else if let Some(yaw) = self.yaw_rad {
            yaw
        } else {
            self.psi_rad.unwrap_or(0.0)
        };
        let psi = match self.psi_rad {
            Some(prev) => unwrap_near(prev, psi_raw),
            None => wrap_pi(psi_raw),
        };
        self.sync.accept(gp.time_boot_ms, arrival_s);
        self.psi_rad = Some(psi);
        self.last_fix = Some(fix);
        self.before_reboot = None;
        self.rejected_run = None;
        Ok((
            Telemetry {
                sys_id,
                time_s,
                state: State::new(v, psi, x, y),
                roll_rad: self.roll_rad,
            },
            rebooted,
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const LIMITS: TrackLimits = TrackLimits {
        min_course_speed_mps: 0.5,
        max_speed_mps: None,
        max_accel_mps2: 20.0,
        latency_bound_s: 0.0,
    };

    fn gp(
        boot_ms: u32,
        lat: f64,
        lon: f64,
        vx: i16,
        vy: i16,
        hdg: u16,
    ) -> GLOBAL_POSITION_INT_DATA {
        GLOBAL_POSITION_INT_DATA {
            time_boot_ms: boot_ms,
            lat: (lat * 1e7).round() as i32,
            lon: (lon * 1e7).round() as i32,
            vx,
            vy,
            hdg,
            ..Default::default()
        }
    }

    fn feed(
        t: &mut Track,
        p: &TangentPlane,
        m: &GLOBAL_POSITION_INT_DATA,
        at: f64,
    ) -> Result<Telemetry, Reject> {
        let ll = check_position(m)?;
        t.on_global_position(7, m, ll, p, LIMITS, at).map(|x| x.0)
    }

    #[test]
    fn known_offset_gives_state() {
        let plane = TangentPlane::new(47.0, 8.0);
        let (lat, lon) = plane.to_geodetic(100.0, -50.0);
        let mut t = Track::default();
        let tel = feed(&mut t, &plane, &gp(1000, lat, lon, 0, 2000, 0), 5.0).expect("ok");
        assert!((tel.state.x_m - 100.0).abs() < 0.02 && (tel.state.y_m + 50.0).abs() < 0.02);
        assert!((tel.state.v_mps - 20.0).abs() < 1e-9);
        assert!((tel.state.psi_rad - std::f64::consts::FRAC_PI_2).abs() < 1e-9);
        assert!((tel.time_s - 5.0).abs() < 1e-9);
        assert_eq!(tel.sys_id, 7);
    }

    #[test]
    fn slow_falls_back_to_hdg_then_yaw() {
        let plane = TangentPlane::new(47.0, 8.0);
        let (lat, lon) = plane.to_geodetic(0.0, 0.0);
        let mut t = Track::default();
        let tel = feed(
            &mut t,
            &plane,
            &gp(1000, lat, lon + 1e-7, 10, 10, 9000),
            1.0,
        )
        .expect("ok");
        assert!((tel.state.psi_rad - std::f64::consts::FRAC_PI_2).abs() < 1e-9);
        let att = ATTITUDE_DATA {
            time_boot_ms: 1050,
            roll: 0.2,
            yaw: -1.0,
            ..Default::default()
        };
        t.on_attitude(&att, 1.05, LIMITS).expect("att");
        let tel = feed(
            &mut t,
            &plane,
            &gp(1100, lat, lon + 1e-7, 0, 0, u16::MAX),
            1.1,
        )
        .expect("ok");
        assert!(
            (tel.state.psi_rad + 1.0).abs() < 1e-6,
            "{}",
            tel.state.psi_rad
        );
        assert_eq!(tel.roll_rad, Some(f64::from(0.2_f32)));
    }

    #[test]
    fn course_is_continuous_through_south() {
        let plane = TangentPlane::new(0.0, 0.0);
        let mut t = Track::default();
        let a = feed(&mut t, &plane, &gp(100, 1e-4, 1e-4, -1000, 10, 0), 0.1).expect("a");
        let b = feed(&mut t, &plane, &gp(200, 1e-4, 1e-4, -1000, -10, 0), 0.2).expect("b");
        assert!(
            (b.state.psi_rad - a.state.psi_rad).abs() < 0.1,
            "{} {}",
            a.state.psi_rad,
            b.state.psi_rad
        );
    }

    #[test]
    fn rejections() {
        let plane = TangentPlane::new(47.0, 8.0);
        let bad_lat = gp(1, 91.0, 8.0, 0, 0, 0);
        assert_eq!(
            check_position(&bad_lat).expect_err("lat").field,
            "GLOBAL_POSITION_INT.lat"
        );
        let bad_lon = gp(1, 47.0, -181.0, 0, 0, 0);
        assert_eq!(
            check_position(&bad_lon).expect_err("lon").field,
            "GLOBAL_POSITION_INT.lon"
        );
        let mut t = Track::default();
        let nan = ATTITUDE_DATA {
            roll: f32::NAN,
            ..Default::default()
        };
        let r = t.on_attitude(&nan, 0.0, LIMITS).expect_err("nan");
        assert_eq!(r.field, "ATTITUDE.roll");
        feed(&mut t, &plane, &gp(1000, 47.0, 8.0, 0, 0, 0), 1.0).expect("first");
        // 1 km in 0.1 s.
        let (lat, lon) = plane.to_geodetic(1000.0, 0.0);
        let r = feed(&mut t, &plane, &gp(1100, lat, lon, 0, 0, 0), 1.1).expect_err("jump");
        assert!(r.reason.contains("off the track predicted"), "{r}");
        let r = feed(&mut t, &plane, &gp(1000, 47.0, 8.0, 0, 0, 0), 1.2).expect_err("dup");
        assert!(r.field.contains("time_boot_ms"));
        // A plausible next fix is still accepted.
        let (lat, lon) = plane.to_geodetic(5.0, 0.0);
        feed(&mut t, &plane, &gp(1200, lat, lon, 0, 0, 0), 1.2).expect("plausible");
    }

    #[test]
    fn a_bad_accepted_fix_is_outvoted_by_consistent_ones() {
        let plane = TangentPlane::new(-35.36, 149.16);
        let mut t = Track::default();
        // A stale fix 3 km away gets in first (e.g. bytes buffered before the link was read).
        let (lat, lon) = plane.to_geodetic(3000.0, 0.0);
        feed(&mut t, &plane, &gp(1000, lat, lon, 0, 0, 0), 1.0).expect("stale first");
        // The real track, 20 m/s North from the origin: rejected twice, then taken.
        for (q, boot) in [1100u32, 1200, 1300].iter().enumerate() {
            let (lat, lon) = plane.to_geodetic(2.0 * q as f64, 0.0);
            let r = feed(&mut t, &plane, &gp(*boot, lat, lon, 2000, 0, 0), 1.1);
            if q + 1 < RECOVER_AFTER as usize {
                assert!(r.is_err(), "fix {q} rejected");
            } else {
                let tel = r.expect("recovered");
                assert!(tel.state.x_m.abs() < 10.0, "{tel:?}");
            }
        }
        // A single forged fix never does: the next real one is accepted again.
        let (lat, lon) = plane.to_geodetic(900.0, 900.0);
        feed(&mut t, &plane, &gp(1400, lat, lon, 0, 0, 0), 1.4).expect_err("forged");
        let (lat, lon) = plane.to_geodetic(6.0, 0.0);
        feed(&mut t, &plane, &gp(1500, lat, lon, 2000, 0, 0), 1.5).expect("real again");
    }

    #[test]
    fn time_sync_tracks_minimum_delay_and_reboots() {
        let mut s = TimeSync::default();
        assert!((s.map(1000, 10.05) - 10.05).abs() < 1e-12);
        // A faster sample lowers the offset; a slower one does not raise it.
        assert!((s.map(2000, 11.01) - 11.01).abs() < 1e-12);
        let t = s.map(3000, 12.5);
        assert!((t - 12.01).abs() < 1e-3, "{t}");
        assert!(s.is_reboot(100));
        assert!(!s.is_reboot(2500));
        let mut t2 = Track::default();
        let plane = TangentPlane::new(47.0, 8.0);
        feed(&mut t2, &plane, &gp(50_000, 47.0, 8.0, 0, 0, 0), 50.0).expect("a");
        // After a reboot the vehicle is still where it was: a fix 3 km away 10 s later is a
        // jump (300 m/s), whatever its new time_boot_ms says; one 500 m away is possible.
        let (lat, lon) = plane.to_geodetic(3000.0, 0.0);
        assert!(feed(&mut t2, &plane, &gp(100, lat, lon, 0, 0, 0), 60.0).is_err());
        let (lat, lon) = plane.to_geodetic(500.0, 0.0);
        let tel = feed(&mut t2, &plane, &gp(200, lat, lon, 0, 0, 0), 60.1).expect("reboot");
        assert!((tel.time_s - 60.1).abs() < 1e-9);
    }

    #[test]
    fn a_fake_reboot_does_not_let_a_teleport_through() {
        let plane = TangentPlane::new(47.0, 8.0);
        let mut t = Track::default();
        let at = |x: f64| plane.to_geodetic(x, 0.0);
        let (lat, lon) = at(0.0);
        feed(&mut t, &plane, &gp(50_000, lat, lon, 200, 0, 0), 50.0).expect("first fix");
        // A frame claiming time_boot_ms = 1 (a "reboot"), then a fix 11 km away at once.
        let (lat2, lon2) = at(11_000.0);
        assert!(feed(&mut t, &plane, &gp(1, lat2, lon2, 200, 0, 0), 50.05).is_err());
        assert!(feed(&mut t, &plane, &gp(2, lat2, lon2, 200, 0, 0), 50.1).is_err());
        // The real stream goes on and is believed.
        let (lat3, lon3) = at(0.4);
        feed(&mut t, &plane, &gp(50_200, lat3, lon3, 200, 0, 0), 50.2).expect("real fix");
    }

    /// The real track: North at `v` m/s from the origin, fixes every 0.1 s arriving 0.15 s
    /// after they were taken; fix `i` at boot `10 s + i * 0.1 s`.
    fn real(plane: &TangentPlane, i: u32, v: f64) -> (GLOBAL_POSITION_INT_DATA, f64) {
        let t = 0.1 * f64::from(i);
        let (lat, lon) = plane.to_geodetic(v * t, 0.0);
        let vx = (v * 100.0).round() as i16;
        (gp(10_000 + 100 * i, lat, lon, vx, 0, 0), 10.15 + t)
    }

    #[test]
    fn a_forged_fix_100_s_ahead_and_3_km_off_moves_nothing_and_locks_out_nobody() {
        let plane = TangentPlane::new(47.0, 8.0);
        let mut t = Track::default();
        for i in 0..20 {
            let (m, at) = real(&plane, i, 20.0);
            feed(&mut t, &plane, &m, at).expect("real");
        }
        // Forged: 100 s ahead of the stream, 3 km away, at the right velocity.
        let (lat, lon) = plane.to_geodetic(3000.0, 0.0);
        let forged = gp(10_000 + 100 * 20 + 100_000, lat, lon, 2000, 0, 0);
        let r = feed(&mut t, &plane, &forged, 12.1).expect_err("forged");
        assert!(r.reason.contains("after it arrived"), "{r}");
        // The same 3 km off at the right time: off the predicted track.
        let at_time = gp(10_000 + 100 * 20, lat, lon, 2000, 0, 0);
        let r = feed(&mut t, &plane, &at_time, 12.15).expect_err("off track");
        assert!(r.reason.contains("off the track"), "{r}");
        // Every real fix after it is accepted, where it really is, and (with a one-way bound
        // of 0.15 s and no TIMESYNC) dated when it was true, 0.15 s before it arrived.
        let bounded = TrackLimits {
            latency_bound_s: 0.15,
            ..LIMITS
        };
        for i in 20..40 {
            let (m, at) = real(&plane, i, 20.0);
            let ll = check_position(&m).expect("valid");
            let (tel, _) = t
                .on_global_position(7, &m, ll, &plane, bounded, at)
                .expect("real after forged");
            assert!((tel.state.x_m - 2.0 * f64::from(i)).abs() < 0.05, "{tel:?}");
            assert!((tel.time_s - (at - 0.15)).abs() < 1e-6, "{}", tel.time_s);
        }
    }

    #[test]
    fn a_sped_up_vehicle_is_followed_at_any_speed() {
        // From 20 to 180 m/s at 8 m/s² (the old fixed max_speed_mps = 100 refused it).
        let plane = TangentPlane::new(47.0, 8.0);
        let mut t = Track::default();
        let (mut x, mut v) = (0.0, 20.0);
        for i in 0..200u32 {
            let (lat, lon) = plane.to_geodetic(x, 0.0);
            let m = gp(1000 + 100 * i, lat, lon, (v * 100.0) as i16, 0, 0);
            feed(&mut t, &plane, &m, 1.0 + 0.1 * f64::from(i)).expect("sped-up fix");
            x += v * 0.1 + 0.5 * 8.0 * 0.01;
            v += 0.8;
        }
        assert!(v > 170.0);
    }

    #[test]
    fn mutated_fixes_never_move_the_state_far_and_never_lock_out_for_long() {
        use rand::{Rng, SeedableRng};
        let plane = TangentPlane::new(47.0, 8.0);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let mut t = Track::default();
        let (mut worst, mut run, mut longest) = (0.0f64, 0u32, 0u32);
        for i in 0..3000u32 {
            let (m, at) = real(&plane, i, 20.0);
            if i > 5 && rng.random::<f64>() < 0.3 {
                // A mutated copy of the real fix arrives first.
                let mut bad = m.clone();
                match rng.random_range(0..5) {
                    0 => bad.time_boot_ms = bad.time_boot_ms.wrapping_add(rng.random()),
                    1 => bad.lat = bad.lat.wrapping_add(rng.random_range(-100_000..100_000)),
                    2 => bad.lon ^= 1 << rng.random_range(0..31),
                    3 => bad.vx = rng.random(),
                    _ => bad.time_boot_ms ^= 1 << rng.random_range(0..32),
                }
                if let Ok(ll) = check_position(&bad) {
                    if let Ok((tel, _)) = t.on_global_position(7, &bad, ll, &plane, LIMITS, at) {
                        let truth = 2.0 * f64::from(i);
                        worst = worst.max((tel.state.x_m - truth).hypot(tel.state.y_m));
                    }
                }
            }
            match feed(&mut t, &plane, &m, at + 0.001) {
                Ok(_) => run = 0,
                Err(_) => {
                    run += 1;
                    longest = longest.max(run);
                }
            }
        }
        assert!(worst < 10.0, "an accepted mutated fix was {worst:.1} m off");
        // Stale after 1 s = 10 fixes: never locked out that long.
        assert!(longest < 10, "{longest} real fixes in a row refused");
    }
}
