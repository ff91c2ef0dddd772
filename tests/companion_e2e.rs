//! End to end: the companion (`wingman::companion::run`) flies the bundled fake autopilot fleet
//! (`wingman_sitl`) over real loopback UDP, and the fleet's ground truth is checked. Every test
//! runs the fleet and the companion in lock-step on one simulated clock (a paused current-thread
//! runtime), so the tests run in parallel, faster than real time, and fly the same flight on
//! every run whatever the machine's load.

mod common;
use common::{require_pymavlink, root};

use std::io::{BufRead, BufReader};
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use tokio::net::UdpSocket;
use wingman::companion::{self, RunOptions};
use wingman::mission::MissionConfig;
use wingman::record::RunRecord;
use wingman_sitl::{Faults, Fleet, FleetConfig};

const SPEEDUP: f64 = 5.0;

/// Spawn the fleet, and the pacer that keeps simulated time from jumping more than 1 ms.
async fn start_fleet(file: &str) -> Fleet {
    let mut cfg = FleetConfig::from_file(root().join("configs").join(file)).expect("fleet config");
    cfg.speedup = SPEEDUP;
    tokio::spawn(wingman_common::pace(
        wingman_common::ScaledClock::starting_now(1.0),
        wingman_common::PACE_STEP_S,
    ));
    wingman_sitl::spawn(cfg).await.expect("fleet starts")
}

/// The shipped mission pointed at `fleet`, with `max_horizons`.
fn mission(fleet: &Fleet, max_horizons: usize) -> MissionConfig {
    let mut m = MissionConfig::load(&root().join("configs/mission_paper_exp1.toml"))
        .expect("mission config");
    m.mission.time_scale = SPEEDUP;
    m.tolerance.max_horizons = max_horizons;
    m.mission.handback_mode = None;
    for (sys, addr) in fleet.endpoints() {
        let v = m
            .vehicles
            .iter_mut()
            .find(|v| v.sys_id == sys)
            .expect("vehicle in mission");
        v.connection = format!("udpout:{addr}");
    }
    m
}

/// Largest true slot error relative to the true leader `leader`.
fn true_slot_error(fleet: &Fleet, m: &MissionConfig, leader: u8, skip: &[u8]) -> f64 {
    let l = fleet.true_state(leader).expect("leader state");
    m.vehicles
        .iter()
        .filter(|v| !skip.contains(&v.sys_id))
        .map(|v| {
            let t = fleet.true_state(v.sys_id).expect("state");
            let rel = v.slot.expect("custom slots");
            let base = m
                .vehicles
                .iter()
                .find(|w| w.sys_id == leader)
                .and_then(|w| w.slot)
                .unwrap_or([0.0; 4]);
            (rel[2] - base[2] - (t.x_m - l.x_m)).hypot(rel[3] - base[3] - (t.y_m - l.y_m))
        })
        .fold(0.0, f64::max)
}

fn min_true_pair(fleet: &Fleet, skip: &[u8]) -> f64 {
    let s: Vec<_> = fleet
        .true_states()
        .into_iter()
        .filter(|(id, _)| !skip.contains(id))
        .collect();
    let mut m = f64::INFINITY;
    for (i, (_, a)) in s.iter().enumerate() {
        for (_, b) in &s[i + 1..] {
            m = m.min((a.x_m - b.x_m).hypot(a.y_m - b.y_m));
        }
    }
    m
}

/// Fly `m` while `during` runs alongside (it sees the fleet; it must finish on its own);
/// the smallest true pair distance seen is returned with the record.
async fn fly<F: std::future::Future<Output = ()>>(
    fleet: &Fleet,
    m: MissionConfig,
    record_dir: Option<PathBuf>,
    during: F,
) -> (RunRecord, f64) {
    let min_pair = std::cell::Cell::new(f64::INFINITY);
    let watch = async {
        loop {
            min_pair.set(min_pair.get().min(min_true_pair(fleet, &[])));
            tokio::time::sleep(Duration::from_millis(2)).await;
        }
    };
    let run = companion::run(
        m,
        RunOptions {
            record_dir,
            keep_in_memory: true,
            ..RunOptions::default()
        },
        std::future::pending(),
    );
    let both = async {
        let (r, ()) = tokio::join!(run, during);
        r
    };
    let record = tokio::select! {
        r = both => r.expect("the companion flies"),
        _ = watch => unreachable!(),
    };
    (record, min_pair.get())
}

async fn closes_the_loop(fleet_file: &str) -> RunRecord {
    let fleet = start_fleet(fleet_file).await;
    let m = mission(&fleet, 6);
    let (record, min_pair) = fly(&fleet, m.clone(), None, async {}).await;
    let err = true_slot_error(&fleet, &m, 3, &[]);
    eprintln!("{fleet_file}: after {} horizons true largest slot error {err:.2} m, smallest true pair distance {min_pair:.2} m", record.horizons.len());
    assert_eq!(record.horizons.len(), 6);
    assert!(
        err <= 3.5,
        "{fleet_file}: true slot error {err:.2} m after 6 horizons"
    );
    assert!(
        min_pair >= 5.0,
        "{fleet_file}: true pair distance {min_pair:.2} m < Dsafe"
    );
    fleet.shutdown().await;
    record
}

#[tokio::test(start_paused = true)]
async fn experiment_1_closes_the_loop_over_udp() {
    closes_the_loop("fleet_paper_exp1.toml").await;
}

#[tokio::test(start_paused = true)]
async fn experiment_2_closes_the_loop_over_udp() {
    closes_the_loop("fleet_paper_exp2.toml").await;
}

/// The record as JSON, without the one thing a lock-step run may not repeat: wall-clock solve
/// times.
fn without_timing(r: &RunRecord) -> serde_json::Value {
    let mut v = serde_json::to_value(r).expect("record serializes");
    if let Some(hs) = v["horizons"].as_array_mut() {
        for h in hs {
            h["solve_ms"] = serde_json::Value::Null;
        }
    }
    v
}

#[test]
fn two_lock_step_flights_give_identical_records() {
    let flight = || {
        let rt = wingman_common::lockstep_runtime().expect("runtime");
        rt.block_on(closes_the_loop("fleet_paper_exp1.toml"))
    };
    let (a, b) = (flight(), flight());
    assert!(!a.horizons.is_empty() && !a.samples.is_empty());
    assert_eq!(
        without_timing(&a),
        without_timing(&b),
        "two lock-step flights differ"
    );
}

/// Sleep until the fleet's simulated clock reaches `t` s.
async fn until_sim(fleet: &Fleet, t: f64) {
    while fleet.sim_time_s() < t {
        tokio::time::sleep(Duration::from_millis(2)).await;
    }
}

async fn lost_and_back(lost: u8, expect_leader_while_lost: u8) {
    let fleet = start_fleet("fleet_paper_exp1.toml").await;
    let m = mission(&fleet, 12);
    let timeout = m.link.telemetry_timeout_s;
    let counts = Arc::new(Mutex::new((0u64, 0u64)));
    let during = {
        let fleet = &fleet;
        let counts = Arc::clone(&counts);
        async move {
            until_sim(fleet, 3.0).await;
            fleet
                .set_faults(
                    lost,
                    Faults {
                        lost: true,
                        ..Faults::default()
                    },
                )
                .expect("faults");
            // Once the companion has had time to notice (telemetry timeout + one horizon), no
            // setpoint may reach the lost vehicle until it is back.
            until_sim(fleet, 3.0 + timeout + 1.2).await;
            let before = fleet.stats(lost).expect("stats").setpoints_received;
            until_sim(fleet, 7.0).await;
            let after = fleet.stats(lost).expect("stats").setpoints_received;
            fleet.set_faults(lost, Faults::default()).expect("faults");
            *counts.lock().unwrap() = (before, after);
        }
    };
    let (record, _) = fly(&fleet, m.clone(), None, during).await;
    let (before, after) = *counts.lock().unwrap();
    let idx = m.index_of(lost).unwrap();
    let lead_idx = m.index_of(expect_leader_while_lost).unwrap();
    let excluded: Vec<_> = record
        .horizons
        .iter()
        .filter(|h| h.excluded.contains(&idx))
        .collect();
    eprintln!(
        "lost {lost}: excluded in horizons {:?}; setpoints received while lost {before} -> {after}; final setpoints {}",
        excluded.iter().map(|h| h.k).collect::<Vec<_>>(),
        fleet.stats(lost).unwrap().setpoints_received
    );
    assert!(!excluded.is_empty(), "the lost vehicle was never left out");
    assert!(
        excluded.iter().all(|h| h.leader == lead_idx),
        "leader while {lost} is lost should be {expect_leader_while_lost}"
    );
    assert_eq!(
        before, after,
        "setpoints reached vehicle {lost} while it was known to be lost"
    );
    let last = record.horizons.last().unwrap();
    assert!(
        last.excluded.is_empty(),
        "vehicle {lost} did not rejoin: {:?}",
        last.excluded
    );
    assert!(
        fleet.stats(lost).unwrap().setpoints_received > after,
        "no setpoints after rejoining"
    );
    // While it was lost the others kept their formation around the acting leader.
    let during_loss = excluded.last().unwrap();
    assert!(
        during_loss.max_slot_error_m < 6.0,
        "formation of the others degraded: {:.2} m",
        during_loss.max_slot_error_m
    );
    fleet.shutdown().await;
}

#[tokio::test(start_paused = true)]
async fn a_lost_wingman_is_left_out_and_rejoins() {
    lost_and_back(5, 3).await;
}

#[tokio::test(start_paused = true)]
async fn a_lost_leader_is_replaced_by_its_successor() {
    lost_and_back(3, 2).await;
}

/// A UDP relay between the companion and one vehicle: it forwards both ways, copies what the
/// companion sends to `tee` (a pymavlink listener), and injects `bad` datagrams towards the
/// companion every few milliseconds.
async fn relay(vehicle: SocketAddr, tee: Option<SocketAddr>, bad: Option<u8>) -> SocketAddr {
    let front = UdpSocket::bind("127.0.0.1:0").await.expect("bind");
    let back = UdpSocket::bind("127.0.0.1:0").await.expect("bind");
    let addr = front.local_addr().expect("addr");
    tokio::spawn(async move {
        let mut companion: Option<SocketAddr> = None;
        let mut a = [0u8; 2048];
        let mut b = [0u8; 2048];
        let mut tick = tokio::time::interval(Duration::from_millis(20));
        let mut next_bad = 0;
        let mut boot_ms = 0u32;
        loop {
            tokio::select! {
                r = front.recv_from(&mut a) => {
                    let Ok((n, from)) = r else { return };
                    companion = Some(from);
                    let _ = back.send_to(&a[..n], vehicle).await;
                    if let Some(t) = tee {
                        let _ = back.send_to(&a[..n], t).await;
                    }
                }
                r = back.recv_from(&mut b) => {
                    let Ok((n, from)) = r else { return };
                    if from == vehicle {
                        if let Some(t) = global_position_time(&b[..n]) {
                            boot_ms = boot_ms.max(t);
                        }
                        if let Some(c) = companion {
                            let _ = front.send_to(&b[..n], c).await;
                        }
                    }
                }
                _ = tick.tick() => {
                    if let (Some(c), Some(sys), true) = (companion, bad, boot_ms > 0) {
                        let frames = bad_frames(sys, boot_ms + 1);
                        let _ = front.send_to(&frames[next_bad % frames.len()], c).await;
                        next_bad += 1;
                    }
                }
            }
        }
    });
    addr
}

/// `time_boot_ms` of a GLOBAL_POSITION_INT in a datagram, if it holds one.
fn global_position_time(datagram: &[u8]) -> Option<u32> {
    use mavlink::dialects::common::MavMessage;
    use wingman::link::framing::{Decoded, Decoder};
    Decoder::datagram(datagram)
        .into_iter()
        .find_map(|d| match d {
            Decoded::Frame(f) => match f.msg {
                MavMessage::GLOBAL_POSITION_INT(g) => Some(g.time_boot_ms),
                _ => None,
            },
            _ => None,
        })
}

/// Frames no vehicle should be believed for, stamped just after the vehicle's latest real fix:
/// garbage, a bad CRC, a latitude out of range, NaN attitude, a teleport (also one that claims a
/// reboot), and telemetry from a system id that is not in the mission.
fn bad_frames(sys: u8, boot_ms: u32) -> Vec<Vec<u8>> {
    use mavlink::dialects::common::{
        MavMessage, ATTITUDE_DATA, GLOBAL_POSITION_INT_DATA, HEARTBEAT_DATA,
    };
    let frame = |sys_id: u8, msg: &MavMessage| {
        let mut v = Vec::new();
        let h = mavlink::MavHeader {
            system_id: u32::from(sys_id),
            component_id: 1,
            sequence: 0,
        };
        mavlink::write_v2_msg(&mut v, h, msg).expect("encode");
        v
    };
    let gp = |lat: i32, lon: i32| {
        MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
            time_boot_ms: boot_ms,
            lat,
            lon,
            alt: 588_000,
            relative_alt: 100_000,
            vx: 200,
            vy: 0,
            vz: 0,
            hdg: 0,
        })
    };
    let teleport_after_reboot = match gp(475_000_000, 86_000_000) {
        MavMessage::GLOBAL_POSITION_INT(mut g) => {
            g.time_boot_ms = 1;
            MavMessage::GLOBAL_POSITION_INT(g)
        }
        other => other,
    };
    let mut bad_crc = frame(sys, &gp(473_977_420, 85_455_940));
    let last = bad_crc.len() - 1;
    bad_crc[last] ^= 0xff;
    vec![
        b"\x00\xfe\x13garbage between frames\xfd\xfd".to_vec(),
        bad_crc,
        frame(sys, &gp(950_000_000, 85_455_940)),
        frame(
            sys,
            &MavMessage::ATTITUDE(ATTITUDE_DATA {
                time_boot_ms: boot_ms,
                roll: f32::NAN,
                pitch: 0.0,
                yaw: f32::NAN,
                rollspeed: 0.0,
                pitchspeed: 0.0,
                yawspeed: 0.0,
            }),
        ),
        frame(sys, &gp(475_000_000, 86_000_000)),
        // The same teleport claiming the vehicle just rebooted (time_boot_ms = 1).
        frame(sys, &teleport_after_reboot),
        frame(77, &MavMessage::HEARTBEAT(HEARTBEAT_DATA::default())),
        frame(77, &gp(473_977_420, 85_455_940)),
    ]
}

#[tokio::test(start_paused = true)]
async fn bad_input_is_rejected_and_pymavlink_decodes_the_plan_and_the_tlog() {
    require_pymavlink();
    let fleet = start_fleet("fleet_paper_exp1.toml").await;
    let mut m = mission(&fleet, 7);
    // pymavlink listens on the same link as vehicle 2 (through the relay's tee).
    let mut py = Command::new("python3")
        .arg(root().join("tests/py/listen_setpoints.py"))
        .arg("30")
        .stdout(Stdio::piped())
        .spawn()
        .expect("python3 starts");
    let mut lines = BufReader::new(py.stdout.take().expect("stdout")).lines();
    let first = lines.next().expect("a line").expect("utf-8");
    assert!(!first.contains("missing"), "{first}");
    let port: u16 = first
        .trim_start_matches("PORT ")
        .trim()
        .parse()
        .expect("port");
    let tee: SocketAddr = format!("127.0.0.1:{port}").parse().unwrap();
    let v2 = fleet
        .endpoints()
        .into_iter()
        .find(|(s, _)| *s == 2)
        .unwrap()
        .1;
    let relay_addr = relay(v2, Some(tee), Some(2)).await;
    m.vehicles
        .iter_mut()
        .find(|v| v.sys_id == 2)
        .unwrap()
        .connection = format!("udpout:{relay_addr}");

    let dir = std::env::temp_dir().join(format!("wingman-e2e-{}", std::process::id()));
    let (record, min_pair) = fly(&fleet, m.clone(), Some(dir.clone()), async {}).await;
    let err = true_slot_error(&fleet, &m, 3, &[]);
    eprintln!("with bad input: true slot error {err:.2} m, smallest pair {min_pair:.2} m");
    assert!(err <= 3.5, "bad input disturbed the formation: {err:.2} m");
    assert!(min_pair >= 5.0);
    assert!(
        record.horizons.iter().all(|h| h.excluded.is_empty()),
        "a vehicle was dropped"
    );
    for h in &record.horizons {
        for s in &h.states {
            assert!(
                s.is_finite() && s.x_m.abs() < 500.0 && s.y_m.abs() < 500.0,
                "a bad fix got through: {s:?}"
            );
        }
    }
    let _ = py.kill();
    let _ = py.wait();

    // Every SET_ATTITUDE_TARGET pymavlink decoded is one the companion commanded vehicle 2.
    let idx = m.index_of(2).unwrap();
    let mut planned: Vec<(f64, f64)> = record
        .horizons
        .iter()
        .flat_map(|h| {
            h.controls
                .iter()
                .map(move |c| (c[idx].thrust_n, c[idx].roll_rad))
        })
        .collect();
    planned.push((m.aircraft.trim_thrust_n(), 0.0));
    let mut decoded = 0;
    let mut matched_plan = 0;
    for line in lines.map_while(Result::ok) {
        let v: serde_json::Value = serde_json::from_str(&line).expect("json line");
        let f = |k: &str| v[k].as_f64().expect("number");
        assert_eq!(f("target_system"), 2.0);
        assert_eq!(f("src_system"), 250.0);
        assert_eq!(f("src_component"), 191.0);
        assert_eq!(
            f("type_mask"),
            7.0,
            "generic profile ignores body rates only"
        );
        assert!((f("norm") - 1.0).abs() < 1e-5);
        let (thrust, roll) = (f("thrust") * m.aircraft.thrust_max_n, f("roll"));
        let hit = planned
            .iter()
            .any(|(t, r)| (t - thrust).abs() < 0.01 && (r - roll).abs() < 1e-5);
        assert!(
            hit,
            "decoded thrust {thrust:.3} N roll {roll:.6} rad is not in the plan"
        );
        decoded += 1;
        if (thrust - m.aircraft.trim_thrust_n()).abs() > 0.01 || roll.abs() > 1e-5 {
            matched_plan += 1;
        }
    }
    eprintln!("pymavlink decoded {decoded} setpoints, {matched_plan} of them optimized controls");
    assert!(
        decoded >= 30 && matched_plan >= 20,
        "too few setpoints decoded: {decoded} ({matched_plan})"
    );

    // The .tlog reads back in pymavlink with every frame intact.
    let tlog = dir.join("flight.tlog");
    let frames = count_tlog_frames(&tlog);
    let out = Command::new("python3")
        .arg(root().join("tests/py/read_tlog.py"))
        .arg(&tlog)
        .output()
        .expect("python3");
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(
        out.status.success(),
        "pymavlink could not read the tlog: {text}"
    );
    let n: usize = text
        .split_whitespace()
        .next()
        .and_then(|w| w.parse().ok())
        .expect("count");
    eprintln!("tlog: {frames} records, pymavlink read {n}: {text}");
    assert_eq!(
        n, frames,
        "pymavlink read a different number of frames than were recorded"
    );
    assert!(
        text.contains("SET_ATTITUDE_TARGET=")
            && text.contains("GLOBAL_POSITION_INT=")
            && text.contains("HEARTBEAT=")
    );
    assert!(dir.join("run.json").is_file() && dir.join("trajectories.svg").is_file());
    let _ = std::fs::remove_dir_all(&dir);
    fleet.shutdown().await;
}

/// Records in a tlog: 8-byte timestamp, then one MAVLink frame whose length its header gives.
fn count_tlog_frames(path: &Path) -> usize {
    let b = std::fs::read(path).expect("tlog exists");
    let (mut i, mut n) = (0, 0);
    while i + 8 < b.len() {
        let f = &b[i + 8..];
        let len = match f[0] {
            0xfd => 12 + f[1] as usize + if f[2] & 1 != 0 { 13 } else { 0 },
            0xfe => 8 + f[1] as usize,
            other => panic!("record {n} at byte {i} does not start a frame: {other:#x}"),
        };
        i += 8 + len;
        n += 1;
    }
    assert_eq!(i, b.len(), "trailing bytes in the tlog");
    n
}
