//! Axis tick values: "nice" linear ticks (steps of 1, 2 or 5 times a power of ten) and decade
//! ticks for log10 axes, with their labels.

/// A step of 1, 2 or 5 times a power of ten, close to `span / target`.
pub fn nice_step(span: f64, target: usize) -> f64 {
    let span = if span.is_finite() && span > 0.0 {
        span
    } else {
        1.0
    };
    let raw = span / target.max(1) as f64;
    let mag = 10f64.powf(raw.log10().floor());
    let f = raw / mag;
    let nice = if f <= 1.0 + 1e-9 {
        1.0
    } else if f <= 2.0 + 1e-9 {
        2.0
    } else if f <= 5.0 + 1e-9 {
        5.0
    } else {
        10.0
    };
    nice * mag
}

/// Makes `(lo, hi)` finite, ordered and of non-zero width.
pub fn sanitize(lo: f64, hi: f64) -> (f64, f64) {
    let (lo, hi) = match (lo.is_finite(), hi.is_finite()) {
        (true, true) => (lo.min(hi), lo.max(hi)),
        (true, false) => (lo, lo),
        (false, true) => (hi, hi),
        (false, false) => (0.0, 1.0),
    };
    if hi - lo > 1e-12 * lo.abs().max(hi.abs()).max(1e-300) {
        (lo, hi)
    } else {
        let d = if lo == 0.0 { 1.0 } else { lo.abs() * 0.1 };
        (lo - d, hi + d)
    }
}

/// Multiples of `step` inside `[lo, hi]` (with a little tolerance at the ends).
pub fn ticks_within(lo: f64, hi: f64, step: f64) -> Vec<f64> {
    let first = (lo / step - 1e-9).ceil();
    let last = (hi / step + 1e-9).floor();
    if !(first.is_finite() && last.is_finite()) || last - first > 1000.0 {
        return vec![lo, hi];
    }
    (first as i64..=last as i64)
        .map(|i| clean(i as f64 * step, step))
        .collect()
}

/// Nice ticks that cover `[lo, hi]`: the first is <= lo and the last >= hi. `integer` forces a
/// step of at least 1.
pub fn nice_ticks(lo: f64, hi: f64, target: usize, integer: bool) -> Vec<f64> {
    let (lo, hi) = sanitize(lo, hi);
    let mut step = nice_step(hi - lo, target);
    if integer {
        step = step.max(1.0).round();
    }
    let first = (lo / step + 1e-9).floor();
    let last = (hi / step - 1e-9).ceil();
    if !(first.is_finite() && last.is_finite()) || last - first > 1000.0 {
        return vec![lo, hi];
    }
    let last = last.max(first + 1.0);
    (first as i64..=last as i64)
        .map(|i| clean(i as f64 * step, step))
        .collect()
}

/// Nice covering ticks that waste the least of the axis: tries tick counts up to `max_ticks`
/// and keeps the set whose span is closest to the data's, preferring a count near `desired`.
pub fn fitted_ticks(lo: f64, hi: f64, max_ticks: usize, desired: usize, integer: bool) -> Vec<f64> {
    let (lo, hi) = sanitize(lo, hi);
    let max_ticks = max_ticks.max(3);
    let mut best: Option<(f64, usize, Vec<f64>)> = None;
    for target in 1..max_ticks {
        let t = nice_ticks(lo, hi, target, integer);
        if t.len() > max_ticks && best.is_some() {
            continue;
        }
        let waste = (t[t.len() - 1] - t[0]) / (hi - lo) - 1.0;
        let off = t.len().abs_diff(desired);
        let better = match &best {
            None => true,
            Some((w, o, _)) => waste < w - 1e-9 || (waste <= w + 1e-9 && off < *o),
        };
        if better {
            best = Some((waste, off, t));
        }
    }
    best.map_or_else(|| nice_ticks(lo, hi, desired, integer), |b| b.2)
}

/// Rounds away floating-point fuzz like `0.30000000000000004` and `-0`.
fn clean(v: f64, step: f64) -> f64 {
    if v.abs() < step * 1e-6 {
        0.0
    } else {
        let scale = 10f64.powi(decimals(step) as i32 + 3);
        (v * scale).round() / scale
    }
}

/// Decimals needed to print multiples of `step`.
fn decimals(step: f64) -> usize {
    if step >= 1.0 || !step.is_finite() || step <= 0.0 {
        0
    } else {
        ((-step.log10() - 1e-9).ceil() as usize).min(9)
    }
}

/// Label of the linear tick `v` on an axis with tick spacing `step`.
pub fn linear_label(v: f64, step: f64) -> String {
    if v.abs() < step * 1e-6 {
        return "0".to_string();
    }
    if v.abs() >= 1e6 || v.abs() < 1e-4 {
        return format!("{v:.2e}");
    }
    format!("{:.*}", decimals(step), v)
}

/// Decade ticks of a log10 axis over the exponents `[t_lo, t_hi]` (log10 of the data): returns
/// the covering range `(e_lo, e_hi)`, the labelled exponents, and minor ticks (in log10 units).
pub fn log_ticks(t_lo: f64, t_hi: f64) -> (i32, i32, Vec<i32>, Vec<f64>) {
    let (t_lo, t_hi) = sanitize(t_lo, t_hi);
    let mut e_lo = (t_lo + 1e-9).floor().clamp(-300.0, 300.0) as i32;
    let mut e_hi = (t_hi - 1e-9).ceil().clamp(-300.0, 300.0) as i32;
    if e_hi <= e_lo {
        e_hi = e_lo + 1;
    }
    let n = e_hi - e_lo;
    let step = match n {
        0..=8 => 1,
        9..=16 => 2,
        17..=40 => 5,
        _ => (n + 7) / 8,
    };
    e_lo = e_lo.div_euclid(step) * step;
    e_hi = -((-e_hi).div_euclid(step) * step);
    let major: Vec<i32> = (e_lo..=e_hi).step_by(step as usize).collect();
    let mut minor = Vec::new();
    if step == 1 && n <= 6 {
        for e in e_lo..e_hi {
            for m in 2..=9 {
                minor.push(e as f64 + (m as f64).log10());
            }
        }
    } else if step > 1 {
        minor.extend((e_lo..=e_hi).map(|e| e as f64));
    }
    (e_lo, e_hi, major, minor)
}

/// Label markup of the decade `10^e` (a superscript `<tspan>`).
pub fn log_label(e: i32) -> String {
    format!(r#"10<tspan dy="-5" font-size="8">{e}</tspan>"#)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nice_ticks_cover_the_range() {
        let cases = [
            (0.0, 1.0),
            (0.13, 0.87),
            (-3.2, 47.9),
            (1234.0, 1239.5),
            (-1e5, 3e6),
            (5.0, 5.0),
            (f64::NAN, 2.0),
            (7.0, -2.0),
            (0.0, 60.0),
            (-60.0, 60.0),
        ];
        for (lo, hi) in cases {
            let t = nice_ticks(lo, hi, 6, false);
            assert!(t.len() >= 2 && t.len() <= 13, "{lo} {hi}: {t:?}");
            let (slo, shi) = sanitize(lo, hi);
            assert!(t[0] <= slo && *t.last().unwrap() >= shi, "{lo} {hi}: {t:?}");
            let step = t[1] - t[0];
            let mant = step / 10f64.powf(step.log10().floor());
            assert!(
                [1.0, 2.0, 5.0, 10.0]
                    .iter()
                    .any(|m| (mant - m).abs() < 1e-6),
                "{t:?}"
            );
            for w in t.windows(2) {
                assert!(((w[1] - w[0]) - step).abs() < step * 1e-6, "{t:?}");
            }
        }
        assert_eq!(
            nice_ticks(0.0, 60.0, 6, false),
            vec![0.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0]
        );
        assert_eq!(nice_ticks(0.0, 3.0, 6, true), vec![0.0, 1.0, 2.0, 3.0]);
        assert_eq!(nice_ticks(0.1, 0.3, 2, false), vec![0.1, 0.2, 0.3]);
        assert_eq!(linear_label(0.30000000000000004, 0.1), "0.3");
        assert_eq!(linear_label(-0.0, 1.0), "0");
        assert_eq!(ticks_within(-0.5, 2.5, 1.0), vec![0.0, 1.0, 2.0]);
        assert_eq!(
            fitted_ticks(-60.0, 60.0, 7, 3, false),
            vec![-60.0, -40.0, -20.0, 0.0, 20.0, 40.0, 60.0]
        );
        assert_eq!(
            fitted_ticks(0.0, 6000.0, 7, 3, false),
            vec![0.0, 2000.0, 4000.0, 6000.0]
        );
        for (lo, hi) in [(0.0, 42.3), (-3.2, 47.9), (1e-3, 7.7)] {
            let t = fitted_ticks(lo, hi, 8, 5, false);
            assert!(
                t[0] <= lo && *t.last().unwrap() >= hi && t.len() <= 8,
                "{t:?}"
            );
        }
    }

    #[test]
    fn log_ticks_cover_decades() {
        let (lo, hi, major, _) = log_ticks(-3.0, 12.0);
        assert!(lo <= -3 && hi >= 12);
        assert!(major.len() <= 10 && major[0] == lo && *major.last().unwrap() == hi);
        let (lo, hi, major, minor) = log_ticks(0.2, 0.2);
        assert_eq!((lo, hi, major), (0, 1, vec![0, 1]));
        assert_eq!(minor.len(), 8);
    }
}
