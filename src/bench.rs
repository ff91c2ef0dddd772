//! Timing of one horizon's solve, for `wingman bench` and `cargo bench`.

use std::time::Instant;

use crate::config::PlanConfig;
use crate::model::State;
use crate::plan::PlanError;
use crate::rhc::Planner;

/// Timings of repeated first-horizon solves.
#[derive(Debug, Clone)]
pub struct BenchResult {
    pub runs: usize,
    pub median_ms: f64,
    pub min_ms: f64,
    pub max_ms: f64,
    pub evaluations: usize,
    pub fleet: usize,
    pub population: usize,
    pub generations: usize,
    pub prediction_steps: usize,
}

impl std::fmt::Display for BenchResult {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "one horizon solve: N = {} UAVs, NP = {}, NC = {}, p = {}, {} evaluations: median {:.3} ms (min {:.3}, max {:.3}) over {} runs, {:.0} ns per candidate",
            self.fleet,
            self.population,
            self.generations,
            self.prediction_steps,
            self.evaluations,
            self.median_ms,
            self.min_ms,
            self.max_ms,
            self.runs,
            self.median_ms * 1e6 / self.evaluations as f64
        )
    }
}

/// Solve the first horizon of `cfg` `runs` times (each with a fresh planner and seed) on this
/// thread and time each solve.
pub fn one_horizon(cfg: &PlanConfig, runs: usize) -> Result<BenchResult, PlanError> {
    let params = cfg
        .controller_config()
        .planner_params()
        .map_err(|e| e.at("bench config"))?;
    cfg.fleet.validate().map_err(|e| e.at("bench config"))?;
    let n = cfg.fleet.initial_states.len();
    let ids: Vec<usize> = (0..n).collect();
    let states: Vec<State> = cfg
        .fleet
        .initial_states
        .iter()
        .map(|a| State::from_array(*a))
        .collect();
    let mut times = Vec::with_capacity(runs);
    let mut evaluations = 0;
    for r in 0..runs {
        let mut p = params.clone();
        p.seed = p.seed.wrapping_add(r as u64);
        let mut planner = Planner::new(p, n);
        let start = Instant::now();
        let plan = planner.solve(
            &ids,
            &states,
            &cfg.fleet.slots,
            cfg.fleet.leader - 1,
            &mut || false,
        )?;
        times.push(start.elapsed().as_secs_f64() * 1e3);
        evaluations = plan.evaluations;
    }
    times.sort_by(f64::total_cmp);
    Ok(BenchResult {
        runs,
        median_ms: times[runs / 2],
        min_ms: times[0],
        max_ms: times[runs - 1],
        evaluations,
        fleet: n,
        population: params.de.np(),
        generations: params.de.generations(),
        prediction_steps: params.cost.prediction_steps,
    })
}
