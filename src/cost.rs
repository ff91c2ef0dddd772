//! The receding-horizon cost of the paper (eqs. 6 and 9) for one horizon, as a DE [`Problem`].
//!
//! At horizon k with prediction length p and leader L:
//!
//! ```text
//! J = sum_{j=1..p} sum_i e_ij' Q e_ij,   e_ij = xref_i - (x_i(k+j|k) - x_L(k+j|k))
//!   + omega * integral over the p predicted steps of
//!     sum_{i != j} [ max(0, Dsafe - d_ij(t)) + max(0, d_ij(t) - Dcom) ] dt
//! ```
//!
//! The heading component of `e` is wrapped to (-pi, pi]. The integral is sampled at
//! `samples_per_step` instants per step, each standing for `h / samples_per_step` seconds; at
//! each sample interval the Dsafe term uses the *closest approach* of the straight segment
//! between the two sampled relative positions, so two aircraft that pass through each other
//! between samples are still caught (the Dcom term uses the interval's end, since the largest
//! distance over a straight segment is at one of its ends). The sum over `i != j` counts every
//! unordered pair twice, as the paper writes it.
//!
//! The candidate vector is the whole control sequence: `[T_1, phi_1, ..., T_N, phi_N]` for each
//! predicted step in turn, `2 N p` numbers.
//!
//! Beyond the paper, all opt-in ([`CostParams`]; the defaults are the paper's cost, bit for
//! bit): slots given in the leader's frame ([`SlotFrame::Leader`], rotated with the leader's
//! predicted course at every step, or with its commanded course when it has one, so a V stays
//! a V through a turn); a [`LeaderReference`] (the
//! leader's speed and course are held to a commanded airspeed and course by two more tracking
//! terms); and [`SpeedBounds`], whose violation at every step end (speed is monotone over a
//! step) is added to the penalty integral like a Dsafe violation; and a weight on every change
//! of roll command (from the roll flown now, then step to step). With a non-paper aircraft the
//! arcs come from the lagged model ([`crate::model::lagged`]) instead of the closed form.

use crate::de::Problem;
use crate::fastmath::sin_cos;
use crate::model::lanes::{resample_lane, sample_lanes, Lanes, LANES};
use crate::model::{lagged, wrap_pi, AircraftParams, Control, State};

/// The frame the slots' positions are given in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SlotFrame {
    /// `[dv, dpsi, north, east]` offsets from the leader (the paper).
    #[default]
    Earth,
    /// `[dv, dpsi, forward, right]` offsets from the leader, along and across its course.
    Leader,
}

impl SlotFrame {
    /// The earth-frame (north, east) offset of a slot behind a leader flying course `psi`
    /// (given as its sine and cosine).
    #[inline(always)]
    pub fn offset(self, slot: &[f64; 4], sin_psi: f64, cos_psi: f64) -> (f64, f64) {
        match self {
            Self::Earth => (slot[2], slot[3]),
            Self::Leader => (
                slot[2] * cos_psi - slot[3] * sin_psi,
                slot[2] * sin_psi + slot[3] * cos_psi,
            ),
        }
    }
}

/// What the leader is commanded to fly: two tracking terms on the leader's predicted state at
/// every step, `speed_weight (v - speed)^2 + course_weight wrap(psi - course)^2`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LeaderReference {
    pub speed_mps: f64,
    /// Course at the start of the prediction, rad clockwise from North.
    pub course_rad: f64,
    /// The commanded course turns at this rate, rad/s (signed) ...
    pub course_rate_rad_s: f64,
    /// ... until it is this far from `course_rad`, rad (signed like the rate).
    pub course_turn_left_rad: f64,
    pub speed_weight: f64,
    pub course_weight: f64,
    /// The leader's own roll bound, rad (at most the aircraft's): a gentler turn that the
    /// wingmen on the outside of it can follow.
    pub roll_max_rad: f64,
}

impl LeaderReference {
    /// The commanded course `t_s` after the start of the prediction.
    #[inline(always)]
    pub fn course_at(&self, t_s: f64) -> f64 {
        let turned = self.course_rate_rad_s * t_s;
        let most = self.course_turn_left_rad.abs();
        self.course_rad + turned.clamp(-most, most)
    }
}

/// Speeds every aircraft must keep within (a floor above stall, a ceiling).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpeedBounds {
    pub floor_mps: f64,
    pub ceiling_mps: f64,
}

/// Weights and limits of the cost.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CostParams {
    /// Step length h, s (the paper's horizon, 1 s).
    pub horizon_s: f64,
    /// Prediction length p (steps).
    pub prediction_steps: usize,
    /// Distance samples per step (>= 10).
    pub samples_per_step: usize,
    /// Diagonal of Q for (v, psi, x, y).
    pub q_diag: [f64; 4],
    /// Penalty weight omega.
    pub omega: f64,
    pub d_safe_m: f64,
    pub d_com_m: f64,
    /// Frame of the slots' positions (paper: earth).
    pub slot_frame: SlotFrame,
    /// The leader's commanded speed and course (paper: none).
    pub leader_reference: Option<LeaderReference>,
    /// Speed bounds for every aircraft (paper: none).
    pub speed_bounds: Option<SpeedBounds>,
    /// The leader flies on its own (its autopilot's mission or loiter): its control over the
    /// whole prediction is this estimate, not a decision (paper: none).
    pub leader_fixed: Option<Control>,
    /// Weight of each squared change of roll command, per rad^2: from the roll flown now to the
    /// first step's command, and from step to step (paper: 0). Damps bang-bang roll.
    pub roll_change_weight: f64,
}

impl CostParams {
    /// The paper's cost with these weights and limits (earth-frame slots, no reference, no
    /// speed bounds).
    pub fn paper(
        horizon_s: f64,
        prediction_steps: usize,
        samples_per_step: usize,
        q_diag: [f64; 4],
        omega: f64,
        d_safe_m: f64,
        d_com_m: f64,
    ) -> Self {
        Self {
            horizon_s,
            prediction_steps,
            samples_per_step,
            q_diag,
            omega,
            d_safe_m,
            d_com_m,
            slot_frame: SlotFrame::Earth,
            leader_reference: None,
            speed_bounds: None,
            leader_fixed: None,
            roll_change_weight: 0.0,
        }
    }
}

/// The formation cost of one horizon: the fleet's current states, slots and leader.
pub struct FormationCost {
    aircraft: AircraftParams,
    params: CostParams,
    start: Vec<State>,
    slots: Vec<[f64; 4]>,
    leader: usize,
    /// UAVs `0..members` fly the formation; the rest are obstacles (see
    /// [`FormationCost::with_obstacles`]).
    members: usize,
    lo: Vec<f64>,
    hi: Vec<f64>,
    // Scratch, reused by every candidate so that evaluation allocates nothing.
    states: Vec<[State; LANES]>,
    xs: Vec<Lanes>,
    ys: Vec<Lanes>,
    /// Largest speed of each UAV during the current step (speed is monotone over a step).
    vmax: Vec<Lanes>,
}

/// What a control sequence does, for reporting (not used while optimizing).
#[derive(Debug, Clone, PartialEq)]
pub struct Breakdown {
    pub tracking: f64,
    pub penalty_integral: f64,
    pub total: f64,
    /// Smallest and largest pair distance over the sampled instants (and segments, for the min).
    pub min_pair_m: f64,
    pub max_pair_m: f64,
}

impl FormationCost {
    /// `start[i]` and `slots[i]` per UAV; `leader` indexes them. The caller validates shapes.
    pub fn new(
        aircraft: AircraftParams,
        params: CostParams,
        start: Vec<State>,
        slots: Vec<[f64; 4]>,
        leader: usize,
    ) -> Self {
        let n = start.len();
        assert_eq!(slots.len(), n, "one slot per UAV");
        assert!(leader < n, "leader index in range");
        assert!(params.samples_per_step >= 1 && params.prediction_steps >= 1);
        let dim = 2 * n * params.prediction_steps;
        let mut lo = vec![0.0; dim];
        let mut hi = vec![0.0; dim];
        for k in 0..n * params.prediction_steps {
            lo[2 * k] = aircraft.thrust_min_n;
            hi[2 * k] = aircraft.thrust_max_n;
            lo[2 * k + 1] = -aircraft.roll_max_rad;
            hi[2 * k + 1] = aircraft.roll_max_rad;
        }
        if let Some(r) = params.leader_reference {
            let roll = r.roll_max_rad.min(aircraft.roll_max_rad);
            for j in 0..params.prediction_steps {
                lo[2 * (j * n + leader) + 1] = -roll;
                hi[2 * (j * n + leader) + 1] = roll;
            }
        }
        if let Some(u) = params.leader_fixed {
            let u = aircraft.clamp(u);
            for j in 0..params.prediction_steps {
                let k = 2 * (j * n + leader);
                (lo[k], hi[k]) = (u.thrust_n, u.thrust_n);
                (lo[k + 1], hi[k + 1]) = (u.roll_rad, u.roll_rad);
            }
        }
        let stride = params.samples_per_step + 1;
        Self {
            aircraft,
            params,
            start,
            slots,
            leader,
            members: n,
            lo,
            hi,
            states: vec![[State::default(); LANES]; n],
            xs: vec![[0.0; LANES]; n * stride],
            ys: vec![[0.0; LANES]; n * stride],
            vmax: vec![[0.0; LANES]; n],
        }
    }

    pub fn fleet_size(&self) -> usize {
        self.start.len()
    }

    /// Make the last UAVs, from index `members` on, obstacles flying `controls` (one each):
    /// vehicles nobody commands (out of guided mode, or lost), predicted on their own. They
    /// have no freedom, no slot and no Dcom or speed terms; the others keep Dsafe from them.
    pub fn with_obstacles(mut self, members: usize, controls: &[Control]) -> Self {
        let n = self.fleet_size();
        assert!(members >= 1 && members + controls.len() == n && self.leader < members);
        for j in 0..self.params.prediction_steps {
            for (o, u) in controls.iter().enumerate() {
                let u = self.aircraft.clamp(*u);
                let k = 2 * (j * n + members + o);
                (self.lo[k], self.hi[k]) = (u.thrust_n, u.thrust_n);
                (self.lo[k + 1], self.hi[k + 1]) = (u.roll_rad, u.roll_rad);
            }
        }
        self.members = members;
        self
    }

    /// The controls of candidate `x` as `[step][uav]`.
    pub fn decode(&self, x: &[f64]) -> Vec<Vec<Control>> {
        let n = self.fleet_size();
        (0..self.params.prediction_steps)
            .map(|j| {
                (0..n)
                    .map(|i| Control::new(x[2 * (j * n + i)], x[2 * (j * n + i) + 1]))
                    .collect()
            })
            .collect()
    }

    /// The candidate vector of `controls[step][uav]`.
    pub fn encode(controls: &[Vec<Control>]) -> Vec<f64> {
        controls
            .iter()
            .flatten()
            .flat_map(|u| [u.thrust_n, u.roll_rad])
            .collect()
    }

    /// Cost and its parts, with distance statistics.
    pub fn breakdown(&mut self, x: &[f64]) -> Breakdown {
        let [tracking, pen, min2, max2] = self.evaluate(&[x; LANES]);
        let pairs = self.fleet_size() >= 2;
        Breakdown {
            tracking: tracking[0],
            penalty_integral: pen[0],
            total: tracking[0] + self.params.omega * pen[0],
            min_pair_m: if pairs { min2[0].sqrt() } else { f64::NAN },
            max_pair_m: if pairs { max2[0].sqrt() } else { f64::NAN },
        }
    }

    /// Sample every UAV's arc for one step, for all lanes, into `xs`/`ys` (index 0 = step
    /// start) and advance `states` to the step's end.
    #[inline(always)]
    fn sample_step(&mut self, cands: &[&[f64]; LANES], step: usize) {
        let n = self.fleet_size();
        let s_count = self.params.samples_per_step;
        let stride = s_count + 1;
        let dt = self.params.horizon_s / s_count as f64;
        for i in 0..n {
            let k = 2 * (step * n + i);
            let start = self.states[i];
            let u: [Control; LANES] =
                std::array::from_fn(|l| Control::new(cands[l][k], cands[l][k + 1]));
            let xs = &mut self.xs[i * stride..(i + 1) * stride];
            let ys = &mut self.ys[i * stride..(i + 1) * stride];
            for l in 0..LANES {
                xs[0][l] = start[l].x_m;
                ys[0][l] = start[l].y_m;
            }
            let end = if self.aircraft.is_paper_model() {
                let (mut end, series) = sample_lanes(
                    &self.aircraft,
                    &start,
                    &u,
                    dt,
                    s_count,
                    &mut xs[1..],
                    &mut ys[1..],
                );
                for l in 0..LANES {
                    if series[l] {
                        end[l] = resample_lane(
                            &self.aircraft,
                            &start[l],
                            &u[l],
                            dt,
                            l,
                            &mut xs[1..],
                            &mut ys[1..],
                        );
                    }
                }
                end
            } else {
                lagged::sample_lanes(
                    &self.aircraft,
                    &start,
                    &u,
                    dt,
                    s_count,
                    &mut xs[1..],
                    &mut ys[1..],
                )
            };
            for l in 0..LANES {
                self.vmax[i][l] = start[l].v_mps.max(end[l].v_mps);
            }
            self.states[i] = end;
        }
    }

    /// Per lane: (tracking, penalty integral, min squared pair distance, max squared). On
    /// x86-64 CPUs with AVX2 the same code runs compiled for 256-bit vectors (chosen at run
    /// time; no fused multiply-add, so both give bit-identical results).
    fn evaluate(&mut self, cands: &[&[f64]; LANES]) -> [[f64; LANES]; 4] {
        #[cfg(target_arch = "x86_64")]
        {
            if std::is_x86_feature_detected!("avx2") {
                // SAFETY: the CPU supports AVX2, checked just above.
                return unsafe { self.evaluate_avx2(cands) };
            }
        }
        self.evaluate_lanes(cands)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn evaluate_avx2(&mut self, cands: &[&[f64]; LANES]) -> [[f64; LANES]; 4] {
        self.evaluate_lanes(cands)
    }

    #[inline(always)]
    fn evaluate_lanes(&mut self, cands: &[&[f64]; LANES]) -> [[f64; LANES]; 4] {
        let n = self.fleet_size();
        let p = self.params;
        let stride = p.samples_per_step + 1;
        let dt = p.horizon_s / p.samples_per_step as f64;
        let safe2 = p.d_safe_m * p.d_safe_m;
        let com2 = p.d_com_m * p.d_com_m;
        for (lanes, s) in self.states.iter_mut().zip(&self.start) {
            *lanes = [*s; LANES];
        }
        let mut tracking = [0.0; LANES];
        let mut penalty = [0.0; LANES];
        let mut min2 = [f64::INFINITY; LANES];
        let mut max2 = [0.0f64; LANES];
        for step in 0..p.prediction_steps {
            if p.roll_change_weight > 0.0 {
                for i in 0..n {
                    let k = 2 * (step * n + i) + 1;
                    for l in 0..LANES {
                        let before = if step == 0 {
                            self.start[i].roll_rad
                        } else {
                            cands[l][k - 2 * n]
                        };
                        let d = cands[l][k] - before;
                        tracking[l] += p.roll_change_weight * d * d;
                    }
                }
            }
            self.sample_step(cands, step);
            let lead = self.states[self.leader];
            // The formation's frame turns with the leader's course, or with its commanded
            // course when it has one (then the leader's own weaving does not swing the slots).
            let t_end = (step + 1) as f64 * p.horizon_s;
            let mut lead_sc = [(0.0, 1.0); LANES];
            if p.slot_frame == SlotFrame::Leader {
                match p.leader_reference {
                    Some(r) => lead_sc = [sin_cos(r.course_at(t_end)); LANES],
                    None => {
                        for l in 0..LANES {
                            lead_sc[l] = sin_cos(lead[l].psi_rad);
                        }
                    }
                }
            }
            let members = self.members;
            for (s, slot) in self.states[..members].iter().zip(&self.slots) {
                for l in 0..LANES {
                    let (dx, dy) = p.slot_frame.offset(slot, lead_sc[l].0, lead_sc[l].1);
                    let e0 = slot[0] - (s[l].v_mps - lead[l].v_mps);
                    let e1 = wrap_pi(slot[1] - (s[l].psi_rad - lead[l].psi_rad));
                    let e2 = dx - (s[l].x_m - lead[l].x_m);
                    let e3 = dy - (s[l].y_m - lead[l].y_m);
                    tracking[l] += p.q_diag[0] * e0 * e0
                        + p.q_diag[1] * e1 * e1
                        + p.q_diag[2] * e2 * e2
                        + p.q_diag[3] * e3 * e3;
                }
            }
            if let Some(r) = p.leader_reference {
                for l in 0..LANES {
                    let ev = lead[l].v_mps - r.speed_mps;
                    let ec = wrap_pi(lead[l].psi_rad - r.course_at(t_end));
                    tracking[l] += r.speed_weight * ev * ev + r.course_weight * ec * ec;
                }
            }
            if let Some(b) = p.speed_bounds {
                // Speed is monotone over a step: its worst value is at an end, and the start of
                // this step is the end of the last (or the current state, which no control
                // changes).
                for s in &self.states[..members] {
                    for l in 0..LANES {
                        let v = s[l].v_mps;
                        let out = (b.floor_mps - v).max(0.0) + (v - b.ceiling_mps).max(0.0);
                        penalty[l] += out * p.horizon_s;
                    }
                }
            }
            for a in 0..members {
                for b in a + 1..n {
                    // A pair with an obstacle keeps only Dsafe (Dcom must not pull anyone
                    // towards a vehicle nobody commands).
                    let obstacle = b >= members;
                    let (xa, xb) = (
                        &self.xs[a * stride..][..stride],
                        &self.xs[b * stride..][..stride],
                    );
                    let (ya, yb) = (
                        &self.ys[a * stride..][..stride],
                        &self.ys[b * stride..][..stride],
                    );
                    // Squared distances at the sample instants; the start (q = 0) only bounds
                    // the first interval.
                    let mut start2 = [0.0; LANES];
                    for l in 0..LANES {
                        let (rx, ry) = (xa[0][l] - xb[0][l], ya[0][l] - yb[0][l]);
                        start2[l] = rx * rx + ry * ry;
                    }
                    let mut lo2 = [f64::INFINITY; LANES];
                    let mut hi2 = [0.0f64; LANES];
                    for q in 1..stride {
                        for l in 0..LANES {
                            let (rx, ry) = (xa[q][l] - xb[q][l], ya[q][l] - yb[q][l]);
                            let d2 = rx * rx + ry * ry;
                            lo2[l] = if d2 < lo2[l] { d2 } else { lo2[l] };
                            hi2[l] = if d2 > hi2[l] { d2 } else { hi2[l] };
                        }
                    }
                    // Any point of a sample interval's relative segment lies within half its
                    // length (at most (vmax_a + vmax_b) dt) of an end, so if every end is that
                    // far beyond Dsafe no closest approach can violate it.
                    let mut exact = [false; LANES];
                    let mut far = [false; LANES];
                    for l in 0..LANES {
                        let thr = p.d_safe_m + 0.5 * (self.vmax[a][l] + self.vmax[b][l]) * dt;
                        let lo = if start2[l] < lo2[l] {
                            start2[l]
                        } else {
                            lo2[l]
                        };
                        exact[l] = lo < thr * thr;
                        far[l] = hi2[l] > com2 && !obstacle;
                        max2[l] = if hi2[l] > max2[l] { hi2[l] } else { max2[l] };
                        min2[l] = if !exact[l] && lo2[l] < min2[l] {
                            lo2[l]
                        } else {
                            min2[l]
                        };
                    }
                    if !exact.contains(&true) && !far.contains(&true) {
                        continue;
                    }
                    for l in 0..LANES {
                        if far[l] {
                            for q in 1..stride {
                                let (rx, ry) = (xa[q][l] - xb[q][l], ya[q][l] - yb[q][l]);
                                let d2 = rx * rx + ry * ry;
                                if d2 > com2 {
                                    penalty[l] += 2.0 * (d2.sqrt() - p.d_com_m) * dt;
                                }
                            }
                        }
                        if !exact[l] {
                            continue;
                        }
                        let at = |q: usize| (xa[q][l] - xb[q][l], ya[q][l] - yb[q][l]);
                        let (mut rx0, mut ry0) = at(0);
                        for q in 1..stride {
                            let (rx1, ry1) = at(q);
                            // Closest approach on the segment from r0 to r1.
                            let (dx, dy) = (rx1 - rx0, ry1 - ry0);
                            let len2 = dx * dx + dy * dy;
                            let t = if len2 > 0.0 {
                                (-(rx0 * dx + ry0 * dy) / len2).clamp(0.0, 1.0)
                            } else {
                                1.0
                            };
                            let (cx, cy) = (rx0 + t * dx, ry0 + t * dy);
                            let c2 = cx * cx + cy * cy;
                            min2[l] = min2[l].min(c2);
                            if c2 < safe2 {
                                penalty[l] += 2.0 * (p.d_safe_m - c2.sqrt()) * dt;
                            }
                            (rx0, ry0) = (rx1, ry1);
                        }
                    }
                }
            }
        }
        [tracking, penalty, min2, max2]
    }
}

impl Problem for FormationCost {
    fn bounds(&self) -> (&[f64], &[f64]) {
        (&self.lo, &self.hi)
    }

    fn cost(&mut self, x: &[f64]) -> f64 {
        self.breakdown(x).total
    }

    /// Candidates in groups of [`LANES`], one per SIMD lane (the last group padded with
    /// copies of its first candidate).
    fn cost_population(&mut self, population: &[f64], out: &mut [f64]) {
        let dim = self.lo.len();
        for (group, costs) in population.chunks(dim * LANES).zip(out.chunks_mut(LANES)) {
            let first = &group[..dim.min(group.len())];
            let cands: [&[f64]; LANES] =
                std::array::from_fn(|l| group.get(l * dim..(l + 1) * dim).unwrap_or(first));
            let [tracking, penalty, _, _] = self.evaluate(&cands);
            for (l, c) in costs.iter_mut().enumerate() {
                *c = tracking[l] + self.params.omega * penalty[l];
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn params() -> CostParams {
        CostParams::paper(1.0, 1, 10, [1.0; 4], 1e10, 5.0, 50.0)
    }

    /// Two UAVs flying head-on at 60 m/s along the same line, `lateral` m apart sideways, placed
    /// so that at every sample instant they are 6 m or more apart along the line: the crossing
    /// falls between samples 4 and 5.
    fn head_on(lateral: f64) -> (FormationCost, Vec<f64>) {
        let start = vec![
            State::new(60.0, 0.0, -27.0, 0.0),
            State::new(60.0, PI, 27.0, lateral),
        ];
        let slots = vec![[0.0; 4], [0.0, PI, 54.0, lateral]];
        // They end 66 m apart: keep Dcom out of the way.
        let p = CostParams {
            d_com_m: 1000.0,
            ..params()
        };
        let cost = FormationCost::new(AircraftParams::default(), p, start, slots, 0);
        let trim = [2000.0, 0.0, 2000.0, 0.0].to_vec();
        (cost, trim)
    }

    #[test]
    fn pass_through_between_samples_is_penalized() {
        let (mut cost, x) = head_on(0.0);
        let b = cost.breakdown(&x);
        assert!(b.min_pair_m < 1e-6, "closest approach found: {b:?}");
        // Violation of 5 m over one sample interval (0.1 s), counted for both orderings.
        assert!((b.penalty_integral - 2.0 * 5.0 * 0.1).abs() < 1e-9, "{b:?}");
        assert!(b.total > 1e9);
    }

    #[test]
    fn safe_passing_is_not_penalized() {
        let (mut cost, x) = head_on(6.0);
        let b = cost.breakdown(&x);
        assert_eq!(b.penalty_integral, 0.0, "{b:?}");
        assert!((b.min_pair_m - 6.0).abs() < 1e-6, "{b:?}");
    }

    #[test]
    fn too_far_apart_is_penalized() {
        let start = vec![
            State::new(2.0, 0.0, 0.0, 0.0),
            State::new(2.0, 0.0, 0.0, 60.0),
        ];
        let slots = vec![[0.0; 4], [0.0, 0.0, 0.0, 60.0]];
        let mut cost = FormationCost::new(AircraftParams::default(), params(), start, slots, 0);
        let b = cost.breakdown(&[2000.0, 0.0, 2000.0, 0.0]);
        // 10 m beyond Dcom for the whole second, both orderings.
        assert!(
            (b.penalty_integral - 2.0 * 10.0 * 1.0).abs() < 1e-6,
            "{b:?}"
        );
        assert!(
            b.tracking.abs() < 1e-18,
            "the pair sits exactly in its slots: {b:?}"
        );
    }

    #[test]
    fn tracking_term_and_heading_wrap() {
        let p = AircraftParams::default();
        let start = vec![
            State::new(2.0, 0.0, 0.0, 0.0),
            State::new(3.0, 0.1, 0.0, 20.0),
        ];
        // Slot asks for a heading 2 pi - 0.05 ahead of the leader: the same as -0.05.
        let slots = vec![[0.0; 4], [0.0, 2.0 * PI - 0.05, -5.0, 10.0]];
        let mut cost = FormationCost::new(p, params(), start.clone(), slots.clone(), 0);
        let x = [2500.0, 0.2, 1500.0, -0.3];
        let b = cost.breakdown(&x);
        let l = p.propagate(&start[0], &Control::new(2500.0, 0.2), 1.0);
        let f = p.propagate(&start[1], &Control::new(1500.0, -0.3), 1.0);
        let e = [
            0.0 - (f.v_mps - l.v_mps),
            -0.05 - (f.psi_rad - l.psi_rad),
            -5.0 - (f.x_m - l.x_m),
            10.0 - (f.y_m - l.y_m),
        ];
        let want: f64 = e.iter().map(|v| v * v).sum();
        assert!(
            (b.tracking - want).abs() < 1e-9 * want.max(1.0),
            "{} vs {want}",
            b.tracking
        );
        assert_eq!(b.penalty_integral, 0.0);
        assert_eq!(cost.cost(&x), b.total);
    }

    #[test]
    fn a_fixed_leader_has_no_freedom_and_frames_rotate_slots() {
        let start = vec![
            State::new(20.0, 0.0, 0.0, 0.0),
            State::new(20.0, 0.0, -30.0, 30.0),
        ];
        let slots = vec![[0.0; 4], [0.0, 0.0, -30.0, 30.0]];
        let p = CostParams {
            leader_fixed: Some(Control::new(1500.0, 0.2)),
            ..params()
        };
        let cost = FormationCost::new(AircraftParams::default(), p, start, slots, 0);
        let (lo, hi) = cost.bounds();
        assert_eq!((lo[0], hi[0], lo[1], hi[1]), (1500.0, 1500.0, 0.2, 0.2));
        assert!(lo[2] < hi[2] && lo[3] < hi[3], "the wingman stays free");
        // Behind a leader heading East is West and its right is South: the slot 30 m behind
        // and 30 m right is (-30 North, -30 East) of it.
        let (dx, dy) = SlotFrame::Leader.offset(&[0.0, 0.0, -30.0, 30.0], 1.0, 0.0);
        assert!(
            (dx + 30.0).abs() < 1e-12 && (dy + 30.0).abs() < 1e-12,
            "{dx} {dy}"
        );
        assert_eq!(
            SlotFrame::Earth.offset(&[0.0, 0.0, -30.0, 30.0], 1.0, 0.0),
            (-30.0, 30.0)
        );
    }

    #[test]
    fn encode_decode_round_trip() {
        let (cost, _) = head_on(0.0);
        let seq = vec![vec![Control::new(1.0, 0.1), Control::new(2.0, -0.2)]];
        let x = FormationCost::encode(&seq);
        assert_eq!(x, vec![1.0, 0.1, 2.0, -0.2]);
        assert_eq!(cost.decode(&x), seq);
    }
}

#[cfg(all(test, target_arch = "x86_64"))]
mod simd_tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// The AVX2 build of the cost and the baseline build give the same bits (no fused
    /// multiply-add, no reassociation), so a seed means the same plan on any x86-64 CPU.
    #[test]
    fn avx2_and_baseline_paths_agree_bit_for_bit() {
        if !std::is_x86_feature_detected!("avx2") {
            eprintln!("this CPU has no AVX2: only the baseline path exists here");
            return;
        }
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let start: Vec<State> = (0..5)
            .map(|i| State::new(2.0, 0.1 * i as f64, 0.0, 10.0 * i as f64))
            .collect();
        let slots = vec![
            [0.0, 0.0, -20.0, 20.0],
            [0.0, 0.0, -10.0, 10.0],
            [0.0; 4],
            [0.0, 0.0, -10.0, -10.0],
            [0.0, 0.0, -20.0, -20.0],
        ];
        let params = CostParams::paper(1.0, 2, 10, [1.0; 4], 1e10, 5.0, 50.0);
        let mut cost = FormationCost::new(AircraftParams::default(), params, start, slots, 2);
        for _ in 0..200 {
            let cands: Vec<Vec<f64>> = (0..LANES)
                .map(|_| {
                    (0..20)
                        .map(|d| {
                            if d % 2 == 0 {
                                rng.random_range(0.0..6000.0)
                            } else {
                                rng.random_range(-1.0..1.0)
                            }
                        })
                        .collect()
                })
                .collect();
            let refs: [&[f64]; LANES] = std::array::from_fn(|l| cands[l].as_slice());
            let base = cost.evaluate_lanes(&refs);
            // SAFETY: AVX2 is available, checked above.
            let wide = unsafe { cost.evaluate_avx2(&refs) };
            for k in 0..4 {
                for l in 0..LANES {
                    assert_eq!(
                        base[k][l].to_bits(),
                        wide[k][l].to_bits(),
                        "part {k} lane {l}"
                    );
                }
            }
        }
    }
}
