//! One vehicle's link delay and clock offset from MAVLink TIMESYNC, without I/O. The companion
//! sends `TIMESYNC { tc1: 0, ts1: its mission time in ns }`; an autopilot that answers (ArduPilot,
//! PX4, `wingman-sitl`) sends back `tc1` = its own time in ns with `ts1` echoed. The round trip
//! `rtt = now - ts1` bounds the one-way delay, and `mission - vehicle = (ts1 + now) / 2 - tc1`
//! is the clock offset, exact when both ways take as long. The offset is taken from the sample
//! with the shortest round trip among the recent ones (the least disturbed by queueing); the
//! one-way delay is half the median round trip (what a setpoint sent now typically takes).
//!
//! It is not the telemetry's time base on its own: [`super::telemetry::TimeSync`] checks the
//! offset against the arrivals it sees and falls back to a configured bound without TIMESYNC.

use std::collections::VecDeque;

/// Round-trip samples kept.
const SAMPLES: usize = 16;
/// A reply whose round trip is longer than this is not used, s.
pub const MAX_RTT_S: f64 = 5.0;

/// One TIMESYNC exchange: round trip and offset (mission - vehicle), s.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Sample {
    rtt_s: f64,
    offset_s: f64,
}

/// The recent TIMESYNC exchanges of one vehicle.
#[derive(Debug, Clone, Default)]
pub struct LinkDelay {
    samples: VecDeque<Sample>,
}

impl LinkDelay {
    /// A reply `tc1_ns` (vehicle time) to our request stamped `ts1_ns` (mission time), received
    /// at mission time `now_s`. Returns false (and keeps nothing) for an implausible round trip.
    pub fn on_reply(&mut self, tc1_ns: i64, ts1_ns: i64, now_s: f64) -> bool {
        let sent = ts1_ns as f64 * 1e-9;
        let vehicle = tc1_ns as f64 * 1e-9;
        let rtt = now_s - sent;
        if !(rtt.is_finite() && (0.0..=MAX_RTT_S).contains(&rtt) && vehicle.is_finite()) {
            return false;
        }
        if self.samples.len() == SAMPLES {
            self.samples.pop_front();
        }
        self.samples.push_back(Sample {
            rtt_s: rtt,
            offset_s: 0.5 * (sent + now_s) - vehicle,
        });
        true
    }

    /// mission = vehicle + offset, from the fastest recent exchange.
    pub fn offset_s(&self) -> Option<f64> {
        self.samples
            .iter()
            .min_by(|a, b| a.rtt_s.total_cmp(&b.rtt_s))
            .map(|s| s.offset_s)
    }

    /// Typical one-way delay: half the median recent round trip, s.
    pub fn one_way_s(&self) -> Option<f64> {
        let mut r: Vec<f64> = self.samples.iter().map(|s| s.rtt_s).collect();
        if r.is_empty() {
            return None;
        }
        r.sort_by(f64::total_cmp);
        Some(0.5 * r[r.len() / 2])
    }

    /// Forget every exchange (the vehicle rebooted: its clock restarted).
    pub fn reset(&mut self) {
        self.samples.clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn offset_from_the_fastest_exchange_and_median_delay() {
        let mut d = LinkDelay::default();
        assert_eq!(d.offset_s(), None);
        // Vehicle clock = mission - 2 s. Up 0.1 s, down 0.1 s: the reply says 8.1.
        assert!(d.on_reply(8_100_000_000, 10_000_000_000, 10.2));
        // A slow one (0.3 up, 0.1 down): offset off by 0.1, not used.
        assert!(d.on_reply(9_300_000_000, 11_000_000_000, 11.4));
        assert!(d.on_reply(10_100_000_000, 12_000_000_000, 12.2));
        let o = d.offset_s().expect("offset");
        assert!((o - 2.0).abs() < 1e-9, "{o}");
        let w = d.one_way_s().expect("delay");
        assert!((w - 0.1).abs() < 1e-9, "{w}");
        // A reply to a request from the future, or far too old, is refused.
        assert!(!d.on_reply(1, 20_000_000_000, 12.5));
        assert!(!d.on_reply(1, 1_000_000_000, 12.5));
        d.reset();
        assert_eq!(d.one_way_s(), None);
    }
}
