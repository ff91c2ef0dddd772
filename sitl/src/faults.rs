//! Fault injection per vehicle: drop a fraction of outgoing / incoming packets, add latency, or
//! lose the vehicle (it stops answering and ignores everything it receives).
//!
//! [`Faults`] is the run-time part (set in `[vehicle.faults]` and replaced by `Fleet::set_faults`);
//! the config may also schedule a loss window `lost_at_s .. resume_at_s` in simulated time, which
//! applies in addition to `Faults::lost`. Latency is simulated seconds and applies both ways.
//! [`Scheduled`] are one-off events from the config: an autopilot reboot, and a mode change by
//! another ground station.

use crate::config::FaultsConfig;
use crate::error::SitlError;
use crate::observe::Mode;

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

/// A mode another ground station sets (`[vehicle.faults.mode_change]`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModeChange {
    /// When, simulated s.
    pub at_s: f64,
    /// `CRUISE`, `GUIDED`, `LOITER`, `RTL` or `FBWA` (the generic personality flies the last
    /// three as CRUISE).
    pub mode: FaultMode,
}

/// The modes a scheduled mode change can set.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize)]
#[serde(rename_all = "UPPERCASE")]
pub enum FaultMode {
    Cruise,
    Guided,
    Loiter,
    Rtl,
    Fbwa,
}

impl From<FaultMode> for Mode {
    fn from(m: FaultMode) -> Self {
        match m {
            FaultMode::Cruise => Mode::Cruise,
            FaultMode::Guided => Mode::Guided,
            FaultMode::Loiter => Mode::Loiter,
            FaultMode::Rtl => Mode::Rtl,
            FaultMode::Fbwa => Mode::Fbwa,
        }
    }
}

/// One-off events of one vehicle, from its config: an autopilot reboot at `reboot_at_s`
/// (`time_boot_ms` restarts from 0, the vehicle comes up in its start mode with the default
/// stream rates and forgets its setpoints, silent for `reboot_silent_s` first; the aircraft flies
/// on) and a mode change by another ground station.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Scheduled {
    pub reboot_at_s: Option<f64>,
    pub reboot_silent_s: f64,
    pub mode_change: Option<ModeChange>,
    /// The reboot has happened.
    rebooted: bool,
}

/// What a [`Scheduled`] asks for at a wake-up.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Event {
    Reboot,
    SetMode(Mode),
}

impl Scheduled {
    pub fn from_config(c: &FaultsConfig) -> Self {
        Self {
            reboot_at_s: c.reboot_at_s,
            reboot_silent_s: c.reboot_silent_s,
            mode_change: c.mode_change,
            rebooted: false,
        }
    }

    /// Silent while booting.
    pub fn silent(&self, t: f64) -> bool {
        self.reboot_at_s
            .is_some_and(|r| t >= r && t < r + self.reboot_silent_s)
    }

    /// The events due at `t` (each once: taken out of the schedule).
    pub fn take_due(&mut self, t: f64, out: &mut Vec<Event>) {
        if !self.rebooted && self.reboot_at_s.is_some_and(|r| t >= r) {
            out.push(Event::Reboot);
            self.rebooted = true;
        }
        if let Some(m) = self.mode_change.filter(|m| t >= m.at_s) {
            out.push(Event::SetMode(m.mode.into()));
            self.mode_change = None;
        }
    }

    /// The next event or edge strictly after `t`, to wake up for.
    pub fn next_edge_after(&self, t: f64) -> Option<f64> {
        [
            self.reboot_at_s,
            self.reboot_at_s.map(|r| r + self.reboot_silent_s),
            self.mode_change.map(|m| m.at_s),
        ]
        .into_iter()
        .flatten()
        .filter(|&e| e > t)
        .reduce(f64::min)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scheduled_events_fire_once_and_reboot_silences() {
        let text = "reboot_at_s = 5.0\nreboot_silent_s = 2.0\n\
                    mode_change = { at_s = 3.0, mode = \"LOITER\" }\n";
        let c: FaultsConfig = toml::from_str(text).expect("faults parse");
        let mut s = Scheduled::from_config(&c);
        let mut ev = Vec::new();
        s.take_due(2.9, &mut ev);
        assert!(ev.is_empty());
        assert_eq!(s.next_edge_after(2.9), Some(3.0));
        s.take_due(3.0, &mut ev);
        assert_eq!(ev, vec![Event::SetMode(Mode::Loiter)]);
        s.take_due(5.0, &mut ev);
        s.take_due(5.5, &mut ev);
        assert_eq!(ev, vec![Event::SetMode(Mode::Loiter), Event::Reboot]);
        assert!(!s.silent(4.9) && s.silent(5.0) && s.silent(6.9) && !s.silent(7.0));
        assert_eq!(s.next_edge_after(5.5), Some(7.0));
        assert!(
            toml::from_str::<FaultsConfig>("mode_change = { at_s = 1.0, mode = \"WARP\" }")
                .is_err()
        );
    }
}
