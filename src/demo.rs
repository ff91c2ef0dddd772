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
    fleet.shutdown().await;
    if let Some(p) = pacer {
        p.abort();
    }
    let record = record?;
    Ok(DemoOutcome {
        true_max_slot_error_m: true_max_slot_error(&truth_of, &record.slots, &truth),
        record,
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

/// The same largest slot error the controller uses, on the simulator's ground truth, against
/// the slots the run ended with (`slots`, per vehicle of `mission`: those an optimal
/// assignment dealt, not the config's order).
fn true_max_slot_error(
    mission: &MissionConfig,
    slots: &[[f64; 4]],
    truth: &[(u8, wingman_sitl::TrueState)],
) -> f64 {
    let mut states = Vec::new();
    let mut own_slots = Vec::new();
    let mut leader_pos = None;
    for (v, &slot) in mission.vehicles.iter().zip(slots) {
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

#[cfg(test)]
mod tests {
    use super::*;

    /// The ground truth is judged against the slots the controller dealt: with the slots of
    /// the two outer wingmen swapped in the mission and an optimal assignment, which gives
    /// them back, the true largest slot error at the end is the controller's own (judged
    /// against the config's order it was 40 m).
    #[test]
    fn the_ground_truth_judges_the_dealt_slots() {
        let configs = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs");
        let text = std::fs::read_to_string(configs.join("mission_paper_exp1.toml"))
            .expect("the shipped mission");
        let (left, right) = (
            "slot = [0.0, 0.0, -20.0, 20.0]",
            "slot = [0.0, 0.0, -20.0, -20.0]",
        );
        assert!(text.contains(left) && text.contains(right) && text.contains("[formation]"));
        let swapped = text
            .replace(left, "SWAP")
            .replace(right, left)
            .replace("SWAP", right)
            .replace("[formation]", "[formation]\nassignment = \"optimal\"");
        let dir = std::env::temp_dir().join(format!("wingman-demo-truth-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let mission = dir.join("mission.toml");
        std::fs::write(&mission, swapped).expect("write the mission");
        let setup = DemoSetup {
            fleet: configs.join("fleet_paper_exp1.toml"),
            mission,
            speedup: None,
            lockstep: true,
        };
        // The controller's largest slot error at the end of each horizon.
        let errors = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
        let seen = errors.clone();
        let on_horizon: HorizonCallback = Box::new(move |h| {
            seen.lock().expect("errors").push(h.max_slot_error_m);
        });
        let rt = wingman_common::lockstep_runtime().expect("runtime");
        let o = rt
            .block_on(run(
                &setup,
                None,
                Some(on_horizon),
                None,
                std::future::pending(),
            ))
            .expect("the demo flies");
        let _ = std::fs::remove_dir_all(&dir);
        let last = *errors.lock().expect("errors").last().expect("horizons");
        assert!(o.record.reached, "{}", o.record.verdict);
        assert!(
            (o.true_max_slot_error_m - last).abs() < 0.5,
            "truth {} m, controller {last} m",
            o.true_max_slot_error_m
        );
    }
}
