//! Telemetry to the model's state: validate GLOBAL_POSITION_INT and ATTITUDE, project the
//! position on the shared tangent plane, derive speed and course from (vx, vy) (falling back to
//! `hdg`, then ATTITUDE.yaw, when slow), keep the course continuous through turns, reject jumps
//! no aircraft could make, and map the vehicle's `time_boot_ms` onto the mission clock.

use mavlink::dialects::common::{ATTITUDE_DATA, GLOBAL_POSITION_INT_DATA};

use crate::frames::{speed_course, unwrap_near, wrap_pi, TangentPlane};
use crate::model::State;
use crate::vehicle::{SysId, Telemetry};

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

/// Maps a vehicle's `time_boot_ms` onto the mission clock: `mission = boot + offset`, the offset
/// being the minimum of `arrival - boot` seen (the sample with the least delay), relaxed slowly
/// upwards for drift, and reset when the vehicle reboots.
#[derive(Debug, Clone, Default)]
pub struct TimeSync {
    offset_s: Option<f64>,
    last_arrival_s: f64,
    max_boot_ms: Option<u32>,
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

    /// Add a sample and return the mission time of `boot_ms`.
    pub fn map(&mut self, boot_ms: u32, arrival_s: f64) -> f64 {
        let boot_s = f64::from(boot_ms) / 1000.0;
        let sample = arrival_s - boot_s;
        let offset = match self.offset_s {
            None => sample,
            Some(o) => {
                let relaxed = o + DRIFT_RELAX * (arrival_s - self.last_arrival_s).max(0.0);
                relaxed.min(sample)
            }
        };
        self.offset_s = Some(offset);
        self.last_arrival_s = arrival_s;
        self.max_boot_ms = Some(self.max_boot_ms.map_or(boot_ms, |m| m.max(boot_ms)));
        boot_s + offset
    }

    /// The current offset estimate, s.
    pub fn offset_s(&self) -> Option<f64> {
        self.offset_s
    }
}

/// Thresholds for the conversion.
#[derive(Debug, Clone, Copy)]
pub struct TrackLimits {
    pub min_course_speed_mps: f64,
    pub max_speed_mps: f64,
}

#[derive(Debug, Clone, Copy)]
struct Fix {
    boot_ms: u32,
    /// When it arrived, mission s.
    arrival_s: f64,
    x_m: f64,
    y_m: f64,
}

/// Reject a fix `dt` seconds after `prev` that implies more than `max_speed_mps`.
fn check_jump(
    prev: &Fix,
    x: f64,
    y: f64,
    dt: f64,
    lat_lon_deg: (f64, f64),
    limits: TrackLimits,
) -> Result<(), Reject> {
    let d = (x - prev.x_m).hypot(y - prev.y_m);
    let implied = d / dt;
    if implied > limits.max_speed_mps {
        return Err(reject(
            "GLOBAL_POSITION_INT.lat/lon",
            format!("{:.7}, {:.7}", lat_lon_deg.0, lat_lon_deg.1),
            format!(
                "jump of {d:.1} m in {dt:.3} s implies {implied:.0} m/s > max_speed_mps {}",
                limits.max_speed_mps
            ),
        ));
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

    /// Handle a reboot: returns true if `boot_ms` says the vehicle restarted (track reset).
    fn check_reboot(&mut self, boot_ms: u32) -> bool {
        if self.sync.is_reboot(boot_ms) {
            let before_reboot = self.last_fix.or(self.before_reboot);
            *self = Self {
                before_reboot,
                ..Self::default()
            };
            true
        } else {
            false
        }
    }

    /// Take an ATTITUDE (roll and yaw). Returns true if a reboot was detected.
    pub fn on_attitude(&mut self, att: &ATTITUDE_DATA, arrival_s: f64) -> Result<bool, Reject> {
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
        self.sync.map(att.time_boot_ms, arrival_s);
        self.roll_rad = Some(f64::from(att.roll));
        self.yaw_rad = Some(wrap_pi(f64::from(att.yaw)));
        Ok(rebooted)
    }

    /// Convert a GLOBAL_POSITION_INT (already range-checked by [`check_position`]) into
    /// telemetry. Returns the telemetry and whether a reboot was detected.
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
            let dt = f64::from(gp.time_boot_ms - prev.boot_ms) / 1000.0;
            if let Err(jump) = check_jump(&prev, x, y, dt, lat_lon_deg, limits) {
                let fix = Fix {
                    boot_ms: gp.time_boot_ms,
                    arrival_s,
                    x_m: x,
                    y_m: y,
                };
                let run = match self.rejected_run {
                    Some((p, n)) if gp.time_boot_ms > p.boot_ms => {
                        let dt = f64::from(gp.time_boot_ms - p.boot_ms) / 1000.0;
                        let agrees = check_jump(&p, x, y, dt, lat_lon_deg, limits).is_ok();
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
                tracing::warn!(
                    sys_id,
                    "vehicle {sys_id}: {RECOVER_AFTER} consistent fixes disagree with the last accepted one; that one was wrong, the track restarts from them"
                );
            }
        } else if let Some(prev) = self.before_reboot {
            // First fix after a reboot: the vehicle's clock restarted, ours did not.
            let dt = (arrival_s - prev.arrival_s).max(1e-3);
            check_jump(&prev, x, y, dt, lat_lon_deg, limits)?;
        }
        let vn = f64::from(gp.vx) / 100.0;
        let ve = f64::from(gp.vy) / 100.0;
        let (v, course) = speed_course(vn, ve);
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
        let time_s = self.sync.map(gp.time_boot_ms, arrival_s);
        self.psi_rad = Some(psi);
        self.last_fix = Some(Fix {
            boot_ms: gp.time_boot_ms,
            arrival_s,
            x_m: x,
            y_m: y,
        });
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
        max_speed_mps: 100.0,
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
        t.on_attitude(&att, 1.05).expect("att");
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
        let r = t.on_attitude(&nan, 0.0).expect_err("nan");
        assert_eq!(r.field, "ATTITUDE.roll");
        feed(&mut t, &plane, &gp(1000, 47.0, 8.0, 0, 0, 0), 1.0).expect("first");
        // 1 km in 0.1 s.
        let (lat, lon) = plane.to_geodetic(1000.0, 0.0);
        let r = feed(&mut t, &plane, &gp(1100, lat, lon, 0, 0, 0), 1.1).expect_err("jump");
        assert!(r.reason.contains("max_speed_mps"), "{r}");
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
}
