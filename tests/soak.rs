//! Soak: twenty aircraft flown for a long time through 5 % loss each way, against the bundled
//! fake autopilot fleet over loopback UDP in lock-step simulated time. The twenty are sys 17..=36
//! of `configs/fleet_formation_50.toml` / `configs/mission_formation_50.toml` (a stretch of the
//! 10 m line abreast around the leader, sys 26, re-forming into their part of the V). Checked:
//! no horizon is missed (every horizon index flown, none stopped by the solve deadline, as many as
//! the flight's length gives), no true pair below Dsafe, the `.tlog` reads back in pymavlink with
//! every record and holds the setpoints and telemetry the flight's length implies, and the
//! process's resident memory (printed at 10 % and at the end of the flight; asserted only to stay
//! within 1.5x + 32 MiB of the first, a leak's signature, not a budget).
//!
//! `SOAK_S` sets the simulated length (default 60 s; the soak is `SOAK_S=1800`).
//! `cargo test --release --test soak -- --nocapture`

mod common;
use common::{require_pymavlink, root};

use std::process::Command;
use std::time::Duration;

use wingman::companion::{self, RunOptions};
use wingman::mission::MissionConfig;
use wingman_sitl::FleetConfig;

const SPEEDUP: f64 = 10.0;
const LOSS: f64 = 0.05;
const FIRST: u8 = 17;
const LAST: u8 = 36;

/// Resident memory of this process, KiB (VmRSS), or 0 where /proc is missing.
fn rss_kib() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmRSS:"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|v| v.parse().ok())
        })
        .unwrap_or(0)
}

#[tokio::test(start_paused = true)]
async fn twenty_aircraft_fly_through_loss_without_a_missed_horizon() {
    require_pymavlink();
    let flight_s: f64 = std::env::var("SOAK_S")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(60.0);
    let keep = |id: u8| (FIRST..=LAST).contains(&id);
    let mut fc = FleetConfig::from_file(root().join("configs/fleet_formation_50.toml"))
        .expect("fleet config");
    fc.speedup = SPEEDUP;
    fc.vehicles.retain(|v| keep(v.sys_id));
    for v in &mut fc.vehicles {
        v.faults.drop_out_fraction = LOSS;
        v.faults.drop_in_fraction = LOSS;
    }
    tokio::spawn(wingman_common::pace(
        wingman_common::ScaledClock::starting_now(1.0),
        wingman_common::PACE_STEP_S,
    ));
    let fleet = wingman_sitl::spawn(fc).await.expect("fleet starts");
    let mut m =
        MissionConfig::load(&root().join("configs/mission_formation_50.toml")).expect("mission");
    m.vehicles.retain(|v| keep(v.sys_id));
    assert_eq!(m.vehicles.len(), 20);
    m.mission.time_scale = SPEEDUP;
    m.mission.handback_mode = None;
    // Lost commands are retried (a GUIDED request lost on the way would otherwise end it).
    m.link.command_attempts = 8;
    m.link.command_ack_timeout_s = 0.5 / SPEEDUP;
    m.tolerance.max_horizons = (flight_s / m.controller.horizon_s) as usize + 100;
    for (sys, addr) in fleet.endpoints() {
        let v = m
            .vehicles
            .iter_mut()
            .find(|v| v.sys_id == sys)
            .expect("vehicle in mission");
        v.connection = format!("udpout:{addr}");
    }
    let dir = std::env::temp_dir().join(format!("wingman-soak-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);

    let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
    let mut closest = f64::INFINITY;
    let mut rss = (0, 0);
    let watch = async {
        let start = fleet.sim_time_s();
        let mut early = None;
        loop {
            let t = fleet.sim_time_s() - start;
            if early.is_none() && t >= 0.1 * flight_s {
                early = Some(rss_kib());
            }
            if t >= flight_s {
                break;
            }
            let s: Vec<_> = fleet.true_states().into_iter().map(|(_, s)| s).collect();
            for (i, a) in s.iter().enumerate() {
                for b in &s[i + 1..] {
                    closest = closest.min((a.x_m - b.x_m).hypot(a.y_m - b.y_m));
                }
            }
            tokio::time::sleep(Duration::from_secs_f64(0.1 / SPEEDUP)).await;
        }
        rss = (early.unwrap_or(0), rss_kib());
        let _ = stop_tx.send(());
    };
    let run = companion::run(
        m.clone(),
        RunOptions {
            record_dir: Some(dir.clone()),
            ..RunOptions::default()
        },
        async {
            let _ = stop_rx.await;
        },
    );
    let (record, ()) = tokio::join!(run, watch);
    let record = record.expect("the companion flies");
    fleet.shutdown().await;

    let h = &record.horizons;
    let deadline = h.iter().filter(|r| r.stop_reason == "deadline").count();
    let longest = h.iter().map(|r| r.solve_ms).fold(0.0, f64::max);
    // Horizons follow each other from the first one (start-up takes a few seconds first).
    let first_s = h.first().map_or(0.0, |r| r.t_start_s);
    let expected = ((flight_s - first_s) / m.controller.horizon_s) as usize;
    eprintln!(
        "soak: 20 aircraft, {flight_s} simulated s, {LOSS} loss each way: {} horizons from {first_s:.1} s (expected {expected}), {deadline} stopped by the deadline, longest solve {longest:.1} ms (not asserted); closest true pair {closest:.2} m; RSS {} KiB at 10 %, {} KiB at the end; verdict: {}",
        h.len(),
        rss.0,
        rss.1,
        record.verdict
    );
    // After the V first forms: how often a horizon ends out of tolerance, and the worst then.
    let formed = h.iter().position(|r| r.within_tolerance).unwrap_or(h.len());
    let out: Vec<(usize, f64, usize)> = h[formed..]
        .iter()
        .filter(|r| !r.within_tolerance)
        .map(|r| (r.k, r.max_slot_error_m, r.excluded.len()))
        .collect();
    eprintln!(
        "formed at horizon {formed}; {} later horizons ended out of tolerance (k, largest slot error m, vehicles left out): {:?}",
        out.len(),
        &out[..out.len().min(20)]
    );
    for (i, r) in h.iter().enumerate() {
        assert_eq!(r.k, i, "horizon indices run without a gap");
    }
    assert!(
        h.len() + 2 >= expected,
        "{} horizons flown in {flight_s} s",
        h.len()
    );
    assert_eq!(deadline, 0, "no solve was cut short by its deadline");
    assert!(
        closest >= m.controller.d_safe_m,
        "closest true pair {closest:.2} m"
    );
    assert!(
        rss.1 <= rss.0 * 3 / 2 + 32 * 1024,
        "resident memory grew from {} to {} KiB",
        rss.0,
        rss.1
    );

    // The .tlog is complete: pymavlink reads every record, and it holds the setpoints sent and
    // the fixes received that the flight's length implies (10 Hz each per vehicle; fixes lose
    // 5 % on the way in, and the first seconds are start-up).
    let tlog = dir.join("flight.tlog");
    let out = Command::new("python3")
        .arg(root().join("tests/py/read_tlog.py"))
        .arg(&tlog)
        .output()
        .expect("python3");
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(out.status.success(), "pymavlink could not read the tlog");
    let count = |name: &str| -> usize {
        text.split_whitespace()
            .find_map(|w| w.strip_prefix(&format!("{name}=")))
            .and_then(|n| n.parse().ok())
            .unwrap_or(0)
    };
    let (sp, fixes) = (count("SET_ATTITUDE_TARGET"), count("GLOBAL_POSITION_INT"));
    let span = flight_s - 5.0;
    eprintln!("tlog: {sp} setpoints, {fixes} position fixes recorded");
    assert!(sp as f64 >= 20.0 * 10.0 * span, "{sp} setpoints");
    assert!(
        fixes as f64 >= 20.0 * 10.0 * span * (1.0 - LOSS),
        "{fixes} fixes"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
