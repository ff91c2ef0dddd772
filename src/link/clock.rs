//! The mission clock: seconds since the companion started, running `time_scale` times faster
//! than tokio's time so that a simulator flying N x real time can be driven at N x. The link
//! stamps telemetry with it and paces heartbeats and setpoints on it; the controller uses it too.
//! It is a [`wingman_common::Clock`]: on an ordinary runtime it follows the wall clock, on a
//! lock-step runtime ([`wingman_common::clock::lockstep_runtime`]) simulated time.

use std::time::Duration;

use tokio::time::Instant;
use wingman_common::{Clock, ScaledClock};

use super::error::LinkError;

/// A cheap, copyable mission clock: `mission_s = time_scale * seconds since start`.
#[derive(Debug, Clone, Copy)]
pub struct MissionClock(ScaledClock);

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
        Ok(Self(ScaledClock::new(start, time_scale)))
    }

    /// Real time (scale 1), starting now.
    pub fn real_time() -> Self {
        Self(ScaledClock::starting_now(1.0))
    }

    /// The speed-up over tokio's time.
    pub fn time_scale(&self) -> f64 {
        self.0.scale()
    }

    /// The instant of mission time 0.
    pub fn start(&self) -> Instant {
        self.0.start()
    }

    /// Mission seconds now.
    pub fn now_s(&self) -> f64 {
        self.0.now_s()
    }

    /// Mission seconds at an instant.
    pub fn at(&self, t: Instant) -> f64 {
        self.0.at(t)
    }

    /// The duration in tokio time of `mission_s` mission seconds (negative or NaN gives zero).
    pub fn wall_duration(&self, mission_s: f64) -> Duration {
        self.0.duration_of(mission_s)
    }

    /// Sleep for `mission_s` mission seconds.
    pub async fn sleep(&self, mission_s: f64) {
        tokio::time::sleep(self.wall_duration(mission_s)).await;
    }

    /// Sleep until mission time `mission_s` (returns at once if it has passed).
    pub async fn sleep_until(&self, mission_s: f64) {
        self.0.sleep_until(mission_s).await;
    }

    /// Milliseconds since start on the mission clock, wrapped into u32 (MAVLink time_boot_ms).
    pub fn boot_ms(&self) -> u32 {
        ((self.now_s() * 1000.0) as u64 & 0xFFFF_FFFF) as u32
    }
}

impl Clock for MissionClock {
    fn now_s(&self) -> f64 {
        self.0.now_s()
    }

    fn sleep_until(&self, t_s: f64) -> tokio::time::Sleep {
        self.0.sleep_until(t_s)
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
