//! Who controls a vehicle, without I/O: the companion only commands a vehicle that is in its
//! guided mode (GUIDED, PX4 OFFBOARD) because the companion put it there. Fed the vehicle's
//! HEARTBEAT modes, staleness, reboots and the results of our own mode requests, with the time
//! as an argument, it says whether setpoints may flow, whether the vehicle counts as controlled,
//! and when to ask for guided mode again.
//!
//! The rules: a vehicle that leaves guided mode is uncontrolled at once. If it fell out because
//! our stream stopped (the link was lost, or its autopilot rebooted: `time_boot_ms` went
//! backwards), and [`Reacquire`] allows it, guided mode is requested again with exponential
//! backoff, a bounded number of times. If it left guided mode while our stream was healthy (a
//! pilot or another ground station changed it), it is never fought: no request, no setpoint,
//! for the rest of the run, unless someone else puts it back in guided mode (then it rejoins).
//! A mode change heard within [`REBOOT_GRACE_S`] of a detected reboot counts as the reboot's.
//!
//! It is not the protocol: [`super::protocol`] owns one of these per vehicle, sends the
//! DO_SET_MODE it asks for and gates the setpoint stream on [`Ownership::streams`].

use serde::{Deserialize, Serialize};

use crate::vehicle::SysId;

/// A mode change this close to a detected reboot (before or after it) is the reboot's, mission s.
pub const REBOOT_GRACE_S: f64 = 1.0;

/// `[mission.reacquire]`: asking a vehicle for guided mode again after it fell out of it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Reacquire {
    /// Ask again when the vehicle fell out of guided mode because our stream stopped (link
    /// loss, autopilot reboot). Never when someone else changed its mode. Default true.
    pub enabled: bool,
    /// Wait after a refused or unanswered request before the next, mission s; doubled after
    /// each one (default 1 s).
    pub backoff_s: f64,
    /// The longest wait between requests, mission s (default 8 s).
    pub backoff_max_s: f64,
    /// Requests at most per fallback; then the vehicle stays uncontrolled (default 8).
    pub attempts: u32,
}

impl Default for Reacquire {
    fn default() -> Self {
        Self {
            enabled: true,
            backoff_s: 1.0,
            backoff_max_s: 8.0,
            attempts: 8,
        }
    }
}

impl Reacquire {
    /// Never ask again.
    pub const NEVER: Reacquire = Reacquire {
        enabled: false,
        backoff_s: 1.0,
        backoff_max_s: 8.0,
        attempts: 0,
    };

    /// The wait after request number `n` (1-based) failed.
    pub fn backoff_after(&self, n: u32) -> f64 {
        let exp = n.saturating_sub(1).min(30) as i32;
        (self.backoff_s * 2f64.powi(exp)).min(self.backoff_max_s)
    }

    /// Range checks; the error names the key.
    pub fn validate(&self) -> Result<(), (&'static str, f64, &'static str)> {
        let ok = |x: f64| x.is_finite() && x > 0.0 && x <= 3600.0;
        if !ok(self.backoff_s) {
            return Err((
                "mission.reacquire.backoff_s",
                self.backoff_s,
                "must be in (0, 3600]",
            ));
        }
        if !ok(self.backoff_max_s) || self.backoff_max_s < self.backoff_s {
            return Err((
                "mission.reacquire.backoff_max_s",
                self.backoff_max_s,
                "must be in [backoff_s, 3600]",
            ));
        }
        if self.attempts > 1000 {
            return Err((
                "mission.reacquire.attempts",
                f64::from(self.attempts),
                "must be at most 1000",
            ));
        }
        Ok(())
    }
}

/// Why a vehicle fell out of guided mode on its own.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Cause {
    /// Our stream stopped: its telemetry was lost for longer than the timeout.
    LinkLoss,
    /// Its autopilot rebooted (`time_boot_ms` went backwards).
    Reboot,
    /// The start-up request for guided mode was not accepted.
    StartUp,
}

/// The control state of one vehicle.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(tag = "state", rename_all = "kebab-case")]
pub enum ControlState {
    /// The run has not taken the vehicle yet (start-up): setpoints flow as given.
    #[default]
    Unclaimed,
    /// Taken without asking for guided mode (`set_guided = false`): commanded, waiting for
    /// someone to put it in guided mode (setpoints flow: PX4 needs them before OFFBOARD).
    Awaiting,
    /// In guided mode, ours.
    Owned,
    /// Our stream stopped (stale): its mode is unknown until its next HEARTBEAT.
    Interrupted { since_s: f64, rebooted: bool },
    /// It left guided mode with our stream healthy; waiting [`REBOOT_GRACE_S`] for a reboot
    /// to explain it before leaving it alone.
    Left { since_s: f64, mode: u32 },
    /// Fell out of guided mode on its own: guided mode is requested again at `next_at_s`.
    Fallback {
        cause: Cause,
        since_s: f64,
        requests: u32,
        next_at_s: f64,
        in_flight: bool,
        mode: u32,
    },
    /// Someone else changed its mode: left alone (rejoins if put back in guided mode).
    Released { since_s: f64, mode: u32 },
    /// Fell out and may not (or no longer) be asked again: left alone.
    GaveUp { cause: Cause, since_s: f64 },
}

impl ControlState {
    /// Setpoints may be streamed.
    pub fn streams(&self) -> bool {
        matches!(
            self,
            ControlState::Unclaimed | ControlState::Awaiting | ControlState::Owned
        )
    }

    /// The vehicle flies as the planner commands (else it is an obstacle).
    pub fn controlled(&self) -> bool {
        self.streams()
    }

    /// One word for logs and the verdict.
    pub fn word(&self) -> &'static str {
        match self {
            ControlState::Unclaimed => "unclaimed",
            ControlState::Awaiting => "awaiting-guided",
            ControlState::Owned => "owned",
            ControlState::Interrupted { .. } => "link-lost",
            ControlState::Left { .. } => "left-guided",
            ControlState::Fallback { .. } => "reacquiring",
            ControlState::Released { .. } => "released-to-other-station",
            ControlState::GaveUp { .. } => "gave-up",
        }
    }
}

/// One vehicle's ownership.
#[derive(Debug, Clone)]
pub struct Ownership {
    sys_id: SysId,
    state: ControlState,
    policy: Reacquire,
    /// When the last reboot was detected.
    rebooted_at_s: Option<f64>,
    /// The custom mode of the last HEARTBEAT.
    mode: Option<u32>,
}

impl Ownership {
    pub fn new(sys_id: SysId) -> Self {
        Self {
            sys_id,
            state: ControlState::Unclaimed,
            policy: Reacquire::NEVER,
            rebooted_at_s: None,
            mode: None,
        }
    }

    pub fn state(&self) -> ControlState {
        self.state
    }

    /// The run takes the vehicle: `guided` says our request for guided mode was accepted
    /// (`Some(true)`), refused or unanswered (`Some(false)`), or not made (`None`: the
    /// companion changes no modes, so it never asks again either).
    pub fn claim(&mut self, guided: Option<bool>, policy: Reacquire, now: f64) {
        self.policy = if guided.is_some() {
            policy
        } else {
            Reacquire::NEVER
        };
        self.state = match guided {
            Some(true) => ControlState::Owned,
            None => ControlState::Awaiting,
            Some(false) => {
                tracing::warn!(
                    sys_id = self.sys_id,
                    "vehicle {}: guided mode not accepted at start-up; uncontrolled",
                    self.sys_id
                );
                self.fallback(Cause::StartUp, now, self.mode.unwrap_or(0))
            }
        };
    }

    /// The run hands the vehicle back: no longer ours, never asked again.
    pub fn release(&mut self) {
        self.state = ControlState::Unclaimed;
        self.policy = Reacquire::NEVER;
    }

    /// A HEARTBEAT: `guided` if its custom mode is the profile's guided mode.
    pub fn on_mode(&mut self, guided: bool, mode: u32, now: f64) {
        let before = self.mode.replace(mode);
        let s = self.sys_id;
        self.state = match self.state {
            ControlState::Unclaimed => ControlState::Unclaimed,
            ControlState::Awaiting if guided => ControlState::Owned,
            ControlState::Owned if guided => ControlState::Owned,
            ControlState::Left { .. } if guided => ControlState::Owned,
            ControlState::Awaiting => ControlState::Awaiting,
            ControlState::Owned | ControlState::Left { .. } if self.reboot_near(now) => {
                tracing::warn!(sys_id = s, mode, "vehicle {s}: left guided mode (mode {mode}) after its autopilot rebooted; uncontrolled");
                self.fallback(Cause::Reboot, now, mode)
            }
            ControlState::Owned => {
                tracing::info!(sys_id = s, mode, "vehicle {s}: left guided mode (mode {mode}) while our stream was healthy; uncontrolled");
                ControlState::Left { since_s: now, mode }
            }
            ControlState::Left { since_s, .. } => ControlState::Left { since_s, mode },
            ControlState::Interrupted { .. } if guided => {
                tracing::info!(
                    sys_id = s,
                    "vehicle {s}: heard again, still in guided mode; commanded again"
                );
                ControlState::Owned
            }
            ControlState::Interrupted { rebooted, .. } => {
                let cause = if rebooted || self.reboot_near(now) {
                    Cause::Reboot
                } else {
                    Cause::LinkLoss
                };
                tracing::warn!(sys_id = s, mode, ?cause, "vehicle {s}: heard again in mode {mode}, out of guided mode ({cause:?}); uncontrolled");
                self.fallback(cause, now, mode)
            }
            ControlState::Fallback { .. } if guided => {
                tracing::info!(
                    sys_id = s,
                    "vehicle {s}: back in guided mode; commanded again"
                );
                ControlState::Owned
            }
            ControlState::Fallback { mode: m, cause, .. }
                if before == Some(m) && mode != m && !self.reboot_near(now) =>
            {
                // Someone else moved it from its fallback mode: theirs now.
                tracing::warn!(sys_id = s, mode, "vehicle {s}: mode changed from {m} to {mode} by another station while it was out of guided mode ({cause:?}); left alone");
                ControlState::Released { since_s: now, mode }
            }
            ControlState::Fallback {
                cause,
                since_s,
                requests,
                next_at_s,
                in_flight,
                mode: m,
            } => ControlState::Fallback {
                cause,
                since_s,
                requests,
                next_at_s,
                in_flight,
                // The first mode heard is the one it fell back to.
                mode: if before.is_none() { mode } else { m },
            },
            ControlState::Released { .. } | ControlState::GaveUp { .. } if guided => {
                tracing::warn!(
                    sys_id = s,
                    "vehicle {s}: put back in guided mode by someone else; commanded again"
                );
                ControlState::Owned
            }
            st @ (ControlState::Released { .. } | ControlState::GaveUp { .. }) => st,
        };
    }

    /// Its telemetry went stale: our stream to it stopped.
    pub fn on_stale(&mut self, now: f64) {
        let rebooted = false;
        self.state = match self.state {
            ControlState::Owned | ControlState::Left { .. } => ControlState::Interrupted {
                since_s: now,
                rebooted,
            },
            // An unanswered request is no reason to give up while the link is down: wait.
            ControlState::Fallback {
                cause,
                since_s,
                requests,
                next_at_s,
                mode,
                ..
            } => ControlState::Fallback {
                cause,
                since_s,
                requests,
                next_at_s,
                in_flight: false,
                mode,
            },
            st => st,
        };
    }

    /// Its `time_boot_ms` went backwards.
    pub fn on_reboot(&mut self, now: f64) {
        self.rebooted_at_s = Some(now);
        match &mut self.state {
            ControlState::Interrupted { rebooted, .. } => *rebooted = true,
            ControlState::Left { mode, .. } => {
                let mode = *mode;
                let s = self.sys_id;
                tracing::warn!(
                    sys_id = s,
                    mode,
                    "vehicle {s}: its mode change came with an autopilot reboot; uncontrolled"
                );
                self.state = self.fallback(Cause::Reboot, now, mode);
            }
            _ => {}
        }
    }

    fn reboot_near(&self, now: f64) -> bool {
        self.rebooted_at_s
            .is_some_and(|t| (now - t).abs() <= REBOOT_GRACE_S)
    }

    fn fallback(&self, cause: Cause, now: f64, mode: u32) -> ControlState {
        if !self.policy.enabled || self.policy.attempts == 0 {
            let s = self.sys_id;
            tracing::warn!(
                sys_id = s,
                ?cause,
                "vehicle {s}: reacquire is off; left uncontrolled"
            );
            return ControlState::GaveUp {
                cause,
                since_s: now,
            };
        }
        ControlState::Fallback {
            cause,
            since_s: now,
            requests: 0,
            next_at_s: now,
            in_flight: false,
            mode,
        }
    }

    /// At a tick: true if guided mode should be requested now (the caller sends it and reports
    /// with [`Ownership::on_request_done`]). `heard` says the vehicle is fresh.
    pub fn poll(&mut self, heard: bool, now: f64) -> bool {
        let s = self.sys_id;
        match &mut self.state {
            ControlState::Left { since_s, mode } if now - *since_s > REBOOT_GRACE_S => {
                let mode = *mode;
                tracing::warn!(sys_id = s, mode, "vehicle {s}: mode changed to {mode} by a pilot or another ground station; left alone for the rest of the run (rejoins if put back in guided mode)");
                self.state = ControlState::Released { since_s: now, mode };
                false
            }
            ControlState::Fallback {
                cause,
                requests,
                next_at_s,
                in_flight,
                ..
            } if heard && !*in_flight && now >= *next_at_s => {
                *requests += 1;
                *in_flight = true;
                tracing::warn!(
                    sys_id = s,
                    attempt = *requests,
                    of = self.policy.attempts,
                    ?cause,
                    "vehicle {s}: requesting guided mode again ({cause:?}), attempt {} of {}",
                    *requests,
                    self.policy.attempts
                );
                true
            }
            _ => false,
        }
    }

    /// Our guided-mode request ended: accepted, or refused / unanswered.
    pub fn on_request_done(&mut self, accepted: bool, now: f64) {
        let s = self.sys_id;
        let ControlState::Fallback {
            cause,
            since_s,
            requests,
            mode,
            ..
        } = self.state
        else {
            return;
        };
        if accepted {
            tracing::info!(
                sys_id = s,
                ?cause,
                after_s = now - since_s,
                "vehicle {s}: guided mode regained {:.1} s after it was lost; commanded again",
                now - since_s
            );
            self.state = ControlState::Owned;
        } else if requests >= self.policy.attempts {
            tracing::warn!(sys_id = s, requests, "vehicle {s}: guided mode not regained after {requests} requests; left uncontrolled");
            self.state = ControlState::GaveUp { cause, since_s };
        } else {
            let wait = self.policy.backoff_after(requests);
            tracing::info!(
                sys_id = s,
                wait_s = wait,
                "vehicle {s}: guided mode not regained; next request in {wait} s"
            );
            self.state = ControlState::Fallback {
                cause,
                since_s,
                requests,
                next_at_s: now + wait,
                in_flight: false,
                mode,
            };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GUIDED: u32 = 2;
    const CRUISE: u32 = 1;

    fn owned() -> Ownership {
        let mut o = Ownership::new(3);
        o.on_mode(false, CRUISE, 0.0);
        o.claim(Some(true), Reacquire::default(), 0.5);
        o.on_mode(true, GUIDED, 1.0);
        assert_eq!(o.state(), ControlState::Owned);
        o
    }

    #[test]
    fn a_mode_change_on_a_healthy_link_is_never_fought() {
        let mut o = owned();
        o.on_mode(false, CRUISE, 10.0);
        assert!(!o.state().streams() && !o.state().controlled());
        for t in 0..200 {
            assert!(!o.poll(true, 10.0 + t as f64 * 0.1), "no request, ever");
        }
        assert!(matches!(
            o.state(),
            ControlState::Released { mode: CRUISE, .. }
        ));
        o.on_mode(false, CRUISE, 40.0);
        assert!(matches!(o.state(), ControlState::Released { .. }));
        // Someone else puts it back in guided mode: it rejoins.
        o.on_mode(true, GUIDED, 50.0);
        assert_eq!(o.state(), ControlState::Owned);
    }

    #[test]
    fn link_loss_then_fallback_is_reacquired_with_backoff() {
        let mut o = owned();
        o.on_stale(5.0);
        assert!(!o.state().streams());
        assert!(!o.poll(false, 6.0));
        o.on_mode(false, CRUISE, 9.0);
        assert!(matches!(
            o.state(),
            ControlState::Fallback {
                cause: Cause::LinkLoss,
                ..
            }
        ));
        assert!(!o.poll(false, 9.0), "not while unheard");
        assert!(o.poll(true, 9.0));
        assert!(!o.poll(true, 9.1), "one request at a time");
        o.on_request_done(false, 10.0);
        assert!(!o.poll(true, 10.9));
        assert!(o.poll(true, 11.0), "1 s backoff");
        o.on_request_done(false, 11.5);
        assert!(!o.poll(true, 13.4));
        assert!(o.poll(true, 13.5), "then 2 s");
        o.on_request_done(true, 13.6);
        assert_eq!(o.state(), ControlState::Owned);
        // Handed back: its mode change to the hand-back mode is nobody's concern.
        o.release();
        o.on_mode(false, CRUISE, 20.0);
        assert_eq!(o.state(), ControlState::Unclaimed);
        assert!(!o.poll(true, 30.0));
        assert_eq!(Reacquire::default().backoff_after(10), 8.0, "bounded");
    }

    #[test]
    fn a_reboot_explains_a_mode_change_and_requests_are_bounded() {
        let mut o = owned();
        // Heartbeat in the boot mode first, the reboot seen in telemetry just after.
        o.on_mode(false, CRUISE, 20.0);
        o.on_reboot(20.2);
        assert!(matches!(
            o.state(),
            ControlState::Fallback {
                cause: Cause::Reboot,
                ..
            }
        ));
        let mut t = 20.2;
        let mut requests = 0;
        while t < 200.0 {
            if o.poll(true, t) {
                requests += 1;
                o.on_request_done(false, t);
            }
            t += 0.1;
        }
        assert_eq!(requests, 8);
        assert!(matches!(
            o.state(),
            ControlState::GaveUp {
                cause: Cause::Reboot,
                ..
            }
        ));
        // Reboot detected before the heartbeat.
        let mut o = owned();
        o.on_reboot(30.0);
        o.on_mode(false, CRUISE, 30.5);
        assert!(matches!(
            o.state(),
            ControlState::Fallback {
                cause: Cause::Reboot,
                ..
            }
        ));
        // Someone moves it from its fallback mode: theirs.
        o.on_mode(false, 7, 33.0);
        assert!(matches!(o.state(), ControlState::Released { mode: 7, .. }));
    }

    #[test]
    fn reacquire_off_leaves_it_alone_and_unclaimed_streams() {
        let mut o = Ownership::new(1);
        assert!(o.state().streams());
        o.on_mode(false, CRUISE, 0.0);
        assert_eq!(o.state(), ControlState::Unclaimed);
        o.claim(Some(true), Reacquire::NEVER, 0.0);
        o.on_stale(1.0);
        o.on_mode(false, CRUISE, 3.0);
        assert!(matches!(
            o.state(),
            ControlState::GaveUp {
                cause: Cause::LinkLoss,
                ..
            }
        ));
        assert!(!o.poll(true, 10.0));
        let mut a = Ownership::new(2);
        a.claim(None, Reacquire::default(), 0.0);
        assert!(a.state().streams());
        a.on_mode(true, GUIDED, 1.0);
        assert_eq!(a.state(), ControlState::Owned);
        // Stale, then heard again still in guided mode: commanded again at once.
        a.on_stale(2.0);
        a.on_mode(true, GUIDED, 3.0);
        assert_eq!(a.state(), ControlState::Owned);
        // Taken without asking for guided mode: never asks after a fallback either.
        a.on_stale(4.0);
        a.on_mode(false, CRUISE, 5.0);
        assert!(matches!(a.state(), ControlState::GaveUp { .. }));
        assert!(!a.poll(true, 6.0));
    }
}
