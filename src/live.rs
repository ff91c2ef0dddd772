//! The fleet as the companion sees it over the links: the driver's view of each vehicle (its
//! latest telemetry, staleness and streamed setpoint, all read from the link in one call), the
//! trajectory samples for the record (into the [`Recorder`]), flying the driver's commands, and a
//! task that logs the link's events. Not the loop: that is [`crate::companion`] over
//! [`crate::driver`]. The vehicles' state is the link's; this keeps no copy of it.

use std::sync::{Arc, Mutex};

use tracing::{info, warn};

use crate::driver::Commands;
use crate::horizon::VehicleView;
use crate::link::{
    ControlState, LinkError, LinkEvent, Links, MissionClock, ModeRequest, Reacquire,
};
use crate::model::Control;
use crate::record::{HorizonRecord, Sample};
use crate::recorder::Recorder;
use crate::vehicle::SysId;

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

/// The links, and what has been heard on them.
pub struct LiveFleet {
    links: Links,
    clock: MissionClock,
    sys: Vec<SysId>,
    trim: Control,
    /// The run record as it is made (samples from the sampler task, horizons from the loop).
    recorder: Arc<Mutex<Recorder>>,
    tasks: Vec<tokio::task::JoinHandle<()>>,
    /// A vehicle flown by its own autopilot (an autonomous leader): never commanded.
    alone: Option<SysId>,
}

impl LiveFleet {
    /// Start draining `events` and sampling the fleet into `recorder` every `sample_every_s`
    /// mission seconds.
    pub fn new(
        links: Links,
        events: tokio::sync::mpsc::Receiver<LinkEvent>,
        sys: Vec<SysId>,
        trim: Control,
        sample_every_s: f64,
        recorder: Recorder,
    ) -> Self {
        let clock = links.clock();
        let mut fleet = Self {
            links,
            clock,
            sys,
            trim,
            recorder: Arc::new(Mutex::new(recorder)),
            tasks: Vec::new(),
            alone: None,
        };
        fleet.tasks.push(tokio::spawn(log_events(events)));
        fleet
            .tasks
            .push(tokio::spawn(fleet.sampler_task(sample_every_s)));
        fleet
    }

    /// The links' mission clock.
    pub fn clock(&self) -> MissionClock {
        self.clock
    }

    pub fn sys_ids(&self) -> &[SysId] {
        &self.sys
    }

    /// How many vehicles have reported at least once.
    pub fn heard(&self) -> usize {
        self.sys
            .iter()
            .filter(|&&s| self.links.health(s).is_some_and(|h| h.telemetry.is_some()))
            .count()
    }

    /// What the driver knows of every vehicle now.
    pub fn views(&self) -> Vec<VehicleView> {
        self.sys
            .iter()
            .map(|&s| {
                let health = self.links.health(s);
                let profile = self.links.profile(s).unwrap_or_default();
                VehicleView {
                    telemetry: health.and_then(|h| h.telemetry),
                    stale: health.is_none_or(|h| h.stale),
                    flying: health.and_then(|h| h.setpoint).unwrap_or(self.trim),
                    controlled: health.is_none_or(|h| h.control.controlled()),
                    latency_s: health.map_or(0.0, |h| h.latency_s),
                    overdue_s: health.map_or(0.0, |h| h.overdue_s),
                    setpoint_hold_s: profile.setpoint_hold_s(),
                    fallback_rolls_frac: profile.fallback_rolls_frac(),
                }
            })
            .collect()
    }

    /// Never command `sys` (no setpoints, no mode changes): its own autopilot flies it.
    pub fn leaving_alone(mut self, sys: Option<SysId>) -> Self {
        self.alone = sys;
        self
    }

    /// The vehicles this fleet commands.
    fn commanded(&self) -> impl Iterator<Item = SysId> + '_ {
        self.sys.iter().copied().filter(|s| Some(*s) != self.alone)
    }

    /// Stream wings-level trim to every vehicle.
    pub fn stream_trim(&self) -> Result<(), LinkError> {
        for s in self.commanded() {
            self.links.set_setpoint(s, self.trim)?;
        }
        Ok(())
    }

    /// Ask every vehicle in `to` for `mode` at once, warning about those that refuse; whether
    /// each accepted.
    async fn set_modes_of(&self, to: &[SysId], mode: ModeRequest) -> Vec<(SysId, bool)> {
        let asks = to.iter().map(|&s| {
            let mode = mode.clone();
            async move {
                let r = self.links.set_mode(s, mode.clone()).await;
                if let Err(e) = &r {
                    warn!(sys_id = s, "vehicle {s}: mode {mode:?} not set: {e}");
                }
                (s, r.is_ok())
            }
        });
        join_all(asks.collect()).await
    }

    /// Ask every commanded vehicle for `mode`, one after the other, warning about those that
    /// refuse; whether each accepted.
    pub async fn set_modes(&self, mode: ModeRequest) -> Vec<(SysId, bool)> {
        let mut accepted = Vec::new();
        for s in self.commanded() {
            let r = self.links.set_mode(s, mode.clone()).await;
            if let Err(e) = &r {
                warn!(sys_id = s, "vehicle {s}: mode {mode:?} not set: {e}");
            }
            accepted.push((s, r.is_ok()));
        }
        accepted
    }

    /// The run takes the commanded vehicles: `guided` the results of our request for guided
    /// mode (`None`: none made); `reacquire` how to ask again after a fallback.
    pub fn claim(&self, guided: Option<&[(SysId, bool)]>, reacquire: Reacquire) {
        for s in self.commanded() {
            let ok = guided.map(|g| g.iter().any(|&(x, ok)| x == s && ok));
            if let Err(e) = self.links.claim(s, ok, reacquire) {
                warn!(sys_id = s, "vehicle {s}: not claimed: {e}");
            }
        }
    }

    /// Fly `c`: stop streaming to the vehicles left out, then each step's setpoints at its time.
    pub async fn fly(&self, c: &Commands) {
        for &i in &c.excluded {
            self.links.stop(self.sys[i]);
        }
        for (j, step) in c.controls.iter().enumerate() {
            self.clock
                .sleep_until(c.apply_at_s + j as f64 * c.step_s)
                .await;
            for (i, u) in step.iter().enumerate() {
                let Some(u) = u else { continue };
                let s = self.sys[i];
                if let Err(e) = self.links.set_setpoint(s, *u) {
                    warn!(sys_id = s, "vehicle {s}: setpoint not sent: {e}");
                }
            }
        }
    }

    /// A last wings-level trim setpoint to every vehicle we hold (stale ones too: their link
    /// may still carry it), flown for one setpoint period, then no more streaming (and
    /// `handback` mode if given, asked of all of them at once). A vehicle someone else took is
    /// left alone.
    pub async fn hand_back(&self, setpoint_rate_hz: f64, handback: Option<ModeRequest>) {
        let ours: Vec<SysId> = self
            .commanded()
            .filter(|&s| {
                let c = self.links.health(s).map(|h| h.control);
                !matches!(c, Some(ControlState::Released { .. }))
            })
            .collect();
        for &s in &ours {
            if let Err(e) = self.links.hand_back_setpoint(s, self.trim) {
                warn!(sys_id = s, "vehicle {s}: last setpoint not sent: {e}");
            }
        }
        self.clock.sleep(1.0 / setpoint_rate_hz).await;
        self.links.stop_all();
        if let Some(mode) = handback {
            self.set_modes_of(&ours, mode).await;
        }
    }

    /// Add a closed horizon to the record.
    pub fn record(&self, h: &HorizonRecord) -> std::io::Result<()> {
        lock(&self.recorder).horizon(h)
    }

    /// Stop the tasks, close the links; the record made so far.
    pub async fn close(mut self) -> Result<Recorder, LinkError> {
        for t in self.tasks.drain(..) {
            t.abort();
        }
        self.links.close().await?;
        Ok(std::mem::replace(
            &mut *lock(&self.recorder),
            Recorder::discard(),
        ))
    }

    /// Every `every_s`: the fresh vehicles' latest states (the link decides what is fresh).
    fn sampler_task(&self, every_s: f64) -> impl std::future::Future<Output = ()> + Send {
        let (clock, recorder) = (self.clock, Arc::clone(&self.recorder));
        let (probe, sys) = (self.links.health_probe(), self.sys.clone());
        async move {
            let mut t = clock.now_s();
            loop {
                t += every_s;
                clock.sleep_until(t).await;
                let states = sys
                    .iter()
                    .map(|&s| {
                        let h = probe.health(s).filter(|h| !h.stale)?;
                        h.telemetry.map(|t| t.state)
                    })
                    .collect();
                let sample = Sample {
                    t_s: clock.now_s(),
                    states,
                };
                if let Err(e) = lock(&recorder).sample(sample) {
                    warn!("trajectory sample not recorded: {e}");
                }
            }
        }
    }
}

/// Log the link's events (rejections were logged by the link itself); the vehicles' state is
/// read from the link, not from here.
async fn log_events(mut events: tokio::sync::mpsc::Receiver<LinkEvent>) {
    while let Some(ev) = events.recv().await {
        match ev {
            LinkEvent::Connected { sys_id } => info!(sys_id, "vehicle {sys_id} connected"),
            LinkEvent::Stale { sys_id, .. } => warn!(
                sys_id,
                "vehicle {sys_id} lost: no telemetry; left out of the formation"
            ),
            LinkEvent::Rebooted { sys_id } => warn!(sys_id, "vehicle {sys_id} rebooted"),
            LinkEvent::Mode {
                sys_id,
                base_mode,
                custom_mode,
            } => info!(
                sys_id,
                base_mode,
                custom_mode,
                "vehicle {sys_id} mode base {base_mode} custom {custom_mode}"
            ),
            LinkEvent::Telemetry(_) | LinkEvent::Rejected { .. } => {}
        }
    }
}

/// Run `futures` concurrently; their outputs in order.
async fn join_all<F: std::future::Future>(futures: Vec<F>) -> Vec<F::Output> {
    let mut futures: Vec<_> = futures.into_iter().map(Box::pin).collect();
    let mut done: Vec<Option<F::Output>> = futures.iter().map(|_| None).collect();
    std::future::poll_fn(|cx| {
        let mut pending = false;
        for (f, d) in futures.iter_mut().zip(done.iter_mut()) {
            if d.is_none() {
                match f.as_mut().poll(cx) {
                    std::task::Poll::Ready(v) => *d = Some(v),
                    std::task::Poll::Pending => pending = true,
                }
            }
        }
        if pending {
            std::task::Poll::Pending
        } else {
            std::task::Poll::Ready(())
        }
    })
    .await;
    done.into_iter().flatten().collect()
}
