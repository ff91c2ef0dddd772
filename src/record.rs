//! The record of a run (offline `plan` or live `run`): what every horizon started from, what was
//! solved and applied, and finely sampled trajectories. Serialized as the `--json` output and
//! drawn by [`crate::plot`].

use serde::{Deserialize, Serialize};

use crate::model::{Control, State};
use crate::verdict::Verdict;

/// Everything about one horizon.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct HorizonRecord {
    /// Horizon index k (0-based).
    pub k: usize,
    /// Start time of the horizon, s.
    pub t_start_s: f64,
    /// Every UAV's state at the start (index = UAV, in fleet order).
    pub states: Vec<State>,
    /// The controls applied during this horizon: `controls[step][uav]`, `m` steps.
    pub controls: Vec<Vec<Control>>,
    /// Best fitness of the solve.
    pub best_fitness: f64,
    /// Best fitness after each generation (index 0 = initial population).
    pub fitness_history: Vec<f64>,
    /// Largest distance from a UAV to its slot at the end of the applied steps, m.
    pub max_slot_error_m: f64,
    /// Largest speed and heading difference from the slots' at the end of the applied steps.
    #[serde(default)]
    pub max_speed_error_mps: f64,
    #[serde(default)]
    pub max_heading_error_rad: f64,
    /// Every UAV within every tolerance at the end of this horizon (and none left out).
    #[serde(default)]
    pub within_tolerance: bool,
    /// The run's verdict as judged at the end of this horizon.
    #[serde(default)]
    pub verdict: Verdict,
    /// Smallest and largest pairwise distance during the applied steps (within 1 cm of the true
    /// extremes of the model's trajectories from this horizon's start states), m.
    pub min_pair_m: f64,
    pub max_pair_m: f64,
    /// Wall-clock solve time, ms.
    pub solve_ms: f64,
    /// Why the solver stopped (`generations`, `target`, `deadline`).
    pub stop_reason: String,
    /// UAVs (fleet indices) that were left out of this horizon (stale or lost).
    #[serde(default)]
    pub excluded: Vec<usize>,
    /// Fleet index of the acting leader (a successor when the leader is lost).
    #[serde(default)]
    pub leader: usize,
    /// The distance the solve kept every pair apart, m: `d_safe_m` plus the margin, or plus
    /// the forming margin while the formation forms, at the prediction's end when it grows
    /// along it (`d_safe_forming_growth_mps`; 0 in records older than this field).
    #[serde(default)]
    pub keep_apart_m: f64,
}

/// One sampled instant of the whole fleet.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Sample {
    pub t_s: f64,
    /// Every UAV's state; `None` where the UAV was not known at that time.
    pub states: Vec<Option<State>>,
}

/// A whole run.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RunRecord {
    /// Names of the UAVs, in fleet order (e.g. `uav1` or `sys 2`).
    pub names: Vec<String>,
    /// Leader's fleet index.
    pub leader: usize,
    /// Slot offsets from the leader, `[v, psi, x, y]` per UAV: at the end of the run (as an
    /// optimal assignment dealt them, after the last change of formation).
    pub slots: Vec<[f64; 4]>,
    pub d_safe_m: f64,
    pub d_com_m: f64,
    pub horizon_s: f64,
    pub thrust_max_n: f64,
    pub roll_max_rad: f64,
    pub horizons: Vec<HorizonRecord>,
    /// Trajectory samples over the whole run (at least 10 per horizon).
    pub samples: Vec<Sample>,
    /// Whether the run ended in formation (reached or held), and after how many horizons flown
    /// the formation was first reached.
    pub reached: bool,
    pub horizons_to_reach: Option<usize>,
    /// The final verdict.
    #[serde(default)]
    pub outcome: Verdict,
    /// The run was ended by a stop request (Ctrl-C, SIGTERM) before the driver was done.
    #[serde(default)]
    pub stopped: bool,
    /// Human-readable verdict line.
    pub verdict: String,
}
