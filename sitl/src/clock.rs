//! The fleet clock: one simulated time for every vehicle, `sim = speedup × wall elapsed`.
//!
//! Clients should keep in step through telemetry's `time_boot_ms`, which is this simulated time in
//! milliseconds (it starts at 0 when the fleet is spawned).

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
