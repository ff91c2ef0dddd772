//! Pair distances of a fleet: at one instant ([`pair_range`]) and over a stretch of flight under
//! constant controls ([`PairRange::over_arcs`]), where the smallest and largest distance are found
//! to within [`RESOLUTION_M`] of the true extremes, not sampled. Pure; no model of its own: it
//! walks the model's closed-form [`Arc`]s.
//!
//! How: the distance between two aircraft changes no faster than the sum of their speeds, and
//! under a constant control each speed is monotone in time, so over an interval the speeds at its
//! ends bound it. An interval whose ends and that bound cannot hide a value more than
//! [`RESOLUTION_M`] beyond the best found so far is done; any other is halved (branch and bound).

use crate::model::{Arc, State};

/// The returned extremes are within this of the true ones, m.
pub const RESOLUTION_M: f64 = 0.01;

/// Smallest and largest pairwise distance among `states` (infinity and 0 for fewer than two).
pub fn pair_range(states: &[State]) -> (f64, f64) {
    let mut r = PairRange::EMPTY;
    for a in 0..states.len() {
        for b in a + 1..states.len() {
            r.include(distance(&states[a], &states[b]));
        }
    }
    (r.min_m, r.max_m)
}

fn distance(a: &State, b: &State) -> f64 {
    (a.x_m - b.x_m).hypot(a.y_m - b.y_m)
}

/// The smallest and largest pair distance seen.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairRange {
    pub min_m: f64,
    pub max_m: f64,
}

impl PairRange {
    /// Nothing seen yet.
    pub const EMPTY: PairRange = PairRange {
        min_m: f64::INFINITY,
        max_m: 0.0,
    };

    /// Widen to include the distance `d`.
    pub fn include(&mut self, d: f64) {
        self.min_m = self.min_m.min(d);
        self.max_m = self.max_m.max(d);
    }

    /// Widen to include another range.
    pub fn merge(&mut self, o: PairRange) {
        self.min_m = self.min_m.min(o.min_m);
        self.max_m = self.max_m.max(o.max_m);
    }

    /// The extremes of every pair's distance while each aircraft flies its arc for `duration_s`.
    pub fn over_arcs(arcs: &[Arc], duration_s: f64) -> PairRange {
        let vmax: Vec<f64> = arcs
            .iter()
            .map(|a| a.at(0.0).v_mps.max(a.at(duration_s).v_mps).abs())
            .collect();
        let mut r = PairRange::EMPTY;
        for i in 0..arcs.len() {
            for j in i + 1..arcs.len() {
                let d = |t: f64| distance(&arcs[i].at(t), &arcs[j].at(t));
                r.merge(extremes(&d, vmax[i] + vmax[j], duration_s));
            }
        }
        r
    }
}

/// Extremes of `d` on `[0, t_end]`, `d` changing no faster than `rate` per second.
fn extremes(d: &dyn Fn(f64) -> f64, rate: f64, t_end: f64) -> PairRange {
    const START_INTERVALS: usize = 8;
    let mut r = PairRange::EMPTY;
    if t_end.is_nan() || t_end <= 0.0 {
        r.include(d(0.0));
        return r;
    }
    let points: Vec<(f64, f64)> = (0..=START_INTERVALS)
        .map(|q| {
            let t = t_end * q as f64 / START_INTERVALS as f64;
            (t, d(t))
        })
        .collect();
    let mut open: Vec<((f64, f64), (f64, f64))> = Vec::new();
    for w in points.windows(2) {
        r.include(w[0].1);
        r.include(w[1].1);
        open.push((w[0], w[1]));
    }
    while let Some(((t0, d0), (t1, d1))) = open.pop() {
        let slack = rate * (t1 - t0);
        let could_be_lower = 0.5 * (d0 + d1 - slack) < r.min_m - RESOLUTION_M;
        let could_be_higher = 0.5 * (d0 + d1 + slack) > r.max_m + RESOLUTION_M;
        if !(could_be_lower || could_be_higher) || t1 - t0 < 1e-9 {
            continue;
        }
        let tm = 0.5 * (t0 + t1);
        let dm = d(tm);
        r.include(dm);
        open.push(((t0, d0), (tm, dm)));
        open.push(((tm, dm), (t1, d1)));
    }
    r
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{AircraftParams, Control};

    /// Brute force on a 0.1 ms grid.
    fn dense(arcs: &[Arc], t_end: f64) -> PairRange {
        let mut r = PairRange::EMPTY;
        let n = 10_000;
        for q in 0..=n {
            let t = t_end * q as f64 / n as f64;
            let s: Vec<State> = arcs.iter().map(|a| a.at(t)).collect();
            let (lo, hi) = pair_range(&s);
            r.include(lo);
            r.include(hi);
        }
        r
    }

    #[test]
    fn head_on_pass_finds_the_minimum_between_samples() {
        let p = AircraftParams::default();
        // Two aircraft flying at each other, 0.3 m apart sideways: they pass at t = 10.03 / 4 s,
        // between any ten-per-second samples.
        let a = Arc::new(
            &p,
            &State::new(2.0, 0.0, 0.0, 0.0),
            &Control::new(p.drag_n, 0.0),
        );
        let b = Arc::new(
            &p,
            &State::new(2.0, std::f64::consts::PI, 10.03, 0.3),
            &Control::new(p.drag_n, 0.0),
        );
        let r = PairRange::over_arcs(&[a, b], 4.0);
        assert!((r.min_m - 0.3).abs() <= RESOLUTION_M, "{r:?}");
        let truth = dense(&[a, b], 4.0);
        assert!(r.min_m >= truth.min_m - 1e-9 && r.min_m - truth.min_m <= RESOLUTION_M);
        assert!(truth.max_m - r.max_m <= RESOLUTION_M && r.max_m <= truth.max_m + 1e-9);
    }

    #[test]
    fn turning_and_accelerating_pairs_within_a_centimetre() {
        let p = AircraftParams::default();
        let arcs = [
            Arc::new(
                &p,
                &State::new(2.0, 0.0, 0.0, 20.0),
                &Control::new(6000.0, -1.0),
            ),
            Arc::new(
                &p,
                &State::new(2.0, 0.0, 0.0, 10.0),
                &Control::new(0.0, 1.0),
            ),
            Arc::new(
                &p,
                &State::new(3.0, 0.5, 0.0, 0.0),
                &Control::new(2000.0, 0.7),
            ),
        ];
        let r = PairRange::over_arcs(&arcs, 3.0);
        let truth = dense(&arcs, 3.0);
        assert!(r.min_m >= truth.min_m - 1e-6 && r.min_m - truth.min_m <= RESOLUTION_M);
        assert!(truth.max_m - r.max_m <= RESOLUTION_M && r.max_m <= truth.max_m + 1e-6);
        assert_eq!(pair_range(&[]), (f64::INFINITY, 0.0));
    }
}
