//! The closed form for [`LANES`] aircraft-controls at once, one per SIMD lane: the cost's inner
//! loop evaluates that many DE candidates together. Every stage is a loop over the lanes with
//! straight-line arithmetic (branches become selects), so the compiler packs it into vectors,
//! and the speed floor's two segments are chosen per sample by selecting their constants. The
//! rare near-singular case (`|2a + ic|` tiny, see [`ClosedArc`]) is reported per lane for the caller
//! to redo with the scalar [`ClosedArc`].
//! The stages take the number of lanes they compute, `W`, as a constant: all of them, or
//! the first half for a group of a few candidates.

// Index loops over lanes are the point: they are what the vectorizer packs.
#![allow(clippy::needless_range_loop)]

use super::{AircraftParams, ClosedArc, Control, State, TurnLaw, SERIES_EPS};
use crate::fastmath::{ln, sin_cos};

/// Candidates evaluated together.
pub const LANES: usize = 8;
/// One number per lane.
pub type Lanes = [f64; LANES];

/// [`LANES`] states, one per lane, stored field by field: what the lane loops read and write
/// whole (an array of [`State`]s would be taken apart and put together at every step).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StateLanes {
    pub v: Lanes,
    pub psi: Lanes,
    pub x: Lanes,
    pub y: Lanes,
    pub roll: Lanes,
}

impl StateLanes {
    /// `s` in every lane.
    pub fn splat(s: State) -> Self {
        Self {
            v: [s.v_mps; LANES],
            psi: [s.psi_rad; LANES],
            x: [s.x_m; LANES],
            y: [s.y_m; LANES],
            roll: [s.roll_rad; LANES],
        }
    }

    pub fn from_states(s: &[State; LANES]) -> Self {
        Self {
            v: s.map(|s| s.v_mps),
            psi: s.map(|s| s.psi_rad),
            x: s.map(|s| s.x_m),
            y: s.map(|s| s.y_m),
            roll: s.map(|s| s.roll_rad),
        }
    }

    pub fn lane(&self, l: usize) -> State {
        State::new(self.v[l], self.psi[l], self.x[l], self.y[l]).with_roll(self.roll[l])
    }

    pub fn set_lane(&mut self, l: usize, s: State) {
        (self.v[l], self.psi[l], self.x[l], self.y[l], self.roll[l]) =
            (s.v_mps, s.psi_rad, s.x_m, s.y_m, s.roll_rad);
    }

    pub fn to_states(&self) -> [State; LANES] {
        std::array::from_fn(|l| self.lane(l))
    }
}

/// Closed-form constants of one segment, per lane.
#[derive(Clone, Copy)]
struct SegLanes {
    v0: Lanes,
    a: Lanes,
    inv_v0: Lanes,
    k: Lanes,
    psi0: Lanes,
    b_re: Lanes,
    b_im: Lanes,
    i_re: Lanes,
    i_im: Lanes,
}

/// Constants of the segment starting at (v0, psi0, x0, y0) with acceleration a and turn
/// numerator c; `series[l]` is set where the closed form cannot be used.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn segment<const W: usize>(
    v0: &Lanes,
    psi0: &Lanes,
    x0: &Lanes,
    y0: &Lanes,
    a: &Lanes,
    c: &Lanes,
    psi0_sin_cos: Option<(f64, f64)>,
    series: &mut [bool; LANES],
) -> SegLanes {
    let (mut sn0, mut cs0) = ([0.0; LANES], [0.0; LANES]);
    match psi0_sin_cos {
        Some((sn, cs)) => (sn0, cs0) = ([sn; LANES], [cs; LANES]),
        None => {
            for l in 0..W {
                (sn0[l], cs0[l]) = sin_cos(psi0[l]);
            }
        }
    }
    // Field by field, not into a `SegLanes::default()`: zeroing that first was a call to
    // memset, per aircraft and step.
    let (mut inv_v0, mut k, mut b_re, mut b_im) =
        ([0.0; LANES], [0.0; LANES], [0.0; LANES], [0.0; LANES]);
    let (mut i_re, mut i_im) = ([0.0; LANES], [0.0; LANES]);
    for l in 0..W {
        let den = 4.0 * a[l] * a[l] + c[l] * c[l];
        let tiny = den < SERIES_EPS * SERIES_EPS;
        series[l] |= tiny;
        let den = if tiny { 1.0 } else { den };
        (i_re[l], i_im[l]) = (2.0 * a[l] / den, -c[l] / den);
        let (sn, cs) = (sn0[l], cs0[l]);
        let w2 = v0[l] * v0[l];
        inv_v0[l] = 1.0 / v0[l];
        k[l] = if a[l] == 0.0 {
            c[l] / v0[l]
        } else {
            c[l] / a[l]
        };
        b_re[l] = x0[l] - w2 * (cs * i_re[l] - sn * i_im[l]);
        b_im[l] = y0[l] - w2 * (cs * i_im[l] + sn * i_re[l]);
    }
    SegLanes {
        v0: *v0,
        a: *a,
        inv_v0,
        k,
        psi0: *psi0,
        b_re,
        b_im,
        i_re,
        i_im,
    }
}

/// (v, psi, x, y) of every lane at local times `t` on segment `s`.
#[inline(always)]
fn eval<const W: usize>(s: &SegLanes, t: &Lanes) -> [Lanes; 4] {
    let mut out = [[0.0; LANES]; 4];
    for l in 0..W {
        let v = s.v0[l] + s.a[l] * t[l];
        // psi - psi0 = k ln(v / v0), or k t at constant speed (ln(1) = 0 is then computed and
        // discarded: selecting keeps the loop free of branches).
        let logarithmic = s.k[l] * ln(v * s.inv_v0[l]);
        let linear = s.k[l] * t[l];
        let psi = s.psi0[l] + if s.a[l] == 0.0 { linear } else { logarithmic };
        let (sn, cs) = sin_cos(psi);
        let v2 = v * v;
        out[0][l] = v;
        out[1][l] = psi;
        out[2][l] = s.b_re[l] + v2 * (cs * s.i_re[l] - sn * s.i_im[l]);
        out[3][l] = s.b_im[l] + v2 * (cs * s.i_im[l] + sn * s.i_re[l]);
    }
    out
}

/// `b` if `m`, else `a`, by masking bits: a select the compiler cannot turn into a load from
/// a selected address (which becomes a gather).
#[inline(always)]
fn blend(m: bool, a: f64, b: f64) -> f64 {
    let mask = 0u64.wrapping_sub(m as u64);
    f64::from_bits((a.to_bits() & !mask) | (b.to_bits() & mask))
}

/// Samples evaluated together: their long dependency chains (logarithm, then sine and
/// cosine, then position) are independent, so the CPU overlaps them. Five makes the default
/// ten samples a step two whole blocks; four made three, the last half of it a repeated sample
/// computed for nothing, and the arcs 10 % slower (`cargo bench --bench horizon`).
pub const BLOCK: usize = 5;

/// Evaluate [`eval`] at `t = q dt`, `q = 1..=count`, into `xs[q - 1]`, `ys[q - 1]`, on `first`
/// or (with `TAIL`, per lane, after `t_floor`) on `tail` at local time `t - t_floor`: the same
/// arithmetic value for value as [`eval`] on the lane's segment. Returns `(v, psi, x, y)` at
/// `q = count`.
#[inline(always)]
fn sample_blocks<const TAIL: bool, const B: usize, const W: usize>(
    first: &SegLanes,
    tail: &SegLanes,
    t_floor: &Lanes,
    dt: f64,
    count: usize,
    xs: &mut [Lanes],
    ys: &mut [Lanes],
) -> [Lanes; 4] {
    let mut last = [[0.0; LANES]; 4];
    let mut q0 = 1;
    while q0 <= count {
        // A short last block repeats its last sample (computed, not stored).
        let len = B.min(count + 1 - q0);
        let t: [f64; B] = std::array::from_fn(|j| (q0 + j).min(count) as f64 * dt);
        let mut v = [[0.0; LANES]; B];
        let mut psi = [[0.0; LANES]; B];
        let mut x = [[0.0; LANES]; B];
        let mut y = [[0.0; LANES]; B];
        for j in 0..B {
            for l in 0..W {
                let tl = TAIL && t[j] > t_floor[l];
                let pick = |a: &Lanes, b: &Lanes| blend(tl, a[l], b[l]);
                let local = if tl { t[j] - t_floor[l] } else { t[j] };
                let (v0, acc, k) = (
                    pick(&first.v0, &tail.v0),
                    pick(&first.a, &tail.a),
                    pick(&first.k, &tail.k),
                );
                let vq = v0 + acc * local;
                let logarithmic = k * ln(vq * pick(&first.inv_v0, &tail.inv_v0));
                let linear = k * local;
                v[j][l] = vq;
                psi[j][l] =
                    pick(&first.psi0, &tail.psi0) + if acc == 0.0 { linear } else { logarithmic };
            }
        }
        for j in 0..B {
            for l in 0..W {
                let tl = TAIL && t[j] > t_floor[l];
                let pick = |a: &Lanes, b: &Lanes| blend(tl, a[l], b[l]);
                let (i_re, i_im) = (pick(&first.i_re, &tail.i_re), pick(&first.i_im, &tail.i_im));
                let (sn, cs) = sin_cos(psi[j][l]);
                let v2 = v[j][l] * v[j][l];
                x[j][l] = pick(&first.b_re, &tail.b_re) + v2 * (cs * i_re - sn * i_im);
                y[j][l] = pick(&first.b_im, &tail.b_im) + v2 * (cs * i_im + sn * i_re);
            }
            // Stored sample by sample: a copy of the block's first `len` samples would be a
            // call to memmove (its length is only known at run time).
            if j < len {
                xs[q0 - 1 + j] = x[j];
                ys[q0 - 1 + j] = y[j];
            }
        }
        let j = len - 1;
        last = [v[j], psi[j], x[j], y[j]];
        q0 += len;
    }
    last
}

/// Fly `LANES` aircraft from `start` under `u` (per lane) and sample each at `t = q dt`,
/// `q = 1..=count`, into `xs[q - 1]`, `ys[q - 1]`. Returns the end states (at `count * dt`) and,
/// per lane, whether the closed form was unusable there (then the lane's samples are invalid and
/// the caller must use the scalar [`ClosedArc`]; [`resample_lane`] does that).
#[inline(always)]
pub fn sample_lanes(
    p: &AircraftParams,
    start: &[State; LANES],
    u: &[Control; LANES],
    dt: f64,
    count: usize,
    xs: &mut [Lanes],
    ys: &mut [Lanes],
) -> ([State; LANES], [bool; LANES]) {
    let (end, series, _) = sample_lanes_from::<BLOCK, LANES>(
        p,
        &StateLanes::from_states(start),
        None,
        &ControlLanes::from_controls(u),
        dt,
        count,
        xs,
        ys,
    );
    (end.to_states(), series)
}

/// [`LANES`] controls, one per lane, stored field by field (see [`StateLanes`]).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ControlLanes {
    pub thrust: Lanes,
    pub roll: Lanes,
}

impl ControlLanes {
    pub fn from_controls(u: &[Control; LANES]) -> Self {
        Self {
            thrust: u.map(|u| u.thrust_n),
            roll: u.map(|u| u.roll_rad),
        }
    }

    pub fn lane(&self, l: usize) -> Control {
        Control::new(self.thrust[l], self.roll[l])
    }
}

/// As [`sample_lanes`], with `start_sin_cos = Some(sin_cos(psi))` when every lane starts at
/// the same heading `psi` (the first step of a horizon: computed once, not per call), and
/// `B` samples evaluated together ([`BLOCK`]; 1 when only the end is asked for). The same
/// bits either way. Also returns, per lane, a bound of the acceleration along the whole arc,
/// `sqrt(a^2 + c^2)`, m/s^2: the arc's speed changes at `a` (0 at the floor) while it turns
/// at `psi' = c / v`, an acceleration of `c` across the track. Only the first `W` lanes
/// (at most [`LANES`]) are computed: the numbers of the others are zeros, not theirs.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub fn sample_lanes_from<const B: usize, const W: usize>(
    p: &AircraftParams,
    start: &StateLanes,
    start_sin_cos: Option<(f64, f64)>,
    u: &ControlLanes,
    dt: f64,
    count: usize,
    xs: &mut [Lanes],
    ys: &mut [Lanes],
) -> (StateLanes, [bool; LANES], Lanes) {
    let (mut v0, mut psi0, mut x0, mut y0, mut a, mut c) = (
        [0.0; LANES],
        [0.0; LANES],
        [0.0; LANES],
        [0.0; LANES],
        [0.0; LANES],
        [0.0; LANES],
    );
    let mut t_floor = [0.0; LANES];
    for l in 0..W {
        v0[l] = start.v[l].max(p.speed_min_mps);
        psi0[l] = start.psi[l];
        x0[l] = start.x[l];
        y0[l] = start.y[l];
        let acc = p.accel(u.thrust[l]);
        // Already at the floor with thrust below drag: it stays there.
        a[l] = if acc < 0.0 && v0[l] <= p.speed_min_mps {
            0.0
        } else {
            acc
        };
        let (sn, cs) = sin_cos(u.roll[l]);
        c[l] = p.g_mps2
            * if p.turn_law == TurnLaw::Tan {
                sn / cs
            } else {
                sn
            };
        t_floor[l] = if a[l] < 0.0 {
            (p.speed_min_mps - v0[l]) / a[l]
        } else {
            f64::INFINITY
        };
    }
    let mut series = [false; LANES];
    let first = segment::<W>(&v0, &psi0, &x0, &y0, &a, &c, start_sin_cos, &mut series);
    let end_t = count as f64 * dt;
    let last = if t_floor[..W].iter().all(|&t| t >= end_t) {
        // No lane meets the speed floor within the samples: one segment, nothing to select.
        sample_blocks::<false, B, W>(&first, &first, &t_floor, dt, count, xs, ys)
    } else {
        // The tail at the floor speed, from the state where the floor is met (lanes that never
        // meet it get a tail from the end, which they never use).
        let mut tf = [0.0; LANES];
        for l in 0..W {
            tf[l] = t_floor[l].min(end_t);
        }
        let at_floor = eval::<W>(&first, &tf);
        let vmin = [p.speed_min_mps; LANES];
        let zero = [0.0; LANES];
        let mut tail_series = [false; LANES];
        let tail = segment::<W>(
            &vmin,
            &at_floor[1],
            &at_floor[2],
            &at_floor[3],
            &zero,
            &c,
            None,
            &mut tail_series,
        );
        for l in 0..W {
            series[l] |= tail_series[l] && t_floor[l] < end_t;
        }
        sample_blocks::<true, B, W>(&first, &tail, &t_floor, dt, count, xs, ys)
    };
    let [v, psi, x, y] = last;
    let end = StateLanes {
        v,
        psi,
        x,
        y,
        roll: [0.0; LANES],
    };
    let mut max_accel = [0.0; LANES];
    for l in 0..W {
        max_accel[l] = (a[l] * a[l] + c[l] * c[l]).sqrt();
    }
    (end, series, max_accel)
}

/// Redo lane `l` of a [`sample_lanes`] call with the scalar [`ClosedArc`] (for lanes it flagged).
pub fn resample_lane(
    p: &AircraftParams,
    start: &State,
    u: &Control,
    dt: f64,
    l: usize,
    xs: &mut [Lanes],
    ys: &mut [Lanes],
) -> State {
    let arc = ClosedArc::new(p, start, u);
    let mut s = *start;
    for q in 1..=xs.len().min(ys.len()) {
        s = arc.at(q as f64 * dt);
        xs[q - 1][l] = s.x_m;
        ys[q - 1][l] = s.y_m;
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn lanes_agree_with_the_scalar_closed_form() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        for law in [TurnLaw::Sin, TurnLaw::Tan] {
            let p = AircraftParams {
                turn_law: law,
                ..Default::default()
            };
            for round in 0..300 {
                let mut start = [State::default(); LANES];
                let mut u = [Control::default(); LANES];
                for l in 0..LANES {
                    start[l] = State::new(
                        rng.random_range(0.5..10.0),
                        rng.random_range(-7.0..7.0),
                        rng.random_range(-9.0..9.0),
                        4.0,
                    );
                    u[l] = match (round + l) % 9 {
                        0 => Control::new(2000.0, 0.0),         // straight
                        1 => Control::new(2000.0, 0.5),         // constant-speed turn
                        2 => Control::new(2000.0 + 1e-7, 1e-9), // near-singular: scalar
                        3 => Control::new(0.0, 0.3),            // meets the floor
                        _ => {
                            Control::new(rng.random_range(0.0..6000.0), rng.random_range(-1.0..1.0))
                        }
                    };
                }
                let (mut xs, mut ys) = ([[0.0; LANES]; 10], [[0.0; LANES]; 10]);
                let (mut end, series) = sample_lanes(&p, &start, &u, 0.1, 10, &mut xs, &mut ys);
                for l in 0..LANES {
                    if series[l] {
                        end[l] = resample_lane(&p, &start[l], &u[l], 0.1, l, &mut xs, &mut ys);
                    }
                    let arc = ClosedArc::new(&p, &start[l], &u[l]);
                    for q in 1..=10 {
                        let want = arc.at(q as f64 * 0.1);
                        assert!(
                            (xs[q - 1][l] - want.x_m).abs() < 1e-9
                                && (ys[q - 1][l] - want.y_m).abs() < 1e-9,
                            "{:?} {:?} q {q}",
                            start[l],
                            u[l]
                        );
                    }
                    let want = arc.at(1.0);
                    assert!(
                        (end[l].v_mps - want.v_mps).abs() < 1e-12
                            && (end[l].psi_rad - want.psi_rad).abs() < 1e-12
                    );
                }
            }
        }
    }
}
