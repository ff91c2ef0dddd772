//! TIMESYNC, answered as ArduPilot and PX4 answer it: a request (`tc1 = 0`) gets a TIMESYNC back
//! with `tc1` = the vehicle's own time in nanoseconds and `ts1` echoed, so the sender can measure
//! the round trip and the offset of the vehicle's clock. The vehicle's time is the one its
//! telemetry is stamped with (`time_boot_ms`, simulated). Replies (`tc1 != 0`) and the vehicle's
//! own requests are not handled: it never asks anyone for the time.

use mavlink::dialects::common::{MavMessage, TIMESYNC_DATA};

/// The answer to a TIMESYNC request at vehicle time `now_s`, or `None` if it is not a request.
pub fn answer(req: &TIMESYNC_DATA, now_s: f64) -> Option<MavMessage> {
    (req.tc1 == 0).then(|| {
        MavMessage::TIMESYNC(TIMESYNC_DATA {
            tc1: (now_s * 1e9).round() as i64,
            ts1: req.ts1,
        })
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_request_is_answered_with_our_time_and_its_stamp() {
        let req = TIMESYNC_DATA {
            tc1: 0,
            ts1: 123_456_789,
        };
        match answer(&req, 12.345) {
            Some(MavMessage::TIMESYNC(r)) => {
                assert_eq!(r.tc1, 12_345_000_000);
                assert_eq!(r.ts1, 123_456_789);
            }
            other => panic!("{other:?}"),
        }
        let reply = TIMESYNC_DATA { tc1: 5, ts1: 1 };
        assert!(answer(&reply, 1.0).is_none());
    }
}
