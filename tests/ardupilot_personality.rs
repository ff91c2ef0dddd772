//! The ArduPlane scenario against the bundled fleet's `ardupilot-plane` personality, in CI: five
//! fake ArduPlanes (LOITER, ArduPlane's mode numbers and type_mask, throttle as thrust, the 3 s
//! GUIDED fallback, a plant fitted to ArduPlane SITL) flown by `configs/mission_ardupilot_5.toml`
//! over loopback UDP: a leader-frame V, a straight leg and a 90 degree turn, then a change to an
//! echelon through the change file. Judged on the simulator's ground truth, in lock-step
//! simulated time. The same scenario against real ArduPlane SITL is `tests/arduplane_sitl.rs`.

mod common;
use common::{judge_leader_frame as judge, root};

use std::time::Duration;

use wingman::companion::{self, RunOptions};
use wingman::formation::Shape;
use wingman::mission::MissionConfig;
use wingman_sitl::FleetConfig;

const SPEEDUP: f64 = 20.0;
/// When the formation change is written, and when the flight ends, simulated s after start.
const CHANGE_AT_S: f64 = 200.0;
const END_AT_S: f64 = 240.0;

/// One ground-truth sample: time, largest slot error (wingmen in their best order), closest
/// pair, slowest aircraft.
type Row = (f64, f64, f64, f64);

fn p95(mut xs: Vec<f64>) -> f64 {
    xs.sort_by(f64::total_cmp);
    xs[((0.95 * xs.len() as f64).ceil() as usize).saturating_sub(1)]
}

/// A flight of the scenario: the ground truth every 0.1 s, the mission flown, and each
/// vehicle's count of setpoints received at the end of every second.
struct Flight {
    rows: Vec<Row>,
    m: MissionConfig,
    /// (simulated s, sys id -> setpoints received so far).
    received: Vec<(f64, std::collections::BTreeMap<u8, u64>)>,
}

/// Fly the scenario for `end_s` simulated seconds, with `lose` = (sys id, when) losing that
/// vehicle's link for good (the fleet's own scheduled fault), and the change to an echelon at
/// [`CHANGE_AT_S`] if the flight gets there.
async fn fly(end_s: f64, lose: Option<(u8, f64)>) -> Flight {
    let mut fc = FleetConfig::from_file(root().join("configs/fleet_ardupilot_plane.toml"))
        .expect("fleet config");
    fc.speedup = SPEEDUP;
    if let Some((sys, at)) = lose {
        let v = fc
            .vehicles
            .iter_mut()
            .find(|v| v.sys_id == sys)
            .expect("vehicle");
        v.faults.lost_at_s = Some(at);
    }
    tokio::spawn(wingman_common::pace(
        wingman_common::ScaledClock::starting_now(1.0),
        wingman::demo::LOCKSTEP_STEP_S,
    ));
    let fake_roll_max_rad = fc.ardupilot_plane().roll_max_rad;
    let fleet = wingman_sitl::spawn(fc).await.expect("fleet starts");
    let mut m =
        MissionConfig::load(&root().join("configs/mission_ardupilot_5.toml")).expect("mission");
    m.mission.time_scale = SPEEDUP;
    m.mission.handback_mode = None;
    // The fake ArduPlane turns back to its loiter at its own roll limit (45 degrees in the
    // fleet config), not the real SITL's 55.
    m.mission.fallback_roll_rad = Some(fake_roll_max_rad);
    let dir = std::env::temp_dir().join(format!(
        "wingman-ap-personality-{}-{}",
        std::process::id(),
        lose.map_or(0, |l| l.0)
    ));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let change = dir.join("formation.toml");
    let _ = std::fs::remove_file(&change);
    m.formation.change_file = Some(change.clone());
    for (sys, addr) in fleet.endpoints() {
        if let Some(v) = m.vehicles.iter_mut().find(|v| v.sys_id == sys) {
            v.connection = format!("udpout:{addr}");
        }
    }
    let v_slots = m.slots().expect("V slots");
    let mut echelon = m.clone();
    echelon.formation.shape = Shape::EchelonRight;
    let e_slots = echelon.slots().expect("echelon slots");

    let mut rows: Vec<Row> = Vec::new();
    let mut received = Vec::new();
    let watch = async {
        let start = fleet.sim_time_s();
        let mut changed = false;
        loop {
            let t = fleet.sim_time_s() - start;
            if t >= end_s {
                break;
            }
            if !changed && t >= CHANGE_AT_S {
                std::fs::write(&change, "shape = \"echelon_right\"\nspacing_m = 35.0\n")
                    .expect("change file");
                changed = true;
            }
            let slots = if changed { &e_slots } else { &v_slots };
            let (e, c, s) = judge(&fleet, &m, slots);
            rows.push((t, e, c, s));
            if rows.len().is_multiple_of(10) {
                let counts = m
                    .vehicles
                    .iter()
                    .filter_map(|v| Some((v.sys_id, fleet.stats(v.sys_id)?.setpoints_received)))
                    .collect();
                received.push((t, counts));
            }
            tokio::time::sleep(Duration::from_secs_f64(0.1 / SPEEDUP)).await;
        }
    };
    let run = companion::run(m.clone(), RunOptions::default(), std::future::pending());
    tokio::select! {
        r = run => panic!("the companion stopped early: {:?}", r.map(|r| r.verdict)),
        () = watch => {}
    }
    fleet.shutdown().await;
    let _ = std::fs::remove_dir_all(&dir);
    Flight { rows, m, received }
}

#[tokio::test(start_paused = true)]
async fn five_fake_arduplanes_form_a_v_hold_it_through_a_turn_and_change_to_an_echelon() {
    let Flight { rows, m, .. } = fly(END_AT_S, None).await;
    let tol = m.tolerance.tolerance_m;
    let reached = rows
        .iter()
        .find(|r| r.1 <= tol)
        .map(|r| r.0)
        .expect("the V was never reached");
    let hold: Vec<f64> = rows
        .iter()
        .filter(|r| r.0 >= reached && r.0 <= reached + 120.0)
        .map(|r| r.1)
        .collect();
    let (closest, closest_at) = rows
        .iter()
        .map(|r| (r.2, r.0))
        .fold((f64::INFINITY, 0.0), |a, b| if b.0 < a.0 { b } else { a });
    let slowest = rows
        .iter()
        .filter(|r| r.0 >= reached)
        .map(|r| r.3)
        .fold(f64::INFINITY, f64::min);
    let echelon_at = rows
        .iter()
        .find(|r| r.0 >= CHANGE_AT_S && r.1 <= tol)
        .map(|r| r.0 - CHANGE_AT_S);
    let hold_p95 = p95(hold.clone());
    eprintln!(
        "V reached at {reached:.1} s; hold p95 {hold_p95:.2} m, max {:.2} m; closest pair {closest:.2} m at {closest_at:.1} s; slowest {slowest:.1} m/s; echelon {echelon_at:?} s after the change",
        hold.iter().copied().fold(0.0, f64::max)
    );
    assert!(reached <= 60.0, "V reached only after {reached:.1} s");
    assert!(
        hold_p95 <= 5.0,
        "slot error p95 {hold_p95:.2} m over the hold"
    );
    assert!(
        closest >= m.controller.d_safe_m,
        "closest true pair {closest:.2} m < Dsafe {}",
        m.controller.d_safe_m
    );
    let floor = m.controller.speed_floor_mps.unwrap_or(0.0);
    assert!(
        slowest >= floor,
        "speed {slowest:.1} m/s below the floor {floor}"
    );
    assert!(
        echelon_at.is_some_and(|t| t <= 30.0),
        "echelon not within tolerance 30 s after the change: {echelon_at:?}"
    );
}

/// A wingman of the V (sys 2, right of the leader, sys 5 behind it) loses its link for good:
/// its autopilot flies its last target for 3 s, then loiters around where it fell back, first
/// turning right as hard as it may, and the formation flies on with it as an obstacle. Lost
/// before the turn, near it and in it (the turn starts at 100 s); each flight ends 25 s after
/// the loss (its prediction as an obstacle lasts 10 s).
#[tokio::test(start_paused = true)]
async fn a_lost_fake_arduplane_is_never_commanded_and_kept_clear_of() {
    let mut seen = Vec::new();
    for lost_at in [50.0, 80.0, 95.0] {
        let Flight { rows, m, received } = fly(lost_at + 25.0, Some((2, lost_at))).await;
        let detected = lost_at + m.link.telemetry_timeout_s + 0.5;
        let count = |t: f64| {
            received
                .iter()
                .find(|(at, _)| *at >= t)
                .and_then(|(_, r)| r.get(&2).copied())
        };
        let after = count(rows.last().map_or(0.0, |r| r.0) - 0.5)
            .zip(count(detected))
            .map(|(end, then)| end - then);
        let closest = rows
            .iter()
            .filter(|r| r.0 >= lost_at)
            .map(|r| r.2)
            .fold(f64::INFINITY, f64::min);
        seen.push((lost_at, after, closest, m.controller.d_safe_m));
    }
    eprintln!(
        "sys 2 lost at (s, setpoints it received after detection, closest true pair from the loss on, its actual track included): {:?}",
        seen.iter().map(|&(t, a, c, _)| (t, a, format!("{c:.2} m"))).collect::<Vec<_>>()
    );
    for (lost_at, after, closest, d_safe) in seen {
        assert_eq!(
            after,
            Some(0),
            "lost at {lost_at} s: setpoints after detection"
        );
        assert!(
            closest >= d_safe,
            "lost at {lost_at} s: closest true pair {closest:.2} m < Dsafe {d_safe}"
        );
    }
}
