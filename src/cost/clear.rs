//! When a candidate's penalty is certainly zero, from each step's start and end states alone
//! (what the lower bound computes anyway): then every penalty term of
//! [`super::evaluate_lanes`] is `+ 0.0`, the lower bound is the cost bit for bit, and the
//! candidate needs neither samples nor pair distances. Where it does, the same proof, pair by
//! pair, says which pairs' terms are zero, and only the others are computed (`super::rest`).
//! This is not a cost of its own; it only says which terms cannot be anything but zero.
//!
//! Why it holds. Over a step an aircraft of the paper's model accelerates at `a` along its
//! track (0 once at the speed floor) and at `c` across it (it turns at `psi' = c / v`), so its
//! acceleration is at most `A = sqrt(a^2 + c^2)`. Its deviation from the chord between its
//! start and its end vanishes at both ends and has a second derivative of at most `A`, so it
//! is at most `A T^2 / 8` over a step of `T` seconds. A pair's relative track then stays within
//! the sum of the two aircraft's margins of the relative chord, and so does every sample and
//! every straight segment between two samples (each of its points is a weighted mean of two
//! samples, within that margin of the same mean of two points of the chord). So:
//! - if the relative chord keeps Dsafe plus that margin from the origin, no sampled closest
//!   approach is below Dsafe;
//! - if both its ends are within Dcom minus the margin, no sample is beyond Dcom;
//! - the speed terms are zero when every step's end speed (speed is monotone over a step) is
//!   within the bounds, exactly as the cost computes them.
//!
//! The margin is widened by a small allowance for the rounding of the samples, as the pairs'
//! pruning is ([`super::pairs`]).

use super::{Core, PairCheck, Scratch};
use crate::model::lanes::{Lanes, LANES};

/// The bit of a set of open pairs that stands for pair `k` of the cost's pairs: its own below
/// 63, the last for every pair from 63 on.
#[inline(always)]
pub(super) fn pair_bit(k: usize) -> u64 {
    1 << k.min(63)
}

/// Mark in `open` (per lane, a set of pair bits, see [`pair_bit`]) the pairs whose terms in
/// this step may be non-zero, and every bit of a lane whose speed terms may be. `sc` holds the
/// step's start (sample 0) and end (sample 1) positions in `xs`/`ys`, the end states in
/// `states` and each aircraft's acceleration bound in `accel`; `pairs` are the cost's. A lane
/// left 0 has a penalty of zero; any other lane's terms are zero for the pairs it has no bit
/// of (selects between integers, not branches: a lane loop of them is what the compiler packs
/// into vectors).
#[inline(always)]
pub(super) fn clear_step<const W: usize>(
    core: &Core,
    sc: &Scratch,
    pairs: &[PairCheck],
    open: &mut [u64; LANES],
) {
    let p = core.params;
    let stride = p.samples_per_step + 1;
    let t2 = p.horizon_s * p.horizon_s / 8.0;
    if let Some(b) = p.speed_bounds {
        for s in &sc.states[..core.members] {
            for l in 0..W {
                let within = (s.v[l] >= b.floor_mps) & (s.v[l] <= b.ceiling_mps);
                open[l] |= if within { 0 } else { u64::MAX };
            }
        }
    }
    for (k, pc) in pairs.iter().enumerate() {
        let bit = pair_bit(k);
        let (a, b) = (pc.a * stride, pc.b * stride);
        let (xa, xb, ya, yb) = (&sc.xs[a..], &sc.xs[b..], &sc.ys[a..], &sc.ys[b..]);
        let (acc_a, acc_b): (&Lanes, &Lanes) = (&sc.accel[pc.a], &sc.accel[pc.b]);
        for l in 0..W {
            let margin = (acc_a[l] + acc_b[l]) * t2 * (1.0 + 1e-9) + 1e-6;
            let (x0, y0) = (xa[0][l] - xb[0][l], ya[0][l] - yb[0][l]);
            let (x1, y1) = (xa[1][l] - xb[1][l], ya[1][l] - yb[1][l]);
            let (n0, n1) = (x0 * x0 + y0 * y0, x1 * x1 + y1 * y1);
            // Dsafe: the chord from r0 to r1 keeps `reach` from the origin: both ends do, and
            // so does the foot of the perpendicular when it falls inside the chord.
            let (dx, dy) = (x1 - x0, y1 - y0);
            let len2 = dx * dx + dy * dy;
            let along = -(x0 * dx + y0 * dy);
            let cross = x0 * dy - y0 * dx;
            let reach = p.d_safe_m + margin;
            let r2 = reach * reach;
            // (`&` and `|`, not `&&` and `||`: branches would keep the loop from vectors.)
            let inside = (along > 0.0) & (along < len2);
            let safe = (n0 >= r2) & (n1 >= r2) & (!inside | (cross * cross >= r2 * len2));
            // Dcom: both ends within Dcom by the margin (the farthest point of the chord is
            // an end).
            let within = p.d_com_m - margin;
            let w2 = within * within;
            let com = (within > 0.0) & (n0 <= w2) & (n1 <= w2);
            let ok = (!pc.safe | safe) & (!pc.com | com);
            open[l] |= if ok { 0 } else { bit };
        }
    }
}

#[cfg(test)]
pub(super) mod tests {
    use crate::cost::{CostParams, FormationCost, Isa, SpeedBounds};
    use crate::de::{Problem, SharedCost};
    use crate::model::{AircraftParams, Control, State};
    use rand::{Rng, SeedableRng};

    /// Random fleets of 2 to 6 aircraft packed so that pairs pass near Dsafe and near Dcom,
    /// one or three steps, speed bounds and an obstacle in some, each with 40 candidates from
    /// the whole box (rows of the cost's dimension).
    pub(in crate::cost) fn packed_fleets(seed: u64) -> Vec<(FormationCost, Vec<f64>)> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let aircraft = AircraftParams::default();
        let mut fleets = Vec::new();
        for fleet in 0..600 {
            let n = rng.random_range(2..=6);
            let side = rng.random_range(8.0..40.0);
            let mut start: Vec<State> = (0..n)
                .map(|_| {
                    State::new(
                        rng.random_range(0.5..10.0),
                        rng.random_range(-4.0..4.0),
                        rng.random_range(0.0..side),
                        rng.random_range(0.0..side),
                    )
                })
                .collect();
            let steps = if fleet % 4 == 3 { 3 } else { 1 };
            let d_com_m = if fleet % 2 == 0 { 50.0 } else { 25.0 };
            if fleet % 2 == 1 {
                // A pair just within Dcom, fast enough for their arcs to bulge by a metre.
                let (d, angle) = (
                    d_com_m - rng.random_range(0.0..3.0),
                    rng.random_range(0.0..6.3),
                );
                let s0 = start[0];
                start[1].x_m = s0.x_m + d * f64::cos(angle);
                start[1].y_m = s0.y_m + d * f64::sin(angle);
                start[1].v_mps = rng.random_range(5.0..12.0);
                start.truncate(if fleet % 4 == 1 { 2 } else { n });
            }
            let n = start.len();
            let mut params = CostParams::paper(1.0, steps, 10, [1.0; 4], 1e10, 5.0, d_com_m);
            if fleet % 5 == 1 {
                params.speed_bounds = Some(SpeedBounds {
                    floor_mps: 1.0,
                    ceiling_mps: 8.0,
                });
            }
            if fleet % 7 == 4 {
                params.closest_weight_s = 2.5;
            }
            let slots = vec![[0.0; 4]; n];
            let mut cost = FormationCost::new(aircraft, params, start, slots, 0);
            if fleet % 3 == 2 {
                cost = cost.with_obstacles(n - 1, &[Control::new(3000.0, 0.4)]);
            }
            let (lo, hi) = cost.bounds();
            let (lo, hi) = (lo.to_vec(), hi.to_vec());
            let rows: Vec<f64> = (0..40)
                .flat_map(|_| {
                    lo.iter()
                        .zip(&hi)
                        .map(|(&a, &b)| if a < b { rng.random_range(a..b) } else { a })
                        .collect::<Vec<_>>()
                })
                .collect();
            fleets.push((cost, rows));
        }
        fleets
    }

    /// Wherever the bound says the penalty is zero, the cost's penalty is zero and the bound
    /// is the cost, bit for bit, in the fleets of [`packed_fleets`] and every build. The
    /// certificate is not idle either: it holds for candidates whose closest approach is
    /// within a metre of Dsafe, or whose farthest pair is within a metre of Dcom.
    #[test]
    fn a_penalty_certified_zero_is_zero() {
        let (mut certified, mut penalized, mut close, mut far) = (0, 0, 0, 0);
        for (fleet, (mut cost, rows)) in packed_fleets(21).into_iter().enumerate() {
            let params = cost.core.params;
            let dim = cost.bounds().0.len();
            let count = rows.len() / dim;
            for isa in Isa::available() {
                cost.set_isa(isa);
                let (mut bounds, mut open) = (vec![0.0; count], vec![0; count]);
                assert!(cost.lower_bounds(0, &rows, &mut bounds, Some(&mut open)));
                for ((row, b), &o) in rows.chunks_exact(dim).zip(&bounds).zip(&open) {
                    let parts = cost.breakdown(row);
                    if o != 0 {
                        penalized += (parts.penalty_integral > 0.0) as usize;
                        continue;
                    }
                    certified += 1;
                    assert_eq!(parts.penalty_integral, 0.0, "fleet {fleet} {isa:?}");
                    assert_eq!(b.to_bits(), parts.total.to_bits(), "fleet {fleet} {isa:?}");
                    close += (parts.min_pair_m < params.d_safe_m + 1.0) as usize;
                    far += (parts.max_pair_m > params.d_com_m - 1.0) as usize;
                }
            }
        }
        eprintln!(
            "{certified} certified ({close} within 1 m of Dsafe, {far} of Dcom), {penalized} \
             penalized"
        );
        assert!(certified > 1000 && close > 20 && far > 20 && penalized > 1000);
    }
}
