//! The task that runs one vehicle: wakes at the next simulated event (telemetry due, setpoint
//! timeout, delayed packet, loss-window edge) or when bytes arrive, steps the simulation to the
//! fleet clock, applies fault injection and moves frames between the link and the simulation.
//! After every wake it publishes the ground truth and counters for `Fleet`.

use std::sync::{Arc, Mutex};

use mavlink::dialects::common::{MavMessage, MavResult};
use mavlink::MavHeader;
use tokio::sync::watch;

use crate::clock::SimClock;
use crate::faults::{DelayQueue, Direction, Event, Faults, Injector, LossWindow, Scheduled};
use crate::frame::{self, Parsed};
use crate::link::{Link, Peer, Received};
use crate::observe::{TrueState, VehicleStats};
use crate::sim::VehicleSim;

/// Longest sleep between wakes, simulated seconds (keeps snapshots and fault changes fresh).
const MAX_SLEEP_S: f64 = 0.1;

/// What the fleet handle and the task share.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Shared {
    pub true_state: TrueState,
    pub stats: VehicleStats,
    pub faults: Faults,
}

pub(crate) fn lock(shared: &Mutex<Shared>) -> std::sync::MutexGuard<'_, Shared> {
    shared
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
}

pub(crate) struct VehicleTask {
    pub sim: VehicleSim,
    pub link: Link,
    pub clock: SimClock,
    pub shared: Arc<Mutex<Shared>>,
    pub window: LossWindow,
    /// Scheduled reboot and mode change.
    pub scheduled: Scheduled,
    seq: u8,
    faults: Faults,
    /// Decides each frame's drop / delay / duplicate / reorder.
    injector: Injector,
    inbox: DelayQueue<(MavHeader, MavMessage)>,
    outbox: DelayQueue<(Peer, Vec<u8>)>,
}

impl VehicleTask {
    pub fn new(
        sim: VehicleSim,
        link: Link,
        clock: SimClock,
        shared: Arc<Mutex<Shared>>,
        window: LossWindow,
        seed: u64,
    ) -> Self {
        let faults = lock(&shared).faults;
        let injector = Injector::new(seed, sim.sys_id);
        Self {
            sim,
            link,
            clock,
            shared,
            window,
            scheduled: Scheduled::default(),
            seq: 0,
            faults,
            injector,
            inbox: DelayQueue::default(),
            outbox: DelayQueue::default(),
        }
    }

    pub async fn run(mut self, mut shutdown: watch::Receiver<bool>) {
        loop {
            let now = self.clock.now_s();
            self.tick(now);
            let next = self.next_wake_s(now);
            let deadline = self.clock.instant_at(next);
            tokio::select! {
                _ = shutdown.changed() => break,
                r = self.link.recv() => {
                    if let Some(r) = r {
                        let now = self.clock.now_s();
                        self.tick(now);
                        self.on_receive(r, now);
                    }
                }
                _ = tokio::time::sleep_until(deadline) => {}
            }
        }
    }

    fn lost(&self, t: f64) -> bool {
        self.faults.lost || self.window.covers(t) || self.scheduled.silent(t)
    }

    /// Brings everything up to simulated time `now` and publishes the snapshot.
    fn tick(&mut self, now: f64) {
        self.faults = lock(&self.shared).faults;
        // Delayed incoming messages take effect at their own time.
        // Due within a nanosecond counts as due: the wake-up instant is rounded.
        let due_by = now + 1e-9;
        while let Some((due, (h, m))) = self.inbox.pop_due(due_by) {
            self.sim.advance_to(due);
            self.deliver(&h, &m);
        }
        self.sim.advance_to(now);
        let mut events = Vec::new();
        self.scheduled.take_due(now, &mut events);
        for e in events {
            match e {
                Event::Reboot => self.sim.reboot(),
                Event::SetMode(m) => self.sim.mode_from_other_station(m),
            }
        }
        let lost = self.lost(now);
        while let Some((_, (peer, bytes))) = self.outbox.pop_due(due_by) {
            if !lost && self.link.send(peer, &bytes) {
                self.sim.stats.frames_out += 1;
            }
        }
        let mut msgs = Vec::new();
        self.sim.telemetry_due(&mut msgs);
        self.send_all(&msgs);
        self.publish();
    }

    fn publish(&self) {
        let mut s = lock(&self.shared);
        s.true_state = self.sim.true_state();
        s.stats = self.sim.stats();
    }

    fn next_wake_s(&self, now: f64) -> f64 {
        let candidates = [
            self.sim.next_event_s(),
            self.inbox.next_due(),
            self.outbox.next_due(),
            self.window.next_edge_after(now),
            self.scheduled.next_edge_after(now),
            Some(now + MAX_SLEEP_S),
        ];
        candidates
            .into_iter()
            .flatten()
            .fold(f64::INFINITY, f64::min)
    }

    fn deliver(&mut self, h: &MavHeader, m: &MavMessage) {
        let mut replies = Vec::new();
        self.sim.handle(h, m, &mut replies);
        // Publish before answering, so a client that saw the answer sees its effect.
        self.publish();
        self.send_all(&replies);
    }

    /// Encodes and sends (or delays / drops) messages to every peer.
    fn send_all(&mut self, msgs: &[MavMessage]) {
        if msgs.is_empty() {
            return;
        }
        let now = self.sim.time_s();
        if self.lost(now) {
            return;
        }
        let peers = self.link.peers();
        if peers.is_empty() {
            return;
        }
        for m in msgs {
            let bytes = self.link.encode(self.sim.sys_id, self.seq, m);
            self.seq = self.seq.wrapping_add(1);
            self.send_to_peers(&peers, now, &bytes);
        }
    }

    /// Sends one encoded frame to every peer (with the injected faults), unless lost.
    fn send_frame(&mut self, bytes: &[u8]) {
        let now = self.sim.time_s();
        if self.lost(now) {
            return;
        }
        let peers = self.link.peers();
        self.send_to_peers(&peers, now, bytes);
    }

    fn send_to_peers(&mut self, peers: &[Peer], now: f64, bytes: &[u8]) {
        for &peer in peers {
            let fate = self.injector.fate(&self.faults, Direction::Out, now);
            if fate.dropped() {
                self.sim.stats.dropped_out += 1;
            }
            for &t in fate.times() {
                if t > now {
                    self.outbox.push(t, (peer, bytes.to_vec()));
                } else if self.link.send(peer, bytes) {
                    self.sim.stats.frames_out += 1;
                }
            }
        }
    }

    /// Draws whether an incoming message is dropped (and counts it).
    fn drop_in(&mut self) -> bool {
        let dropped = self
            .injector
            .fate(&self.faults, Direction::In, self.sim.time_s())
            .dropped();
        if dropped {
            self.sim.stats.dropped_in += 1;
        }
        dropped
    }

    fn on_receive(&mut self, r: Received, now: f64) {
        let lost = self.lost(now);
        let mut parsed = Vec::new();
        self.link.parse(&r, &mut parsed);
        // With signing, only a peer that sent an authenticated frame gets telemetry.
        if !lost && (!self.link.signs() || parsed.iter().any(Parsed::is_authenticated)) {
            self.link.learn(r.peer);
        }
        for p in parsed {
            match p {
                Parsed::Bad => self.sim.stats.frames_bad += 1,
                Parsed::Unauthenticated {
                    sys_id,
                    msg_id,
                    reason,
                } => self.sim.unauthenticated(sys_id, msg_id, reason),
                Parsed::Unknown(id) => {
                    tracing::debug!(sys_id = self.sim.sys_id, id, "unknown message id skipped");
                    self.sim.stats.frames_unknown += 1;
                }
                Parsed::UnknownCommand {
                    target_system,
                    target_component,
                    command,
                } => {
                    self.sim.stats.messages_in += 1;
                    let for_me = self.sim.addressed(target_system)
                        && (target_component == 0 || target_component == 1);
                    if lost || !for_me || self.drop_in() {
                        continue;
                    }
                    self.sim.stats.commands += 1;
                    let unsupported = MavResult::MAV_RESULT_UNSUPPORTED as u8;
                    let raw =
                        frame::encode_raw_ack(self.sim.sys_id, self.seq, command, unsupported);
                    let bytes = self.link.sign(raw);
                    self.seq = self.seq.wrapping_add(1);
                    self.send_frame(&bytes);
                }
                Parsed::Message(h, m) => {
                    self.sim.stats.messages_in += 1;
                    if self.sim.is_setpoint_for_me(&m) {
                        self.sim.stats.setpoints_received += 1;
                    }
                    if lost {
                        continue;
                    }
                    let fate = self.injector.fate(&self.faults, Direction::In, now);
                    if fate.dropped() {
                        self.sim.stats.dropped_in += 1;
                    }
                    for &t in fate.times() {
                        if t > now {
                            self.inbox.push(t, (h, (*m).clone()));
                        } else {
                            self.deliver(&h, &m);
                        }
                    }
                }
            }
        }
        self.publish();
    }
}
