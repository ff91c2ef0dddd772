//! Speed: trim airspeed per held throttle, the quadratic-drag law through them, and the speed
//! response's rate from the throttle steps.
//!
//! With thrust `T = throttle * thrust_max_n` and `D = k v^2` (`k = drag_n / drag_ref^2`),
//! `v' = g (T - k v^2) / W = a (c * throttle - v^2)` with `c = thrust_max_n / k` (the trim law
//! `v_trim^2 = c * throttle`) and `a = g k / W` (the rate; the linearised time constant at `v`
//! is `W / (2 g k v) = 1 / (2 a v)`). `c` comes from the settled holds, `a` from the responses.

use super::search::{golden, log_grid};
use super::series::{interp, window, Hold};

/// Shortest hold whose end may count as settled, s.
const MIN_SETTLE_HOLD_S: f64 = 3.0;
/// Settled: the speed moved less than this fraction over the last part of the hold (beyond
/// what its noise explains).
const SETTLED_DRIFT: f64 = 0.015;
/// Settled: the speed's scatter about its trend over the last part of the hold is below this
/// fraction of it (a phugoid is not a trim).
const SETTLED_SCATTER: f64 = 0.025;
/// Throttles closer than this are one throttle for identifiability.
const DISTINCT_THROTTLE: f64 = 0.02;

/// One held throttle whose speed settled.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Trim {
    pub throttle: f64,
    pub speed_mps: f64,
    pub t0: f64,
    pub t1: f64,
}

/// The fitted speed law.
#[derive(Debug, Clone, PartialEq)]
pub struct SpeedFit {
    pub trims: Vec<Trim>,
    /// `v_trim^2 = c * throttle`, m^2/s^2.
    pub c: f64,
    /// RMS of `v_trim - sqrt(c * throttle)` over the trims, m/s.
    pub trim_rms_mps: f64,
    /// `v' = a (c throttle - v^2)`, 1/m.
    pub a: f64,
    /// RMS speed residual over the responses, m/s, and how many holds and samples.
    pub response_rms_mps: f64,
    pub response_holds: usize,
    pub response_steps: usize,
    pub response_samples: usize,
}

/// Why the speed law could not be fitted.
#[derive(Debug, Clone, PartialEq)]
pub struct NotIdentified(pub String);

/// The speed of the model `t` s after a hold at trim speed `vt` began at `v0`.
pub fn response(a: f64, vt: f64, v0: f64, t: f64) -> f64 {
    if vt <= 0.0 {
        return v0 / (1.0 + a * v0 * t);
    }
    let x = a * vt * t;
    let r = v0 / vt;
    if (r - 1.0).abs() < 1e-12 {
        vt
    } else if r < 1.0 {
        vt * (x + r.atanh()).tanh()
    } else {
        // coth(x + acoth r)
        let y = x + 0.5 * ((r + 1.0) / (r - 1.0)).ln();
        vt / y.tanh()
    }
}

/// Mean and drift test of the end of a hold; `Some(speed)` if settled.
fn settled(speed: &[(f64, f64)], h: &Hold) -> Option<f64> {
    let len = h.t1 - h.t0;
    if len < MIN_SETTLE_HOLD_S {
        return None;
    }
    let w = window(speed, h.t1 - 0.4 * len, h.t1);
    if w.len() < 5 {
        return None;
    }
    let n = w.len() as f64;
    let mt = w.iter().map(|p| p.0).sum::<f64>() / n;
    let mv = w.iter().map(|p| p.1).sum::<f64>() / n;
    let stt = w.iter().map(|p| (p.0 - mt).powi(2)).sum::<f64>();
    let slope = w.iter().map(|p| (p.0 - mt) * (p.1 - mv)).sum::<f64>() / stt;
    let res = w
        .iter()
        .map(|p| (p.1 - mv - slope * (p.0 - mt)).powi(2))
        .sum::<f64>()
        / (n - 2.0).max(1.0);
    let slope_se = (res / stt).sqrt();
    let span = w[w.len() - 1].0 - w[0].0;
    if slope.abs() * span > SETTLED_DRIFT * mv + 3.0 * slope_se * span
        || res.sqrt() > SETTLED_SCATTER * mv
    {
        return None;
    }
    let tail = window(speed, h.t1 - 0.2 * len, h.t1);
    let tail = if tail.len() >= 3 { tail } else { w };
    Some(tail.iter().map(|p| p.1).sum::<f64>() / tail.len() as f64)
}

/// Fit the trim law and the response rate.
pub fn fit(speed: &[(f64, f64)], holds: &[Hold]) -> Result<SpeedFit, NotIdentified> {
    let trims: Vec<Trim> = holds
        .iter()
        .filter(|h| h.value > 0.01)
        .filter_map(|h| {
            settled(speed, h).map(|v| Trim {
                throttle: h.value,
                speed_mps: v,
                t0: h.t0,
                t1: h.t1,
            })
        })
        .collect();
    let mut distinct: Vec<f64> = trims.iter().map(|t| t.throttle).collect();
    distinct.sort_by(f64::total_cmp);
    distinct.dedup_by(|a, b| (*a - *b).abs() < DISTINCT_THROTTLE);
    if distinct.len() < 2 {
        return Err(NotIdentified(format!(
            "needs the settled speed at two or more held throttles; {} of {} throttle holds settled, at {} distinct throttle(s)",
            trims.len(),
            holds.len(),
            distinct.len()
        )));
    }
    // Least squares through the origin: v^2 = c throttle.
    let c = trims
        .iter()
        .map(|t| t.throttle * t.speed_mps * t.speed_mps)
        .sum::<f64>()
        / trims.iter().map(|t| t.throttle * t.throttle).sum::<f64>();
    let trim_rms = (trims
        .iter()
        .map(|t| (t.speed_mps - (c * t.throttle).sqrt()).powi(2))
        .sum::<f64>()
        / trims.len() as f64)
        .sqrt();

    // The rate, from every hold's response starting at the measured speed.
    struct Case<'a> {
        vt: f64,
        v0: f64,
        t0: f64,
        samples: &'a [(f64, f64)],
    }
    // Only holds that settled: elsewhere the trim law itself is off (e.g. a TECS height-speed
    // exchange at low throttle), and that is no evidence about the rate.
    let cases: Vec<Case> = trims
        .iter()
        .filter_map(|tr| {
            let v0 = interp(speed, tr.t0)?;
            let samples = window(speed, tr.t0, tr.t1);
            (!samples.is_empty()).then_some(Case {
                vt: (c * tr.throttle).sqrt(),
                v0,
                t0: tr.t0,
                samples,
            })
        })
        .collect();
    let steps = cases
        .iter()
        .filter(|k| (k.vt - k.v0).abs() > 0.05 * k.vt.max(1.0))
        .count();
    if steps == 0 {
        return Err(NotIdentified(
            "no step into a settled throttle moved the speed by more than 5 %".into(),
        ));
    }
    let cost = |a: f64| {
        cases
            .iter()
            .map(|k| {
                k.samples
                    .iter()
                    .map(|&(t, v)| (response(a, k.vt, k.v0, t - k.t0) - v).powi(2))
                    .sum::<f64>()
            })
            .sum::<f64>()
    };
    let grid = log_grid(1e-6, 1.0, 73);
    let (mut ib, mut jb) = (0, f64::INFINITY);
    for (i, &a) in grid.iter().enumerate() {
        let j = cost(a);
        if j < jb {
            (ib, jb) = (i, j);
        }
    }
    let a = golden(
        |la| cost(la.exp()),
        grid[ib.saturating_sub(1)].ln(),
        grid[(ib + 1).min(grid.len() - 1)].ln(),
    )
    .exp();
    let samples: usize = cases.iter().map(|k| k.samples.len()).sum();
    Ok(SpeedFit {
        trims,
        c,
        trim_rms_mps: trim_rms,
        a,
        response_rms_mps: (cost(a) / samples as f64).sqrt(),
        response_holds: cases.len(),
        response_steps: steps,
        response_samples: samples,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{lagged::Flight, AircraftParams, Control, DragLaw, State};

    fn plane() -> AircraftParams {
        AircraftParams {
            g_mps2: 9.8,
            drag_n: 4.0,
            drag: DragLaw::Quadratic,
            drag_ref_speed_mps: 22.0,
            weight_n: 20.0,
            thrust_max_n: 12.0,
            speed_min_mps: 1.0,
            ..AircraftParams::default()
        }
    }

    #[test]
    fn response_is_the_lagged_models_speed() {
        let p = plane();
        let k = 4.0 / 484.0;
        let a = 9.8 * k / 20.0;
        for (v0, thr) in [
            (22.0f64, 0.6f64),
            (30.0, 0.2),
            (18.0, 0.0),
            (25.0, 25.0 * 25.0 * k / 12.0),
        ] {
            let vt = f64::sqrt(12.0 * thr / k);
            for t in [0.5, 3.0, 20.0] {
                let want = Flight::new(
                    &p,
                    &State::new(v0, 0.0, 0.0, 0.0),
                    &Control::new(12.0 * thr, 0.0),
                )
                .at(t)
                .v_mps;
                let got = response(a, vt, v0, t);
                assert!((got - want).abs() < 1e-6, "{v0} {thr} {t}: {got} {want}");
            }
        }
    }

    #[test]
    fn recovers_the_trim_law_and_rate() {
        let (a, c) = (0.004, 1452.0);
        let mut speed = Vec::new();
        let mut holds = Vec::new();
        let mut v = 22.0;
        for (k, thr) in [0.333, 0.6, 0.2, 0.45].into_iter().enumerate() {
            let t0 = 40.0 * k as f64;
            holds.push(Hold {
                t0,
                t1: t0 + 40.0,
                value: thr,
            });
            let vt = f64::sqrt(c * thr);
            for i in 1..=1000 {
                let t = i as f64 * 0.04;
                speed.push((t0 + t, response(a, vt, v, t)));
            }
            v = response(a, vt, v, 40.0);
        }
        speed.insert(0, (0.0, 22.0));
        let f = fit(&speed, &holds).expect("fits");
        assert!((f.c / c - 1.0).abs() < 1e-3, "{f:?}");
        assert!((f.a / a - 1.0).abs() < 5e-3, "{f:?}");
        // 0.2 starts 12 m/s above its trim and is still 3 % off at the end: not settled.
        assert_eq!(f.trims.len(), 3, "{f:?}");
        // One throttle only: not identified.
        let e = fit(&speed[..1000], &holds[..1]).expect_err("one throttle");
        assert!(e.0.contains("two or more"), "{e:?}");
    }
}
