//! Named formation shapes an operator can fly (`v`, `line_abreast`, `column`, `echelon_left`,
//! `echelon_right`, `diamond`), turned into slots `[dv, dpsi, forward, right]` relative to the
//! leader, and the check that a formation is flyable with the configured Dsafe and Dcom before
//! any vehicle is commanded. Pure: no I/O, no config parsing (see [`crate::mission`]).
//!
//! Position 0 is the leader; the others fill positions 1, 2, ... in order. In a `v` and a
//! `line_abreast` odd positions go right and even ones left, one rank further out every two.

use serde::{Deserialize, Serialize};

/// A formation shape.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Shape {
    /// Two arms behind the leader, `angle_deg` from its backward axis.
    V,
    /// Side by side with the leader.
    LineAbreast,
    /// One behind the other.
    Column,
    /// One arm behind and to the left, `angle_deg` from the backward axis.
    EchelonLeft,
    /// One arm behind and to the right.
    EchelonRight,
    /// Four aircraft: leader, two wings and a tail, sides `spacing_m`.
    Diamond,
    /// Each vehicle's own `slot`.
    Custom,
}

/// Slots of `n` aircraft in `shape`, `spacing_m` apart along its arms, `angle_deg` from the
/// leader's backward axis (where it applies). The leader's slot is `[0; 4]`.
pub fn slots(
    shape: Shape,
    n: usize,
    spacing_m: f64,
    angle_deg: f64,
) -> Result<Vec<[f64; 4]>, String> {
    let (sin_a, cos_a) = angle_deg.to_radians().sin_cos();
    let s = spacing_m;
    let place = |k: usize| -> (f64, f64) {
        let rank = k.div_ceil(2) as f64;
        let side = if k % 2 == 1 { 1.0 } else { -1.0 };
        let kf = k as f64;
        match shape {
            Shape::V => (-rank * s * cos_a, side * rank * s * sin_a),
            Shape::LineAbreast => (0.0, side * rank * s),
            Shape::Column => (-kf * s, 0.0),
            Shape::EchelonLeft => (-kf * s * cos_a, -kf * s * sin_a),
            Shape::EchelonRight => (-kf * s * cos_a, kf * s * sin_a),
            Shape::Diamond => {
                let h = s * std::f64::consts::FRAC_1_SQRT_2;
                [(0.0, 0.0), (-h, h), (-h, -h), (-2.0 * h, 0.0)][k]
            }
            Shape::Custom => (0.0, 0.0),
        }
    };
    match shape {
        Shape::Custom => return Err("a custom formation takes each vehicle's `slot`".into()),
        Shape::Diamond if n != 4 => {
            return Err(format!("a diamond is four aircraft, not {n}"));
        }
        _ => {}
    }
    Ok((0..n)
        .map(|k| {
            let (f, r) = place(k);
            [0.0, 0.0, f, r]
        })
        .collect())
}

/// Check that every pair of slots is more than `d_safe_m` and at most `d_com_m` apart (the
/// paper's all-pairs communication constraint); the error names the pair and the distance.
pub fn check_distances(slots: &[[f64; 4]], d_safe_m: f64, d_com_m: f64) -> Result<(), String> {
    for a in 0..slots.len() {
        for b in a + 1..slots.len() {
            let d = (slots[a][2] - slots[b][2]).hypot(slots[a][3] - slots[b][3]);
            if d <= d_safe_m {
                return Err(format!(
                    "slots {a} and {b} are {d:.1} m apart, not more than d_safe_m = {d_safe_m}"
                ));
            }
            if d > d_com_m {
                return Err(format!(
                    "slots {a} and {b} are {d:.1} m apart, beyond d_com_m = {d_com_m}"
                ));
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: &[f64; 4], f: f64, r: f64) -> bool {
        (a[2] - f).abs() < 1e-9 && (a[3] - r).abs() < 1e-9
    }

    #[test]
    fn shapes_place_the_aircraft() {
        let v = slots(Shape::V, 5, 10.0, 45.0).expect("v");
        let h = 10.0 * std::f64::consts::FRAC_1_SQRT_2;
        assert!(close(&v[0], 0.0, 0.0));
        assert!(close(&v[1], -h, h) && close(&v[2], -h, -h));
        assert!(close(&v[3], -2.0 * h, 2.0 * h) && close(&v[4], -2.0 * h, -2.0 * h));
        let l = slots(Shape::LineAbreast, 3, 40.0, 0.0).expect("line");
        assert!(close(&l[1], 0.0, 40.0) && close(&l[2], 0.0, -40.0));
        let c = slots(Shape::Column, 3, 30.0, 0.0).expect("column");
        assert!(close(&c[2], -60.0, 0.0));
        let e = slots(Shape::EchelonRight, 3, 30.0, 90.0).expect("echelon");
        assert!(close(&e[2], 0.0, 60.0));
        let e = slots(Shape::EchelonLeft, 2, 30.0, 30.0).expect("echelon");
        assert!(close(&e[1], -30.0 * 0.75f64.sqrt(), -15.0));
        let d = slots(Shape::Diamond, 4, 30.0, 0.0).expect("diamond");
        for (a, b) in [(0, 1), (0, 2), (1, 3), (2, 3)] {
            let dist = (d[a][2] - d[b][2]).hypot(d[a][3] - d[b][3]);
            assert!((dist - 30.0).abs() < 1e-9, "{a}-{b}: {dist}");
        }
        assert!(slots(Shape::Diamond, 5, 30.0, 0.0).is_err());
        assert!(slots(Shape::Custom, 5, 30.0, 0.0).is_err());
    }

    #[test]
    fn distances_are_checked_against_dsafe_and_dcom() {
        let v = slots(Shape::V, 5, 10.0, 45.0).expect("v");
        assert!(check_distances(&v, 5.0, 50.0).is_ok());
        let e = check_distances(&v, 12.0, 50.0).expect_err("too close");
        assert!(e.contains("d_safe_m = 12"), "{e}");
        let e = check_distances(&v, 5.0, 20.0).expect_err("too far");
        assert!(e.contains("beyond d_com_m = 20"), "{e}");
    }
}
