//! The link runtime: sockets, tasks and routing. [`Links`] opens one transport per distinct
//! connection string, feeds every decoded frame and timer tick to the protocol state machine
//! ([`super::protocol`], the one owner of the vehicles' state, behind one lock), and routes what
//! it returns: frames to the link tasks, events to the controller, command results to whoever
//! waits for them. No protocol decisions are made here.

use std::collections::HashMap;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, RwLock};
use std::time::Duration;

use mavlink::dialects::common::MavCmd;
use tokio::sync::{mpsc, oneshot};
use tokio::task::JoinHandle;

use super::clock::MissionClock;
use super::config::{LinkConfig, Profile, VehicleLink};
use super::conn::Connection;
use super::error::LinkError;
use super::events::{LinkEvent, VehicleHealth};
use super::framing::{Decoded, Encoder, Signing};
use super::mode::{do_set_mode_params, ModeRequest};
use super::protocol::{CommandId, Output, Protocol};
use super::tlog::Tlog;
use super::transport::{self, Inbound, LinkCtx, Outgoing};
use crate::frames::TangentPlane;
use crate::vehicle::{Setpoint, SysId};

/// The companion's component id: MAV_COMP_ID_ONBOARD_COMPUTER.
pub const COMPANION_COMPONENT_ID: u8 = 191;
/// Capacity of the event channel.
pub const EVENT_QUEUE: usize = 4096;

/// What the link tasks, the timers and the [`Links`] handle share. Lock order: `protocol` and
/// `routes` are never held together (outputs are routed after the protocol's lock is released).
struct Inner {
    clock: MissionClock,
    order: Vec<SysId>,
    profiles: Vec<(SysId, Profile)>,
    /// The one owner of the protocol state, and who waits for which command.
    protocol: Mutex<Owned>,
    /// One sender per link; cleared on close so the link tasks flush and end.
    routes: RwLock<Vec<mpsc::UnboundedSender<Outgoing>>>,
    events: mpsc::Sender<LinkEvent>,
    dropped_events: AtomicU64,
}

type Waiter = oneshot::Sender<Result<(), LinkError>>;

struct Owned {
    protocol: Protocol,
    waiters: HashMap<CommandId, Waiter>,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    match m.lock() {
        Ok(g) => g,
        Err(p) => p.into_inner(),
    }
}

impl Inner {
    /// Run `f` on the protocol at the mission time now, then route what it returned.
    fn with<R>(&self, f: impl FnOnce(&mut Owned, f64, &mut Vec<Output>) -> R) -> R {
        let now = self.clock.now_s();
        let mut out = Vec::new();
        let (r, routed) = {
            let mut owned = lock(&self.protocol);
            let r = f(&mut owned, now, &mut out);
            let routed: Vec<(Output, Option<Waiter>)> = out
                .into_iter()
                .map(|o| {
                    let w = match &o {
                        Output::CommandDone { id, .. } => owned.waiters.remove(id),
                        _ => None,
                    };
                    (o, w)
                })
                .collect();
            (r, routed)
        };
        for (o, waiter) in routed {
            match o {
                Output::Send { link, out } => self.send(link, *out),
                Output::Event(ev) => self.emit(ev),
                Output::CommandDone { result, .. } => {
                    if let Some(w) = waiter {
                        let _ = w.send(result);
                    }
                }
            }
        }
        r
    }

    fn emit(&self, ev: LinkEvent) {
        if let Err(mpsc::error::TrySendError::Full(_)) = self.events.try_send(ev) {
            let n = self.dropped_events.fetch_add(1, Ordering::Relaxed) + 1;
            if n == 1 || n.is_power_of_two() {
                tracing::warn!(
                    dropped = n,
                    "link event queue full: the controller is not draining events"
                );
            }
        }
    }

    fn send(&self, link: usize, out: Outgoing) {
        let routes = match self.routes.read() {
            Ok(g) => g,
            Err(p) => p.into_inner(),
        };
        if let Some(tx) = routes.get(link) {
            let _ = tx.send(out);
        }
    }
}

struct Core(Arc<Inner>);

impl Inbound for Core {
    fn on_decoded(&self, link: usize, name: &str, d: &Decoded) -> bool {
        self.0.with(|o, now, out| match d {
            Decoded::Frame(f) => {
                // The protocol reports every frame it refuses as a `Rejected` event.
                let before = out.len();
                o.protocol.on_frame(link, name, f, now, out);
                !out[before..]
                    .iter()
                    .any(|x| matches!(x, Output::Event(LinkEvent::Rejected { .. })))
            }
            Decoded::Discard(d) => {
                o.protocol.on_discard(name, d, now, out);
                false
            }
        })
    }
}

/// Answers for a vehicle's health (and staleness, by the link's one definition) from any task.
#[derive(Clone)]
pub struct HealthProbe(Arc<Inner>);

impl HealthProbe {
    /// As [`Links::health`].
    pub fn health(&self, sys_id: SysId) -> Option<VehicleHealth> {
        let now = self.0.clock.now_s();
        lock(&self.0.protocol).protocol.health(sys_id, now)
    }
}

/// The open links to every configured vehicle.
pub struct Links {
    inner: Arc<Inner>,
    link_names: Vec<String>,
    local_addrs: Vec<Option<SocketAddr>>,
    link_tasks: Vec<JoinHandle<()>>,
    timers: Vec<JoinHandle<()>>,
    tlog: Option<Arc<Tlog>>,
}

impl Links {
    /// Validate the config, open one link per distinct connection string (vehicles with the
    /// same string share it), start heartbeats and setpoint streaming. Must be called inside a
    /// tokio runtime. Returns the links and the event receiver.
    pub async fn open(
        cfg: &LinkConfig,
        vehicles: &[VehicleLink],
        clock: MissionClock,
        tlog: Option<PathBuf>,
    ) -> Result<(Links, mpsc::Receiver<LinkEvent>), LinkError> {
        cfg.validate(vehicles)?;
        let (link_names, routed) = group_by_connection(vehicles);
        let conns = link_names
            .iter()
            .map(|n| n.parse::<Connection>())
            .collect::<Result<Vec<_>, _>>()?;
        let tlog = match tlog {
            Some(p) => Some(Arc::new(Tlog::create(&p)?)),
            None => None,
        };
        let (ev_tx, ev_rx) = mpsc::channel(EVENT_QUEUE);
        let (txs, rxs): (Vec<_>, Vec<_>) = conns.iter().map(|_| mpsc::unbounded_channel()).unzip();
        let protocol = Protocol::new(cfg, &routed, conns.len(), clock.time_scale());
        let inner = Arc::new(Inner {
            clock,
            order: vehicles.iter().map(|v| v.sys_id).collect(),
            profiles: vehicles.iter().map(|v| (v.sys_id, v.profile)).collect(),
            protocol: Mutex::new(Owned {
                protocol,
                waiters: HashMap::new(),
            }),
            routes: RwLock::new(txs),
            events: ev_tx,
            dropped_events: AtomicU64::new(0),
        });
        let mut links = Links {
            inner: Arc::clone(&inner),
            link_names: link_names.clone(),
            local_addrs: Vec::new(),
            link_tasks: Vec::new(),
            timers: Vec::new(),
            tlog: tlog.clone(),
        };
        let key = match &cfg.signing {
            Some(sg) => Some((*sg.secret_key()?.expose(), sg.link_id, sg.allow_unsigned_in)),
            None => None,
        };
        for (i, (conn, rx)) in conns.into_iter().zip(rxs).enumerate() {
            // One signing state per link: replay protection is per stream.
            let signing = key.map(|(k, id, allow)| Arc::new(Signing::new(k, id, allow)));
            let ctx = LinkCtx {
                index: i,
                name: link_names[i].clone(),
                encoder: Encoder::new(cfg.companion_sys_id, COMPANION_COMPONENT_ID)
                    .with_signing(signing.clone()),
                inbound: Arc::new(Core(Arc::clone(&inner))),
                tlog: tlog.clone(),
                signing,
            };
            // On error `links` is dropped, which aborts the links opened so far.
            let (task, local) = transport::spawn(conn, ctx, rx).await?;
            tracing::info!(link = %link_names[i], local = ?local, "link open");
            links.link_tasks.push(task);
            links.local_addrs.push(local);
        }
        links
            .timers
            .push(every(&inner, 1.0 / cfg.heartbeat_rate_hz, |p, _, out| {
                p.heartbeat(out)
            }));
        links
            .timers
            .push(every(&inner, 1.0 / cfg.setpoint_rate_hz, |p, now, out| {
                p.tick(now, out)
            }));
        Ok((links, ev_rx))
    }

    /// The mission clock the links run on.
    pub fn clock(&self) -> MissionClock {
        self.inner.clock
    }

    /// The configured vehicles' system ids, in config order.
    pub fn vehicles(&self) -> &[SysId] {
        &self.inner.order
    }

    /// The shared frame's origin, once known (configured, or the reference vehicle's first fix).
    pub fn origin(&self) -> Option<TangentPlane> {
        lock(&self.inner.protocol).protocol.origin()
    }

    /// The local socket address of a link (by its connection string), e.g. to learn the port of
    /// `udpin:127.0.0.1:0` or `tcpin:127.0.0.1:0`. `None` for TCP client and serial links or an
    /// unknown string.
    pub fn local_addr(&self, connection: &str) -> Option<SocketAddr> {
        let i = self
            .link_names
            .iter()
            .position(|n| n == connection.trim())?;
        self.local_addrs.get(i).copied().flatten()
    }

    /// Stream `sp` to the vehicle from now on (clamped to its limits, warned if clamped; the
    /// first frame goes out at once if the vehicle is fresh). Returns the clamped setpoint.
    pub fn set_setpoint(&self, sys_id: SysId, sp: Setpoint) -> Result<Setpoint, LinkError> {
        self.inner
            .with(|o, now, out| o.protocol.set_setpoint(sys_id, sp, now, out))
    }

    /// The hand-back's last setpoint: streamed from now on like [`Links::set_setpoint`], and
    /// its first frame sent at once even if the vehicle is stale or out of guided mode.
    pub fn hand_back_setpoint(&self, sys_id: SysId, sp: Setpoint) -> Result<Setpoint, LinkError> {
        self.inner
            .with(|o, now, out| o.protocol.hand_back_setpoint(sys_id, sp, now, out))
    }

    /// Stop streaming to the vehicle (it gets no more setpoints until the next `set_setpoint`).
    pub fn stop(&self, sys_id: SysId) {
        lock(&self.inner.protocol).protocol.stop(Some(sys_id));
    }

    /// Stop streaming to every vehicle.
    pub fn stop_all(&self) {
        lock(&self.inner.protocol).protocol.stop(None);
    }

    /// Ask the vehicle for a mode with the profile's MAV_CMD_DO_SET_MODE and wait for the
    /// COMMAND_ACK (retrying `command_attempts` times, `command_ack_timeout_s` each).
    pub async fn set_mode(&self, sys_id: SysId, mode: ModeRequest) -> Result<(), LinkError> {
        let profile = self
            .profile(sys_id)
            .ok_or(LinkError::UnknownVehicle(sys_id))?;
        let (p1, p2, p3) = do_set_mode_params(sys_id, profile, &mode)?;
        let params = [p1, p2, p3, 0.0, 0.0, 0.0, 0.0];
        let (tx, rx) = oneshot::channel();
        // The waiter is registered under the same lock that starts the command, so its answer
        // (routed under that lock too) cannot be missed.
        let started = self.inner.with(|o, now, out| {
            let id = o
                .protocol
                .command(sys_id, MavCmd::MAV_CMD_DO_SET_MODE, params, now, out)?;
            o.waiters.insert(id, tx);
            Ok::<_, LinkError>(())
        });
        let r = match started {
            Ok(()) => rx.await.unwrap_or(Err(LinkError::Closed)),
            Err(e) => Err(e),
        };
        match &r {
            Ok(()) => tracing::info!(sys_id, ?mode, "vehicle {sys_id}: mode change accepted"),
            Err(e) => {
                tracing::warn!(sys_id, ?mode, error = %e, "vehicle {sys_id}: mode change failed")
            }
        }
        r
    }

    /// The run takes the vehicle (see [`super::ownership`]): `guided` is the result of our
    /// request for guided mode (`None`: none was made); `reacquire` how to ask again after a
    /// fallback.
    pub fn claim(
        &self,
        sys_id: SysId,
        guided: Option<bool>,
        reacquire: super::ownership::Reacquire,
    ) -> Result<(), LinkError> {
        self.inner
            .with(|o, now, _| o.protocol.claim(sys_id, guided, reacquire, now))
    }

    /// The configured profile of `sys_id`.
    pub fn profile(&self, sys_id: SysId) -> Option<Profile> {
        self.inner
            .profiles
            .iter()
            .find(|(s, _)| *s == sys_id)
            .map(|(_, p)| *p)
    }

    /// Health and statistics of a vehicle (staleness computed now), with its latest telemetry
    /// and the setpoint being streamed: everything the controller needs of it, in one lock.
    pub fn health(&self, sys_id: SysId) -> Option<VehicleHealth> {
        let now = self.inner.clock.now_s();
        lock(&self.inner.protocol).protocol.health(sys_id, now)
    }

    /// True if the vehicle has no accepted telemetry within `telemetry_timeout_s` (or is
    /// unknown).
    pub fn is_stale(&self, sys_id: SysId) -> bool {
        let now = self.inner.clock.now_s();
        lock(&self.inner.protocol).protocol.is_stale(sys_id, now)
    }

    /// A handle that answers [`Links::health`] from another task.
    pub fn health_probe(&self) -> HealthProbe {
        HealthProbe(Arc::clone(&self.inner))
    }

    /// Stop heartbeats and streaming, send what is queued, close every link and flush the tlog.
    pub async fn close(mut self) -> Result<(), LinkError> {
        for t in self.timers.drain(..) {
            t.abort();
        }
        match self.inner.routes.write() {
            Ok(mut g) => g.clear(),
            Err(p) => p.into_inner().clear(),
        }
        for t in self.link_tasks.drain(..) {
            let abort = t.abort_handle();
            if tokio::time::timeout(Duration::from_secs(1), t)
                .await
                .is_err()
            {
                abort.abort();
            }
        }
        match &self.tlog {
            Some(t) => t.flush(),
            None => Ok(()),
        }
    }
}

/// One link per distinct connection string (names in first-seen order), and each vehicle with
/// the index of its link.
fn group_by_connection(vehicles: &[VehicleLink]) -> (Vec<String>, Vec<(VehicleLink, usize)>) {
    let mut names: Vec<String> = Vec::new();
    let mut routed = Vec::new();
    for v in vehicles {
        let key = v.connection.trim().to_string();
        let idx = match names.iter().position(|n| *n == key) {
            Some(i) => i,
            None => {
                names.push(key);
                names.len() - 1
            }
        };
        routed.push((v.clone(), idx));
    }
    (names, routed)
}

/// A task running `f` on the protocol every `period_s` mission seconds.
fn every(
    inner: &Arc<Inner>,
    period_s: f64,
    f: fn(&mut Protocol, f64, &mut Vec<Output>),
) -> JoinHandle<()> {
    let inner = Arc::clone(inner);
    let period = inner.clock.wall_duration(period_s);
    tokio::spawn(async move {
        let mut t = tokio::time::interval(period.max(Duration::from_micros(100)));
        t.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        loop {
            t.tick().await;
            inner.with(|o, now, out| f(&mut o.protocol, now, out));
        }
    })
}

impl Drop for Links {
    fn drop(&mut self) {
        for t in self.timers.iter().chain(self.link_tasks.iter()) {
            t.abort();
        }
        if let Some(t) = &self.tlog {
            let _ = t.flush();
        }
    }
}
