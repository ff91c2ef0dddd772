//! `wingman run`: the horizon driver ([`crate::driver`]) over real links. This file is the shell:
//! it opens the links, waits for the fleet, streams trim (and asks for guided mode), then at every
//! horizon boundary hands the driver the fleet's view and flies what it returns, solving on a
//! blocking thread with a deadline inside the horizon; at the end (or on `shutdown`) it hands the
//! vehicles back and writes the record. The loop's decisions (who flies, who leads, the verdict)
//! are the driver's; staleness and the setpoint flown are the link's ([`crate::live`]).

use std::path::PathBuf;
use std::sync::{Arc, Mutex};

use tracing::{info, warn};

use crate::de::{DeError, StopReason};
use crate::driver::{Driver, DriverSetup, Step, StepOut};
use crate::horizon::VehicleView;
use crate::link::{LinkError, Links, MissionClock, ModeRequest};
use crate::live::LiveFleet;
use crate::mission::{MissionConfig, OnReached};
use crate::model::Control;
use crate::progress::{Progress, ProgressCallback};
use crate::record::{HorizonRecord, RunRecord, Sample};
use crate::recorder::Recorder;

#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error("config: {0}")]
    Config(String),
    #[error("link: {0}")]
    Link(#[from] LinkError),
    #[error("solver: {0}")]
    Solver(#[from] DeError),
    #[error("cannot write the record: {0}")]
    Record(#[from] std::io::Error),
    #[error("no vehicle reported telemetry within {0} s")]
    NoTelemetry(f64),
}

/// Called after every horizon.
pub type HorizonCallback = Box<dyn FnMut(&HorizonRecord) + Send>;

/// Options of a run besides the config.
#[derive(Default)]
pub struct RunOptions {
    /// Write the `.tlog`, the streamed record (`horizons.jsonl`, `samples.jsonl`), `run.json`
    /// and the figures here.
    pub record_dir: Option<PathBuf>,
    /// Called after every horizon (e.g. to print the table).
    pub on_horizon: Option<HorizonCallback>,
    /// Called while the run waits for the fleet and after every horizon.
    pub on_progress: Option<ProgressCallback>,
    /// Return the horizons and samples in the record even without a `record_dir` (they are
    /// then kept in memory for the whole run).
    pub keep_in_memory: bool,
}

/// Fly the mission until the driver is done (formation reached and handed back, or the
/// horizons ran out) or `shutdown` resolves; then send every vehicle a last wings-level trim
/// setpoint, stop streaming (setting the hand-back mode if configured) and close the links.
pub async fn run(
    cfg: MissionConfig,
    mut opts: RunOptions,
    shutdown: impl std::future::Future<Output = ()>,
) -> Result<RunRecord, RunError> {
    let driver = driver_for(&cfg)?;
    let fleet = open_fleet(&cfg, &opts, &driver).await?;
    let slot: DriverSlot = Arc::new(Mutex::new(Some(driver)));
    let mut stopped = false;
    let outcome = tokio::select! {
        r = fly(&cfg, &fleet, &slot, &mut opts) => r,
        _ = shutdown => {
            info!("stop requested: handing the vehicles back");
            stopped = true;
            Ok(())
        }
    };
    let handback = cfg.mission.handback_mode.clone().map(ModeRequest::Mode);
    fleet.hand_back(cfg.link.setpoint_rate_hz, handback).await;
    let recorder = fleet.close().await?;
    outcome?;
    // A stop during a solve: the solver thread hands the driver back when it ends (at the
    // horizon's apply time at the latest).
    let mut driver = lock(&slot).take();
    for _ in 0..10_000 {
        if driver.is_some() {
            break;
        }
        tokio::time::sleep(std::time::Duration::from_millis(5)).await;
        driver = lock(&slot).take();
    }
    let driver = driver.ok_or_else(|| RunError::Config("the solver did not end".into()))?;
    let mut header = run_record(&cfg, &driver, Vec::new(), Vec::new());
    header.stopped = stopped;
    Ok(recorder.finish(header)?)
}

/// The driver for the mission (the config is validated here, once).
fn driver_for(cfg: &MissionConfig) -> Result<Driver, RunError> {
    cfg.validate()
        .map_err(|e| RunError::Config(format!("`{}` = {}: {}", e.key, e.value, e.message)))?;
    let params = cfg
        .controller_config()
        .planner_params()
        .map_err(|e| RunError::Config(e.message))?;
    let leader_order = std::iter::once(cfg.formation.leader)
        .chain(cfg.formation.successors.iter().copied())
        .filter_map(|s| cfg.index_of(s))
        .collect();
    let setup = DriverSetup {
        params,
        slots: cfg.slots().map_err(|e| RunError::Config(e.message))?,
        leader_order,
        tolerances: cfg.tolerance.tolerances(),
        max_horizons: cfg.tolerance.max_horizons,
        stop_when_reached: cfg.mission.on_reached == OnReached::HandBack,
        frame: cfg.controller.slot_frame,
        leader: cfg.leader.clone(),
        assignment: cfg.formation.assignment,
    };
    let mut driver = Driver::new(setup, cfg.vehicles.len());
    driver.set_obstacle_prediction_s(cfg.mission.obstacle_prediction_s);
    driver.set_fallback_roll_rad(cfg.mission.fallback_roll_rad);
    driver.set_names(
        cfg.vehicles
            .iter()
            .map(|v| format!("sys {}", v.sys_id))
            .collect(),
    );
    Ok(driver)
}

/// Open the links (the shared frame centred on the leader's first fix unless an origin is
/// configured) and start watching them.
async fn open_fleet(
    cfg: &MissionConfig,
    opts: &RunOptions,
    driver: &Driver,
) -> Result<LiveFleet, RunError> {
    let clock = MissionClock::new(cfg.mission.time_scale)?;
    let mut link_cfg = cfg.link_config();
    if link_cfg.origin.is_none() && link_cfg.reference_sys_id.is_none() {
        link_cfg.reference_sys_id = Some(cfg.formation.leader);
    }
    let tlog = match &opts.record_dir {
        Some(dir) => {
            std::fs::create_dir_all(dir)?;
            Some(dir.join("flight.tlog"))
        }
        None => None,
    };
    let recorder = Recorder::new(opts.record_dir.as_deref(), opts.keep_in_memory)?;
    let (links, events) = Links::open(&link_cfg, &cfg.vehicle_links(), clock, tlog).await?;
    let sys = cfg.vehicles.iter().map(|v| v.sys_id).collect();
    let trim = Control::new(driver.aircraft().trim_thrust_n(), 0.0);
    let every = cfg.controller.horizon_s / 10.0;
    let own = driver.autonomous_leader().map(|i| cfg.vehicles[i].sys_id);
    Ok(LiveFleet::new(links, events, sys, trim, every, recorder).leaving_alone(own))
}

/// Start-up, then one driver step per horizon boundary until the driver is done.
async fn fly(
    cfg: &MissionConfig,
    fleet: &LiveFleet,
    driver: &DriverSlot,
    opts: &mut RunOptions,
) -> Result<(), RunError> {
    start_up(cfg, fleet, opts).await?;
    let clock = fleet.clock();
    let h = cfg.controller.horizon_s * cfg.controller.apply_steps as f64;
    let deadline_s = cfg.mission.solve_deadline_fraction * cfg.controller.horizon_s;
    let t0 = clock.now_s() + deadline_s;
    let mut change_file = cfg
        .formation
        .change_file
        .as_deref()
        .map(crate::reform::ChangeFile::new);
    for i in 0usize.. {
        let at = t0 + i as f64 * h;
        clock.sleep_until(at - deadline_s).await;
        if let Some(w) = change_file.as_mut() {
            change_formation(w, cfg, driver);
        }
        let out = step_blocking(driver, at, fleet.views(), clock).await?;
        if let Some(r) = out.closed {
            log_horizon(&r, fleet);
            if let Some(cb) = opts.on_horizon.as_mut() {
                cb(&r);
            }
            if let Some(cb) = opts.on_progress.as_mut() {
                let max = cfg.tolerance.max_horizons;
                let verdict = r.verdict.word();
                cb(&Progress::Flown {
                    k: r.k,
                    max,
                    verdict,
                });
            }
            fleet.record(&r)?;
        }
        match out.step {
            Step::Fly(c) => {
                if c.stop == StopReason::Deadline {
                    warn!(k = c.k, "horizon {}: solve deadline reached after {} generations; using the best so far", c.k, c.generations);
                }
                fleet.fly(&c).await;
            }
            Step::Idle { k } => warn!(k, "horizon {k}: no live vehicle to fly"),
            Step::Done => {
                // The last horizon's controls are flown to its end before handing back.
                clock.sleep_until(at).await;
                return Ok(());
            }
        }
    }
    Ok(())
}

/// A new formation from the change file, if it changed and is valid (else a warning).
fn change_formation(w: &mut crate::reform::ChangeFile, cfg: &MissionConfig, driver: &DriverSlot) {
    match w.poll(cfg) {
        Some(Ok(next)) => match (next.slots(), lock(driver).as_mut()) {
            (Ok(slots), Some(d)) => {
                warn!(
                    shape = ?next.formation.shape,
                    "new formation {:?}, spacing {} m, flown to over {} s",
                    next.formation.shape,
                    next.formation.spacing_m,
                    next.formation.change_duration_s
                );
                d.set_slots(slots, next.formation.change_duration_s);
            }
            (Err(e), _) => warn!("formation change refused, flying on: {}", e.message),
            (_, None) => {}
        },
        Some(Err(e)) => warn!("formation change refused, flying on: {e}"),
        None => {}
    }
}

/// Wait for the fleet's first telemetry, stream trim (PX4 needs the stream before OFFBOARD),
/// then ask for guided mode if configured.
async fn start_up(
    cfg: &MissionConfig,
    fleet: &LiveFleet,
    opts: &mut RunOptions,
) -> Result<(), RunError> {
    let n = fleet.sys_ids().len();
    let timeout = cfg.mission.startup_timeout_s;
    let clock = fleet.clock();
    let deadline = clock.now_s() + timeout;
    while fleet.heard() < n && clock.now_s() <= deadline {
        if let Some(cb) = opts.on_progress.as_mut() {
            cb(&Progress::Waiting {
                heard: fleet.heard(),
                of: n,
            });
        }
        tokio::time::sleep(std::time::Duration::from_millis(5)).await;
    }
    match fleet.heard() {
        0 => return Err(RunError::NoTelemetry(timeout)),
        heard if heard < n => {
            warn!("only {heard} of {n} vehicles reported within {timeout} s; flying those")
        }
        _ => {}
    }
    fleet.stream_trim()?;
    clock.sleep(cfg.mission.pre_stream_s).await;
    // From here on a vehicle is commanded only while it is in guided mode because we put it
    // there (see `crate::link::ownership`).
    let reacquire = cfg.mission.reacquire;
    if cfg.mission.set_guided {
        let accepted = fleet.set_modes(ModeRequest::Guided).await;
        fleet.claim(Some(&accepted), reacquire);
    } else {
        fleet.claim(None, reacquire);
    }
    Ok(())
}

/// One driver step on a blocking thread (never on the runtime's workers), stopped when the
/// mission clock reaches the horizon's apply time `at`. On a lock-step runtime simulated time
/// stands still while the solve runs, so it always runs to its generations.
/// The solver thread puts the driver back itself, so a stop while it solves loses nothing.
async fn step_blocking(
    slot: &DriverSlot,
    at: f64,
    views: Vec<VehicleView>,
    clock: MissionClock,
) -> Result<StepOut, RunError> {
    let mut driver = lock(slot)
        .take()
        .ok_or_else(|| RunError::Config("the driver was lost".into()))?;
    let back = Arc::clone(slot);
    let out = tokio::task::spawn_blocking(move || {
        let out = driver.step(at, &views, &mut || clock.now_s() >= at);
        *lock(&back) = Some(driver);
        out
    })
    .await
    .map_err(|e| RunError::Config(format!("solver thread failed: {e}")))?;
    Ok(out?)
}

/// The driver, shared with the solver thread while it solves.
type DriverSlot = Arc<Mutex<Option<Driver>>>;

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

fn log_horizon(r: &HorizonRecord, fleet: &LiveFleet) {
    let sys = fleet.sys_ids();
    // Left out: stale, never heard, or not under our control (see `crate::link::ownership`).
    let left_out: Vec<u8> = r.excluded.iter().map(|&i| sys[i]).collect();
    info!(
        k = r.k,
        fitness = r.best_fitness,
        max_slot_error_m = r.max_slot_error_m,
        min_pair_m = r.min_pair_m,
        max_pair_m = r.max_pair_m,
        solve_ms = r.solve_ms,
        leader = sys[r.leader],
        ?left_out,
        verdict = r.verdict.word(),
        "horizon {}: fitness {:.4e}, largest slot error {:.2} m, pairs {:.1}..{:.1} m, solve {:.1} ms, left out {left_out:?}, {}",
        r.k, r.best_fitness, r.max_slot_error_m, r.min_pair_m, r.max_pair_m, r.solve_ms, r.verdict
    );
}

fn run_record(
    cfg: &MissionConfig,
    driver: &Driver,
    horizons: Vec<HorizonRecord>,
    samples: Vec<Sample>,
) -> RunRecord {
    let outcome = driver.verdict();
    RunRecord {
        names: cfg
            .vehicles
            .iter()
            .map(|v| format!("sys {}", v.sys_id))
            .collect(),
        leader: cfg.index_of(cfg.formation.leader).unwrap_or(0),
        slots: driver.slots().to_vec(),
        d_safe_m: cfg.controller.d_safe_m,
        d_com_m: cfg.controller.d_com_m,
        horizon_s: driver.horizon_s(),
        thrust_max_n: cfg.aircraft.thrust_max_n,
        roll_max_rad: cfg.aircraft.roll_max_rad,
        horizons,
        samples,
        reached: outcome.in_formation(),
        horizons_to_reach: driver.horizons_to_reach(),
        outcome,
        stopped: false,
        verdict: driver.verdict_line(),
    }
}
