//! The cost of candidates whose lower bound left some pairs open, from what the bound did not
//! already compute: the bound is the cost's tracking part bit for bit, and [`super::clear`]
//! proved every other pair's terms `+ 0.0`, so the cost is the bound plus `omega` times the
//! penalty of the open pairs alone. Only the UAVs in those pairs are sampled (each UAV's arc is
//! its own), and the penalty sums the same terms in the same order as the whole cost, so it is
//! the same bits. This is not a second cost: it only skips what is known to add nothing.
//!
//! A group of candidates is computed together, so it samples the UAVs of the pairs any of them
//! left open. A candidate whose speed terms may be non-zero (or that the bound did not prove
//! anything of) has every bit set, and its group is costed whole.

use super::clear::pair_bit;
use super::{
    begin, dispatch, evaluate_rows, lanes_of, pair_terms, sample_one, Core, Isa, PairCheck, Pass,
    Scratch, BLOCK, LANES, NARROW,
};

/// Costs of `rows` (of `core.lo.len()`, as many as `out`) into `out`, given each one's lower
/// bound `bounds` and open pairs `open` of `pairs` (from [`Pass::Exact`]), in groups of
/// [`LANES`] as [`evaluate_rows`] does, in the build `isa`.
#[allow(clippy::too_many_arguments)]
pub(super) fn rest_rows(
    isa: Isa,
    core: &Core,
    s: &mut Scratch,
    pairs: &[PairCheck],
    rows: &[f64],
    bounds: &[f64],
    open: &[u64],
    out: &mut [f64],
) {
    let dim = core.lo.len();
    let omega = core.params.omega;
    let mut chosen = std::mem::take(&mut s.rest_pairs);
    for (g, group) in rows.chunks(dim * LANES).enumerate() {
        let n = LANES.min(out.len().saturating_sub(g * LANES));
        let (out, bounds) = (&mut out[g * LANES..][..n], &bounds[g * LANES..][..n]);
        let union = open[g * LANES..][..n].iter().fold(0, |a, &b| a | b);
        if union == u64::MAX {
            evaluate_rows(isa, core, s, pairs, group, out, &mut [], Pass::Cost);
            continue;
        }
        chosen.clear();
        for (k, pc) in pairs.iter().enumerate() {
            if union & pair_bit(k) != 0 {
                chosen.push(*pc);
                for i in [pc.a, pc.b] {
                    if !s.seen[i] {
                        s.seen[i] = true;
                        s.involved.push(i);
                    }
                }
            }
        }
        let cands = lanes_of(group, dim);
        let [_, penalty, _, _] = dispatch(isa, core, s, &cands, &chosen, Pass::Rest, n <= NARROW);
        for l in 0..n {
            out[l] = bounds[l] + omega * penalty[l];
        }
        for &i in &s.involved {
            s.seen[i] = false;
        }
        s.involved.clear();
    }
    s.rest_pairs = chosen;
}

/// The penalty of `pairs` (per lane, in the second place; the others are 0), sampling only
/// the UAVs in `sc.involved`, with the arithmetic of [`super::evaluate_lanes`].
#[inline(always)]
pub(super) fn rest_lanes<const W: usize>(
    core: &Core,
    sc: &mut Scratch,
    cands: &[&[f64]; LANES],
    pairs: &[PairCheck],
) -> [[f64; LANES]; 4] {
    let p = core.params;
    let dt = p.horizon_s / p.samples_per_step as f64;
    begin::<W>(core, sc, cands);
    let mut penalty = [0.0; LANES];
    let (mut min2, mut max2) = ([0.0; LANES], [0.0; LANES]);
    for step in 0..p.prediction_steps {
        for j in 0..sc.involved.len() {
            let i = sc.involved[j];
            sample_one::<BLOCK, W>(core, sc, step, p.samples_per_step, dt, i);
        }
        for pc in pairs {
            pair_terms::<false, W>(&p, sc, pc, step, &mut penalty, &mut min2, &mut max2);
        }
    }
    [[0.0; LANES], penalty, [0.0; LANES], [0.0; LANES]]
}

#[cfg(test)]
mod tests {
    use crate::cost::clear::tests::packed_fleets;
    use crate::cost::Isa;
    use crate::de::{Problem, SharedCost};

    /// A cost after its bound is the cost, bit for bit, in the fleets of the certificate's
    /// test and every build: the trials the bound did not prove, in groups of eight and of
    /// four or fewer, with the penalty of some pairs only. Not idle: many of those groups
    /// leave pairs out, and many of their candidates are penalized.
    #[test]
    fn a_cost_after_its_bound_is_the_cost() {
        let (mut partial, mut penalized, mut rows_checked) = (0, 0, 0);
        for (fleet, (mut cost, rows)) in packed_fleets(22).into_iter().enumerate() {
            let dim = cost.bounds().0.len();
            let pairs = cost.pairs().len();
            for isa in Isa::available() {
                cost.set_isa(isa);
                let count = rows.len() / dim;
                let (mut bounds, mut open) = (vec![0.0; count], vec![0; count]);
                assert!(cost.lower_bounds(0, &rows, &mut bounds, Some(&mut open)));
                // The rows the bound left open, as the DE would cost them; then in groups of
                // at most four (the narrow build).
                let left: Vec<usize> = (0..count).filter(|&k| open[k] != 0).collect();
                for size in [8, 3] {
                    for group in left.chunks(size) {
                        let rows: Vec<f64> = group
                            .iter()
                            .flat_map(|&k| rows[k * dim..][..dim].iter().copied())
                            .collect();
                        let b: Vec<f64> = group.iter().map(|&k| bounds[k]).collect();
                        let o: Vec<u64> = group.iter().map(|&k| open[k]).collect();
                        let (mut after, mut whole) =
                            (vec![0.0; group.len()], vec![0.0; group.len()]);
                        cost.costs_after_bounds(0, &rows, &b, &o, &mut after);
                        cost.cost_rows(0, &rows, &mut whole);
                        for (l, (a, w)) in after.iter().zip(&whole).enumerate() {
                            assert_eq!(a.to_bits(), w.to_bits(), "fleet {fleet} {isa:?} lane {l}");
                            penalized += (*a > b[l]) as usize;
                        }
                        let union = o.iter().fold(0, |a, &b| a | b);
                        partial +=
                            (union != u64::MAX && union.count_ones() < pairs as u32) as usize;
                        rows_checked += group.len();
                    }
                }
            }
        }
        eprintln!("{rows_checked} rows, {partial} groups of some pairs, {penalized} penalized");
        assert!(partial > 500 && penalized > 1000, "{partial} {penalized}");
    }
}
