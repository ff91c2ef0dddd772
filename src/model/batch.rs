//! Many arcs sampled at once: the cost's inner loop. Each sample's parameters (its segment's
//! closed-form constants and its local time) are laid out in flat arrays, and one loop over all
//! samples of all aircraft evaluates the closed form with [`crate::fastmath`]. The samples are
//! independent, so the loop vectorizes and the long `ln` / `sin_cos` dependency chains of
//! different samples overlap; on x86-64 CPUs with AVX2 the same loop is also compiled for 256-bit
//! vectors and chosen at run time (no fused multiply-add is used, so both paths give
//! bit-identical results).

use super::{Arc, Segment};
use crate::fastmath::{ln, sin_cos};

/// A reusable batch of arc samples; allocates only while growing.
#[derive(Debug, Default, Clone)]
pub struct ArcBatch {
    t: Vec<f64>,
    v0: Vec<f64>,
    a: Vec<f64>,
    inv_v0: Vec<f64>,
    k: Vec<f64>,
    psi0: Vec<f64>,
    b_re: Vec<f64>,
    b_im: Vec<f64>,
    i_re: Vec<f64>,
    i_im: Vec<f64>,
    /// Samples whose segment needs the series form: (index, segment, local time).
    series: Vec<(usize, Segment, f64)>,
    /// Results: position, speed and heading of every queued sample.
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub v: Vec<f64>,
    pub psi: Vec<f64>,
}

/// Constants of one segment as the kernel uses them.
struct Consts {
    v0: f64,
    a: f64,
    inv_v0: f64,
    k: f64,
    psi0: f64,
    b_re: f64,
    b_im: f64,
    i_re: f64,
    i_im: f64,
}

impl Consts {
    fn of(s: &Segment) -> Self {
        // z(t) = z0 + (v^2 e^{i psi} - v0^2 e^{i psi0}) / (2a + ic) = b + v^2 e^{i psi} inv.
        let w2 = s.v0 * s.v0;
        Self {
            v0: s.v0,
            a: s.a,
            inv_v0: 1.0 / s.v0,
            k: s.k,
            psi0: s.psi0,
            b_re: s.x0 - w2 * (s.cos0 * s.inv_re - s.sin0 * s.inv_im),
            b_im: s.y0 - w2 * (s.cos0 * s.inv_im + s.sin0 * s.inv_re),
            i_re: s.inv_re,
            i_im: s.inv_im,
        }
    }
}

impl ArcBatch {
    pub fn new() -> Self {
        Self::default()
    }

    /// Forget the queued samples (keeps the memory).
    pub fn clear(&mut self) {
        for v in [
            &mut self.t,
            &mut self.v0,
            &mut self.a,
            &mut self.inv_v0,
            &mut self.k,
            &mut self.psi0,
            &mut self.b_re,
            &mut self.b_im,
            &mut self.i_re,
            &mut self.i_im,
        ] {
            v.clear();
        }
        self.series.clear();
    }

    /// Number of queued samples.
    pub fn len(&self) -> usize {
        self.t.len()
    }

    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// Queue the samples of `arc` at `t = q dt`, `q = 1..=count`; returns the index of the first.
    pub fn push(&mut self, arc: &Arc, dt: f64, count: usize) -> usize {
        let first = self.len();
        // Samples 1..split lie on the first segment, split..=count on the tail (if any).
        let split = match &arc.tail {
            Some(_) if count as f64 * dt > arc.t_floor => {
                ((arc.t_floor / dt).floor() as usize).min(count) + 1
            }
            _ => count + 1,
        };
        self.push_range(&arc.first, dt, 0.0, 1..split);
        if let Some(tail) = &arc.tail {
            self.push_range(tail, dt, arc.t_floor, split..count + 1);
        }
        first
    }

    /// Queue samples `q` in `range` of one segment, at local time `q dt - t_offset`.
    fn push_range(&mut self, seg: &Segment, dt: f64, t_offset: f64, range: std::ops::Range<usize>) {
        if range.is_empty() {
            return;
        }
        let start = self.len();
        let c = Consts::of(seg);
        let end = start + range.len();
        for (v, value) in [
            (&mut self.v0, c.v0),
            (&mut self.a, c.a),
            (&mut self.inv_v0, c.inv_v0),
            (&mut self.k, c.k),
            (&mut self.psi0, c.psi0),
            (&mut self.b_re, c.b_re),
            (&mut self.b_im, c.b_im),
            (&mut self.i_re, c.i_re),
            (&mut self.i_im, c.i_im),
        ] {
            v.resize(end, value);
        }
        self.t
            .extend(range.clone().map(|q| q as f64 * dt - t_offset));
        if seg.series {
            for (e, q) in (start..end).zip(range) {
                self.series.push((e, *seg, q as f64 * dt - t_offset));
            }
        }
    }

    /// Evaluate every queued sample into `x`, `y`, `v`, `psi`.
    pub fn run(&mut self) {
        let n = self.len();
        for out in [&mut self.x, &mut self.y, &mut self.v, &mut self.psi] {
            out.resize(n, 0.0);
        }
        #[cfg(target_arch = "x86_64")]
        {
            if std::is_x86_feature_detected!("avx2") {
                // SAFETY: the CPU supports AVX2, checked just above.
                unsafe { self.kernel_avx2() };
            } else {
                self.kernel();
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        self.kernel();
        for &(e, seg, t) in &self.series {
            let s = seg.at(t);
            (self.x[e], self.y[e], self.v[e], self.psi[e]) = (s.x_m, s.y_m, s.v_mps, s.psi_rad);
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn kernel_avx2(&mut self) {
        self.kernel();
    }

    #[inline(always)]
    fn kernel(&mut self) {
        let n = self.len();
        let (t, v0, a, inv_v0, k, psi0) = (
            &self.t[..n],
            &self.v0[..n],
            &self.a[..n],
            &self.inv_v0[..n],
            &self.k[..n],
            &self.psi0[..n],
        );
        let (b_re, b_im, i_re, i_im) = (
            &self.b_re[..n],
            &self.b_im[..n],
            &self.i_re[..n],
            &self.i_im[..n],
        );
        let (x, y, v, psi) = (
            &mut self.x[..n],
            &mut self.y[..n],
            &mut self.v[..n],
            &mut self.psi[..n],
        );
        // Three passes with short dependency chains each (speed and heading; sin_cos; position),
        // so that the out-of-order core overlaps many samples instead of waiting on one chain.
        for e in 0..n {
            let ve = v0[e] + a[e] * t[e];
            // psi - psi0 = k ln(v / v0), or k t at constant speed (then ln(1) = 0 is computed
            // and discarded: selecting keeps the loop free of branches).
            let logarithmic = k[e] * ln(ve * inv_v0[e]);
            let linear = k[e] * t[e];
            v[e] = ve;
            psi[e] = psi0[e] + if a[e] == 0.0 { linear } else { logarithmic };
        }
        for e in 0..n {
            (x[e], y[e]) = sin_cos(psi[e]);
        }
        for e in 0..n {
            let (sn, cs) = (x[e], y[e]);
            let v2 = v[e] * v[e];
            x[e] = b_re[e] + v2 * (cs * i_re[e] - sn * i_im[e]);
            y[e] = b_im[e] + v2 * (cs * i_im[e] + sn * i_re[e]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{AircraftParams, Control, State};
    use rand::{Rng, SeedableRng};

    #[test]
    fn batch_agrees_with_the_closed_form() {
        let p = AircraftParams::default();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let mut batch = ArcBatch::new();
        let mut arcs = Vec::new();
        for i in 0..200 {
            let s = State::new(
                rng.random_range(0.5..10.0),
                rng.random_range(-7.0..7.0),
                3.0,
                -2.0,
            );
            // Include the special cases: trim (straight), and nearly trim (series).
            let u = match i % 10 {
                0 => Control::new(2000.0, 0.0),
                1 => Control::new(2000.0 + 1e-6, 1e-9),
                2 => Control::new(2000.0, 0.4),
                _ => Control::new(rng.random_range(0.0..6000.0), rng.random_range(-1.0..1.0)),
            };
            let arc = Arc::new(&p, &s, &u);
            let first = batch.push(&arc, 0.1, 10);
            arcs.push((arc, first));
        }
        batch.run();
        for (arc, first) in &arcs {
            for q in 1..=10 {
                let want = arc.at(q as f64 * 0.1);
                let e = first + q - 1;
                assert!(
                    (batch.x[e] - want.x_m).abs() < 1e-9 && (batch.y[e] - want.y_m).abs() < 1e-9
                );
                assert!(
                    (batch.v[e] - want.v_mps).abs() < 1e-12
                        && (batch.psi[e] - want.psi_rad).abs() < 1e-12
                );
            }
        }
    }
}
