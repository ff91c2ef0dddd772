//! Fault injection per vehicle: drop a fraction of outgoing / incoming packets, add latency, or
//! lose the vehicle (it stops answering and ignores everything it receives).
//!
//! [`Faults`] is the run-time part (set in `[vehicle.faults]` and replaced by `Fleet::set_faults`);
//! the config may also schedule a loss window `lost_at_s .. resume_at_s` in simulated time, which
//! applies in addition to `Faults::lost`. Latency is simulated seconds and applies both ways.

use crate::config::FaultsConfig;
use crate::error::SitlError;

/// Run-time faults of one vehicle. `Faults::default()` = none.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Faults {
    /// Fraction of outgoing frames (per peer) silently dropped, 0..=1.
    pub drop_out_fraction: f64,
    /// Fraction of incoming messages silently dropped, 0..=1.
    pub drop_in_fraction: f64,
    /// Added one-way latency in simulated seconds, applied to each direction.
    pub latency_s: f64,
    /// Lost: sends nothing and ignores everything received.
    pub lost: bool,
}

impl Faults {
    /// Checks the ranges; the error names the field and value.
    pub fn validate(&self, sys_id: u8) -> Result<(), SitlError> {
        let bad = |field, value, reason| SitlError::InvalidFaults {
            sys_id,
            field,
            value,
            reason,
        };
        let frac = |x: f64| x.is_finite() && (0.0..=1.0).contains(&x);
        if !frac(self.drop_out_fraction) {
            return Err(bad(
                "drop_out_fraction",
                self.drop_out_fraction,
                "must be in [0, 1]",
            ));
        }
        if !frac(self.drop_in_fraction) {
            return Err(bad(
                "drop_in_fraction",
                self.drop_in_fraction,
                "must be in [0, 1]",
            ));
        }
        if !(self.latency_s.is_finite() && (0.0..=60.0).contains(&self.latency_s)) {
            return Err(bad("latency_s", self.latency_s, "must be in [0, 60]"));
        }
        Ok(())
    }
}

impl From<&FaultsConfig> for Faults {
    fn from(c: &FaultsConfig) -> Self {
        Faults {
            drop_out_fraction: c.drop_out_fraction,
            drop_in_fraction: c.drop_in_fraction,
            latency_s: c.latency_s,
            lost: c.lost,
        }
    }
}

/// The configured loss window.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LossWindow {
    pub lost_at_s: Option<f64>,
    pub resume_at_s: Option<f64>,
}

impl LossWindow {
    pub fn from_config(c: &FaultsConfig) -> Self {
        Self {
            lost_at_s: c.lost_at_s,
            resume_at_s: c.resume_at_s,
        }
    }

    /// Whether the window covers simulated time `t`.
    pub fn covers(&self, t: f64) -> bool {
        match self.lost_at_s {
            Some(a) if t >= a => self.resume_at_s.is_none_or(|r| t < r),
            _ => false,
        }
    }

    /// The next window edge strictly after `t`, to wake up for.
    pub fn next_edge_after(&self, t: f64) -> Option<f64> {
        [self.lost_at_s, self.resume_at_s]
            .into_iter()
            .flatten()
            .filter(|&e| e > t)
            .reduce(f64::min)
    }
}
