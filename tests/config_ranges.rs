//! Every number of every config, walked: each numeric field of the shipped plan, mission and
//! fleet configs (for the companion's configs also every defaulted field, by writing the parsed
//! config back out) is set in turn to NaN, ±infinity, a negative number, 0, 1e-320 (subnormal)
//! and ±1e20 (integers: -1, 0, 10^12, i64::MAX). Each variant must give either a clean error that
//! names the field, or a config that runs: a plan flies its first horizon, a mission starts the
//! companion (its links, heartbeats and the wait for telemetry, on simulated time, ending in the
//! clean "no telemetry" error), a fleet spawns and flies a simulated second. Never a panic.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::Path;

use toml::Value;
use wingman::config::PlanConfig;
use wingman::mission::MissionConfig;

#[derive(Clone, Debug)]
enum Seg {
    Key(String),
    Idx(usize),
}

fn leaves(v: &Value, path: &mut Vec<Seg>, out: &mut Vec<(Vec<Seg>, bool)>) {
    match v {
        Value::Integer(_) => out.push((path.clone(), true)),
        Value::Float(_) => out.push((path.clone(), false)),
        Value::Table(t) => {
            for (k, x) in t {
                path.push(Seg::Key(k.clone()));
                leaves(x, path, out);
                path.pop();
            }
        }
        Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                path.push(Seg::Idx(i));
                leaves(x, path, out);
                path.pop();
            }
        }
        _ => {}
    }
}

fn set(v: &mut Value, path: &[Seg], to: Value) {
    let mut cur = v;
    for s in path {
        cur = match (s, cur) {
            (Seg::Key(k), Value::Table(t)) => t.get_mut(k).expect("key"),
            (Seg::Idx(i), Value::Array(a)) => &mut a[*i],
            _ => panic!("bad path"),
        };
    }
    *cur = to;
}

fn show(path: &[Seg]) -> String {
    let mut s = String::new();
    for p in path {
        match p {
            Seg::Key(k) if s.is_empty() => s.push_str(k),
            Seg::Key(k) => {
                s.push('.');
                s.push_str(k);
            }
            Seg::Idx(i) => s.push_str(&format!("[{i}]")),
        }
    }
    s
}

/// The field name an error must mention: the last key of the path.
fn field(path: &[Seg]) -> &str {
    path.iter()
        .rev()
        .find_map(|s| match s {
            Seg::Key(k) => Some(k.as_str()),
            Seg::Idx(_) => None,
        })
        .unwrap_or("")
}

fn bad_values(integer: bool) -> Vec<Value> {
    let mut v: Vec<Value> = [
        f64::NAN,
        f64::INFINITY,
        f64::NEG_INFINITY,
        -1.0,
        0.0,
        1e-320,
        1e20,
        -1e20,
    ]
    .into_iter()
    .map(Value::Float)
    .collect();
    if integer {
        v = vec![
            Value::Integer(-1),
            Value::Integer(0),
            Value::Integer(1_000_000_000_000),
            Value::Integer(i64::MAX),
            Value::Float(f64::NAN),
        ];
    }
    v
}

/// Walk every numeric leaf of `base` through the bad values; `judge` loads (and on success
/// runs) one variant and returns the error text on refusal.
fn walk(name: &str, base: &Value, judge: &dyn Fn(&str) -> Result<(), String>) -> (usize, usize) {
    let mut paths = Vec::new();
    leaves(base, &mut Vec::new(), &mut paths);
    assert!(!paths.is_empty(), "{name}: no numbers");
    let (mut refused, mut ran) = (0, 0);
    let mut failures = Vec::new();
    for (path, integer) in &paths {
        for bad in bad_values(*integer) {
            let mut v = base.clone();
            set(&mut v, path, bad.clone());
            let text = toml::to_string(&v).expect("serializes");
            let shown = format!("{name}: {} = {bad}", show(path));
            if std::env::var_os("WINGMAN_WALK_TRACE").is_some() {
                eprintln!("try: {shown}");
            }
            match catch_unwind(AssertUnwindSafe(|| judge(&text))) {
                Err(_) => failures.push(format!("{shown}: PANIC")),
                Ok(Err(e)) => {
                    if e.contains(field(path)) {
                        refused += 1;
                    } else {
                        failures.push(format!("{shown}: error does not name the field: {e}"));
                    }
                }
                Ok(Ok(())) => {
                    eprintln!("ran: {shown}");
                    ran += 1
                }
            }
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {} variants failed:\n{}",
        failures.len(),
        paths.len(),
        failures.join("\n")
    );
    (refused, ran)
}

fn plan_judge(text: &str) -> Result<(), String> {
    let mut cfg = PlanConfig::from_toml(text, "plan.toml").map_err(|e| e.to_string())?;
    // A valid run: the first horizon, solved and flown (with at most 3 generations: the same
    // code, less time).
    cfg.tolerance.max_horizons = 1;
    cfg.solver.generations = cfg.solver.generations.min(3);
    cfg.solver.sweeps = cfg.solver.sweeps.min(1);
    cfg.solver.sweep_generations = cfg.solver.sweep_generations.min(3);
    wingman::plan::run(&cfg, &mut |_| {}).map_err(|e| format!("validated but failed: {e}"))?;
    Ok(())
}

fn mission_judge(text: &str) -> Result<(), String> {
    let mut cfg = MissionConfig::from_toml(text, "mission.toml").map_err(|e| e.to_string())?;
    for v in &mut cfg.vehicles {
        v.connection = "udpin:127.0.0.1:0".into();
    }
    cfg.mission.startup_timeout_s = cfg.mission.startup_timeout_s.min(0.5);
    // No fleet answers: the companion opens its links, waits `startup_timeout_s` (simulated)
    // and ends with a clean error.
    let rt = wingman_common::lockstep_runtime().expect("runtime");
    let r = rt.block_on(wingman::companion::run(
        cfg,
        wingman::companion::RunOptions::default(),
        std::future::pending(),
    ));
    match r {
        Ok(_) => Err("validated, and flew without a fleet?".into()),
        Err(e) if e.to_string().contains("telemetry") => Ok(()),
        Err(e) => Err(format!("validated but failed: {e}")),
    }
}

fn fleet_judge(text: &str) -> Result<(), String> {
    let cfg = wingman_sitl::FleetConfig::from_toml_str(text).map_err(|e| e.to_string())?;
    // A valid run: the fleet spawns (sockets on 127.0.0.1:0) and flies one simulated second on
    // the lock-step clock; every vehicle's state stays finite.
    let rt = wingman_common::lockstep_runtime().expect("runtime");
    rt.block_on(async {
        tokio::spawn(wingman_common::pace(
            wingman_common::ScaledClock::starting_now(1.0),
            wingman_common::PACE_STEP_S,
        ));
        let fleet = wingman_sitl::spawn(cfg)
            .await
            .map_err(|e| format!("validated but did not spawn: {e}"))?;
        // At most 100 s of the runtime's time for one simulated second.
        for _ in 0..20_000 {
            if fleet.sim_time_s() >= 1.0 {
                break;
            }
            tokio::time::sleep(std::time::Duration::from_millis(5)).await;
        }
        let reached = fleet.sim_time_s();
        if reached < 1.0 {
            fleet.shutdown().await;
            return Err(format!(
                "validated but simulated time stands still ({reached} s)"
            ));
        }
        let bad = fleet.true_states().into_iter().find(|(_, t)| {
            ![t.v_mps, t.x_m, t.y_m, t.psi_rad]
                .iter()
                .all(|x| x.is_finite())
        });
        fleet.shutdown().await;
        match bad {
            Some(b) => Err(format!("validated but the state went non-finite: {b:?}")),
            None => Ok(()),
        }
    })
}

fn parse(path: &str) -> Value {
    let text = std::fs::read_to_string(path).expect("config");
    toml::from_str(&text).expect("toml")
}

#[test]
fn every_plan_config_number_is_range_checked() {
    for f in [
        "paper_exp1.toml",
        "plane_v_commanded.toml",
        "paper_exp1_speed_ref.toml",
    ] {
        let cfg = PlanConfig::load(&Path::new("configs").join(f)).expect("loads");
        let full = Value::try_from(&cfg).expect("to toml");
        let (refused, ran) = walk(f, &full, &plan_judge);
        eprintln!("{f}: {refused} variants refused with the field named, {ran} ran");
    }
}

#[test]
fn every_mission_config_number_is_range_checked() {
    for f in ["mission_paper_exp1.toml", "mission_ardupilot_5.toml"] {
        let cfg = MissionConfig::load(&Path::new("configs").join(f)).expect("loads");
        let full = Value::try_from(&cfg).expect("to toml");
        let (refused, ran) = walk(f, &full, &mission_judge);
        eprintln!("{f}: {refused} variants refused with the field named, {ran} ran");
    }
}

#[test]
fn every_fleet_config_number_is_range_checked() {
    for f in ["fleet_paper_exp1.toml", "fleet_ardupilot_plane.toml"] {
        let base = parse(&format!("configs/{f}"));
        let (refused, ran) = walk(f, &base, &fleet_judge);
        eprintln!("{f}: {refused} variants refused with the field named, {ran} ran");
    }
}
