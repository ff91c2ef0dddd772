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
//!
//! The tracking part of `J` alone, from each step's end state, is a lower bound of `J` that
//! costs a fraction of it ([`SharedCost::lower_bounds`], paper model only): DE/rand/1/bin
//! costs in full only the trials it cannot reject by it. From the same end states the bound
//! also proves, for most candidates near the formation, that the penalty is exactly zero
//! (`clear`: how far an arc can stray from its chord); the bound is then the cost, bit for
//! bit, and DE/rand/1/bin takes it as such. Otherwise the proof still clears most pairs, and
//! the cost of such a trial is its bound plus the penalty of the pairs left open, from the
//! samples of their aircraft alone (`rest`, [`SharedCost::costs_after_bounds`]).

// Index loops over lanes are the point: they are what the vectorizer packs.
#![allow(clippy::needless_range_loop)]

mod clear;
mod rest;

use crate::comm::{comm_pairs, CommMode};
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::Mutex;

use crate::de::{Problem, SharedCost};
use crate::fastmath::sin_cos;
use crate::model::lanes::{
    resample_lane, sample_lanes_from, ControlLanes, Lanes, StateLanes, BLOCK, LANES,
};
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
    /// ... until it is this far from `course_rad`, rad (signed like the rate) ...
    pub course_turn_left_rad: f64,
    /// ... from this long after the start of the prediction on, s (0: turning now; more: the
    /// next leg's turn, seen ahead).
    pub turn_in_s: f64,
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
        let turned = self.course_rate_rad_s * (t_s - self.turn_in_s).max(0.0);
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

/// A terminal cost that turns a wingman far from its slot towards it (paper: none): at the end
/// of the prediction, each aircraft more than `radius_m` from its slot adds
/// `weight_per_m (d - radius_m) (1 - cos a)`, `d` its distance from the slot and `a` the angle
/// between its course and the line to the slot. A prediction of a few seconds cannot see which
/// way round a wingman that flies away from its slot should turn, nor that a turn begun the
/// long way round stays long; this term prices the turn still to fly, more the farther the
/// slot. Within `radius_m` it is zero, so it leaves a formed formation alone.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Approach {
    /// Weight per m of distance beyond `radius_m` (1 - cos a is at most 2).
    pub weight_per_m: f64,
    pub radius_m: f64,
}

impl Approach {
    /// The term of an aircraft flying course `psi` (given as its sine and cosine) with its
    /// slot `north_m`, `east_m` away.
    #[inline(always)]
    fn term(self, (sin_psi, cos_psi): (f64, f64), north_m: f64, east_m: f64) -> f64 {
        let d = (north_m * north_m + east_m * east_m).sqrt();
        let beyond = d - self.radius_m;
        // Within the radius (or on the slot, where the line has no direction): nothing.
        let cos_a = (cos_psi * north_m + sin_psi * east_m) / d.max(f64::MIN_POSITIVE);
        if beyond > 0.0 {
            self.weight_per_m * beyond * (1.0 - cos_a)
        } else {
            0.0
        }
    }
}

/// A cost to go past the prediction (paper: none): each wingman's flight is continued for
/// `steps` more steps of `horizon_s` by a plain guidance law instead of controls the solver
/// chooses, and each continued step adds the position and heading terms of `q_diag`, as a
/// predicted step does, for a wingman beyond `radius_m` of its slot (see there). The slot
/// flies on at the leader's speed at the prediction's end, along the leader's commanded course
/// (as it turns) or, without one, along its course at the end. The wingman turns at most at
/// its full-bank rate towards the slot's track, at an intercept angle that grows from
/// `cross / lookahead_m` near the track to a right angle far from it (`cross` its distance to
/// the right of the track), and changes speed, within the speed bounds and what full and least
/// thrust give, to close on the slot along the track in 5 s. A few seconds of prediction
/// cannot tell a wingman that meets its slot head-on, or turns away from it, that the turn it
/// still has to fly is long; the continued flight does (the rollout of a base policy:
/// Bertsekas, *Rollout, Policy Iteration, and Distributed Reinforcement Learning*, 2020). Not a
/// plan: nothing checks the continued flights for Dsafe.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rollout {
    /// Steps of `horizon_s` each wingman's flight is continued.
    pub steps: usize,
    /// How far ahead along the slot's track the law steers onto it, m.
    pub lookahead_m: f64,
    /// Within this distance of its slot at the prediction's end a wingman has no rollout,
    /// from twice it the whole, in between the fraction of the way, m.
    pub radius_m: f64,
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
    /// Each step in which a pair comes within the distance kept adds `omega` times this, s,
    /// times how far inside at its deepest (twice, like the integral; paper: 0). The integral
    /// alone prices a brief pass at 2 m below a long one at 20 m.
    pub closest_weight_s: f64,
    /// How fast the distance kept grows along the prediction, m/s (paper: 0): `d_safe_m` is
    /// kept at the prediction's end, `growth (T - t)` less at `t` into a prediction `T` long.
    pub d_safe_growth_mps: f64,
    /// While it grows, the distance kept between two members grows no further than their
    /// slots' distance less this, m (and never below where it starts; paper: 0, unused).
    /// Two planes each within half of this of their slots are then never held apart:
    /// neighbours whose slots are closer than the grown distance keep their start distance.
    pub d_safe_growth_slack_m: f64,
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
    /// A far wingman's terminal cost for pointing away from its slot (paper: none).
    pub approach: Option<Approach>,
    /// The wingmen's flight continued past the prediction by a guidance law (paper: none).
    pub rollout: Option<Rollout>,
    /// Which pairs must stay within Dcom (paper: all pairs).
    pub comm: CommMode,
    /// Threads that evaluate a population at once (paper: 1). The results are the same bits
    /// for any count.
    pub threads: usize,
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
            closest_weight_s: 0.0,
            d_safe_growth_mps: 0.0,
            d_safe_growth_slack_m: 0.0,
            d_com_m,
            slot_frame: SlotFrame::Earth,
            leader_reference: None,
            speed_bounds: None,
            leader_fixed: None,
            roll_change_weight: 0.0,
            approach: None,
            rollout: None,
            comm: CommMode::AllPairs,
            threads: 1,
        }
    }
}

/// Which build of the cost's inner loop runs: the same source compiled for the baseline
/// x86-64 (SSE2), for AVX2 (256-bit vectors) or for AVX-512 (512-bit, one [`LANES`]-wide
/// vector per number), the widest the CPU has, chosen at run time. No reassociation in any of
/// them, and the same fused multiply-adds (`f64::mul_add` in [`crate::fastmath`]'s polynomials:
/// one instruction in the AVX2 and AVX-512 builds, which need the CPU's FMA, libm's exact
/// `fma` in the baseline, slow where the CPU has no FMA), so all three give the same bits.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Isa {
    Baseline,
    Avx2,
    Avx512,
}

impl Isa {
    /// The widest build this CPU runs.
    pub fn detect() -> Self {
        #[cfg(target_arch = "x86_64")]
        {
            let fma = std::is_x86_feature_detected!("fma");
            if fma && std::is_x86_feature_detected!("avx512f") {
                return Self::Avx512;
            }
            if fma && std::is_x86_feature_detected!("avx2") {
                return Self::Avx2;
            }
        }
        Self::Baseline
    }

    /// Every build this CPU runs, narrowest first.
    pub fn available() -> Vec<Self> {
        let widest = Self::detect();
        [Self::Baseline, Self::Avx2, Self::Avx512]
            .into_iter()
            .filter(|i| *i as u8 <= widest as u8)
            .collect()
    }

    pub fn name(self) -> &'static str {
        match self {
            Self::Baseline => "baseline",
            Self::Avx2 => "avx2",
            Self::Avx512 => "avx512f",
        }
    }
}

/// One pair of aircraft the cost looks at, and for which terms.
#[derive(Debug, Clone, Copy, PartialEq)]
struct PairCheck {
    a: usize,
    b: usize,
    /// The pair may come within Dsafe during the prediction.
    safe: bool,
    /// The pair is under the communication constraint and may get beyond Dcom.
    com: bool,
    /// The most the distance kept grows to for this pair, m (infinite: as far as
    /// [`CostParams::d_safe_m`]; see [`CostParams::d_safe_growth_slack_m`]).
    keep_max_m: f64,
}

/// The pairs the cost looks at among `start` (members `0..members`, the rest obstacles): every
/// pair with a member is Dsafe checked, Dcom only between members the communication constraint
/// links; and the same pairs pruned to those for which a term can be non-zero.
fn pairs(
    aircraft: &AircraftParams,
    params: &CostParams,
    start: &[State],
    slots: &[[f64; 4]],
    leader: usize,
    neighbours: &[(usize, usize)],
    members: usize,
) -> (Vec<PairCheck>, Vec<PairCheck>) {
    let n = start.len();
    let positions: Vec<(f64, f64)> = start.iter().map(|s| (s.x_m, s.y_m)).collect();
    let comm = comm_pairs(params.comm, &positions[..members], leader, neighbours);
    let reach: Vec<f64> = start
        .iter()
        .map(|s| FormationCost::reach_m(aircraft, params, s))
        .collect();
    // A growing distance kept stops, for two members, at their slots' distance less the
    // slack (no lower than it starts); from an obstacle it grows all the way.
    let grown = params.d_safe_growth_mps * params.horizon_s * params.prediction_steps as f64;
    let keep_max = |a: usize, b: usize| -> f64 {
        if params.d_safe_growth_mps == 0.0 || b >= members {
            return f64::INFINITY;
        }
        let (sa, sb) = (&slots[a], &slots[b]);
        let apart = (sa[2] - sb[2]).hypot(sa[3] - sb[3]);
        (apart - params.d_safe_growth_slack_m).max(params.d_safe_m - grown)
    };
    let mut all_pairs = Vec::with_capacity(n * n.saturating_sub(1) / 2);
    let mut pruned = Vec::new();
    for a in 0..members {
        for b in a + 1..n {
            // A pair with an obstacle keeps only Dsafe (Dcom must not pull anyone towards a
            // vehicle nobody commands).
            let com = b < members && comm.binary_search(&(a, b)).is_ok();
            let keep_max_m = keep_max(a, b);
            all_pairs.push(PairCheck {
                a,
                b,
                safe: true,
                com,
                keep_max_m,
            });
            let d0 = (positions[a].0 - positions[b].0).hypot(positions[a].1 - positions[b].1);
            // Both may close (or open) the distance by at most their reach; a small
            // allowance covers the rounding of the samples and of this bound.
            let r = (reach[a] + reach[b]) * (1.0 + 1e-9) + 1e-6;
            let check = PairCheck {
                a,
                b,
                safe: d0 - r < params.d_safe_m,
                com: com && d0 + r > params.d_com_m,
                keep_max_m,
            };
            if check.safe || check.com {
                pruned.push(check);
            }
        }
    }
    (all_pairs, pruned)
}

/// Working memory of one evaluation (one per thread), reused by every candidate so that
/// evaluation allocates nothing.
#[derive(Debug)]
struct Scratch {
    /// Each UAV's controls at each step, all lanes' together ([`begin`]).
    controls: Vec<ControlLanes>,
    states: Vec<StateLanes>,
    xs: Vec<Lanes>,
    ys: Vec<Lanes>,
    /// Largest speed of each UAV during the current step (speed is monotone over a step).
    vmax: Vec<Lanes>,
    /// A bound of each UAV's acceleration during the current step, m/s^2 (infinite for the
    /// lagged model, which has none).
    accel: Vec<Lanes>,
    /// [`rest`]: the pairs a group's lower bounds left open, and the UAVs in them.
    rest_pairs: Vec<PairCheck>,
    involved: Vec<usize>,
    /// Per UAV, whether it is in `involved` (all false between groups).
    seen: Vec<bool>,
}

impl Scratch {
    /// For `n` UAVs predicted `steps` steps, sampled `stride` times a step. Each buffer is
    /// followed by two unused cache lines, so that no line holds two threads' buffers: a line
    /// that two cores write moves between them at every write.
    fn new(n: usize, steps: usize, stride: usize) -> Self {
        fn padded<T: Clone>(len: usize, value: T) -> Vec<T> {
            let mut v = Vec::with_capacity(len + 128usize.div_ceil(std::mem::size_of::<T>()));
            v.resize(len, value);
            v
        }
        Self {
            controls: padded(n * steps, ControlLanes::default()),
            states: padded(n, StateLanes::default()),
            xs: padded(n * stride, [0.0; LANES]),
            ys: padded(n * stride, [0.0; LANES]),
            vmax: padded(n, [0.0; LANES]),
            accel: padded(n, [0.0; LANES]),
            rest_pairs: Vec::with_capacity(n * n.saturating_sub(1) / 2),
            involved: Vec::with_capacity(n),
            seen: vec![false; n],
        }
    }
}

/// One thread's [`Scratch`], its lock on cache lines of its own (see [`Scratch::new`]): each
/// evaluation locks it, and a lock beside another thread's would move at every call.
#[repr(align(128))]
struct Own(Mutex<Scratch>);

/// Everything about the horizon that candidates share (read-only while evaluating).
struct Core {
    aircraft: AircraftParams,
    params: CostParams,
    start: Vec<State>,
    slots: Vec<[f64; 4]>,
    leader: usize,
    /// UAVs `0..members` fly the formation; the rest are obstacles (see
    /// [`FormationCost::with_obstacles`]).
    members: usize,
    /// The configured communication neighbours (for `comm = "graph"`), by index.
    neighbours: Vec<(usize, usize)>,
    lo: Vec<f64>,
    hi: Vec<f64>,
    /// Every pair, Dsafe checked, Dcom where the communication constraint asks it.
    all_pairs: Vec<PairCheck>,
    /// Only the pairs for which a term can be non-zero (see [`FormationCost::reach_m`]).
    pruned: Vec<PairCheck>,
    /// `sin_cos` of every start heading (shared by every candidate's first step).
    start_sin_cos: Vec<(f64, f64)>,
    /// Every start state in every lane, where each candidate's first step reads it.
    start_lanes: Vec<StateLanes>,
}

/// The formation cost of one horizon: the fleet's current states, slots and leader.
pub struct FormationCost {
    core: Core,
    /// One per thread of [`CostParams::threads`] (locked only by [`SharedCost::cost_rows`],
    /// one thread per worker index, so never contended).
    scratch: Vec<Own>,
    isa: Isa,
    /// Skip pairs that cannot contribute (on by default; bit-identical costs either way).
    prune: bool,
    /// Workers beside the calling thread (with `threads` > 1).
    pool: Option<std::sync::Arc<crate::pool::Workers>>,
    /// Costs as the threads store them (bits), then copied out.
    results: Vec<AtomicU64>,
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
        Self::with_neighbours(aircraft, params, start, slots, leader, &[])
    }

    /// As [`new`](Self::new), with the neighbour pairs (indices into `start`) of
    /// [`CommMode::Graph`].
    pub fn with_neighbours(
        aircraft: AircraftParams,
        params: CostParams,
        start: Vec<State>,
        slots: Vec<[f64; 4]>,
        leader: usize,
        neighbours: &[(usize, usize)],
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
        let (all_pairs, pruned) = pairs(&aircraft, &params, &start, &slots, leader, neighbours, n);
        let start_sin_cos = start.iter().map(|s| sin_cos(s.psi_rad)).collect();
        let start_lanes = start.iter().map(|&s| StateLanes::splat(s)).collect();
        let stride = params.samples_per_step + 1;
        Self {
            core: Core {
                aircraft,
                params,
                start,
                slots,
                leader,
                members: n,
                neighbours: neighbours.to_vec(),
                lo,
                hi,
                all_pairs,
                pruned,
                start_sin_cos,
                start_lanes,
            },
            scratch: (0..params.threads.max(1))
                .map(|_| Own(Mutex::new(Scratch::new(n, params.prediction_steps, stride))))
                .collect(),
            isa: Isa::detect(),
            prune: true,
            pool: if params.threads > 1 {
                crate::pool::workers(params.threads - 1)
            } else {
                None
            },
            results: Vec::new(),
        }
    }

    /// The farthest an aircraft starting at `s` can fly over the whole prediction, m: speed
    /// never above its start (or the speed floor) plus the largest acceleration (full thrust
    /// against the least drag) times the time.
    pub fn reach_m(aircraft: &AircraftParams, params: &CostParams, s: &State) -> f64 {
        let t = params.horizon_s * params.prediction_steps as f64;
        let least_drag = match aircraft.drag {
            crate::model::DragLaw::Constant => aircraft.drag_n,
            crate::model::DragLaw::Quadratic => 0.0,
        };
        let a_max =
            (aircraft.g_mps2 * (aircraft.thrust_max_n - least_drag) / aircraft.weight_n).max(0.0);
        (s.v_mps.max(aircraft.speed_min_mps) + 0.5 * a_max * t) * t
    }

    /// Skip (default) or check every pair: the costs are the same bits either way.
    pub fn set_pruning(&mut self, on: bool) {
        self.prune = on;
    }

    /// Pairs checked per sample after pruning, and in all.
    pub fn pair_counts(&self) -> (usize, usize) {
        (self.core.pruned.len(), self.core.all_pairs.len())
    }

    /// Run the inner loop as this build (for tests; [`Isa::detect`] is the default). A build
    /// the CPU lacks falls back to the widest it has.
    pub fn set_isa(&mut self, isa: Isa) {
        self.isa = if isa as u8 <= Isa::detect() as u8 {
            isa
        } else {
            Isa::detect()
        };
    }

    pub fn fleet_size(&self) -> usize {
        self.core.start.len()
    }

    /// Make the last UAVs, from index `members` on, obstacles flying `controls` (one each):
    /// vehicles nobody commands (out of guided mode, or lost), predicted on their own. They
    /// have no freedom, no slot and no Dcom or speed terms; the others keep Dsafe from them.
    pub fn with_obstacles(self, members: usize, controls: &[Control]) -> Self {
        let plans: Vec<Vec<Control>> = controls.iter().map(|u| vec![*u]).collect();
        self.with_obstacle_plans(members, &plans)
    }

    /// [`FormationCost::with_obstacles`] with a control per prediction step: `plans[o][j]` is
    /// what obstacle `o` flies in step `j` (its last one from there on). Thrust is clamped to
    /// the aircraft's range; roll is not (it is the obstacle's autopilot's, not ours).
    pub fn with_obstacle_plans(mut self, members: usize, plans: &[Vec<Control>]) -> Self {
        let n = self.fleet_size();
        let c = &mut self.core;
        assert!(members >= 1 && members + plans.len() == n && c.leader < members);
        for j in 0..c.params.prediction_steps {
            for (o, plan) in plans.iter().enumerate() {
                let Some(u) = plan.get(j).or(plan.last()) else {
                    continue;
                };
                let thrust = u
                    .thrust_n
                    .clamp(c.aircraft.thrust_min_n, c.aircraft.thrust_max_n);
                let k = 2 * (j * n + members + o);
                (c.lo[k], c.hi[k]) = (thrust, thrust);
                (c.lo[k + 1], c.hi[k + 1]) = (u.roll_rad, u.roll_rad);
            }
        }
        c.members = members;
        (c.all_pairs, c.pruned) = pairs(
            &c.aircraft,
            &c.params,
            &c.start,
            &c.slots,
            c.leader,
            &c.neighbours,
            members,
        );
        self
    }

    /// Mark obstacles as shadows (after [`FormationCost::with_obstacles`]): `shadows[o] =
    /// Some(m)` when obstacle `o` is where member `m` flies if it has stopped hearing us (see
    /// [`crate::obstacle`]). The others keep Dsafe from it; `m` itself is not held apart from
    /// its own shadow.
    pub fn with_shadows(mut self, shadows: &[Option<usize>]) -> Self {
        let c = &mut self.core;
        let skip = |pc: &PairCheck| {
            shadows
                .iter()
                .enumerate()
                .any(|(o, m)| *m == Some(pc.a) && pc.b == c.members + o)
        };
        c.all_pairs.retain(|pc| !skip(pc));
        c.pruned.retain(|pc| !skip(pc));
        self
    }

    /// UAVs flying the formation (the first ones; the rest are obstacles).
    pub fn members(&self) -> usize {
        self.core.members
    }

    /// The controls of candidate `x` as `[step][uav]`.
    pub fn decode(&self, x: &[f64]) -> Vec<Vec<Control>> {
        let n = self.fleet_size();
        (0..self.core.params.prediction_steps)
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

    /// Cost and its parts, with distance statistics (every pair, no pruning).
    pub fn breakdown(&mut self, x: &[f64]) -> Breakdown {
        let [tracking, pen, min2, max2] = dispatch(
            self.isa,
            &self.core,
            scratch(&mut self.scratch[0]),
            &[x; LANES],
            &self.core.all_pairs,
            Pass::Stats,
            false,
        );
        let pairs = self.fleet_size() >= 2;
        Breakdown {
            tracking: tracking[0],
            penalty_integral: pen[0],
            total: tracking[0] + self.core.params.omega * pen[0],
            min_pair_m: if pairs { min2[0].sqrt() } else { f64::NAN },
            max_pair_m: if pairs { max2[0].sqrt() } else { f64::NAN },
        }
    }
}

/// What an evaluation of [`LANES`] candidates computes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Pass {
    /// The cost's two parts.
    Cost,
    /// And the pair distance statistics.
    Stats,
    /// The tracking part alone, a lower bound of the cost ([`bound_lanes`]).
    Bound,
    /// And the pairs that keep it from being the cost ([`clear`]).
    Exact,
    /// The penalty alone, of the pairs given and the aircraft in them ([`rest_lanes`]).
    Rest,
}

/// Per lane: (tracking, penalty integral, min squared pair distance, max squared; the last two
/// only with [`Pass::Stats`]), in the build `isa`. With [`Pass::Bound`] and [`Pass::Exact`]
/// the second is instead the bits of the pairs left open (see [`bound_lanes`]; all bits with
/// [`Pass::Bound`]); with [`Pass::Rest`] the first is 0. With `narrow`, only the first
/// [`NARROW`] lanes are asked for (the AVX2 build then computes only those; the results of the
/// others are not theirs).
#[inline(always)]
fn dispatch(
    isa: Isa,
    core: &Core,
    s: &mut Scratch,
    cands: &[&[f64]; LANES],
    pairs: &[PairCheck],
    pass: Pass,
    narrow: bool,
) -> [[f64; LANES]; 4] {
    // One function per pass and build: the lower bound's is small, and a frame as large as
    // the cost's (kilobytes, probed page by page) cost it several per cent.
    match pass {
        Pass::Cost => dispatch_pass::<COST>(isa, core, s, cands, pairs, narrow),
        Pass::Stats => dispatch_pass::<STATS>(isa, core, s, cands, pairs, false),
        Pass::Bound => dispatch_pass::<BOUND>(isa, core, s, cands, pairs, narrow),
        Pass::Exact => dispatch_pass::<EXACT>(isa, core, s, cands, pairs, narrow),
        Pass::Rest => dispatch_pass::<REST>(isa, core, s, cands, pairs, narrow),
    }
}

/// [`Pass`] as a constant, one function of each build per pass.
const COST: u8 = 0;
const STATS: u8 = 1;
const BOUND: u8 = 2;
const EXACT: u8 = 3;
const REST: u8 = 4;

/// Lanes the AVX2 build computes for a group of at most this many candidates (the last of a
/// population, or of the trials a lower bound left): one register a number instead of two.
/// Each lane's arithmetic is its own, so they are the same bits as in a full group.
const NARROW: usize = LANES / 2;

#[inline(always)]
fn dispatch_pass<const PASS: u8>(
    isa: Isa,
    core: &Core,
    s: &mut Scratch,
    cands: &[&[f64]; LANES],
    pairs: &[PairCheck],
    narrow: bool,
) -> [[f64; LANES]; 4] {
    match isa {
        // SAFETY: `isa` is only ever a build the CPU supports (Isa::detect, FormationCost::set_isa).
        #[cfg(target_arch = "x86_64")]
        Isa::Avx512 => unsafe { evaluate_avx512::<PASS>(core, s, cands, pairs) },
        // SAFETY: as above.
        #[cfg(target_arch = "x86_64")]
        Isa::Avx2 if narrow => unsafe { evaluate_avx2::<PASS, NARROW>(core, s, cands, pairs) },
        // SAFETY: as above.
        #[cfg(target_arch = "x86_64")]
        Isa::Avx2 => unsafe { evaluate_avx2::<PASS, LANES>(core, s, cands, pairs) },
        _ => evaluate_baseline::<PASS>(core, s, cands, pairs),
    }
}

/// The baseline build, kept out of its callers (inlined, it gave them a stack frame of
/// kilobytes that every call of the other builds paid for).
#[inline(never)]
fn evaluate_baseline<const PASS: u8>(
    core: &Core,
    s: &mut Scratch,
    cands: &[&[f64]; LANES],
    pairs: &[PairCheck],
) -> [[f64; LANES]; 4] {
    evaluate_either::<PASS, LANES>(core, s, cands, pairs)
}

/// The pass `PASS` of the first `W` lanes of `cands` (the others' results are not theirs).
#[inline(always)]
fn evaluate_either<const PASS: u8, const W: usize>(
    core: &Core,
    s: &mut Scratch,
    cands: &[&[f64]; LANES],
    pairs: &[PairCheck],
) -> [[f64; LANES]; 4] {
    match PASS {
        COST => evaluate_lanes::<false, W>(core, s, cands, pairs),
        STATS => evaluate_lanes::<true, W>(core, s, cands, pairs),
        REST => rest::rest_lanes::<W>(core, s, cands, pairs),
        _ => {
            let (tracking, open) = bound_lanes::<W>(core, s, cands, pairs, PASS == EXACT);
            // The open pairs as the bits of numbers, never computed with.
            [
                tracking,
                open.map(f64::from_bits),
                [0.0; LANES],
                [0.0; LANES],
            ]
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn evaluate_avx2<const PASS: u8, const W: usize>(
    core: &Core,
    s: &mut Scratch,
    cands: &[&[f64]; LANES],
    pairs: &[PairCheck],
) -> [[f64; LANES]; 4] {
    evaluate_either::<PASS, W>(core, s, cands, pairs)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,fma")]
unsafe fn evaluate_avx512<const PASS: u8>(
    core: &Core,
    s: &mut Scratch,
    cands: &[&[f64]; LANES],
    pairs: &[PairCheck],
) -> [[f64; LANES]; 4] {
    evaluate_either::<PASS, LANES>(core, s, cands, pairs)
}

/// The rows of `group` (at most [`LANES`] of `dim`) one per lane; lanes past its end repeat
/// its first row (computed, never used).
#[inline]
fn lanes_of(group: &[f64], dim: usize) -> [&[f64]; LANES] {
    let first = &group[..dim.min(group.len())];
    std::array::from_fn(|l| group.get(l * dim..(l + 1) * dim).unwrap_or(first))
}

/// Costs of the candidates of `population` (rows of `dim`) into `out`, in groups of [`LANES`]
/// (the last group padded with copies of its first candidate); with [`Pass::Bound`] their
/// tracking parts instead, and with [`Pass::Exact`] also into `open` (as long as `out`)
/// the pairs that keep that from being the cost (none: it is the cost; see [`bound_lanes`]).
#[allow(clippy::too_many_arguments)]
fn evaluate_rows(
    isa: Isa,
    core: &Core,
    s: &mut Scratch,
    pairs: &[PairCheck],
    population: &[f64],
    out: &mut [f64],
    open: &mut [u64],
    pass: Pass,
) {
    let dim = core.lo.len();
    for (g, group) in population.chunks(dim * LANES).enumerate() {
        let cands = lanes_of(group, dim);
        let n = LANES.min(out.len().saturating_sub(g * LANES));
        let [tracking, second, _, _] = dispatch(isa, core, s, &cands, pairs, pass, n <= NARROW);
        for l in 0..n {
            out[g * LANES + l] = match pass {
                Pass::Bound | Pass::Exact => tracking[l],
                // `second` is the penalty.
                _ => tracking[l] + core.params.omega * second[l],
            };
        }
        if pass == Pass::Exact {
            for l in 0..n {
                // `second` holds the open pairs.
                open[g * LANES + l] = second[l].to_bits();
            }
        }
    }
}

/// Sample every UAV's arc for one step, for all lanes, at `q dt`, `q = 1..=s_count`, into
/// `xs`/`ys` (index 0 = step start) and advance `states` to the step's end, evaluating `B`
/// samples together ([`BLOCK`], or 1 for the end alone).
#[inline(always)]
fn sample_step<const B: usize, const W: usize>(
    core: &Core,
    sc: &mut Scratch,
    step: usize,
    s_count: usize,
    dt: f64,
) {
    for i in 0..core.start.len() {
        sample_one::<B, W>(core, sc, step, s_count, dt, i);
    }
}

/// [`sample_step`] of UAV `i` alone (each UAV's arc is its own).
#[inline(always)]
fn sample_one<const B: usize, const W: usize>(
    core: &Core,
    sc: &mut Scratch,
    step: usize,
    s_count: usize,
    dt: f64,
    i: usize,
) {
    let n = core.start.len();
    let stride = core.params.samples_per_step + 1;
    let aircraft = &core.aircraft;
    let start = if step == 0 {
        &core.start_lanes[i]
    } else {
        &sc.states[i]
    };
    let u = &sc.controls[step * n + i];
    let xs = &mut sc.xs[i * stride..(i + 1) * stride];
    let ys = &mut sc.ys[i * stride..(i + 1) * stride];
    xs[0] = start.x;
    ys[0] = start.y;
    let end = if aircraft.is_paper_model() {
        // Every lane starts the first step from the same state.
        let start_sin_cos = (step == 0).then(|| core.start_sin_cos[i]);
        let (mut end, series, accel) = sample_lanes_from::<B, W>(
            aircraft,
            start,
            start_sin_cos,
            u,
            dt,
            s_count,
            &mut xs[1..],
            &mut ys[1..],
        );
        for l in 0..W {
            if series[l] {
                let s = resample_lane(
                    aircraft,
                    &start.lane(l),
                    &u.lane(l),
                    dt,
                    l,
                    &mut xs[1..=s_count],
                    &mut ys[1..=s_count],
                );
                end.set_lane(l, s);
            }
        }
        sc.accel[i] = accel;
        end
    } else {
        sc.accel[i] = [f64::INFINITY; LANES];
        let ends = lagged::sample_lanes::<W>(
            aircraft,
            &std::array::from_fn(|l| start.lane(l)),
            &std::array::from_fn(|l| u.lane(l)),
            dt,
            s_count,
            &mut xs[1..],
            &mut ys[1..],
        );
        let mut end = StateLanes::default();
        for (l, s) in ends.into_iter().enumerate() {
            end.set_lane(l, s);
        }
        end
    };
    for l in 0..W {
        sc.vmax[i][l] = start.v[l].max(end.v[l]);
    }
    // Field by field: the whole struct was a call to memcpy, per aircraft and step.
    let to = &mut sc.states[i];
    (to.v, to.psi, to.x, to.y, to.roll) = (end.v, end.psi, end.x, end.y, end.roll);
}

/// The start of an evaluation: the candidates' controls into `controls`, lane by lane, for
/// the arcs to read each UAV's as two vectors (the first step reads the start states from
/// [`Core`], splatted once per cost). Built here, long before they are read: read back at
/// once, the narrow stores that build them stall the wide loads (with an array of controls
/// built per UAV, that stall was a tenth of the lower bound's time).
#[inline(always)]
fn begin<const W: usize>(core: &Core, sc: &mut Scratch, cands: &[&[f64]; LANES]) {
    let dim = core.lo.len();
    let cands = cands.map(|c| &c[..dim]);
    for (k, u) in sc.controls.iter_mut().enumerate() {
        for l in 0..W {
            (u.thrust[l], u.roll[l]) = (cands[l][2 * k], cands[l][2 * k + 1]);
        }
    }
}

/// The roll-change terms of step `step` (for the change from the roll before it).
#[inline(always)]
fn roll_change<const W: usize>(
    core: &Core,
    cands: &[&[f64]; LANES],
    step: usize,
    tracking: &mut Lanes,
) {
    let n = core.start.len();
    let p = core.params;
    if p.roll_change_weight > 0.0 {
        for i in 0..n {
            let k = 2 * (step * n + i) + 1;
            for l in 0..W {
                let before = if step == 0 {
                    core.start[i].roll_rad
                } else {
                    cands[l][k - 2 * n]
                };
                let d = cands[l][k] - before;
                tracking[l] += p.roll_change_weight * d * d;
            }
        }
    }
}

/// The tracking terms at the end of step `step` (`states` are the step's end states).
#[inline(always)]
fn end_tracking<const W: usize>(core: &Core, sc: &Scratch, step: usize, tracking: &mut Lanes) {
    let p = core.params;
    let lead = &sc.states[core.leader];
    // The formation's frame turns with the leader's course, or with its commanded
    // course when it has one (then the leader's own weaving does not swing the slots).
    let t_end = (step + 1) as f64 * p.horizon_s;
    let mut lead_sc = [(0.0, 1.0); LANES];
    if p.slot_frame == SlotFrame::Leader {
        match p.leader_reference {
            Some(r) => lead_sc = [sin_cos(r.course_at(t_end)); LANES],
            None => {
                for l in 0..W {
                    lead_sc[l] = sin_cos(lead.psi[l]);
                }
            }
        }
    }
    for (s, slot) in sc.states[..core.members].iter().zip(&core.slots) {
        for l in 0..W {
            let (dx, dy) = p.slot_frame.offset(slot, lead_sc[l].0, lead_sc[l].1);
            let e0 = slot[0] - (s.v[l] - lead.v[l]);
            let e1 = wrap_pi(slot[1] - (s.psi[l] - lead.psi[l]));
            let e2 = dx - (s.x[l] - lead.x[l]);
            let e3 = dy - (s.y[l] - lead.y[l]);
            tracking[l] += p.q_diag[0] * e0 * e0
                + p.q_diag[1] * e1 * e1
                + p.q_diag[2] * e2 * e2
                + p.q_diag[3] * e3 * e3;
        }
    }
    if step + 1 == p.prediction_steps {
        if let Some(a) = p.approach {
            approach_terms::<W>(core, sc, &lead_sc, a, tracking);
        }
        if let Some(r) = p.rollout {
            rollout_terms::<W>(core, sc, r, tracking);
        }
    }
    if let Some(r) = p.leader_reference {
        for l in 0..W {
            let ev = lead.v[l] - r.speed_mps;
            let ec = wrap_pi(lead.psi[l] - r.course_at(t_end));
            tracking[l] += r.speed_weight * ev * ev + r.course_weight * ec * ec;
        }
    }
}

/// The approach terms ([`Approach`]) of the members at the prediction's end (`states`) into
/// `tracking`, in the formation's frame of [`end_tracking`] (`lead_sc`). Out of line, so that
/// the tracking loop of a cost without them compiles as it did (inlined into it, even unused,
/// they made the paper's solve 6 % slower); the same bits in every build, as ever.
#[inline(never)]
fn approach_terms<const W: usize>(
    core: &Core,
    sc: &Scratch,
    lead_sc: &[(f64, f64); LANES],
    a: Approach,
    tracking: &mut Lanes,
) {
    let p = &core.params;
    let lead = &sc.states[core.leader];
    for (s, slot) in sc.states[..core.members].iter().zip(&core.slots) {
        for l in 0..W {
            let (dx, dy) = p.slot_frame.offset(slot, lead_sc[l].0, lead_sc[l].1);
            let north_m = dx - (s.x[l] - lead.x[l]);
            let east_m = dy - (s.y[l] - lead.y[l]);
            tracking[l] += a.term(sin_cos(s.psi[l]), north_m, east_m);
        }
    }
}

/// The rollout's terms ([`Rollout`]) of the members at the prediction's end (`states`) into
/// `tracking`. Out of line, as [`approach_terms`]; lane by lane, with the same operations in
/// every build (so the same bits).
#[inline(never)]
fn rollout_terms<const W: usize>(core: &Core, sc: &Scratch, r: Rollout, tracking: &mut Lanes) {
    let p = &core.params;
    let h = p.horizon_s;
    let t_end = p.prediction_steps as f64 * h;
    let a = &core.aircraft;
    // The largest turn rate times speed (full bank), as the model turns.
    let turn_max = a.turn_gain * a.turn_numerator(a.roll_max_rad);
    let (floor, ceiling) = match p.speed_bounds {
        Some(b) => (b.floor_mps, b.ceiling_mps),
        None => (a.speed_min_mps, f64::INFINITY),
    };
    let lead = &sc.states[core.leader];
    // The slot's track, `t` after the prediction's end: the leader's commanded course (the
    // same in every lane), or its course at the end, held.
    let (mut held_sin, mut held_cos) = ([0.0; LANES], [0.0; LANES]);
    for l in 0..W {
        (held_sin[l], held_cos[l]) = sin_cos(lead.psi[l]);
    }
    let track = |t: f64| -> (Lanes, (Lanes, Lanes)) {
        match p.leader_reference {
            Some(rf) => {
                let c = rf.course_at(t_end + t);
                let (s, k) = sin_cos(c);
                ([c; LANES], ([s; LANES], [k; LANES]))
            }
            None => (lead.psi, (held_sin, held_cos)),
        }
    };
    let members = sc.states[..core.members].iter().zip(&core.slots);
    for (i, (s, slot)) in members.enumerate() {
        if i == core.leader {
            continue;
        }
        let (mut lx, mut ly, u) = (lead.x, lead.y, lead.v);
        let (mut x, mut y, mut v, mut psi) = (s.x, s.y, s.v, s.psi);
        let (mut course, mut now) = track(0.0);
        // Near its slot the prediction alone flies the wingman: the rollout's share is 0
        // within the radius, and 1 from twice the radius on.
        let mut share = [0.0; LANES];
        for l in 0..W {
            let (dx, dy) = p.slot_frame.offset(slot, now.0[l], now.1[l]);
            let d = (x[l] - lx[l] - dx).hypot(y[l] - ly[l] - dy);
            share[l] = ((d - r.radius_m) / r.radius_m.max(f64::MIN_POSITIVE)).clamp(0.0, 1.0);
        }
        if share[..W].iter().all(|&f| f == 0.0) {
            continue;
        }
        let mut cost = [0.0; LANES];
        for k in 1..=r.steps {
            let t = k as f64 * h;
            let (_, mid) = track(t - 0.5 * h);
            let (next, then) = track(t);
            for l in 0..W {
                // Where the wingman is from its slot's track: ahead along it and to its
                // right; the heading that steers onto it, and the speed that closes on the
                // slot in `ROLLOUT_CLOSE_S`.
                let (s0, c0) = (now.0[l], now.1[l]);
                let (dx, dy) = p.slot_frame.offset(slot, s0, c0);
                let (ex, ey) = (x[l] - lx[l] - dx, y[l] - ly[l] - dy);
                let (ahead, cross) = (ex * c0 + ey * s0, -ex * s0 + ey * c0);
                let want = course[l] - intercept(cross / r.lookahead_m);
                let rate = turn_max / v[l].max(a.speed_min_mps) * h;
                let turn = wrap_pi(want - psi[l]).clamp(-rate, rate);
                let target = (u[l] - ahead / ROLLOUT_CLOSE_S).clamp(floor, ceiling);
                let drag = a.drag_at(v[l]);
                let most = a.g_mps2 * (a.thrust_max_n - drag) / a.weight_n * h;
                let least = a.g_mps2 * (a.thrust_min_n - drag) / a.weight_n * h;
                let dv = (target - v[l]).max(least).min(most);
                let (sm, cm) = sin_cos(psi[l] + 0.5 * turn);
                let vm = v[l] + 0.5 * dv;
                x[l] += vm * h * cm;
                y[l] += vm * h * sm;
                v[l] += dv;
                psi[l] += turn;
                lx[l] += u[l] * h * mid.1[l];
                ly[l] += u[l] * h * mid.0[l];
                // The step's terms, as a predicted step's (the speed aside: the rollout's
                // own law sets it).
                let (dx, dy) = p.slot_frame.offset(slot, then.0[l], then.1[l]);
                let e1 = wrap_pi(slot[1] - (psi[l] - next[l]));
                let e2 = dx - (x[l] - lx[l]);
                let e3 = dy - (y[l] - ly[l]);
                cost[l] += p.q_diag[1] * e1 * e1 + p.q_diag[2] * e2 * e2 + p.q_diag[3] * e3 * e3;
            }
            (course, now) = (next, then);
        }
        for l in 0..W {
            tracking[l] += share[l] * cost[l];
        }
    }
}

/// The rollout's wingman closes on its slot along the track in this time, s (see [`Rollout`]).
const ROLLOUT_CLOSE_S: f64 = 5.0;

/// The rollout's intercept angle for a cross-track distance of `z` lookaheads: `z` near the
/// track, towards a right angle far from it (like `atan`, with a square root instead).
#[inline(always)]
fn intercept(z: f64) -> f64 {
    const K: f64 = 2.0 / std::f64::consts::PI;
    z / (1.0 + K * K * z * z).sqrt()
}

/// The tracking part of [`evaluate_lanes`]'s cost, the same bits, from each step's end state
/// alone: the closed form at the step's end, with the same arithmetic as its last sample,
/// instead of at every sample. The cost adds `omega` times a penalty that is never negative
/// to it, so it never exceeds the cost: a trial whose tracking is already above its target's
/// cost loses the selection, and its samples and pairs need not be computed. With `certify`
/// it also returns, per lane, the pairs whose penalty terms may be non-zero in some step (see
/// [`clear`]; all bits without `certify`, and with an infinite `omega`, whose product with
/// zero is NaN): where none are, the tracking part is the cost itself.
#[inline(always)]
fn bound_lanes<const W: usize>(
    core: &Core,
    sc: &mut Scratch,
    cands: &[&[f64]; LANES],
    pairs: &[PairCheck],
    certify: bool,
) -> (Lanes, [u64; LANES]) {
    let p = core.params;
    let dt = p.horizon_s / p.samples_per_step as f64;
    let end = p.samples_per_step as f64 * dt;
    begin::<W>(core, sc, cands);
    let mut tracking = [0.0; LANES];
    let certify = certify && p.omega.is_finite();
    let mut open = [if certify { 0 } else { u64::MAX }; LANES];
    for step in 0..p.prediction_steps {
        roll_change::<W>(core, cands, step, &mut tracking);
        // One sample at `1 * end`: the same number as the last of `samples_per_step` at `dt`.
        sample_step::<1, W>(core, sc, step, 1, end);
        end_tracking::<W>(core, sc, step, &mut tracking);
        if certify {
            clear::clear_step::<W>(core, sc, pairs, &mut open);
        }
    }
    (tracking, open)
}

/// The cost of [`LANES`] candidates, one per lane. Every lane's arithmetic is its own (no
/// value crosses lanes), so a candidate's cost does not depend on the others in its group;
/// pairs in `pairs` only (a pair left out contributes exactly nothing, see
/// [`FormationCost::reach_m`]). With `STATS` the pair distance statistics are kept.
#[inline(always)]
fn evaluate_lanes<const STATS: bool, const W: usize>(
    core: &Core,
    sc: &mut Scratch,
    cands: &[&[f64]; LANES],
    pairs: &[PairCheck],
) -> [[f64; LANES]; 4] {
    let p = core.params;
    let dt = p.horizon_s / p.samples_per_step as f64;
    begin::<W>(core, sc, cands);
    let mut tracking = [0.0; LANES];
    let mut penalty = [0.0; LANES];
    let mut min2 = [f64::INFINITY; LANES];
    let mut max2 = [0.0f64; LANES];
    for step in 0..p.prediction_steps {
        roll_change::<W>(core, cands, step, &mut tracking);
        sample_step::<BLOCK, W>(core, sc, step, p.samples_per_step, dt);
        end_tracking::<W>(core, sc, step, &mut tracking);
        if let Some(b) = p.speed_bounds {
            // Speed is monotone over a step: its worst value is at an end, and the start of
            // this step is the end of the last (or the current state, which no control
            // changes).
            for s in &sc.states[..core.members] {
                for l in 0..W {
                    let v = s.v[l];
                    let out = (b.floor_mps - v).max(0.0) + (v - b.ceiling_mps).max(0.0);
                    penalty[l] += out * p.horizon_s;
                }
            }
        }
        for pc in pairs {
            pair_terms::<STATS, W>(&p, sc, pc, step, &mut penalty, &mut min2, &mut max2);
        }
    }
    [tracking, penalty, min2, max2]
}

/// The penalty terms of pair `pc` in step `step` into `penalty` (and its distance
/// statistics into `min2`/`max2` with `STATS`), from the samples in `sc`, for
/// [`evaluate_lanes`] and [`rest::rest_lanes`].
#[inline(always)]
fn pair_terms<const STATS: bool, const W: usize>(
    p: &CostParams,
    sc: &Scratch,
    pc: &PairCheck,
    step: usize,
    penalty: &mut Lanes,
    min2: &mut Lanes,
    max2: &mut Lanes,
) {
    let stride = p.samples_per_step + 1;
    let dt = p.horizon_s / p.samples_per_step as f64;
    // The distance kept at the end of sample interval q (`d_safe_m` throughout without a
    // growth: `growth * x` is then 0, the subtraction exact and the pair's most infinite).
    let t_end = p.horizon_s * p.prediction_steps as f64;
    let t_step = p.horizon_s * step as f64;
    let keep_at = |q: usize| {
        let grown = p.d_safe_m - p.d_safe_growth_mps * (t_end - (t_step + q as f64 * dt));
        grown.min(pc.keep_max_m)
    };
    let com2 = p.d_com_m * p.d_com_m;
    let (a, b) = (pc.a, pc.b);
    let (xa, xb) = (
        &sc.xs[a * stride..][..stride],
        &sc.xs[b * stride..][..stride],
    );
    let (ya, yb) = (
        &sc.ys[a * stride..][..stride],
        &sc.ys[b * stride..][..stride],
    );
    // Squared distances at the sample instants; the start (q = 0) only bounds
    // the first interval.
    let mut start2 = [0.0; LANES];
    for l in 0..W {
        let (rx, ry) = (xa[0][l] - xb[0][l], ya[0][l] - yb[0][l]);
        start2[l] = rx * rx + ry * ry;
    }
    let mut lo2 = [f64::INFINITY; LANES];
    let mut hi2 = [0.0f64; LANES];
    for q in 1..stride {
        for l in 0..W {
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
    for l in 0..W {
        let thr = p.d_safe_m + 0.5 * (sc.vmax[a][l] + sc.vmax[b][l]) * dt;
        let lo = if start2[l] < lo2[l] {
            start2[l]
        } else {
            lo2[l]
        };
        exact[l] = pc.safe && lo < thr * thr;
        far[l] = pc.com && hi2[l] > com2;
        if STATS {
            max2[l] = if hi2[l] > max2[l] { hi2[l] } else { max2[l] };
            min2[l] = if !exact[l] && lo2[l] < min2[l] {
                lo2[l]
            } else {
                min2[l]
            };
        }
    }
    let any_far = far[..W].contains(&true);
    let any_exact = exact[..W].contains(&true);
    // Terms are added as `+ 0.0` where a lane has none: the penalty is never -0, so
    // that leaves it unchanged, and every lane's sum keeps the order of a scalar loop.
    if any_far {
        for q in 1..stride {
            for l in 0..W {
                let (rx, ry) = (xa[q][l] - xb[q][l], ya[q][l] - yb[q][l]);
                let d2 = rx * rx + ry * ry;
                let term = 2.0 * (d2.sqrt() - p.d_com_m) * dt;
                penalty[l] += if far[l] && d2 > com2 { term } else { 0.0 };
            }
        }
    }
    if any_exact {
        let mut rx0 = [0.0; LANES];
        let mut ry0 = [0.0; LANES];
        for l in 0..W {
            (rx0[l], ry0[l]) = (xa[0][l] - xb[0][l], ya[0][l] - yb[0][l]);
        }
        let mut depth = [0.0f64; LANES];
        for q in 1..stride {
            let keep = keep_at(q);
            let keep2 = keep * keep;
            for l in 0..W {
                let (rx1, ry1) = (xa[q][l] - xb[q][l], ya[q][l] - yb[q][l]);
                // Closest approach on the segment from r0 to r1.
                let (dx, dy) = (rx1 - rx0[l], ry1 - ry0[l]);
                let len2 = dx * dx + dy * dy;
                let den = if len2 > 0.0 { len2 } else { 1.0 };
                let along = (-(rx0[l] * dx + ry0[l] * dy) / den).clamp(0.0, 1.0);
                let t = if len2 > 0.0 { along } else { 1.0 };
                let (cx, cy) = (rx0[l] + t * dx, ry0[l] + t * dy);
                let c2 = cx * cx + cy * cy;
                if STATS {
                    min2[l] = if exact[l] { min2[l].min(c2) } else { min2[l] };
                }
                let inside = keep - c2.sqrt();
                let hit = exact[l] && c2 < keep2;
                penalty[l] += if hit { 2.0 * inside * dt } else { 0.0 };
                depth[l] = if hit && inside > depth[l] {
                    inside
                } else {
                    depth[l]
                };
                (rx0[l], ry0[l]) = (rx1, ry1);
            }
        }
        if p.closest_weight_s > 0.0 {
            for l in 0..W {
                penalty[l] += 2.0 * depth[l] * p.closest_weight_s;
            }
        }
    }
}

/// A thread's working memory (a poisoned lock only means a panic elsewhere mid-evaluation;
/// the scratch is overwritten before it is read).
fn scratch(m: &mut Own) -> &mut Scratch {
    m.0.get_mut().unwrap_or_else(|e| e.into_inner())
}

impl FormationCost {
    fn pairs(&self) -> &[PairCheck] {
        if self.prune {
            &self.core.pruned
        } else {
            &self.core.all_pairs
        }
    }
}

impl SharedCost for FormationCost {
    fn cost_rows(&self, worker: usize, rows: &[f64], out: &mut [f64]) {
        let mut s = self.scratch[worker]
            .0
            .lock()
            .unwrap_or_else(|e| e.into_inner());
        evaluate_rows(
            self.isa,
            &self.core,
            &mut s,
            self.pairs(),
            rows,
            out,
            &mut [],
            Pass::Cost,
        );
    }

    /// The tracking part of each cost (the paper's aircraft model only): every term but the
    /// penalty, which is never negative and weighs `omega >= 0`, so never above the cost. It
    /// is the cost where the penalty is certainly zero (see [`clear`]); elsewhere `open`
    /// holds the pairs whose terms may not be.
    fn lower_bounds(
        &self,
        worker: usize,
        rows: &[f64],
        out: &mut [f64],
        open: Option<&mut [u64]>,
    ) -> bool {
        let p = &self.core.params;
        if !(self.core.aircraft.is_paper_model() && p.omega >= 0.0 && p.horizon_s > 0.0) {
            return false;
        }
        let mut s = self.scratch[worker]
            .0
            .lock()
            .unwrap_or_else(|e| e.into_inner());
        let (isa, core, pairs) = (self.isa, &self.core, self.pairs());
        match open {
            Some(o) => evaluate_rows(isa, core, &mut s, pairs, rows, out, o, Pass::Exact),
            None => evaluate_rows(isa, core, &mut s, pairs, rows, out, &mut [], Pass::Bound),
        }
        true
    }

    /// The bound plus the penalty of the open pairs alone (see the module `rest`).
    fn costs_after_bounds(
        &self,
        worker: usize,
        rows: &[f64],
        bounds: &[f64],
        open: &[u64],
        out: &mut [f64],
    ) {
        let mut s = self.scratch[worker]
            .0
            .lock()
            .unwrap_or_else(|e| e.into_inner());
        let (isa, core, pairs) = (self.isa, &self.core, self.pairs());
        rest::rest_rows(isa, core, &mut s, pairs, rows, bounds, open, out);
    }
}

impl Problem for FormationCost {
    fn bounds(&self) -> (&[f64], &[f64]) {
        (&self.core.lo, &self.core.hi)
    }

    /// With [`CostParams::threads`] > 1, DE/rand/1/bin runs every generation on that many
    /// threads, each with its own scratch; the same bits as one.
    fn shared(&self) -> Option<(&dyn SharedCost, usize)> {
        Some((self, self.scratch.len()))
    }

    fn cost(&mut self, x: &[f64]) -> f64 {
        self.breakdown(x).total
    }

    /// Candidates in groups of [`LANES`], one per SIMD lane; with [`CostParams::threads`] > 1
    /// this thread and the workers take groups in turn from a shared counter until none is
    /// left (a worker the OS has not scheduled holds up nobody). A candidate's cost is the same
    /// bits whichever thread or lane computes it.
    fn cost_population(&mut self, population: &[f64], out: &mut [f64]) {
        let core = &self.core;
        let isa = self.isa;
        let pairs = if self.prune {
            &core.pruned
        } else {
            &core.all_pairs
        };
        let dim = core.lo.len();
        let groups = out.len().div_ceil(LANES);
        let tasks = self.scratch.len().min(groups).max(1);
        let pool = self.pool.as_ref().filter(|_| tasks > 1);
        let Some(pool) = pool else {
            evaluate_rows(
                isa,
                core,
                scratch(&mut self.scratch[0]),
                pairs,
                population,
                out,
                &mut [],
                Pass::Cost,
            );
            return;
        };
        if self.results.len() < out.len() {
            self.results.resize_with(out.len(), || AtomicU64::new(0));
        }
        let results = &self.results[..out.len()];
        let next = AtomicUsize::new(0);
        let work = |s: &mut Scratch| loop {
            let g = next.fetch_add(1, Ordering::Relaxed);
            if g >= groups {
                break;
            }
            let rows = &population[(g * LANES * dim).min(population.len())..]
                [..(LANES * dim).min(population.len().saturating_sub(g * LANES * dim))];
            let k = LANES.min(out.len() - g * LANES);
            let mut costs = [0.0; LANES];
            evaluate_rows(
                isa,
                core,
                s,
                pairs,
                rows,
                &mut costs[..k],
                &mut [],
                Pass::Cost,
            );
            for (r, c) in results[g * LANES..][..k].iter().zip(&costs) {
                r.store(c.to_bits(), Ordering::Relaxed);
            }
        };
        let work = &work;
        let Some((first, rest)) = self.scratch.split_first_mut() else {
            return;
        };
        pool.in_place_scope(|scope| {
            for s in rest.iter_mut().take(tasks - 1) {
                scope.spawn(move |_| work(scratch(s)));
            }
            work(scratch(first));
        });
        // The scope has waited for every worker: their stores are visible here.
        for (o, r) in out.iter_mut().zip(results) {
            *o = f64::from_bits(r.load(Ordering::Relaxed));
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
        head_on_weighed(lateral, 0.0)
    }

    /// [`head_on`] with the closest approach weighed at `w` s.
    fn head_on_weighed(lateral: f64, w: f64) -> (FormationCost, Vec<f64>) {
        let start = vec![
            State::new(60.0, 0.0, -27.0, 0.0),
            State::new(60.0, PI, 27.0, lateral),
        ];
        let slots = vec![[0.0; 4], [0.0, PI, 54.0, lateral]];
        // They end 66 m apart: keep Dcom out of the way.
        let p = CostParams {
            d_com_m: 1000.0,
            closest_weight_s: w,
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

    /// The closest-approach term adds `2 w (Dsafe - closest)` per step on top of the integral:
    /// here the head-on pass at 2 m, between samples, in the first and only step.
    #[test]
    fn the_closest_approach_is_weighed_on_top_of_the_integral() {
        let (mut plain, x) = head_on(2.0);
        let integral = plain.breakdown(&x).penalty_integral;
        assert!((integral - 2.0 * 3.0 * 0.1).abs() < 1e-9, "{integral}");
        let (mut weighed, _) = head_on_weighed(2.0, 4.0);
        let b = weighed.breakdown(&x);
        assert!((b.min_pair_m - 2.0).abs() < 1e-6, "{b:?}");
        let want = integral + 2.0 * 4.0 * (5.0 - 2.0);
        assert!((b.penalty_integral - want).abs() < 1e-9, "{b:?}");
    }

    /// The paper's integral prices a brief pass at 1 m below a second side by side at 4 m;
    /// with the closest approach weighed at 1 s the pass costs more.
    #[test]
    fn weighed_closest_approaches_make_a_deep_pass_cost_more_than_a_shallow_shadow() {
        let penalty = |start: Vec<State>, w: f64| {
            let slots = vec![[0.0; 4]; 2];
            let p = CostParams {
                d_com_m: 1000.0,
                closest_weight_s: w,
                ..params()
            };
            let mut c = FormationCost::new(AircraftParams::default(), p, start, slots, 0);
            c.breakdown(&[2000.0, 0.0, 2000.0, 0.0]).penalty_integral
        };
        let pass = || {
            vec![
                State::new(60.0, 0.0, -27.0, 0.0),
                State::new(60.0, PI, 27.0, 1.0),
            ]
        };
        let shadow = || {
            vec![
                State::new(60.0, 0.0, 0.0, 0.0),
                State::new(60.0, 0.0, 0.0, 4.0),
            ]
        };
        assert!(penalty(pass(), 0.0) < penalty(shadow(), 0.0));
        assert!(penalty(pass(), 1.0) > penalty(shadow(), 1.0));
    }

    /// With a growth of 2 m/s the 10 m kept at the end of a 2 s prediction is 6 m at its
    /// start: two aircraft side by side 8 m apart are inside it only in the second half.
    #[test]
    fn the_distance_kept_grows_along_the_prediction() {
        let penalty = |growth: f64| {
            let start = vec![
                State::new(60.0, 0.0, 0.0, 0.0),
                State::new(60.0, 0.0, 0.0, 8.0),
            ];
            let p = CostParams {
                d_safe_m: 10.0,
                d_safe_growth_mps: growth,
                d_com_m: 1000.0,
                ..CostParams::paper(1.0, 2, 10, [1.0; 4], 1e10, 5.0, 50.0)
            };
            // Slots far apart: the growth is not stopped by them.
            let slots = vec![[0.0; 4], [0.0, 0.0, 0.0, 100.0]];
            let mut c = FormationCost::new(AircraftParams::default(), p, start, slots, 0);
            let trim = [2000.0, 0.0, 2000.0, 0.0];
            c.breakdown(&[trim, trim].concat()).penalty_integral
        };
        // 2 m inside for 2 s, both orderings.
        assert!((penalty(0.0) - 2.0 * 2.0 * 2.0).abs() < 1e-9);
        // Inside by 2 t - 2 at the end t of each 0.1 s interval past 1 s: 0.2, 0.4, .. 2.0.
        let want: f64 = (1..=10).map(|q| 2.0 * 0.2 * q as f64 * 0.1).sum();
        assert!(
            (penalty(2.0) - want).abs() < 1e-9,
            "{} {want}",
            penalty(2.0)
        );
    }

    /// The same growth, 6 m at the start to 10 m at the end, for two members whose slots
    /// are `apart` m apart (4 m of slack): it stops at `apart - 4`, and never below 6 m. From
    /// an obstacle it grows all the way, whatever the slots.
    #[test]
    fn the_distance_kept_grows_no_further_than_the_slots_less_the_slack() {
        let penalty_at = |lateral: f64, apart: f64, obstacle: bool| {
            let start = vec![
                State::new(60.0, 0.0, 0.0, 0.0),
                State::new(60.0, 0.0, 0.0, lateral),
            ];
            let p = CostParams {
                d_safe_m: 10.0,
                d_safe_growth_mps: 2.0,
                d_safe_growth_slack_m: 4.0,
                d_com_m: 1000.0,
                ..CostParams::paper(1.0, 2, 10, [1.0; 4], 1e10, 5.0, 50.0)
            };
            let slots = vec![[0.0; 4], [0.0, 0.0, 0.0, apart]];
            let c = FormationCost::new(AircraftParams::default(), p, start, slots, 0);
            let trim = Control::new(2000.0, 0.0);
            let mut c = if obstacle {
                c.with_obstacle_plans(1, &[vec![trim; 2]])
            } else {
                c
            };
            let u = [2000.0, 0.0, 2000.0, 0.0];
            c.breakdown(&[u, u].concat()).penalty_integral
        };
        let penalty = |apart: f64, obstacle: bool| penalty_at(8.0, apart, obstacle);
        // Slots 11 m apart: at most 7 m kept, and the two are 8 m apart.
        assert_eq!(penalty(11.0, false), 0.0);
        // Slots 3 m apart: 6 m kept throughout (not -1 m): two planes 5 m apart are 1 m
        // inside it for the whole 2 s.
        assert_eq!(penalty(3.0, false), 0.0);
        let got = penalty_at(5.0, 3.0, false);
        assert!((got - 2.0 * 1.0 * 2.0).abs() < 1e-9, "{got}");
        // Slots 13 m apart: 9 m at most, reached at 1.5 s; inside by 2 t - 2 from 1 s, then
        // by 1 m: 0.2, 0.4, .. 1.0 and five times 1.0, twice, over 0.1 s each.
        let want = (0.2 + 0.4 + 0.6 + 0.8 + 1.0 + 5.0) * 2.0 * 0.1;
        let got = penalty(13.0, false);
        assert!((got - want).abs() < 1e-9, "{got} {want}");
        // From an obstacle: as without the slots (the test above).
        let full: f64 = (1..=10).map(|q| 2.0 * 0.2 * q as f64 * 0.1).sum();
        let got = penalty(11.0, true);
        assert!((got - full).abs() < 1e-9, "{got} {full}");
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
    fn comm_modes_choose_the_pairs_held_within_dcom() {
        // Three abreast 30 m apart, the leader in the middle: only the outer pair (60 m) is
        // beyond Dcom = 50 m.
        let start: Vec<State> = (0..3)
            .map(|i| State::new(2.0, 0.0, 0.0, 30.0 * i as f64))
            .collect();
        let slots = vec![[0.0, 0.0, 0.0, -30.0], [0.0; 4], [0.0, 0.0, 0.0, 30.0]];
        let x = [2000.0, 0.0, 2000.0, 0.0, 2000.0, 0.0];
        let penalty = |comm, neighbours: &[(usize, usize)]| {
            let p = CostParams { comm, ..params() };
            let mut cost = FormationCost::with_neighbours(
                AircraftParams::default(),
                p,
                start.clone(),
                slots.clone(),
                1,
                neighbours,
            );
            cost.breakdown(&x).penalty_integral
        };
        // 10 m beyond Dcom for the whole second, both orderings.
        assert!((penalty(CommMode::AllPairs, &[]) - 20.0).abs() < 1e-6);
        assert_eq!(penalty(CommMode::Leader, &[]), 0.0);
        assert_eq!(
            penalty(CommMode::Graph, &[]),
            0.0,
            "the tree is the two 30 m links"
        );
        assert!((penalty(CommMode::Graph, &[(0, 2)]) - 20.0).abs() < 1e-6);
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

    /// The approach term: an aircraft beyond the radius from its slot adds `weight (d - r)
    /// (1 - cos a)` at the prediction's end (from the end states, not the first step's), and
    /// nothing within the radius.
    #[test]
    fn the_approach_term_prices_a_far_wingman_pointing_away_from_its_slot() {
        let p = AircraftParams::default();
        let approach = Approach {
            weight_per_m: 3.0,
            radius_m: 50.0,
        };
        // The leader flies North; the wingman's slot is 100 m behind it. Two steps.
        let leader = State::new(2.0, 0.0, 0.0, 0.0);
        let slots = vec![[0.0; 4], [0.0, 0.0, -100.0, 0.0]];
        // Wings level: each keeps its course.
        let u = Control::new(2500.0, 0.0);
        let row = [2500.0, 0.0, 2500.0, 0.0, 2500.0, 0.0, 2500.0, 0.0];
        let tracking = |wingman: State| {
            let base = CostParams::paper(1.0, 2, 10, [1.0; 4], 1e10, 5.0, 1000.0);
            let with = CostParams {
                approach: Some(approach),
                ..base
            };
            let start = vec![leader, wingman];
            let t = [base, with].map(|params| {
                FormationCost::new(p, params, start.clone(), slots.clone(), 0)
                    .breakdown(&row)
                    .tracking
            });
            (t[0], t[1])
        };
        let mut terms = Vec::new();
        for psi in [0.0, 0.5 * PI, PI] {
            // 300 m behind its slot, 30 m to the side.
            let wingman = State::new(2.0, psi, -400.0, 30.0);
            let (without, with) = tracking(wingman);
            let (mut l, mut f) = (leader, wingman);
            for _ in 0..2 {
                (l, f) = (p.propagate(&l, &u, 1.0), p.propagate(&f, &u, 1.0));
            }
            let (north, east) = (l.x_m - 100.0 - f.x_m, l.y_m - f.y_m);
            let d = north.hypot(east);
            let cos_a = (f.psi_rad.cos() * north + f.psi_rad.sin() * east) / d;
            let want = 3.0 * (d - 50.0) * (1.0 - cos_a);
            let got = with - without;
            assert!(
                (got - want).abs() < 1e-9 * want.max(1.0),
                "psi {psi}: {got} vs {want}"
            );
            terms.push(got);
        }
        // Pointing at its slot (about), across, away: about 0, w (d - r), 2 w (d - r).
        assert!(
            terms[0] < 30.0 && terms[1] > 600.0 && terms[2] > 1400.0,
            "{terms:?}"
        );
        // Within the radius the cost is the same bits, pointing away or not.
        let (without, with) = tracking(State::new(2.0, PI, -130.0, 0.0));
        assert_eq!(without.to_bits(), with.to_bits());
    }

    /// A wingman within the rollout's radius of its slot at the prediction's end has no
    /// rollout ([`Rollout`]): the cost is the same bits with it and without, whatever its
    /// heading.
    #[test]
    fn the_rollout_leaves_a_wingman_near_its_slot_alone() {
        let p = AircraftParams::default();
        let base = CostParams::paper(1.0, 2, 10, [1.0; 4], 1e10, 5.0, 1000.0);
        let with = CostParams {
            rollout: Some(Rollout {
                steps: 20,
                lookahead_m: 100.0,
                radius_m: 60.0,
            }),
            ..base
        };
        let slots = vec![[0.0; 4], [0.0, 0.0, -100.0, 0.0]];
        let row = [2000.0, 0.0, 2000.0, 0.0, 2000.0, 0.0, 2000.0, 0.0];
        for psi in [0.0, 0.5 * PI, PI] {
            // North at 20 m/s, the slot 100 m behind; after two steps straight on the wingman
            // is 40 m beside it.
            let (sin, cos) = psi.sin_cos();
            let start = vec![
                State::new(20.0, 0.0, 0.0, 0.0),
                State::new(20.0, psi, -60.0 - 40.0 * cos, 40.0 - 40.0 * sin),
            ];
            let [without, with] = [base, with].map(|params| {
                FormationCost::new(p, params, start.clone(), slots.clone(), 0)
                    .breakdown(&row)
                    .tracking
            });
            assert_eq!(without.to_bits(), with.to_bits(), "psi {psi}");
        }
    }

    /// The rollout's terms are the guidance law's flight from the prediction's end, step by
    /// step as [`Rollout`] says, here flown again in plain scalar code, and its share by the
    /// distance from the slot: a wingman behind and beside its slot, one flying at it head-on
    /// from ahead of it (both beyond twice the radius), and one between the radius and twice
    /// it.
    #[test]
    fn the_rollout_flies_the_guidance_law_from_the_predictions_end() {
        let p = AircraftParams::default();
        let r = Rollout {
            steps: 20,
            lookahead_m: 100.0,
            radius_m: 60.0,
        };
        let base = CostParams::paper(1.0, 2, 10, [1.0, 3.0, 1.0, 1.0], 1e10, 5.0, 1000.0);
        let with = CostParams {
            rollout: Some(r),
            ..base
        };
        let slots = vec![[0.0; 4], [0.0, 0.0, -100.0, 0.0]];
        let u = Control::new(2000.0, 0.0);
        let row = [2000.0, 0.0, 2000.0, 0.0, 2000.0, 0.0, 2000.0, 0.0];
        for wingman in [
            State::new(20.0, 0.3, -260.0, 70.0),
            State::new(20.0, PI, 100.0, 30.0),
            State::new(20.0, 0.0, -160.0, 60.0),
        ] {
            let start = vec![State::new(20.0, 0.0, 0.0, 0.0), wingman];
            let [without, with] = [base, with].map(|params| {
                FormationCost::new(p, params, start.clone(), slots.clone(), 0)
                    .breakdown(&row)
                    .tracking
            });
            // The prediction's end: two steps, wings level, thrust against drag.
            let (mut l, mut f) = (start[0], wingman);
            for _ in 0..2 {
                (l, f) = (p.propagate(&l, &u, 1.0), p.propagate(&f, &u, 1.0));
            }
            let d = (f.x_m - (l.x_m - 100.0)).hypot(f.y_m - l.y_m);
            let share = ((d - r.radius_m) / r.radius_m).clamp(0.0, 1.0);
            // The slot flies North at the leader's speed; the wingman turns onto its track.
            let (mut want_cost, mut v) = (0.0, f.v_mps);
            for _ in 0..r.steps {
                let (ahead, cross) = (f.x_m - (l.x_m - 100.0), f.y_m - l.y_m);
                let z = cross / r.lookahead_m;
                let want = -z / (1.0 + (2.0 * z / PI).powi(2)).sqrt();
                let rate = p.g_mps2 * p.roll_max_rad.sin() / v.max(p.speed_min_mps);
                let dpsi = wrap_pi(want - f.psi_rad).clamp(-rate, rate);
                let target = (l.v_mps - ahead / 5.0).max(p.speed_min_mps);
                let dv = (target - v).clamp(-p.g_mps2 * 0.2, p.g_mps2 * 0.4);
                let (vm, psi) = (v + 0.5 * dv, f.psi_rad + 0.5 * dpsi);
                f.x_m += vm * psi.cos();
                f.y_m += vm * psi.sin();
                f.psi_rad += dpsi;
                v += dv;
                l.x_m += l.v_mps;
                let e = [wrap_pi(f.psi_rad), l.x_m - 100.0 - f.x_m, l.y_m - f.y_m];
                want_cost += 3.0 * e[0] * e[0] + e[1] * e[1] + e[2] * e[2];
            }
            let (got, want_cost) = (with - without, share * want_cost);
            assert!(
                share > 0.0 && (got - want_cost).abs() < 1e-6 * want_cost,
                "{wingman:?}: {got} vs {want_cost} (share {share})"
            );
        }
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

#[cfg(test)]
mod simd_tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn random_candidate(
        rng: &mut impl Rng,
        dim: usize,
        thrust_max: f64,
        roll_max: f64,
    ) -> Vec<f64> {
        (0..dim)
            .map(|d| {
                if d % 2 == 0 {
                    rng.random_range(0.0..thrust_max)
                } else {
                    rng.random_range(-roll_max..roll_max)
                }
            })
            .collect()
    }

    fn bits(v: &[f64]) -> Vec<u64> {
        v.iter().map(|x| x.to_bits()).collect()
    }

    /// The baseline, AVX2 and AVX-512 builds of the cost give the same bits (the same fused
    /// multiply-adds, no reassociation), so a seed means the same plan on any x86-64 CPU; a
    /// candidate's cost does not depend on which lane of a group holds it; and the narrow
    /// group of [`NARROW`] lanes gives its lanes' bits.
    #[test]
    fn avx2_and_baseline_paths_agree_bit_for_bit() {
        let isas = Isa::available();
        eprintln!("builds on this CPU: {isas:?}");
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
        let lagged = AircraftParams {
            roll_tau_s: 0.3,
            ..AircraftParams::default()
        };
        // From case 50 on with the approach term (every wingman beyond its radius here) and
        // the rollout.
        let approach = CostParams {
            approach: Some(Approach {
                weight_per_m: 7.0,
                radius_m: 2.0,
            }),
            rollout: Some(Rollout {
                steps: 6,
                lookahead_m: 15.0,
                radius_m: 3.0,
            }),
            ..params
        };
        // The paper's model, then the lagged one (fewer: it integrates).
        let mut cost = FormationCost::new(AircraftParams::default(), params, start, slots, 2);
        for case in 0..120 {
            if case == 50 || case == 100 {
                cost = FormationCost::new(
                    if case == 50 {
                        AircraftParams::default()
                    } else {
                        lagged
                    },
                    approach,
                    cost.core.start.clone(),
                    cost.core.slots.clone(),
                    2,
                );
            }
            let cands: Vec<Vec<f64>> = (0..LANES)
                .map(|_| random_candidate(&mut rng, 20, 6000.0, 1.0))
                .collect();
            let refs: [&[f64]; LANES] = std::array::from_fn(|l| cands[l].as_slice());
            let mut reversed = refs;
            reversed.reverse();
            for pass in [Pass::Cost, Pass::Stats, Pass::Bound, Pass::Exact] {
                let run = |isa, refs: &[&[f64]; LANES], cost: &mut FormationCost, narrow| {
                    dispatch(
                        isa,
                        &cost.core,
                        scratch(&mut cost.scratch[0]),
                        refs,
                        &cost.core.all_pairs,
                        pass,
                        narrow,
                    )
                };
                let base = run(Isa::Baseline, &refs, &mut cost, false);
                let parts = match pass {
                    Pass::Cost => 2,
                    Pass::Stats => 4,
                    Pass::Bound => 1,
                    // The tracking part, and where the penalty is certainly zero.
                    Pass::Exact => 2,
                    // Not run here: it needs its pairs' UAVs (see `rest`'s test).
                    Pass::Rest => 0,
                };
                for &isa in &isas {
                    let wide = run(isa, &refs, &mut cost, false);
                    let back = run(isa, &reversed, &mut cost, false);
                    // After a full group, so that its lanes beyond the narrow ones are left
                    // as that group's.
                    let narrow = run(isa, &refs, &mut cost, true);
                    for k in 0..parts {
                        for l in 0..NARROW {
                            assert_eq!(
                                base[k][l].to_bits(),
                                narrow[k][l].to_bits(),
                                "{isa:?} part {k} lane {l} narrow"
                            );
                        }
                        for l in 0..LANES {
                            assert_eq!(
                                base[k][l].to_bits(),
                                wide[k][l].to_bits(),
                                "{isa:?} part {k} lane {l}"
                            );
                            assert_eq!(
                                base[k][l].to_bits(),
                                back[k][LANES - 1 - l].to_bits(),
                                "{isa:?} part {k} lane {l} reversed"
                            );
                        }
                    }
                }
            }
        }
    }

    /// The lower bound is the cost's tracking part, bit for bit, so never above the cost:
    /// with the speed floor met mid-step, a reference course and speed for the leader, roll
    /// changes weighed, the approach term, the rollout, several steps, an obstacle, and in every
    /// build. Only the paper's model has one.
    #[test]
    fn the_lower_bound_is_the_tracking_part_bit_for_bit() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        for (k, (start, slots, leader)) in fleets().into_iter().enumerate() {
            let n = start.len();
            let mut params =
                CostParams::paper(1.0, 1 + k % 3, 10, [1.0, 3.0, 1.0, 1.0], 1e6, 5.0, 50.0);
            params.roll_change_weight = if k == 1 { 40.0 } else { 0.0 };
            params.approach = (k != 1).then_some(Approach {
                weight_per_m: 5.0,
                radius_m: 3.0,
            });
            params.rollout = (k != 0).then_some(Rollout {
                steps: 4,
                lookahead_m: 20.0,
                radius_m: 5.0,
            });
            if k == 2 {
                params.slot_frame = SlotFrame::Leader;
                params.leader_reference = Some(LeaderReference {
                    speed_mps: 4.0,
                    course_rad: 0.2,
                    course_rate_rad_s: 0.05,
                    course_turn_left_rad: 0.3,
                    turn_in_s: 0.5,
                    speed_weight: 10.0,
                    course_weight: 100.0,
                    roll_max_rad: 0.5,
                });
            }
            let mut all = start.clone();
            all.push(State::new(3.0, 1.0, 10.0, 10.0));
            let mut all_slots = slots.clone();
            all_slots.push([0.0; 4]);
            let mut cost =
                FormationCost::new(AircraftParams::default(), params, all, all_slots, leader)
                    .with_obstacles(n, &[Control::new(1000.0, 0.3)]);
            let dim = cost.bounds().0.len();
            let rows: Vec<f64> = (0..3 * LANES + 3)
                .flat_map(|_| random_candidate(&mut rng, dim, 6000.0, 1.0))
                .collect();
            let count = rows.len() / dim;
            for isa in Isa::available() {
                cost.set_isa(isa);
                let mut bounds = vec![0.0; count];
                let mut open = vec![0; count];
                assert!(cost.lower_bounds(0, &rows, &mut bounds, Some(&mut open)));
                for ((row, b), &o) in rows.chunks_exact(dim).zip(&bounds).zip(&open) {
                    let parts = cost.breakdown(row);
                    assert_eq!(b.to_bits(), parts.tracking.to_bits(), "fleet {k}, {isa:?}");
                    assert!(*b <= parts.total);
                    if o == 0 {
                        assert_eq!(b.to_bits(), parts.total.to_bits(), "fleet {k}, {isa:?}");
                    }
                }
            }
        }
        let lagged = AircraftParams {
            roll_tau_s: 0.3,
            ..AircraftParams::default()
        };
        let cost = FormationCost::new(
            lagged,
            CostParams::paper(1.0, 1, 10, [1.0; 4], 1e6, 5.0, 50.0),
            vec![State::new(2.0, 0.0, 0.0, 0.0); 2],
            vec![[0.0; 4]; 2],
            0,
        );
        assert!(
            !cost.lower_bounds(0, &[0.0; 4], &mut [0.0], None),
            "no bound for the lagged model"
        );
    }

    /// Fleets for the pruning and threading tests: (start, slots, leader).
    fn fleets() -> Vec<(Vec<State>, Vec<[f64; 4]>, usize)> {
        let mut out = Vec::new();
        // The paper's experiment 1: line abreast, 10 m apart.
        let line: Vec<State> = (0..5)
            .map(|i| State::new(2.0, 0.0, 0.0, 20.0 - 10.0 * i as f64))
            .collect();
        let v = vec![
            [0.0, 0.0, -20.0, 20.0],
            [0.0, 0.0, -10.0, 10.0],
            [0.0; 4],
            [0.0, 0.0, -10.0, -10.0],
            [0.0, 0.0, -20.0, -20.0],
        ];
        out.push((line, v, 2));
        // 20 aircraft spread over a 5 x 4 grid 12 m apart, flying at 8 m/s.
        let grid: Vec<State> = (0..20)
            .map(|i| State::new(8.0, 0.3, 12.0 * (i / 4) as f64, 12.0 * (i % 4) as f64))
            .collect();
        let slots: Vec<[f64; 4]> = (0..20)
            .map(|i| [0.0, 0.0, -6.0 * i as f64, 6.0 * i as f64])
            .collect();
        out.push((grid, slots, 0));
        // Two tight groups 300 m apart (most pairs beyond Dcom), head-on.
        let mut two: Vec<State> = (0..4)
            .map(|i| State::new(5.0, 0.0, 0.0, 6.0 * i as f64))
            .collect();
        two.extend(
            (0..4).map(|i| State::new(5.0, std::f64::consts::PI, 300.0, 6.0 * i as f64 + 3.0)),
        );
        out.push((two, vec![[0.0; 4]; 8], 3));
        out
    }

    /// An obstacle keeps Dsafe from the others but has no slot, no Dcom pull and no speed
    /// terms: moving it far away changes no cost, bringing it close adds the Dsafe penalty.
    #[test]
    fn obstacles_only_keep_dsafe() {
        let params = CostParams::paper(1.0, 1, 10, [1.0; 4], 1e10, 5.0, 50.0);
        let a = AircraftParams::default();
        let members = vec![
            State::new(2.0, 0.0, 0.0, 0.0),
            State::new(2.0, 0.0, 0.0, 20.0),
        ];
        let slots = vec![[0.0; 4], [0.0, 0.0, 0.0, 20.0]];
        let with = |o: State| {
            let mut st = members.clone();
            st.push(o);
            let mut sl = slots.clone();
            sl.push([0.0; 4]);
            FormationCost::new(a, params, st, sl, 0).with_obstacles(2, &[Control::new(0.0, 0.0)])
        };
        let trim = Control::new(a.trim_thrust_n(), 0.0);
        let x = FormationCost::encode(&[vec![trim, trim, trim]]);
        let far = with(State::new(2.0, 0.0, 500.0, 500.0)).cost(&x);
        let farther = with(State::new(2.0, 0.0, -900.0, 900.0)).cost(&x);
        assert_eq!(far, farther, "no Dcom or slot term for an obstacle");
        let fixed = with(State::new(2.0, 0.0, 500.0, 500.0));
        let (lo, hi) = fixed.bounds();
        assert_eq!(
            (lo[4], hi[4], lo[5], hi[5]),
            (0.0, 0.0, 0.0, 0.0),
            "no freedom"
        );
        let close = with(State::new(2.0, 0.0, 2.0, 0.0)).cost(&x);
        assert!(
            close > far + 1e9,
            "Dsafe from the obstacle: {close} vs {far}"
        );
        assert_eq!(with(State::new(2.0, 0.0, 500.0, 500.0)).pair_counts().1, 3);
    }

    /// An obstacle's plan is fixed step by step (its last control from there on), its thrust
    /// within the aircraft's range and its roll as given, even beyond our roll limit.
    #[test]
    fn an_obstacle_flies_its_plan_step_by_step() {
        let params = CostParams::paper(1.0, 3, 10, [1.0; 4], 1e10, 5.0, 50.0);
        let a = AircraftParams::default();
        let st = vec![
            State::new(2.0, 0.0, 0.0, 0.0),
            State::new(2.0, 0.0, 0.0, 20.0),
        ];
        let fleet = || FormationCost::new(a, params, st.clone(), vec![[0.0; 4]; 2], 0);
        let (u0, u1) = (Control::new(1e9, 0.2), Control::new(0.0, -1.3));
        assert!(1.3 > a.roll_max_rad);
        let planned = fleet().with_obstacle_plans(1, &[vec![u0, u1]]);
        let (lo, hi) = planned.bounds();
        // Obstacle 1's (thrust, roll) in step j is at 2 (2 j + 1).
        let at = |j: usize| (lo[4 * j + 2], hi[4 * j + 2], lo[4 * j + 3], hi[4 * j + 3]);
        let t_max = a.thrust_max_n;
        assert_eq!(at(0), (t_max, t_max, 0.2, 0.2));
        assert_eq!(at(1), (0.0, 0.0, -1.3, -1.3));
        assert_eq!(at(2), at(1), "the last control from there on");
        let constant = fleet().with_obstacles(1, &[u1]);
        let (lo_c, hi_c) = constant.bounds();
        for j in 0..3 {
            assert_eq!((lo_c[4 * j + 3], hi_c[4 * j + 3]), (-1.3, -1.3));
        }
    }

    #[test]
    fn a_shadow_keeps_the_others_clear_but_not_its_own_vehicle() {
        let params = CostParams::paper(1.0, 1, 10, [1.0; 4], 1e10, 5.0, 50.0);
        let a = AircraftParams::default();
        let trim = Control::new(a.trim_thrust_n(), 0.0);
        // Members 0 and 1 at (0, y0) and (0, y1), 20 m apart; an obstacle at (0, 0), maybe a
        // member's shadow (where it goes if it stopped hearing us).
        let cost = |y0: f64, y1: f64, shadows: &[Option<usize>]| {
            let st = vec![
                State::new(2.0, 0.0, 0.0, y0),
                State::new(2.0, 0.0, 0.0, y1),
                State::new(2.0, 0.0, 0.0, 0.0),
            ];
            let sl = vec![[0.0; 4], [0.0, 0.0, 0.0, y1 - y0], [0.0; 4]];
            let x = FormationCost::encode(&[vec![trim, trim, trim]]);
            FormationCost::new(a, params, st, sl, 0)
                .with_obstacles(2, &[trim])
                .with_shadows(shadows)
                .cost(&x)
        };
        assert!(cost(0.0, 20.0, &[None]) > 1e9, "an obstacle on member 0");
        assert!(cost(0.0, 20.0, &[Some(0)]) < 1.0, "its own shadow");
        assert!(cost(0.0, 20.0, &[Some(1)]) > 1e9, "member 1's shadow");
        assert!(
            cost(-18.0, 2.0, &[Some(0)]) > 1e9,
            "member 0's shadow, 2 m from member 1"
        );
        assert!(cost(-18.0, 8.0, &[Some(0)]) < 1.0, "8 m from it");
    }

    #[test]
    fn pruned_and_unpruned_costs_are_equal() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        // The paper's aircraft, and the lagged model with quadratic drag (whose reach assumes
        // no drag at all).
        let lagged = AircraftParams {
            drag: crate::model::DragLaw::Quadratic,
            drag_ref_speed_mps: 4.0,
            roll_tau_s: 0.3,
            roll_rate_max_rad_s: 1.0,
            turn_law: crate::model::TurnLaw::Tan,
            ..AircraftParams::default()
        };
        for aircraft in [AircraftParams::default(), lagged] {
            for (f, (start, slots, leader)) in fleets().into_iter().enumerate() {
                for (p, comm) in [
                    (1, CommMode::AllPairs),
                    (3, CommMode::Leader),
                    (2, CommMode::Graph),
                ] {
                    let params = CostParams {
                        comm,
                        ..CostParams::paper(1.0, p, 10, [1.0; 4], 1e10, 5.0, 50.0)
                    };
                    let mut cost =
                        FormationCost::new(aircraft, params, start.clone(), slots.clone(), leader);
                    // The last aircraft an obstacle (when it is not the leader) in one case.
                    let n = start.len();
                    if p == 2 && leader + 1 < n {
                        cost = cost.with_obstacles(n - 1, &[Control::new(3000.0, 0.2)]);
                    }
                    let (kept, all) = cost.pair_counts();
                    eprintln!("fleet {f}, p = {p}, {comm:?}: {kept} of {all} pairs checked");
                    let dim = cost.bounds().0.len();
                    let count = 61;
                    let pop: Vec<f64> = (0..count)
                        .flat_map(|_| random_candidate(&mut rng, dim, 6000.0, 1.04))
                        .collect();
                    let (mut pruned, mut full) = (vec![0.0; count], vec![0.0; count]);
                    cost.cost_population(&pop, &mut pruned);
                    cost.set_pruning(false);
                    cost.cost_population(&pop, &mut full);
                    assert_eq!(
                        bits(&pruned),
                        bits(&full),
                        "fleet {f} p {p} {comm:?} {:?}",
                        aircraft.drag
                    );
                    // Candidates that do collide are among them, so the test sees Dsafe terms.
                    if f == 0 && aircraft.is_paper_model() {
                        assert!(
                            full.iter().any(|c| *c > 1e9),
                            "fleet {f}: some candidate collides"
                        );
                    }
                }
            }
        }
        // A spread fleet checks few pairs: a 10 x 10 grid 40 m apart can close no pair to
        // Dsafe within a horizon; with `leader` only the leader's pairs that may get beyond
        // Dcom remain (all but its two 40 m neighbours), with `graph` none (its tree's edges
        // are 40 m long and cannot stretch past 50 m in one second).
        let grid: Vec<State> = (0..100)
            .map(|i| State::new(2.0, 0.0, 40.0 * (i / 10) as f64, 40.0 * (i % 10) as f64))
            .collect();
        for (comm, kept) in [(CommMode::Leader, 97), (CommMode::Graph, 0)] {
            let params = CostParams {
                comm,
                ..CostParams::paper(1.0, 1, 10, [1.0; 4], 1e10, 5.0, 50.0)
            };
            let cost = FormationCost::new(
                AircraftParams::default(),
                params,
                grid.clone(),
                vec![[0.0; 4]; 100],
                0,
            );
            assert_eq!(cost.pair_counts(), (kept, 4950), "{comm:?}");
        }
    }

    #[test]
    fn one_and_two_threads_give_the_same_costs() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(12);
        for (start, slots, leader) in fleets() {
            let costs = |threads: usize, pop: &[f64], count: usize| {
                let params = CostParams {
                    threads,
                    ..CostParams::paper(1.0, 2, 10, [1.0; 4], 1e10, 5.0, 50.0)
                };
                let mut cost = FormationCost::new(
                    AircraftParams::default(),
                    params,
                    start.clone(),
                    slots.clone(),
                    leader,
                );
                let mut out = vec![0.0; count];
                cost.cost_population(pop, &mut out);
                out
            };
            let dim = 4 * start.len();
            for count in [1, 7, 8, 9, 100] {
                let pop: Vec<f64> = (0..count)
                    .flat_map(|_| random_candidate(&mut rng, dim, 6000.0, 1.04))
                    .collect();
                let one = costs(1, &pop, count);
                assert_eq!(
                    bits(&one),
                    bits(&costs(2, &pop, count)),
                    "{count} candidates"
                );
                assert_eq!(
                    bits(&one),
                    bits(&costs(3, &pop, count)),
                    "{count} candidates"
                );
            }
        }
    }

    /// Whole horizons planned with 1 and 2 threads (three horizons, warm-started, p = 2 on
    /// the paper's experiment 1) are the same plans, bit for bit.
    #[test]
    fn one_and_two_threads_give_identical_plans() {
        let text = include_str!("../configs/paper_exp1.toml");
        let cfg = crate::config::PlanConfig::from_toml(text, "paper_exp1.toml").expect("config");
        let mut ctl = cfg.controller_config();
        ctl.controller.prediction_steps = 2;
        ctl.solver.generations = 30;
        let run = |threads: usize| {
            let mut ctl = ctl.clone();
            ctl.solver.threads = threads;
            let params = ctl.planner_params().expect("params");
            let aircraft = params.aircraft;
            let mut planner = crate::rhc::Planner::new(params, 5);
            let ids: Vec<usize> = (0..5).collect();
            let mut states: Vec<State> = cfg
                .fleet
                .initial_states
                .iter()
                .map(|a| State::from_array(*a))
                .collect();
            let mut plans = Vec::new();
            for _ in 0..3 {
                let plan = planner
                    .solve(&ids, &states, &cfg.fleet.slots, 2, &mut || false)
                    .expect("solve");
                states = states
                    .iter()
                    .zip(&plan.controls[0])
                    .map(|(s, u)| aircraft.propagate(s, u, 1.0))
                    .collect();
                plans.push(plan);
            }
            plans
        };
        let one = run(1);
        let two = run(2);
        for (a, b) in one.iter().zip(&two) {
            assert_eq!(a.best_fitness.to_bits(), b.best_fitness.to_bits());
            assert_eq!(bits(&a.history), bits(&b.history));
            assert_eq!(a.controls, b.controls);
        }
    }
}
