//! Turn law and gain: the measured course rate against `k g tan(phi) / v` and `k g sin(phi) / v`,
//! `k` (`turn_gain`) fitted by least squares for each law; the law with the smaller residual
//! wins.

use super::series::window;
use crate::model::{wrap_pi, TurnLaw};

/// Roll below which a sample says nothing about the law, rad.
const MIN_TURN_ROLL_RAD: f64 = 0.1;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TurnFit {
    pub law: TurnLaw,
    /// The winning law's gain.
    pub gain: f64,
    /// Each law's gain and RMS residual with it, rad/s.
    pub gain_tan: f64,
    pub rms_tan: f64,
    pub gain_sin: f64,
    pub rms_sin: f64,
    /// Spans in a steady bank of at least [`MIN_TURN_ROLL_RAD`].
    pub samples: usize,
}

/// Course rate over this baseline, s (consecutive fixes' course rate is mostly quantisation
/// noise of the cm/s velocities and jitter of their stamps).
const BASELINE_S: f64 = 0.5;

/// Course rates from ground velocities [`BASELINE_S`] apart, against the mean roll between.
pub fn fit(velocity: &[(f64, f64, f64)], roll: &[(f64, f64)], g: f64) -> Result<TurnFit, String> {
    // Sums for the least squares of rate = k p: rate^2, rate p, p^2 for each law.
    let (mut rr, mut n) = (0.0, 0usize);
    let (mut rt, mut tt, mut rs, mut ss) = (0.0, 0.0, 0.0, 0.0);
    for (i, &(t0, n0, e0)) in velocity.iter().enumerate() {
        let Some(&(t1, n1, e1)) = velocity[i..].iter().find(|p| p.0 >= t0 + BASELINE_S) else {
            break;
        };
        let dt = t1 - t0;
        let (v0, v1) = (n0.hypot(e0), n1.hypot(e1));
        if dt > 2.0 * BASELINE_S || v0.min(v1) < 3.0 {
            continue;
        }
        let w = window(roll, t0, t1);
        if w.len() < 2 {
            continue;
        }
        let phi = w.iter().map(|p| p.1).sum::<f64>() / w.len() as f64;
        let spread = w.iter().map(|p| (p.1 - phi).abs()).fold(0.0, f64::max);
        if phi.abs() < MIN_TURN_ROLL_RAD || phi.abs() > 1.4 || spread > 0.05 {
            continue;
        }
        let rate = wrap_pi(e1.atan2(n1) - e0.atan2(n0)) / dt;
        let v = 0.5 * (v0 + v1);
        let (pt, ps) = (g * phi.tan() / v, g * phi.sin() / v);
        rr += rate * rate;
        rt += rate * pt;
        tt += pt * pt;
        rs += rate * ps;
        ss += ps * ps;
        n += 1;
    }
    if n < 10 {
        return Err(format!(
            "needs steady turns: {n} half-second spans of ground velocity in a bank of {MIN_TURN_ROLL_RAD} rad or more"
        ));
    }
    let (gain_tan, gain_sin) = (rt / tt, rs / ss);
    // Residual of the least squares through the origin: sum rate^2 - (sum rate p)^2 / sum p^2.
    let rms = |rp: f64, pp: f64| ((rr - rp * rp / pp).max(0.0) / n as f64).sqrt();
    let (rms_tan, rms_sin) = (rms(rt, tt), rms(rs, ss));
    let tan = rms_tan <= rms_sin;
    Ok(TurnFit {
        law: if tan { TurnLaw::Tan } else { TurnLaw::Sin },
        gain: if tan { gain_tan } else { gain_sin },
        gain_tan,
        rms_tan,
        gain_sin,
        rms_sin,
        samples: n,
    })
}
