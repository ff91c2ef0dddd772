//! `wingman run` as a process: SIGTERM (and SIGINT) hand the vehicles back with a last
//! wings-level, trim-thrust setpoint, and the process exits 0; a second Ctrl-C during the
//! hand-back exits at once with status 130.

mod common;

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use wingman::mission::MissionConfig;
use wingman_sitl::{FleetConfig, Mode};

const SPEEDUP: f64 = 2.0;

async fn stop_with(signal: libc::c_int) {
    let mut fc = FleetConfig::from_file(common::root().join("configs/fleet_paper_exp1.toml"))
        .expect("fleet");
    fc.speedup = SPEEDUP;
    let fleet = wingman_sitl::spawn(fc).await.expect("fleet starts");
    let mut m = MissionConfig::load(&common::root().join("configs/mission_paper_exp1.toml"))
        .expect("mission");
    m.mission.time_scale = SPEEDUP;
    m.mission.handback_mode = None; // keep GUIDED, so the last setpoint is what the plane flies
    m.tolerance.max_horizons = 1000;
    for (sys, addr) in fleet.endpoints() {
        if let Some(v) = m.vehicles.iter_mut().find(|v| v.sys_id == sys) {
            v.connection = format!("udpout:{addr}");
        }
    }
    let dir = std::env::temp_dir().join(format!("wingman-signal-{}-{signal}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let path = dir.join("mission.toml");
    std::fs::write(&path, toml::to_string(&m).expect("mission serializes")).expect("write mission");
    let mut child = Command::new(env!("CARGO_BIN_EXE_wingman"))
        .arg("run")
        .arg(&path)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("wingman starts");
    // Wait until the companion flies the fleet: GUIDED, and optimized setpoints flowing.
    let start = Instant::now();
    loop {
        let guided = fleet
            .true_states()
            .iter()
            .all(|(_, t)| t.mode == Mode::Guided);
        let turning = fleet
            .true_states()
            .iter()
            .any(|(_, t)| t.roll_rad.abs() > 0.05);
        if guided && turning && fleet.sim_time_s() > 3.0 {
            break;
        }
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "the companion never took control"
        );
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    let pid = i32::try_from(child.id()).expect("pid");
    // SAFETY: sending a signal to our own child process.
    assert_eq!(unsafe { libc::kill(pid, signal) }, 0);
    let status = child.wait().expect("wingman exits");
    assert!(status.success(), "exit status {status:?}");
    // Straight after the exit every plane is still GUIDED (its setpoint timeout has not run out)
    // and flies the last setpoint: wings level, trim thrust (to float32, as MAVLink carries it).
    for (sys, t) in fleet.true_states() {
        assert_eq!(t.mode, Mode::Guided, "vehicle {sys}");
        assert!(t.roll_rad.abs() < 1e-6, "vehicle {sys} roll {}", t.roll_rad);
        assert!(
            (t.thrust_n - m.aircraft.trim_thrust_n()).abs() < 0.01,
            "vehicle {sys} thrust {}",
            t.thrust_n
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
    fleet.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sigterm_hands_back_and_exits_zero() {
    stop_with(libc::SIGTERM).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sigint_hands_back_and_exits_zero() {
    stop_with(libc::SIGINT).await;
}

/// A hand-back that waits for a lost vehicle's answer: it still gets the last setpoint (its
/// link may carry it), the others are handed back at once, and a second Ctrl-C ends the
/// process straight away with its own status and message.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn hand_back_tries_a_stale_vehicle_and_a_second_ctrl_c_exits_at_once() {
    let mut fc = FleetConfig::from_file(common::root().join("configs/fleet_paper_exp1.toml"))
        .expect("fleet");
    fc.speedup = SPEEDUP;
    let lost = 5;
    if let Some(v) = fc.vehicles.iter_mut().find(|v| v.sys_id == lost) {
        v.faults.lost_at_s = Some(2.0);
    }
    let fleet = wingman_sitl::spawn(fc).await.expect("fleet starts");
    let mut m = MissionConfig::load(&common::root().join("configs/mission_paper_exp1.toml"))
        .expect("mission");
    m.mission.time_scale = SPEEDUP;
    m.mission.handback_mode = Some(wingman::link::ModeSpec::Name("CRUISE".into()));
    m.tolerance.max_horizons = 1000;
    // The lost vehicle's DO_SET_MODE would wait this long (wall s) for each of 3 attempts.
    m.link.command_ack_timeout_s = 30.0;
    for (sys, addr) in fleet.endpoints() {
        if let Some(v) = m.vehicles.iter_mut().find(|v| v.sys_id == sys) {
            v.connection = format!("udpout:{addr}");
        }
    }
    let dir = std::env::temp_dir().join(format!("wingman-signal-twice-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let path = dir.join("mission.toml");
    std::fs::write(&path, toml::to_string(&m).expect("mission serializes")).expect("write mission");
    let mut child = Command::new(env!("CARGO_BIN_EXE_wingman"))
        .arg("run")
        .arg(&path)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("wingman starts");
    let others = |fleet: &wingman_sitl::Fleet, mode: Mode| {
        fleet
            .true_states()
            .iter()
            .filter(|(s, _)| *s != lost)
            .all(|(_, t)| t.mode == mode)
    };
    let start = Instant::now();
    while !(others(&fleet, Mode::Guided) && fleet.sim_time_s() > 4.0) {
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "never took control"
        );
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    let before = fleet.stats(lost).expect("stats").setpoints_received;
    let pid = i32::try_from(child.id()).expect("pid");
    // SAFETY: sending a signal to our own child process.
    assert_eq!(unsafe { libc::kill(pid, libc::SIGINT) }, 0);
    // The hand-back is under way once the others are in the hand-back mode; the lost one's
    // answer is what it waits for.
    while !others(&fleet, Mode::Cruise) {
        assert!(start.elapsed() < Duration::from_secs(60), "no hand-back");
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    let after = fleet.stats(lost).expect("stats").setpoints_received;
    assert_eq!(after, before + 1, "the last setpoint to the stale vehicle");
    assert!(
        child.try_wait().expect("wait").is_none(),
        "waiting for the lost vehicle"
    );
    // SAFETY: as above.
    assert_eq!(unsafe { libc::kill(pid, libc::SIGINT) }, 0);
    let out = child.wait_with_output().expect("wingman exits");
    let stderr = String::from_utf8_lossy(&out.stderr);
    eprintln!("{stderr}");
    assert_eq!(out.status.code(), Some(130), "{:?}", out.status);
    assert!(
        stderr.contains("interrupted during the hand-back: exiting now"),
        "{stderr}"
    );
    let _ = std::fs::remove_dir_all(&dir);
    fleet.shutdown().await;
}
