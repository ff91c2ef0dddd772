//! Which pairs of aircraft must stay within communication range Dcom, for the cost's Dcom
//! penalty. The paper (eq. 5) asks it of every pair, which no spread formation of many
//! aircraft can meet; `leader` asks it of each aircraft and the leader; `graph` of the edges of
//! a graph that keeps the formation connected. This module only picks the pairs; the cost
//! ([`crate::cost`]) penalizes their distances, counting each pair twice like the paper's sum
//! over `i != j`.

use serde::{Deserialize, Serialize};

/// The communication constraint.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CommMode {
    /// Every pair within Dcom (the paper's eq. 5).
    #[default]
    AllPairs,
    /// Each aircraft within Dcom of the leader.
    Leader,
    /// The configured neighbour pairs within Dcom; without any, the edges of the minimum
    /// spanning tree of the positions at the start of the horizon (it holds every aircraft's
    /// nearest-neighbour edge and keeps the formation connected).
    Graph,
}

/// The pairs `(a, b)`, `a < b`, sorted and without repeats, that the Dcom penalty applies to
/// for aircraft at `positions` (north, east) with `leader` (an index into them).
/// `neighbours` (indices into `positions`) are used by [`CommMode::Graph`] only; pairs naming
/// an index out of range or an aircraft twice are left out.
pub fn comm_pairs(
    mode: CommMode,
    positions: &[(f64, f64)],
    leader: usize,
    neighbours: &[(usize, usize)],
) -> Vec<(usize, usize)> {
    let n = positions.len();
    let mut pairs: Vec<(usize, usize)> = match mode {
        CommMode::AllPairs => (0..n)
            .flat_map(|a| (a + 1..n).map(move |b| (a, b)))
            .collect(),
        CommMode::Leader => (0..n)
            .filter(|&i| i != leader)
            .map(|i| (i.min(leader), i.max(leader)))
            .collect(),
        CommMode::Graph => {
            let given: Vec<(usize, usize)> = neighbours
                .iter()
                .filter(|&&(a, b)| a < n && b < n && a != b)
                .map(|&(a, b)| (a.min(b), a.max(b)))
                .collect();
            if given.is_empty() {
                spanning_tree(positions)
            } else {
                given
            }
        }
    };
    pairs.sort_unstable();
    pairs.dedup();
    pairs
}

/// Edges of the Euclidean minimum spanning tree (Prim, O(n^2); ties go to the lower index).
fn spanning_tree(positions: &[(f64, f64)]) -> Vec<(usize, usize)> {
    let n = positions.len();
    if n < 2 {
        return Vec::new();
    }
    let d2 = |a: usize, b: usize| {
        let (dx, dy) = (
            positions[a].0 - positions[b].0,
            positions[a].1 - positions[b].1,
        );
        dx * dx + dy * dy
    };
    let mut in_tree = vec![false; n];
    // Closest tree member of each vertex outside the tree, and its squared distance.
    let mut best = vec![(0usize, f64::INFINITY); n];
    in_tree[0] = true;
    for (v, b) in best.iter_mut().enumerate().skip(1) {
        *b = (0, d2(0, v));
    }
    let mut edges = Vec::with_capacity(n - 1);
    for _ in 1..n {
        let mut next = usize::MAX;
        for v in 0..n {
            if !in_tree[v] && (next == usize::MAX || best[v].1 < best[next].1) {
                next = v;
            }
        }
        in_tree[next] = true;
        let from = best[next].0;
        edges.push((from.min(next), from.max(next)));
        for v in 0..n {
            if !in_tree[v] {
                let d = d2(next, v);
                if d < best[v].1 {
                    best[v] = (next, d);
                }
            }
        }
    }
    edges
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn all_pairs_and_leader() {
        let pos = [(0.0, 0.0), (0.0, 10.0), (0.0, 20.0)];
        assert_eq!(
            comm_pairs(CommMode::AllPairs, &pos, 1, &[]),
            vec![(0, 1), (0, 2), (1, 2)]
        );
        assert_eq!(
            comm_pairs(CommMode::Leader, &pos, 1, &[]),
            vec![(0, 1), (1, 2)]
        );
        assert_eq!(comm_pairs(CommMode::Leader, &pos[..1], 0, &[]), vec![]);
    }

    #[test]
    fn graph_is_a_spanning_tree_holding_every_nearest_neighbour() {
        // Two clusters 100 m apart: the nearest-neighbour graph alone is not connected; the
        // tree joins the clusters through their closest pair.
        let pos = [
            (0.0, 0.0),
            (0.0, 10.0),
            (0.0, 22.0),
            (0.0, 122.0),
            (0.0, 130.0),
        ];
        let e = comm_pairs(CommMode::Graph, &pos, 0, &[]);
        assert_eq!(e, vec![(0, 1), (1, 2), (2, 3), (3, 4)]);
        // A line abreast in any order gives its chain.
        let shuffled = [(0.0, 30.0), (0.0, 0.0), (0.0, 20.0), (0.0, 10.0)];
        assert_eq!(
            comm_pairs(CommMode::Graph, &shuffled, 0, &[]),
            vec![(0, 2), (1, 3), (2, 3)]
        );
    }

    #[test]
    fn configured_neighbours_replace_the_tree() {
        let pos = [(0.0, 0.0), (0.0, 10.0), (0.0, 20.0)];
        assert_eq!(
            comm_pairs(CommMode::Graph, &pos, 0, &[(2, 0), (0, 2), (1, 1), (1, 9)]),
            vec![(0, 2)]
        );
        // Neighbours mean nothing to the other modes.
        assert_eq!(comm_pairs(CommMode::Leader, &pos, 0, &[(1, 2)]).len(), 2);
    }
}
