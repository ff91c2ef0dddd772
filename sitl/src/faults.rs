//! Fault injection per vehicle: drop a fraction of outgoing / incoming frames, delay them by a
//! latency with jitter, duplicate some, hold some back so that later ones overtake them
//! (reordering), or lose the vehicle (it stops answering and ignores everything it receives).
//!
//! [`Faults`] is the run-time part (set in `[vehicle.faults]` and replaced by `Fleet::set_faults`);
//! the config may also schedule a loss window `lost_at_s .. resume_at_s` in simulated time, which
//! applies in addition to `Faults::lost`. [`Scheduled`] are one-off events from the config: an
//! autopilot reboot, and a mode change by another ground station. Every time is simulated
//! seconds, and every fault except `lost` applies to each direction separately, each frame drawn
//! on its own from the vehicle's seeded fault stream ([`Injector`]), so a run repeats exactly.
//! [`DelayQueue`] holds the delayed frames in order of delivery time. This module decides *when* a frame goes; it does not touch
//! sockets (the vehicle task does).

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::config::FaultsConfig;
use crate::error::SitlError;
use crate::observe::Mode;

/// Default extra delay of a held-back (reordered) frame, simulated s.
pub const DEFAULT_REORDER_DELAY_S: f64 = 0.2;
/// Largest latency, jitter or reorder delay accepted, simulated s.
pub const MAX_DELAY_S: f64 = 60.0;

/// Run-time faults of one vehicle. `Faults::default()` = none.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Faults {
    /// Fraction of outgoing frames (per peer) silently dropped, 0..=1. Default 0.
    pub drop_out_fraction: f64,
    /// Fraction of incoming messages silently dropped, 0..=1. Default 0.
    pub drop_in_fraction: f64,
    /// Added one-way latency, simulated s, applied to each direction. Default 0.
    pub latency_s: f64,
    /// Each frame's latency is `latency_s` plus a uniform draw in `[-jitter_s, jitter_s]`,
    /// simulated s, at most `latency_s` (delays never go negative). Default 0.
    pub jitter_s: f64,
    /// Fraction of frames (each way) delivered twice, the copy with its own delay draw, 0..=1.
    /// Default 0.
    pub duplicate_fraction: f64,
    /// Fraction of frames (each way) held back by `reorder_delay_s` more, so that the frames
    /// sent after them overtake them, 0..=1. Default 0.
    pub reorder_fraction: f64,
    /// Extra delay of a held-back frame, simulated s. Default 0.2.
    pub reorder_delay_s: f64,
    /// Lost: sends nothing and ignores everything received. Default false.
    pub lost: bool,
}

impl Default for Faults {
    fn default() -> Self {
        Self {
            drop_out_fraction: 0.0,
            drop_in_fraction: 0.0,
            latency_s: 0.0,
            jitter_s: 0.0,
            duplicate_fraction: 0.0,
            reorder_fraction: 0.0,
            reorder_delay_s: DEFAULT_REORDER_DELAY_S,
            lost: false,
        }
    }
}

impl Faults {
    /// The first value out of range, as (field, value, reason); the one check of both the
    /// config and [`Faults::validate`].
    pub fn check(&self) -> Result<(), (&'static str, f64, &'static str)> {
        let frac = |x: f64| x.is_finite() && (0.0..=1.0).contains(&x);
        let delay = |x: f64| x.is_finite() && (0.0..=MAX_DELAY_S).contains(&x);
        for (field, value) in [
            ("drop_out_fraction", self.drop_out_fraction),
            ("drop_in_fraction", self.drop_in_fraction),
            ("duplicate_fraction", self.duplicate_fraction),
            ("reorder_fraction", self.reorder_fraction),
        ] {
            if !frac(value) {
                return Err((field, value, "must be in [0, 1]"));
            }
        }
        for (field, value) in [
            ("latency_s", self.latency_s),
            ("jitter_s", self.jitter_s),
            ("reorder_delay_s", self.reorder_delay_s),
        ] {
            if !delay(value) {
                return Err((field, value, "must be in [0, 60]"));
            }
        }
        if self.jitter_s > self.latency_s {
            return Err((
                "jitter_s",
                self.jitter_s,
                "must be at most latency_s (a delay cannot be negative)",
            ));
        }
        Ok(())
    }

    /// Checks the ranges; the error names the vehicle, field and value.
    pub fn validate(&self, sys_id: u8) -> Result<(), SitlError> {
        self.check()
            .map_err(|(field, value, reason)| SitlError::InvalidFaults {
                sys_id,
                field,
                value,
                reason,
            })
    }

    /// Whether any frame may be delayed, duplicated or reordered (else all go at once).
    fn delays(&self) -> bool {
        self.latency_s > 0.0 || self.duplicate_fraction > 0.0 || self.reorder_fraction > 0.0
    }
}

impl From<&FaultsConfig> for Faults {
    fn from(c: &FaultsConfig) -> Self {
        Faults {
            drop_out_fraction: c.drop_out_fraction,
            drop_in_fraction: c.drop_in_fraction,
            latency_s: c.latency_s,
            jitter_s: c.jitter_s,
            duplicate_fraction: c.duplicate_fraction,
            reorder_fraction: c.reorder_fraction,
            reorder_delay_s: c.reorder_delay_s,
            lost: c.lost,
        }
    }
}

/// Which way a frame goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    /// From the vehicle to a peer.
    Out,
    /// From a peer to the vehicle.
    In,
}

/// What happens to one frame: dropped (empty), or delivered at each of these simulated times
/// (two when duplicated). A time equal to `now` means at once.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Fate {
    times: [f64; 2],
    n: usize,
}

impl Fate {
    pub fn dropped(&self) -> bool {
        self.n == 0
    }

    /// The delivery times.
    pub fn times(&self) -> &[f64] {
        &self.times[..self.n]
    }
}

/// The seeded random stream that decides every frame's fate (its own stream, so the plant's
/// noise does not change with the faults).
#[derive(Debug)]
pub struct Injector {
    rng: ChaCha8Rng,
}

impl Injector {
    /// The stream of vehicle `sys_id` in a fleet seeded `seed`.
    pub fn new(seed: u64, sys_id: u8) -> Self {
        let mix = 0x9E37_79B9_7F4A_7C15u64 ^ (u64::from(sys_id) << 40);
        Self {
            rng: ChaCha8Rng::seed_from_u64(seed ^ mix),
        }
    }

    fn draw(&mut self, p: f64) -> bool {
        p > 0.0 && self.rng.random::<f64>() < p
    }

    /// The fate of one frame going `dir` at simulated time `now`.
    pub fn fate(&mut self, f: &Faults, dir: Direction, now: f64) -> Fate {
        let drop = match dir {
            Direction::Out => f.drop_out_fraction,
            Direction::In => f.drop_in_fraction,
        };
        if self.draw(drop) {
            return Fate::default();
        }
        if !f.delays() {
            return Fate {
                times: [now, now],
                n: 1,
            };
        }
        let copies = if self.draw(f.duplicate_fraction) {
            2
        } else {
            1
        };
        let mut fate = Fate {
            times: [now, now],
            n: copies,
        };
        for t in fate.times.iter_mut().take(copies) {
            let jitter = if f.jitter_s > 0.0 {
                self.rng.random_range(-f.jitter_s..=f.jitter_s)
            } else {
                0.0
            };
            let held = if self.draw(f.reorder_fraction) {
                f.reorder_delay_s
            } else {
                0.0
            };
            *t = now + (f.latency_s + jitter).max(0.0) + held;
        }
        fate
    }
}

/// One queued item, ordered by due time, then by arrival (first in, first out on ties).
struct Entry<T> {
    due: f64,
    seq: u64,
    item: T,
}

impl<T> PartialEq for Entry<T> {
    fn eq(&self, o: &Self) -> bool {
        self.cmp(o) == Ordering::Equal
    }
}
impl<T> Eq for Entry<T> {}
impl<T> PartialOrd for Entry<T> {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}
impl<T> Ord for Entry<T> {
    /// Reversed: the heap's top is the earliest.
    fn cmp(&self, o: &Self) -> Ordering {
        o.due.total_cmp(&self.due).then(o.seq.cmp(&self.seq))
    }
}

/// Delayed frames by delivery time (simulated s).
pub struct DelayQueue<T> {
    heap: BinaryHeap<Entry<T>>,
    seq: u64,
}

impl<T> Default for DelayQueue<T> {
    fn default() -> Self {
        Self {
            heap: BinaryHeap::new(),
            seq: 0,
        }
    }
}

impl<T> DelayQueue<T> {
    pub fn push(&mut self, due: f64, item: T) {
        self.seq += 1;
        self.heap.push(Entry {
            due,
            seq: self.seq,
            item,
        });
    }

    /// The earliest due time.
    pub fn next_due(&self) -> Option<f64> {
        self.heap.peek().map(|e| e.due)
    }

    /// The earliest item if it is due at `now`, with its due time.
    pub fn pop_due(&mut self, now: f64) -> Option<(f64, T)> {
        if self.next_due()? <= now {
            self.heap.pop().map(|e| (e.due, e.item))
        } else {
            None
        }
    }

    pub fn len(&self) -> usize {
        self.heap.len()
    }

    pub fn is_empty(&self) -> bool {
        self.heap.is_empty()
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

    fn faults() -> Faults {
        Faults {
            latency_s: 0.15,
            jitter_s: 0.05,
            duplicate_fraction: 0.1,
            reorder_fraction: 0.1,
            drop_out_fraction: 0.2,
            ..Faults::default()
        }
    }

    #[test]
    fn fates_follow_the_fractions_and_bounds() {
        let f = faults();
        let mut inj = Injector::new(7, 1);
        let (mut dropped, mut dup, mut held, mut n) = (0, 0, 0, 0);
        for _ in 0..20_000 {
            let fate = inj.fate(&f, Direction::Out, 10.0);
            n += 1;
            if fate.dropped() {
                dropped += 1;
                continue;
            }
            if fate.times().len() == 2 {
                dup += 1;
            }
            for &t in fate.times() {
                let d = t - 10.0;
                if d > 0.2 + 1e-9 {
                    held += 1;
                    assert!((0.3..=0.4 + 1e-9).contains(&d), "held delay {d}");
                } else {
                    assert!((0.1 - 1e-9..=0.2 + 1e-9).contains(&d), "delay {d}");
                }
            }
        }
        let frac = |k: i32, of: i32| f64::from(k) / f64::from(of);
        assert!((frac(dropped, n) - 0.2).abs() < 0.02, "drop {dropped}/{n}");
        assert!((frac(dup, n - dropped) - 0.1).abs() < 0.02, "dup {dup}");
        assert!(held > 1000, "held {held}");
        // Incoming frames are not dropped by drop_out_fraction.
        let mut inj = Injector::new(7, 1);
        assert!((0..1000).all(|_| !inj.fate(&f, Direction::In, 0.0).dropped()));
    }

    #[test]
    fn the_same_seed_gives_the_same_fates_and_no_faults_go_at_once() {
        let f = faults();
        let (mut a, mut b) = (Injector::new(3, 2), Injector::new(3, 2));
        for _ in 0..100 {
            assert_eq!(
                a.fate(&f, Direction::In, 1.0),
                b.fate(&f, Direction::In, 1.0)
            );
        }
        let none = Faults::default();
        assert_eq!(a.fate(&none, Direction::Out, 2.5).times(), &[2.5]);
    }

    #[test]
    fn check_names_the_field() {
        let bad = |f: Faults| f.check().expect_err("out of range").0;
        let base = Faults::default();
        assert_eq!(
            bad(Faults {
                jitter_s: 0.1,
                ..base
            }),
            "jitter_s"
        );
        assert_eq!(
            bad(Faults {
                duplicate_fraction: 1.5,
                ..base
            }),
            "duplicate_fraction"
        );
        assert_eq!(
            bad(Faults {
                reorder_delay_s: f64::NAN,
                ..base
            }),
            "reorder_delay_s"
        );
        assert_eq!(
            bad(Faults {
                latency_s: 1e300,
                ..base
            }),
            "latency_s"
        );
        assert!(faults().check().is_ok());
    }

    #[test]
    fn delay_queue_pops_in_time_order_fifo_on_ties() {
        let mut q = DelayQueue::default();
        for (t, x) in [(0.3, 'a'), (0.1, 'b'), (0.3, 'c'), (0.2, 'd')] {
            q.push(t, x);
        }
        assert_eq!(q.next_due(), Some(0.1));
        assert_eq!(q.pop_due(0.05), None);
        let got: Vec<char> = std::iter::from_fn(|| q.pop_due(1.0).map(|x| x.1)).collect();
        assert_eq!(got, vec!['b', 'd', 'a', 'c']);
        assert!(q.is_empty());
    }
}
