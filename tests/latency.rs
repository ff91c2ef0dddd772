//! Flying through a bad link: the companion (`wingman::companion::run`) flies experiment 1
//! against the bundled fake autopilot fleet over real loopback UDP while the fleet injects 20 %
//! loss each way, 150 ± 50 ms of latency each way, duplicates and reorders. Judged on the
//! simulator's ground truth: every vehicle within 3.5 m of its slot (relative to the true
//! leader) at the end of one of the first 8 horizons, and no true pair ever below Dsafe, for 5
//! seeds; the same with 0 ms and 50 ms. Lock-step simulated time, as `tests/companion_e2e.rs`.

mod common;
use common::{judge_leader_frame, root};

use std::cell::RefCell;
use std::time::Duration;

use wingman::companion::{self, RunOptions};
use wingman::mission::MissionConfig;
use wingman_sitl::{Fleet, FleetConfig};

const SPEEDUP: f64 = 5.0;
const SEEDS: [u64; 5] = [1, 2, 3, 4, 5];
// (LATENCY_LOG=1 prints the warnings of the flights.)
/// Largest true slot error that counts as reached, m.
const REACHED_M: f64 = 3.5;
/// Horizons within which the formation must be reached.
const WITHIN_HORIZONS: usize = 8;

/// The link's faults, each way.
#[derive(Debug, Clone, Copy)]
struct Link {
    loss: f64,
    latency_s: f64,
    jitter_s: f64,
    duplicate: f64,
    reorder: f64,
}

const BAD: Link = Link {
    loss: 0.2,
    latency_s: 0.15,
    jitter_s: 0.05,
    duplicate: 0.05,
    reorder: 0.05,
};

fn clean(latency_s: f64) -> Link {
    Link {
        loss: 0.0,
        latency_s,
        jitter_s: 0.0,
        duplicate: 0.0,
        reorder: 0.0,
    }
}

/// What one flight showed.
#[derive(Debug)]
struct Outcome {
    /// The first horizon (1-based) at whose end every vehicle was within [`REACHED_M`].
    reached: Option<usize>,
    /// The true largest slot error at the end of every horizon, m.
    errors: Vec<f64>,
    /// The closest true pair over the whole flight, m.
    closest_m: f64,
}

fn truth_errors(fleet: &Fleet, m: &MissionConfig) -> (f64, f64) {
    let leader = m.formation.leader;
    let l = fleet.true_state(leader).expect("leader state");
    let base = m
        .vehicles
        .iter()
        .find(|v| v.sys_id == leader)
        .and_then(|v| v.slot)
        .unwrap_or([0.0; 4]);
    let mut worst = 0.0f64;
    let states: Vec<_> = m
        .vehicles
        .iter()
        .map(|v| (v, fleet.true_state(v.sys_id).expect("state")))
        .collect();
    for (v, t) in &states {
        let s = v.slot.expect("custom slots");
        let e = (s[2] - base[2] - (t.x_m - l.x_m)).hypot(s[3] - base[3] - (t.y_m - l.y_m));
        worst = worst.max(e);
    }
    let mut closest = f64::INFINITY;
    for (i, (_, a)) in states.iter().enumerate() {
        for (_, b) in &states[i + 1..] {
            closest = closest.min((a.x_m - b.x_m).hypot(a.y_m - b.y_m));
        }
    }
    (worst, closest)
}

async fn fly(seed: u64, link: Link, horizons: usize) -> Outcome {
    let mut fc =
        FleetConfig::from_file(root().join("configs/fleet_paper_exp1.toml")).expect("fleet");
    fc.speedup = SPEEDUP;
    fc.seed = seed;
    for v in &mut fc.vehicles {
        let f = &mut v.faults;
        f.drop_in_fraction = link.loss;
        f.drop_out_fraction = link.loss;
        f.latency_s = link.latency_s;
        f.jitter_s = link.jitter_s;
        f.duplicate_fraction = link.duplicate;
        f.reorder_fraction = link.reorder;
    }
    tokio::spawn(wingman_common::pace(
        wingman_common::ScaledClock::starting_now(1.0),
        wingman_common::PACE_STEP_S,
    ));
    let fleet = wingman_sitl::spawn(fc).await.expect("fleet starts");
    let mut m = MissionConfig::load(&root().join("configs/mission_paper_exp1.toml"))
        .expect("mission config");
    m.mission.time_scale = SPEEDUP;
    m.mission.handback_mode = None;
    m.tolerance.max_horizons = horizons;
    m.solver.seed = seed;
    // With 20 % loss each way a command and its ack get through 64 % of the time: give GUIDED
    // more than 3 attempts (3 all fail 5 % of the time, for one of 5 vehicles 21 %).
    m.link.command_attempts = 8;
    for (sys, addr) in fleet.endpoints() {
        if let Some(v) = m.vehicles.iter_mut().find(|v| v.sys_id == sys) {
            v.connection = format!("udpout:{addr}");
        }
    }
    // Mission time and the fleet's simulated time start together (both at spawn, within the
    // same paused instant); the samples are (sim time, largest slot error, closest pair).
    let t_spawn = fleet.sim_time_s();
    let samples = RefCell::new(Vec::new());
    let watch = async {
        loop {
            let (e, c) = truth_errors(&fleet, &m);
            samples
                .borrow_mut()
                .push((fleet.sim_time_s() - t_spawn, e, c));
            tokio::time::sleep(Duration::from_secs_f64(0.01 / SPEEDUP)).await;
        }
    };
    let run = companion::run(
        m.clone(),
        RunOptions {
            keep_in_memory: true,
            ..RunOptions::default()
        },
        std::future::pending(),
    );
    let record = tokio::select! {
        r = run => r.expect("the companion flies"),
        () = watch => unreachable!(),
    };
    fleet.shutdown().await;
    let samples = samples.into_inner();
    let h = record.horizon_s;
    let at = |t: f64| {
        samples
            .iter()
            .min_by(|a, b| (a.0 - t).abs().total_cmp(&(b.0 - t).abs()))
            .map_or(f64::INFINITY, |s| s.1)
    };
    let errors: Vec<f64> = record
        .horizons
        .iter()
        .map(|r| at(r.t_start_s + h))
        .collect();
    let reached = errors
        .iter()
        .take(WITHIN_HORIZONS)
        .position(|&e| e <= REACHED_M)
        .map(|k| k + 1);
    let closest_m = samples.iter().map(|s| s.2).fold(f64::INFINITY, f64::min);
    Outcome {
        reached,
        errors,
        closest_m,
    }
}

/// Flies every seed on its own lock-step runtime and checks each.
fn judge_seeds(name: &str, link: Link) {
    if std::env::var_os("LATENCY_LOG").is_some() {
        let _ = tracing_subscriber::fmt()
            .with_env_filter("warn")
            .with_writer(std::io::stderr)
            .try_init();
    }
    let mut failures = Vec::new();
    for seed in SEEDS {
        let rt = wingman_common::lockstep_runtime().expect("runtime");
        let o = rt.block_on(fly(seed, link, WITHIN_HORIZONS));
        let errs: Vec<String> = o.errors.iter().map(|e| format!("{e:.2}")).collect();
        eprintln!(
            "{name} seed {seed}: reached at horizon {:?}, closest true pair {:.2} m, slot error per horizon [{}]",
            o.reached,
            o.closest_m,
            errs.join(", ")
        );
        if o.reached.is_none() || o.closest_m < 5.0 {
            failures.push(format!(
                "seed {seed}: reached {:?}, closest {:.2} m",
                o.reached, o.closest_m
            ));
        }
    }
    assert!(failures.is_empty(), "{name}: {}", failures.join("; "));
}

#[test]
fn experiment_1_forms_through_loss_150_ms_jitter_duplicates_and_reorders() {
    judge_seeds("150±50 ms, 20 % loss, dup, reorder", BAD);
}

#[test]
fn experiment_1_forms_with_50_ms() {
    judge_seeds("50 ms", clean(0.05));
}

#[test]
fn experiment_1_forms_with_no_latency() {
    judge_seeds("0 ms", clean(0.0));
}

/// The realistic aircraft: `configs/mission_ardupilot_5.toml` against five fake ArduPlanes,
/// for `END_S` simulated s: (when the V was first within tolerance, p95 of the slot error over
/// the 60 s after, closest true pair).
async fn fly_arduplanes(seed: u64, link: Link) -> (Option<f64>, f64, f64) {
    const SPEEDUP_AP: f64 = 20.0;
    const END_S: f64 = 120.0;
    let mut fc = FleetConfig::from_file(root().join("configs/fleet_ardupilot_plane.toml"))
        .expect("fleet config");
    fc.speedup = SPEEDUP_AP;
    fc.seed = seed;
    for v in &mut fc.vehicles {
        let f = &mut v.faults;
        f.drop_in_fraction = link.loss;
        f.drop_out_fraction = link.loss;
        f.latency_s = link.latency_s;
        f.jitter_s = link.jitter_s;
        f.duplicate_fraction = link.duplicate;
        f.reorder_fraction = link.reorder;
    }
    tokio::spawn(wingman_common::pace(
        wingman_common::ScaledClock::starting_now(1.0),
        wingman::demo::LOCKSTEP_STEP_S,
    ));
    let fleet = wingman_sitl::spawn(fc).await.expect("fleet starts");
    let mut m =
        MissionConfig::load(&root().join("configs/mission_ardupilot_5.toml")).expect("mission");
    m.mission.time_scale = SPEEDUP_AP;
    m.mission.handback_mode = None;
    m.solver.seed = seed;
    m.link.command_attempts = 8;
    // The ack timeout is wall-clock: 0.5 s of the real flight is 0.5 / speed-up here (else each
    // lost GUIDED command would cost 10 simulated s).
    m.link.command_ack_timeout_s = 0.5 / SPEEDUP_AP;
    for (sys, addr) in fleet.endpoints() {
        if let Some(v) = m.vehicles.iter_mut().find(|v| v.sys_id == sys) {
            v.connection = format!("udpout:{addr}");
        }
    }
    let slots = m.slots().expect("V slots");
    let rows = RefCell::new(Vec::new());
    let watch = async {
        let start = fleet.sim_time_s();
        while fleet.sim_time_s() - start < END_S {
            let (e, c, _) = judge_leader_frame(&fleet, &m, &slots);
            rows.borrow_mut().push((fleet.sim_time_s() - start, e, c));
            tokio::time::sleep(Duration::from_secs_f64(0.1 / SPEEDUP_AP)).await;
        }
    };
    let run = companion::run(m.clone(), RunOptions::default(), std::future::pending());
    tokio::select! {
        r = run => panic!("the companion stopped early: {:?}", r.map(|r| r.verdict)),
        () = watch => {}
    }
    fleet.shutdown().await;
    let rows = rows.into_inner();
    let tol = m.tolerance.tolerance_m;
    let reached = rows.iter().find(|r| r.1 <= tol).map(|r| r.0);
    let mut hold: Vec<f64> = rows
        .iter()
        .filter(|r| reached.is_some_and(|t| r.0 >= t && r.0 <= t + 60.0))
        .map(|r| r.1)
        .collect();
    hold.sort_by(f64::total_cmp);
    let p95 = hold
        .get(((0.95 * hold.len() as f64).ceil() as usize).saturating_sub(1))
        .copied()
        .unwrap_or(f64::INFINITY);
    let closest = rows.iter().map(|r| r.2).fold(f64::INFINITY, f64::min);
    (reached, p95, closest)
}

/// The realistic aircraft through the same faults, 2 seeds (120 simulated s each): the V within
/// tolerance within 60 s, slot error p95 at most 5 m over the minute after, no true pair below
/// Dsafe (15 m), as `tests/ardupilot_personality.rs` asks of a clean link.
/// `LATENCY_CLEAN_TOO=1` also prints the same flights on a clean link.
#[test]
fn the_arduplane_mission_forms_through_the_same_faults() {
    let mut failures = Vec::new();
    for seed in [1, 2] {
        if std::env::var_os("LATENCY_CLEAN_TOO").is_some() {
            let rt = wingman_common::lockstep_runtime().expect("runtime");
            let (reached, p95, closest) = rt.block_on(fly_arduplanes(seed, clean(0.0)));
            eprintln!("ArduPlane mission, clean link, seed {seed}: V reached at {reached:?} s, hold p95 {p95:.2} m, closest true pair {closest:.2} m");
        }
        let rt = wingman_common::lockstep_runtime().expect("runtime");
        let (reached, p95, closest) = rt.block_on(fly_arduplanes(seed, BAD));
        eprintln!(
            "ArduPlane mission, 150±50 ms, 20 % loss, dup, reorder, seed {seed}: V reached at {reached:?} s, hold p95 {p95:.2} m, closest true pair {closest:.2} m"
        );
        if !(reached.is_some_and(|t| t <= 60.0) && p95 <= 5.0 && closest >= 15.0) {
            failures.push(format!(
                "seed {seed}: {reached:?} s, p95 {p95:.2} m, closest {closest:.2} m"
            ));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("; "));
}
