//! Named formation shapes an operator can fly (`v`, `line_abreast`, `column`, `echelon_left`,
//! `echelon_right`, `diamond`), turned into slots `[dv, dpsi, forward, right]` relative to the
//! leader, and the check that a formation is flyable with the configured Dsafe and Dcom before
//! any vehicle is commanded. Pure: no I/O, no config parsing (see [`crate::mission`]).
//!
//! Position 0 is the leader; the others fill positions 1, 2, ... in order. In a `v` and a
//! `line_abreast` odd positions go right and even ones left, one rank further out every two.
//!
//! [`Assignment::Optimal`] instead gives the wingmen the slots that minimise the sum of squared
//! distances from where they are to where they go (the leader keeps its own), solved exactly
//! by the Hungarian algorithm ([`assign`], O(n^3)), and then uncrossed: while two wingmen's
//! straight paths to their slots cross, they swap slots. Least squares alone can tie a
//! crossing with a side-by-side move, and the V to echelon change of five aircraft is such a
//! tie (the left arm's two wingmen either slide across together or swap across each other);
//! a real flight that swapped came within 3.6 m. Each swap shortens the paths' total length
//! (triangle inequality), so uncrossing ends. Paths count as crossing only when each one's
//! ends lie clearly on both sides of the other ([`CROSSING_MARGIN_M`]), so arms of a formation
//! sliding along one line stay as least squares dealt them.

use serde::{Deserialize, Serialize};

/// A formation shape.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Shape {
    /// Two arms behind the leader, `angle_deg` from its backward axis.
    V,
    /// Side by side with the leader.
    LineAbreast,
    /// One behind the other.
    Column,
    /// One arm behind and to the left, `angle_deg` from the backward axis.
    EchelonLeft,
    /// One arm behind and to the right.
    EchelonRight,
    /// Four aircraft: leader, two wings and a tail, sides `spacing_m`.
    Diamond,
    /// Each vehicle's own `slot`.
    Custom,
}

/// Which vehicle takes which slot.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Assignment {
    /// The configured order (the paper).
    #[default]
    Fixed,
    /// The cheapest matching of wingmen to the wingmen's slots.
    Optimal,
}

/// `slots` re-dealt to the vehicles at `offsets` (their (forward/north, right/east) offsets from
/// the leader `leader`, in the slots' frame) so that the sum of squared distances to the slots
/// is smallest, then with any two wingmen whose straight paths cross swapped (see the module
/// docs); the leader keeps its slot.
pub fn assign(offsets: &[(f64, f64)], slots: &[[f64; 4]], leader: usize) -> Vec<[f64; 4]> {
    let mut out = least_squares(offsets, slots, leader);
    let wingmen: Vec<usize> = (0..slots.len()).filter(|&i| i != leader).collect();
    uncross(offsets, &mut out, &wingmen);
    out
}

/// `slots` re-dealt so that the wingmen's sum of squared distances to them is smallest (the
/// Hungarian algorithm); the leader keeps its slot.
fn least_squares(offsets: &[(f64, f64)], slots: &[[f64; 4]], leader: usize) -> Vec<[f64; 4]> {
    let wingmen: Vec<usize> = (0..slots.len()).filter(|&i| i != leader).collect();
    let cost: Vec<Vec<f64>> = wingmen
        .iter()
        .map(|&v| {
            wingmen
                .iter()
                .map(|&s| {
                    let (dx, dy) = (offsets[v].0 - slots[s][2], offsets[v].1 - slots[s][3]);
                    dx * dx + dy * dy
                })
                .collect()
        })
        .collect();
    let pick = hungarian(&cost);
    let mut out = slots.to_vec();
    for (row, &v) in wingmen.iter().enumerate() {
        out[v] = slots[wingmen[pick[row]]];
    }
    out
}

/// [`assign`] for aircraft at `states` (earth frame) with slots in `frame`. With
/// [`SlotFrame::Leader`](crate::cost::SlotFrame::Leader) the slots' forward axis points along
/// the course the cost turns them with: the leader's commanded course when it has one
/// (`commanded_rad`), not the heading it happens to fly now (a leader still turning onto its
/// first leg would otherwise deal the slots in a frame that is then turned away under them),
/// else the leader's heading.
pub fn assign_states(
    frame: crate::cost::SlotFrame,
    states: &[crate::model::State],
    slots: &[[f64; 4]],
    leader: usize,
    commanded_rad: Option<f64>,
) -> Vec<[f64; 4]> {
    let l = states[leader];
    let (sn, cs) = commanded_rad.unwrap_or(l.psi_rad).sin_cos();
    let offsets: Vec<(f64, f64)> = states
        .iter()
        .map(|s| {
            let (dx, dy) = (s.x_m - l.x_m, s.y_m - l.y_m);
            match frame {
                crate::cost::SlotFrame::Earth => (dx, dy),
                crate::cost::SlotFrame::Leader => (dx * cs + dy * sn, -dx * sn + dy * cs),
            }
        })
        .collect();
    assign(&offsets, slots, leader)
}

/// How far (m) each end of a path must lie on its side of the other path for the two to count
/// as crossing. Paths along one line (a V's arm sliding back into an echelon) are not
/// crossings however the aircraft's few metres of position noise fall; a crossing that
/// matters is many metres from both lines.
pub const CROSSING_MARGIN_M: f64 = 3.0;

/// Swap the slots of wingmen whose straight paths from `offsets` cross until none do. Every
/// swap strictly shortens the total path length, so this ends; the bound on rounds only
/// guards against rounding.
fn uncross(offsets: &[(f64, f64)], dealt: &mut [[f64; 4]], wingmen: &[usize]) {
    let goal = |d: &[[f64; 4]], i: usize| (d[i][2], d[i][3]);
    for _ in 0..wingmen.len() * wingmen.len() {
        let crossing = wingmen.iter().enumerate().find_map(|(n, &i)| {
            wingmen[n + 1..]
                .iter()
                .find(|&&j| paths_cross(offsets[i], goal(dealt, i), offsets[j], goal(dealt, j)))
                .map(|&j| (i, j))
        });
        match crossing {
            Some((i, j)) => dealt.swap(i, j),
            None => return,
        }
    }
}

/// Whether the paths a-b and c-d cross: c and d lie on opposite sides of the line a-b, and a
/// and b on opposite sides of c-d, each at least [`CROSSING_MARGIN_M`] from the line.
pub fn paths_cross(a: (f64, f64), b: (f64, f64), c: (f64, f64), d: (f64, f64)) -> bool {
    // Signed distance of r from the line through p and q (0 for a point path).
    let side = |p: (f64, f64), q: (f64, f64), r: (f64, f64)| {
        let len = (q.0 - p.0).hypot(q.1 - p.1);
        if len == 0.0 {
            return 0.0;
        }
        ((q.0 - p.0) * (r.1 - p.1) - (q.1 - p.1) * (r.0 - p.0)) / len
    };
    let apart = |s: f64, t: f64| s * t < 0.0 && s.abs().min(t.abs()) >= CROSSING_MARGIN_M;
    apart(side(a, b, c), side(a, b, d)) && apart(side(c, d, a), side(c, d, b))
}

/// The minimum-cost perfect matching of a square cost matrix: `result[row] = column`
/// (Kuhn-Munkres with potentials, O(n^3)).
pub fn hungarian(cost: &[Vec<f64>]) -> Vec<usize> {
    let n = cost.len();
    // 1-based arrays with a virtual column 0, as in the classic formulation.
    let (mut u, mut v) = (vec![0.0; n + 1], vec![0.0; n + 1]);
    let mut owner = vec![0usize; n + 1]; // owner[column] = row (1-based, 0 = free)
    let mut way = vec![0usize; n + 1];
    for row in 1..=n {
        owner[0] = row;
        let mut col0 = 0;
        let mut minv = vec![f64::INFINITY; n + 1];
        let mut used = vec![false; n + 1];
        loop {
            used[col0] = true;
            let r = owner[col0];
            let mut delta = f64::INFINITY;
            let mut col1 = 0;
            for c in 1..=n {
                if used[c] {
                    continue;
                }
                let cur = cost[r - 1][c - 1] - u[r] - v[c];
                if cur < minv[c] {
                    minv[c] = cur;
                    way[c] = col0;
                }
                if minv[c] < delta {
                    delta = minv[c];
                    col1 = c;
                }
            }
            for c in 0..=n {
                if used[c] {
                    u[owner[c]] += delta;
                    v[c] -= delta;
                } else {
                    minv[c] -= delta;
                }
            }
            col0 = col1;
            if owner[col0] == 0 {
                break;
            }
        }
        loop {
            let prev = way[col0];
            owner[col0] = owner[prev];
            col0 = prev;
            if col0 == 0 {
                break;
            }
        }
    }
    let mut result = vec![0; n];
    for c in 1..=n {
        if owner[c] > 0 {
            result[owner[c] - 1] = c - 1;
        }
    }
    result
}

/// Slots of `n` aircraft in `shape`, `spacing_m` apart along its arms, `angle_deg` from the
/// leader's backward axis (where it applies). The leader's slot is `[0; 4]`.
pub fn slots(
    shape: Shape,
    n: usize,
    spacing_m: f64,
    angle_deg: f64,
) -> Result<Vec<[f64; 4]>, String> {
    let (sin_a, cos_a) = angle_deg.to_radians().sin_cos();
    let s = spacing_m;
    let place = |k: usize| -> (f64, f64) {
        let rank = k.div_ceil(2) as f64;
        let side = if k % 2 == 1 { 1.0 } else { -1.0 };
        let kf = k as f64;
        match shape {
            Shape::V => (-rank * s * cos_a, side * rank * s * sin_a),
            Shape::LineAbreast => (0.0, side * rank * s),
            Shape::Column => (-kf * s, 0.0),
            Shape::EchelonLeft => (-kf * s * cos_a, -kf * s * sin_a),
            Shape::EchelonRight => (-kf * s * cos_a, kf * s * sin_a),
            Shape::Diamond => {
                let h = s * std::f64::consts::FRAC_1_SQRT_2;
                [(0.0, 0.0), (-h, h), (-h, -h), (-2.0 * h, 0.0)][k]
            }
            Shape::Custom => (0.0, 0.0),
        }
    };
    match shape {
        Shape::Custom => return Err("a custom formation takes each vehicle's `slot`".into()),
        Shape::Diamond if n != 4 => {
            return Err(format!("a diamond is four aircraft, not {n}"));
        }
        _ => {}
    }
    Ok((0..n)
        .map(|k| {
            let (f, r) = place(k);
            [0.0, 0.0, f, r]
        })
        .collect())
}

/// Check that every pair of slots is more than `d_safe_m` and at most `d_com_m` apart (the
/// paper's all-pairs communication constraint); the error names the pair and the distance.
pub fn check_distances(slots: &[[f64; 4]], d_safe_m: f64, d_com_m: f64) -> Result<(), String> {
    for a in 0..slots.len() {
        for b in a + 1..slots.len() {
            let d = (slots[a][2] - slots[b][2]).hypot(slots[a][3] - slots[b][3]);
            if d <= d_safe_m {
                return Err(format!(
                    "slots {a} and {b} are {d:.1} m apart, not more than d_safe_m = {d_safe_m}"
                ));
            }
            if d > d_com_m {
                return Err(format!(
                    "slots {a} and {b} are {d:.1} m apart, beyond d_com_m = {d_com_m}"
                ));
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: &[f64; 4], f: f64, r: f64) -> bool {
        (a[2] - f).abs() < 1e-9 && (a[3] - r).abs() < 1e-9
    }

    #[test]
    fn shapes_place_the_aircraft() {
        let v = slots(Shape::V, 5, 10.0, 45.0).expect("v");
        let h = 10.0 * std::f64::consts::FRAC_1_SQRT_2;
        assert!(close(&v[0], 0.0, 0.0));
        assert!(close(&v[1], -h, h) && close(&v[2], -h, -h));
        assert!(close(&v[3], -2.0 * h, 2.0 * h) && close(&v[4], -2.0 * h, -2.0 * h));
        let l = slots(Shape::LineAbreast, 3, 40.0, 0.0).expect("line");
        assert!(close(&l[1], 0.0, 40.0) && close(&l[2], 0.0, -40.0));
        let c = slots(Shape::Column, 3, 30.0, 0.0).expect("column");
        assert!(close(&c[2], -60.0, 0.0));
        let e = slots(Shape::EchelonRight, 3, 30.0, 90.0).expect("echelon");
        assert!(close(&e[2], 0.0, 60.0));
        let e = slots(Shape::EchelonLeft, 2, 30.0, 30.0).expect("echelon");
        assert!(close(&e[1], -30.0 * 0.75f64.sqrt(), -15.0));
        let d = slots(Shape::Diamond, 4, 30.0, 0.0).expect("diamond");
        for (a, b) in [(0, 1), (0, 2), (1, 3), (2, 3)] {
            let dist = (d[a][2] - d[b][2]).hypot(d[a][3] - d[b][3]);
            assert!((dist - 30.0).abs() < 1e-9, "{a}-{b}: {dist}");
        }
        assert!(slots(Shape::Diamond, 5, 30.0, 0.0).is_err());
        assert!(slots(Shape::Custom, 5, 30.0, 0.0).is_err());
    }

    #[test]
    fn hungarian_finds_the_cheapest_matching() {
        // Brute force over every permutation of 5 agrees on random matrices.
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        fn perms(n: usize) -> Vec<Vec<usize>> {
            if n == 0 {
                return vec![vec![]];
            }
            let mut out = vec![];
            for p in perms(n - 1) {
                for i in 0..=p.len() {
                    let mut q = p.clone();
                    q.insert(i, n - 1);
                    out.push(q);
                }
            }
            out
        }
        for _ in 0..50 {
            let c: Vec<Vec<f64>> = (0..5)
                .map(|_| (0..5).map(|_| rng.random_range(0.0..100.0)).collect())
                .collect();
            let total = |p: &[usize]| p.iter().enumerate().map(|(r, &k)| c[r][k]).sum::<f64>();
            let best = perms(5)
                .iter()
                .map(|p| total(p))
                .fold(f64::INFINITY, f64::min);
            let got = hungarian(&c);
            assert!((total(&got) - best).abs() < 1e-9, "{got:?}");
        }
    }

    #[test]
    fn optimal_assignment_swaps_crossed_wingmen() {
        let slots = slots(Shape::LineAbreast, 3, 40.0, 0.0).expect("line");
        // Vehicle 1 is on the left where slot 2 is, vehicle 2 on the right: swap them.
        let offsets = [(0.0, 0.0), (0.0, -38.0), (0.0, 41.0)];
        let a = assign(&offsets, &slots, 0);
        assert_eq!(a, vec![slots[0], slots[2], slots[1]]);
        // The leader keeps its slot even when another vehicle is nearer to it.
        let offsets = [(0.0, 0.0), (0.0, 1.0), (0.0, 40.0)];
        assert_eq!(assign(&offsets, &slots, 0)[0], slots[0]);
    }

    fn crossings(offsets: &[(f64, f64)], dealt: &[[f64; 4]]) -> usize {
        let n = offsets.len();
        let goal = |i: usize| (dealt[i][2], dealt[i][3]);
        (0..n)
            .flat_map(|i| (i + 1..n).map(move |j| (i, j)))
            .filter(|&(i, j)| paths_cross(offsets[i], goal(i), offsets[j], goal(j)))
            .count()
    }

    /// The change the ArduPlane flight makes: five aircraft in a V (spacing 35 m, 45 degrees)
    /// told to form an echelon right. The left arm's two wingmen move to the right; sliding
    /// across side by side or swapping across each other cost the same sum of squares, so the
    /// aircraft's few metres off their slots decided, and one real flight swapped them and
    /// came within 3.6 m. Uncrossed, every jittered V slides; without the uncrossing some of
    /// these 40 swap.
    #[test]
    fn v_to_echelon_wingmen_slide_across_without_crossing() {
        use rand::{Rng, SeedableRng};
        let v = slots(Shape::V, 5, 35.0, 45.0).expect("v");
        let e = slots(Shape::EchelonRight, 5, 35.0, 45.0).expect("echelon");
        // V positions 1, 3 are the right arm, 2, 4 the left; the right arm moves back along
        // its own line to echelon places 3 and 4, the left arm slides to places 1 and 2.
        let slide = vec![e[0], e[3], e[1], e[4], e[2]];
        let offsets: Vec<(f64, f64)> = v.iter().map(|s| (s[2], s[3])).collect();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for case in 0..40 {
            let noise = if case == 0 { 0.0 } else { 2.0 };
            let at: Vec<(f64, f64)> = offsets
                .iter()
                .map(|o| {
                    (
                        o.0 + noise * rng.random_range(-1.0..1.0),
                        o.1 + noise * rng.random_range(-1.0..1.0),
                    )
                })
                .collect();
            let dealt = assign(&at, &e, 0);
            assert_eq!(crossings(&at, &dealt), 0, "case {case}: {dealt:?}");
            assert_eq!(dealt, slide, "case {case}: {at:?}");
        }
    }

    #[test]
    fn optimal_assignments_never_cross() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let mut swapped = 0;
        for _ in 0..500 {
            let n = rng.random_range(3..8);
            let mut point = || {
                (
                    rng.random_range(-100.0..100.0),
                    rng.random_range(-100.0..100.0),
                )
            };
            let offsets: Vec<(f64, f64)> = (0..n).map(|_| point()).collect();
            let slots: Vec<[f64; 4]> = (0..n)
                .map(|_| {
                    let (f, r) = point();
                    [0.0, 0.0, f, r]
                })
                .collect();
            let dealt = assign(&offsets, &slots, 0);
            assert_eq!(dealt[0], slots[0], "the leader keeps its slot");
            // The leader's own path may cross; the wingmen's never do.
            assert_eq!(
                crossings(&offsets[1..], &dealt[1..]),
                0,
                "{offsets:?} {dealt:?}"
            );
            let mut sorted = dealt[1..].to_vec();
            let mut want = slots[1..].to_vec();
            sorted.sort_by(|a, b| a.partial_cmp(b).expect("finite"));
            want.sort_by(|a, b| a.partial_cmp(b).expect("finite"));
            assert_eq!(sorted, want, "every wingman slot dealt once");
            let squares = |d: &[[f64; 4]]| -> f64 {
                (1..n)
                    .map(|i| (offsets[i].0 - d[i][2]).powi(2) + (offsets[i].1 - d[i][3]).powi(2))
                    .sum()
            };
            let plain = least_squares(&offsets, &slots, 0);
            if squares(&plain) < squares(&dealt) - 1e-9 {
                swapped += 1;
            }
        }
        eprintln!("{swapped} of 500 least-squares assignments crossed and were uncrossed");
        assert!(swapped > 0, "the sample never exercised uncrossing");
    }

    #[test]
    fn distances_are_checked_against_dsafe_and_dcom() {
        let v = slots(Shape::V, 5, 10.0, 45.0).expect("v");
        assert!(check_distances(&v, 5.0, 50.0).is_ok());
        let e = check_distances(&v, 12.0, 50.0).expect_err("too close");
        assert!(e.contains("d_safe_m = 12"), "{e}");
        let e = check_distances(&v, 5.0, 20.0).expect_err("too far");
        assert!(e.contains("beyond d_com_m = 20"), "{e}");
    }
}
