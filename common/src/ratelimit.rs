//! Rate limiting of repeated warnings, per source: the first [`WarnLimiter::burst`] lines of a
//! source in each interval are written, the rest are counted, and the next line after the
//! interval carries how many were suppressed. A flood of bad datagrams from one port gives a few
//! lines per interval, not one per datagram; a quiet source's first line is never held back.
//!
//! Pure: the caller gives the time (seconds on any monotonic clock). It only decides; the caller
//! logs.

use std::collections::HashMap;
use std::hash::Hash;

/// Lines written per source per interval by [`WarnLimiter::default`].
pub const DEFAULT_BURST: u32 = 5;
/// The interval of [`WarnLimiter::default`], seconds.
pub const DEFAULT_INTERVAL_S: f64 = 10.0;
/// Sources remembered at most; beyond, the oldest-windowed ones are forgotten.
const MAX_SOURCES: usize = 4096;

#[derive(Debug, Clone, Copy)]
struct Window {
    start_s: f64,
    written: u32,
    suppressed: u64,
}

/// What to do with one warning.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// Write it; `suppressed` lines of this source were dropped since the last one written.
    Write { suppressed: u64 },
    /// Count it, do not write it.
    Suppress,
}

/// Per-source warning budget.
#[derive(Debug, Clone)]
pub struct WarnLimiter<K> {
    burst: u32,
    interval_s: f64,
    windows: HashMap<K, Window>,
}

impl<K: Hash + Eq + Clone> Default for WarnLimiter<K> {
    fn default() -> Self {
        Self::new(DEFAULT_BURST, DEFAULT_INTERVAL_S)
    }
}

impl<K: Hash + Eq + Clone> WarnLimiter<K> {
    /// `burst` lines per source per `interval_s` seconds (burst at least 1).
    pub fn new(burst: u32, interval_s: f64) -> Self {
        Self {
            burst: burst.max(1),
            interval_s: if interval_s.is_finite() && interval_s > 0.0 {
                interval_s
            } else {
                DEFAULT_INTERVAL_S
            },
            windows: HashMap::new(),
        }
    }

    /// Lines written per source per interval.
    pub fn burst(&self) -> u32 {
        self.burst
    }

    /// One warning of `source` at time `now_s`.
    pub fn check(&mut self, source: &K, now_s: f64) -> Verdict {
        if !self.windows.contains_key(source) && self.windows.len() >= MAX_SOURCES {
            self.forget_oldest();
        }
        let interval = self.interval_s;
        let w = self.windows.entry(source.clone()).or_insert(Window {
            start_s: now_s,
            written: 0,
            suppressed: 0,
        });
        // A clock that went backwards (or a NaN) starts a new window too.
        if !(now_s >= w.start_s && now_s - w.start_s < interval) {
            w.start_s = now_s;
            w.written = 0;
        }
        if w.written < self.burst {
            w.written += 1;
            let suppressed = std::mem::take(&mut w.suppressed);
            Verdict::Write { suppressed }
        } else {
            w.suppressed += 1;
            Verdict::Suppress
        }
    }

    /// Lines counted but not yet reported, over all sources.
    pub fn pending_suppressed(&self) -> u64 {
        self.windows.values().map(|w| w.suppressed).sum()
    }

    fn forget_oldest(&mut self) {
        let oldest = self
            .windows
            .iter()
            .min_by(|a, b| a.1.start_s.total_cmp(&b.1.start_s))
            .map(|(k, _)| k.clone());
        if let Some(k) = oldest {
            self.windows.remove(&k);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn burst_then_summary_per_interval_per_source() {
        let mut l = WarnLimiter::new(3, 10.0);
        let mut written = 0;
        let mut reported = 0;
        // 10^6 warnings from one source over 100 s.
        for i in 0..1_000_000u64 {
            let t = i as f64 * 1e-4;
            if let Verdict::Write { suppressed } = l.check(&"a", t) {
                written += 1;
                reported += suppressed;
            }
        }
        assert_eq!(written, 30, "3 per 10 s interval");
        assert_eq!(reported + l.pending_suppressed() + written, 1_000_000);
        // Another source is not held back by the first.
        assert_eq!(l.check(&"b", 99.0), Verdict::Write { suppressed: 0 });
        assert_eq!(l.check(&"a", 99.99), Verdict::Suppress);
    }

    #[test]
    fn clock_going_back_or_nan_does_not_wedge() {
        let mut l = WarnLimiter::new(1, 10.0);
        assert!(matches!(l.check(&1, 100.0), Verdict::Write { .. }));
        assert_eq!(l.check(&1, 101.0), Verdict::Suppress);
        assert_eq!(l.check(&1, 5.0), Verdict::Write { suppressed: 1 });
        assert!(matches!(l.check(&1, f64::NAN), Verdict::Write { .. }));
        assert!(matches!(l.check(&1, 6.0), Verdict::Write { .. }));
    }

    #[test]
    fn many_sources_stay_bounded() {
        let mut l = WarnLimiter::new(1, 10.0);
        for i in 0..(MAX_SOURCES as u32 * 3) {
            let _ = l.check(&i, f64::from(i));
        }
        assert!(l.windows.len() <= MAX_SOURCES);
    }
}
