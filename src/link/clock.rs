//! The mission clock: seconds since the companion started, running `time_scale` times faster
//! than the wall clock so that a simulator flying N x real time can be driven at N x. The link
//! stamps telemetry with it and paces heartbeats and setpoints on it; the controller uses it too.

use std::time::{Duration, Instant};

use super::error::LinkError;

/// A cheap, copyable mission clock: `mission_s = time_scale * wall seconds since start`.
#[derive(Debug, Clone, Copy)]
pub struct MissionClock {
    start: Instant,
    time_scale: f64,
}

impl MissionClock {
    /// A clock starting now. `time_scale` must be finite and in (0, 10000].
    pub fn new(time_scale: f64) -> Result<Self, LinkError> {
        Self::starting_at(Instant::now(), time_scale)
    }

    /// A clock whose mission time 0 is `start` (to share an epoch with a simulator).
    pub fn starting_at(start: Instant, time_scale: f64) -> Result<Self, LinkError> {
        if !(time_scale.is_finite() && time_scale > 0.0 && time_scale <= 10_000.0) {
            return Err(LinkError::config(
                "time_scale",
                time_scale,
                "must be finite and in (0, 10000]",
            ));
        }
        Ok(Self { start, time_scale })
    }

    /// Real time (scale 1), starting now.
    pub fn real_time() -> Self {
        Self {
            start: Instant::now(),
            time_scale: 1.0,
        }
    }

    /// The speed-up over the wall clock.
    pub fn time_scale(&self) -> f64 {
        self.time_scale
    }

    /// The wall-clock instant of mission time 0.
    pub fn start(&self) -> Instant {
        self.start
    }

    /// Mission seconds now.
    pub fn now_s(&self) -> f64 {
        self.at(Instant::now())
    }

    /// Mission seconds at a wall-clock instant.
    pub fn at(&self, t: Instant) -> f64 {
        t.saturating_duration_since(self.start).as_secs_f64() * self.time_scale
    }

    /// The wall-clock duration of `mission_s` mission seconds (negative or NaN gives zero).
    pub fn wall_duration(&self, mission_s: f64) -> Duration {
        let w = mission_s / self.time_scale;
        if w.is_finite() && w > 0.0 {
            Duration::from_secs_f64(w.min(1e9))
        } else {
            Duration::ZERO
        }
    }

    /// Sleep for `mission_s` mission seconds.
    pub async fn sleep(&self, mission_s: f64) {
        tokio::time::sleep(self.wall_duration(mission_s)).await;
    }

    /// Sleep until mission time `mission_s` (returns at once if it has passed).
    pub async fn sleep_until(&self, mission_s: f64) {
        let wall = self.start + self.wall_duration(mission_s);
        tokio::time::sleep_until(tokio::time::Instant::from_std(wall)).await;
    }

    /// Milliseconds since start on the mission clock, wrapped into u32 (MAVLink time_boot_ms).
    pub fn boot_ms(&self) -> u32 {
        ((self.now_s() * 1000.0) as u64 & 0xFFFF_FFFF) as u32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scale_validated_and_applied() {
        assert!(MissionClock::new(0.0).is_err());
        assert!(MissionClock::new(f64::NAN).is_err());
        let start = Instant::now();
        let c = MissionClock::starting_at(start, 10.0).expect("scale");
        assert!((c.at(start + Duration::from_millis(500)) - 5.0).abs() < 1e-9);
        assert_eq!(c.wall_duration(1.0), Duration::from_millis(100));
        assert_eq!(c.wall_duration(-1.0), Duration::ZERO);
    }
}
