//! Test helpers: fleet configs and a minimal MAVLink ground-station client over a real loopback
//! UDP socket. Decoding uses the mavlink crate's own reader, independent of the sitl's parser.

use std::collections::VecDeque;
use std::net::SocketAddr;
use std::time::Duration;

use mavlink::dialects::common::{
    AttitudeTargetTypemask, MavAutopilot, MavCmd, MavMessage, MavModeFlag, MavResult, MavState,
    MavType, COMMAND_LONG_DATA, HEARTBEAT_DATA, SET_ATTITUDE_TARGET_DATA,
};
use mavlink::{MavHeader, MavlinkReader, MavlinkVersion};
use tokio::net::UdpSocket;
use tokio::time::{timeout_at, Instant};
use wingman_sitl::{spawn, Fleet, FleetConfig};

/// A fleet config with `n` vehicles (sys 1..=n) at `state`, plus extra top-level TOML.
pub fn config(n: u8, speedup: f64, state: [f64; 4], extra: &str) -> FleetConfig {
    let mut s = format!(
        "speedup = {speedup}\n{extra}\n[origin]\nlat_deg = 47.397742\nlon_deg = 8.545594\nalt_m = 488.0\n"
    );
    for i in 1..=n {
        s.push_str(&format!(
            "[[vehicle]]\nsys_id = {i}\nstate = [{}, {}, {}, {}]\naltitude_m = 100.0\nendpoint = \"udp:127.0.0.1:0\"\n",
            state[0],
            state[1],
            state[2],
            state[3] + 10.0 * f64::from(i)
        ));
    }
    match FleetConfig::from_toml_str(&s) {
        Ok(c) => c,
        Err(e) => panic!("test config invalid: {e}\n{s}"),
    }
}

pub async fn start(cfg: FleetConfig) -> Fleet {
    match spawn(cfg).await {
        Ok(f) => f,
        Err(e) => panic!("spawn failed: {e}"),
    }
}

pub fn addr_of(fleet: &Fleet, sys_id: u8) -> SocketAddr {
    match fleet.endpoints().into_iter().find(|(s, _)| *s == sys_id) {
        Some((_, a)) => a,
        None => panic!("no vehicle {sys_id}"),
    }
}

/// A ground-station-like client of one vehicle.
pub struct Client {
    pub sock: UdpSocket,
    pub target: SocketAddr,
    seq: u8,
    queue: VecDeque<(MavHeader, MavMessage)>,
    buf: Vec<u8>,
}

pub fn gcs_heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_GCS,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

pub fn encode(seq: u8, msg: &MavMessage) -> Vec<u8> {
    let mut v = Vec::new();
    let h = MavHeader {
        system_id: 255,
        component_id: 190,
        sequence: seq,
    };
    if let Err(e) = mavlink::write_v2_msg(&mut v, h, msg) {
        panic!("encode: {e}");
    }
    v
}

impl Client {
    /// Binds an ephemeral loopback port and introduces itself with a heartbeat.
    pub async fn connect(target: SocketAddr) -> Client {
        let sock = match UdpSocket::bind("127.0.0.1:0").await {
            Ok(s) => s,
            Err(e) => panic!("bind: {e}"),
        };
        let mut c = Client {
            sock,
            target,
            seq: 0,
            queue: VecDeque::new(),
            buf: vec![0; 65536],
        };
        c.send(&gcs_heartbeat()).await;
        c
    }

    pub async fn send(&mut self, msg: &MavMessage) {
        let bytes = encode(self.seq, msg);
        self.seq = self.seq.wrapping_add(1);
        self.send_raw(&bytes).await;
    }

    pub async fn send_raw(&self, bytes: &[u8]) {
        if let Err(e) = self.sock.send_to(bytes, self.target).await {
            panic!("send: {e}");
        }
    }

    /// Next message, or None after `timeout`.
    pub async fn recv(&mut self, timeout: Duration) -> Option<(MavHeader, MavMessage)> {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(m) = self.queue.pop_front() {
                return Some(m);
            }
            let (n, _) = match timeout_at(deadline, self.sock.recv_from(&mut self.buf)).await {
                Ok(Ok(r)) => r,
                Ok(Err(e)) => panic!("recv: {e}"),
                Err(_) => return None,
            };
            let mut reader = MavlinkReader::new(&self.buf[..n]);
            while let Ok(m) = reader.read_message::<MavMessage>(MavlinkVersion::V2) {
                self.queue.push_back(m);
            }
        }
    }

    /// Waits (up to `timeout`) for a message satisfying `pred`.
    pub async fn wait_for<T>(
        &mut self,
        timeout: Duration,
        mut pred: impl FnMut(&MavHeader, &MavMessage) -> Option<T>,
    ) -> Option<T> {
        let deadline = Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            let (h, m) = self.recv(left).await?;
            if let Some(t) = pred(&h, &m) {
                return Some(t);
            }
        }
    }

    /// Sends a COMMAND_LONG and waits for its COMMAND_ACK.
    pub async fn command(&mut self, sys: u8, cmd: MavCmd, p: [f32; 7]) -> MavResult {
        self.send(&command_long(sys, cmd, p)).await;
        let r = self
            .wait_for(Duration::from_secs(3), |_, m| match m {
                MavMessage::COMMAND_ACK(a) if a.command == cmd => Some(a.result),
                _ => None,
            })
            .await;
        match r {
            Some(r) => r,
            None => panic!("no COMMAND_ACK for {cmd:?}"),
        }
    }

    /// DO_SET_MODE to GUIDED (custom mode 2).
    pub async fn set_guided(&mut self, sys: u8) -> MavResult {
        let base = f32::from(MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits());
        self.command(
            sys,
            MavCmd::MAV_CMD_DO_SET_MODE,
            [base, 2.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        )
        .await
    }
}

pub fn command_long(sys: u8, cmd: MavCmd, p: [f32; 7]) -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: p[0],
        param2: p[1],
        param3: p[2],
        param4: p[3],
        param5: p[4],
        param6: p[5],
        param7: p[6],
        command: cmd,
        target_system: sys,
        target_component: 1,
        confirmation: 0,
    })
}

pub fn attitude_target(sys: u8, q: [f32; 4], thrust: f32, mask: u8) -> MavMessage {
    MavMessage::SET_ATTITUDE_TARGET(SET_ATTITUDE_TARGET_DATA {
        time_boot_ms: 0,
        q,
        body_roll_rate: 0.0,
        body_pitch_rate: 0.0,
        body_yaw_rate: 0.0,
        thrust,
        target_system: sys,
        target_component: 1,
        type_mask: AttitudeTargetTypemask::from_bits_retain(mask),
    })
}
