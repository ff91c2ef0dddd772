//! The receding-horizon step (paper section 2.3 and step 3 of section 4): build the horizon's
//! cost from the fleet's current states, warm-start DE from the previous horizon's solution, solve,
//! and hand back the control sequence. Pure: the caller supplies the states and a stop test, and
//! applies the first `m` of the `p` optimized steps to the vehicles (or to the model). When
//! configured, the per-vehicle sweeps of [`crate::sweep`] refine the DE's best before it is
//! returned.
//!
//! The planner keeps the previous solution per UAV (by fleet index), so the warm start still
//! works when a UAV drops out of a horizon or rejoins: the missing ones start from trim.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::cost::{CostParams, FormationCost, SlotFrame};
use crate::de::{self, DeError, DeParams, StopReason};
use crate::model::{wrap_pi, AircraftParams, Control, State};
use crate::obstacle::Obstacle;

/// Everything a horizon's solve needs besides the states.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannerParams {
    pub aircraft: AircraftParams,
    pub cost: CostParams,
    /// Steps applied per horizon, m (0 < m <= p).
    pub apply_steps: usize,
    pub de: DeParams,
    /// Per-vehicle refinement after the whole-fleet DE (default none: the paper).
    pub sweep: Option<crate::sweep::SweepParams>,
    /// Seed of the planner's RNG: the same seed and inputs give bit-identical plans.
    pub seed: u64,
    /// Neighbour pairs of the `graph` communication constraint, by fleet index.
    pub comm_neighbours: Vec<(usize, usize)>,
    /// The cost's `d_safe_m` while the formation forms, when it differs from `cost`'s
    /// (default none: the paper, one cost throughout). Forming is while the last horizon
    /// ended with a vehicle more than twice the position tolerance from its slot (and before
    /// any horizon has ended): turns and crossings, which a short prediction of a real
    /// airframe gets wrong by more than it does near the slots.
    pub forming_keep_apart_m: Option<f64>,
    /// While forming, the distance kept grows along the prediction by this, m/s, from the
    /// forming distance at its start (default 0: the same all along).
    pub forming_growth_mps: f64,
    /// The prediction's length in steps while the formation forms, when it differs from
    /// `cost`'s (default none: the same throughout).
    pub forming_prediction_steps: Option<usize>,
}

/// One horizon's solution.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// `controls[step][uav]` for all `p` predicted steps, UAVs in the order given to `solve`.
    pub controls: Vec<Vec<Control>>,
    pub best_fitness: f64,
    /// Best fitness per generation (index 0 = initial population).
    pub history: Vec<f64>,
    pub stop: StopReason,
    pub evaluations: usize,
    /// Predicted min and max pair distance over the whole prediction.
    pub min_pair_m: f64,
    pub max_pair_m: f64,
}

/// The DE-RHC planner of one fleet of `fleet_size` UAVs.
pub struct Planner {
    params: PlannerParams,
    rng: ChaCha8Rng,
    /// Previous horizon's full control sequence per fleet index.
    previous: Vec<Option<Vec<Control>>>,
    /// Vehicles nobody commands, and shadows of flown ones, as obstacles (see
    /// [`Planner::set_obstacles`]).
    obstacles: Vec<Obstacle>,
    /// The cost's `d_safe_m` near the slots: `params.cost`'s as given.
    formed_keep_apart_m: f64,
    /// The cost's prediction length near the slots: `params.cost`'s as given.
    formed_prediction_steps: usize,
    /// The cost's rollout, used while the formation forms only (see [`Self::set_forming`]).
    rollout: Option<crate::cost::Rollout>,
}

impl Planner {
    pub fn new(params: PlannerParams, fleet_size: usize) -> Self {
        let rng = ChaCha8Rng::seed_from_u64(params.seed);
        let formed_keep_apart_m = params.cost.d_safe_m;
        let formed_prediction_steps = params.cost.prediction_steps;
        let rollout = params.cost.rollout;
        Self {
            params,
            rng,
            previous: vec![None; fleet_size],
            obstacles: Vec::new(),
            formed_keep_apart_m,
            formed_prediction_steps,
            rollout,
        }
    }

    /// From the next solve on, keep Dsafe from these vehicles (state at the apply time, and
    /// the control each is predicted to fly in each step, [`Obstacle::control_at`]); they are
    /// not optimized. A shadow of a vehicle flown in the solve is kept clear of by the others
    /// only.
    pub fn set_obstacles(&mut self, obstacles: Vec<Obstacle>) {
        self.obstacles = obstacles;
    }

    /// Solve one horizon for the UAVs `ids` (fleet indices) at `states`, with `slots` relative
    /// to the UAV at position `leader` of these lists. `should_stop` is asked once per
    /// generation.
    pub fn solve(
        &mut self,
        ids: &[usize],
        states: &[State],
        slots: &[[f64; 4]],
        leader: usize,
        should_stop: &mut dyn FnMut() -> bool,
    ) -> Result<Plan, DeError> {
        let p = self.params.cost.prediction_steps;
        let m = self.params.apply_steps;
        let trim = Control::new(self.params.aircraft.trim_thrust_n(), 0.0);
        let n = ids.len();
        let mut all_states = states.to_vec();
        let mut all_slots = slots.to_vec();
        all_states.extend(self.obstacles.iter().map(|o| o.state));
        all_slots.extend(self.obstacles.iter().map(|_| [0.0; 4]));
        // Each obstacle's control in each step of the prediction.
        let fixed: Vec<Vec<Control>> = self
            .obstacles
            .iter()
            .map(|o| (0..p).map(|j| o.control_at(j)).collect())
            .collect();
        // The neighbour pairs among the UAVs flying this horizon, by position in `ids`.
        let at = |id: usize| ids.iter().position(|&i| i == id);
        let shadows: Vec<Option<usize>> = self
            .obstacles
            .iter()
            .map(|o| o.shadow.then(|| at(o.id)).flatten())
            .collect();
        let neighbours: Vec<(usize, usize)> = self
            .params
            .comm_neighbours
            .iter()
            .filter_map(|&(a, b)| Some((at(a)?, at(b)?)))
            .collect();
        let mut problem = FormationCost::with_neighbours(
            self.params.aircraft,
            self.params.cost,
            all_states.clone(),
            all_slots.clone(),
            leader,
            &neighbours,
        );
        if !fixed.is_empty() {
            problem = problem
                .with_obstacle_plans(n, &fixed)
                .with_shadows(&shadows);
        }
        // Warm start: the previous solution shifted by m, its last step repeated; half of the
        // population are copies of it, the other half uniform (paper, section 4 step 3).
        let mut seeds = Vec::new();
        if ids
            .iter()
            .any(|&id| self.previous.get(id).is_some_and(|s| s.is_some()))
        {
            let warm: Vec<Vec<Control>> = (0..p)
                .map(|j| {
                    ids.iter()
                        .map(|&id| match self.previous.get(id).and_then(|s| s.as_ref()) {
                            Some(seq) => seq[(j + m).min(seq.len() - 1)],
                            None => trim,
                        })
                        .chain(fixed.iter().map(|plan| plan[j]))
                        .collect()
                })
                .collect();
            let seed = FormationCost::encode(&warm);
            seeds = vec![seed; self.params.de.np() / 2];
        }
        let result = de::minimize(
            &self.params.de,
            &mut problem,
            &mut self.rng,
            &seeds,
            should_stop,
        )?;
        let mut result = result;
        if let Some(sp) = self.params.sweep.filter(|sp| sp.sweeps > 0) {
            let r = crate::sweep::refine(
                self.params.aircraft,
                self.params.cost,
                &all_states,
                &all_slots,
                leader,
                &crate::sweep::Fleet {
                    neighbours: &neighbours,
                    obstacles: &fixed,
                    shadows: &shadows,
                },
                &result.best,
                result.best_cost,
                &sp,
                &mut self.rng,
                should_stop,
            )?;
            result.best = r.best;
            result.best_cost = r.best_cost;
            result.evaluations += r.evaluations;
            if r.stopped {
                result.stop = StopReason::Deadline;
            }
        }
        let mut controls = problem.decode(&result.best);
        let breakdown = problem.breakdown(&result.best);
        for step in &mut controls {
            step.truncate(n);
        }
        for (col, &id) in ids.iter().enumerate() {
            if let Some(slot) = self.previous.get_mut(id) {
                *slot = Some(controls.iter().map(|step| step[col]).collect());
            }
        }
        Ok(Plan {
            controls,
            best_fitness: result.best_cost,
            history: result.history,
            stop: result.stop,
            evaluations: result.evaluations,
            min_pair_m: breakdown.min_pair_m,
            max_pair_m: breakdown.max_pair_m,
        })
    }

    /// Set (or clear) what the leader is commanded to fly from the next solve on.
    pub fn set_leader_reference(&mut self, r: Option<crate::cost::LeaderReference>) {
        self.params.cost.leader_reference = r;
    }

    /// Solve from the next horizon on as for a forming formation or one near its slots: keep
    /// pairs as far apart as [`PlannerParams::forming_keep_apart_m`] says (when given), predict
    /// [`PlannerParams::forming_prediction_steps`] (when given), and continue the wingmen's
    /// flights by the cost's rollout ([`crate::cost::Rollout`], when given) while forming
    /// only. Near the slots the prediction alone flies the formation: the rollout's plain law,
    /// many steps long, would outweigh it (in one ArduPlane SITL flight with a rollout
    /// throughout and no radius, the held V's slot error was 8.0 m at the 95th percentile,
    /// against 2.8 to 3.8 m in the flights without).
    pub fn set_forming(&mut self, forming: bool) {
        let start = match self.params.forming_keep_apart_m {
            Some(d) if forming => d,
            _ => self.formed_keep_apart_m,
        };
        let growth = if forming {
            self.params.forming_growth_mps
        } else {
            0.0
        };
        let steps = match self.params.forming_prediction_steps {
            Some(p) if forming => p,
            _ => self.formed_prediction_steps,
        };
        let c = &mut self.params.cost;
        c.prediction_steps = steps;
        c.d_safe_growth_mps = growth;
        c.d_safe_m = start + growth * c.horizon_s * c.prediction_steps as f64;
        self.params.cost.rollout = self.rollout.filter(|_| forming);
    }

    /// The steps the next solve predicts (see [`Self::set_forming`]).
    pub fn prediction_steps(&self) -> usize {
        self.params.cost.prediction_steps
    }

    /// The distance the next solve keeps every pair apart, m (at the prediction's end, when
    /// it grows along it).
    pub fn keep_apart_m(&self) -> f64 {
        self.params.cost.d_safe_m
    }

    /// Whether the next solve continues the wingmen's flights by the cost's rollout.
    pub fn rolls_out(&self) -> bool {
        self.params.cost.rollout.is_some()
    }

    /// Fix (or free) the leader's control over the whole prediction: a leader that flies on
    /// its own, predicted from its current state and this estimate.
    pub fn set_leader_fixed(&mut self, u: Option<Control>) {
        self.params.cost.leader_fixed = u;
    }

    /// Forget a UAV's previous solution (e.g. it was lost).
    pub fn forget(&mut self, id: usize) {
        if let Some(s) = self.previous.get_mut(id) {
            *s = None;
        }
    }
}

/// How far each UAV is from its slot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SlotError {
    pub position_m: f64,
    pub speed_mps: f64,
    pub heading_rad: f64,
}

/// Slot errors of every UAV relative to the leader at position `leader`, earth-frame slots.
pub fn slot_errors(states: &[State], slots: &[[f64; 4]], leader: usize) -> Vec<SlotError> {
    slot_errors_in(SlotFrame::Earth, None, states, slots, leader)
}

/// Slot errors with the slots' positions in `frame`, which turns with `course` (the leader's
/// commanded course) if given, else with the leader's own.
pub fn slot_errors_in(
    frame: SlotFrame,
    course: Option<f64>,
    states: &[State],
    slots: &[[f64; 4]],
    leader: usize,
) -> Vec<SlotError> {
    let l = states[leader];
    let (sn, cs) = course.unwrap_or(l.psi_rad).sin_cos();
    states
        .iter()
        .zip(slots)
        .map(|(s, slot)| {
            let (dx, dy) = frame.offset(slot, sn, cs);
            (s, slot, dx, dy)
        })
        .map(|(s, slot, dx, dy)| SlotError {
            position_m: (dx - (s.x_m - l.x_m)).hypot(dy - (s.y_m - l.y_m)),
            speed_mps: (slot[0] - (s.v_mps - l.v_mps)).abs(),
            heading_rad: wrap_pi(slot[1] - (s.psi_rad - l.psi_rad)).abs(),
        })
        .collect()
}

/// Tolerances for "formation reached".
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tolerances {
    pub position_m: f64,
    pub speed_mps: f64,
    pub heading_rad: f64,
}

impl Tolerances {
    pub fn reached(&self, errors: &[SlotError]) -> bool {
        errors.iter().all(|e| {
            e.position_m <= self.position_m
                && e.speed_mps <= self.speed_mps
                && e.heading_rad <= self.heading_rad
        })
    }
}

/// Re-express slots relative to a new reference UAV (when the leader is lost, its successor
/// takes over): every remaining UAV keeps its place in the same formation.
pub fn rebase_slots(slots: &[[f64; 4]], new_leader: usize) -> Vec<[f64; 4]> {
    let r = slots[new_leader];
    slots
        .iter()
        .map(|s| [s[0] - r[0], s[1] - r[1], s[2] - r[2], s[3] - r[3]])
        .collect()
}
