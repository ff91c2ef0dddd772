//! Fifty aircraft closed loop, against the bundled fake autopilot fleet: the companion flies
//! `configs/mission_formation_50.toml` (the controller of `configs/formation_50_line_to_v.toml`:
//! line abreast at 10 m to a V at 10 m, Dcom 600 m so the paper's all-pairs constraint holds)
//! over 50 loopback UDP links to `configs/fleet_formation_50.toml`, in lock-step simulated time
//! at speed-up. Judged on the simulator's ground truth every 0.1 s: no true pair below Dsafe,
//! and every slot within 3.5 m, from when on (printed, with the horizons it took and the longest
//! solve, which is printed and never asserted). `SCALE_50_FLIGHT_S` lengthens the flight
//! (default 40 simulated s).
//!
//! `cargo test --release --test scale_50 -- --nocapture`

mod common;
use common::root;

use std::time::Duration;

use wingman::companion::{self, RunOptions};
use wingman::mission::MissionConfig;
use wingman_sitl::{Fleet, FleetConfig};

const SPEEDUP: f64 = 5.0;
const TOLERANCE_M: f64 = 3.5;

/// Largest true slot error (fleet order, earth-frame slots relative to the true leader) and
/// the closest true pair.
fn judge(fleet: &Fleet, m: &MissionConfig, slots: &[[f64; 4]], leader: usize) -> (f64, f64) {
    let truth: Vec<_> = m
        .vehicles
        .iter()
        .map(|v| fleet.true_state(v.sys_id).expect("state"))
        .collect();
    let l = truth[leader];
    let worst = truth
        .iter()
        .zip(slots)
        .map(|(t, s)| (l.x_m + s[2] - t.x_m).hypot(l.y_m + s[3] - t.y_m))
        .fold(0.0, f64::max);
    let mut closest = f64::INFINITY;
    for a in 0..truth.len() {
        for b in a + 1..truth.len() {
            closest = closest.min((truth[a].x_m - truth[b].x_m).hypot(truth[a].y_m - truth[b].y_m));
        }
    }
    (worst, closest)
}

#[tokio::test(start_paused = true)]
async fn fifty_aircraft_re_form_from_a_line_to_a_v_over_udp() {
    let flight_s: f64 = std::env::var("SCALE_50_FLIGHT_S")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(40.0);
    let mut fc = FleetConfig::from_file(root().join("configs/fleet_formation_50.toml"))
        .expect("fleet config");
    fc.speedup = SPEEDUP;
    let starts: Vec<[f64; 4]> = fc.vehicles.iter().map(|v| v.state).collect();
    tokio::spawn(wingman_common::pace(
        wingman_common::ScaledClock::starting_now(1.0),
        wingman_common::PACE_STEP_S,
    ));
    let fleet = wingman_sitl::spawn(fc).await.expect("fleet starts");
    let mut m =
        MissionConfig::load(&root().join("configs/mission_formation_50.toml")).expect("mission");
    // The mission flies the offline config's controller, and its slots.
    let plan =
        wingman::config::PlanConfig::load(&root().join("configs/formation_50_line_to_v.toml"))
            .expect("plan config");
    assert_eq!(m.controller_config(), plan.controller_config());
    assert_eq!(m.slots().expect("slots"), plan.fleet.slots);
    assert_eq!(
        starts, plan.fleet.initial_states,
        "the fleet starts where the plan does"
    );
    m.mission.time_scale = SPEEDUP;
    m.mission.handback_mode = None;
    m.tolerance.max_horizons = (flight_s / m.controller.horizon_s) as usize + 20;
    for (sys, addr) in fleet.endpoints() {
        let v = m
            .vehicles
            .iter_mut()
            .find(|v| v.sys_id == sys)
            .expect("vehicle in mission");
        v.connection = format!("udpout:{addr}");
    }
    assert_eq!(m.vehicles.len(), 50);
    let slots = m.slots().expect("slots");
    let leader = m.index_of(m.formation.leader).expect("leader");

    let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
    let mut rows: Vec<(f64, f64, f64)> = Vec::new();
    let watch = async {
        let start = fleet.sim_time_s();
        loop {
            let t = fleet.sim_time_s() - start;
            if t >= flight_s {
                break;
            }
            let (e, c) = judge(&fleet, &m, &slots, leader);
            rows.push((t, e, c));
            tokio::time::sleep(Duration::from_secs_f64(0.1 / SPEEDUP)).await;
        }
        let _ = stop_tx.send(());
    };
    let run = companion::run(
        m.clone(),
        RunOptions {
            keep_in_memory: true,
            ..RunOptions::default()
        },
        async {
            let _ = stop_rx.await;
        },
    );
    let (record, ()) = tokio::join!(run, watch);
    let record = record.expect("the companion flies");
    fleet.shutdown().await;

    let (closest, closest_at) = rows
        .iter()
        .map(|r| (r.2, r.0))
        .fold((f64::INFINITY, 0.0), |a, b| if b.0 < a.0 { b } else { a });
    // From when on every slot stays within the tolerance to the end of the flight.
    let settled = rows
        .iter()
        .rposition(|r| r.1 > TOLERANCE_M)
        .map_or(Some(0.0), |i| rows.get(i + 1).map(|r| r.0));
    let first = rows.iter().find(|r| r.1 <= TOLERANCE_M).map(|r| r.0);
    let solve: Vec<f64> = record.horizons.iter().map(|h| h.solve_ms).collect();
    let longest = solve.iter().copied().fold(0.0, f64::max);
    let h = m.controller.horizon_s;
    eprintln!(
        "50 aircraft over UDP: {} horizons flown; every slot within {TOLERANCE_M} m first at {:?} s, and from {:?} s on (horizon {:?}); closest true pair {closest:.2} m at {closest_at:.1} s; largest slot error at the end {:.2} m; longest solve {longest:.1} ms (not asserted)",
        record.horizons.len(),
        first,
        settled,
        settled.map(|t| (t / h).ceil() as usize),
        rows.last().map_or(f64::NAN, |r| r.1),
    );
    assert!(
        closest >= m.controller.d_safe_m,
        "closest true pair {closest:.2} m at {closest_at:.1} s < Dsafe {}",
        m.controller.d_safe_m
    );
    assert!(
        settled.is_some(),
        "the slots were not all within {TOLERANCE_M} m at the end of {flight_s} s"
    );
}

/// The same re-formation offline (`wingman plan configs/formation_50_line_to_v.toml`), the
/// exact model as the plant: reached (every slot within 3.5 m, speed and heading within the
/// config's tolerances) and no pair below Dsafe at any instant (the horizons' true extremes).
#[test]
fn fifty_aircraft_re_form_offline() {
    let cfg =
        wingman::config::PlanConfig::load(&root().join("configs/formation_50_line_to_v.toml"))
            .expect("shipped config loads");
    assert_eq!(cfg.fleet.initial_states.len(), 50);
    // CPU time of this thread per horizon (solve, plant and pair extremes): unlike the wall
    // clock it does not grow when other jobs share the machine.
    let mut last = thread_cpu_s();
    let mut cpu_ms = Vec::new();
    let r = wingman::plan::run(&cfg, &mut |_| {
        let now = thread_cpu_s();
        cpu_ms.push((now - last) * 1e3);
        last = now;
    })
    .expect("plan runs");
    cpu_ms.sort_by(f64::total_cmp);
    // The solves alone, replayed from the recorded start states with a fresh planner (same
    // seed, same warm starts): the same controls, bit for bit, each timed in CPU time.
    let params = cfg.controller_config().planner_params().expect("valid");
    let mut planner = wingman::rhc::Planner::new(params, 50);
    let ids: Vec<usize> = (0..50).collect();
    let mut solve_cpu_ms = Vec::new();
    for h in &r.horizons {
        let t0 = thread_cpu_s();
        let plan = planner
            .solve(
                &ids,
                &h.states,
                &cfg.fleet.slots,
                cfg.fleet.leader - 1,
                &mut || false,
            )
            .expect("solves");
        solve_cpu_ms.push((thread_cpu_s() - t0) * 1e3);
        assert_eq!(plan.controls[0], h.controls[0], "horizon {}: replayed", h.k);
    }
    solve_cpu_ms.sort_by(f64::total_cmp);
    let closest = r
        .horizons
        .iter()
        .map(|h| h.min_pair_m)
        .fold(f64::INFINITY, f64::min);
    let farthest = r.horizons.iter().map(|h| h.max_pair_m).fold(0.0, f64::max);
    let longest = r.horizons.iter().map(|h| h.solve_ms).fold(0.0, f64::max);
    eprintln!(
        "50 aircraft offline: reached after {:?} horizons; pair distances {closest:.2}..{farthest:.2} m; longest solve {longest:.1} ms wall; solve CPU median {:.1} ms, max {:.1} ms; CPU per horizon (solve + plant + pair extremes) median {:.1} ms, max {:.1} ms (not asserted)",
        r.horizons_to_reach,
        solve_cpu_ms[solve_cpu_ms.len() / 2],
        solve_cpu_ms[solve_cpu_ms.len() - 1],
        cpu_ms[cpu_ms.len() / 2],
        cpu_ms[cpu_ms.len() - 1],
    );
    assert!(r.reached, "not reached in {} horizons", r.horizons.len());
    assert!(
        closest >= cfg.controller.d_safe_m,
        "a pair at {closest:.2} m"
    );
    assert!(
        farthest <= cfg.controller.d_com_m,
        "a pair at {farthest:.2} m"
    );
}

/// This thread's CPU time, s.
fn thread_cpu_s() -> f64 {
    let mut t = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `t` is a valid timespec for the call to write.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut t) };
    assert_eq!(rc, 0, "clock_gettime(CLOCK_THREAD_CPUTIME_ID)");
    t.tv_sec as f64 + t.tv_nsec as f64 * 1e-9
}

/// The search compared on the 50-aircraft re-formation offline, seed 1: each DE variant
/// (whole fleet, NP = 40, NC = 20) without and with the two per-vehicle sweeps. Prints the
/// horizons to reach the V and the closest pair; asserts that every variant with sweeps
/// reaches it with no pair below Dsafe. Slow (about a minute): `cargo test --release --test
/// scale_50 search_variants -- --ignored --nocapture`.
#[test]
#[ignore = "slow: six 50-aircraft plans"]
fn search_variants_compared_on_fifty_aircraft() {
    use wingman::de::Algorithm;
    let base =
        wingman::config::PlanConfig::load(&root().join("configs/formation_50_line_to_v.toml"))
            .expect("shipped config loads");
    let mut failures = Vec::new();
    for algorithm in [Algorithm::Paper, Algorithm::Jde, Algorithm::Shade] {
        for sweeps in [0, 2] {
            let mut cfg = base.clone();
            cfg.solver.algorithm = algorithm;
            cfg.solver.sweeps = sweeps;
            let r = wingman::plan::run(&cfg, &mut |_| {}).expect("plan runs");
            let closest = r
                .horizons
                .iter()
                .map(|h| h.min_pair_m)
                .fold(f64::INFINITY, f64::min);
            let last = r.horizons.last().map_or(f64::NAN, |h| h.max_slot_error_m);
            eprintln!(
                "{algorithm:?} + {sweeps} sweeps: reached after {:?} horizons (of {}); closest pair {closest:.2} m; largest slot error at the end {last:.2} m",
                r.horizons_to_reach,
                r.horizons.len()
            );
            if sweeps > 0 && !(r.reached && closest >= cfg.controller.d_safe_m) {
                failures.push(format!(
                    "{algorithm:?} + {sweeps}: reached {}, closest {closest:.2} m",
                    r.reached
                ));
            }
        }
    }
    assert!(failures.is_empty(), "{failures:?}");
}
