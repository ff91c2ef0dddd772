//! The link runtime: [`Links`] opens one transport per distinct connection string, sends the
//! companion's HEARTBEAT on every link, requests telemetry from each vehicle when it is first
//! heard, turns its telemetry into [`LinkEvent`]s, streams each vehicle's current setpoint at
//! `setpoint_rate_hz` (mission clock) while it is fresh, and runs DO_SET_MODE commands with
//! COMMAND_ACK, retries and timeouts.

use std::collections::HashMap;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, RwLock};
use std::time::Duration;

use mavlink::dialects::common::{
    MavAutopilot, MavCmd, MavMessage, MavModeFlag, MavResult, MavState, MavType, COMMAND_LONG_DATA,
    GLOBAL_POSITION_INT_DATA, HEARTBEAT_DATA,
};
use mavlink::Message;
use tokio::sync::{mpsc, oneshot};
use tokio::task::JoinHandle;

use super::clock::MissionClock;
use super::config::{LinkConfig, VehicleLink};
use super::conn::Connection;
use super::error::LinkError;
use super::events::{LinkEvent, VehicleHealth};
use super::framing::{Decoded, DiscardKind, Encoder, Frame, Signing};
use super::mode::{do_set_mode_params, ModeRequest};
use super::setpoint;
use super::telemetry::{check_position, Reject, Track, TrackLimits};
use super::tlog::Tlog;
use super::transport::{self, Inbound, LinkCtx, Outgoing};
use crate::frames::TangentPlane;
use crate::vehicle::{Setpoint, SysId};

/// The companion's component id: MAV_COMP_ID_ONBOARD_COMPUTER.
pub const COMPANION_COMPONENT_ID: u8 = 191;
/// Capacity of the event channel.
pub const EVENT_QUEUE: usize = 4096;

const MSG_ID_GLOBAL_POSITION_INT: u32 = 33;
const MSG_ID_ATTITUDE: u32 = 30;

#[derive(Default)]
struct VehicleState {
    health: VehicleHealth,
    track: Track,
}

/// Who waits for a COMMAND_ACK, by (system id, command id).
type AckWaiters = HashMap<(SysId, u32), Vec<oneshot::Sender<MavResult>>>;

struct Inner {
    cfg: LinkConfig,
    clock: MissionClock,
    vehicles: HashMap<SysId, (VehicleLink, usize)>,
    order: Vec<SysId>,
    reference: SysId,
    state: Mutex<HashMap<SysId, VehicleState>>,
    origin: Mutex<Option<TangentPlane>>,
    links: RwLock<Vec<mpsc::UnboundedSender<Outgoing>>>,
    events: mpsc::Sender<LinkEvent>,
    dropped_events: AtomicU64,
    acks: Mutex<AckWaiters>,
    /// Repeats of the same persistent condition, to thin out its warnings.
    repeats: Mutex<HashMap<(SysId, &'static str), u64>>,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    match m.lock() {
        Ok(g) => g,
        Err(p) => p.into_inner(),
    }
}

impl Inner {
    /// True for the 1st, 2nd, 4th, 8th... occurrence of a persistent condition (a stranger
    /// streaming, no origin yet): those are warned, the others logged at debug.
    fn should_warn(&self, sys_id: SysId, what: &'static str) -> bool {
        let mut r = lock(&self.repeats);
        let n = r.entry((sys_id, what)).or_insert(0);
        *n += 1;
        n.is_power_of_two()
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
        let links = match self.links.read() {
            Ok(g) => g,
            Err(p) => p.into_inner(),
        };
        if let Some(tx) = links.get(link) {
            let _ = tx.send(out);
        }
    }

    fn reject(&self, sys_id: SysId, r: &Reject) {
        if !r.benign {
            tracing::warn!(sys_id, field = r.field, value = %r.value, reason = %r.reason, "vehicle {sys_id}: telemetry rejected");
        } else {
            tracing::debug!(sys_id, field = r.field, reason = %r.reason, "vehicle {sys_id}: telemetry rejected");
        }
        if let Some(st) = lock(&self.state).get_mut(&sys_id) {
            st.health.rejected += 1;
        }
        self.emit(LinkEvent::Rejected {
            sys_id: Some(sys_id),
            reason: format!("vehicle {sys_id}: {r}"),
        });
    }

    fn is_stale(&self, h: &VehicleHealth, now: f64) -> bool {
        h.last_arrival_s
            .is_none_or(|a| now - a > self.cfg.telemetry_timeout_s)
    }

    fn on_frame(self: &Arc<Self>, link: usize, name: &str, f: &Frame) {
        if f.sys_id == self.cfg.companion_sys_id {
            return;
        }
        let is_telemetry = matches!(
            f.msg,
            MavMessage::GLOBAL_POSITION_INT(_) | MavMessage::ATTITUDE(_)
        );
        let Some((v, vlink)) = self.vehicles.get(&f.sys_id) else {
            if is_telemetry {
                // Warned on the 1st, 2nd, 4th, 8th... frame: a stranger streaming at 10 Hz must
                // not drown the log.
                if self.should_warn(f.sys_id, "unknown") {
                    tracing::warn!(
                        sys_id = f.sys_id,
                        link = name,
                        field = "system_id",
                        value = f.sys_id,
                        "telemetry from unknown system id {} rejected",
                        f.sys_id
                    );
                }
                self.emit(LinkEvent::Rejected {
                    sys_id: Some(f.sys_id),
                    reason: format!(
                        "link {name}: {} from unknown system id {}",
                        f.msg.message_name(),
                        f.sys_id
                    ),
                });
            }
            return;
        };
        if *vlink != link {
            tracing::debug!(
                sys_id = f.sys_id,
                link = name,
                "frame from a vehicle configured on another link ignored"
            );
            return;
        }
        if f.comp_id != v.component_id {
            tracing::trace!(
                sys_id = f.sys_id,
                comp_id = f.comp_id,
                "frame from another component ignored"
            );
            return;
        }
        if let Some(st) = lock(&self.state).get_mut(&f.sys_id) {
            st.health.frames_received += 1;
        }
        match &f.msg {
            MavMessage::HEARTBEAT(hb) => self.on_heartbeat(f.sys_id, hb),
            MavMessage::GLOBAL_POSITION_INT(gp) => self.on_position(f.sys_id, gp),
            MavMessage::ATTITUDE(att) => {
                let now = self.clock.now_s();
                let r = lock(&self.state)
                    .get_mut(&f.sys_id)
                    .map(|st| st.track.on_attitude(att, now));
                match r {
                    Some(Err(r)) => self.reject(f.sys_id, &r),
                    Some(Ok(true)) => self.on_reboot(f.sys_id),
                    _ => {}
                }
            }
            MavMessage::COMMAND_ACK(ack) => {
                let waiters = lock(&self.acks).remove(&(f.sys_id, ack.command as u32));
                for w in waiters.into_iter().flatten() {
                    let _ = w.send(ack.result);
                }
            }
            _ => {}
        }
    }

    fn on_reboot(&self, sys_id: SysId) {
        tracing::warn!(
            sys_id,
            "vehicle {sys_id} rebooted (time_boot_ms went backwards); track reset"
        );
        if let Some(st) = lock(&self.state).get_mut(&sys_id) {
            st.health.connected = false;
        }
        self.emit(LinkEvent::Rebooted { sys_id });
    }

    fn on_heartbeat(self: &Arc<Self>, sys_id: SysId, hb: &HEARTBEAT_DATA) {
        let mode = (hb.base_mode.bits(), hb.custom_mode);
        let (first, changed) = {
            let mut st = lock(&self.state);
            let Some(st) = st.get_mut(&sys_id) else {
                return;
            };
            let first = !st.health.connected;
            st.health.connected = true;
            let changed = st.health.mode != Some(mode);
            st.health.mode = Some(mode);
            (first, changed)
        };
        if changed {
            tracing::info!(
                sys_id,
                base_mode = mode.0,
                custom_mode = mode.1,
                "vehicle {sys_id} mode"
            );
            self.emit(LinkEvent::Mode {
                sys_id,
                base_mode: mode.0,
                custom_mode: mode.1,
            });
        }
        if first {
            tracing::info!(sys_id, "vehicle {sys_id} connected; requesting telemetry");
            self.emit(LinkEvent::Connected { sys_id });
            let me = Arc::clone(self);
            tokio::spawn(async move { me.request_telemetry(sys_id).await });
        }
    }

    async fn request_telemetry(self: Arc<Self>, sys_id: SysId) {
        let rates = self.cfg.telemetry_rates_hz;
        for (name, id, hz) in [
            (
                "GLOBAL_POSITION_INT",
                MSG_ID_GLOBAL_POSITION_INT,
                rates.global_position_int_hz,
            ),
            ("ATTITUDE", MSG_ID_ATTITUDE, rates.attitude_hz),
        ] {
            let interval_us = (1e6 / hz) as f32;
            let params = [id as f32, interval_us, 0.0, 0.0, 0.0, 0.0, 0.0];
            match self
                .command(sys_id, MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, params)
                .await
            {
                Ok(()) => tracing::debug!(sys_id, message = name, hz, "message interval accepted"),
                Err(e) => tracing::warn!(sys_id, message = name, hz, error = %e,
                    "vehicle {sys_id}: telemetry request for {name} failed"),
            }
        }
    }

    fn on_position(&self, sys_id: SysId, gp: &GLOBAL_POSITION_INT_DATA) {
        let now = self.clock.now_s();
        let ll = match check_position(gp) {
            Ok(ll) => ll,
            Err(r) => return self.reject(sys_id, &r),
        };
        let plane = {
            let mut o = lock(&self.origin);
            match *o {
                Some(p) => p,
                None if sys_id == self.reference => {
                    let p = TangentPlane::new(ll.0, ll.1);
                    tracing::info!(
                        sys_id,
                        lat_deg = ll.0,
                        lon_deg = ll.1,
                        "origin set from the reference vehicle's first fix"
                    );
                    *o = Some(p);
                    p
                }
                None => {
                    // Not bad input: the fix came before the origin was known.
                    let r = Reject {
                        benign: true,
                        field: "origin",
                        value: "unset".into(),
                        reason: format!(
                            "waiting for the first fix of reference vehicle {}",
                            self.reference
                        ),
                    };
                    drop(o);
                    return self.reject(sys_id, &r);
                }
            }
        };
        let limits = TrackLimits {
            min_course_speed_mps: self.cfg.min_course_speed_mps,
            max_speed_mps: self.cfg.max_speed_mps,
        };
        let r = {
            let mut st = lock(&self.state);
            let Some(st) = st.get_mut(&sys_id) else {
                return;
            };
            let r = st
                .track
                .on_global_position(sys_id, gp, ll, &plane, limits, now);
            if let Ok((tel, _)) = &r {
                let h = &mut st.health;
                h.last_telemetry_s = Some(tel.time_s);
                h.last_arrival_s = Some(now);
                h.telemetry_accepted += 1;
                if h.stale && h.telemetry_accepted > 1 {
                    tracing::info!(sys_id, "vehicle {sys_id}: telemetry resumed");
                }
                h.stale = false;
            }
            r
        };
        match r {
            Ok((tel, rebooted)) => {
                if rebooted {
                    self.on_reboot(sys_id);
                }
                self.emit(LinkEvent::Telemetry(tel));
            }
            Err(r) => self.reject(sys_id, &r),
        }
    }

    /// Send COMMAND_LONG and wait for its COMMAND_ACK, retrying.
    async fn command(&self, sys_id: SysId, cmd: MavCmd, p: [f32; 7]) -> Result<(), LinkError> {
        let (v, link) = self
            .vehicles
            .get(&sys_id)
            .ok_or(LinkError::UnknownVehicle(sys_id))?;
        let timeout = Duration::from_secs_f64(self.cfg.command_ack_timeout_s);
        let attempts = self.cfg.command_attempts;
        for attempt in 0..attempts {
            let (tx, rx) = oneshot::channel();
            lock(&self.acks)
                .entry((sys_id, cmd as u32))
                .or_default()
                .push(tx);
            self.send(
                *link,
                Outgoing {
                    target: Some(sys_id),
                    msg: MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
                        param1: p[0],
                        param2: p[1],
                        param3: p[2],
                        param4: p[3],
                        param5: p[4],
                        param6: p[5],
                        param7: p[6],
                        command: cmd,
                        target_system: sys_id,
                        target_component: v.component_id,
                        confirmation: attempt.min(255) as u8,
                    }),
                },
            );
            match tokio::time::timeout(timeout, rx).await {
                Ok(Ok(MavResult::MAV_RESULT_ACCEPTED)) => return Ok(()),
                Ok(Ok(MavResult::MAV_RESULT_IN_PROGRESS)) => continue,
                Ok(Ok(other)) => {
                    return Err(LinkError::CommandRefused {
                        sys_id,
                        command: format!("{cmd:?}"),
                        result: format!("{other:?}"),
                    })
                }
                Ok(Err(_)) | Err(_) => {
                    tracing::debug!(sys_id, command = ?cmd, attempt, "no COMMAND_ACK yet");
                }
            }
        }
        Err(LinkError::CommandTimeout {
            sys_id,
            command: format!("{cmd:?}"),
            attempts,
        })
    }

    fn heartbeat(&self) {
        let n = match self.links.read() {
            Ok(g) => g.len(),
            Err(p) => p.into_inner().len(),
        };
        for link in 0..n {
            self.send(
                link,
                Outgoing {
                    target: None,
                    msg: MavMessage::HEARTBEAT(HEARTBEAT_DATA {
                        custom_mode: 0,
                        mavtype: MavType::MAV_TYPE_ONBOARD_CONTROLLER,
                        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
                        base_mode: MavModeFlag::empty(),
                        system_status: MavState::MAV_STATE_ACTIVE,
                        mavlink_version: 3,
                    }),
                },
            );
        }
    }

    /// Build the SET_ATTITUDE_TARGET for a vehicle if it has a setpoint and is fresh.
    fn setpoint_message(&self, sys_id: SysId, st: &mut VehicleState, now: f64) -> Option<Outgoing> {
        let (v, _) = self.vehicles.get(&sys_id)?;
        if self.is_stale(&st.health, now) {
            return None;
        }
        let sp = st.health.setpoint?;
        st.health.setpoints_sent += 1;
        let msg = setpoint::attitude_target(v, sp, st.track.heading_rad(), self.clock.boot_ms());
        Some(Outgoing {
            target: Some(sys_id),
            msg: MavMessage::SET_ATTITUDE_TARGET(msg),
        })
    }

    fn stream_tick(&self) {
        let now = self.clock.now_s();
        for &sys_id in &self.order {
            let Some((_, link)) = self.vehicles.get(&sys_id) else {
                continue;
            };
            let (out, went_stale) = {
                let mut st = lock(&self.state);
                let Some(st) = st.get_mut(&sys_id) else {
                    continue;
                };
                let stale = self.is_stale(&st.health, now);
                let went_stale = stale && !st.health.stale;
                st.health.stale = stale;
                if went_stale {
                    st.health.connected = false;
                }
                (
                    self.setpoint_message(sys_id, st, now),
                    went_stale.then_some(st.health.last_telemetry_s),
                )
            };
            if let Some(last) = went_stale {
                tracing::warn!(sys_id, last_telemetry_s = ?last, timeout_s = self.cfg.telemetry_timeout_s,
                    "vehicle {sys_id} is stale: no telemetry; setpoints stopped");
                self.emit(LinkEvent::Stale {
                    sys_id,
                    last_telemetry_s: last,
                });
            }
            if let Some(out) = out {
                self.send(*link, out);
            }
        }
    }
}

struct Core(Arc<Inner>);

impl Inbound for Core {
    fn on_decoded(&self, link: usize, name: &str, d: Decoded) {
        match d {
            Decoded::Frame(f) => self.0.on_frame(link, name, &f),
            Decoded::Discard(d) => {
                let sys_id = match &d.kind {
                    DiscardKind::Malformed { sys_id, .. }
                    | DiscardKind::Unauthenticated { sys_id, .. } => Some(*sys_id),
                    _ => None,
                };
                if let DiscardKind::UnknownId { .. } = d.kind {
                    tracing::debug!(link = name, "{d}");
                    return;
                }
                tracing::warn!(link = name, sys_id = ?sys_id, "link {name}: {d}");
                if let Some(s) = sys_id {
                    if let Some(st) = lock(&self.0.state).get_mut(&s) {
                        st.health.rejected += 1;
                    }
                }
                self.0.emit(LinkEvent::Rejected {
                    sys_id,
                    reason: format!("link {name}: {d}"),
                });
            }
        }
    }
}

/// Answers whether a vehicle is stale, by the link's one definition, from any task.
#[derive(Clone)]
pub struct StaleProbe(Arc<Inner>);

impl StaleProbe {
    /// As [`Links::is_stale`].
    pub fn is_stale(&self, sys_id: SysId) -> bool {
        let now = self.0.clock.now_s();
        lock(&self.0.state)
            .get(&sys_id)
            .is_none_or(|st| self.0.is_stale(&st.health, now))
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
        let mut link_names: Vec<String> = Vec::new();
        let mut map = HashMap::new();
        let mut order = Vec::new();
        for v in vehicles {
            let key = v.connection.trim().to_string();
            let idx = match link_names.iter().position(|n| *n == key) {
                Some(i) => i,
                None => {
                    link_names.push(key);
                    link_names.len() - 1
                }
            };
            map.insert(v.sys_id, (v.clone(), idx));
            order.push(v.sys_id);
        }
        let conns = link_names
            .iter()
            .map(|n| n.parse::<Connection>())
            .collect::<Result<Vec<_>, _>>()?;
        let tlog = match tlog {
            Some(p) => Some(Arc::new(Tlog::create(&p)?)),
            None => None,
        };
        let (ev_tx, ev_rx) = mpsc::channel(EVENT_QUEUE);
        let mut txs = Vec::new();
        let mut rxs = Vec::new();
        for _ in &conns {
            let (tx, rx) = mpsc::unbounded_channel();
            txs.push(tx);
            rxs.push(rx);
        }
        let state = order
            .iter()
            .map(|&s| {
                let mut st = VehicleState::default();
                st.health.stale = true;
                (s, st)
            })
            .collect();
        let reference = cfg.reference_sys_id.unwrap_or(order[0]);
        let inner = Arc::new(Inner {
            cfg: cfg.clone(),
            clock,
            vehicles: map,
            order,
            reference,
            state: Mutex::new(state),
            origin: Mutex::new(cfg.origin.map(|o| TangentPlane::new(o.lat_deg, o.lon_deg))),
            links: RwLock::new(txs),
            events: ev_tx,
            dropped_events: AtomicU64::new(0),
            acks: Mutex::new(HashMap::new()),
            repeats: Mutex::new(HashMap::new()),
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
            Some(sg) => Some((sg.secret_key()?, sg.link_id, sg.allow_unsigned_in)),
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
        let hb = Arc::clone(&inner);
        let hb_period = clock.wall_duration(1.0 / cfg.heartbeat_rate_hz);
        links.timers.push(tokio::spawn(async move {
            let mut t = tokio::time::interval(hb_period.max(Duration::from_micros(100)));
            t.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
            loop {
                t.tick().await;
                hb.heartbeat();
            }
        }));
        let sp = Arc::clone(&inner);
        let sp_period = clock.wall_duration(1.0 / cfg.setpoint_rate_hz);
        links.timers.push(tokio::spawn(async move {
            let mut t = tokio::time::interval(sp_period.max(Duration::from_micros(100)));
            t.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
            loop {
                t.tick().await;
                sp.stream_tick();
            }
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
        *lock(&self.inner.origin)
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
        let (v, link) = self
            .inner
            .vehicles
            .get(&sys_id)
            .ok_or(LinkError::UnknownVehicle(sys_id))?;
        let (clamped, notes) = setpoint::clamp(v, sp)?;
        if !notes.is_empty() {
            tracing::warn!(sys_id, "vehicle {sys_id}: setpoint {}", notes.join("; "));
        }
        let now = self.inner.clock.now_s();
        let out = {
            let mut st = lock(&self.inner.state);
            let st = st
                .get_mut(&sys_id)
                .ok_or(LinkError::UnknownVehicle(sys_id))?;
            st.health.setpoint = Some(clamped);
            self.inner.setpoint_message(sys_id, st, now)
        };
        if let Some(out) = out {
            self.inner.send(*link, out);
        }
        Ok(clamped)
    }

    /// Stop streaming to the vehicle (it gets no more setpoints until the next `set_setpoint`).
    pub fn stop(&self, sys_id: SysId) {
        if let Some(st) = lock(&self.inner.state).get_mut(&sys_id) {
            st.health.setpoint = None;
        }
    }

    /// Stop streaming to every vehicle.
    pub fn stop_all(&self) {
        for st in lock(&self.inner.state).values_mut() {
            st.health.setpoint = None;
        }
    }

    /// Ask the vehicle for a mode with the profile's MAV_CMD_DO_SET_MODE and wait for the
    /// COMMAND_ACK (retrying `command_attempts` times, `command_ack_timeout_s` each).
    pub async fn set_mode(&self, sys_id: SysId, mode: ModeRequest) -> Result<(), LinkError> {
        let (v, _) = self
            .inner
            .vehicles
            .get(&sys_id)
            .ok_or(LinkError::UnknownVehicle(sys_id))?;
        let (p1, p2, p3) = do_set_mode_params(sys_id, v.profile, &mode)?;
        let r = self
            .inner
            .command(
                sys_id,
                MavCmd::MAV_CMD_DO_SET_MODE,
                [p1, p2, p3, 0.0, 0.0, 0.0, 0.0],
            )
            .await;
        match &r {
            Ok(()) => tracing::info!(sys_id, ?mode, "vehicle {sys_id}: mode change accepted"),
            Err(e) => {
                tracing::warn!(sys_id, ?mode, error = %e, "vehicle {sys_id}: mode change failed")
            }
        }
        r
    }

    /// Health and statistics of a vehicle (staleness computed now).
    pub fn health(&self, sys_id: SysId) -> Option<VehicleHealth> {
        let now = self.inner.clock.now_s();
        lock(&self.inner.state).get(&sys_id).map(|st| {
            let mut h = st.health;
            h.stale = self.inner.is_stale(&h, now);
            h
        })
    }

    /// True if the vehicle has no accepted telemetry within `telemetry_timeout_s` (or is
    /// unknown).
    pub fn is_stale(&self, sys_id: SysId) -> bool {
        self.health(sys_id).is_none_or(|h| h.stale)
    }

    /// A handle that answers [`Links::is_stale`] from another task (the same definition).
    pub fn stale_probe(&self) -> StaleProbe {
        StaleProbe(Arc::clone(&self.inner))
    }

    /// Stop heartbeats and streaming, send what is queued, close every link and flush the tlog.
    pub async fn close(mut self) -> Result<(), LinkError> {
        for t in self.timers.drain(..) {
            t.abort();
        }
        match self.inner.links.write() {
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
