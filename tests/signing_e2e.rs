//! Signing end to end over real loopback UDP: the companion and the bundled fake autopilot fleet
//! share a key from a key file (mode 600) and fly experiment 1 signed, while a forger sends
//! unsigned and wrong-key DO_SET_MODE and SET_ATTITUDE_TARGET straight to a vehicle's port, and
//! a relay in front of another vehicle slips unsigned and wrong-key position reports (100 s
//! ahead, 3 km off) into the companion's link. The forged commands change nothing at the
//! vehicle, the forged fixes nothing in the plan, the formation forms, every frame in the tlog
//! is signed, and the forged fixes are in the rejects file, not the tlog. Lock-step simulated
//! time, as in `companion_e2e.rs`.

mod common;
use common::{require_pymavlink, root};

use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;
use std::time::Duration;

use mavlink::dialects::common::{
    MavCmd, MavMessage, MavModeFlag, COMMAND_LONG_DATA, GLOBAL_POSITION_INT_DATA,
    SET_ATTITUDE_TARGET_DATA,
};
use mavlink::MavHeader;
use tokio::net::UdpSocket;
use wingman::companion::{self, RunOptions};
use wingman::link::framing::{encode_v2, Decoded, Decoder, Encoder, Signing};
use wingman::link::SigningSettings;
use wingman::mission::MissionConfig;
use wingman_sitl::config::SigningConfig;
use wingman_sitl::{Fleet, FleetConfig, Mode};

const SPEEDUP: f64 = 5.0;
const KEY: [u8; 32] = [0xA7; 32];

fn key_file(dir: &Path) -> PathBuf {
    std::fs::create_dir_all(dir).expect("temp dir");
    let p = dir.join("wingman.key");
    let hex: String = KEY.iter().map(|b| format!("{b:02x}")).collect();
    std::fs::write(&p, format!("{hex}\n")).expect("key file");
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o600)).expect("chmod");
    }
    p
}

async fn start_fleet(key: &Path) -> Fleet {
    let mut cfg =
        FleetConfig::from_file(root().join("configs/fleet_paper_exp1.toml")).expect("fleet config");
    cfg.speedup = SPEEDUP;
    cfg.signing = Some(SigningConfig {
        key_file: Some(key.to_path_buf()),
        ..SigningConfig::default()
    });
    tokio::spawn(wingman_common::pace(
        wingman_common::ScaledClock::starting_now(1.0),
        wingman_common::PACE_STEP_S,
    ));
    wingman_sitl::spawn(cfg).await.expect("fleet starts")
}

fn endpoint(fleet: &Fleet, sys: u8) -> SocketAddr {
    fleet
        .endpoints()
        .into_iter()
        .find(|(s, _)| *s == sys)
        .expect("vehicle")
        .1
}

fn hdr(sys: u8, comp: u8) -> MavHeader {
    MavHeader {
        system_id: u32::from(sys),
        component_id: comp,
        sequence: 0,
    }
}

/// A position report of vehicle `sys` dated `boot_ms`, about 3 km north of the origin.
fn forged_fix(boot_ms: u32) -> MavMessage {
    MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
        time_boot_ms: boot_ms,
        lat: 473_977_420 + 270_000,
        lon: 85_455_940,
        alt: 588_000,
        relative_alt: 100_000,
        vx: 2000,
        vy: 0,
        vz: 0,
        hdg: 0,
    })
}

/// A relay in front of `vehicle` that passes everything both ways and slips forged fixes of
/// `sys` (unsigned, and signed with a wrong key) to the companion every 20 ms.
async fn forging_relay(vehicle: SocketAddr, sys: u8) -> SocketAddr {
    let front = UdpSocket::bind("127.0.0.1:0").await.expect("bind");
    let back = UdpSocket::bind("127.0.0.1:0").await.expect("bind");
    let addr = front.local_addr().expect("addr");
    tokio::spawn(async move {
        let mut wrong =
            Encoder::new(sys, 1).with_signing(Some(Arc::new(Signing::new([0xA8; 32], 0, false))));
        let mut companion: Option<SocketAddr> = None;
        let (mut a, mut b) = ([0u8; 2048], [0u8; 2048]);
        let mut tick = tokio::time::interval(Duration::from_millis(20));
        let mut boot_ms = 0u32;
        let mut n = 0u32;
        loop {
            tokio::select! {
                r = front.recv_from(&mut a) => {
                    let Ok((len, from)) = r else { return };
                    companion = Some(from);
                    let _ = back.send_to(&a[..len], vehicle).await;
                }
                r = back.recv_from(&mut b) => {
                    let Ok((len, _)) = r else { return };
                    for d in Decoder::datagram(&b[..len]) {
                        if let Decoded::Frame(f) = d {
                            if let MavMessage::GLOBAL_POSITION_INT(g) = f.msg {
                                boot_ms = boot_ms.max(g.time_boot_ms);
                            }
                        }
                    }
                    if let Some(c) = companion {
                        let _ = front.send_to(&b[..len], c).await;
                    }
                }
                _ = tick.tick() => {
                    if let (Some(c), true) = (companion, boot_ms > 0) {
                        let fix = forged_fix(boot_ms + 100_000);
                        let bytes = if n.is_multiple_of(2) {
                            encode_v2(hdr(sys, 1), &fix)
                        } else {
                            wrong.encode(&fix)
                        };
                        n += 1;
                        let _ = front.send_to(&bytes, c).await;
                    }
                }
            }
        }
    });
    addr
}

/// Unsigned and wrong-key CRUISE commands and full-bank setpoints, straight to `to`.
fn forged_commands(sys: u8) -> Vec<Vec<u8>> {
    let base = f32::from(MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits());
    let cruise = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: base,
        param2: 1.0,
        command: MavCmd::MAV_CMD_DO_SET_MODE,
        target_system: sys,
        target_component: 1,
        ..Default::default()
    });
    let q = wingman_common::quat::from_euler(1.0, 0.0, 0.0);
    let bank = MavMessage::SET_ATTITUDE_TARGET(SET_ATTITUDE_TARGET_DATA {
        q: [q[0] as f32, q[1] as f32, q[2] as f32, q[3] as f32],
        thrust: 1.0,
        target_system: sys,
        target_component: 1,
        ..Default::default()
    });
    let mut wrong =
        Encoder::new(250, 191).with_signing(Some(Arc::new(Signing::new([0xA8; 32], 0, false))));
    vec![
        encode_v2(hdr(250, 191), &cruise),
        encode_v2(hdr(250, 191), &bank),
        wrong.encode(&cruise),
        wrong.encode(&bank),
    ]
}

fn tlog_frames(path: &Path) -> Vec<Vec<u8>> {
    let b = std::fs::read(path).expect("tlog exists");
    let (mut i, mut out) = (0, Vec::new());
    while i + 8 < b.len() {
        let f = &b[i + 8..];
        let len = match f[0] {
            0xfd => 12 + f[1] as usize + if f[2] & 1 != 0 { 13 } else { 0 },
            0xfe => 8 + f[1] as usize,
            other => panic!("record at byte {i} does not start a frame: {other:#x}"),
        };
        out.push(f[..len].to_vec());
        i += 8 + len;
    }
    assert_eq!(i, b.len(), "trailing bytes in {}", path.display());
    out
}

/// Whether a signed frame's signature matches the key (timestamps not judged).
fn signature_ok(raw: &[u8]) -> bool {
    let mut m = mavlink::MAVLinkV2MessageRaw::new();
    m.as_mut_slice()[..raw.len()].copy_from_slice(raw);
    let mut sig = [0u8; 6];
    m.calculate_signature(&KEY, &mut sig);
    sig == m.signature_value()
}

fn pymavlink_reads(path: &Path) -> String {
    let out = Command::new("python3")
        .arg(root().join("tests/py/read_tlog.py"))
        .arg(path)
        .output()
        .expect("python3");
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(
        out.status.success(),
        "pymavlink cannot read {}: {text}",
        path.display()
    );
    text
}

#[tokio::test(start_paused = true)]
async fn signed_companion_flies_the_fleet_and_forgeries_change_nothing() {
    require_pymavlink();
    let dir = std::env::temp_dir().join(format!("wingman-signing-e2e-{}", std::process::id()));
    let key = key_file(&dir);
    let fleet = start_fleet(&key).await;
    let mut m = MissionConfig::load(&root().join("configs/mission_paper_exp1.toml"))
        .expect("mission config");
    m.mission.time_scale = SPEEDUP;
    m.tolerance.max_horizons = 6;
    m.mission.handback_mode = None;
    m.link.signing = Some(SigningSettings {
        key_file: Some(key.clone()),
        ..SigningSettings::default()
    });
    for (sys, addr) in fleet.endpoints() {
        let v = m
            .vehicles
            .iter_mut()
            .find(|v| v.sys_id == sys)
            .expect("vehicle");
        v.connection = format!("udpout:{addr}");
    }
    let relay = forging_relay(endpoint(&fleet, 2), 2).await;
    m.vehicles
        .iter_mut()
        .find(|v| v.sys_id == 2)
        .expect("v2")
        .connection = format!("udpout:{relay}");
    m.validate().expect("the signed mission validates");

    let target = endpoint(&fleet, 4);
    let forger = UdpSocket::bind("127.0.0.1:0").await.expect("bind");
    let forged = forged_commands(4);
    let during = async {
        let mut sent = 0u64;
        let mut guided_seen_after_forgery = 0;
        while fleet.sim_time_s() < 5.5 {
            tokio::time::sleep(Duration::from_millis(10)).await;
            if fleet.sim_time_s() < 2.0 {
                continue;
            }
            forger
                .send_to(&forged[sent as usize % forged.len()], target)
                .await
                .expect("send");
            sent += 1;
            if fleet.true_state(4).map(|t| t.mode) == Some(Mode::Guided) {
                guided_seen_after_forgery += 1;
            }
        }
        // Vehicle 4 was in GUIDED at every forgery, and refused every forged frame.
        assert!(sent >= 40, "forged {sent}");
        assert_eq!(
            guided_seen_after_forgery, sent,
            "a forged CRUISE was obeyed"
        );
        for _ in 0..200 {
            if fleet.stats(4).expect("stats").frames_unauthenticated >= sent {
                break;
            }
            tokio::time::sleep(Duration::from_millis(1)).await;
        }
        let s = fleet.stats(4).expect("stats");
        assert_eq!(s.frames_unauthenticated, sent, "{s:?}");
    };
    let run = companion::run(
        m.clone(),
        RunOptions {
            record_dir: Some(dir.clone()),
            keep_in_memory: true,
            ..RunOptions::default()
        },
        std::future::pending(),
    );
    let (record, ()) = tokio::join!(run, during);
    let record = record.expect("the companion flies signed");
    assert_eq!(record.horizons.len(), 6);
    // No vehicle was left out and no forged fix reached the plan.
    for h in &record.horizons {
        assert!(
            h.excluded.is_empty(),
            "a vehicle was dropped: {:?}",
            h.excluded
        );
        for s in &h.states {
            assert!(
                s.is_finite() && s.x_m.abs() < 500.0 && s.y_m.abs() < 500.0,
                "a forged fix got through: {s:?}"
            );
        }
    }
    let l = fleet.true_state(3).expect("leader");
    let err = m
        .vehicles
        .iter()
        .map(|v| {
            let t = fleet.true_state(v.sys_id).expect("state");
            let s = v.slot.expect("slot");
            (s[2] - (t.x_m - l.x_m)).hypot(s[3] - (t.y_m - l.y_m))
        })
        .fold(0.0, f64::max);
    eprintln!("signed flight: true largest slot error {err:.2} m after 6 horizons");
    assert!(err <= 3.5, "true slot error {err:.2} m");
    for (sys, _) in fleet.endpoints() {
        let s = fleet.stats(sys).expect("stats");
        assert!(s.setpoints_accepted > 0, "vehicle {sys}: {s:?}");
        if sys != 4 {
            assert_eq!(
                s.frames_unauthenticated, 0,
                "vehicle {sys} refused the companion: {s:?}"
            );
        }
    }

    // The tlog holds only signed frames (everything sent, everything accepted), each verifying
    // with the key; the forged fixes are in the rejects file; pymavlink reads both.
    let tlog = dir.join("flight.tlog");
    let rejects = dir.join("flight.rejects.tlog");
    let frames = tlog_frames(&tlog);
    assert!(frames.len() > 1000, "{} frames", frames.len());
    let mut forged_in_tlog = 0;
    for raw in &frames {
        assert!(
            raw[0] == 0xfd && raw[2] & 1 == 1,
            "unsigned frame in the tlog"
        );
        for d in Decoder::datagram(raw) {
            match d {
                Decoded::Frame(f) => {
                    // The signature only: the companion's five links each have their own
                    // timestamps, interleaved in the one tlog.
                    assert!(signature_ok(raw), "{:?}", f.msg);
                    if let MavMessage::GLOBAL_POSITION_INT(g) = f.msg {
                        forged_in_tlog += usize::from(g.lat > 473_977_420 + 100_000);
                    }
                }
                Decoded::Discard(d) => panic!("tlog frame does not decode: {d}"),
            }
        }
    }
    assert_eq!(forged_in_tlog, 0, "forged fixes recorded as received");
    // The rejects file: the forged fixes (unsigned or wrong key), and at most a few genuine,
    // correctly signed fixes the link refused on their own merits (a repeated time_boot_ms).
    let refused = tlog_frames(&rejects);
    let (mut forged, mut genuine) = (0, 0);
    for raw in &refused {
        match &Decoder::datagram(raw)[..] {
            [Decoded::Frame(f)] => match &f.msg {
                MavMessage::GLOBAL_POSITION_INT(g) if g.lat > 473_977_420 + 100_000 => {
                    assert!(
                        raw[2] & 1 == 0 || !signature_ok(raw),
                        "a forged fix verifies"
                    );
                    forged += 1;
                }
                m => {
                    assert!(raw[2] & 1 == 1 && signature_ok(raw), "reject {m:?}");
                    genuine += 1;
                }
            },
            d => panic!("reject record does not decode: {d:?}"),
        }
    }
    assert!(forged >= 20, "{forged} forged fixes in the rejects file");
    assert!(genuine <= 20, "{genuine} genuine fixes refused");
    let text = pymavlink_reads(&tlog);
    assert!(text.contains("SET_ATTITUDE_TARGET=") && text.contains("GLOBAL_POSITION_INT="));
    let text = pymavlink_reads(&rejects);
    assert!(text.starts_with(&refused.len().to_string()), "{text}");
    eprintln!(
        "tlog {} frames, all signed; rejects {forged} forged + {genuine} genuine; pymavlink: {text}",
        frames.len()
    );
    fleet.shutdown().await;
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_key_in_the_mission_toml_is_refused_with_directions() {
    let text =
        std::fs::read_to_string(root().join("configs/mission_paper_exp1.toml")).expect("mission");
    let with_key = format!(
        "{text}\n[link.signing]\nsecret_key_hex = \"{}\"\n",
        "c3".repeat(32)
    );
    let e = MissionConfig::from_toml(&with_key, "mission.toml")
        .expect_err("a key in the TOML")
        .to_string();
    assert!(
        e.contains("secret_key_hex") && e.contains("key_file") && e.contains("WINGMAN_SIGNING_KEY"),
        "{e}"
    );
    assert!(!e.contains("c3c3"), "the key was echoed: {e}");
}
