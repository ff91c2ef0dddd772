//! `wingman plan`: the receding-horizon loop run offline against the model itself — solve at k,
//! apply the first m optimized steps to the exact model, repeat until every UAV is within
//! tolerance of its slot or `max_horizons` is reached.

use std::time::Instant;

use crate::config::{ConfigError, PlanConfig};
use crate::de::DeError;
use crate::model::{Arc, State};
use crate::record::{HorizonRecord, RunRecord, Sample};
use crate::rhc::{slot_errors_in, Planner};

/// Run the whole reconfiguration; `progress` sees each horizon as it is done.
/// Why a plan could not run.
#[derive(Debug, thiserror::Error)]
pub enum PlanError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error("solver: {0}")]
    Solver(#[from] DeError),
}

pub fn run(
    cfg: &PlanConfig,
    progress: &mut dyn FnMut(&HorizonRecord),
) -> Result<RunRecord, PlanError> {
    let cc = cfg.controller_config();
    cfg.fleet.validate().map_err(|e| e.at("plan config"))?;
    let params = cc.planner_params().map_err(|e| e.at("plan config"))?;
    let n = cfg.fleet.initial_states.len();
    let leader = cfg.fleet.leader - 1;
    let slots = cfg.fleet.slots.clone();
    let ids: Vec<usize> = (0..n).collect();
    let tol = cc.tolerance.tolerances();
    let h = params.cost.horizon_s;
    let m = params.apply_steps;
    let s_count = params.cost.samples_per_step;
    let aircraft = params.aircraft;
    let mut planner = Planner::new(params, n);
    let mut states: Vec<State> = cfg
        .fleet
        .initial_states
        .iter()
        .map(|a| State::from_array(*a))
        .collect();
    let mut t = 0.0;
    let mut samples = vec![Sample {
        t_s: 0.0,
        states: states.iter().copied().map(Some).collect(),
    }];
    let mut horizons = Vec::new();
    let mut reached_at = None;
    for k in 0..cc.tolerance.max_horizons {
        planner.set_leader_reference(cc.leader.reference_at(t));
        let start = Instant::now();
        let plan = planner.solve(&ids, &states, &slots, leader, &mut || false)?;
        let solve_ms = start.elapsed().as_secs_f64() * 1e3;
        let start_states = states.clone();
        let t_start = t;
        let mut min_pair = f64::INFINITY;
        let mut max_pair = 0.0f64;
        for step in plan.controls.iter().take(m) {
            let arcs: Vec<Arc> = states
                .iter()
                .zip(step)
                .map(|(s, u)| Arc::new(&aircraft, s, u))
                .collect();
            for q in 1..=s_count {
                let dt = q as f64 * h / s_count as f64;
                let now: Vec<State> = arcs.iter().map(|a| a.at(dt)).collect();
                let (lo, hi) = pair_range(&now);
                min_pair = min_pair.min(lo);
                max_pair = max_pair.max(hi);
                samples.push(Sample {
                    t_s: t + dt,
                    states: now.iter().copied().map(Some).collect(),
                });
            }
            states = arcs.iter().map(|a| a.at(h)).collect();
            t += h;
        }
        let course = cc.leader.reference_at(t).map(|r| r.course_rad);
        let errors = slot_errors_in(cc.controller.slot_frame, course, &states, &slots, leader);
        let record = HorizonRecord {
            k,
            t_start_s: t_start,
            states: start_states,
            controls: plan.controls.iter().take(m).cloned().collect(),
            best_fitness: plan.best_fitness,
            fitness_history: plan.history,
            max_slot_error_m: errors.iter().map(|e| e.position_m).fold(0.0, f64::max),
            min_pair_m: min_pair,
            max_pair_m: max_pair,
            solve_ms,
            stop_reason: plan.stop.to_string(),
            excluded: Vec::new(),
            leader,
        };
        progress(&record);
        horizons.push(record);
        if tol.reached(&errors) {
            reached_at = Some(k + 1);
            break;
        }
    }
    let last = horizons
        .last()
        .map(|h| h.max_slot_error_m)
        .unwrap_or(f64::NAN);
    let min_all = horizons
        .iter()
        .map(|h| h.min_pair_m)
        .fold(f64::INFINITY, f64::min);
    let max_all = horizons.iter().map(|h| h.max_pair_m).fold(0.0, f64::max);
    let verdict = match reached_at {
        Some(k) => format!(
            "formation reached after {k} horizons ({:.1} s): largest slot error {last:.2} m <= {} m; pair distances {min_all:.2}..{max_all:.2} m",
            k as f64 * m as f64 * h,
            tol.position_m
        ),
        None => format!(
            "formation NOT reached in {} horizons: largest slot error {last:.2} m > {} m; pair distances {min_all:.2}..{max_all:.2} m",
            horizons.len(),
            tol.position_m
        ),
    };
    Ok(RunRecord {
        names: (1..=n).map(|i| format!("UAV{i}")).collect(),
        leader,
        slots,
        d_safe_m: cfg.controller.d_safe_m,
        d_com_m: cfg.controller.d_com_m,
        horizon_s: h * m as f64,
        thrust_max_n: cfg.aircraft.thrust_max_n,
        roll_max_rad: cfg.aircraft.roll_max_rad,
        horizons,
        samples,
        reached: reached_at.is_some(),
        horizons_to_reach: reached_at,
        verdict,
    })
}

/// Smallest and largest pairwise distance among `states`.
pub fn pair_range(states: &[State]) -> (f64, f64) {
    let mut lo = f64::INFINITY;
    let mut hi = 0.0f64;
    for a in 0..states.len() {
        for b in a + 1..states.len() {
            let d = (states[a].x_m - states[b].x_m).hypot(states[a].y_m - states[b].y_m);
            lo = lo.min(d);
            hi = hi.max(d);
        }
    }
    (lo, hi)
}

/// The table's header line.
pub const TABLE_HEADER: &str =
    "  k      best fitness   max slot err m   min pair m   max pair m   solve ms  stop";

/// One table row.
pub fn table_row(h: &HorizonRecord) -> String {
    format!(
        "{:>3}  {:>16.6e}  {:>15.3}  {:>11.3}  {:>11.3}  {:>9.2}  {}{}",
        h.k,
        h.best_fitness,
        h.max_slot_error_m,
        h.min_pair_m,
        h.max_pair_m,
        h.solve_ms,
        h.stop_reason,
        if h.excluded.is_empty() {
            String::new()
        } else {
            format!("  excluded {:?}", h.excluded)
        }
    )
}
