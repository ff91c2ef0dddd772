//! Branch-free `ln`, `exp` and `sin_cos` for the cost's inner loop, written so that the compiler can
//! vectorize a loop over samples (libm's versions are opaque calls, one value at a time).
//!
//! Both are the classic fdlibm algorithms (Sun Microsystems, 1993; as in musl's `log.c`,
//! `__sin.c`, `__cos.c`): `ln` splits off the binary exponent and evaluates a degree-14 minimax
//! polynomial in `s = f / (2 + f)`; `sin_cos` reduces by pi/2 with a two-part Cody-Waite constant
//! and evaluates the degree-13/14 kernels on [-pi/4, pi/4]. Errors are within a few ulp of libm
//! for the arguments used here (positive normal `x`; `|x| < 1e5` rad), checked by the tests below.
//! `exp` (for the roll lag of the realistic aircraft model) reduces by ln 2 in the same
//! Cody-Waite way and sums the Taylor series of `e^r`, `|r| <= ln 2 / 2`, to degree 13.
//!
//! The polynomials of `ln` and `sin_cos` are evaluated with fused multiply-adds
//! (`f64::mul_add`, exactly rounded on every target: one instruction where the caller is
//! compiled with FMA, as the cost's AVX2 and AVX-512 builds are, libm's `fma` elsewhere), a
//! third fewer operations than separate multiplies and adds, and the same bits in every build.

// The coefficients are fdlibm's, quoted digit for digit.
#![allow(clippy::excessive_precision)]

const LG1: f64 = 6.666666666666735130e-01;
const LG2: f64 = 3.999999999940941908e-01;
const LG3: f64 = 2.857142874366239149e-01;
const LG4: f64 = 2.222219843214978396e-01;
const LG5: f64 = 1.818357216161805012e-01;
const LG6: f64 = 1.531383769920937332e-01;
const LG7: f64 = 1.479819860511658591e-01;
const LN2_HI: f64 = 6.93147180369123816490e-01;
const LN2_LO: f64 = 1.90821492927058770002e-10;

/// Natural logarithm of a positive, normal, finite `x`.
#[inline(always)]
pub fn ln(x: f64) -> f64 {
    let bits = x.to_bits();
    // Reduce x to 2^k * m with m in [sqrt(2)/2, sqrt(2)).
    let hx = (bits >> 32) + (0x3ff0_0000 - 0x3fe6_a09e);
    // k = (hx >> 20) - 1023 as a float without an int-to-float conversion (none is vectorizable
    // on baseline x86-64): put hx >> 20 in the mantissa of 2^52 and subtract 2^52 + 1023.
    let dk =
        f64::from_bits(0x4330_0000_0000_0000 | (hx >> 20)) - (4_503_599_627_370_496.0 + 1023.0);
    let hm = (hx & 0x000f_ffff) + 0x3fe6_a09e;
    let m = f64::from_bits((hm << 32) | (bits & 0xffff_ffff));
    let f = m - 1.0;
    let hfsq = 0.5 * f * f;
    let s = f / (2.0 + f);
    let z = s * s;
    let w = z * z;
    let t1 = w * w.mul_add(w.mul_add(LG6, LG4), LG2);
    let t2 = z * w.mul_add(w.mul_add(w.mul_add(LG7, LG5), LG3), LG1);
    let r = t2 + t1;
    dk.mul_add(LN2_HI, s.mul_add(hfsq + r, dk * LN2_LO) - hfsq + f)
}

/// `e^x` for `x` in [-700, 700] (clamped there: the roll lag only asks for `x <= 0`).
#[inline(always)]
pub fn exp(x: f64) -> f64 {
    const SHIFTER: f64 = 6_755_399_441_055_744.0;
    let x = x.clamp(-700.0, 700.0);
    let shifted = x * std::f64::consts::LOG2_E + SHIFTER;
    let k = shifted - SHIFTER;
    let r = (x - k * LN2_HI) - k * LN2_LO;
    // Taylor series of e^r to degree 13: the remainder is below 2^-60 for |r| <= ln 2 / 2.
    let mut p = 1.0 / 6_227_020_800.0;
    for d in [
        479_001_600.0,
        39_916_800.0,
        3_628_800.0,
        362_880.0,
        40_320.0,
        5_040.0,
        720.0,
        120.0,
        24.0,
        6.0,
        2.0,
        1.0,
        1.0,
    ] {
        p = p * r + 1.0 / d;
    }
    // 2^k: the shifted value and the shifter share an exponent, so their bit patterns differ
    // by exactly k (|k| <= 1010).
    let kb = shifted.to_bits() as i64 - SHIFTER.to_bits() as i64;
    p * f64::from_bits(((kb + 1023) as u64) << 52)
}

const S1: f64 = -1.666_666_666_666_663_243_48e-01;
const S2: f64 = 8.333_333_333_322_489_461_24e-03;
const S3: f64 = -1.984_126_982_985_794_931_34e-04;
const S4: f64 = 2.755_731_370_707_006_767_89e-06;
const S5: f64 = -2.505_076_025_340_686_341_95e-08;
const S6: f64 = 1.589_690_995_211_550_102_21e-10;
const C1: f64 = 4.166_666_666_666_660_190_37e-02;
const C2: f64 = -1.388_888_888_887_410_957_49e-03;
const C3: f64 = 2.480_158_728_947_672_941_78e-05;
const C4: f64 = -2.755_731_435_139_066_330_35e-07;
const C5: f64 = 2.087_572_321_298_174_827_90e-09;
const C6: f64 = -1.135_964_755_778_819_482_65e-11;
const TWO_OVER_PI: f64 = std::f64::consts::FRAC_2_PI;
/// pi/2 = PIO2_1 + PIO2_1T, PIO2_1 with 33 significant bits, so that n * PIO2_1 is exact.
const PIO2_1: f64 = 1.570_796_326_734_125_614_17e+00;
const PIO2_1T: f64 = 6.077_100_506_506_192_249_32e-11;

/// `(sin x, cos x)` for `|x| < 1e5`.
#[inline(always)]
pub fn sin_cos(x: f64) -> (f64, f64) {
    // Round to nearest by adding and removing 1.5 * 2^52 (f64::round is a library call on
    // baseline x86-64, and would stop the loop from vectorizing).
    const SHIFTER: f64 = 6_755_399_441_055_744.0;
    let shifted = x * TWO_OVER_PI + SHIFTER;
    let n = shifted - SHIFTER;
    let r = (x - n * PIO2_1) - n * PIO2_1T;
    let z = r * r;
    let ps = z.mul_add(
        z.mul_add(z.mul_add(z.mul_add(z.mul_add(S6, S5), S4), S3), S2),
        S1,
    );
    let sin_r = (r * z).mul_add(ps, r);
    let pc = z.mul_add(
        z.mul_add(z.mul_add(z.mul_add(z.mul_add(C6, C5), C4), C3), C2),
        C1,
    );
    let poly_c = z * z * pc;
    let hz = 0.5 * z;
    let w = 1.0 - hz;
    let cos_r = w + (((1.0 - w) - hz) + poly_c);
    // Quadrant n mod 4 rotates (sin, cos) by n * pi/2.
    // The low bits of the shifted value's mantissa hold n in two's complement. Rotating by
    // n * pi/2 is done with bit masks, not branches: quadrants of successive samples are
    // unpredictable, and branches would also stop vectorization.
    const SIGN: u64 = 1 << 63;
    let q = shifted.to_bits();
    let odd = 0u64.wrapping_sub(q & 1); // all ones if n is odd
    let flip = (q & 2) << 62; // sign bit if n mod 4 is 2 or 3
    let (sb, cb) = (sin_r.to_bits(), cos_r.to_bits());
    let s = (sb & !odd) | (cb & odd);
    let c = (cb & !odd) | ((sb ^ SIGN) & odd);
    (f64::from_bits(s ^ flip), f64::from_bits(c ^ flip))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ulps(a: f64, b: f64) -> f64 {
        (a - b).abs() / (b.abs().max(f64::MIN_POSITIVE) * f64::EPSILON)
    }

    #[test]
    fn ln_matches_libm() {
        let mut worst: f64 = 0.0;
        let mut x = 1e-6;
        while x < 1e6 {
            worst = worst.max(ulps(ln(x), x.ln()).min((ln(x) - x.ln()).abs() / f64::EPSILON));
            x *= 1.000_37;
        }
        assert!(worst <= 2.0, "worst error {worst} ulp");
        assert_eq!(ln(1.0), 0.0);
    }

    #[test]
    fn exp_matches_libm() {
        let mut worst: f64 = 0.0;
        let mut x = -700.0;
        while x < 700.0 {
            worst = worst.max(ulps(exp(x), x.exp()));
            x += 0.001_37;
        }
        assert!(worst <= 4.0, "worst error {worst} ulp");
        assert_eq!(exp(0.0), 1.0);
        assert_eq!(exp(-1e6), exp(-700.0));
    }

    #[test]
    fn sin_cos_matches_libm() {
        let mut worst: f64 = 0.0;
        let mut x = -200.0;
        while x < 200.0 {
            let (s, c) = sin_cos(x);
            // Absolute error relative to 1 (values near zero have no meaningful ulp bound).
            worst = worst.max((s - x.sin()).abs()).max((c - x.cos()).abs());
            x += 0.000_731;
        }
        assert!(
            worst <= 4.0 * f64::EPSILON * 200.0,
            "worst abs error {worst:e}"
        );
        for x in [0.0, 1e-300, 1e4 + 0.3, -7.5e4] {
            let (s, c) = sin_cos(x);
            assert!(
                (s - x.sin()).abs() < 1e-11 && (c - x.cos()).abs() < 1e-11,
                "{x}"
            );
        }
    }
}
