//! Timing of one horizon's solve, for `wingman bench` and `cargo bench`: the paper's
//! experiment 1 as configured, and the scaling table (N in {5, 10, 20, 50, 100}, p in {1, 3},
//! each thread count asked for), each row measured in a child process of its own so that its
//! peak resident memory is its own. Wall-clock times of whole first-horizon solves (DE included);
//! nothing here is a test.
//!
//! The fleets beyond N = 5 are [`scaled`]: N aircraft in line abreast 10 m apart re-forming
//! into a V with 10 m between neighbours on an arm (45 degrees), leader in front, with the
//! `graph` communication constraint (all pairs within Dcom cannot hold for a fleet that wide),
//! and the solver of the given config.

use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::comm::CommMode;
use crate::config::PlanConfig;
use crate::formation::{slots, Shape};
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
    pub threads: usize,
    /// Median CPU time of the process per solve (all its threads), ms: on a machine shared
    /// with other work it shows what the solve itself used.
    pub median_cpu_ms: f64,
}

impl std::fmt::Display for BenchResult {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "one horizon solve: N = {} UAVs, NP = {}, NC = {}, p = {}, {} thread(s), {} evaluations: median {:.3} ms (min {:.3}, max {:.3}) over {} runs, {:.0} ns per candidate",
            self.fleet,
            self.population,
            self.generations,
            self.prediction_steps,
            self.threads,
            self.evaluations,
            self.median_ms,
            self.min_ms,
            self.max_ms,
            self.runs,
            self.median_ms * 1e6 / self.evaluations as f64
        )
    }
}

/// Solve the first horizon of `cfg` `runs` times (each with a fresh planner and seed) and time
/// each solve; the config's `solver.threads` evaluate.
pub fn one_horizon(cfg: &PlanConfig, runs: usize) -> Result<BenchResult, PlanError> {
    one_horizon_for(cfg, runs, f64::INFINITY)
}

/// As [`one_horizon`], stopping after the run that takes the total past `budget_s` (at least
/// three runs).
pub fn one_horizon_for(
    cfg: &PlanConfig,
    runs: usize,
    budget_s: f64,
) -> Result<BenchResult, PlanError> {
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
    let runs = runs.max(1);
    let mut times = Vec::with_capacity(runs);
    let mut cpu = Vec::with_capacity(runs);
    let mut evaluations = 0;
    let begin = Instant::now();
    for r in 0..runs {
        let mut p = params.clone();
        p.seed = p.seed.wrapping_add(r as u64);
        let mut planner = Planner::new(p, n);
        let start = Instant::now();
        let cpu_start = process_cpu_s();
        let plan = planner.solve(
            &ids,
            &states,
            &cfg.fleet.slots,
            cfg.fleet.leader - 1,
            &mut || false,
        )?;
        times.push(start.elapsed().as_secs_f64() * 1e3);
        cpu.push((process_cpu_s() - cpu_start) * 1e3);
        evaluations = plan.evaluations;
        if r >= 2 && begin.elapsed().as_secs_f64() > budget_s {
            break;
        }
    }
    times.sort_by(f64::total_cmp);
    cpu.sort_by(f64::total_cmp);
    let k = times.len();
    Ok(BenchResult {
        runs: k,
        median_ms: times[k / 2],
        min_ms: times[0],
        max_ms: times[k - 1],
        evaluations,
        fleet: n,
        population: params.de.np(),
        generations: params.de.generations(),
        prediction_steps: params.cost.prediction_steps,
        threads: params.cost.threads,
        median_cpu_ms: cpu[k / 2],
    })
}

/// CPU time of this process (all threads), s.
fn process_cpu_s() -> f64 {
    let mut t = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime only writes the struct it is given.
    let ok = unsafe { libc::clock_gettime(libc::CLOCK_PROCESS_CPUTIME_ID, &mut t) } == 0;
    if ok {
        t.tv_sec as f64 + t.tv_nsec as f64 * 1e-9
    } else {
        f64::NAN
    }
}

/// `cfg` with `n` aircraft: `cfg` itself for its own fleet size, else the line abreast to V
/// scenario of the module doc (fleet, and `comm = "graph"`), everything else kept.
pub fn scaled(cfg: &PlanConfig, n: usize) -> Result<PlanConfig, String> {
    if n == cfg.fleet.initial_states.len() {
        return Ok(cfg.clone());
    }
    let line = slots(Shape::LineAbreast, n, 10.0, 0.0)?;
    let v = slots(Shape::V, n, 10.0, 45.0)?;
    let mut out = cfg.clone();
    out.fleet.leader = 1;
    out.fleet.initial_states = line.iter().map(|s| [2.0, 0.0, s[2], s[3]]).collect();
    out.fleet.slots = v;
    out.controller.comm = CommMode::Graph;
    out.controller.comm_neighbours.clear();
    Ok(out)
}

/// One row of the table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Row {
    pub n: usize,
    pub p: usize,
    pub threads: usize,
    pub population: usize,
    pub generations: usize,
    pub comm: CommMode,
    pub runs: usize,
    pub median_ms: f64,
    /// Spread of the runs: the fastest and the slowest.
    pub min_ms: f64,
    pub max_ms: f64,
    /// Candidate evaluations per second at the median.
    pub evals_per_s: f64,
    /// Median CPU time per solve of all the process's threads, ms.
    pub median_cpu_ms: f64,
    /// Peak resident memory of the process that measured the row, MiB (Linux `ru_maxrss`).
    pub peak_rss_mib: f64,
    /// The cost's vector build.
    pub isa: String,
}

/// What one row measures.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RowSpec {
    pub n: usize,
    pub p: usize,
    pub threads: usize,
    /// Override the config's NP and NC.
    pub population: Option<usize>,
    pub generations: Option<usize>,
}

/// Measure one row in this process (call it in a process of its own: the peak memory is the
/// process's). `runs` solves at most, stopping early past `budget_s`.
pub fn row(
    cfg: &PlanConfig,
    spec: RowSpec,
    runs: usize,
    budget_s: f64,
) -> Result<Row, Box<dyn std::error::Error>> {
    let RowSpec { n, p, threads, .. } = spec;
    let mut c = scaled(cfg, n)?;
    if let Some(np) = spec.population {
        c.solver.population = np;
    }
    if let Some(nc) = spec.generations {
        c.solver.generations = nc;
    }
    c.controller.prediction_steps = p;
    c.controller.apply_steps = c.controller.apply_steps.min(p);
    c.solver.threads = threads;
    let b = one_horizon_for(&c, runs, budget_s)?;
    Ok(Row {
        n,
        p,
        threads,
        population: b.population,
        generations: b.generations,
        comm: c.controller.comm,
        runs: b.runs,
        median_ms: b.median_ms,
        min_ms: b.min_ms,
        max_ms: b.max_ms,
        evals_per_s: b.evaluations as f64 / (b.median_ms * 1e-3),
        median_cpu_ms: b.median_cpu_ms,
        peak_rss_mib: peak_rss_mib(),
        isa: crate::cost::Isa::detect().name().to_string(),
    })
}

/// Peak resident set size of this process, MiB.
pub fn peak_rss_mib() -> f64 {
    // SAFETY: getrusage only writes the struct it is given.
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    let ok = unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut u) } == 0;
    if ok {
        u.ru_maxrss as f64 / 1024.0
    } else {
        f64::NAN
    }
}

/// The CPU's model name (Linux `/proc/cpuinfo`), or "unknown".
pub fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|s| s.trim().to_string())
        })
        .unwrap_or_else(|| "unknown".into())
}

/// The whole table as text, one line per row.
pub fn table(rows: &[Row]) -> String {
    let mut s = format!(
        "{:>4} {:>2} {:>7} {:>4} {:>4} {:>9} {:>4} {:>10} {:>9} {:>9} {:>12} {:>8} {:>7}\n",
        "n",
        "p",
        "threads",
        "NP",
        "NC",
        "comm",
        "runs",
        "median_ms",
        "min_ms",
        "max_ms",
        "evals_per_s",
        "cpu_ms",
        "rss_MiB"
    );
    for r in rows {
        let comm = match r.comm {
            CommMode::AllPairs => "all-pairs",
            CommMode::Leader => "leader",
            CommMode::Graph => "graph",
        };
        s += &format!(
            "{:>4} {:>2} {:>7} {:>4} {:>4} {:>9} {:>4} {:>10.3} {:>9.3} {:>9.3} {:>12.0} {:>8.3} {:>7.1}\n",
            r.n,
            r.p,
            r.threads,
            r.population,
            r.generations,
            comm,
            r.runs,
            r.median_ms,
            r.min_ms,
            r.max_ms,
            r.evals_per_s,
            r.median_cpu_ms,
            r.peak_rss_mib
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scaled_fleets_are_line_abreast_to_v() {
        let text = include_str!("../configs/paper_exp1.toml");
        let cfg = PlanConfig::from_toml(text, "paper_exp1.toml").expect("config");
        assert_eq!(scaled(&cfg, 5).expect("same"), cfg);
        let c = scaled(&cfg, 10).expect("scaled");
        assert_eq!(c.fleet.initial_states.len(), 10);
        assert_eq!(c.fleet.leader, 1);
        assert_eq!(c.controller.comm, CommMode::Graph);
        // Abreast 10 m apart: the two nearest of the leader sit 10 m to its sides.
        assert_eq!(c.fleet.initial_states[1], [2.0, 0.0, 0.0, 10.0]);
        assert_eq!(c.fleet.initial_states[2], [2.0, 0.0, 0.0, -10.0]);
        // Neighbours on an arm of the V are 10 m apart.
        let (a, b) = (c.fleet.slots[1], c.fleet.slots[3]);
        assert!(((a[2] - b[2]).hypot(a[3] - b[3]) - 10.0).abs() < 1e-9);
        let text = toml::to_string(&c).expect("serializes");
        PlanConfig::from_toml(&text, "scaled.toml").expect("a valid plan config");
    }
}
