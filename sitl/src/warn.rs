//! Rate-limited warnings of one vehicle (one port): the first few lines of each kind per interval
//! of simulated time are written, the rest counted, and the next line written says how many were
//! suppressed ([`wingman_common::ratelimit`]). A flood of bad or forged frames at one vehicle
//! gives a handful of lines, not one per frame. Also what an unauthenticated frame does to the
//! vehicle: nothing but a count and such a warning.

use wingman_common::ratelimit::Verdict;

use crate::sim::VehicleSim;

impl VehicleSim {
    /// `Some(suppressed)` if a warning of kind `what` may be written now (with the number of
    /// lines of that kind suppressed since the last), `None` if it is to be counted only.
    pub(crate) fn warn_budget(&mut self, what: &'static str) -> Option<u64> {
        let now = self.time_s();
        match self.warns.check(&what, now) {
            Verdict::Write { suppressed } => Some(suppressed),
            Verdict::Suppress => None,
        }
    }

    /// A frame refused by signing: counted, reported at a rate-limited warning, never acted on.
    pub(crate) fn unauthenticated(&mut self, from_sys_id: u8, msg_id: u32, reason: &'static str) {
        self.stats.frames_unauthenticated += 1;
        if let Some(suppressed) = self.warn_budget("unauthenticated") {
            tracing::warn!(
                sys_id = self.sys_id,
                from_sys_id,
                msg_id,
                reason,
                suppressed,
                total = self.stats.frames_unauthenticated,
                "vehicle {}: frame ignored by signing: {reason}",
                self.sys_id
            );
        }
    }
}
