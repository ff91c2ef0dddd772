//! The look-ahead of the cost: how far short of Dsafe two aircraft would come if each flew on
//! straight from the end of the prediction, at its end speed and heading, for a few seconds
//! more. A prediction of three one-second steps sees two fixed-wing aircraft converging at
//! 10 m/s only when they are 30 m apart, too late to turn away; their straight lines show it
//! seconds earlier.
//!
//! This is not a prediction of where the aircraft go (they will turn): it is a term that
//! makes a plan pay for ending on a collision course. Off by default (`lookahead_s = 0`);
//! the paper has no such term.

/// The penalty of one pair's straight-line extrapolation, per lane: the relative position
/// `(rx, ry)` and relative velocity `(vx, vy)` at the prediction's end, held for `horizon_s`.
///
/// The relative motion of two straight constant-speed flights is itself a straight line, so
/// the distance is below `d_safe` on one interval of time around the closest approach
/// (`c` at `tc`). The penalty is `2 (d_safe - c)` times the part of that interval within
/// `[0, horizon_s]`: the largest shortfall times the time spent short, an upper bound of the
/// shortfall's integral, counted twice as the cost's sum over `i != j` counts each pair.
/// Zero when the closest approach within the look-ahead is at least `d_safe`.
#[inline(always)]
pub fn shortfall(rx: f64, ry: f64, vx: f64, vy: f64, d_safe: f64, horizon_s: f64) -> f64 {
    let s2 = vx * vx + vy * vy;
    let den = if s2 > 0.0 { s2 } else { 1.0 };
    // Time of the closest approach on the unbounded line, and its squared distance.
    let tc = if s2 > 0.0 {
        -(rx * vx + ry * vy) / den
    } else {
        0.0
    };
    let (cx, cy) = (rx + tc * vx, ry + tc * vy);
    let c2 = cx * cx + cy * cy;
    let safe2 = d_safe * d_safe;
    // Half the time the line spends within d_safe (infinite when they do not move apart).
    let gap = (safe2 - c2).max(0.0);
    let half = if s2 > 0.0 {
        (gap / den).sqrt()
    } else {
        f64::INFINITY
    };
    let from = (tc - half).max(0.0);
    let to = (tc + half).min(horizon_s);
    let short_s = (to - from).max(0.0);
    // The closest approach within the window is at tc clamped into it.
    let tw = tc.clamp(0.0, horizon_s);
    let (wx, wy) = (rx + tw * vx, ry + tw * vy);
    let w2 = wx * wx + wy * wy;
    let term = 2.0 * (d_safe - w2.sqrt()) * short_s;
    if c2 < safe2 && w2 < safe2 {
        term
    } else {
        0.0
    }
}

/// The farthest an aircraft may fly in the look-ahead, m: its largest speed at the
/// prediction's end (`v_end_max_mps`) times the look-ahead.
pub fn reach_m(v_end_max_mps: f64, lookahead_s: f64) -> f64 {
    v_end_max_mps * lookahead_s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn head_on_is_short_for_the_time_within_dsafe() {
        // 100 m apart, closing at 40 m/s: closest approach 0 at 2.5 s, within 20 m from 2.0 s
        // to 3.0 s.
        let p = shortfall(100.0, 0.0, -40.0, 0.0, 20.0, 5.0);
        assert!((p - 2.0 * 20.0 * 1.0).abs() < 1e-9, "{p}");
        // A look-ahead that ends before they get within 20 m sees nothing.
        assert_eq!(shortfall(100.0, 0.0, -40.0, 0.0, 20.0, 1.9), 0.0);
    }

    #[test]
    fn a_window_cut_short_counts_its_closest_point() {
        // Within 20 m from 2.0 s on, but the window ends at 2.25 s, 10 m apart.
        let p = shortfall(100.0, 0.0, -40.0, 0.0, 20.0, 2.25);
        assert!((p - 2.0 * 10.0 * 0.25).abs() < 1e-9, "{p}");
    }

    #[test]
    fn parallel_diverging_and_passing_wide_are_free() {
        assert_eq!(shortfall(30.0, 0.0, 0.0, 0.0, 20.0, 5.0), 0.0);
        assert_eq!(shortfall(30.0, 0.0, 5.0, 0.0, 20.0, 5.0), 0.0);
        assert_eq!(shortfall(100.0, 25.0, -40.0, 0.0, 20.0, 5.0), 0.0);
    }

    #[test]
    fn already_close_and_not_moving_apart_is_short_all_along() {
        let p = shortfall(10.0, 0.0, 0.0, 0.0, 20.0, 5.0);
        assert!((p - 2.0 * 10.0 * 5.0).abs() < 1e-9, "{p}");
        // Moving apart from 10 m at 10 m/s: short until 1 s.
        let p = shortfall(10.0, 0.0, 10.0, 0.0, 20.0, 5.0);
        assert!((p - 2.0 * 10.0 * 1.0).abs() < 1e-9, "{p}");
    }
}
