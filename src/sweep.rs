//! Per-vehicle decomposition of one horizon's problem (block-coordinate descent, Gauss-Seidel
//! order): after the whole-fleet DE, each aircraft's own `2 p` controls are optimized in turn
//! by a small DE against the others' current plan, the leader first, for `sweeps` rounds.
//!
//! Each block is solved on a [`FormationCost`] of only the aircraft whose terms can change
//! with that aircraft's controls: itself, the leader (every slot is relative to it), and every
//! aircraft that could come within the solver's Dsafe of it or farther than Dcom from it during
//! the prediction (start distance against both aircraft's largest travel, with the largest
//! acceleration `g thrust_max / weight`). The other aircraft's terms do not depend on the
//! block, so the block's cost differs from the whole cost by a constant: a block step that
//! lowers one lowers the other. The leader's block is the whole fleet. The result is checked
//! with the whole cost and kept only if it is no worse.
//!
//! It is not a different cost, and not used unless configured (`[solver] sweeps`, default 0).
//! Its evaluations are added to the plan's count, though each is of a smaller problem than the
//! whole fleet's (except the leader's block).

use rand::Rng;

use crate::comm::CommMode;
use crate::cost::{CostParams, FormationCost};
use crate::de::{self, DeError, DeParams, Problem};
use crate::model::{AircraftParams, Control, State};

/// How the decomposition runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SweepParams {
    /// Rounds over every aircraft.
    pub sweeps: usize,
    /// The DE of one aircraft's block (its population, generations and variant).
    pub de: DeParams,
}

/// What the whole problem has besides states and slots: the communication neighbours (by
/// index) and the obstacles, the last `obstacles.len()` aircraft, each flying its controls
/// step by step ([`FormationCost::with_obstacle_plans`]), and which of them are members'
/// shadows (by index; see [`FormationCost::with_shadows`]).
#[derive(Debug, Clone, Copy, Default)]
pub struct Fleet<'a> {
    pub neighbours: &'a [(usize, usize)],
    pub obstacles: &'a [Vec<Control>],
    pub shadows: &'a [Option<usize>],
}

impl Fleet<'_> {
    /// The whole problem's cost over `states` and `slots`.
    fn cost(
        &self,
        aircraft: AircraftParams,
        cost: CostParams,
        states: Vec<State>,
        slots: Vec<[f64; 4]>,
        leader: usize,
    ) -> FormationCost {
        let n = states.len();
        let whole =
            FormationCost::with_neighbours(aircraft, cost, states, slots, leader, self.neighbours);
        if self.obstacles.is_empty() {
            whole
        } else {
            whole
                .with_obstacle_plans(n - self.obstacles.len(), self.obstacles)
                .with_shadows(self.shadows)
        }
    }
}

/// What [`refine`] did.
#[derive(Debug, Clone, PartialEq)]
pub struct Refined {
    pub best: Vec<f64>,
    pub best_cost: f64,
    /// Evaluations of block problems (each of at most the whole fleet).
    pub evaluations: usize,
    /// `should_stop` said stop before every block was done.
    pub stopped: bool,
}

/// One aircraft's controls free, every other coordinate of the subset fixed at `base`.
struct Block {
    inner: FormationCost,
    base: Vec<f64>,
    /// Positions in the subset's candidate of the free coordinates.
    free: Vec<usize>,
    lo: Vec<f64>,
    hi: Vec<f64>,
    rows: Vec<f64>,
}

impl Block {
    /// Aircraft `v`'s block of the whole-fleet candidate `cur`, `None` if its controls are all
    /// fixed by the bounds.
    #[allow(clippy::too_many_arguments)]
    fn new(
        aircraft: &AircraftParams,
        cost: &CostParams,
        states: &[State],
        slots: &[[f64; 4]],
        leader: usize,
        fleet: &Fleet,
        reaches: &[f64],
        cur: &[f64],
        v: usize,
    ) -> Option<Self> {
        let n = states.len();
        let p = cost.prediction_steps;
        // With the graph constraint the pairs held within Dcom depend on the whole fleet's
        // positions, so every aircraft's block is the whole fleet.
        let subset: Vec<usize> = if v == leader || cost.comm == CommMode::Graph {
            (0..n).collect()
        } else {
            (0..n)
                .filter(|&j| {
                    if j == v || j == leader {
                        return true;
                    }
                    let d = (states[j].x_m - states[v].x_m).hypot(states[j].y_m - states[v].y_m);
                    let r = reaches[j] + reaches[v];
                    d - r < cost.d_safe_m || d + r > cost.d_com_m
                })
                .collect()
        };
        let m = subset.len();
        let at = |i: usize| subset.iter().position(|&j| j == i).unwrap_or(0);
        let (sub_leader, vi) = (at(leader), at(v));
        let mut base = vec![0.0; 2 * m * p];
        for j in 0..p {
            for (k, &i) in subset.iter().enumerate() {
                base[2 * (j * m + k)] = cur[2 * (j * n + i)];
                base[2 * (j * m + k) + 1] = cur[2 * (j * n + i) + 1];
            }
        }
        let inner = if m == n {
            fleet.cost(*aircraft, *cost, states.to_vec(), slots.to_vec(), leader)
        } else {
            // The subset keeps index order, so its obstacles are its last aircraft too.
            let members = n - fleet.obstacles.len();
            let sub_fixed: Vec<Vec<Control>> = subset
                .iter()
                .filter(|&&i| i >= members)
                .map(|&i| fleet.obstacles[i - members].clone())
                .collect();
            let sub_shadows: Vec<Option<usize>> = subset
                .iter()
                .filter(|&&i| i >= members)
                .map(|&i| {
                    let m = fleet.shadows.get(i - members).copied().flatten()?;
                    subset.iter().position(|&j| j == m)
                })
                .collect();
            Fleet {
                neighbours: &[],
                obstacles: &sub_fixed,
                shadows: &sub_shadows,
            }
            .cost(
                *aircraft,
                *cost,
                subset.iter().map(|&i| states[i]).collect(),
                subset.iter().map(|&i| slots[i]).collect(),
                sub_leader,
            )
        };
        let free: Vec<usize> = (0..p)
            .flat_map(|j| [2 * (j * m + vi), 2 * (j * m + vi) + 1])
            .collect();
        let (blo, bhi) = inner.bounds();
        let lo: Vec<f64> = free.iter().map(|&f| blo[f]).collect();
        let hi: Vec<f64> = free.iter().map(|&f| bhi[f]).collect();
        if lo.iter().zip(&hi).all(|(l, h)| l == h) {
            return None;
        }
        Some(Self {
            inner,
            base,
            free,
            lo,
            hi,
            rows: Vec::new(),
        })
    }
}

impl Problem for Block {
    fn bounds(&self) -> (&[f64], &[f64]) {
        (&self.lo, &self.hi)
    }
    fn cost(&mut self, x: &[f64]) -> f64 {
        let mut out = [0.0];
        self.cost_population(x, &mut out);
        out[0]
    }
    fn cost_population(&mut self, population: &[f64], out: &mut [f64]) {
        let k = self.free.len();
        let dim = self.base.len();
        self.rows.clear();
        for row in population.chunks_exact(k) {
            let at = self.rows.len();
            self.rows.extend_from_slice(&self.base);
            for (&f, &v) in self.free.iter().zip(row) {
                self.rows[at + f] = v;
            }
        }
        debug_assert_eq!(self.rows.len(), out.len() * dim);
        self.inner.cost_population(&self.rows, out);
    }
}

/// Refine the whole-fleet candidate `x` (cost `x_cost`) aircraft by aircraft.
#[allow(clippy::too_many_arguments)]
pub fn refine<R: Rng + ?Sized>(
    aircraft: AircraftParams,
    cost: CostParams,
    states: &[State],
    slots: &[[f64; 4]],
    leader: usize,
    fleet: &Fleet,
    x: &[f64],
    x_cost: f64,
    params: &SweepParams,
    rng: &mut R,
    should_stop: &mut dyn FnMut() -> bool,
) -> Result<Refined, DeError> {
    let n = states.len();
    let p = cost.prediction_steps;
    let reaches: Vec<f64> = states
        .iter()
        .map(|s| FormationCost::reach_m(&aircraft, &cost, s))
        .collect();
    let mut cur = x.to_vec();
    let mut evaluations = 0;
    let mut stopped = false;
    let members = n - fleet.obstacles.len();
    let order: Vec<usize> = std::iter::once(leader)
        .chain((0..members).filter(|&i| i != leader))
        .collect();
    'sweeps: for _ in 0..params.sweeps {
        for &v in &order {
            if should_stop() {
                stopped = true;
                break 'sweeps;
            }
            let Some(mut block) = Block::new(
                &aircraft, &cost, states, slots, leader, fleet, &reaches, &cur, v,
            ) else {
                continue; // nothing to choose (a leader that flies on its own)
            };
            let seed: Vec<f64> = block.free.iter().map(|&f| block.base[f]).collect();
            let r = de::minimize(&params.de, &mut block, rng, &[seed], &mut || false)?;
            evaluations += r.evaluations;
            for j in 0..p {
                cur[2 * (j * n + v)] = r.best[2 * j];
                cur[2 * (j * n + v) + 1] = r.best[2 * j + 1];
            }
        }
    }
    let mut whole = fleet.cost(aircraft, cost, states.to_vec(), slots.to_vec(), leader);
    let c = whole.cost(&cur);
    evaluations += 1;
    Ok(if c <= x_cost {
        Refined {
            best: cur,
            best_cost: c,
            evaluations,
            stopped,
        }
    } else {
        Refined {
            best: x.to_vec(),
            best_cost: x_cost,
            evaluations,
            stopped,
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Prediction steps of the tests' problem.
    const P: usize = 1;

    /// Seven aircraft in a line 8 m apart (so neighbours interact), Dcom tight enough that the
    /// ends can break it, random slots and controls.
    fn setup(rng: &mut ChaCha8Rng) -> (CostParams, Vec<State>, Vec<[f64; 4]>, Vec<f64>) {
        let cost = CostParams::paper(1.0, P, 10, [1.0; 4], 1e3, 5.0, 55.0);
        let states: Vec<State> = (0..7)
            .map(|i| State::new(3.0, 0.1 * i as f64, 0.0, 8.0 * i as f64))
            .collect();
        let slots: Vec<[f64; 4]> = (0..7)
            .map(|i| [0.0, 0.0, -3.0 * i as f64, 8.0 * i as f64 - 24.0])
            .collect();
        let x: Vec<f64> = (0..2 * 7 * P)
            .map(|d| {
                if d % 2 == 0 {
                    rng.random_range(0.0..6000.0)
                } else {
                    rng.random_range(-1.0..1.0)
                }
            })
            .collect();
        (cost, states, slots, x)
    }

    /// With the graph constraint the Dcom pairs depend on every position, so no aircraft is
    /// left out of a block (a smaller block would build a different spanning tree).
    #[test]
    fn graph_comm_blocks_are_the_whole_fleet() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let a = AircraftParams::default();
        let (mut cost, states, slots, x) = setup(&mut rng);
        cost.comm = CommMode::Graph;
        let reaches: Vec<f64> = states
            .iter()
            .map(|s| FormationCost::reach_m(&a, &cost, s))
            .collect();
        for v in 0..states.len() {
            let block = Block::new(
                &a,
                &cost,
                &states,
                &slots,
                3,
                &Fleet::default(),
                &reaches,
                &x,
                v,
            )
            .expect("free controls");
            assert_eq!(block.base.len(), x.len(), "aircraft {v}");
        }
    }

    /// A block's cost differs from the whole fleet's by the same constant for every choice of
    /// that aircraft's controls: the aircraft left out cannot be affected by it.
    #[test]
    fn a_block_is_the_whole_cost_up_to_a_constant() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let a = AircraftParams::default();
        let (cost, states, slots, x) = setup(&mut rng);
        let leader = 3;
        let reaches: Vec<f64> = states
            .iter()
            .map(|s| FormationCost::reach_m(&a, &cost, s))
            .collect();
        let mut whole = FormationCost::new(a, cost, states.clone(), slots.clone(), leader);
        for v in 0..7 {
            let mut block = Block::new(
                &a,
                &cost,
                &states,
                &slots,
                leader,
                &Fleet::default(),
                &reaches,
                &x,
                v,
            )
            .expect("free controls");
            if v != leader {
                assert!(block.base.len() < x.len(), "aircraft {v}: some left out");
            }
            let mut offset = None;
            for _ in 0..20 {
                let u: Vec<f64> = (0..2 * P)
                    .map(|d| {
                        if d % 2 == 0 {
                            rng.random_range(0.0..6000.0)
                        } else {
                            rng.random_range(-1.0..1.0)
                        }
                    })
                    .collect();
                let mut full = x.clone();
                for j in 0..P {
                    full[2 * (j * 7 + v)] = u[2 * j];
                    full[2 * (j * 7 + v) + 1] = u[2 * j + 1];
                }
                let d = whole.cost(&full) - block.cost(&u);
                let o = *offset.get_or_insert(d);
                assert!(
                    (d - o).abs() <= 1e-7 * whole.cost(&full).abs().max(1.0),
                    "aircraft {v}: offset {d} vs {o}"
                );
            }
        }
    }

    #[test]
    fn refine_is_never_worse_and_improves_a_random_plan() {
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        let a = AircraftParams::default();
        let (cost, states, slots, x) = setup(&mut rng);
        let mut whole = FormationCost::new(a, cost, states.clone(), slots.clone(), 3);
        let c0 = whole.cost(&x);
        let params = SweepParams {
            sweeps: 2,
            de: DeParams::new(12, 0.9, 0.5, 20).expect("params"),
        };
        let r = refine(
            a,
            cost,
            &states,
            &slots,
            3,
            &Fleet::default(),
            &x,
            c0,
            &params,
            &mut rng,
            &mut || false,
        )
        .expect("refines");
        assert!(r.best_cost < 0.5 * c0, "{} vs {c0}", r.best_cost);
        assert_eq!(whole.cost(&r.best), r.best_cost);
        assert!(!r.stopped && r.evaluations > 0);
        // Claimed cost far below anything reachable: the candidate comes back unchanged.
        let r = refine(
            a,
            cost,
            &states,
            &slots,
            3,
            &Fleet::default(),
            &x,
            -1.0,
            &params,
            &mut rng,
            &mut || false,
        )
        .expect("refines");
        assert_eq!((r.best, r.best_cost), (x.clone(), -1.0));
        // A stop before the first block keeps the candidate.
        let r = refine(
            a,
            cost,
            &states,
            &slots,
            3,
            &Fleet::default(),
            &x,
            c0,
            &params,
            &mut rng,
            &mut || true,
        )
        .expect("refines");
        assert!(r.stopped);
        assert_eq!(r.best, x);
    }
}
