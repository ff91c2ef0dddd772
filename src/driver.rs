//! The horizon driver: the one receding-horizon loop of `plan`, `run` and `demo`, without I/O.
//! Fed the time and what is known of every vehicle at each horizon boundary, it closes the
//! horizon just flown (its record and the verdict, judged from the states it ended in), then
//! builds and solves the next one and says what each vehicle should fly. It owns the planner, the
//! leader order, the verdict and the horizon records; it never sleeps, reads a clock or touches a
//! socket (it only times the solve for the record).
//!
//! It is not the plant: `plan` applies its commands to the model, `run` sends them over the links
//! and reads telemetry back. Both call [`Driver::step`] until it returns [`Step::Done`].

use std::time::Instant;

use crate::closest::{pair_range, PairRange};
use crate::config::{LeaderMode, LeaderSection};
use crate::cost::SlotFrame;
use crate::de::{DeError, StopReason};
use crate::formation::Assignment;
use crate::horizon::{prepare, Snapshot, VehicleView};
use crate::model::{AircraftParams, Arc, Control, State};
use crate::record::HorizonRecord;
use crate::rhc::{rebase_slots, slot_errors_in, Planner, PlannerParams, SlotError, Tolerances};
use crate::transition::SlotChange;
use crate::verdict::{Judge, Verdict};

/// What the driver is given once.
#[derive(Debug, Clone)]
pub struct DriverSetup {
    pub params: PlannerParams,
    /// Every vehicle's slot (fleet order) relative to the configured leader.
    pub slots: Vec<[f64; 4]>,
    /// The configured leader followed by its successors (fleet indices).
    pub leader_order: Vec<usize>,
    pub tolerances: Tolerances,
    /// Horizons to fly at most.
    pub max_horizons: usize,
    /// End the run at the first horizon that ends within tolerance.
    pub stop_when_reached: bool,
    /// The frame the slots are in (the paper: earth).
    pub frame: SlotFrame,
    /// What the leader flies (the paper: free).
    pub leader: LeaderSection,
    /// Who takes which slot (the paper: fixed).
    pub assignment: Assignment,
}

impl DriverSetup {
    /// The paper's setup: earth-frame slots, a free leader, fixed slots.
    pub fn paper(
        params: PlannerParams,
        slots: Vec<[f64; 4]>,
        leader_order: Vec<usize>,
        tolerances: Tolerances,
        max_horizons: usize,
        stop_when_reached: bool,
    ) -> Self {
        Self {
            params,
            slots,
            leader_order,
            tolerances,
            max_horizons,
            stop_when_reached,
            frame: SlotFrame::Earth,
            leader: LeaderSection::default(),
            assignment: Assignment::Fixed,
        }
    }
}

/// What to fly during one horizon.
#[derive(Debug, Clone, PartialEq)]
pub struct Commands {
    /// Horizon index.
    pub k: usize,
    /// When the first step is sent (the time given to [`Driver::step`]), s.
    pub apply_at_s: f64,
    /// When it takes effect: one link delay later (the largest of the live vehicles'), s. The
    /// horizon is planned and judged from then.
    pub effect_at_s: f64,
    /// Length of one step, s: step `j` is flown from `apply_at_s + j * step_s`.
    pub step_s: f64,
    /// `controls[j][i]`: what fleet index `i` flies during step `j`; `None` for vehicles left out.
    pub controls: Vec<Vec<Option<Control>>>,
    /// Fleet indices left out of this horizon (stale or never heard); not to be commanded.
    pub excluded: Vec<usize>,
    /// Fleet index of the acting leader.
    pub leader: usize,
    /// Why the solver stopped, and after how many generations.
    pub stop: StopReason,
    pub generations: usize,
}

/// What the caller should do next.
#[derive(Debug, Clone, PartialEq)]
pub enum Step {
    /// Fly these commands.
    Fly(Commands),
    /// No vehicle is live: nothing to fly this horizon.
    Idle { k: usize },
    /// The run is over: the horizons ran out, or the formation was reached and the run stops
    /// there.
    Done,
}

/// One call's result: what to do, and the record of the horizon that just ended (if any).
#[derive(Debug, Clone)]
pub struct StepOut {
    pub step: Step,
    pub closed: Option<HorizonRecord>,
}

/// The horizon being flown: its record so far and the pair range its prediction implies.
struct Open {
    record: HorizonRecord,
    predicted: PairRange,
}

/// The receding-horizon loop's state.
pub struct Driver {
    setup: DriverSetup,
    planner: Planner,
    judge: Judge,
    open: Option<Open>,
    /// Next horizon index.
    k: usize,
    /// Over every closed horizon.
    pairs: PairRange,
    last_errors: Option<[f64; 3]>,
    /// Time of the first step: the leader's legs are timed from it.
    t0_s: Option<f64>,
    /// The slots have been dealt (always, with a fixed assignment).
    assigned: bool,
    /// Keep a stale vehicle as an obstacle this long after its last report, s.
    obstacle_prediction_s: f64,
    /// The bank of an autopilot's fallback turn, rad (default: the aircraft's roll limit).
    fallback_roll_rad: Option<f64>,
    /// Vehicle names for the verdict line (fleet order).
    names: Vec<String>,
    /// Fleet indices left out at the last closed horizon.
    missing: Vec<usize>,
    /// Fleet indices of the obstacles of the horizon being flown.
    obstacles: Vec<usize>,
    /// The controls sent to each vehicle (fleet order) with when each took effect, s: for
    /// predicting one that stops hearing us ([`crate::obstacle`]).
    commanded: Vec<Vec<(f64, Control)>>,
    /// The formation change under way.
    change: Option<SlotChange>,
    /// The slots the last solve planned for (fleet order, relative to the configured leader;
    /// empty before the first).
    planned: Vec<[f64; 4]>,
}

/// Default of [`Driver::set_obstacle_prediction_s`], s.
pub const OBSTACLE_PREDICTION_S: f64 = 10.0;

impl Driver {
    pub fn new(setup: DriverSetup, fleet_size: usize) -> Self {
        let assigned = setup.assignment == Assignment::Fixed;
        Self {
            planner: Planner::new(setup.params.clone(), fleet_size),
            setup,
            judge: Judge::default(),
            open: None,
            k: 0,
            pairs: PairRange::EMPTY,
            last_errors: None,
            t0_s: None,
            assigned,
            obstacle_prediction_s: OBSTACLE_PREDICTION_S,
            fallback_roll_rad: None,
            names: (0..fleet_size).map(|i| format!("#{i}")).collect(),
            missing: Vec::new(),
            obstacles: Vec::new(),
            commanded: vec![Vec::new(); fleet_size],
            change: None,
            planned: Vec::new(),
        }
    }

    /// Keep a stale vehicle in the plan as an obstacle for this long after its last report, s
    /// (an uncontrolled one with fresh telemetry always is).
    pub fn set_obstacle_prediction_s(&mut self, s: f64) {
        self.obstacle_prediction_s = s;
    }

    /// The bank a lost vehicle's autopilot turns at in its fallback, rad
    /// ([`crate::obstacle::Prediction::fallback_roll_rad`]); `None`: the aircraft's roll limit.
    pub fn set_fallback_roll_rad(&mut self, roll: Option<f64>) {
        self.fallback_roll_rad = roll;
    }

    /// Name the vehicles (fleet order) in the verdict line.
    pub fn set_names(&mut self, names: Vec<String>) {
        self.names = names;
    }

    /// Fleet indices kept as obstacles in the horizon being flown.
    pub fn obstacles(&self) -> &[usize] {
        &self.obstacles
    }

    /// The aircraft the driver plans for.
    pub fn aircraft(&self) -> &AircraftParams {
        &self.setup.params.aircraft
    }

    /// Length of one horizon as flown (m steps), s.
    pub fn horizon_s(&self) -> f64 {
        self.setup.params.cost.horizon_s * self.setup.params.apply_steps as f64
    }

    /// At horizon boundary `now_s`: close the horizon just flown with what `views` say (the
    /// states are predicted to when the new controls take effect, `now_s` plus the largest link
    /// delay of the live vehicles), then unless the run is over, solve the next horizon, whose
    /// first step is sent at `now_s`. `should_stop` is asked once per generation.
    pub fn step(
        &mut self,
        now_s: f64,
        views: &[VehicleView],
        should_stop: &mut dyn FnMut() -> bool,
    ) -> Result<StepOut, DeError> {
        let sent_s = now_s;
        let now_s = now_s + effect_delay_s(views);
        let t0 = *self.t0_s.get_or_insert(now_s);
        let reference = self.setup.leader.reference_at(now_s - t0);
        self.planner.set_leader_reference(reference);
        let views = self.with_autonomous_leader(views);
        let mut snap = self.prepare(&views, now_s);
        if !self.assigned && snap.as_ref().is_some_and(|s| s.excluded.is_empty()) {
            if let Some(sn) = &snap {
                let leader = sn.leader_id();
                self.setup.slots = crate::formation::assign_states(
                    self.setup.frame,
                    &sn.states,
                    &rebase_slots(&self.setup.slots, leader),
                    leader,
                    reference.map(|r| r.course_rad),
                );
                self.assigned = true;
                snap = self.prepare(&views, now_s);
            }
        }
        let closed = self.close(snap.as_ref());
        let reached_stop =
            self.setup.stop_when_reached && closed.as_ref().is_some_and(|r| r.within_tolerance);
        if reached_stop || self.k >= self.setup.max_horizons {
            return Ok(StepOut {
                step: Step::Done,
                closed,
            });
        }
        let near = 2.0 * self.setup.tolerances.position_m;
        let forming = !closed.as_ref().is_some_and(|r| r.max_slot_error_m <= near);
        self.planner.set_forming(forming);
        // After `set_forming`: the prediction's length may follow it.
        let planned = self.planning_slots(now_s);
        let k = self.k;
        self.k += 1;
        let step = match snap {
            None => Step::Idle { k },
            Some(mut snap) => {
                let own: Vec<[f64; 4]> = snap.ids.iter().map(|&i| planned[i]).collect();
                snap.slots = rebase_slots(&own, snap.leader_pos);
                self.planned = planned;
                let c = self.solve(k, now_s, &views, &snap, should_stop)?;
                Step::Fly(Commands {
                    apply_at_s: sent_s,
                    ..c
                })
            }
        };
        Ok(StepOut { step, closed })
    }

    /// The verdict so far.
    pub fn verdict(&self) -> Verdict {
        self.judge.verdict()
    }

    /// Horizons flown until the formation was first reached.
    pub fn horizons_to_reach(&self) -> Option<usize> {
        self.judge.first_reached().map(|k| k + 1)
    }

    /// The final line: the verdict, the last horizon's errors against the tolerances, and the
    /// pair distances over the whole run.
    pub fn verdict_line(&self) -> String {
        let t = &self.setup.tolerances;
        let errors = match self.last_errors {
            Some([p, s, h]) => format!(
                "; at the last horizon largest slot error {p:.2} m (tolerance {} m), speed {s:.2} m/s ({} m/s), heading {h:.3} rad ({} rad)",
                t.position_m, t.speed_mps, t.heading_rad
            ),
            None => String::new(),
        };
        let pairs = if self.pairs.min_m.is_finite() {
            format!(
                "; pair distances {:.2}..{:.2} m",
                self.pairs.min_m, self.pairs.max_m
            )
        } else {
            String::new()
        };
        let missing = if self.missing.is_empty() {
            String::new()
        } else {
            let names: Vec<&str> = self
                .missing
                .iter()
                .map(|&i| self.names.get(i).map_or("?", String::as_str))
                .collect();
            format!("; left out at the end: {}", names.join(", "))
        };
        format!("{}{errors}{pairs}{missing}", self.verdict())
    }

    /// Solve horizon `k` for `snap`'s vehicles.
    fn solve(
        &mut self,
        k: usize,
        now_s: f64,
        views: &[VehicleView],
        snap: &Snapshot,
        should_stop: &mut dyn FnMut() -> bool,
    ) -> Result<Commands, DeError> {
        for &i in &snap.excluded {
            self.planner.forget(i);
        }
        let commanded = &self.commanded;
        let at = crate::obstacle::Prediction {
            apply_at_s: now_s,
            step_s: self.setup.params.cost.horizon_s,
            steps: self.planner.prediction_steps(),
            keep_s: self.obstacle_prediction_s,
            fallback_roll_rad: self
                .fallback_roll_rad
                .unwrap_or(self.aircraft().roll_max_rad),
        };
        let obstacles =
            crate::obstacle::obstacles(self.aircraft(), views, &snap.ids, &at, &|i, t| {
                let sent = commanded.get(i)?;
                sent.iter().rev().find(|(at, _)| *at <= t).map(|(_, u)| *u)
            });
        self.obstacles = obstacles
            .iter()
            .filter(|o| !o.shadow)
            .map(|o| o.id)
            .collect();
        self.obstacles.dedup();
        self.planner.set_obstacles(obstacles);
        let started = Instant::now();
        let plan = self.planner.solve(
            &snap.ids,
            &snap.states,
            &snap.slots,
            snap.leader_pos,
            should_stop,
        )?;
        let solve_ms = started.elapsed().as_secs_f64() * 1e3;
        let m = self.setup.params.apply_steps;
        let n = views.len();
        let applied: Vec<Vec<Control>> = plan.controls.iter().take(m).cloned().collect();
        let trim = Control::new(self.aircraft().trim_thrust_n(), 0.0);
        let mut controls = vec![vec![None; n]; applied.len()];
        let mut rows = vec![vec![trim; n]; applied.len()];
        for (j, step) in applied.iter().enumerate() {
            for (pos, &i) in snap.ids.iter().enumerate() {
                if Some(i) == self.autonomous_leader() {
                    rows[j][i] = step[pos];
                    continue;
                }
                controls[j][i] = Some(step[pos]);
                rows[j][i] = step[pos];
            }
        }
        self.remember_commands(now_s, &controls);
        let mut states = vec![State::default(); n];
        for (pos, &i) in snap.ids.iter().enumerate() {
            states[i] = snap.states[pos];
        }
        let generations = plan.history.len().saturating_sub(1);
        let record = HorizonRecord {
            k,
            t_start_s: now_s,
            states,
            controls: rows,
            best_fitness: plan.best_fitness,
            fitness_history: plan.history,
            max_slot_error_m: f64::NAN,
            max_speed_error_mps: f64::NAN,
            max_heading_error_rad: f64::NAN,
            within_tolerance: false,
            verdict: Verdict::default(),
            min_pair_m: f64::NAN,
            max_pair_m: f64::NAN,
            solve_ms,
            stop_reason: plan.stop.to_string(),
            excluded: snap.excluded.clone(),
            leader: snap.leader_id(),
            keep_apart_m: self.planner.keep_apart_m(),
        };
        self.open = Some(Open {
            record,
            predicted: self.predicted_pairs(&snap.states, &applied),
        });
        Ok(Commands {
            k,
            apply_at_s: now_s,
            effect_at_s: now_s,
            step_s: self.setup.params.cost.horizon_s,
            controls,
            excluded: snap.excluded.clone(),
            leader: snap.leader_id(),
            stop: plan.stop,
            generations,
        })
    }

    /// Keep `controls` (taking effect at `now_s`, a step each) with the ones sent before, as
    /// far back as an obstacle's prediction reaches.
    fn remember_commands(&mut self, now_s: f64, controls: &[Vec<Option<Control>>]) {
        let h = self.setup.params.cost.horizon_s;
        let keep_from = now_s - self.obstacle_prediction_s - h;
        for (i, sent) in self.commanded.iter_mut().enumerate() {
            // The newest one older than the cut is still in effect then: keep it too.
            let old = sent.iter().take_while(|(at, _)| *at < keep_from).count();
            sent.drain(..old.saturating_sub(1));
            for (j, step) in controls.iter().enumerate() {
                if let Some(u) = step.get(i).copied().flatten() {
                    sent.push((now_s + j as f64 * h, u));
                }
            }
        }
    }

    /// The pair range along the model's trajectories from `states` under `applied`.
    fn predicted_pairs(&self, states: &[State], applied: &[Vec<Control>]) -> PairRange {
        let h = self.setup.params.cost.horizon_s;
        let mut now = states.to_vec();
        let mut r = PairRange::EMPTY;
        for step in applied {
            let arcs: Vec<Arc> = now
                .iter()
                .zip(step)
                .map(|(s, u)| Arc::new(self.aircraft(), s, u))
                .collect();
            r.merge(PairRange::over_arcs(&arcs, h));
            now = arcs.iter().map(|a| a.at(h)).collect();
        }
        r
    }

    /// Close the open horizon with the states it ended in (`None`: nobody live).
    fn close(&mut self, end: Option<&Snapshot>) -> Option<HorizonRecord> {
        let Open {
            mut record,
            predicted,
        } = self.open.take()?;
        let mut pairs = predicted;
        let mut within = false;
        if let Some(snap) = end {
            let errors = self.slot_errors(&record, &snap.states, &snap.slots, snap.leader_pos);
            // The record's errors are those of the vehicles this horizon flew, around the
            // leader it flew with (one that rejoins at its end did not fly it); the verdict asks
            // for every vehicle around the leader of the next horizon.
            let flown = self.flown_errors(snap, &record);
            let worst = worst(flown.as_deref().unwrap_or(&errors));
            [
                record.max_slot_error_m,
                record.max_speed_error_mps,
                record.max_heading_error_rad,
            ] = worst;
            self.last_errors = Some(worst);
            within = self.setup.tolerances.reached(&errors);
            self.missing = snap.excluded.clone();
            let (lo, hi) = pair_range(&snap.states);
            if snap.states.len() > 1 {
                pairs.include(lo);
                pairs.include(hi);
            }
        }
        record.min_pair_m = pairs.min_m;
        record.max_pair_m = pairs.max_m;
        self.pairs.merge(pairs);
        let missing = match end {
            Some(_) => self.missing.len(),
            None => {
                within = false;
                0
            }
        };
        record.within_tolerance = within && missing == 0;
        record.verdict = self.judge.judge_with_missing(record.k, within, missing);
        Some(record)
    }
}

impl Driver {
    /// Slot errors at the end snapshot of the vehicles `record` flew, relative to its leader;
    /// `None` when its leader is not in the snapshot.
    fn flown_errors(&self, snap: &Snapshot, record: &HorizonRecord) -> Option<Vec<SlotError>> {
        let flown: Vec<usize> = (0..snap.ids.len())
            .filter(|&p| !record.excluded.contains(&snap.ids[p]))
            .collect();
        let leader = flown.iter().position(|&p| snap.ids[p] == record.leader)?;
        let states: Vec<State> = flown.iter().map(|&p| snap.states[p]).collect();
        let slots: Vec<[f64; 4]> = flown
            .iter()
            .map(|&p| self.setup.slots[snap.ids[p]])
            .collect();
        Some(self.slot_errors(record, &states, &rebase_slots(&slots, leader), leader))
    }

    /// Slot errors at the end of the horizon `record` flew, in the setup's frame, turning with
    /// the leader's commanded course if it has one.
    fn slot_errors(
        &self,
        record: &HorizonRecord,
        states: &[State],
        slots: &[[f64; 4]],
        leader: usize,
    ) -> Vec<SlotError> {
        let end = record.t_start_s + self.horizon_s();
        let course = self
            .t0_s
            .and_then(|t0| self.setup.leader.reference_at(end - t0))
            .map(|r| r.course_rad);
        slot_errors_in(self.setup.frame, course, states, slots, leader)
    }

    fn prepare(&self, views: &[VehicleView], now_s: f64) -> Option<Snapshot> {
        prepare(
            &self.setup.params.aircraft,
            views,
            &self.setup.slots,
            &self.setup.leader_order,
            now_s,
        )
    }

    /// Fleet index of a leader that flies on its own (`[leader] mode = "autonomous"`).
    pub fn autonomous_leader(&self) -> Option<usize> {
        (self.setup.leader.mode == LeaderMode::Autonomous)
            .then(|| self.setup.leader_order.first().copied())
            .flatten()
    }

    /// An autonomous leader is predicted holding its speed at its reported roll (its autopilot
    /// flies it; nothing is sent to it), and the planner holds it to that.
    fn with_autonomous_leader(&mut self, views: &[VehicleView]) -> Vec<VehicleView> {
        let mut views = views.to_vec();
        let mut fixed = None;
        if let Some(i) = self.autonomous_leader() {
            if let Some(v) = views.get_mut(i) {
                if let Some(t) = v.telemetry.filter(|_| !v.stale) {
                    let roll = t.roll_rad.unwrap_or(0.0);
                    let thrust = self.aircraft().drag_at(t.state.v_mps);
                    v.flying = Control::new(thrust, roll);
                    fixed = Some(v.flying);
                }
            }
        }
        self.planner.set_leader_fixed(fixed);
        views
    }

    /// Fly to new slots (relative to the configured leader) from the next horizon on; with an
    /// optimal assignment they are dealt again. Over `over_s` seconds (0: at once) the slots
    /// planned for move there in a straight line from the ones last planned for
    /// ([`crate::transition`]).
    pub fn set_slots(&mut self, slots: Vec<[f64; 4]>, over_s: f64) {
        self.setup.slots = slots;
        self.assigned = self.setup.assignment == Assignment::Fixed;
        self.change = (over_s > 0.0 && !self.planned.is_empty())
            .then(|| SlotChange::new(self.planned.clone(), over_s));
    }

    /// The slots to plan the horizon that starts at `now_s` for (fleet order, relative to the
    /// configured leader): the setup's, or on the way to them while a change is under way,
    /// taken at the end of the prediction's middle step (where the plan is centred).
    fn planning_slots(&mut self, now_s: f64) -> Vec<[f64; 4]> {
        let (h, p) = (
            self.setup.params.cost.horizon_s,
            self.planner.prediction_steps(),
        );
        let at_s = now_s + h * (p + 1) as f64 / 2.0;
        let moving = self
            .change
            .as_mut()
            .and_then(|ch| ch.slots_at(&self.setup.slots, now_s, at_s));
        if moving.is_none() {
            self.change = None;
        }
        moving.unwrap_or_else(|| self.setup.slots.clone())
    }

    /// The slots the last horizon was planned for (fleet order, relative to the configured
    /// leader): the setup's, or on the way to them during a formation change.
    pub fn planned_slots(&self) -> &[[f64; 4]] {
        &self.planned
    }

    /// The slots in force, per vehicle in the setup's order: with an optimal assignment, those
    /// it dealt (relative to the leader it dealt them for) once every vehicle was live, and
    /// after a change of formation once they are dealt again.
    pub fn slots(&self) -> &[[f64; 4]] {
        &self.setup.slots
    }
}

/// How long after they are sent the live vehicles' new controls take effect: the largest link
/// delay among them, s (0 for the model; at most the prediction limit).
fn effect_delay_s(views: &[VehicleView]) -> f64 {
    views
        .iter()
        .filter(|v| !v.stale && v.telemetry.is_some())
        .map(|v| v.latency_s)
        .filter(|d| d.is_finite())
        .fold(0.0f64, f64::max)
        .min(crate::horizon::MAX_PREDICTION_S)
}

/// Largest position, speed and heading error.
fn worst(errors: &[SlotError]) -> [f64; 3] {
    errors.iter().fold([0.0f64; 3], |w, e| {
        [
            w[0].max(e.position_m),
            w[1].max(e.speed_mps),
            w[2].max(e.heading_rad),
        ]
    })
}

#[cfg(test)]
#[path = "driver_tests.rs"]
mod tests;
