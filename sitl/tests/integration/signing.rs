//! Signing end to end at the fake autopilot, over a real loopback UDP socket: with a key, every
//! frame the vehicle sends is signed with it, and unsigned, MAVLink 1, wrong-key, replayed and
//! stale DO_SET_MODE, SET_MODE and SET_ATTITUDE_TARGET frames sent straight to its port change
//! nothing (mode, setpoint, counters say so), while the same commands signed with the key are
//! obeyed. Signatures here are made with the `mavlink` crate's own signing, not the sitl's.

use std::net::SocketAddr;
use std::time::Duration;

#[allow(deprecated)]
use mavlink::dialects::common::SET_MODE_DATA;
use mavlink::dialects::common::{MavCmd, MavMessage, MavModeFlag, MavResult};
use mavlink::{
    MAVLinkV2MessageRaw, MavHeader, MavlinkVersion, Message, SigningConfig, SigningData,
};
use tokio::net::UdpSocket;
use tokio::time::{timeout_at, Instant};
use wingman_common::SigningKey;
use wingman_sitl::config::SigningConfig as SitlSigning;
use wingman_sitl::setpoint::quaternion_from_euler;
use wingman_sitl::{Fleet, FleetConfig, Mode, VehicleStats};

use crate::common::{addr_of, attitude_target, command_long, config, gcs_heartbeat, start};

const KEY: [u8; 32] = [0x5C; 32];

fn header(comp: u8, seq: u8) -> MavHeader {
    MavHeader {
        system_id: 255,
        component_id: comp,
        sequence: seq,
    }
}

/// A frame signed by `sd` (the mavlink crate's signing).
fn signed(sd: &SigningData, comp: u8, msg: &MavMessage) -> Vec<u8> {
    let mut raw = MAVLinkV2MessageRaw::new();
    raw.serialize_message_for_signing(header(comp, 0), msg);
    sd.sign_message(&mut raw);
    raw.raw_bytes().to_vec()
}

/// A frame correctly signed with `key` but dated `timestamp` (10 µs since 2015-01-01).
fn signed_at(key: &[u8; 32], timestamp: u64, comp: u8, msg: &MavMessage) -> Vec<u8> {
    let mut raw = MAVLinkV2MessageRaw::new();
    raw.serialize_message_for_signing(header(comp, 0), msg);
    raw.signature_timestamp_bytes_mut()
        .copy_from_slice(&timestamp.to_le_bytes()[..6]);
    *raw.signature_link_id_mut() = 0;
    let mut sig = [0u8; 6];
    raw.calculate_signature(key, &mut sig);
    raw.signature_value_mut().copy_from_slice(&sig);
    raw.raw_bytes().to_vec()
}

fn unsigned(msg: &MavMessage) -> Vec<u8> {
    let mut v = Vec::new();
    if let Err(e) = mavlink::write_v2_msg(&mut v, header(190, 0), msg) {
        panic!("encode: {e}");
    }
    v
}

fn mavlink1(msg: &MavMessage) -> Vec<u8> {
    let mut v = Vec::new();
    if let Err(e) = mavlink::write_v1_msg(&mut v, header(190, 0), msg) {
        panic!("encode: {e}");
    }
    v
}

fn now_timestamp() -> u64 {
    let us = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_micros() as u64)
        .unwrap_or(0);
    us.saturating_sub(1_420_070_400 * 1_000_000) / 10
}

fn set_mode(custom: f32) -> MavMessage {
    let base = f32::from(MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits());
    command_long(
        1,
        MavCmd::MAV_CMD_DO_SET_MODE,
        [base, custom, 0.0, 0.0, 0.0, 0.0, 0.0],
    )
}

fn signed_fleet_config() -> FleetConfig {
    let mut cfg = config(1, 20.0, [20.0, 0.0, 0.0, 0.0], "");
    cfg.signing = Some(SitlSigning::with_key(SigningKey::from_bytes(KEY)));
    cfg
}

struct Gcs {
    sock: UdpSocket,
    to: SocketAddr,
    /// Verifies what the vehicle sends (its own replay state).
    check: SigningData,
    buf: Vec<u8>,
}

impl Gcs {
    async fn new(to: SocketAddr) -> Gcs {
        let sock = match UdpSocket::bind("127.0.0.1:0").await {
            Ok(s) => s,
            Err(e) => panic!("bind: {e}"),
        };
        Gcs {
            sock,
            to,
            check: SigningData::from_config(SigningConfig::new(KEY, 0, false, false)),
            buf: vec![0; 65_536],
        }
    }

    async fn raw(&self, bytes: &[u8]) {
        if let Err(e) = self.sock.send_to(bytes, self.to).await {
            panic!("send: {e}");
        }
    }

    /// The next message from the vehicle within `t`; every frame must verify with the key.
    async fn recv(&mut self, t: Duration) -> Option<MavMessage> {
        let deadline = Instant::now() + t;
        let (n, _) = match timeout_at(deadline, self.sock.recv_from(&mut self.buf)).await {
            Ok(Ok(r)) => r,
            Ok(Err(e)) => panic!("recv: {e}"),
            Err(_) => return None,
        };
        let mut raw = MAVLinkV2MessageRaw::new();
        let Some(dst) = raw.as_mut_slice().get_mut(..n) else {
            panic!("datagram of {n} bytes")
        };
        dst.copy_from_slice(&self.buf[..n]);
        assert_eq!(raw.raw_bytes().len(), n, "one whole frame per datagram");
        assert!(
            self.check.verify_signature(&raw),
            "frame from the vehicle does not verify with the key (msg id {})",
            raw.message_id()
        );
        match MavMessage::parse(MavlinkVersion::V2, raw.message_id(), raw.payload()) {
            Ok(m) => Some(m),
            Err(e) => panic!("undecodable frame from the vehicle: {e}"),
        }
    }

    async fn ack(&mut self) -> Option<MavResult> {
        let deadline = Instant::now() + Duration::from_secs(3);
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.recv(left).await? {
                MavMessage::COMMAND_ACK(a) => return Some(a.result),
                _ => continue,
            }
        }
    }
}

/// Waits (bounded, on the vehicle's published counters) until `pred` holds.
async fn until(fleet: &Fleet, pred: impl Fn(&VehicleStats) -> bool) -> VehicleStats {
    let deadline = Instant::now() + Duration::from_secs(5);
    loop {
        let s = fleet.stats(1).unwrap_or_default();
        if pred(&s) {
            return s;
        }
        if Instant::now() > deadline {
            panic!("condition not reached: {s:?}");
        }
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
}

fn mode(fleet: &Fleet) -> Mode {
    match fleet.true_state(1) {
        Some(t) => t.mode,
        None => panic!("no vehicle 1"),
    }
}

#[allow(deprecated)] // SET_MODE: still sent by some ground stations, so forged too
#[tokio::test]
async fn forged_unsigned_replayed_and_stale_commands_are_ignored_signed_ones_obeyed() {
    let fleet = start(signed_fleet_config()).await;
    let mut g = Gcs::new(addr_of(&fleet, 1)).await;
    let tx = SigningData::from_config(SigningConfig::new(KEY, 0, true, false));
    let wrong = SigningData::from_config(SigningConfig::new([0x5D; 32], 0, true, false));
    let guided = set_mode(2.0);
    let mut refused = 0;
    // Unsigned, MAVLink 1 and wrong-key frames: no peer learned, no answer, nothing changes.
    let forged: Vec<Vec<u8>> = vec![
        unsigned(&gcs_heartbeat()),
        unsigned(&guided),
        mavlink1(&guided),
        signed(&wrong, 190, &guided),
        unsigned(&MavMessage::SET_MODE(SET_MODE_DATA {
            custom_mode: 2,
            target_system: 1,
            base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
        })),
    ];
    for f in &forged {
        g.raw(f).await;
        refused += 1;
        until(&fleet, |s| s.frames_unauthenticated == refused).await;
    }
    assert_eq!(mode(&fleet), Mode::Cruise);
    assert_eq!(
        g.recv(Duration::from_millis(200)).await,
        None,
        "no telemetry to a forger"
    );
    let s = fleet.stats(1).unwrap_or_default();
    assert_eq!((s.commands, s.messages_in), (0, 0), "{s:?}");

    // Signed with the key: obeyed, and answered with signed frames.
    let guided_signed = signed(&tx, 190, &guided);
    g.raw(&guided_signed).await;
    assert_eq!(g.ack().await, Some(MavResult::MAV_RESULT_ACCEPTED));
    assert_eq!(mode(&fleet), Mode::Guided);
    g.raw(&signed(&tx, 190, &set_mode(1.0))).await;
    assert_eq!(g.ack().await, Some(MavResult::MAV_RESULT_ACCEPTED));
    assert_eq!(mode(&fleet), Mode::Cruise);

    // Replayed GUIDED (captured above) and a stale one on a new stream: ignored.
    g.raw(&guided_signed).await;
    refused += 1;
    until(&fleet, |s| s.frames_unauthenticated == refused).await;
    let two_minutes = 120 * 100_000;
    g.raw(&signed_at(
        &KEY,
        now_timestamp() - two_minutes,
        191,
        &guided,
    ))
    .await;
    refused += 1;
    until(&fleet, |s| s.frames_unauthenticated == refused).await;
    assert_eq!(mode(&fleet), Mode::Cruise);
    // The same stale-dated stream one minute younger than the window edge would pass: the
    // refusal above is the timestamp, not the signature.
    g.raw(&signed_at(&KEY, now_timestamp() - 100_000, 192, &guided))
        .await;
    assert_eq!(g.ack().await, Some(MavResult::MAV_RESULT_ACCEPTED));
    assert_eq!(mode(&fleet), Mode::Guided);

    // SET_ATTITUDE_TARGET in GUIDED: forged ones leave the roll alone, a signed one rolls.
    let roll = 30f32.to_radians();
    let q = quaternion_from_euler(f64::from(roll), 0.0, 0.0);
    let sp = attitude_target(1, q, 0.4, 0);
    let before = fleet.stats(1).unwrap_or_default();
    for f in [unsigned(&sp), mavlink1(&sp), signed(&wrong, 190, &sp)] {
        g.raw(&f).await;
        refused += 1;
        until(&fleet, |s| s.frames_unauthenticated == refused).await;
    }
    let s = fleet.stats(1).unwrap_or_default();
    assert_eq!(s.setpoints_received, before.setpoints_received, "{s:?}");
    assert_eq!(s.setpoints_accepted, before.setpoints_accepted, "{s:?}");
    assert_eq!(fleet.true_state(1).map(|t| t.roll_rad), Some(0.0));
    let good = signed(&tx, 190, &sp);
    g.raw(&good).await;
    until(&fleet, |s| {
        s.setpoints_accepted == before.setpoints_accepted + 1
    })
    .await;
    // Replaying the accepted setpoint is refused too.
    g.raw(&good).await;
    refused += 1;
    let s = until(&fleet, |s| s.frames_unauthenticated == refused).await;
    assert_eq!(s.setpoints_accepted, before.setpoints_accepted + 1);
    fleet.shutdown().await;
}

#[tokio::test]
async fn telemetry_goes_only_to_peers_that_signed_and_is_signed() {
    let fleet = start(signed_fleet_config()).await;
    let mut g = Gcs::new(addr_of(&fleet, 1)).await;
    let tx = SigningData::from_config(SigningConfig::new(KEY, 0, true, false));
    g.raw(&signed(&tx, 190, &gcs_heartbeat())).await;
    // Every message verifies (Gcs::recv asserts it), and each stream's timestamps increase.
    let mut kinds = std::collections::BTreeSet::new();
    for _ in 0..40 {
        match g.recv(Duration::from_secs(2)).await {
            Some(m) => {
                kinds.insert(m.message_id());
            }
            None => panic!("no signed telemetry"),
        }
    }
    assert!(kinds.contains(&30) && kinds.contains(&33), "{kinds:?}");
    fleet.shutdown().await;
}

#[test]
fn key_file_problems_are_clear_errors() {
    let dir = std::env::temp_dir().join(format!("wingman-sitl-keys-{}", std::process::id()));
    if let Err(e) = std::fs::create_dir_all(&dir) {
        panic!("mkdir: {e}");
    }
    let base = "speedup = 1.0\n[origin]\nlat_deg = 47.0\nlon_deg = 8.0\nalt_m = 400.0\n[[vehicle]]\nsys_id = 1\nstate = [20.0, 0.0, 0.0, 0.0]\n";
    let write = |name: &str, body: &[u8], mode: u32| {
        let p = dir.join(name);
        if let Err(e) = std::fs::write(&p, body) {
            panic!("write: {e}");
        }
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            if let Err(e) = std::fs::set_permissions(&p, std::fs::Permissions::from_mode(mode)) {
                panic!("chmod: {e}");
            }
        }
        p
    };
    let hex = "a1".repeat(32);
    let ok = write("ok.key", format!("{hex}\n").as_bytes(), 0o600);
    let open = write("open.key", hex.as_bytes(), 0o644);
    let short = write("short.key", &hex.as_bytes()[..40], 0o600);
    let cfg = |p: &std::path::Path| {
        FleetConfig::from_toml_str(&format!(
            "{base}[signing]\nkey_file = {:?}\n",
            p.display().to_string()
        ))
    };
    match cfg(&ok) {
        Ok(c) => assert!(c.signing.is_some()),
        Err(e) => panic!("good key file refused: {e}"),
    }
    for (p, want) in [
        (&open, "mode 644"),
        (&short, "40 bytes"),
        (&dir.join("absent.key"), "cannot read"),
    ] {
        match cfg(p) {
            Ok(_) => panic!("{} accepted", p.display()),
            Err(e) => {
                let e = e.to_string();
                assert!(e.contains("signing.key_file") && e.contains(want), "{e}");
                assert!(!e.contains("a1a1"), "key shown: {e}");
            }
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

struct Kill(std::process::Child);

impl Drop for Kill {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

#[tokio::test]
async fn the_binary_takes_the_key_from_its_environment_variable() {
    use std::io::BufRead;
    let dir = std::env::temp_dir().join(format!("wingman-sitl-env-{}", std::process::id()));
    if let Err(e) = std::fs::create_dir_all(&dir) {
        panic!("mkdir: {e}");
    }
    let cfg = dir.join("fleet.toml");
    let toml = "speedup = 5.0\n[signing]\n[origin]\nlat_deg = 47.0\nlon_deg = 8.0\nalt_m = 400.0\n[[vehicle]]\nsys_id = 1\nstate = [20.0, 0.0, 0.0, 0.0]\n";
    if let Err(e) = std::fs::write(&cfg, toml) {
        panic!("write: {e}");
    }
    let bin = env!("CARGO_BIN_EXE_wingman-sitl");
    let env = wingman_common::signing_key::SITL_KEY_ENV;
    // Without the variable: a clear error naming it, and no fleet.
    let out = match std::process::Command::new(bin)
        .arg(&cfg)
        .env_remove(env)
        .output()
    {
        Ok(o) => o,
        Err(e) => panic!("cannot run wingman-sitl: {e}"),
    };
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains(env), "{err}");
    // With it: forged commands ignored, signed ones obeyed and answered signed.
    let hex: String = KEY.iter().map(|b| format!("{b:02x}")).collect();
    let child = match std::process::Command::new(bin)
        .arg(&cfg)
        .env(env, &hex)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
    {
        Ok(c) => Kill(c),
        Err(e) => panic!("cannot start wingman-sitl: {e}"),
    };
    let mut child = child;
    let Some(stdout) = child.0.stdout.take() else {
        panic!("no stdout")
    };
    let line = match std::io::BufReader::new(stdout).lines().next() {
        Some(Ok(l)) => l,
        other => panic!("no address line: {other:?}"),
    };
    let addr: SocketAddr = match line.split_whitespace().nth(3).map(str::parse) {
        Some(Ok(a)) => a,
        _ => panic!("bad line {line:?}"),
    };
    let mut g = Gcs::new(addr).await;
    let tx = SigningData::from_config(SigningConfig::new(KEY, 0, true, false));
    g.raw(&unsigned(&set_mode(2.0))).await;
    assert_eq!(
        g.recv(Duration::from_millis(300)).await,
        None,
        "answered a forger"
    );
    g.raw(&signed(&tx, 190, &set_mode(2.0))).await;
    assert_eq!(g.ack().await, Some(MavResult::MAV_RESULT_ACCEPTED));
    drop(child);
    let _ = std::fs::remove_dir_all(&dir);
}
