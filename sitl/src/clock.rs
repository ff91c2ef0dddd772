//! The fleet clock: one simulated time for every vehicle, `sim = speedup × wall elapsed`.
//!
//! Clients should keep in step through telemetry's `time_boot_ms`, which is this simulated time in
//! milliseconds (it starts at 0 when the fleet is spawned). It runs on tokio's time, so on a
//! lock-step runtime (`wingman_common::clock::lockstep_runtime`) the fleet and the companion share
//! one simulated clock; it is a `wingman_common::Clock` like the companion's.

use std::time::Duration;

use tokio::time::Instant;

/// Shared simulated clock.
#[derive(Debug, Clone, Copy)]
pub struct SimClock {
    start: Instant,
    speedup: f64,
}

impl SimClock {
    pub fn start(speedup: f64) -> Self {
        Self {
            start: Instant::now(),
            speedup,
        }
    }

    /// Simulated seconds since the start.
    pub fn now_s(&self) -> f64 {
        self.start.elapsed().as_secs_f64() * self.speedup
    }

    /// The wall instant at which simulated time reaches `sim_s`.
    pub fn instant_at(&self, sim_s: f64) -> Instant {
        let wall = (sim_s / self.speedup).clamp(0.0, 1.0e9);
        self.start + Duration::from_secs_f64(wall)
    }
}

impl wingman_common::Clock for SimClock {
    fn now_s(&self) -> f64 {
        SimClock::now_s(self)
    }

    fn sleep_until(&self, t_s: f64) -> tokio::time::Sleep {
        tokio::time::sleep_until(self.instant_at(t_s))
    }
}
