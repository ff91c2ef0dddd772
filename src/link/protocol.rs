//! The link protocol as a state machine, without I/O (the shape of `wingman_sitl::sim`): fed
//! decoded frames and the time, it returns the frames to send (by link index) and the events for
//! the controller. It owns every vehicle's state: health, the telemetry track, the setpoint being
//! streamed (the one place that knows the setpoint flown), the shared origin, and the commands in
//! flight with their retries. Staleness has one definition here ([`Protocol::is_stale`]).
//!
//! It is not the transport: [`super::links`] owns the sockets and tasks, feeds this under one lock
//! and routes what it returns. Times are mission seconds.

use std::collections::{BTreeMap, HashMap, VecDeque};

use mavlink::dialects::common::{
    MavAutopilot, MavCmd, MavMessage, MavModeFlag, MavResult, MavState, MavType, COMMAND_ACK_DATA,
    COMMAND_LONG_DATA, GLOBAL_POSITION_INT_DATA, HEARTBEAT_DATA, TIMESYNC_DATA,
};
use mavlink::Message;
use wingman_common::ratelimit::{Verdict, WarnLimiter};

use super::config::{LinkConfig, VehicleLink};
use super::error::LinkError;
use super::events::{LinkEvent, VehicleHealth};
use super::framing::{Discard, DiscardKind, Frame};
use super::mode::{do_set_mode_params, is_guided, ModeRequest};
use super::ownership::{Ownership, Reacquire};
use super::setpoint;
use super::telemetry::{check_position, Reject, Track, TrackLimits};
use super::transport::Outgoing;
use crate::frames::TangentPlane;
use crate::vehicle::{Setpoint, SysId};

const MSG_ID_GLOBAL_POSITION_INT: u32 = 33;
const MSG_ID_ATTITUDE: u32 = 30;

/// Whose bad input a warning is about (each has its own budget of lines).
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
enum WarnSource {
    /// Bytes a link (port) could not believe.
    Link(String),
    /// Telemetry of a vehicle that was refused.
    Vehicle(SysId),
    /// A vehicle's clock went backwards (a reboot, or a forged frame).
    Reboot(SysId),
    /// A vehicle went stale.
    Stale(SysId),
}

/// Names a command started with [`Protocol::command`].
pub type CommandId = u64;

/// What the protocol asks its owner to do.
#[derive(Debug)]
pub enum Output {
    /// Send on link `link` (boxed: a MAVLink message is large, the other variants small).
    Send { link: usize, out: Box<Outgoing> },
    /// Tell the controller.
    Event(LinkEvent),
    /// A command started with [`Protocol::command`] is done.
    CommandDone {
        id: CommandId,
        result: Result<(), LinkError>,
    },
}

struct VehicleState {
    health: VehicleHealth,
    track: Track,
    /// Who controls it (guided mode, fallbacks, reacquire).
    own: Ownership,
}

/// Who started a command: the owner (answered with [`Output::CommandDone`]) or the protocol
/// itself (the telemetry request on connect, only logged; a request for guided mode again,
/// [`Ownership::poll`], answered to the ownership).
#[derive(Debug, Clone, Copy)]
enum Origin {
    Caller,
    Telemetry { message: &'static str, hz: f64 },
    Reacquire,
}

#[derive(Debug, Clone)]
struct Pending {
    id: CommandId,
    sys_id: SysId,
    cmd: MavCmd,
    params: [f32; 7],
    origin: Origin,
    /// Attempts sent so far; `None` while waiting behind another (sys_id, cmd).
    sent: Option<(u32, f64)>,
}

/// The protocol's state.
pub struct Protocol {
    cfg: LinkConfig,
    /// The ack timeout in mission seconds.
    ack_timeout_s: f64,
    vehicles: BTreeMap<SysId, (VehicleLink, usize)>,
    order: Vec<SysId>,
    reference: SysId,
    state: BTreeMap<SysId, VehicleState>,
    origin: Option<TangentPlane>,
    links: usize,
    /// Repeats of the same persistent condition, to thin out its warnings.
    repeats: HashMap<(SysId, &'static str), u64>,
    /// Budget of warning lines per link and per vehicle for bad input.
    warns: WarnLimiter<WarnSource>,
    /// The time of the frame being handled (for the warning budget).
    frame_now_s: f64,
    commands: Vec<Pending>,
    next_id: CommandId,
    /// TIMESYNC: when the next request goes out, and the stamps (ns) of those in flight.
    next_timesync_s: f64,
    timesync_sent: VecDeque<i64>,
}

/// TIMESYNC requests remembered for their replies.
const TIMESYNC_IN_FLIGHT: usize = 32;
/// Weight of each new gap in the running mean of telemetry arrival intervals.
const INTERVAL_GAIN: f64 = 0.1;
/// The largest acceleration assumed when the config gives none, m/s².
const DEFAULT_MAX_ACCEL_MPS2: f64 = 50.0;

impl Protocol {
    /// `vehicles` with the index of their link; `links` links in all. `time_scale` is the
    /// mission clock's (the ack timeout is configured in seconds of tokio time).
    pub fn new(
        cfg: &LinkConfig,
        vehicles: &[(VehicleLink, usize)],
        links: usize,
        time_scale: f64,
    ) -> Self {
        let order: Vec<SysId> = vehicles.iter().map(|(v, _)| v.sys_id).collect();
        let state = order
            .iter()
            .map(|&s| {
                let mut st = VehicleState {
                    health: VehicleHealth::default(),
                    track: Track::default(),
                    own: Ownership::new(s),
                };
                st.health.stale = true;
                (s, st)
            })
            .collect();
        Self {
            cfg: cfg.clone(),
            ack_timeout_s: cfg.command_ack_timeout_s * time_scale,
            vehicles: vehicles
                .iter()
                .map(|(v, l)| (v.sys_id, (v.clone(), *l)))
                .collect(),
            reference: cfg.reference_sys_id.unwrap_or(order[0]),
            order,
            state,
            origin: cfg.origin.map(|o| TangentPlane::new(o.lat_deg, o.lon_deg)),
            links,
            repeats: HashMap::new(),
            warns: WarnLimiter::default(),
            frame_now_s: 0.0,
            commands: Vec::new(),
            next_id: 0,
            next_timesync_s: 0.0,
            timesync_sent: VecDeque::new(),
        }
    }

    /// The telemetry checks' limits.
    fn limits(&self) -> TrackLimits {
        TrackLimits {
            min_course_speed_mps: self.cfg.min_course_speed_mps,
            max_speed_mps: self.cfg.max_speed_mps,
            max_accel_mps2: self.cfg.max_accel_mps2.unwrap_or(DEFAULT_MAX_ACCEL_MPS2),
            latency_bound_s: self.cfg.latency_bound_s,
        }
    }

    /// The estimated one-way delay of a vehicle's link, s (TIMESYNC, else `latency_bound_s`).
    pub fn latency_s(&self, sys_id: SysId) -> f64 {
        let bound = self.cfg.latency_bound_s;
        self.state
            .get(&sys_id)
            .map_or(bound, |st| st.track.sync().one_way_s(bound))
    }

    /// A TIMESYNC request on every link every `1 / timesync_rate_hz` (none when 0).
    fn timesync(&mut self, now: f64, out: &mut Vec<Output>) {
        let hz = self.cfg.timesync_rate_hz;
        if hz <= 0.0 || now < self.next_timesync_s {
            return;
        }
        self.next_timesync_s = now + 1.0 / hz;
        let ts1 = (now * 1e9).round() as i64;
        if self.timesync_sent.len() == TIMESYNC_IN_FLIGHT {
            self.timesync_sent.pop_front();
        }
        self.timesync_sent.push_back(ts1);
        for link in 0..self.links {
            out.push(Output::Send {
                link,
                out: Box::new(Outgoing {
                    target: None,
                    msg: MavMessage::TIMESYNC(TIMESYNC_DATA { tc1: 0, ts1 }),
                }),
            });
        }
    }

    /// A vehicle's TIMESYNC: a reply to one of our requests is a delay sample; anything else
    /// (its own requests, replies to others, forgeries) is ignored.
    fn on_timesync(&mut self, sys_id: SysId, ts: &TIMESYNC_DATA, now: f64) {
        if ts.tc1 == 0 || !self.timesync_sent.contains(&ts.ts1) {
            return;
        }
        if let Some(st) = self.state.get_mut(&sys_id) {
            if !st.track.on_timesync(ts.tc1, ts.ts1, now) {
                tracing::debug!(
                    sys_id,
                    "vehicle {sys_id}: implausible TIMESYNC reply ignored"
                );
            }
        }
    }

    /// The shared frame's origin, once known.
    pub fn origin(&self) -> Option<TangentPlane> {
        self.origin
    }

    /// The one definition of stale: no accepted telemetry arrived within `telemetry_timeout_s`
    /// (or none yet, or the vehicle is unknown).
    pub fn is_stale(&self, sys_id: SysId, now: f64) -> bool {
        self.state
            .get(&sys_id)
            .is_none_or(|st| self.stale(&st.health, now))
    }

    fn stale(&self, h: &VehicleHealth, now: f64) -> bool {
        h.last_arrival_s
            .is_none_or(|a| now - a > self.cfg.telemetry_timeout_s)
    }

    /// Health and statistics of a vehicle, staleness judged at `now`.
    pub fn health(&self, sys_id: SysId, now: f64) -> Option<VehicleHealth> {
        self.state.get(&sys_id).map(|st| VehicleHealth {
            stale: self.stale(&st.health, now),
            overdue_s: match (st.health.last_arrival_s, st.health.arrival_interval_s) {
                (Some(a), Some(i)) => (now - a - i).max(0.0),
                _ => 0.0,
            },
            control: st.own.state(),
            latency_s: st.track.sync().one_way_s(self.cfg.latency_bound_s),
            ..st.health
        })
    }

    /// The run takes the vehicle ([`Ownership::claim`]): `guided` is the result of our
    /// request for guided mode (`None`: none was made); `reacquire` how to ask again.
    pub fn claim(
        &mut self,
        sys_id: SysId,
        guided: Option<bool>,
        reacquire: Reacquire,
        now: f64,
    ) -> Result<(), LinkError> {
        let st = self
            .state
            .get_mut(&sys_id)
            .ok_or(LinkError::UnknownVehicle(sys_id))?;
        st.own.claim(guided, reacquire, now);
        Ok(())
    }

    /// Stream `sp` (clamped to the vehicle's limits) from now on; the first frame goes out at
    /// once if the vehicle is fresh. Returns the clamped setpoint.
    pub fn set_setpoint(
        &mut self,
        sys_id: SysId,
        sp: Setpoint,
        now: f64,
        out: &mut Vec<Output>,
    ) -> Result<Setpoint, LinkError> {
        let (v, _) = self
            .vehicles
            .get(&sys_id)
            .ok_or(LinkError::UnknownVehicle(sys_id))?;
        let (clamped, notes) = setpoint::clamp(v, sp)?;
        if !notes.is_empty() {
            tracing::warn!(sys_id, "vehicle {sys_id}: setpoint {}", notes.join("; "));
        }
        let st = self
            .state
            .get_mut(&sys_id)
            .ok_or(LinkError::UnknownVehicle(sys_id))?;
        st.health.setpoint = Some(clamped);
        self.setpoint_message(sys_id, now, out);
        Ok(clamped)
    }

    /// The hand-back's last setpoint: as [`Protocol::set_setpoint`], and its first frame goes
    /// out at once even if the vehicle is stale or not ours (its link may still carry it).
    pub fn hand_back_setpoint(
        &mut self,
        sys_id: SysId,
        sp: Setpoint,
        now: f64,
        out: &mut Vec<Output>,
    ) -> Result<Setpoint, LinkError> {
        let mut ignored = Vec::new();
        let clamped = self.set_setpoint(sys_id, sp, now, &mut ignored)?;
        out.extend(ignored.into_iter().filter(|o| !is_setpoint(o)));
        self.send_setpoint(sys_id, clamped, now, out);
        Ok(clamped)
    }

    /// Stop streaming to the vehicle (`None`: to every vehicle, the hand-back: none of them is
    /// ours any more, so their mode changes from now on are nobody's concern).
    pub fn stop(&mut self, sys_id: Option<SysId>) {
        for (s, st) in self.state.iter_mut() {
            if sys_id.is_none_or(|x| x == *s) {
                st.health.setpoint = None;
            }
            if sys_id.is_none() {
                st.own.release();
            }
        }
    }

    /// Start a COMMAND_LONG to the vehicle: sent now (or once an earlier one with the same
    /// command to the same vehicle is done), retried `command_attempts` times; the result comes
    /// as [`Output::CommandDone`].
    pub fn command(
        &mut self,
        sys_id: SysId,
        cmd: MavCmd,
        params: [f32; 7],
        now: f64,
        out: &mut Vec<Output>,
    ) -> Result<CommandId, LinkError> {
        if !self.vehicles.contains_key(&sys_id) {
            return Err(LinkError::UnknownVehicle(sys_id));
        }
        Ok(self.start(sys_id, cmd, params, Origin::Caller, now, out))
    }

    fn start(
        &mut self,
        sys_id: SysId,
        cmd: MavCmd,
        params: [f32; 7],
        origin: Origin,
        now: f64,
        out: &mut Vec<Output>,
    ) -> CommandId {
        let id = self.next_id;
        self.next_id += 1;
        self.commands.push(Pending {
            id,
            sys_id,
            cmd,
            params,
            origin,
            sent: None,
        });
        self.send_waiting(now, out);
        id
    }

    /// The companion's HEARTBEAT on every link.
    pub fn heartbeat(&self, out: &mut Vec<Output>) {
        for link in 0..self.links {
            out.push(Output::Send {
                link,
                out: Box::new(Outgoing {
                    target: None,
                    msg: MavMessage::HEARTBEAT(HEARTBEAT_DATA {
                        custom_mode: 0,
                        mavtype: MavType::MAV_TYPE_ONBOARD_CONTROLLER,
                        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
                        base_mode: MavModeFlag::empty(),
                        system_status: MavState::MAV_STATE_ACTIVE,
                        mavlink_version: 3,
                    }),
                }),
            });
        }
    }

    /// One setpoint period: mark vehicles that went stale, stream every fresh vehicle's
    /// setpoint, and retry or give up commands whose ack is overdue.
    pub fn tick(&mut self, now: f64, out: &mut Vec<Output>) {
        for sys_id in self.order.clone() {
            let Some(st) = self.state.get_mut(&sys_id) else {
                continue;
            };
            let stale = st
                .health
                .last_arrival_s
                .is_none_or(|a| now - a > self.cfg.telemetry_timeout_s);
            if stale && !st.health.stale {
                st.health.connected = false;
                let last = st.health.last_telemetry_s;
                if let Verdict::Write { suppressed } =
                    self.warns.check(&WarnSource::Stale(sys_id), now)
                {
                    tracing::warn!(sys_id, last_telemetry_s = ?last, timeout_s = self.cfg.telemetry_timeout_s, suppressed,
                        "vehicle {sys_id} is stale: no telemetry; setpoints stopped");
                }
                out.push(Output::Event(LinkEvent::Stale {
                    sys_id,
                    last_telemetry_s: last,
                }));
                st.own.on_stale(now);
            }
            st.health.stale = stale;
            let reacquire = st.own.poll(!stale, now);
            self.setpoint_message(sys_id, now, out);
            if reacquire {
                self.request_guided(sys_id, now, out);
            }
        }
        self.retry_overdue(now, out);
        self.timesync(now, out);
    }

    /// A decoded frame from link `link` (named `name`).
    pub fn on_frame(
        &mut self,
        link: usize,
        name: &str,
        f: &Frame,
        now: f64,
        out: &mut Vec<Output>,
    ) {
        self.frame_now_s = now;
        if f.sys_id == self.cfg.companion_sys_id {
            return;
        }
        let Some((v, vlink)) = self.vehicles.get(&f.sys_id) else {
            return self.on_stranger(name, f, out);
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
        if let Some(st) = self.state.get_mut(&f.sys_id) {
            st.health.frames_received += 1;
        }
        match &f.msg {
            MavMessage::HEARTBEAT(hb) => self.on_heartbeat(f.sys_id, hb, now, out),
            MavMessage::GLOBAL_POSITION_INT(gp) => self.on_position(f.sys_id, gp, now, out),
            MavMessage::ATTITUDE(att) => {
                let limits = self.limits();
                let r = self
                    .state
                    .get_mut(&f.sys_id)
                    .map(|st| st.track.on_attitude(att, now, limits));
                match r {
                    Some(Err(r)) => self.reject(f.sys_id, &r, out),
                    Some(Ok(true)) => self.on_reboot(f.sys_id, now, out),
                    _ => {}
                }
            }
            MavMessage::COMMAND_ACK(ack) => self.on_ack(f.sys_id, ack, now, out),
            MavMessage::TIMESYNC(ts) => self.on_timesync(f.sys_id, ts, now),
            _ => {}
        }
    }

    /// Bytes a link could not believe (already decoded as a [`Discard`]).
    pub fn on_discard(&mut self, name: &str, d: &Discard, now: f64, out: &mut Vec<Output>) {
        let sys_id = match &d.kind {
            DiscardKind::Malformed { sys_id, .. } | DiscardKind::Unauthenticated { sys_id, .. } => {
                Some(*sys_id)
            }
            _ => None,
        };
        if let DiscardKind::UnknownId { .. } = d.kind {
            tracing::debug!(link = name, "{d}");
            return;
        }
        // Rate-limited per link (port): a flood of bad datagrams gives a few lines per interval,
        // each saying how many were suppressed before it.
        if let Verdict::Write { suppressed } = self.warns.check(&WarnSource::Link(name.into()), now)
        {
            tracing::warn!(link = name, sys_id = ?sys_id, suppressed, "link {name}: {d}");
        }
        if let Some(st) = sys_id.and_then(|s| self.state.get_mut(&s)) {
            st.health.rejected += 1;
        }
        out.push(Output::Event(LinkEvent::Rejected {
            sys_id,
            reason: format!("link {name}: {d}"),
        }));
    }

    /// True for the 1st, 2nd, 4th, 8th... occurrence of a persistent condition.
    fn should_warn(&mut self, sys_id: SysId, what: &'static str) -> bool {
        let n = self.repeats.entry((sys_id, what)).or_insert(0);
        *n += 1;
        n.is_power_of_two()
    }

    fn on_stranger(&mut self, name: &str, f: &Frame, out: &mut Vec<Output>) {
        let is_telemetry = matches!(
            f.msg,
            MavMessage::GLOBAL_POSITION_INT(_) | MavMessage::ATTITUDE(_)
        );
        if !is_telemetry {
            return;
        }
        // Warned on the 1st, 2nd, 4th, 8th... frame: a stranger streaming at 10 Hz must not
        // drown the log.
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
        out.push(Output::Event(LinkEvent::Rejected {
            sys_id: Some(f.sys_id),
            reason: format!(
                "link {name}: {} from unknown system id {}",
                f.msg.message_name(),
                f.sys_id
            ),
        }));
    }

    fn reject(&mut self, sys_id: SysId, r: &Reject, out: &mut Vec<Output>) {
        if !r.benign {
            // Rate-limited per vehicle, on the time of the frame being judged; each line says
            // how many were suppressed before it.
            if let Verdict::Write { suppressed } = self
                .warns
                .check(&WarnSource::Vehicle(sys_id), self.frame_now_s)
            {
                tracing::warn!(sys_id, field = r.field, value = %r.value, reason = %r.reason, suppressed, "vehicle {sys_id}: telemetry rejected");
            }
        } else {
            tracing::debug!(sys_id, field = r.field, reason = %r.reason, "vehicle {sys_id}: telemetry rejected");
        }
        if let Some(st) = self.state.get_mut(&sys_id) {
            st.health.rejected += 1;
        }
        out.push(Output::Event(LinkEvent::Rejected {
            sys_id: Some(sys_id),
            reason: format!("vehicle {sys_id}: {r}"),
        }));
    }

    fn on_reboot(&mut self, sys_id: SysId, now: f64, out: &mut Vec<Output>) {
        if let Verdict::Write { suppressed } = self.warns.check(&WarnSource::Reboot(sys_id), now) {
            tracing::warn!(
                sys_id,
                suppressed,
                "vehicle {sys_id} rebooted (time_boot_ms went backwards); track reset"
            );
        }
        if let Some(st) = self.state.get_mut(&sys_id) {
            st.health.connected = false;
            st.own.on_reboot(now);
        }
        out.push(Output::Event(LinkEvent::Rebooted { sys_id }));
    }

    fn on_heartbeat(
        &mut self,
        sys_id: SysId,
        hb: &HEARTBEAT_DATA,
        now: f64,
        out: &mut Vec<Output>,
    ) {
        let mode = (hb.base_mode.bits(), hb.custom_mode);
        let Some(profile) = self.vehicles.get(&sys_id).map(|(v, _)| v.profile) else {
            return;
        };
        let Some(st) = self.state.get_mut(&sys_id) else {
            return;
        };
        st.own
            .on_mode(is_guided(profile, hb.custom_mode), hb.custom_mode, now);
        let first = !st.health.connected;
        st.health.connected = true;
        let changed = st.health.mode != Some(mode);
        st.health.mode = Some(mode);
        if changed {
            tracing::info!(
                sys_id,
                base_mode = mode.0,
                custom_mode = mode.1,
                "vehicle {sys_id} mode"
            );
            out.push(Output::Event(LinkEvent::Mode {
                sys_id,
                base_mode: mode.0,
                custom_mode: mode.1,
            }));
        }
        if first {
            tracing::info!(sys_id, "vehicle {sys_id} connected; requesting telemetry");
            out.push(Output::Event(LinkEvent::Connected { sys_id }));
            self.request_telemetry(sys_id, now, out);
        }
    }

    /// SET_MESSAGE_INTERVAL for the two telemetry messages (one after the other: their acks
    /// cannot be told apart).
    fn request_telemetry(&mut self, sys_id: SysId, now: f64, out: &mut Vec<Output>) {
        let rates = self.cfg.telemetry_rates_hz;
        for (message, id, hz) in [
            (
                "GLOBAL_POSITION_INT",
                MSG_ID_GLOBAL_POSITION_INT,
                rates.global_position_int_hz,
            ),
            ("ATTITUDE", MSG_ID_ATTITUDE, rates.attitude_hz),
        ] {
            let interval_us = (1e6 / hz) as f32;
            let params = [id as f32, interval_us, 0.0, 0.0, 0.0, 0.0, 0.0];
            let origin = Origin::Telemetry { message, hz };
            let cmd = MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL;
            self.start(sys_id, cmd, params, origin, now, out);
        }
    }

    fn on_position(
        &mut self,
        sys_id: SysId,
        gp: &GLOBAL_POSITION_INT_DATA,
        now: f64,
        out: &mut Vec<Output>,
    ) {
        let ll = match check_position(gp) {
            Ok(ll) => ll,
            Err(r) => return self.reject(sys_id, &r, out),
        };
        let plane = match self.origin {
            Some(p) => p,
            None if sys_id == self.reference => {
                let p = TangentPlane::new(ll.0, ll.1);
                tracing::info!(
                    sys_id,
                    lat_deg = ll.0,
                    lon_deg = ll.1,
                    "origin set from the reference vehicle's first fix"
                );
                self.origin = Some(p);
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
                return self.reject(sys_id, &r, out);
            }
        };
        let limits = self.limits();
        let Some(st) = self.state.get_mut(&sys_id) else {
            return;
        };
        match st
            .track
            .on_global_position(sys_id, gp, ll, &plane, limits, now)
        {
            Ok((tel, rebooted)) => {
                let h = &mut st.health;
                h.telemetry = Some(tel);
                h.last_telemetry_s = Some(tel.time_s);
                if let Some(last) = h.last_arrival_s.filter(|_| !h.stale) {
                    let gap = (now - last).clamp(0.0, self.cfg.telemetry_timeout_s);
                    h.arrival_interval_s = Some(match h.arrival_interval_s {
                        Some(mean) => mean + INTERVAL_GAIN * (gap - mean),
                        None => gap,
                    });
                }
                h.last_arrival_s = Some(now);
                h.telemetry_accepted += 1;
                if h.stale && h.telemetry_accepted > 1 {
                    tracing::info!(sys_id, "vehicle {sys_id}: telemetry resumed");
                }
                h.stale = false;
                if rebooted {
                    self.on_reboot(sys_id, now, out);
                }
                out.push(Output::Event(LinkEvent::Telemetry(tel)));
            }
            Err(r) => self.reject(sys_id, &r, out),
        }
    }

    /// The SET_ATTITUDE_TARGET for a vehicle, if it has a setpoint and is fresh.
    fn setpoint_message(&mut self, sys_id: SysId, now: f64, out: &mut Vec<Output>) {
        let timeout = self.cfg.telemetry_timeout_s;
        let Some(st) = self.state.get_mut(&sys_id) else {
            return;
        };
        let fresh = st.health.last_arrival_s.is_some_and(|a| now - a <= timeout);
        // Never command a vehicle that is not ours (out of guided mode, or someone else's).
        let ours = st.own.state().streams();
        let Some(sp) = st.health.setpoint.filter(|_| fresh && ours) else {
            return;
        };
        self.send_setpoint(sys_id, sp, now, out);
    }

    /// One SET_ATTITUDE_TARGET to the vehicle, whatever its state.
    fn send_setpoint(&mut self, sys_id: SysId, sp: Setpoint, now: f64, out: &mut Vec<Output>) {
        let Some((v, link)) = self.vehicles.get(&sys_id) else {
            return;
        };
        let Some(st) = self.state.get_mut(&sys_id) else {
            return;
        };
        st.health.setpoints_sent += 1;
        // Stamped with the vehicle time it is meant to take effect: sent now, it arrives one
        // link delay later (a late one can then be told from one on time).
        let bound = self.cfg.latency_bound_s;
        let sync = st.track.sync();
        // Until the vehicle's clock is known (at start, or after a reboot) it goes unstamped
        // (0): a guessed stamp could be far ahead and make the vehicle drop the real ones.
        let boot_ms = match sync.offset_s(bound) {
            Some(offset) => {
                let effect_s = now + sync.one_way_s(bound) - offset;
                ((effect_s.max(0.0) * 1000.0).round() as u64 & 0xFFFF_FFFF) as u32
            }
            None => 0,
        };
        let msg = setpoint::attitude_target(v, sp, st.track.heading_rad(), boot_ms);
        out.push(Output::Send {
            link: *link,
            out: Box::new(Outgoing {
                target: Some(sys_id),
                msg: MavMessage::SET_ATTITUDE_TARGET(msg),
            }),
        });
    }

    /// DO_SET_MODE to the profile's guided mode, on the protocol's own behalf.
    fn request_guided(&mut self, sys_id: SysId, now: f64, out: &mut Vec<Output>) {
        let Some(profile) = self.vehicles.get(&sys_id).map(|(v, _)| v.profile) else {
            return;
        };
        match do_set_mode_params(sys_id, profile, &ModeRequest::Guided) {
            Ok((p1, p2, p3)) => {
                let params = [p1, p2, p3, 0.0, 0.0, 0.0, 0.0];
                let cmd = MavCmd::MAV_CMD_DO_SET_MODE;
                self.start(sys_id, cmd, params, Origin::Reacquire, now, out);
            }
            Err(e) => {
                tracing::warn!(sys_id, error = %e, "vehicle {sys_id}: no guided mode to ask for");
                if let Some(st) = self.state.get_mut(&sys_id) {
                    st.own.on_request_done(false, now);
                }
            }
        }
    }

    /// Send every command that is not waiting behind another to the same vehicle.
    fn send_waiting(&mut self, now: f64, out: &mut Vec<Output>) {
        for i in 0..self.commands.len() {
            let c = &self.commands[i];
            let busy = self.commands[..i]
                .iter()
                .any(|o| o.sys_id == c.sys_id && o.cmd == c.cmd);
            if c.sent.is_none() && !busy {
                self.send_attempt(i, 0, now, out);
            }
        }
    }

    fn send_attempt(&mut self, i: usize, attempt: u32, now: f64, out: &mut Vec<Output>) {
        let c = &mut self.commands[i];
        c.sent = Some((attempt, now + self.ack_timeout_s));
        let Some((v, link)) = self.vehicles.get(&c.sys_id) else {
            return;
        };
        let p = c.params;
        out.push(Output::Send {
            link: *link,
            out: Box::new(Outgoing {
                target: Some(c.sys_id),
                msg: MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
                    param1: p[0],
                    param2: p[1],
                    param3: p[2],
                    param4: p[3],
                    param5: p[4],
                    param6: p[5],
                    param7: p[6],
                    command: c.cmd,
                    target_system: c.sys_id,
                    target_component: v.component_id,
                    confirmation: attempt.min(255) as u8,
                }),
            }),
        });
    }

    /// The next attempt of command `i`, or its end with a timeout after the last.
    fn next_attempt(&mut self, i: usize, now: f64, out: &mut Vec<Output>) {
        let attempt = self.commands[i].sent.map_or(0, |(a, _)| a + 1);
        if attempt < self.cfg.command_attempts {
            return self.send_attempt(i, attempt, now, out);
        }
        let c = &self.commands[i];
        let err = LinkError::CommandTimeout {
            sys_id: c.sys_id,
            command: format!("{:?}", c.cmd),
            attempts: self.cfg.command_attempts,
        };
        self.finish(i, Err(err), now, out);
    }

    fn retry_overdue(&mut self, now: f64, out: &mut Vec<Output>) {
        let mut i = 0;
        while i < self.commands.len() {
            let before = self.commands.len();
            match self.commands[i].sent {
                Some((attempt, due)) if due <= now => {
                    tracing::debug!(sys_id = self.commands[i].sys_id, command = ?self.commands[i].cmd, attempt, "no COMMAND_ACK yet");
                    self.next_attempt(i, now, out);
                }
                _ => {}
            }
            if self.commands.len() == before {
                i += 1;
            }
        }
    }

    fn on_ack(&mut self, sys_id: SysId, ack: &COMMAND_ACK_DATA, now: f64, out: &mut Vec<Output>) {
        let Some(i) = self
            .commands
            .iter()
            .position(|c| c.sys_id == sys_id && c.cmd == ack.command && c.sent.is_some())
        else {
            return;
        };
        match ack.result {
            MavResult::MAV_RESULT_ACCEPTED => self.finish(i, Ok(()), now, out),
            MavResult::MAV_RESULT_IN_PROGRESS => self.next_attempt(i, now, out),
            other => {
                let err = LinkError::CommandRefused {
                    sys_id,
                    command: format!("{:?}", ack.command),
                    result: format!("{other:?}"),
                };
                self.finish(i, Err(err), now, out);
            }
        }
    }

    /// Command `i` is done: report it, and send the next one waiting behind it.
    fn finish(&mut self, i: usize, result: Result<(), LinkError>, now: f64, out: &mut Vec<Output>) {
        let c = self.commands.remove(i);
        match (c.origin, &result) {
            (Origin::Caller, _) => out.push(Output::CommandDone { id: c.id, result }),
            (Origin::Telemetry { message, hz }, Ok(())) => {
                tracing::debug!(sys_id = c.sys_id, message, hz, "message interval accepted")
            }
            (Origin::Telemetry { message, hz }, Err(e)) => {
                tracing::warn!(sys_id = c.sys_id, message, hz, error = %e,
                "vehicle {}: telemetry request for {message} failed", c.sys_id)
            }
            (Origin::Reacquire, r) => {
                if let Err(e) = r {
                    tracing::info!(sys_id = c.sys_id, error = %e, "vehicle {}: guided mode request failed", c.sys_id);
                }
                if let Some(st) = self.state.get_mut(&c.sys_id) {
                    st.own.on_request_done(r.is_ok(), now);
                }
            }
        }
        self.send_waiting(now, out);
    }
}

fn is_setpoint(o: &Output) -> bool {
    matches!(o, Output::Send { out, .. } if matches!(out.msg, MavMessage::SET_ATTITUDE_TARGET(_)))
}

#[cfg(test)]
#[path = "protocol_tests.rs"]
mod tests;
