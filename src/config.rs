//! Typed configuration of the controller, shared by `wingman plan` (offline, against the model)
//! and `wingman run` (live). Every section has paper defaults, unknown keys are rejected, and
//! [`ControllerConfig::validate`] checks the values once, naming the key and the value.

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::comm::CommMode;
use crate::cost::{Approach, CostParams, LeaderReference, Rollout, SlotFrame, SpeedBounds};
use crate::de::DeParams;
use crate::model::AircraftParams;
use crate::rhc::{PlannerParams, Tolerances};

#[derive(Debug, Error)]
pub enum ConfigError {
    #[error("cannot read {path}: {source}")]
    Read {
        path: String,
        source: std::io::Error,
    },
    #[error("{path}: {message}")]
    Parse { path: String, message: String },
    #[error("{path}: `{key}` = {value}: {message}")]
    Invalid {
        path: String,
        key: String,
        value: String,
        message: String,
    },
}

/// A rejected value, before the file path is known.
#[derive(Debug, Clone, PartialEq)]
pub struct Invalid {
    pub key: String,
    pub value: String,
    pub message: String,
}

impl Invalid {
    pub fn new(key: &str, value: impl std::fmt::Debug, message: &str) -> Self {
        Self {
            key: key.to_string(),
            value: format!("{value:?}"),
            message: message.to_string(),
        }
    }
    pub fn at(self, path: &str) -> ConfigError {
        ConfigError::Invalid {
            path: path.to_string(),
            key: self.key,
            value: self.value,
            message: self.message,
        }
    }
}

/// `[controller]`: the receding horizon and the cost.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RhcSection {
    /// Length of one horizon (control held constant), s.
    pub horizon_s: f64,
    /// Prediction length p, in horizons.
    pub prediction_steps: usize,
    /// Prediction length while the formation forms, in horizons (default:
    /// `prediction_steps`): while the last horizon ended with a vehicle more than twice
    /// `tolerance.tolerance_m` from its slot. A longer prediction sees a crossing sooner;
    /// near the slots the shorter one holds the formation steadier through latency.
    pub forming_prediction_steps: Option<usize>,
    /// Horizons applied per solve, m (0 < m <= p).
    pub apply_steps: usize,
    /// Distance samples per horizon for the penalty integral (>= 10).
    pub samples_per_horizon: usize,
    /// Diagonal of Q for (v, psi, x, y).
    pub q_diag: [f64; 4],
    /// Penalty weight omega.
    pub omega: f64,
    /// Safe anti-collision distance Dsafe, m.
    pub d_safe_m: f64,
    /// Communication distance Dcom, m.
    pub d_com_m: f64,
    /// Frame of the slots' positions: `"earth"` (default, the paper: `[dv, dpsi, north,
    /// east]`) or `"leader"` (`[dv, dpsi, forward, right]` of the leader, turning with its
    /// course).
    pub slot_frame: SlotFrame,
    /// Every aircraft's speed floor, m/s (default none): a speed below it over the prediction
    /// is penalized with omega like a Dsafe violation (m/s times s).
    pub speed_floor_mps: Option<f64>,
    /// Every aircraft's speed ceiling, m/s (default none), penalized like the floor.
    pub speed_ceiling_mps: Option<f64>,
    /// Weight of each squared change of roll command, per rad^2 (default 0): from the roll
    /// flown now to the first step's, then step to step.
    pub roll_change_weight: f64,
    /// A wingman far from its slot pays for pointing away from it, per m (default 0: off): at
    /// the end of the prediction, each aircraft more than `approach_radius_m` from its slot
    /// adds `approach_weight (d - approach_radius_m) (1 - cos a)`, `d` its distance from the
    /// slot and `a` the angle between its course and the line to the slot. A prediction of a
    /// few seconds cannot see which way round a wingman flying away from its slot should turn.
    pub approach_weight: f64,
    /// Distance from its slot within which `approach_weight` adds nothing, m (default 60).
    pub approach_radius_m: f64,
    /// Horizons each wingman's flight is continued past the prediction by a plain guidance
    /// law while the formation forms (as for `d_safe_forming_margin_m`), each adding the
    /// position and heading terms of `q_diag` (default 0: off): the slot flies on at the
    /// leader's speed along its course, the wingman turns at most at full bank onto the slot's
    /// track (see `rollout_lookahead_m`) and changes speed to close on the slot. It tells the
    /// solver how much turn a wingman far from its slot still has to fly.
    pub rollout_steps: usize,
    /// How far ahead along the slot's track the rollout's guidance steers a wingman onto it,
    /// m (default 100).
    pub rollout_lookahead_m: f64,
    /// Within this distance of its slot at the prediction's end a wingman has no rollout,
    /// from twice it the whole, in between the fraction of the way, m (default 60): near its
    /// slot the prediction alone flies it.
    pub rollout_radius_m: f64,
    /// The solver keeps pairs this much farther apart than `d_safe_m`, m (default 0): room
    /// for what the prediction gets wrong on a real airframe. Dsafe itself is what the
    /// formation is checked against.
    pub d_safe_margin_m: f64,
    /// The margin while the formation forms, m (default: `d_safe_margin_m`): while the last
    /// horizon ended with a vehicle more than twice `tolerance.tolerance_m` from its slot
    /// (at the start, after a change of formation). Forming turns and crosses, and a real
    /// airframe strays from the prediction more than near its slot.
    pub d_safe_forming_margin_m: Option<f64>,
    /// Each prediction step in which a pair comes closer than the distance kept (`d_safe_m`
    /// plus the margin in force) adds `omega` times this times how far inside at the pair's
    /// closest, s (default 0: the paper's integral alone). The integral prices a pass at 2 m
    /// lasting a fraction of a second below a long one at 20 m: when no plan keeps every pair
    /// apart, this makes the solver take the one that passes widest.
    pub closest_approach_weight_s: f64,
    /// While forming, the distance kept grows along the prediction by this, m/s (default 0:
    /// the same all along): from `d_safe_m` plus the forming margin at the prediction's start
    /// to that plus this times the prediction's length at its end. A turning airframe strays
    /// from its prediction the more the further ahead it is predicted. For two wingmen it
    /// grows no further than their slots' distance less twice `tolerance.tolerance_m`, and
    /// never below the forming distance (so not at all for neighbours closer than that):
    /// grown for every pair, it held neighbours off their slots (one ArduPlane SITL flight,
    /// README).
    pub d_safe_forming_growth_mps: f64,
    /// Which pairs must stay within `d_com_m`: `"all-pairs"` (default, the paper's eq. 5),
    /// `"leader"` (each aircraft and the leader) or `"graph"` (the pairs of
    /// `comm_neighbours`, or without them the minimum spanning tree of the positions at the
    /// start of each horizon, which holds every aircraft's nearest neighbour).
    pub comm: CommMode,
    /// Neighbour pairs for `comm = "graph"`, UAVs numbered from 1 in fleet order (default
    /// none). A pair whose aircraft is not flying a horizon is left out of it.
    pub comm_neighbours: Vec<[usize; 2]>,
}

impl RhcSection {
    /// The distance pairs are kept apart while forming, m, when it differs from the formed
    /// formation's.
    pub fn forming_keep_apart_m(&self) -> Option<f64> {
        let margin = self.d_safe_forming_margin_m?;
        (margin != self.d_safe_margin_m).then_some(self.d_safe_m + margin)
    }

    /// Check that `comm_neighbours` name UAVs of a fleet of `n`.
    pub fn validate_neighbours(&self, n: usize) -> Result<(), Invalid> {
        for (i, pair) in self.comm_neighbours.iter().enumerate() {
            if pair.iter().any(|&u| u > n) {
                return Err(Invalid::new(
                    &format!("controller.comm_neighbours[{i}]"),
                    pair,
                    &format!("names a UAV beyond the fleet of {n}"),
                ));
            }
        }
        Ok(())
    }

    /// The speed bounds, if either is set.
    pub fn speed_bounds(&self) -> Option<SpeedBounds> {
        if self.speed_floor_mps.is_none() && self.speed_ceiling_mps.is_none() {
            return None;
        }
        Some(SpeedBounds {
            floor_mps: self.speed_floor_mps.unwrap_or(f64::NEG_INFINITY),
            ceiling_mps: self.speed_ceiling_mps.unwrap_or(f64::INFINITY),
        })
    }
}

/// How the leader's own flight is chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LeaderMode {
    /// The leader is optimized like every UAV and has no aim of its own (the paper).
    #[default]
    Free,
    /// The leader holds `airspeed_mps` and the course of the current leg, as cost terms.
    Commanded,
    /// The leader flies its own autopilot mission or loiter and is never commanded; the others
    /// take their slots around its track, predicted from its state, its reported roll and the
    /// thrust that holds its speed.
    Autonomous,
}

/// One leg of the leader's commanded flight.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Leg {
    /// Course, degrees clockwise from North.
    pub course_deg: f64,
    /// How long to fly it, s; the last leg is held after its time is up.
    pub duration_s: f64,
}

/// `[leader]`: what the formation flies.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LeaderSection {
    /// `"free"` (default, the paper), `"commanded"` or `"autonomous"`.
    pub mode: LeaderMode,
    /// Commanded speed, m/s (default 0; required with `commanded`).
    pub airspeed_mps: f64,
    /// Weight of the leader's squared speed error, per (m/s)^2 (default 1).
    pub speed_weight: f64,
    /// Weight of the leader's squared course error, per rad^2 (default 100).
    pub course_weight: f64,
    /// The leader's roll bound, rad (default pi/2: the aircraft's `roll_max_rad`): a gentler
    /// turn lets the wingmen on the outside of it keep their slots.
    pub roll_max_rad: f64,
    /// The commanded course turns from one leg's course to the next at this rate, deg/s
    /// (default 3): the leader leads the formation into a turn it can fly together.
    pub turn_rate_max_deg_s: f64,
    /// Course legs flown in turn from the start of the run (at least one with `commanded`).
    pub legs: Vec<Leg>,
}

impl Default for LeaderSection {
    fn default() -> Self {
        Self {
            mode: LeaderMode::Free,
            airspeed_mps: 0.0,
            speed_weight: 1.0,
            course_weight: 100.0,
            roll_max_rad: std::f64::consts::FRAC_PI_2,
            turn_rate_max_deg_s: 3.0,
            legs: Vec::new(),
        }
    }
}

impl LeaderSection {
    /// The reference `t_s` seconds after the start of the run (`None` unless commanded). Once
    /// a leg's turn is flown, the reference already holds the next leg's turn, starting when
    /// that leg does, so a prediction that reaches past the leg's end sees it coming.
    pub fn reference_at(&self, t_s: f64) -> Option<LeaderReference> {
        if self.mode != LeaderMode::Commanded {
            return None;
        }
        // The leg flown at t_s, when it began, and the course it turns from.
        let first = self.legs.first()?;
        let (mut start, mut from, mut index) = (0.0, first.course_deg, 0);
        for (i, l) in self.legs.iter().enumerate() {
            index = i;
            if i > 0 {
                from = self.legs[i - 1].course_deg;
            }
            if t_s < start + l.duration_s || i + 1 == self.legs.len() {
                break;
            }
            start += l.duration_s;
        }
        let leg = &self.legs[index];
        // Turn from the last leg's course by the shorter way, at most turn_rate_max_deg_s.
        let shorter = |from: f64, to: f64| (to - from + 540.0).rem_euclid(360.0) - 180.0;
        let turn = shorter(from, leg.course_deg);
        let most = self.turn_rate_max_deg_s * (t_s - start).max(0.0);
        let course_deg = from + turn.clamp(-most, most);
        let mut left = turn - turn.clamp(-most, most);
        let mut turn_in_s = 0.0;
        if left == 0.0 {
            if let Some(next) = self.legs.get(index + 1) {
                left = shorter(leg.course_deg, next.course_deg);
                turn_in_s = (start + leg.duration_s - t_s).max(0.0);
            }
        }
        Some(LeaderReference {
            speed_mps: self.airspeed_mps,
            course_rad: course_deg.to_radians(),
            course_rate_rad_s: if left == 0.0 {
                0.0
            } else {
                self.turn_rate_max_deg_s.to_radians() * left.signum()
            },
            course_turn_left_rad: left.to_radians(),
            turn_in_s,
            speed_weight: self.speed_weight,
            course_weight: self.course_weight,
            roll_max_rad: self.roll_max_rad,
        })
    }

    fn validate(&self) -> Result<(), Invalid> {
        if self.mode != LeaderMode::Commanded {
            return Ok(());
        }
        within("leader.airspeed_mps", self.airspeed_mps, 0.01, 1e4)?;
        within(
            "leader.roll_max_rad",
            self.roll_max_rad,
            1e-3,
            std::f64::consts::FRAC_PI_2,
        )?;
        within(
            "leader.turn_rate_max_deg_s",
            self.turn_rate_max_deg_s,
            1e-3,
            1000.0,
        )?;
        for (key, w) in [
            ("leader.speed_weight", self.speed_weight),
            ("leader.course_weight", self.course_weight),
        ] {
            within(key, w, 0.0, 1e12)?;
        }
        if self.legs.is_empty() {
            return Err(Invalid::new(
                "leader.legs",
                "[]",
                "a commanded leader needs at least one leg",
            ));
        }
        for (i, l) in self.legs.iter().enumerate() {
            within(
                &format!("leader.legs[{i}].course_deg"),
                l.course_deg,
                -1e4,
                1e4,
            )?;
            within(
                &format!("leader.legs[{i}].duration_s"),
                l.duration_s,
                1e-3,
                1e7,
            )?;
        }
        Ok(())
    }
}

impl Default for RhcSection {
    fn default() -> Self {
        Self {
            horizon_s: 1.0,
            prediction_steps: 1,
            forming_prediction_steps: None,
            apply_steps: 1,
            samples_per_horizon: 10,
            q_diag: [1.0; 4],
            omega: 1e10,
            d_safe_m: 5.0,
            d_com_m: 50.0,
            slot_frame: SlotFrame::Earth,
            speed_floor_mps: None,
            speed_ceiling_mps: None,
            roll_change_weight: 0.0,
            approach_weight: 0.0,
            approach_radius_m: 60.0,
            rollout_steps: 0,
            rollout_lookahead_m: 100.0,
            rollout_radius_m: 60.0,
            d_safe_margin_m: 0.0,
            d_safe_forming_margin_m: None,
            closest_approach_weight_s: 0.0,
            d_safe_forming_growth_mps: 0.0,
            comm: CommMode::AllPairs,
            comm_neighbours: Vec::new(),
        }
    }
}

/// `[solver]`: Differential Evolution.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SolverSection {
    /// Population size NP.
    pub population: usize,
    /// Generations NC.
    pub generations: usize,
    /// Mutation factor F.
    pub f: f64,
    /// Crossover rate CR.
    pub cr: f64,
    /// RNG seed.
    pub seed: u64,
    /// Stop a solve early once the best fitness is at or below this.
    pub target_fitness: Option<f64>,
    /// DE variant: `"paper"` (default: DE/rand/1/bin with `f` and `cr`), `"jde"` (F and CR
    /// self-adapting per member, starting from `f` and `cr`) or `"shade"` (success-history
    /// adaptation, current-to-pbest/1 with an archive).
    pub algorithm: crate::de::Algorithm,
    /// Rounds of the per-vehicle decomposition after the whole-fleet DE (default 0: none):
    /// each aircraft's controls in turn against the others' plan (see [`crate::sweep`]).
    pub sweeps: usize,
    /// Population of each aircraft's DE in a sweep (default 16).
    pub sweep_population: usize,
    /// Generations of each aircraft's DE in a sweep (default 20).
    pub sweep_generations: usize,
    /// Threads that evaluate each generation's trials (default 1; at least 1). Plans are the
    /// same bits for any count: trials are made on one thread from the seeded RNG.
    pub threads: usize,
}

impl Default for SolverSection {
    fn default() -> Self {
        Self {
            population: 100,
            generations: 100,
            f: 0.9,
            cr: 0.5,
            seed: 1,
            target_fitness: None,
            algorithm: crate::de::Algorithm::Paper,
            sweeps: 0,
            sweep_population: 16,
            sweep_generations: 20,
            threads: 1,
        }
    }
}

/// `[tolerance]`: when the formation counts as reached (all three, judged at the end of every
/// horizon; see [`crate::verdict`]). Defaults: 2 m, 0.5 m/s, 0.35 rad (20 degrees).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ToleranceSection {
    /// Largest distance from every UAV to its slot, m.
    pub tolerance_m: f64,
    /// Largest speed difference from the slot's, m/s.
    pub speed_tolerance_mps: f64,
    /// Largest heading difference from the slot's, rad.
    pub heading_tolerance_rad: f64,
    /// Give up after this many horizons.
    pub max_horizons: usize,
}

impl Default for ToleranceSection {
    fn default() -> Self {
        Self {
            tolerance_m: 2.0,
            speed_tolerance_mps: 0.5,
            heading_tolerance_rad: 0.35,
            max_horizons: 20,
        }
    }
}

impl ToleranceSection {
    pub fn tolerances(&self) -> Tolerances {
        Tolerances {
            position_m: self.tolerance_m,
            speed_mps: self.speed_tolerance_mps,
            heading_rad: self.heading_tolerance_rad,
        }
    }
}

/// The controller as a whole: aircraft, horizon, solver.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerConfig {
    pub aircraft: AircraftParams,
    pub controller: RhcSection,
    pub solver: SolverSection,
    pub tolerance: ToleranceSection,
    pub leader: LeaderSection,
}

/// `v` finite and in `[lo, hi]`.
pub(crate) fn within(key: &str, v: f64, lo: f64, hi: f64) -> Result<(), Invalid> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(())
    } else {
        Err(Invalid::new(key, v, &format!("must be in [{lo}, {hi}]")))
    }
}

/// `v` exactly 0 (off) or finite and in `[lo, hi]`.
pub(crate) fn off_or_within(key: &str, v: f64, lo: f64, hi: f64) -> Result<(), Invalid> {
    if v == 0.0 || (v.is_finite() && v >= lo && v <= hi) {
        Ok(())
    } else {
        Err(Invalid::new(
            key,
            v,
            &format!("must be 0 (off) or in [{lo}, {hi}]"),
        ))
    }
}

/// A count in `[lo, hi]`.
pub(crate) fn count_within(key: &str, v: usize, lo: usize, hi: usize) -> Result<(), Invalid> {
    if (lo..=hi).contains(&v) {
        Ok(())
    } else {
        Err(Invalid::new(key, v, &format!("must be in [{lo}, {hi}]")))
    }
}

fn positive(key: &str, v: f64) -> Result<(), Invalid> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(Invalid::new(key, v, "must be a finite number > 0"))
    }
}

impl ControllerConfig {
    /// Check every value; the first problem found is returned.
    pub fn validate(&self) -> Result<(), Invalid> {
        self.check_bounds()?;
        let a = &self.aircraft;
        positive("aircraft.g_mps2", a.g_mps2)?;
        positive("aircraft.weight_n", a.weight_n)?;
        if !a.drag_n.is_finite() || a.drag_n < 0.0 {
            return Err(Invalid::new(
                "aircraft.drag_n",
                a.drag_n,
                "must be finite and >= 0",
            ));
        }
        if !(a.thrust_min_n.is_finite() && a.thrust_max_n.is_finite())
            || a.thrust_min_n >= a.thrust_max_n
        {
            return Err(Invalid::new(
                "aircraft.thrust_max_n",
                (a.thrust_min_n, a.thrust_max_n),
                "thrust bounds [thrust_min_n, thrust_max_n] are empty or inverted",
            ));
        }
        if a.thrust_min_n < 0.0 {
            return Err(Invalid::new(
                "aircraft.thrust_min_n",
                a.thrust_min_n,
                "must be >= 0",
            ));
        }
        if !(a.roll_max_rad > 0.0 && a.roll_max_rad < std::f64::consts::FRAC_PI_2) {
            return Err(Invalid::new(
                "aircraft.roll_max_rad",
                a.roll_max_rad,
                "must be in (0, pi/2)",
            ));
        }
        positive("aircraft.speed_min_mps", a.speed_min_mps)?;
        positive("aircraft.drag_ref_speed_mps", a.drag_ref_speed_mps)?;
        positive("aircraft.turn_gain", a.turn_gain)?;
        for (key, v) in [
            ("aircraft.roll_tau_s", a.roll_tau_s),
            ("aircraft.roll_rate_max_rad_s", a.roll_rate_max_rad_s),
            ("aircraft.roll_delay_s", a.roll_delay_s),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Invalid::new(key, v, "must be finite and >= 0 (0 = off)"));
            }
        }
        let c = &self.controller;
        positive("controller.horizon_s", c.horizon_s)?;
        if c.prediction_steps == 0 {
            return Err(Invalid::new(
                "controller.prediction_steps",
                c.prediction_steps,
                "must be >= 1",
            ));
        }
        if c.apply_steps == 0 || c.apply_steps > c.prediction_steps {
            return Err(Invalid::new(
                "controller.apply_steps",
                c.apply_steps,
                "must satisfy 0 < apply_steps <= prediction_steps",
            ));
        }
        if let Some(p) = c.forming_prediction_steps.filter(|&p| p < c.apply_steps) {
            return Err(Invalid::new(
                "controller.forming_prediction_steps",
                p,
                "must be >= apply_steps",
            ));
        }
        if c.samples_per_horizon < 10 {
            return Err(Invalid::new(
                "controller.samples_per_horizon",
                c.samples_per_horizon,
                "must be >= 10",
            ));
        }
        if c.q_diag.iter().any(|q| !q.is_finite() || *q < 0.0) {
            return Err(Invalid::new(
                "controller.q_diag",
                c.q_diag,
                "weights must be finite and >= 0",
            ));
        }
        if !c.omega.is_finite() || c.omega < 0.0 {
            return Err(Invalid::new(
                "controller.omega",
                c.omega,
                "must be finite and >= 0",
            ));
        }
        positive("controller.d_safe_m", c.d_safe_m)?;
        positive("controller.d_com_m", c.d_com_m)?;
        if c.d_safe_m >= c.d_com_m {
            return Err(Invalid::new(
                "controller.d_safe_m",
                c.d_safe_m,
                &format!("must be below d_com_m = {}", c.d_com_m),
            ));
        }
        for (key, v) in [
            ("controller.speed_floor_mps", c.speed_floor_mps),
            ("controller.speed_ceiling_mps", c.speed_ceiling_mps),
        ] {
            if let Some(v) = v {
                positive(key, v)?;
            }
        }
        if !(c.d_safe_margin_m.is_finite() && c.d_safe_margin_m >= 0.0)
            || c.d_safe_m + c.d_safe_margin_m >= c.d_com_m
        {
            return Err(Invalid::new(
                "controller.d_safe_margin_m",
                c.d_safe_margin_m,
                "must be >= 0 and keep d_safe_m + d_safe_margin_m below d_com_m",
            ));
        }
        if let Some(m) = c.d_safe_forming_margin_m {
            if !(m.is_finite() && m >= 0.0) || c.d_safe_m + m >= c.d_com_m {
                return Err(Invalid::new(
                    "controller.d_safe_forming_margin_m",
                    m,
                    "must be >= 0 and keep d_safe_m + d_safe_forming_margin_m below d_com_m",
                ));
            }
        }
        if !(c.roll_change_weight.is_finite() && c.roll_change_weight >= 0.0) {
            return Err(Invalid::new(
                "controller.roll_change_weight",
                c.roll_change_weight,
                "must be finite and >= 0",
            ));
        }
        if let (Some(lo), Some(hi)) = (c.speed_floor_mps, c.speed_ceiling_mps) {
            if lo >= hi {
                return Err(Invalid::new(
                    "controller.speed_floor_mps",
                    lo,
                    &format!("must be below speed_ceiling_mps = {hi}"),
                ));
            }
        }
        if c.comm != CommMode::Graph && !c.comm_neighbours.is_empty() {
            return Err(Invalid::new(
                "controller.comm_neighbours",
                &c.comm_neighbours,
                "only apply with comm = \"graph\"",
            ));
        }
        for (i, pair) in c.comm_neighbours.iter().enumerate() {
            if pair[0] == 0 || pair[1] == 0 || pair[0] == pair[1] {
                return Err(Invalid::new(
                    &format!("controller.comm_neighbours[{i}]"),
                    pair,
                    "must name two different UAVs, numbered from 1",
                ));
            }
        }
        self.leader.validate()?;
        let s = &self.solver;
        if s.threads == 0 {
            return Err(Invalid::new("solver.threads", s.threads, "must be >= 1"));
        }
        DeParams::new(s.population, s.f, s.cr, s.generations).map_err(|e| {
            let (key, value) = match e {
                crate::de::DeError::PopulationTooSmall(v) => ("solver.population", v as f64),
                crate::de::DeError::BadF(v) => ("solver.f", v),
                _ => ("solver.cr", s.cr),
            };
            Invalid::new(key, value, &e.to_string())
        })?;
        if s.sweeps > 0 {
            DeParams::new(s.sweep_population, s.f, s.cr, s.sweep_generations).map_err(|e| {
                Invalid::new(
                    "solver.sweep_population",
                    s.sweep_population,
                    &e.to_string(),
                )
            })?;
        }
        let t = &self.tolerance;
        positive("tolerance.tolerance_m", t.tolerance_m)?;
        if t.speed_tolerance_mps.is_nan() || t.speed_tolerance_mps <= 0.0 {
            return Err(Invalid::new(
                "tolerance.speed_tolerance_mps",
                t.speed_tolerance_mps,
                "must be > 0",
            ));
        }
        if t.heading_tolerance_rad.is_nan() || t.heading_tolerance_rad <= 0.0 {
            return Err(Invalid::new(
                "tolerance.heading_tolerance_rad",
                t.heading_tolerance_rad,
                "must be > 0",
            ));
        }
        Ok(())
    }

    /// Every number finite, above a floor where it divides or sets a step, below a ceiling
    /// (no subnormal time step, no 1e20 horizon); the relations between them come after.
    fn check_bounds(&self) -> Result<(), Invalid> {
        let a = &self.aircraft;
        within("aircraft.g_mps2", a.g_mps2, 0.1, 100.0)?;
        within("aircraft.weight_n", a.weight_n, 1e-3, 1e9)?;
        within("aircraft.drag_n", a.drag_n, 0.0, 1e9)?;
        within("aircraft.thrust_min_n", a.thrust_min_n, 0.0, 1e9)?;
        within("aircraft.thrust_max_n", a.thrust_max_n, 1e-3, 1e9)?;
        within(
            "aircraft.roll_max_rad",
            a.roll_max_rad,
            1e-3,
            std::f64::consts::FRAC_PI_2,
        )?;
        within("aircraft.speed_min_mps", a.speed_min_mps, 0.01, 1e4)?;
        within(
            "aircraft.drag_ref_speed_mps",
            a.drag_ref_speed_mps,
            0.01,
            1e4,
        )?;
        within("aircraft.turn_gain", a.turn_gain, 0.01, 10.0)?;
        off_or_within("aircraft.roll_tau_s", a.roll_tau_s, 1e-3, 10.0)?;
        off_or_within(
            "aircraft.roll_rate_max_rad_s",
            a.roll_rate_max_rad_s,
            1e-3,
            100.0,
        )?;
        off_or_within("aircraft.roll_delay_s", a.roll_delay_s, 1e-4, 10.0)?;
        let c = &self.controller;
        within("controller.horizon_s", c.horizon_s, 0.01, 3600.0)?;
        count_within("controller.prediction_steps", c.prediction_steps, 1, 1000)?;
        if let Some(p) = c.forming_prediction_steps {
            count_within("controller.forming_prediction_steps", p, 1, 1000)?;
        }
        count_within(
            "controller.samples_per_horizon",
            c.samples_per_horizon,
            10,
            100_000,
        )?;
        for q in c.q_diag {
            within("controller.q_diag", q, 0.0, 1e12)?;
        }
        within("controller.omega", c.omega, 0.0, 1e15)?;
        within("controller.d_safe_m", c.d_safe_m, 1e-3, 1e6)?;
        within("controller.d_com_m", c.d_com_m, 1e-3, 1e7)?;
        within("controller.d_safe_margin_m", c.d_safe_margin_m, 0.0, 1e6)?;
        within(
            "controller.d_safe_forming_growth_mps",
            c.d_safe_forming_growth_mps,
            0.0,
            1e3,
        )?;
        within(
            "controller.closest_approach_weight_s",
            c.closest_approach_weight_s,
            0.0,
            1e6,
        )?;
        within(
            "controller.roll_change_weight",
            c.roll_change_weight,
            0.0,
            1e12,
        )?;
        within("controller.approach_weight", c.approach_weight, 0.0, 1e12)?;
        within(
            "controller.approach_radius_m",
            c.approach_radius_m,
            0.0,
            1e6,
        )?;
        count_within("controller.rollout_steps", c.rollout_steps, 0, 1000)?;
        within(
            "controller.rollout_lookahead_m",
            c.rollout_lookahead_m,
            1.0,
            1e6,
        )?;
        within("controller.rollout_radius_m", c.rollout_radius_m, 0.0, 1e6)?;
        if let Some(v) = c.speed_floor_mps {
            within("controller.speed_floor_mps", v, 0.01, 1e4)?;
        }
        if let Some(v) = c.speed_ceiling_mps {
            within("controller.speed_ceiling_mps", v, 0.01, 1e4)?;
        }
        let s = &self.solver;
        count_within("solver.population", s.population, 0, 100_000)?;
        count_within("solver.generations", s.generations, 0, 1_000_000)?;
        count_within("solver.sweeps", s.sweeps, 0, 100)?;
        count_within("solver.sweep_population", s.sweep_population, 0, 100_000)?;
        count_within(
            "solver.sweep_generations",
            s.sweep_generations,
            0,
            1_000_000,
        )?;
        count_within("solver.threads", s.threads, 1, 256)?;
        if let Some(t) = s.target_fitness {
            within("solver.target_fitness", t, 0.0, 1e300)?;
        }
        let t = &self.tolerance;
        // Tiny tolerances are allowed (a test runs an exact number of horizons with 1e-9);
        // subnormal ones are not.
        within("tolerance.tolerance_m", t.tolerance_m, 1e-12, 1e7)?;
        within(
            "tolerance.speed_tolerance_mps",
            t.speed_tolerance_mps,
            1e-12,
            1e4,
        )?;
        within(
            "tolerance.heading_tolerance_rad",
            t.heading_tolerance_rad,
            1e-12,
            std::f64::consts::PI,
        )?;
        count_within("tolerance.max_horizons", t.max_horizons, 1, 1_000_000)?;
        Ok(())
    }

    /// The planner's parameters (call after [`validate`](Self::validate)).
    pub fn planner_params(&self) -> Result<PlannerParams, Invalid> {
        self.validate()?;
        let c = &self.controller;
        let s = &self.solver;
        let de = DeParams::new(s.population, s.f, s.cr, s.generations)
            .map_err(|e| Invalid::new("solver", s.population, &e.to_string()))?
            .with_target(s.target_fitness)
            .with_algorithm(s.algorithm);
        let sweep = match s.sweeps {
            0 => None,
            sweeps => Some(crate::sweep::SweepParams {
                sweeps,
                de: DeParams::new(s.sweep_population, s.f, s.cr, s.sweep_generations)
                    .map_err(|e| {
                        Invalid::new(
                            "solver.sweep_population",
                            s.sweep_population,
                            &e.to_string(),
                        )
                    })?
                    .with_algorithm(s.algorithm),
            }),
        };
        Ok(PlannerParams {
            aircraft: self.aircraft,
            cost: CostParams {
                slot_frame: c.slot_frame,
                leader_reference: None,
                leader_fixed: None,
                roll_change_weight: c.roll_change_weight,
                closest_weight_s: c.closest_approach_weight_s,
                // Forming ends with every plane within twice the tolerance of its slot.
                d_safe_growth_slack_m: 2.0 * self.tolerance.tolerance_m,
                approach: (c.approach_weight > 0.0).then_some(Approach {
                    weight_per_m: c.approach_weight,
                    radius_m: c.approach_radius_m,
                }),
                rollout: (c.rollout_steps > 0).then_some(Rollout {
                    steps: c.rollout_steps,
                    lookahead_m: c.rollout_lookahead_m,
                    radius_m: c.rollout_radius_m,
                }),
                speed_bounds: c.speed_bounds(),
                comm: c.comm,
                threads: s.threads,
                ..CostParams::paper(
                    c.horizon_s,
                    c.prediction_steps,
                    c.samples_per_horizon,
                    c.q_diag,
                    c.omega,
                    c.d_safe_m + c.d_safe_margin_m,
                    c.d_com_m,
                )
            },
            apply_steps: c.apply_steps,
            de,
            sweep,
            seed: s.seed,
            comm_neighbours: c
                .comm_neighbours
                .iter()
                .map(|&[a, b]| (a - 1, b - 1))
                .collect(),
            forming_keep_apart_m: c.forming_keep_apart_m(),
            forming_growth_mps: c.d_safe_forming_growth_mps,
            forming_prediction_steps: c.forming_prediction_steps,
        })
    }
}

/// `[fleet]` of an offline plan: initial states, slots and the leader.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FleetSection {
    /// The leader, numbered from 1 in the order of `initial_states` (the paper's "UAV 3").
    pub leader: usize,
    /// `[v, psi, x, y]` of each UAV at the start (m/s, rad, m North, m East).
    pub initial_states: Vec<[f64; 4]>,
    /// Target slot `[v, psi, x, y]` of each UAV relative to the leader, in the earth frame.
    pub slots: Vec<[f64; 4]>,
    /// End the plan at the first horizon that ends in formation (default true); false flies
    /// all `tolerance.max_horizons`, to see the formation held.
    #[serde(default = "yes")]
    pub stop_when_reached: bool,
    /// `"fixed"` (default: slot i for UAV i) or `"optimal"`: the wingmen take the slots nearest
    /// to them all together at the start.
    #[serde(default)]
    pub assignment: crate::formation::Assignment,
}

fn yes() -> bool {
    true
}

impl FleetSection {
    pub fn validate(&self) -> Result<(), Invalid> {
        let n = self.initial_states.len();
        if n == 0 {
            return Err(Invalid::new(
                "fleet.initial_states",
                n,
                "the fleet is empty",
            ));
        }
        if self.slots.len() != n {
            return Err(Invalid::new(
                "fleet.slots",
                self.slots.len(),
                &format!("has {} slots for a fleet of {n}", self.slots.len()),
            ));
        }
        if self.leader == 0 || self.leader > n {
            return Err(Invalid::new(
                "fleet.leader",
                self.leader,
                &format!("must be between 1 and {n} (UAVs are numbered from 1)"),
            ));
        }
        for (i, s) in self.initial_states.iter().enumerate() {
            if s.iter().any(|v| !(v.is_finite() && v.abs() <= 1e7)) {
                return Err(Invalid::new(
                    &format!("fleet.initial_states[{i}]"),
                    s,
                    "must be finite, each |value| <= 1e7",
                ));
            }
        }
        for (i, s) in self.slots.iter().enumerate() {
            if s.iter().any(|v| !(v.is_finite() && v.abs() <= 1e7)) {
                return Err(Invalid::new(
                    &format!("fleet.slots[{i}]"),
                    s,
                    "must be finite, each |value| <= 1e7",
                ));
            }
        }
        Ok(())
    }
}

/// The whole `wingman plan` config.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlanConfig {
    #[serde(default)]
    pub aircraft: AircraftParams,
    #[serde(default)]
    pub controller: RhcSection,
    #[serde(default)]
    pub solver: SolverSection,
    #[serde(default)]
    pub tolerance: ToleranceSection,
    #[serde(default)]
    pub leader: LeaderSection,
    pub fleet: FleetSection,
}

impl PlanConfig {
    pub fn controller_config(&self) -> ControllerConfig {
        ControllerConfig {
            aircraft: self.aircraft,
            controller: self.controller.clone(),
            solver: self.solver.clone(),
            tolerance: self.tolerance.clone(),
            leader: self.leader.clone(),
        }
    }

    pub fn from_toml(text: &str, path: &str) -> Result<Self, ConfigError> {
        parse_toml(text, path, |c: &Self| {
            c.controller_config().validate()?;
            c.fleet.validate()?;
            c.controller
                .validate_neighbours(c.fleet.initial_states.len())
        })
    }

    pub fn load(path: &std::path::Path) -> Result<Self, ConfigError> {
        let (text, p) = read_config(path)?;
        Self::from_toml(&text, &p)
    }
}

/// Parse a TOML config and validate it; errors name the file, the key and the value.
pub fn parse_toml<T: serde::de::DeserializeOwned>(
    text: &str,
    path: &str,
    validate: impl Fn(&T) -> Result<(), Invalid>,
) -> Result<T, ConfigError> {
    let cfg: T = toml::from_str(text).map_err(|e| ConfigError::Parse {
        path: path.to_string(),
        message: e.to_string(),
    })?;
    validate(&cfg).map_err(|e| e.at(path))?;
    Ok(cfg)
}

/// A config file's text and its path as shown in errors.
pub fn read_config(path: &std::path::Path) -> Result<(String, String), ConfigError> {
    let p = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
        path: p.clone(),
        source,
    })?;
    Ok((text, p))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_leader_reference_sees_the_next_legs_turn_coming() {
        let leader = LeaderSection {
            mode: LeaderMode::Commanded,
            airspeed_mps: 25.0,
            legs: vec![
                Leg {
                    course_deg: 350.0,
                    duration_s: 100.0,
                },
                Leg {
                    course_deg: 80.0,
                    duration_s: 200.0,
                },
            ],
            ..LeaderSection::default()
        };
        let deg = |r: &LeaderReference, t: f64| r.course_at(t).to_degrees();
        // 1 s before the leg ends: straight for 1 s, then 3 deg/s to the right (across North).
        let r = leader.reference_at(99.0).expect("commanded");
        assert!((deg(&r, 0.0) - 350.0).abs() < 1e-9);
        assert!((deg(&r, 1.0) - 350.0).abs() < 1e-9);
        assert!((deg(&r, 3.0) - 356.0).abs() < 1e-9);
        // Halfway through the turn, and past its end (90 deg at 3 deg/s is 30 s).
        let r = leader.reference_at(110.0).expect("commanded");
        assert!((deg(&r, 0.0) - 380.0).abs() < 1e-9, "{r:?}");
        assert!((deg(&r, 100.0) - 440.0).abs() < 1e-9, "{r:?}");
        // On the last leg, turned: nothing comes.
        let r = leader.reference_at(150.0).expect("commanded");
        assert!((deg(&r, 0.0) - deg(&r, 50.0)).abs() < 1e-9);
        assert!((deg(&r, 0.0).rem_euclid(360.0) - 80.0).abs() < 1e-9);
    }

    const BASE: &str = r#"
[fleet]
leader = 2
initial_states = [[2.0, 0.0, 0.0, 10.0], [2.0, 0.0, 0.0, 0.0]]
slots = [[0.0, 0.0, -10.0, 10.0], [0.0, 0.0, 0.0, 0.0]]
"#;

    fn load(extra: &str) -> Result<PlanConfig, ConfigError> {
        PlanConfig::from_toml(&format!("{extra}\n{BASE}"), "test.toml")
    }

    fn err(extra: &str) -> String {
        match load(extra) {
            Ok(_) => panic!("accepted: {extra}"),
            Err(e) => e.to_string(),
        }
    }

    #[test]
    fn defaults_are_the_papers() {
        let c = load("").expect("loads");
        assert_eq!(c.solver.population, 100);
        assert_eq!(c.solver.generations, 100);
        assert_eq!(c.solver.f, 0.9);
        assert_eq!(c.solver.cr, 0.5);
        assert_eq!(c.controller.omega, 1e10);
        assert_eq!(c.controller.d_safe_m, 5.0);
        assert_eq!(c.controller.d_com_m, 50.0);
        assert_eq!(c.aircraft.thrust_max_n, 6000.0);
        assert_eq!(c.solver.algorithm, crate::de::Algorithm::Paper);
        assert_eq!(c.solver.sweeps, 0);
        let p = c.controller_config().planner_params().expect("valid");
        assert_eq!(p.de.algorithm(), crate::de::Algorithm::Paper);
        assert!(p.sweep.is_none());
        let c = load("[solver]\nalgorithm = \"shade\"\nsweeps = 2").expect("loads");
        let p = c.controller_config().planner_params().expect("valid");
        assert_eq!(p.de.algorithm(), crate::de::Algorithm::Shade);
        assert_eq!(p.sweep.map(|s| (s.sweeps, s.de.np())), Some((2, 16)));
    }

    #[test]
    fn errors_name_the_key_and_value() {
        let cases: &[(&str, &[&str])] = &[
            ("[solver]\npopulaton = 50", &["unknown field", "populaton"]),
            (
                "[solver]\npopulation = \"many\"",
                &["population", "invalid type"],
            ),
            (
                "[controller]\nd_safe_m = 60.0",
                &["controller.d_safe_m", "60.0", "d_com_m"],
            ),
            (
                "[aircraft]\nthrust_min_n = 7000.0",
                &["thrust_max_n", "7000.0"],
            ),
            ("[solver]\npopulation = 3", &["solver.population", "3"]),
            ("[solver]\ncr = 1.5", &["solver.cr", "1.5"]),
            (
                "[controller]\nsamples_per_horizon = 4",
                &["samples_per_horizon", "4"],
            ),
            ("[controller]\napply_steps = 2", &["apply_steps", "2"]),
            (
                "[controller]\nd_safe_forming_margin_m = -1.0",
                &["controller.d_safe_forming_margin_m", "-1"],
            ),
            ("[aircraft]\nturn_law = \"cos\"", &["turn_law", "cos"]),
            ("[solver]\nalgorithm = \"pso\"", &["algorithm", "pso"]),
            (
                "[solver]\nsweeps = 1\nsweep_population = 2",
                &["solver.sweep_population", "2"],
            ),
        ];
        for (extra, needles) in cases {
            let e = err(extra);
            for n in *needles {
                assert!(
                    e.contains(n),
                    "error for {extra:?} should mention {n:?}: {e}"
                );
            }
            assert!(e.contains("test.toml"), "{e}");
        }
    }

    #[test]
    fn fleet_errors() {
        let bad_leader = BASE.replace("leader = 2", "leader = 3");
        let e = PlanConfig::from_toml(&bad_leader, "f.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("fleet.leader") && e.contains('3'), "{e}");
        let short = BASE.replace("slots = [[0.0, 0.0, -10.0, 10.0], ", "slots = [");
        let e = PlanConfig::from_toml(&short, "f.toml")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("fleet.slots") && e.contains("1 slots for a fleet of 2"),
            "{e}"
        );
        let e = PlanConfig::from_toml("[fleet]\nleader = 1\nslots = []", "f.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("initial_states"), "{e}");
    }

    #[test]
    fn comm_constraint_and_threads() {
        let c = load("").expect("loads");
        assert_eq!(c.controller.comm, CommMode::AllPairs, "the paper's default");
        assert_eq!(c.solver.threads, 1);
        let p = c.controller_config().planner_params().expect("params");
        assert_eq!((p.cost.comm, p.cost.threads), (CommMode::AllPairs, 1));

        for (text, mode) in [
            ("all-pairs", CommMode::AllPairs),
            ("leader", CommMode::Leader),
            ("graph", CommMode::Graph),
        ] {
            let c = load(&format!("[controller]\ncomm = \"{text}\"")).expect(text);
            assert_eq!(c.controller.comm, mode);
        }
        let c = load(
            "[controller]\ncomm = \"graph\"\ncomm_neighbours = [[1, 2]]\n[solver]\nthreads = 2",
        )
        .expect("graph with neighbours");
        let p = c.controller_config().planner_params().expect("params");
        assert_eq!(
            p.comm_neighbours,
            vec![(0, 1)],
            "numbered from 1 in the file"
        );
        assert_eq!((p.cost.comm, p.cost.threads), (CommMode::Graph, 2));

        let cases: &[(&str, &[&str])] = &[
            ("[controller]\ncomm = \"mesh\"", &["comm", "mesh"]),
            (
                "[controller]\ncomm_neighbours = [[1, 2]]",
                &["controller.comm_neighbours", "graph"],
            ),
            (
                "[controller]\ncomm = \"graph\"\ncomm_neighbours = [[2, 2]]",
                &["controller.comm_neighbours[0]", "[2, 2]"],
            ),
            (
                "[controller]\ncomm = \"graph\"\ncomm_neighbours = [[1, 3]]",
                &["controller.comm_neighbours[0]", "fleet of 2"],
            ),
            ("[solver]\nthreads = 0", &["solver.threads", "0"]),
        ];
        for (extra, needles) in cases {
            let e = err(extra);
            for n in *needles {
                assert!(
                    e.contains(n),
                    "error for {extra:?} should mention {n:?}: {e}"
                );
            }
        }
    }
}
