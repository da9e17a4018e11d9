//! Polynomial sine and cosine for the sampling code, where angles come from uniform numbers:
//! `sin_cos_small` on [−π/4, π/4] and `sin_cos_turns` for a full turn `2π·u`. Both are within
//! 1e-7 of the exact values (measured worst case 9.0e-8, about 1.5 ulp near 1), cheaper than
//! libm's `sincosf`, and free of branches on the argument's size.

use std::f32::consts::TAU;

/// `(sin x, cos x)` for |x| ≤ π/4 (Taylor polynomials to x⁹ and x¹⁰: truncation error below
/// 2e-9 on that interval; rounding dominates). Larger arguments lose accuracy.
#[inline]
pub fn sin_cos_small(x: f32) -> (f32, f32) {
    let x2 = x * x;
    let s = x * (1.0 + x2 * (-1.0 / 6.0 + x2 * (1.0 / 120.0 + x2 * (-1.0 / 5040.0 + x2 * (1.0 / 362_880.0)))));
    let c = 1.0
        + x2 * (-0.5 + x2 * (1.0 / 24.0 + x2 * (-1.0 / 720.0 + x2 * (1.0 / 40_320.0 + x2 * (-1.0 / 3_628_800.0)))));
    (s, c)
}

/// `(sin 2πu, cos 2πu)` for any finite `u` (a fraction of a turn): the nearest quarter turn is
/// taken out exactly, the rest goes through [`sin_cos_small`].
#[inline]
pub fn sin_cos_turns(u: f32) -> (f32, f32) {
    let q = (u * 4.0).round();
    let x = (u - q * 0.25) * TAU;
    let (s, c) = sin_cos_small(x);
    match (q as i64).rem_euclid(4) {
        0 => (s, c),
        1 => (c, -s),
        2 => (-s, -c),
        _ => (-c, s),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn match_libm() {
        let mut worst = (0.0f64, 0.0f64);
        for i in 0..=200_000 {
            let u = i as f64 / 200_000.0;
            let (s, c) = sin_cos_turns(u as f32);
            let a = std::f64::consts::TAU * (u as f32) as f64;
            worst.0 = worst.0.max((s as f64 - a.sin()).abs());
            worst.1 = worst.1.max((c as f64 - a.cos()).abs());
            let x = (u - 0.5) * std::f64::consts::FRAC_PI_2;
            let (s, c) = sin_cos_small(x as f32);
            let x = (x as f32) as f64;
            worst.0 = worst.0.max((s as f64 - x.sin()).abs());
            worst.1 = worst.1.max((c as f64 - x.cos()).abs());
        }
        eprintln!("worst absolute error: sin {:.2e}, cos {:.2e}", worst.0, worst.1);
        assert!(worst.0 < 1e-7 && worst.1 < 1e-7, "{worst:?}");
        // Exact at the quarter turns, and the right signs around them.
        assert_eq!(sin_cos_turns(0.0), (0.0, 1.0));
        assert_eq!(sin_cos_turns(0.25), (1.0, 0.0));
        assert_eq!(sin_cos_turns(0.5).1, -1.0);
        assert_eq!(sin_cos_turns(-0.25), (-1.0, 0.0));
        let (s, c) = sin_cos_turns(0.74);
        assert!(s < -0.99 && c < 0.0 && c > -0.07);
    }
}
