//! DE/rand/1/bin's trials ([`Generations::trials`]) in vectors, chosen at run time: AVX-512,
//! eight coordinates a register, or AVX2, four. Each does the portable loop's operations lane
//! by lane, in the same order and with the same roundings, so every build makes the same bits;
//! the tests check that against the portable loop. The AVX-512 build also draws each chunk's
//! picks of r1, r2, r3 eight members at once ([`picks_avx512`]); the others share
//! [`Generations::picks`]. Not here: the costs and the selection.

#[cfg(test)]
use super::Span;
use super::{Generations, TrialStream, CHUNK, SPAN};

/// The build that makes the trials.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
#[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
pub(super) enum Build {
    Portable,
    /// AVX2: a span in two registers.
    Avx2,
    /// AVX-512 F, VL, DQ and BW, which every AVX-512 CPU since Skylake-SP has (with F alone
    /// `cargo bench`'s DE-alone line was 11 % slower).
    Avx512,
}

impl Build {
    /// The widest build this CPU runs.
    pub(super) fn detect() -> Self {
        #[cfg(target_arch = "x86_64")]
        {
            if std::is_x86_feature_detected!("avx512f")
                && std::is_x86_feature_detected!("avx512vl")
                && std::is_x86_feature_detected!("avx512dq")
                && std::is_x86_feature_detected!("avx512bw")
            {
                return Self::Avx512;
            }
            if std::is_x86_feature_detected!("avx2") {
                return Self::Avx2;
            }
        }
        Self::Portable
    }
}

/// The trials of `count` members from `first` in round `round` into `out`, as
/// [`Generations::trials`] makes them, by `g`'s build.
#[inline(always)]
pub(super) fn trials(g: &Generations, round: u64, first: usize, count: usize, out: &mut [f64]) {
    match g.build {
        // SAFETY: `Build::detect` chose the build where the CPU has its features.
        #[cfg(target_arch = "x86_64")]
        Build::Avx512 => unsafe { trials_avx512(g, round, first, count, out) },
        #[cfg(target_arch = "x86_64")]
        Build::Avx2 => unsafe { trials_avx2(g, round, first, count, out) },
        _ => g.trials(round, first, count, out),
    }
}

/// [`Generations::trials`] in AVX-512 vectors, the same bits: a span's eight words of the
/// trial's stream at once ([`words_avx512`]), its four rows loaded straight into registers.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512vl,avx512dq,avx512bw")]
pub(super) unsafe fn trials_avx512(
    g: &Generations,
    round: u64,
    first: usize,
    count: usize,
    out: &mut [f64],
) {
    use std::arch::x86_64::*;
    let (dim, stride) = (g.dim, g.stride);
    let src = g.view(round as usize + 1);
    let picks = picks_avx512(g, round, first, count, src);
    for (l, row) in out.chunks_exact_mut(dim).take(count).enumerate() {
        let (s, r1, r2, r3, forced) = picks[l];
        let rows = [first + l, r1, r2, r3].map(|m| src[m * stride..][..stride].as_ptr());
        for (span, keys) in g.keys.iter().enumerate() {
            let d0 = span * SPAN;
            // SAFETY (the loads): rows and bounds are padded to whole spans. No closure here:
            // one would not have the target features, and each load would be a call.
            let t = [
                _mm512_loadu_pd(rows[0].add(d0)),
                _mm512_loadu_pd(rows[1].add(d0)),
                _mm512_loadu_pd(rows[2].add(d0)),
                _mm512_loadu_pd(rows[3].add(d0)),
            ];
            let words = words_avx512(s, _mm512_loadu_si512(keys.as_ptr().cast()));
            // Where the portable loop leaves a coin or bounce at 0 (past the row's last
            // coordinate), this has a random one: it only makes padding, never stored.
            let v = mix_avx512(
                t,
                _mm512_loadu_pd(g.lo.as_ptr().add(d0)),
                _mm512_loadu_pd(g.hi.as_ptr().add(d0)),
                _mm512_castsi512_si256(words),
                _mm512_extracti64x4_epi64::<1>(words),
                forced.wrapping_sub(d0),
                g.f,
                g.cr_below,
            );
            // One store, masked to the row's end (a copy of a variable length would be a
            // call to memmove).
            let n = (dim - d0).min(SPAN);
            let out = &mut row[d0..d0 + n];
            _mm512_mask_storeu_pd(out.as_mut_ptr(), 0xff >> (SPAN - n), v);
        }
    }
}

/// [`Generations::picks`] of the `count` members from `first` in AVX-512 vectors, one member
/// a lane, the same numbers: each member's stream, its first two words, and r1, r2, r3 and the
/// forced coordinate from them. The rows each trial mixes are prefetched as there.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512vl,avx512dq,avx512bw")]
#[inline]
unsafe fn picks_avx512(
    g: &Generations,
    round: u64,
    first: usize,
    count: usize,
    src: &[f64],
) -> [super::Pick; CHUNK] {
    use std::arch::x86_64::*;
    let set = |x: u64| _mm512_set1_epi64(x as i64);
    let lanes = _mm512_setr_epi64(0, 1, 2, 3, 4, 5, 6, 7);
    let member = _mm512_add_epi64(set(first as u64), lanes);
    // TrialStream::new: two SplitMix64 finalizers (`mix64`).
    let mix = |z: __m512i| {
        let z = _mm512_xor_si512(z, _mm512_srli_epi64::<30>(z));
        let z = _mm512_mullo_epi64(z, set(0xbf58_476d_1ce4_e5b9));
        let z = _mm512_xor_si512(z, _mm512_srli_epi64::<27>(z));
        let z = _mm512_mullo_epi64(z, set(0x94d0_49bb_1331_11eb));
        _mm512_xor_si512(z, _mm512_srli_epi64::<31>(z))
    };
    let s = mix(_mm512_xor_si512(
        set(g.key),
        mix(_mm512_xor_si512(set(round << 32), member)),
    ));
    let word = |k: u64| {
        fold_avx512(_mm512_add_epi64(
            s,
            set((k + 1).wrapping_mul(TrialStream::P0)),
        ))
    };
    let (w0, w1) = (word(0), word(1));
    // `below`: the high 32 bits of a 32-bit number times n; the low halves of w0 and w1 are
    // the low 32 bits `_mm512_mul_epu32` reads.
    let below =
        |bits: __m512i, n: usize| _mm512_srli_epi64::<32>(_mm512_mul_epu32(bits, set(n as u64)));
    // Add 1 where `r >= e`: r mapped past the excluded index e.
    let past =
        |r: __m512i, e: __m512i| _mm512_mask_add_epi64(r, _mm512_cmpge_epu64_mask(r, e), r, set(1));
    let np = g.np;
    let r1 = past(below(_mm512_srli_epi64::<32>(w0), np - 1), member);
    let (a, b) = (_mm512_min_epu64(member, r1), _mm512_max_epu64(member, r1));
    let r2 = past(past(below(w0, np - 2), a), b);
    // {a, b, r2} in increasing order (a < b, and r2 is neither).
    let e0 = _mm512_min_epu64(a, r2);
    let e1 = _mm512_max_epu64(a, _mm512_min_epu64(b, r2));
    let e2 = _mm512_max_epu64(b, r2);
    let r3 = past(
        past(past(below(_mm512_srli_epi64::<32>(w1), np - 3), e0), e1),
        e2,
    );
    let forced = below(w1, g.dim);
    let out = |v: __m512i| -> [u64; CHUNK] { std::mem::transmute(v) };
    let (s, r1, r2, r3, forced) = (out(s), out(r1), out(r2), out(r3), out(forced));
    let mut picks = [(TrialStream(0), 0, 0, 0, 0); CHUNK];
    let stride = g.stride;
    for (l, p) in picks.iter_mut().enumerate().take(count) {
        let (r1, r2, r3) = (r1[l] as usize, r2[l] as usize, r3[l] as usize);
        *p = (TrialStream(s[l]), r1, r2, r3, forced[l] as usize);
        for m in [first + l, r1, r2, r3] {
            super::prefetch(&src[m * stride..][..stride]);
        }
    }
    picks
}

/// Words of stream `s` in AVX-512 vectors: lane `j` is [`TrialStream::word`]`(k)` where
/// `keys[j] = (k + 1) * P0`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512vl,avx512dq,avx512bw")]
#[inline]
unsafe fn words_avx512(
    s: TrialStream,
    keys: std::arch::x86_64::__m512i,
) -> std::arch::x86_64::__m512i {
    use std::arch::x86_64::*;
    fold_avx512(_mm512_add_epi64(_mm512_set1_epi64(s.0 as i64), keys))
}

/// The rest of [`TrialStream::word`] in AVX-512 vectors, from `a` (the seed plus `(k + 1) *
/// P0`): the 128-bit product of `a` and `a ^ P1`, made of four 32-bit ones, its halves xored.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512vl,avx512dq,avx512bw")]
#[inline]
unsafe fn fold_avx512(a: std::arch::x86_64::__m512i) -> std::arch::x86_64::__m512i {
    use std::arch::x86_64::*;
    let b = _mm512_xor_si512(a, _mm512_set1_epi64(TrialStream::P1 as i64));
    let (ah, bh) = (_mm512_srli_epi64::<32>(a), _mm512_srli_epi64::<32>(b));
    // a b = hh 2^64 + (lh + hl) 2^32 + ll, each product of two 32-bit halves.
    let (ll, lh) = (_mm512_mul_epu32(a, b), _mm512_mul_epu32(a, bh));
    let (hl, hh) = (_mm512_mul_epu32(ah, b), _mm512_mul_epu32(ah, bh));
    let low = _mm512_set1_epi64(0xffff_ffff);
    let mid = _mm512_add_epi64(
        _mm512_srli_epi64::<32>(ll),
        _mm512_add_epi64(_mm512_and_si512(lh, low), _mm512_and_si512(hl, low)),
    );
    let lo = _mm512_or_si512(_mm512_and_si512(ll, low), _mm512_slli_epi64::<32>(mid));
    let hi = _mm512_add_epi64(
        _mm512_add_epi64(hh, _mm512_srli_epi64::<32>(lh)),
        _mm512_add_epi64(_mm512_srli_epi64::<32>(hl), _mm512_srli_epi64::<32>(mid)),
    );
    _mm512_xor_si512(lo, hi)
}

/// [`mix_span`](super::mix_span) in AVX-512 vectors: the same operations lane by lane, so the same
/// bits (the compiler packed that loop two numbers at a time at best). [`trials_avx512`]
/// calls [`mix_avx512`] on registers; this is for the tests.
#[cfg(all(test, target_arch = "x86_64"))]
#[target_feature(enable = "avx512f,avx512vl,avx512dq,avx512bw")]
unsafe fn mix_span_avx512(s: &Span) -> [f64; SPAN] {
    use std::arch::x86_64::*;
    let load = |x: &[f64; SPAN]| _mm512_loadu_pd(x.as_ptr());
    let words = |x: &[u32; SPAN]| _mm256_loadu_si256(x.as_ptr().cast::<__m256i>());
    let v = mix_avx512(
        s.t.map(load),
        load(s.lo),
        load(s.hi),
        words(s.coins),
        words(s.bounces),
        s.forced,
        s.f,
        s.cr_below,
    );
    std::mem::transmute(v)
}

/// [`mix_span_avx512`] on vectors. `max(a, b)` is `_mm512_max_pd(b, a)` (b where b > a, else
/// a) and `min(a, b)` `_mm512_min_pd(b, a)`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512vl,avx512dq,avx512bw")]
#[inline]
#[allow(clippy::too_many_arguments)]
unsafe fn mix_avx512(
    [t0, t1, t2, t3]: [std::arch::x86_64::__m512d; 4],
    lo: std::arch::x86_64::__m512d,
    hi: std::arch::x86_64::__m512d,
    coins: std::arch::x86_64::__m256i,
    bounces: std::arch::x86_64::__m256i,
    forced: usize,
    f: f64,
    cr_below: u64,
) -> std::arch::x86_64::__m512d {
    use std::arch::x86_64::*;
    let coins = _mm512_cvtepu32_epi64(coins);
    let lanes = _mm512_setr_epi64(0, 1, 2, 3, 4, 5, 6, 7);
    let cross = _mm512_cmplt_epu64_mask(coins, _mm512_set1_epi64(cr_below as i64))
        | _mm512_cmpeq_epi64_mask(lanes, _mm512_set1_epi64(forced as i64));
    let m = _mm512_add_pd(t1, _mm512_mul_pd(_mm512_set1_pd(f), _mm512_sub_pd(t2, t3)));
    let bound = _mm512_min_pd(hi, _mm512_max_pd(lo, m));
    let uniform = _mm512_mul_pd(
        _mm512_cvtepu32_pd(bounces),
        _mm512_set1_pd(1.0 / 4_294_967_296.0),
    );
    let inside = _mm512_maskz_mov_pd(
        _mm512_cmp_pd_mask::<_CMP_EQ_OQ>(bound, m),
        _mm512_set1_pd(1.0),
    );
    let u = _mm512_max_pd(inside, uniform);
    let stepped = _mm512_add_pd(t1, _mm512_mul_pd(u, _mm512_sub_pd(bound, t1)));
    let m = _mm512_min_pd(hi, _mm512_max_pd(lo, stepped));
    _mm512_mask_blend_pd(cross, t0, m)
}

/// [`Generations::trials`] in AVX2 vectors, the same bits: a span's eight words of the
/// trial's stream in two registers ([`words_avx2`]; only the four the span's first half needs,
/// in one register, where the row ends there), each half of its rows in one.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
pub(super) unsafe fn trials_avx2(
    g: &Generations,
    round: u64,
    first: usize,
    count: usize,
    out: &mut [f64],
) {
    use std::arch::x86_64::*;
    let (dim, stride) = (g.dim, g.stride);
    let src = g.view(round as usize + 1);
    let picks = g.picks(round, first, count, src);
    for (l, row) in out.chunks_exact_mut(dim).take(count).enumerate() {
        let (s, r1, r2, r3, forced) = picks[l];
        let rows = [first + l, r1, r2, r3].map(|m| src[m * stride..][..stride].as_ptr());
        for (span, keys) in g.keys.iter().enumerate() {
            let d0 = span * SPAN;
            // Eight coins (the low 32 bits of a word are coordinate d's, d even, the high
            // d + 1's), then eight bounces; random ones past the row's end only make
            // padding, never stored.
            let coin_keys = _mm256_loadu_si256(keys.as_ptr().cast());
            let bounce_keys = _mm256_loadu_si256(keys.as_ptr().add(4).cast());
            let halves = if dim - d0 <= SPAN / 2 {
                // The row ends in the first half: its two coin words and two bounce words
                // in one register.
                let both = _mm256_permute2x128_si256::<0x20>(coin_keys, bounce_keys);
                let w = words_avx2(s, both);
                let half = (_mm256_castsi256_si128(w), _mm256_extracti128_si256::<1>(w));
                // The second is past the row's end: the loop below stops before it.
                [half, half]
            } else {
                let coins = words_avx2(s, coin_keys);
                let bounces = words_avx2(s, bounce_keys);
                [
                    (
                        _mm256_castsi256_si128(coins),
                        _mm256_castsi256_si128(bounces),
                    ),
                    (
                        _mm256_extracti128_si256::<1>(coins),
                        _mm256_extracti128_si256::<1>(bounces),
                    ),
                ]
            };
            for (h, (coins, bounces)) in halves.into_iter().enumerate() {
                let d = d0 + 4 * h;
                if d >= dim {
                    break;
                }
                // SAFETY (the loads): rows and bounds are padded to whole spans.
                let t = [
                    _mm256_loadu_pd(rows[0].add(d)),
                    _mm256_loadu_pd(rows[1].add(d)),
                    _mm256_loadu_pd(rows[2].add(d)),
                    _mm256_loadu_pd(rows[3].add(d)),
                ];
                let v = mix_avx2(
                    t,
                    _mm256_loadu_pd(g.lo.as_ptr().add(d)),
                    _mm256_loadu_pd(g.hi.as_ptr().add(d)),
                    coins,
                    bounces,
                    forced.wrapping_sub(d),
                    g.f,
                    g.cr_below,
                );
                // Stores to the row's end (`d < dim`): no masked store, which is slow on
                // AMD's cores (with one, a one-thread solve was 2 % slower on Zen 3).
                let to = row.as_mut_ptr().add(d);
                let (low, high) = (_mm256_castpd256_pd128(v), _mm256_extractf128_pd::<1>(v));
                match dim - d {
                    1 => _mm_storel_pd(to, low),
                    2 => _mm_storeu_pd(to, low),
                    3 => {
                        _mm_storeu_pd(to, low);
                        _mm_storel_pd(to.add(2), high);
                    }
                    _ => _mm256_storeu_pd(to, v),
                }
            }
        }
    }
}

/// [`words_avx512`] in AVX2 vectors: lane `j` is [`TrialStream::word`]`(k)` where `keys[j] =
/// (k + 1) * P0`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn words_avx2(
    s: TrialStream,
    keys: std::arch::x86_64::__m256i,
) -> std::arch::x86_64::__m256i {
    use std::arch::x86_64::*;
    let a = _mm256_add_epi64(_mm256_set1_epi64x(s.0 as i64), keys);
    let b = _mm256_xor_si256(a, _mm256_set1_epi64x(TrialStream::P1 as i64));
    let (ah, bh) = (_mm256_srli_epi64::<32>(a), _mm256_srli_epi64::<32>(b));
    let (ll, lh) = (_mm256_mul_epu32(a, b), _mm256_mul_epu32(a, bh));
    let (hl, hh) = (_mm256_mul_epu32(ah, b), _mm256_mul_epu32(ah, bh));
    let low = _mm256_set1_epi64x(0xffff_ffff);
    let mid = _mm256_add_epi64(
        _mm256_srli_epi64::<32>(ll),
        _mm256_add_epi64(_mm256_and_si256(lh, low), _mm256_and_si256(hl, low)),
    );
    let lo = _mm256_or_si256(_mm256_and_si256(ll, low), _mm256_slli_epi64::<32>(mid));
    let hi = _mm256_add_epi64(
        _mm256_add_epi64(hh, _mm256_srli_epi64::<32>(lh)),
        _mm256_add_epi64(_mm256_srli_epi64::<32>(hl), _mm256_srli_epi64::<32>(mid)),
    );
    _mm256_xor_si256(lo, hi)
}

/// [`mix_span`](super::mix_span) in AVX2 vectors, for the tests: [`trials_avx2`] calls
/// [`mix_avx2`] on registers.
#[cfg(all(test, target_arch = "x86_64"))]
#[target_feature(enable = "avx2")]
unsafe fn mix_span_avx2(s: &Span) -> [f64; SPAN] {
    use std::arch::x86_64::*;
    let mut v = [0.0; SPAN];
    for h in 0..2 {
        let d = 4 * h;
        let t = [
            _mm256_loadu_pd(s.t[0].as_ptr().add(d)),
            _mm256_loadu_pd(s.t[1].as_ptr().add(d)),
            _mm256_loadu_pd(s.t[2].as_ptr().add(d)),
            _mm256_loadu_pd(s.t[3].as_ptr().add(d)),
        ];
        let m = mix_avx2(
            t,
            _mm256_loadu_pd(s.lo.as_ptr().add(d)),
            _mm256_loadu_pd(s.hi.as_ptr().add(d)),
            _mm_loadu_si128(s.coins.as_ptr().add(d).cast()),
            _mm_loadu_si128(s.bounces.as_ptr().add(d).cast()),
            s.forced.wrapping_sub(d),
            s.f,
            s.cr_below,
        );
        _mm256_storeu_pd(v.as_mut_ptr().add(d), m);
    }
    v
}

/// [`mix_avx512`] on four coordinates in AVX2 vectors, which lack an unsigned comparison and
/// conversion: the coins (below 2^32) compare signed, and a bounce `x` converts as the signed
/// `x - 2^31` plus 2^31, both exact.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
#[allow(clippy::too_many_arguments)]
unsafe fn mix_avx2(
    [t0, t1, t2, t3]: [std::arch::x86_64::__m256d; 4],
    lo: std::arch::x86_64::__m256d,
    hi: std::arch::x86_64::__m256d,
    coins: std::arch::x86_64::__m128i,
    bounces: std::arch::x86_64::__m128i,
    forced: usize,
    f: f64,
    cr_below: u64,
) -> std::arch::x86_64::__m256d {
    use std::arch::x86_64::*;
    let coins = _mm256_cvtepu32_epi64(coins);
    let lanes = _mm256_setr_epi64x(0, 1, 2, 3);
    let cross = _mm256_or_si256(
        _mm256_cmpgt_epi64(_mm256_set1_epi64x(cr_below as i64), coins),
        _mm256_cmpeq_epi64(lanes, _mm256_set1_epi64x(forced as i64)),
    );
    let m = _mm256_add_pd(t1, _mm256_mul_pd(_mm256_set1_pd(f), _mm256_sub_pd(t2, t3)));
    let bound = _mm256_min_pd(hi, _mm256_max_pd(lo, m));
    let signed = _mm_xor_si128(bounces, _mm_set1_epi32(i32::MIN));
    let bounces = _mm256_add_pd(_mm256_cvtepi32_pd(signed), _mm256_set1_pd(2_147_483_648.0));
    let uniform = _mm256_mul_pd(bounces, _mm256_set1_pd(1.0 / 4_294_967_296.0));
    let inside = _mm256_and_pd(_mm256_cmp_pd::<_CMP_EQ_OQ>(bound, m), _mm256_set1_pd(1.0));
    let u = _mm256_max_pd(inside, uniform);
    let stepped = _mm256_add_pd(t1, _mm256_mul_pd(u, _mm256_sub_pd(bound, t1)));
    let m = _mm256_min_pd(hi, _mm256_max_pd(lo, stepped));
    _mm256_blendv_pd(t0, m, _mm256_castsi256_pd(cross))
}

#[cfg(all(test, target_arch = "x86_64"))]
mod tests {
    use super::super::{mix_span, DeParams, CHUNK};
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Whether this CPU runs `build`; if not, the test says it is skipped.
    fn runs(build: Build) -> bool {
        let yes = Build::detect() >= build;
        if !yes {
            eprintln!("skipped: this CPU does not run the {build:?} build");
        }
        yes
    }

    /// A span's eight words by a build's word function.
    type Words = unsafe fn(TrialStream, &[u64; SPAN]) -> [u64; SPAN];

    #[target_feature(enable = "avx512f,avx512vl,avx512dq,avx512bw")]
    unsafe fn words8_avx512(s: TrialStream, keys: &[u64; SPAN]) -> [u64; SPAN] {
        use std::arch::x86_64::*;
        std::mem::transmute(words_avx512(s, _mm512_loadu_si512(keys.as_ptr().cast())))
    }

    #[target_feature(enable = "avx2")]
    unsafe fn words8_avx2(s: TrialStream, keys: &[u64; SPAN]) -> [u64; SPAN] {
        use std::arch::x86_64::*;
        let half = |h: usize| words_avx2(s, _mm256_loadu_si256(keys.as_ptr().add(4 * h).cast()));
        std::mem::transmute([half(0), half(1)])
    }

    fn words_are_the_streams_words(build: Build, words: Words) {
        if !runs(build) {
            return;
        }
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        for _ in 0..10_000 {
            let s = TrialStream(rng.random());
            let k: [u64; SPAN] = std::array::from_fn(|_| rng.random_range(0..1 << 20));
            let keys = k.map(|k| (k + 1).wrapping_mul(TrialStream::P0));
            // SAFETY: the CPU has the features (checked above).
            let got = unsafe { words(s, &keys) };
            assert_eq!(got, k.map(|k| s.word(k)), "{build:?}, stream {:x}", s.0);
        }
    }

    #[test]
    fn the_avx512_words_are_the_streams_words() {
        words_are_the_streams_words(Build::Avx512, words8_avx512);
    }

    #[test]
    fn the_avx2_words_are_the_streams_words() {
        words_are_the_streams_words(Build::Avx2, words8_avx2);
    }

    fn the_span_is_the_portable_one(build: Build, mix: unsafe fn(&Span) -> [f64; SPAN]) {
        if !runs(build) {
            return;
        }
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        for case in 0..20_000 {
            // Mutants inside, beyond either bound and exactly on one; coins either side of CR.
            let mut row = || -> [f64; SPAN] {
                std::array::from_fn(|_| match rng.random_range(0..8) {
                    0 => [-1.0, 1.0, 0.0, 0.5, -0.5][rng.random_range(0..5)],
                    _ => rng.random_range(-2.0..2.0),
                })
            };
            let t = [row(), row(), row(), row()];
            let lo = [-1.0, -1.0, 0.0, -0.5, -1.0, -1.0, 0.0, -0.5];
            let hi = [1.0, 1.0, 0.5, 0.5, 1.0, 1.0, 0.5, 0.5];
            let coins: [u32; SPAN] = std::array::from_fn(|_| rng.random());
            let bounces: [u32; SPAN] = std::array::from_fn(|_| rng.random());
            let forced = case % (2 * SPAN);
            let (f, cr_below) = (0.9, [0, 1 << 31, 1 << 32][case % 3]);
            let span = Span {
                t: [&t[0], &t[1], &t[2], &t[3]],
                lo: &lo,
                hi: &hi,
                coins: &coins,
                bounces: &bounces,
                forced,
                f,
                cr_below,
            };
            let a = mix_span(&span);
            // SAFETY: the CPU has the features (checked above).
            let b = unsafe { mix(&span) };
            assert_eq!(
                a.map(f64::to_bits),
                b.map(f64::to_bits),
                "{build:?}, case {case}"
            );
        }
    }

    #[test]
    fn the_avx512_span_is_the_portable_one_bit_for_bit() {
        the_span_is_the_portable_one(Build::Avx512, mix_span_avx512);
    }

    #[test]
    fn the_avx2_span_is_the_portable_one_bit_for_bit() {
        the_span_is_the_portable_one(Build::Avx2, mix_span_avx2);
    }

    type Trials = unsafe fn(&Generations, u64, usize, usize, &mut [f64]);

    fn the_trials_are_the_portable_ones(build: Build, make: Trials) {
        if !runs(build) {
            return;
        }
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        // Rows of less than half a span, of half a span, of whole spans and of a span and a
        // bit.
        for (dim, np) in [
            (1, 9),
            (4, 11),
            (7, 20),
            (8, 13),
            (10, 100),
            (16, 37),
            (19, 40),
        ] {
            let lo: Vec<f64> = (0..dim).map(|d| -1.0 - d as f64).collect();
            let hi: Vec<f64> = (0..dim).map(|d| 0.5 + d as f64).collect();
            // Members beyond the bounds too, so that mutants bounce.
            let pop: Vec<f64> = (0..np * dim).map(|_| rng.random_range(-4.0..4.0)).collect();
            let cost = vec![0.0; np];
            for cr in [0.0, 0.5, 1.0] {
                let params = DeParams::new(np, 0.9, cr, 1).unwrap();
                let g = Generations::new(&params, &lo, &hi, &pop, &cost, rng.random());
                for round in 1..4 {
                    for first in (0..np).step_by(CHUNK) {
                        let count = CHUNK.min(np - first);
                        // One spare row, which neither may write.
                        let mut a = vec![7.0; (CHUNK + 1) * dim];
                        let mut b = a.clone();
                        g.trials(round, first, count, &mut a);
                        // SAFETY: the CPU has the features (checked above).
                        unsafe { make(&g, round, first, count, &mut b) };
                        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                        assert_eq!(
                            bits(&a),
                            bits(&b),
                            "{build:?}, dim {dim}, cr {cr}, member {first}"
                        );
                        assert!(a[count * dim..].iter().all(|&x| x == 7.0));
                        assert!(b[count * dim..].iter().all(|&x| x == 7.0));
                    }
                }
            }
        }
    }

    #[test]
    fn the_avx512_trials_are_the_portable_ones_bit_for_bit() {
        the_trials_are_the_portable_ones(Build::Avx512, trials_avx512);
    }

    #[test]
    fn the_avx2_trials_are_the_portable_ones_bit_for_bit() {
        the_trials_are_the_portable_ones(Build::Avx2, trials_avx2);
    }
}
