//! Turn law: the measured course rate against `g tan(phi) / v` and `g sin(phi) / v`.

use super::series::interp;
use crate::model::{wrap_pi, TurnLaw};

/// Roll below which a sample says nothing about the law, rad.
const MIN_TURN_ROLL_RAD: f64 = 0.1;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TurnFit {
    pub law: TurnLaw,
    pub rms_tan: f64,
    pub rms_sin: f64,
    /// Samples in a bank of at least [`MIN_TURN_ROLL_RAD`].
    pub samples: usize,
}

/// Course rates from consecutive ground velocities, against roll.
pub fn fit(velocity: &[(f64, f64, f64)], roll: &[(f64, f64)], g: f64) -> Result<TurnFit, String> {
    let (mut jt, mut js, mut n) = (0.0, 0.0, 0usize);
    for w in velocity.windows(2) {
        let ((t0, n0, e0), (t1, n1, e1)) = (w[0], w[1]);
        let dt = t1 - t0;
        let (v0, v1) = (n0.hypot(e0), n1.hypot(e1));
        if !(dt > 0.0 && dt <= 1.0) || v0.min(v1) < 3.0 {
            continue;
        }
        let Some(phi) = interp(roll, 0.5 * (t0 + t1)) else {
            continue;
        };
        if phi.abs() < MIN_TURN_ROLL_RAD || phi.abs() > 1.4 {
            continue;
        }
        let rate = wrap_pi(e1.atan2(n1) - e0.atan2(n0)) / dt;
        let v = 0.5 * (v0 + v1);
        jt += (rate - g * phi.tan() / v).powi(2);
        js += (rate - g * phi.sin() / v).powi(2);
        n += 1;
    }
    if n < 10 {
        return Err(format!(
            "needs turns: {n} ground-velocity samples in a bank of {MIN_TURN_ROLL_RAD} rad or more"
        ));
    }
    let (rms_tan, rms_sin) = ((jt / n as f64).sqrt(), (js / n as f64).sqrt());
    Ok(TurnFit {
        law: if rms_tan <= rms_sin {
            TurnLaw::Tan
        } else {
            TurnLaw::Sin
        },
        rms_tan,
        rms_sin,
        samples: n,
    })
}
