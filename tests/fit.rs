//! `wingman fit` against flights with known parameters:
//! - a tlog written with the real encoders and tlog writer from wingman's own lagged model
//!   (quadratic drag, roll lag and rate limit), which the bundled fleet cannot fly: every
//!   parameter is recovered within 5 %;
//! - a real recording over loopback UDP of the bundled fleet (`wingman_sitl`, roll lag 0.5 s,
//!   constant drag): the roll lag is recovered within 5 % and the speed law is reported as not
//!   identified;
//! - the companion's own `flight.tlog` of the paper's experiment through that fleet: the roll
//!   lag within 5 % for a chosen vehicle;
//! - malformed tlogs give an error naming the byte offset, from the library and the binary.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use mavlink::dialects::common::{
    MavCmd, MavMessage, MavModeFlag, ATTITUDE_DATA, COMMAND_LONG_DATA, GLOBAL_POSITION_INT_DATA,
    HEARTBEAT_DATA, VFR_HUD_DATA,
};
use rand::{Rng, SeedableRng};
use serde::Deserialize;
use tokio::net::UdpSocket;

use wingman::fit::{fit_bytes, fit_file, FitOptions};
use wingman::link::config::{Profile, VehicleLink};
use wingman::link::framing::{Decoded, Decoder, Encoder};
use wingman::link::setpoint::attitude_target;
use wingman::link::tlog::Tlog;
use wingman::model::lagged::Flight;
use wingman::model::{wrap_pi, AircraftParams, Control, DragLaw, State, TurnLaw};

/// The flights share two cores: one at a time.
static NET: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());

/// The fragment as a config reads it.
#[derive(Deserialize)]
struct Fragment {
    aircraft: AircraftParams,
}

fn parse_fragment(text: &str) -> AircraftParams {
    toml::from_str::<Fragment>(text)
        .unwrap_or_else(|e| panic!("the fragment is not a valid [aircraft] table: {e}\n{text}"))
        .aircraft
}

fn temp(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("wingman-fit-{}-{name}", std::process::id()))
}

/// plane_v_commanded.toml's aircraft: 2 kg, 22 m/s trim at 4 N, roll lag 0.4 s, 1.2 rad/s;
/// with a 0.15 s roll dead time and turning at 0.8 of the coordinated rate.
fn plane() -> AircraftParams {
    AircraftParams {
        g_mps2: 9.8,
        weight_n: 20.0,
        drag: DragLaw::Quadratic,
        drag_n: 4.0,
        drag_ref_speed_mps: 22.0,
        thrust_min_n: 1.2,
        thrust_max_n: 12.0,
        roll_max_rad: 0.785,
        roll_tau_s: 0.4,
        roll_rate_max_rad_s: 1.2,
        roll_delay_s: 0.15,
        turn_gain: 0.8,
        speed_min_mps: 8.0,
        turn_law: TurnLaw::Tan,
    }
}

/// Fly `p` through roll steps, then throttle steps, as an ArduPlane would be commanded by the
/// companion; write what a ground station would log: the companion's SET_ATTITUDE_TARGET at
/// 10 Hz (ArduPlane encoding), the vehicle's ATTITUDE, GLOBAL_POSITION_INT and VFR_HUD at 25 Hz,
/// with a little sensor noise.
fn synthetic_tlog(p: &AircraftParams, path: &Path) {
    const SYS: u8 = 1;
    let link = VehicleLink {
        sys_id: SYS,
        component_id: 1,
        connection: "udpout:127.0.0.1:14550".into(),
        profile: Profile::ArdupilotPlane,
        thrust_max_n: p.thrust_max_n,
        roll_max_rad: p.roll_max_rad,
    };
    // (roll rad, throttle, hold s)
    let mut schedule: Vec<(f64, f64, f64)> = vec![(0.0, 1.0 / 3.0, 3.0)];
    for roll in [0.6, -0.6, 0.0, 0.7, 0.2, 0.0] {
        schedule.push((roll, 1.0 / 3.0, 4.0));
    }
    for thr in [0.5, 0.3, 0.45, 0.6, 0.75, 0.4] {
        schedule.push((0.0, thr, 45.0));
    }
    let tlog = Tlog::create(path).expect("tlog");
    let mut companion = Encoder::new(250, 191);
    let mut vehicle = Encoder::new(SYS, 1);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let epoch_us: u64 = 1_765_000_000_000_000;
    let stamp = |t: f64| epoch_us + (t * 1e6).round() as u64;
    let mut s = State::new(22.0, 0.0, 0.0, 0.0);
    let dt = 0.02;
    let mut tick: u64 = 0;
    for (roll, thr, hold) in schedule {
        let u = Control::new(thr * p.thrust_max_n, roll);
        let steps = (hold / dt).round() as u64;
        // One flight per command (the dead time runs from the change).
        let (flight, t_start) = (Flight::new(p, &s, &u), tick as f64 * dt);
        for _ in 0..steps {
            let t = tick as f64 * dt;
            if tick.is_multiple_of(5) {
                let m = attitude_target(&link, u, Some(s.psi_rad), (t * 1000.0) as u32);
                tlog.record_at(
                    stamp(t),
                    &companion.encode(&MavMessage::SET_ATTITUDE_TARGET(m)),
                );
            }
            tick += 1;
            let t = tick as f64 * dt;
            s = flight.at(t - t_start);
            if tick.is_multiple_of(2) {
                let boot = (t * 1000.0).round() as u32;
                let (vn, ve) = (s.v_mps * s.psi_rad.cos(), s.v_mps * s.psi_rad.sin());
                let noise = |rng: &mut rand_chacha::ChaCha8Rng, a: f64| rng.random_range(-a..a);
                let msgs = [
                    MavMessage::ATTITUDE(ATTITUDE_DATA {
                        time_boot_ms: boot,
                        roll: (s.roll_rad + noise(&mut rng, 0.004)) as f32,
                        yaw: wrap_pi(s.psi_rad) as f32,
                        ..ATTITUDE_DATA::default()
                    }),
                    MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
                        time_boot_ms: boot,
                        lat: -353_632_610,
                        lon: 1_491_652_300,
                        vx: (vn * 100.0).round() as i16,
                        vy: (ve * 100.0).round() as i16,
                        ..GLOBAL_POSITION_INT_DATA::default()
                    }),
                    MavMessage::VFR_HUD(VFR_HUD_DATA {
                        airspeed: (s.v_mps + noise(&mut rng, 0.15)) as f32,
                        groundspeed: s.v_mps as f32,
                        throttle: (thr * 100.0).round() as u16,
                        ..VFR_HUD_DATA::default()
                    }),
                ];
                for m in &msgs {
                    // Received 3 ms after the vehicle stamped it.
                    tlog.record_at(stamp(t + 0.003), &vehicle.encode(m));
                }
            }
        }
    }
    tlog.flush().expect("flush");
}

fn within(what: &str, got: f64, want: f64, tol: f64) {
    let rel = (got / want - 1.0).abs();
    assert!(
        rel <= tol,
        "{what}: fitted {got}, true {want} ({:.1} % off)",
        rel * 100.0
    );
}

#[test]
fn recovers_the_lagged_models_parameters_from_a_synthetic_flight() {
    let p = plane();
    let path = temp("synthetic.tlog");
    synthetic_tlog(&p, &path);
    let fit = fit_file(&path, FitOptions::default()).expect("fits");
    let text = fit.fragment();
    eprintln!("{text}");
    let got = parse_fragment(&text);
    assert_eq!(
        Some(got),
        fit.params().map(|q| parse_fragment(&toml_of(&q)))
    );
    assert_eq!(got.drag, DragLaw::Quadratic);
    assert_eq!(got.turn_law, TurnLaw::Tan);
    assert_eq!(got.weight_n, 20.0);
    within("roll_tau_s", got.roll_tau_s, p.roll_tau_s, 0.05);
    within(
        "roll_rate_max_rad_s",
        got.roll_rate_max_rad_s,
        p.roll_rate_max_rad_s,
        0.05,
    );
    within("roll_delay_s", got.roll_delay_s, p.roll_delay_s, 0.05);
    within("turn_gain", got.turn_gain, p.turn_gain, 0.05);
    within("thrust_max_n", got.thrust_max_n, p.thrust_max_n, 0.05);
    // drag_ref_speed_mps is a choice (the trim at the mean throttle): compare the drag law.
    for v in [18.0, 22.0, 30.0] {
        within(
            &format!("drag at {v} m/s"),
            got.drag_at(v),
            p.drag_at(v),
            0.05,
        );
    }
    within(
        "thrust_min_n (throttle 0.3)",
        got.thrust_min_n,
        0.3 * 12.0,
        0.05,
    );
    within("roll_max_rad", got.roll_max_rad, 0.7, 1e-3);

    // The binary prints the same fragment.
    let out = Command::new(env!("CARGO_BIN_EXE_wingman"))
        .arg("fit")
        .arg(&path)
        .args(["--sys-id", "1", "--weight-n", "20"])
        .output()
        .expect("wingman runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(String::from_utf8_lossy(&out.stdout), text);
    let _ = std::fs::remove_file(&path);
}

/// A fragment of `p` (only to compare `Fit::params` with the printed text through one parser).
fn toml_of(p: &AircraftParams) -> String {
    #[derive(serde::Serialize)]
    struct F<'a> {
        aircraft: &'a AircraftParams,
    }
    let text = toml::to_string(&F { aircraft: p }).expect("serializes");
    // Round the way the fragment does: four significant digits.
    let mut out = String::new();
    for line in text.lines() {
        match line.split_once(" = ") {
            Some((k, v)) if v.parse::<f64>().is_ok() => {
                out.push_str(&format!(
                    "{k} = {}\n",
                    wingman::fit::num(v.parse().expect("number"))
                ));
            }
            _ => {
                out.push_str(line);
                out.push('\n');
            }
        }
    }
    out
}

#[test]
fn a_malformed_tlog_is_an_error_naming_the_byte_offset() {
    let p = plane();
    let path = temp("malformed-src.tlog");
    synthetic_tlog(&p, &path);
    let good = std::fs::read(&path).expect("read");
    let _ = std::fs::remove_file(&path);
    // Cut in the middle of the last record.
    let records = wingman::fit::read::parse(&good).expect("good tlog").records;
    let last = records.last().expect("records").offset;
    let cut = &good[..good.len() - 5];
    let e = fit_bytes(cut, FitOptions::default())
        .expect_err("truncated")
        .to_string();
    assert!(
        e.contains(&format!("byte offset {last}")) && e.contains("truncated"),
        "{e}"
    );
    // Garbage where the third record should start.
    let third = records[2].offset;
    let mut bad = good[..third].to_vec();
    bad.extend_from_slice(b"this is not a tlog record at all");
    let e = fit_bytes(&bad, FitOptions::default())
        .expect_err("garbage")
        .to_string();
    assert!(e.contains(&format!("byte offset {}", third + 8)), "{e}");
    // Not a tlog at all, through the binary: exit 2 and the offset, no panic.
    let path = temp("garbage.tlog");
    std::fs::write(&path, b"\x89PNG\r\n\x1a\n and then some more bytes").expect("write");
    let out = Command::new(env!("CARGO_BIN_EXE_wingman"))
        .arg("fit")
        .arg(&path)
        .output()
        .expect("wingman runs");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("byte offset 8") && !err.contains("panicked"),
        "{err}"
    );
    // Truncated, through the binary.
    std::fs::write(&path, cut).expect("write");
    let out = Command::new(env!("CARGO_BIN_EXE_wingman"))
        .arg("fit")
        .arg(&path)
        .output()
        .expect("wingman runs");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains(&format!("byte offset {last}")), "{err}");
    // A file that does not exist.
    let _ = std::fs::remove_file(&path);
    let e = fit_file(&path, FitOptions::default()).expect_err("missing");
    assert!(e.to_string().contains("cannot read"), "{e}");
    // Several vehicles and no --sys-id: asked to choose.
    let mut two = good.clone();
    let mut other = Encoder::new(9, 1);
    two.extend_from_slice(&1_765_000_000_000_000u64.to_be_bytes());
    two.extend(other.encode(&MavMessage::ATTITUDE(ATTITUDE_DATA::default())));
    let e = fit_bytes(&two, FitOptions::default()).expect_err("ambiguous");
    assert!(e.to_string().contains("--sys-id"), "{e}");
    assert!(fit_bytes(
        &two,
        FitOptions {
            sys_id: Some(1),
            ..FitOptions::default()
        }
    )
    .is_ok());
}

const FLEET: &str = r#"
speedup = 5.0
[origin]
lat_deg = 47.397742
lon_deg = 8.545594
alt_m = 488.0
[rates_hz]
attitude = 25.0
global_position_int = 25.0
vfr_hud = 10.0
[aircraft]
g_mps2 = 9.8
drag_n = 4.0
weight_n = 20.0
thrust_max_n = 12.0
roll_max_rad = 0.8
speed_min_mps = 8.0
turn_law = "tan"
[plant]
roll_tau_s = 0.5
[[vehicle]]
sys_id = 7
state = [22.0, 0.0, 0.0, 0.0]
endpoint = "udp:127.0.0.1:0"
"#;

/// Drive one bundled-fleet vehicle through roll steps over loopback UDP, acting as the
/// companion (its encoders and tlog writer), paced by the vehicle's telemetry.
async fn record_fleet_flight(path: &Path) {
    let cfg = wingman_sitl::FleetConfig::from_toml_str(FLEET).expect("fleet config");
    let fleet = wingman_sitl::spawn(cfg).await.expect("fleet starts");
    let (sys, addr) = fleet.endpoints()[0];
    let sock = UdpSocket::bind("127.0.0.1:0").await.expect("bind");
    let tlog = Tlog::create(path).expect("tlog");
    let mut enc = Encoder::new(250, 191);
    let link = VehicleLink {
        sys_id: sys,
        component_id: 1,
        connection: format!("udpout:{addr}"),
        profile: Profile::Generic,
        thrust_max_n: 12.0,
        roll_max_rad: 0.8,
    };
    let send = |enc: &mut Encoder, m: MavMessage| {
        let bytes = enc.encode(&m);
        tlog.record(&bytes);
        bytes
    };
    let hb = send(&mut enc, MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()));
    sock.send_to(&hb, addr).await.expect("send");
    let guided = send(
        &mut enc,
        MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            command: MavCmd::MAV_CMD_DO_SET_MODE,
            param1: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits() as f32,
            param2: 2.0,
            target_system: sys,
            target_component: 1,
            ..COMMAND_LONG_DATA::default()
        }),
    );
    sock.send_to(&guided, addr).await.expect("send");
    // (from s after the first telemetry, roll rad)
    let schedule = [(0.0, 0.0), (1.0, 0.5), (4.0, -0.4), (7.0, 0.3), (10.0, 0.0)];
    let end_s = 13.0;
    let trim = Control::new(4.0, 0.0);
    let mut buf = [0u8; 2048];
    let mut start_ms: Option<u32> = None;
    let mut next_ms = 0u32;
    loop {
        let (n, _) = sock.recv_from(&mut buf).await.expect("recv");
        let mut boot = None;
        for d in Decoder::datagram(&buf[..n]) {
            if let Decoded::Frame(f) = d {
                tlog.record(&f.raw);
                if let MavMessage::ATTITUDE(a) = &f.msg {
                    boot = Some(a.time_boot_ms);
                }
            }
        }
        let Some(boot) = boot else { continue };
        let start = *start_ms.get_or_insert(boot);
        let t = f64::from(boot - start) / 1000.0;
        if t >= end_s {
            break;
        }
        if boot >= next_ms {
            next_ms = boot + 100;
            let roll = schedule
                .iter()
                .rev()
                .find(|(from, _)| t >= *from)
                .map_or(0.0, |s| s.1);
            let m = attitude_target(&link, Control::new(trim.thrust_n, roll), None, boot);
            let bytes = send(&mut enc, MavMessage::SET_ATTITUDE_TARGET(m));
            sock.send_to(&bytes, addr).await.expect("send");
        }
    }
    let stats = fleet.stats(sys).expect("stats");
    assert!(
        stats.setpoints_accepted > 100 && stats.setpoint_timeouts == 0,
        "the vehicle did not fly the steps in GUIDED: {stats:?}"
    );
    tlog.flush().expect("flush");
    fleet.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn recovers_the_roll_lag_of_a_bundled_fleet_recording() {
    let _serial = NET.lock().await;
    let path = temp("fleet.tlog");
    tokio::time::timeout(Duration::from_secs(120), record_fleet_flight(&path))
        .await
        .expect("the recording finished (hang guard)");
    let fit = fit_file(&path, FitOptions::default()).expect("fits");
    let text = fit.fragment();
    eprintln!("{text}");
    let got = parse_fragment(&text);
    let roll = fit.roll.expect("roll fitted").model;
    within("roll_tau_s", roll.tau_s, 0.5, 0.05);
    within("roll_tau_s (printed)", got.roll_tau_s, 0.5, 0.05);
    assert!(
        got.roll_delay_s < 0.02,
        "no dead time in the fleet: {}",
        got.roll_delay_s
    );
    within("turn_gain", got.turn_gain, 1.0, 0.05);
    assert_eq!(
        got.roll_rate_max_rad_s, 0.0,
        "the fleet's roll has no rate limit"
    );
    assert_eq!(got.turn_law, TurnLaw::Tan);
    // One throttle only (and constant drag): the speed law is not identified, and says so.
    assert!(fit.speed.is_err() && fit.params().is_none());
    assert!(text.contains("not identified"), "{text}");
    assert_eq!(fit.sys_id, 7);
    let _ = std::fs::remove_file(&path);
}

/// `wingman run --record` then `wingman fit`: the companion flies the paper's experiment 1
/// through the bundled fleet with a 0.5 s roll lag over loopback UDP; its flight.tlog (five
/// vehicles, the companion's own wall-clock stamps, the DE's roll commands held one horizon each)
/// gives that lag back for any one vehicle.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn fits_the_roll_lag_from_a_companion_flight_record() {
    use wingman::companion::{self, RunOptions};
    use wingman::mission::MissionConfig;
    let _serial = NET.lock().await;
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let mut cfg = wingman_sitl::FleetConfig::from_file(root.join("configs/fleet_paper_exp1.toml"))
        .expect("fleet config");
    // Slower than the e2e tests' 5x: a vehicle task that the solver keeps off the CPU for a few
    // ms delays a setpoint by that times the speed-up, which the fit (rightly) sees as lag.
    cfg.speedup = 2.0;
    cfg.plant.roll_tau_s = 0.5;
    let fleet = wingman_sitl::spawn(cfg).await.expect("fleet starts");
    let mut m =
        MissionConfig::load(&root.join("configs/mission_paper_exp1.toml")).expect("mission");
    m.mission.time_scale = 2.0;
    m.tolerance.max_horizons = 10;
    m.mission.handback_mode = None;
    for (sys, addr) in fleet.endpoints() {
        if let Some(v) = m.vehicles.iter_mut().find(|v| v.sys_id == sys) {
            v.connection = format!("udpout:{addr}");
        }
    }
    let dir = temp("companion");
    let flown = tokio::time::timeout(
        Duration::from_secs(300),
        companion::run(
            m,
            RunOptions {
                record_dir: Some(dir.clone()),
                ..Default::default()
            },
            std::future::pending(),
        ),
    )
    .await
    .expect("the flight finished (hang guard)")
    .expect("the companion flies");
    fleet.shutdown().await;
    assert_eq!(flown.horizons.len(), 10);
    let tlog = dir.join("flight.tlog");
    let e = fit_file(&tlog, FitOptions::default()).expect_err("five vehicles");
    assert!(e.to_string().contains("--sys-id"), "{e}");
    for sys in [2u8, 4] {
        let fit = fit_file(
            &tlog,
            FitOptions {
                sys_id: Some(sys),
                ..FitOptions::default()
            },
        )
        .expect("fits");
        let text = fit.fragment();
        eprintln!("{text}");
        parse_fragment(&text);
        let roll = fit.roll.expect("roll fitted");
        assert!(roll.steps >= 3, "{roll:?}");
        let m = roll.model;
        // Behind the delivery delay (the vehicle tasks share the cores with the solver) the lag
        // is the plant's.
        within(&format!("vehicle {sys} roll_tau_s"), m.tau_s, 0.5, 0.05);
        assert!(m.delay_s < 0.05, "{m:?}");
        assert_eq!(m.rate_max_rad_s, 0.0, "the fleet's roll has no rate limit");
        within(
            &format!("vehicle {sys} roll_tau_s without a dead time"),
            roll.without_delay.tau_s,
            0.5,
            0.05,
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
