//! Axes: how a data value becomes a position along an axis (linear or log10), and how an axis
//! range and its ticks are chosen from the data. Log axes clamp zero, negative and undefined
//! values to a floor one decade below the smallest positive value, so they stay visible.

use super::ticks;

/// Linear or log10.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    Linear,
    Log10,
}

/// What a figure asks of an axis.
#[derive(Debug, Clone)]
pub struct AxisSpec {
    pub label: String,
    pub kind: Kind,
    /// Ticks at integers only (generation or horizon counts).
    pub integer: bool,
    /// Values the range must include (e.g. 0).
    pub include: Vec<f64>,
    /// Fraction of the data span added on each side before the ticks are chosen (linear only).
    pub pad: f64,
}

impl AxisSpec {
    pub fn linear(label: &str) -> Self {
        Self {
            label: label.to_string(),
            kind: Kind::Linear,
            integer: false,
            include: vec![],
            pad: 0.0,
        }
    }

    pub fn log(label: &str) -> Self {
        Self {
            kind: Kind::Log10,
            ..Self::linear(label)
        }
    }

    pub fn integer(mut self) -> Self {
        self.integer = true;
        self
    }

    pub fn include(mut self, v: f64) -> Self {
        self.include.push(v);
        self
    }

    pub fn pad(mut self, fraction: f64) -> Self {
        self.pad = fraction;
        self
    }

    /// The log floor (log10 units) for these raw values, and whether any value needs it.
    pub fn floor_for(&self, values: impl Iterator<Item = f64>) -> (f64, bool) {
        if self.kind == Kind::Linear {
            return (0.0, false);
        }
        let mut min_pos = f64::INFINITY;
        let mut clamped = false;
        for v in values {
            if v.is_finite() && v > 0.0 {
                min_pos = min_pos.min(v);
            } else if v != f64::INFINITY {
                clamped = true;
            }
        }
        let floor = if min_pos.is_finite() {
            min_pos.log10().floor() - 1.0
        } else {
            -6.0
        };
        (floor.clamp(-300.0, 300.0), clamped)
    }
}

/// Maps a raw value to axis units (log10 for log axes); `None` if it cannot be drawn.
pub fn transform(kind: Kind, floor_t: f64, v: f64) -> Option<f64> {
    match kind {
        Kind::Linear => v.is_finite().then_some(v),
        Kind::Log10 if v == f64::INFINITY => None,
        Kind::Log10 if v.is_finite() && v > 0.0 => Some(v.log10().max(floor_t)),
        Kind::Log10 => Some(floor_t),
    }
}

/// A resolved axis: range in axis units and labelled ticks.
#[derive(Debug, Clone)]
pub struct Axis {
    pub kind: Kind,
    pub lo: f64,
    pub hi: f64,
    pub floor_t: f64,
    /// `(position in axis units, label markup)`.
    pub major: Vec<(f64, String)>,
    pub minor: Vec<f64>,
}

impl Axis {
    /// Raw value to axis units.
    pub fn t(&self, v: f64) -> Option<f64> {
        transform(self.kind, self.floor_t, v)
    }

    /// Axis units to a fraction of the axis length (0 at `lo`, 1 at `hi`).
    pub fn frac(&self, t: f64) -> f64 {
        (t - self.lo) / (self.hi - self.lo)
    }

    /// Chooses the range and ticks so that they cover `extent` (axis units) and `spec.include`,
    /// for an axis `length_px` pixels long.
    pub fn resolve(
        spec: &AxisSpec,
        extent: Option<(f64, f64)>,
        floor_t: f64,
        length_px: f64,
    ) -> Self {
        let max_ticks = ((length_px / 19.0) as usize).clamp(3, 12);
        let desired = ((length_px / 60.0).round() as usize).clamp(3, 8);
        let mut ext = extent;
        for v in &spec.include {
            if let Some(t) = transform(spec.kind, floor_t, *v) {
                ext = Some(ext.map_or((t, t), |(lo, hi)| (lo.min(t), hi.max(t))));
            }
        }
        let (lo, hi) = ext.unwrap_or((0.0, 1.0));
        match spec.kind {
            Kind::Linear => {
                let (lo, hi) = ticks::sanitize(lo, hi);
                let p = (hi - lo) * spec.pad;
                // Padding never pushes a one-signed range across zero.
                let plo = if lo >= 0.0 { (lo - p).max(0.0) } else { lo - p };
                let phi = if hi <= 0.0 { (hi + p).min(0.0) } else { hi + p };
                let t = ticks::fitted_ticks(plo, phi, max_ticks, desired, spec.integer);
                let step = if t.len() > 1 { t[1] - t[0] } else { 1.0 };
                let major = t
                    .iter()
                    .map(|v| (*v, super::svg::escape(&ticks::linear_label(*v, step))));
                let first = t.first().copied().unwrap_or(plo);
                let last = t.last().copied().unwrap_or(phi);
                Self::linear(first, last, major.collect())
            }
            Kind::Log10 => {
                let (e_lo, e_hi, major, minor) = ticks::log_ticks(lo, hi);
                Self {
                    kind: Kind::Log10,
                    lo: e_lo as f64,
                    hi: e_hi as f64,
                    floor_t,
                    major: major
                        .into_iter()
                        .map(|e| (e as f64, ticks::log_label(e)))
                        .collect(),
                    minor,
                }
            }
        }
    }

    /// A linear axis over exactly `[lo, hi]` with ticks at the multiples of `step` inside.
    pub fn fixed(lo: f64, hi: f64, step: f64) -> Self {
        let major = ticks::ticks_within(lo, hi, step)
            .into_iter()
            .map(|v| (v, super::svg::escape(&ticks::linear_label(v, step))))
            .collect();
        Self::linear(lo, hi, major)
    }

    fn linear(lo: f64, hi: f64, major: Vec<(f64, String)>) -> Self {
        Self {
            kind: Kind::Linear,
            lo,
            hi,
            floor_t: 0.0,
            major,
            minor: vec![],
        }
    }
}
