//! `wingman run`: the companion's horizon loop over real links. Every horizon it snapshots the
//! fleet's telemetry, builds the problem ([`crate::horizon::prepare`]), solves it on a blocking
//! thread with a deadline inside the horizon, and streams each vehicle's controls through the
//! link layer at the horizon's start. Stale vehicles are left out (and never commanded) until
//! they report again; a lost leader is replaced by its configured successor.

use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use tracing::{info, warn};

use crate::de::{DeError, StopReason};
use crate::horizon::{prepare, VehicleView};
use crate::link::{LinkError, LinkEvent, Links, MissionClock, ModeRequest};
use crate::mission::{MissionConfig, OnReached};
use crate::model::{Control, State};
use crate::plan::pair_range;
use crate::record::{HorizonRecord, RunRecord, Sample};
use crate::rhc::{slot_errors_in, Planner};
use crate::vehicle::Telemetry;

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
    /// Write the `.tlog`, the JSON record and the figures here.
    pub record_dir: Option<PathBuf>,
    /// Called after every horizon (e.g. to print the table).
    pub on_horizon: Option<HorizonCallback>,
}

/// The shared picture of the fleet, written by the event task.
struct FleetView {
    latest: Vec<Option<Telemetry>>,
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

/// Fly the mission until the formation is reached (and handed back), the horizons run out, or
/// `shutdown` resolves; then send every vehicle a last wings-level trim setpoint, stop streaming
/// (setting the hand-back mode if configured) and close the links.
pub async fn run(
    cfg: MissionConfig,
    mut opts: RunOptions,
    shutdown: impl std::future::Future<Output = ()>,
) -> Result<RunRecord, RunError> {
    cfg.validate()
        .map_err(|e| RunError::Config(format!("`{}` = {}: {}", e.key, e.value, e.message)))?;
    let params = cfg
        .controller_config()
        .planner_params()
        .map_err(|e| RunError::Config(e.message))?;
    let clock = MissionClock::new(cfg.mission.time_scale)?;
    // Without a configured origin the shared frame is centred on the leader's first fix.
    let mut link_cfg = cfg.link.clone();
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
    let (links, mut events) = Links::open(&link_cfg, &cfg.vehicle_links(), clock, tlog).await?;
    let n = cfg.vehicles.len();
    let sys: Vec<u8> = cfg.vehicles.iter().map(|v| v.sys_id).collect();
    let view = Arc::new(Mutex::new(FleetView {
        latest: vec![None; n],
    }));
    let samples = Arc::new(Mutex::new(Vec::<Sample>::new()));

    // Events: keep the latest telemetry per vehicle; the link layer has already warned about
    // every rejection.
    let event_task = {
        let view = Arc::clone(&view);
        let sys = sys.clone();
        tokio::spawn(async move {
            while let Some(ev) = events.recv().await {
                match ev {
                    LinkEvent::Telemetry(t) => {
                        if let Some(i) = sys.iter().position(|&s| s == t.sys_id) {
                            lock(&view).latest[i] = Some(t);
                        }
                    }
                    LinkEvent::Connected { sys_id } => info!(sys_id, "vehicle {sys_id} connected"),
                    LinkEvent::Stale { sys_id, .. } => warn!(
                        sys_id,
                        "vehicle {sys_id} lost: no telemetry; left out of the formation"
                    ),
                    LinkEvent::Rebooted { sys_id } => warn!(sys_id, "vehicle {sys_id} rebooted"),
                    LinkEvent::Mode {
                        sys_id,
                        base_mode,
                        custom_mode,
                    } => {
                        info!(
                            sys_id,
                            base_mode,
                            custom_mode,
                            "vehicle {sys_id} mode base {base_mode} custom {custom_mode}"
                        )
                    }
                    LinkEvent::Rejected { .. } => {}
                }
            }
        })
    };
    let h = params.cost.horizon_s;
    // Trajectory samples for the record, ten per horizon.
    let sampler = {
        let view = Arc::clone(&view);
        let samples = Arc::clone(&samples);
        tokio::spawn(async move {
            let mut t = clock.now_s();
            loop {
                t += h / 10.0;
                clock.sleep_until(t).await;
                let now = clock.now_s();
                let latest = lock(&view).latest.clone();
                let timeout = 3.0 * h;
                let states = latest
                    .iter()
                    .map(|l| l.filter(|t| now - t.time_s < timeout).map(|t| t.state))
                    .collect();
                lock(&samples).push(Sample { t_s: now, states });
            }
        })
    };

    let trim = Control::new(cfg.aircraft.trim_thrust_n(), 0.0);
    let mut flying = vec![trim; n];
    let mut horizons = Vec::new();
    let mut reached_at = None;
    // An autonomous leader flies its own mission: it is never commanded.
    let autonomous = cfg.leader.mode == crate::config::LeaderMode::Autonomous;
    let commanded = |s: u8| !(autonomous && s == cfg.formation.leader);
    let body = async {
        // Wait for the fleet's first telemetry.
        let deadline = clock.now_s() + cfg.mission.startup_timeout_s;
        loop {
            let heard = lock(&view).latest.iter().filter(|l| l.is_some()).count();
            if heard == n || clock.now_s() > deadline {
                if heard == 0 {
                    return Err(RunError::NoTelemetry(cfg.mission.startup_timeout_s));
                }
                if heard < n {
                    warn!(
                        "only {heard} of {n} vehicles reported within {} s; flying those",
                        cfg.mission.startup_timeout_s
                    );
                }
                break;
            }
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
        // Stream wings-level trim first (PX4 needs the stream before OFFBOARD), then ask for
        // guided mode if configured.
        for &s in sys.iter().filter(|&&s| commanded(s)) {
            links.set_setpoint(s, trim)?;
        }
        clock.sleep(cfg.mission.pre_stream_s).await;
        if cfg.mission.set_guided {
            for &s in sys.iter().filter(|&&s| commanded(s)) {
                if let Err(e) = links.set_mode(s, ModeRequest::Guided).await {
                    warn!(
                        sys_id = s,
                        "vehicle {s}: guided mode refused or not acknowledged: {e}"
                    );
                }
            }
        }

        let leader_order: Vec<usize> = std::iter::once(cfg.formation.leader)
            .chain(cfg.formation.successors.iter().copied())
            .filter_map(|s| cfg.index_of(s))
            .collect();
        let mut all_slots = cfg.slots().map_err(|e| RunError::Config(e.message))?;
        let mut assigned = cfg.formation.assignment == crate::formation::Assignment::Fixed;
        let mut change_file = cfg
            .formation
            .change_file
            .as_deref()
            .map(crate::reform::ChangeFile::new);
        let m = params.apply_steps;
        let deadline_s = cfg.mission.solve_deadline_fraction * h;
        let tol = cfg.tolerance.tolerances();
        let mut planner = Some(Planner::new(params.clone(), n));
        let t0 = clock.now_s() + deadline_s;
        let mut end_at = t0;
        for k in 0..cfg.tolerance.max_horizons {
            let apply_at = t0 + (k * m) as f64 * h;
            clock.sleep_until(apply_at - deadline_s).await;
            match change_file.as_mut().and_then(|w| w.poll(&cfg)) {
                Some(Ok(next)) => {
                    all_slots = next.slots().map_err(|e| RunError::Config(e.message))?;
                    assigned = false;
                    warn!(k, shape = ?next.formation.shape, "horizon {k}: new formation {:?}, spacing {} m", next.formation.shape, next.formation.spacing_m);
                }
                Some(Err(e)) => warn!(k, "formation change refused, flying on: {e}"),
                None => {}
            }
            // An autonomous leader is predicted holding its speed at its reported roll.
            let fixed = autonomous
                .then(|| cfg.index_of(cfg.formation.leader))
                .flatten()
                .and_then(|i| Some((i, lock(&view).latest[i]?)))
                .map(|(i, t)| {
                    let roll = t.roll_rad.unwrap_or(0.0);
                    (
                        i,
                        Control::new(cfg.aircraft.thrust_for_speed_n(t.state.v_mps), roll),
                    )
                });
            if let Some((i, u)) = fixed {
                flying[i] = u;
            }
            let views: Vec<VehicleView> = (0..n)
                .map(|i| VehicleView {
                    telemetry: lock(&view).latest[i],
                    stale: links.is_stale(sys[i]),
                    flying: flying[i],
                })
                .collect();
            let Some(mut snap) =
                prepare(&cfg.aircraft, &views, &all_slots, &leader_order, apply_at)
            else {
                warn!(k, "horizon {k}: no live vehicle to fly");
                continue;
            };
            if !assigned && snap.excluded.is_empty() {
                let leader = snap.leader_id();
                all_slots = crate::formation::assign_states(
                    cfg.controller.slot_frame,
                    &snap.states,
                    &crate::rhc::rebase_slots(&all_slots, leader),
                    leader,
                );
                snap = prepare(&cfg.aircraft, &views, &all_slots, &leader_order, apply_at)
                    .unwrap_or(snap);
                assigned = true;
                info!(k, "slots assigned: {all_slots:?}");
            }
            for &i in &snap.excluded {
                links.stop(sys[i]);
                flying[i] = trim;
                if let Some(p) = planner.as_mut() {
                    p.forget(i);
                }
            }
            let errors = slot_errors_in(
                cfg.controller.slot_frame,
                cfg.leader.reference_at(apply_at - t0).map(|r| r.course_rad),
                &snap.states,
                &snap.slots,
                snap.leader_pos,
            );
            let max_err = errors.iter().map(|e| e.position_m).fold(0.0, f64::max);
            if tol.reached(&errors) && snap.excluded.is_empty() {
                info!(
                    k,
                    "formation reached: largest slot error {max_err:.2} m <= {} m", tol.position_m
                );
                reached_at.get_or_insert(k);
                if cfg.mission.on_reached == OnReached::HandBack {
                    break;
                }
            }
            // Solve on a blocking thread, never on the runtime's workers.
            let wall_deadline = Instant::now() + clock.wall_duration(apply_at - clock.now_s());
            let mut p = planner
                .take()
                .ok_or_else(|| RunError::Config("planner lost".into()))?;
            let (ids, states, slots, lp) = (
                snap.ids.clone(),
                snap.states.clone(),
                snap.slots.clone(),
                snap.leader_pos,
            );
            let started = Instant::now();
            p.set_leader_reference(cfg.leader.reference_at(apply_at - t0));
            p.set_leader_fixed(
                fixed
                    .filter(|(i, _)| *i == snap.leader_id())
                    .map(|(_, u)| u),
            );
            let (p, plan) = tokio::task::spawn_blocking(move || {
                let r = p.solve(&ids, &states, &slots, lp, &mut || {
                    Instant::now() >= wall_deadline
                });
                (p, r)
            })
            .await
            .map_err(|e| RunError::Config(format!("solver thread failed: {e}")))?;
            planner = Some(p);
            let plan = plan?;
            let solve_ms = started.elapsed().as_secs_f64() * 1e3;
            if plan.stop == StopReason::Deadline {
                warn!(k, "horizon {k}: solve deadline reached after {} generations; using the best so far", plan.history.len() - 1);
            }
            clock.sleep_until(apply_at).await;
            let mut applied = Vec::new();
            for (j, step) in plan.controls.iter().take(m).enumerate() {
                if j > 0 {
                    clock.sleep_until(apply_at + j as f64 * h).await;
                }
                let mut row = vec![trim; n];
                for (pos, &i) in snap.ids.iter().enumerate() {
                    if !commanded(sys[i]) {
                        continue;
                    }
                    match links.set_setpoint(sys[i], step[pos]) {
                        Ok(sent) => {
                            flying[i] = sent;
                            row[i] = sent;
                        }
                        Err(e) => warn!(
                            sys_id = sys[i],
                            "vehicle {}: setpoint not sent: {e}", sys[i]
                        ),
                    }
                }
                applied.push(row);
            }
            let mut all_states = vec![State::default(); n];
            for (pos, &i) in snap.ids.iter().enumerate() {
                all_states[i] = snap.states[pos];
            }
            let (min_pair, max_pair) = pair_range(&snap.states);
            let stale: Vec<u8> = snap.excluded.iter().map(|&i| sys[i]).collect();
            info!(
                k,
                fitness = plan.best_fitness,
                max_slot_error_m = max_err,
                min_pair_m = min_pair,
                max_pair_m = max_pair,
                solve_ms,
                leader = sys[snap.leader_id()],
                ?stale,
                "horizon {k}: fitness {:.4e}, largest slot error {max_err:.2} m, pairs {min_pair:.1}..{max_pair:.1} m, solve {solve_ms:.1} ms, stale {stale:?}",
                plan.best_fitness
            );
            let record = HorizonRecord {
                k,
                t_start_s: apply_at,
                states: all_states,
                controls: applied,
                best_fitness: plan.best_fitness,
                fitness_history: plan.history,
                max_slot_error_m: max_err,
                min_pair_m: min_pair,
                max_pair_m: max_pair,
                solve_ms,
                stop_reason: plan.stop.to_string(),
                excluded: snap.excluded.clone(),
                leader: snap.leader_id(),
            };
            if let Some(cb) = opts.on_horizon.as_mut() {
                cb(&record);
            }
            horizons.push(record);
            end_at = apply_at + m as f64 * h;
        }
        // Let the last horizon's controls be flown to its end before handing back.
        clock.sleep_until(end_at).await;
        Ok(())
    };
    let outcome = tokio::select! {
        r = body => r,
        _ = shutdown => {
            info!("stop requested: handing the vehicles back");
            Ok(())
        }
    };
    // Hand back: a last wings-level trim setpoint to every vehicle, then stop streaming.
    for &s in sys.iter().filter(|&&s| commanded(s)) {
        if let Err(e) = links.set_setpoint(s, trim) {
            warn!(sys_id = s, "vehicle {s}: last setpoint not sent: {e}");
        }
    }
    clock.sleep(1.0 / cfg.link.setpoint_rate_hz).await;
    links.stop_all();
    if let Some(mode) = &cfg.mission.handback_mode {
        for &s in sys.iter().filter(|&&s| commanded(s)) {
            if let Err(e) = links.set_mode(s, ModeRequest::Mode(mode.clone())).await {
                warn!(
                    sys_id = s,
                    "vehicle {s}: hand-back mode {mode} not set: {e}"
                );
            }
        }
    }
    sampler.abort();
    links.close().await?;
    event_task.abort();
    outcome?;

    let samples = std::mem::take(&mut *lock(&samples));
    let last_err = horizons
        .last()
        .map(|h| h.max_slot_error_m)
        .unwrap_or(f64::NAN);
    let verdict = match reached_at {
        Some(k) => format!("formation reached at horizon {k} (largest slot error {last_err:.2} m at the last horizon)"),
        None => format!("formation NOT reached in {} horizons: largest slot error {last_err:.2} m", horizons.len()),
    };
    let record = RunRecord {
        names: sys.iter().map(|s| format!("sys {s}")).collect(),
        leader: cfg.index_of(cfg.formation.leader).unwrap_or(0),
        slots: cfg.slots().unwrap_or_default(),
        d_safe_m: cfg.controller.d_safe_m,
        d_com_m: cfg.controller.d_com_m,
        horizon_s: h * params.apply_steps as f64,
        thrust_max_n: cfg.aircraft.thrust_max_n,
        roll_max_rad: cfg.aircraft.roll_max_rad,
        horizons,
        samples,
        reached: reached_at.is_some(),
        horizons_to_reach: reached_at,
        verdict,
    };
    if let Some(dir) = &opts.record_dir {
        std::fs::write(
            dir.join("run.json"),
            serde_json::to_string_pretty(&record).map_err(std::io::Error::other)?,
        )?;
        crate::plot::write_figures(&record, dir)?;
    }
    Ok(record)
}
