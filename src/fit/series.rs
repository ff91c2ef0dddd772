//! From tlog records to one vehicle's time series on its own clock (`time_boot_ms`, s):
//! measured roll, speed and course, and the commands it was sent, as holds of constant value.
//!
//! ATTITUDE and GLOBAL_POSITION_INT carry the vehicle's `time_boot_ms`; VFR_HUD and the
//! companion's SET_ATTITUDE_TARGET do not (the latter's `time_boot_ms` is the sender's clock), so
//! they are placed on the vehicle clock through the log's own stamps: a line fitted to the
//! stamped messages (whatever the ratio of the vehicle's clock to the wall clock, e.g. a
//! simulator's speed-up), offset to the least-delayed of them nearby (see [`Clock`]).

use mavlink::dialects::common::MavMessage;

use super::read::Record;
use super::FitError;
use crate::frames::euler_from_quaternion;

/// SET_ATTITUDE_TARGET type_mask bits.
const IGNORE_ROLL_RATE: u8 = 1;
const IGNORE_THROTTLE: u8 = 64;
const IGNORE_ATTITUDE: u8 = 128;

/// A command held constant from `t0` to `t1` (vehicle s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hold {
    pub t0: f64,
    pub t1: f64,
    pub value: f64,
}

/// One vehicle's series, times in vehicle seconds, sorted.
#[derive(Debug, Clone, Default)]
pub struct Series {
    pub sys_id: u8,
    /// ATTITUDE.roll, rad.
    pub roll: Vec<(f64, f64)>,
    /// Speed, m/s: the ground speed from GLOBAL_POSITION_INT if the vehicle reports it (what
    /// the companion's model flies), else VFR_HUD.airspeed.
    pub speed: Vec<(f64, f64)>,
    /// Where `speed` came from.
    pub speed_source: &'static str,
    /// GLOBAL_POSITION_INT ground velocity (t, north, east), m/s.
    pub velocity: Vec<(f64, f64, f64)>,
    /// Roll commands, rad.
    pub roll_holds: Vec<Hold>,
    /// Throttle 0..1 (SET_ATTITUDE_TARGET thrust, else VFR_HUD.throttle).
    pub throttle_holds: Vec<Hold>,
    /// Where `throttle_holds` came from.
    pub throttle_source: &'static str,
    /// Number of SET_ATTITUDE_TARGET frames addressed to the vehicle.
    pub commands: usize,
}

/// Vehicle clock from log time: `vehicle = k log + c`, with `k` the vehicle clock's rate (least
/// squares over the whole log: a simulator's speed-up, or about 1) and `c` the least-delay
/// offset near the query: the largest `vehicle - k log` among the stamped messages logged within
/// [`CLOCK_WINDOW_S`] of it. A message logged late (the receiver was busy) would otherwise make
/// every command look late.
struct Clock {
    /// (log s, vehicle s), sorted by log time, vehicle time non-decreasing.
    points: Vec<(f64, f64)>,
    rate: f64,
}

/// Half-width of the window of stamped messages that sets the clock offset, log s.
const CLOCK_WINDOW_S: f64 = 0.5;

impl Clock {
    fn new(points: Vec<(f64, f64)>) -> Self {
        // Least squares, then again over the less-delayed half (residual above the median), so
        // that the delays do not tilt the line.
        let fit = |pts: &[(f64, f64)]| {
            let n = pts.len() as f64;
            let mh = pts.iter().map(|p| p.0).sum::<f64>() / n;
            let mb = pts.iter().map(|p| p.1).sum::<f64>() / n;
            let shh = pts.iter().map(|p| (p.0 - mh).powi(2)).sum::<f64>();
            let shb = pts.iter().map(|p| (p.0 - mh) * (p.1 - mb)).sum::<f64>();
            if shh > 0.0 && shb > 0.0 {
                Some((shb / shh, mb - shb / shh * mh))
            } else {
                None
            }
        };
        let rate = match fit(&points) {
            Some((k, c)) => {
                let mut res: Vec<f64> = points.iter().map(|p| p.1 - k * p.0 - c).collect();
                res.sort_by(f64::total_cmp);
                let median = res[res.len() / 2];
                let early: Vec<(f64, f64)> = points
                    .iter()
                    .copied()
                    .filter(|p| p.1 - k * p.0 - c >= median)
                    .collect();
                fit(&early).map_or(k, |(k2, _)| k2)
            }
            None => 1.0,
        };
        Self { points, rate }
    }

    fn at(&self, log_s: f64) -> Option<f64> {
        let p = &self.points;
        if p.first().is_none_or(|q| log_s < q.0) {
            return None;
        }
        let a = p.partition_point(|q| q.0 < log_s - CLOCK_WINDOW_S);
        let b = p.partition_point(|q| q.0 <= log_s + CLOCK_WINDOW_S);
        let near = if a < b {
            &p[a..b]
        } else {
            &p[b.saturating_sub(1)..b]
        };
        let c = near
            .iter()
            .map(|q| q.1 - self.rate * q.0)
            .fold(f64::NEG_INFINITY, f64::max);
        Some(self.rate * log_s + c)
    }
}

fn log_s(r: &Record) -> f64 {
    r.unix_us as f64 * 1e-6
}

/// The system ids that sent ATTITUDE.
pub fn vehicles(records: &[Record]) -> Vec<u8> {
    let mut ids: Vec<u8> = records
        .iter()
        .filter(|r| matches!(r.frame.msg, MavMessage::ATTITUDE(_)))
        .map(|r| r.frame.sys_id)
        .collect();
    ids.sort_unstable();
    ids.dedup();
    ids
}

/// Samples of a command (t, value) into holds: a new hold at each change of value or after a
/// gap; a hold ends at its last sample plus the usual command interval.
fn holds(samples: &[(f64, f64)], tolerance: f64) -> Vec<Hold> {
    if samples.is_empty() {
        return Vec::new();
    }
    let mut gaps: Vec<f64> = samples
        .windows(2)
        .map(|w| w[1].0 - w[0].0)
        .filter(|d| *d > 0.0)
        .collect();
    gaps.sort_by(f64::total_cmp);
    let period = gaps.get(gaps.len() / 2).copied().unwrap_or(0.1);
    let max_gap = (5.0 * period).max(0.5);
    let mut out: Vec<Hold> = Vec::new();
    let mut last_t = f64::NEG_INFINITY;
    for &(t, v) in samples {
        match out.last_mut() {
            Some(h) if (v - h.value).abs() <= tolerance && t - last_t <= max_gap => {
                h.t1 = t + period;
            }
            Some(h) => {
                h.t1 = if t - last_t <= max_gap {
                    t
                } else {
                    h.t1.min(t)
                };
                out.push(Hold {
                    t0: t,
                    t1: t + period,
                    value: v,
                });
            }
            None => out.push(Hold {
                t0: t,
                t1: t + period,
                value: v,
            }),
        }
        last_t = t;
    }
    out
}

/// Extract vehicle `sys_id`'s series.
pub fn extract(records: &[Record], sys_id: u8) -> Result<Series, FitError> {
    let of_vehicle = |r: &&Record| r.frame.sys_id == sys_id;
    // The clock, from the stamped messages.
    let mut stamped: Vec<(f64, f64)> = records
        .iter()
        .filter(of_vehicle)
        .filter_map(|r| match &r.frame.msg {
            MavMessage::ATTITUDE(a) => Some((log_s(r), f64::from(a.time_boot_ms) / 1000.0)),
            MavMessage::GLOBAL_POSITION_INT(g) => {
                Some((log_s(r), f64::from(g.time_boot_ms) / 1000.0))
            }
            _ => None,
        })
        .collect();
    stamped.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    let mut points: Vec<(f64, f64)> = Vec::with_capacity(stamped.len());
    for p in stamped {
        // Keep the vehicle clock non-decreasing (a reboot's samples are dropped).
        if points.last().is_none_or(|q| p.1 >= q.1) {
            points.push(p);
        }
    }
    if points.is_empty() {
        return Err(FitError::NoData(format!(
            "no ATTITUDE or GLOBAL_POSITION_INT from system id {sys_id}"
        )));
    }
    let clock = Clock::new(points);

    let mut s = Series {
        sys_id,
        ..Series::default()
    };
    let mut airspeed = Vec::new();
    let mut hud_throttle = Vec::new();
    let mut roll_cmd = Vec::new();
    let mut thr_cmd = Vec::new();
    for r in records {
        let mine = r.frame.sys_id == sys_id;
        match &r.frame.msg {
            MavMessage::ATTITUDE(a) if mine && a.roll.is_finite() => {
                s.roll
                    .push((f64::from(a.time_boot_ms) / 1000.0, f64::from(a.roll)));
            }
            MavMessage::GLOBAL_POSITION_INT(g) if mine => s.velocity.push((
                f64::from(g.time_boot_ms) / 1000.0,
                f64::from(g.vx) / 100.0,
                f64::from(g.vy) / 100.0,
            )),
            MavMessage::VFR_HUD(h) if mine => {
                if let Some(t) = clock.at(log_s(r)) {
                    if h.airspeed.is_finite() {
                        airspeed.push((t, f64::from(h.airspeed)));
                    }
                    hud_throttle.push((t, f64::from(h.throttle) / 100.0));
                }
            }
            MavMessage::SET_ATTITUDE_TARGET(c)
                if c.target_system == sys_id || c.target_system == 0 =>
            {
                s.commands += 1;
                let Some(t) = clock.at(log_s(r)) else {
                    continue;
                };
                let mask = c.type_mask.bits();
                // Attitude is used unless ignored (ATTITUDE_IGNORE); with ATTITUDE_IGNORE set,
                // ArduPlane still takes roll from the quaternion unless roll rate is ignored too.
                let roll_used = mask & IGNORE_ATTITUDE == 0 || mask & IGNORE_ROLL_RATE == 0;
                if roll_used {
                    if let Some((roll, _, _)) = euler_from_quaternion(c.q.map(f64::from)) {
                        roll_cmd.push((t, roll));
                    }
                }
                if mask & IGNORE_THROTTLE == 0 && c.thrust.is_finite() {
                    thr_cmd.push((t, f64::from(c.thrust)));
                }
            }
            _ => {}
        }
    }
    let by_time = |a: &(f64, f64), b: &(f64, f64)| a.0.total_cmp(&b.0);
    s.roll.sort_by(by_time);
    s.velocity.sort_by(|a, b| a.0.total_cmp(&b.0));
    // The companion's model flies the speed its telemetry gives: GLOBAL_POSITION_INT's ground
    // velocity (ArduPlane SITL reports 1.067 times the HUD airspeed over ground in still air).
    if s.velocity.iter().any(|&(_, n, e)| n.hypot(e) > 0.5) {
        s.speed = s
            .velocity
            .iter()
            .map(|&(t, n, e)| (t, n.hypot(e)))
            .collect();
        s.speed_source = "ground speed from GLOBAL_POSITION_INT vx, vy";
    } else {
        s.speed = airspeed;
        s.speed_source = "VFR_HUD.airspeed";
    }
    s.speed.sort_by(by_time);
    roll_cmd.sort_by(by_time);
    thr_cmd.sort_by(by_time);
    hud_throttle.sort_by(by_time);
    s.roll_holds = holds(&roll_cmd, 1e-4);
    if thr_cmd.is_empty() {
        s.throttle_holds = holds(&hud_throttle, 0.005);
        s.throttle_source = "VFR_HUD.throttle";
    } else {
        s.throttle_holds = holds(&thr_cmd, 1e-3);
        s.throttle_source = "SET_ATTITUDE_TARGET.thrust";
    }
    Ok(s)
}

/// Linear interpolation of a sorted series at `t` (clamped at the ends).
pub fn interp(xs: &[(f64, f64)], t: f64) -> Option<f64> {
    let i = xs.partition_point(|p| p.0 < t);
    match (i.checked_sub(1).and_then(|j| xs.get(j)), xs.get(i)) {
        (Some(&(t0, v0)), Some(&(t1, v1))) if t1 > t0 => {
            Some(v0 + (v1 - v0) * (t - t0) / (t1 - t0))
        }
        (_, Some(&(_, v))) | (Some(&(_, v)), None) => Some(v),
        (None, None) => None,
    }
}

/// The samples of a sorted series in `(t0, t1]`.
pub fn window(xs: &[(f64, f64)], t0: f64, t1: f64) -> &[(f64, f64)] {
    let a = xs.partition_point(|p| p.0 <= t0);
    let b = xs.partition_point(|p| p.0 <= t1);
    &xs[a..b.max(a)]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn holds_split_on_change_and_gap() {
        let mut s: Vec<(f64, f64)> = (0..10).map(|i| (i as f64 * 0.1, 0.0)).collect();
        s.extend((10..20).map(|i| (i as f64 * 0.1, 0.5)));
        s.extend((40..45).map(|i| (i as f64 * 0.1, 0.5)));
        let h = holds(&s, 1e-4);
        assert_eq!(h.len(), 3, "{h:?}");
        assert!((h[0].t1 - 1.0).abs() < 1e-9 && (h[1].t0 - 1.0).abs() < 1e-9);
        assert!((h[1].t1 - 2.0).abs() < 1e-9, "{h:?}");
        assert!((h[2].t0 - 4.0).abs() < 1e-9 && (h[2].t1 - 4.5).abs() < 1e-9);
    }

    #[test]
    fn interpolation_and_windows() {
        let xs = [(0.0, 0.0), (1.0, 2.0), (2.0, 4.0)];
        assert_eq!(interp(&xs, 0.5), Some(1.0));
        assert_eq!(interp(&xs, -1.0), Some(0.0));
        assert_eq!(interp(&xs, 3.0), Some(4.0));
        assert_eq!(interp(&[], 3.0), None);
        assert_eq!(window(&xs, 0.0, 2.0).len(), 2);
        assert_eq!(window(&xs, 5.0, 2.0).len(), 0);
        // A simulator at 5x whose every 7th message was logged 50 ms late.
        let points = (0..100)
            .map(|i| {
                let h = 10.0 + 0.1 * i as f64;
                (if i % 7 == 3 { h + 0.05 } else { h }, 5.0 * (h - 10.0))
            })
            .collect();
        let c = Clock::new(points);
        assert_eq!(c.at(9.0), None);
        for h in [10.0, 12.34, 19.9, 21.0] {
            let t = c.at(h).expect("in range");
            assert!((t - 5.0 * (h - 10.0)).abs() < 0.01, "{h}: {t}");
        }
    }
}
