//! The clock both sides run on: [`Clock`] (read the time, sleep until a time) and
//! [`ScaledClock`], seconds since a start instant, running `scale` times faster than tokio's
//! time source.
//!
//! Wall or simulated is decided by the runtime, not by the clock: on an ordinary tokio runtime
//! tokio's time is the wall clock; on a current-thread runtime started paused
//! (`start_paused(true)`, see [`lockstep_runtime`]) it is simulated and only moves when every task
//! is idle, jumping to the next timer, and never while a `spawn_blocking` task (a solve) runs.
//! So the companion and an in-process fleet on such a runtime run in lock-step on one simulated
//! clock, as fast as they can compute, with the same code that runs on the wall clock.

use std::time::Duration;

use tokio::time::Instant;

/// Mission or simulation time in seconds, and sleeping until a given time.
pub trait Clock: Copy + Send + Sync + 'static {
    /// Seconds on this clock now.
    fn now_s(&self) -> f64;
    /// Resolves once the clock reads `t_s` or later (at once if it already does).
    fn sleep_until(&self, t_s: f64) -> tokio::time::Sleep;
    /// Resolves `dt_s` seconds of this clock from now.
    fn sleep(&self, dt_s: f64) -> tokio::time::Sleep {
        self.sleep_until(self.now_s() + dt_s.max(0.0))
    }
}

/// `scale` x (tokio time since `start`), in seconds.
#[derive(Debug, Clone, Copy)]
pub struct ScaledClock {
    start: Instant,
    scale: f64,
}

impl ScaledClock {
    /// A clock reading 0 at `start`. `scale` must be finite and > 0 (the caller validates it).
    pub fn new(start: Instant, scale: f64) -> Self {
        Self { start, scale }
    }

    /// A clock reading 0 now.
    pub fn starting_now(scale: f64) -> Self {
        Self::new(Instant::now(), scale)
    }

    pub fn start(&self) -> Instant {
        self.start
    }

    pub fn scale(&self) -> f64 {
        self.scale
    }

    /// The clock's reading at a tokio instant.
    pub fn at(&self, t: Instant) -> f64 {
        t.saturating_duration_since(self.start).as_secs_f64() * self.scale
    }

    /// The tokio-time duration of `dt_s` seconds of this clock (negative or NaN gives zero).
    pub fn duration_of(&self, dt_s: f64) -> Duration {
        let d = dt_s / self.scale;
        if d.is_finite() && d > 0.0 {
            Duration::from_secs_f64(d.min(1e9))
        } else {
            Duration::ZERO
        }
    }

    /// The tokio instant at which the clock reads `t_s`.
    pub fn instant_at(&self, t_s: f64) -> Instant {
        self.start + self.duration_of(t_s)
    }
}

impl Clock for ScaledClock {
    fn now_s(&self) -> f64 {
        self.at(Instant::now())
    }

    fn sleep_until(&self, t_s: f64) -> tokio::time::Sleep {
        tokio::time::sleep_until(self.instant_at(t_s))
    }
}

/// A current-thread runtime whose time is simulated (paused, auto-advancing when idle): every
/// [`Clock`] on it reads simulated time, and everything spawned on it runs in lock-step.
pub fn lockstep_runtime() -> std::io::Result<tokio::runtime::Runtime> {
    tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .start_paused(true)
        .build()
}

/// The pacer's step for lock-step runs, s of tokio time: loopback I/O is read within 1 ms of
/// simulated time.
pub const PACE_STEP_S: f64 = 0.001;

/// Keep simulated time from jumping further than `step_s` at once (while `clock` runs): a
/// datagram sent over loopback is read at most that much simulated time after it was sent, so
/// I/O latency stays bounded and the same for every run. Spawn it on the lock-step runtime.
pub async fn pace<C: Clock>(clock: C, step_s: f64) {
    let mut t = clock.now_s();
    loop {
        t += step_s;
        clock.sleep_until(t).await;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scaled_and_simulated() {
        let rt = lockstep_runtime().expect("runtime");
        rt.block_on(async {
            let c = ScaledClock::starting_now(10.0);
            assert_eq!(c.now_s(), 0.0);
            c.sleep_until(5.0).await;
            // Simulated time jumps exactly to the timer.
            assert!((c.now_s() - 5.0).abs() < 1e-6, "{}", c.now_s());
            assert_eq!(c.duration_of(1.0), Duration::from_millis(100));
            assert_eq!(c.duration_of(-1.0), Duration::ZERO);
            let before = c.now_s();
            // A blocking task stops simulated time while it runs.
            tokio::task::spawn_blocking(|| std::thread::sleep(Duration::from_millis(20)))
                .await
                .expect("joins");
            assert_eq!(c.now_s(), before);
        });
    }
}
