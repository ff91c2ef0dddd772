//! `wingman demo`: the bundled fake autopilot fleet started in-process on loopback UDP ports,
//! and the companion flying it over real sockets — the whole system on one machine. By default
//! both run in lock-step on one simulated clock (the same flight for the same seed, as fast as
//! the machine computes); optionally on the wall clock at the configured speed-up.

use std::path::{Path, PathBuf};

use crate::companion::{self, HorizonCallback, RunError, RunOptions};
use crate::mission::MissionConfig;
use crate::model::State;
use crate::progress::ProgressCallback;
use crate::record::RunRecord;

/// Longest jump of simulated time in lock-step, s of tokio time.
pub const LOCKSTEP_STEP_S: f64 = wingman_common::PACE_STEP_S;

/// Which fleet and mission to fly.
pub struct DemoSetup {
    pub fleet: PathBuf,
    pub mission: PathBuf,
    /// Overrides both the fleet's speed-up and the mission's time scale.
    pub speedup: Option<f64>,
    /// Run in lock-step on simulated time: the caller runs [`run`] on a lock-step runtime
    /// ([`wingman_common::lockstep_runtime`]); this keeps simulated time from jumping more than
    /// a millisecond at once, so every run with the same seed flies the same flight.
    pub lockstep: bool,
}

impl DemoSetup {
    /// The paper's experiment (`exp1` or `exp2`) with the shipped configs under `configs_dir`.
    pub fn scenario(name: &str, configs_dir: &Path) -> Result<Self, String> {
        let fleet = match name {
            "exp1" => "fleet_paper_exp1.toml",
            "exp2" => "fleet_paper_exp2.toml",
            other => return Err(format!("unknown scenario `{other}`: expected exp1 or exp2")),
        };
        Ok(Self {
            fleet: configs_dir.join(fleet),
            mission: configs_dir.join("mission_paper_exp1.toml"),
            speedup: None,
            lockstep: true,
        })
    }
}

/// What a demo flew, with the ground truth at the end.
pub struct DemoOutcome {
    pub record: RunRecord,
    /// Largest true distance from a vehicle to its slot at the end, m.
    pub true_max_slot_error_m: f64,
    /// Smallest true pair distance seen during the run (sampled every few ms), m.
    pub true_min_pair_m: f64,
}

/// Spawn the fleet, point the mission's vehicles at it, fly, shut the fleet down.
pub async fn run(
    setup: &DemoSetup,
    record_dir: Option<PathBuf>,
    on_horizon: Option<HorizonCallback>,
    on_progress: Option<ProgressCallback>,
    shutdown: impl std::future::Future<Output = ()>,
) -> Result<DemoOutcome, Box<dyn std::error::Error>> {
    let (fleet_cfg, mut mission) = load(setup)?;
    let pacer = setup.lockstep.then(|| {
        tokio::spawn(wingman_common::pace(
            wingman_common::ScaledClock::starting_now(1.0),
            LOCKSTEP_STEP_S,
        ))
    });
    let fleet = wingman_sitl::spawn(fleet_cfg).await?;
    for (sys, addr) in fleet.endpoints() {
        match mission.vehicles.iter_mut().find(|v| v.sys_id == sys) {
            Some(v) => v.connection = format!("udpout:{addr}"),
            None => tracing::warn!(
                "fleet vehicle {sys} is not in the mission; it will cruise on its own"
            ),
        }
    }
    let truth_of = mission.clone();
    // Watch the ground truth while flying (both futures run on this task, so a Cell will do).
    let min_pair = std::cell::Cell::new(f64::INFINITY);
    let watch = async {
        loop {
            min_pair.set(min_pair.get().min(true_min_pair(&fleet.true_states())));
            tokio::time::sleep(std::time::Duration::from_millis(2)).await;
        }
    };
    let opts = RunOptions {
        record_dir,
        on_horizon,
        on_progress,
        keep_in_memory: false,
    };
    let record: Result<RunRecord, RunError> = tokio::select! {
        r = companion::run(mission, opts, shutdown) => r,
        _ = watch => unreachable!("the watch loop never ends"),
    };
    let truth = fleet.true_states();
    let min_pair = min_pair.get().min(true_min_pair(&truth));
    let worst = true_max_slot_error(&truth_of, &truth);
    fleet.shutdown().await;
    if let Some(p) = pacer {
        p.abort();
    }
    Ok(DemoOutcome {
        record: record?,
        true_max_slot_error_m: worst,
        true_min_pair_m: min_pair,
    })
}

/// The fleet and mission configs, with the speed-up applied to both (they must match).
fn load(
    setup: &DemoSetup,
) -> Result<(wingman_sitl::FleetConfig, MissionConfig), Box<dyn std::error::Error>> {
    let mut fleet_cfg = wingman_sitl::FleetConfig::from_file(&setup.fleet)?;
    let mut mission = MissionConfig::load(&setup.mission)?;
    if let Some(s) = setup.speedup {
        fleet_cfg.speedup = s;
        mission.mission.time_scale = s;
    }
    if (fleet_cfg.speedup - mission.mission.time_scale).abs() > 1e-9 {
        return Err(format!(
            "the fleet runs at speedup {} but the mission at time_scale {}: they must match",
            fleet_cfg.speedup, mission.mission.time_scale
        )
        .into());
    }
    Ok((fleet_cfg, mission))
}

/// Smallest true pair distance, m.
fn true_min_pair(truth: &[(u8, wingman_sitl::TrueState)]) -> f64 {
    let states: Vec<State> = truth
        .iter()
        .map(|(_, t)| State::new(t.v_mps, t.psi_rad, t.x_m, t.y_m))
        .collect();
    crate::closest::pair_range(&states).0
}

/// The same largest slot error the controller uses, on the simulator's ground truth.
fn true_max_slot_error(mission: &MissionConfig, truth: &[(u8, wingman_sitl::TrueState)]) -> f64 {
    let mut states = Vec::new();
    let mut own_slots = Vec::new();
    let mut leader_pos = None;
    let Ok(slots) = mission.slots() else {
        return f64::NAN;
    };
    for (v, slot) in mission.vehicles.iter().zip(slots) {
        if let Some((_, t)) = truth.iter().find(|(q, _)| *q == v.sys_id) {
            if v.sys_id == mission.formation.leader {
                leader_pos = Some(states.len());
            }
            states.push(State::new(t.v_mps, t.psi_rad, t.x_m, t.y_m));
            own_slots.push(slot);
        }
    }
    match leader_pos {
        Some(lp) => {
            crate::rhc::slot_errors_in(mission.controller.slot_frame, None, &states, &own_slots, lp)
                .iter()
                .map(|e| e.position_m)
                .fold(0.0, f64::max)
        }
        None => f64::NAN,
    }
}
