//! Cheap elementary functions for the hot paths. Polynomial sine and cosine for the sampling
//! code, where angles come from uniform numbers: `sin_cos_small` on [−π/4, π/4] and
//! `sin_cos_turns` for a full turn `2π·u`. Both are within 1e-7 of the exact values (measured
//! worst case 9.0e-8, about 1.5 ulp near 1), cheaper than libm's `sincosf`, and free of branches
//! on the argument's size. And `floor` and `round`, bit for bit those of `f32` on numbers, without
//! the libm call that baseline x86-64 (no SSE4.1 `roundss`) makes for them.

use std::f32::consts::TAU;

/// `(sin x, cos x)` for |x| ≤ π/4 (Taylor polynomials to x⁹ and x¹⁰: truncation error below
/// 2e-9 on that interval; rounding dominates). Larger arguments lose accuracy.
#[inline]
pub fn sin_cos_small(x: f32) -> (f32, f32) {
    let x2 = x * x;
    let s = x * (1.0 + x2 * (-1.0 / 6.0 + x2 * (1.0 / 120.0 + x2 * (-1.0 / 5040.0 + x2 * (1.0 / 362_880.0)))));
    let c =
        1.0 + x2 * (-0.5 + x2 * (1.0 / 24.0 + x2 * (-1.0 / 720.0 + x2 * (1.0 / 40_320.0 + x2 * (-1.0 / 3_628_800.0)))));
    (s, c)
}

/// Every `f32` at least this large in magnitude is an integer.
const INTEGRAL: f32 = 8_388_608.0; // 2^23

/// `x.floor()`, without a libm call: `f32::floor` where the target has a rounding instruction
/// for it (SSE4.1's `roundss`, AArch64's `frintm`), else [`floor_emulated`].
#[inline(always)]
pub fn floor(x: f32) -> f32 {
    if NATIVE_FLOOR { x.floor() } else { floor_emulated(x) }
}

/// Does the target round to an integer in one instruction, so that [`floor`] is `f32::floor`?
const NATIVE_FLOOR: bool = cfg!(any(target_feature = "sse4.1", target_arch = "aarch64"));

/// `x.floor()` from integer conversions, bit for bit for every number (signed zeros and ±∞
/// included); a NaN comes back unchanged.
#[inline(always)]
pub fn floor_emulated(x: f32) -> f32 {
    if x.abs() < INTEGRAL {
        let t = x as i32 as f32; // truncated: exact in this range
        (t - (t > x) as i32 as f32).copysign(x)
    } else {
        x // an integer, ±∞ or NaN: its own floor
    }
}

/// `x.round()` (half away from zero), bit for bit, without a libm call.
#[inline(always)]
pub fn round(x: f32) -> f32 {
    if x.abs() < INTEGRAL {
        let t = x as i32 as f32;
        // The fraction x − t is exact in this range.
        let up = if (x - t).abs() >= 0.5 { 1f32.copysign(x) } else { 0.0 };
        (t + up).copysign(x)
    } else {
        x
    }
}

/// `(sin 2πu, cos 2πu)` for any finite `u` (a fraction of a turn): the nearest quarter turn is
/// taken out exactly, the rest goes through [`sin_cos_small`].
#[inline]
pub fn sin_cos_turns(u: f32) -> (f32, f32) {
    let q = round(u * 4.0);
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
    fn floor_and_round_are_those_of_f32_bit_for_bit() {
        let mut special = vec![
            0.0f32,
            -0.0,
            0.5,
            -0.5,
            1.5,
            -1.5,
            2.5,
            -2.5,
            0.499_999_97,
            -0.499_999_97,
            1.0 - f32::EPSILON / 2.0,
            -(1.0 - f32::EPSILON / 2.0),
            f32::MIN_POSITIVE,
            -f32::MIN_POSITIVE,
            1e-45,
            -1e-45,
            INTEGRAL - 0.5,
            -(INTEGRAL - 0.5),
            INTEGRAL,
            -INTEGRAL,
            INTEGRAL + 1.0,
            3e9,
            -3e9,
            f32::MAX,
            f32::MIN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NAN,
            511.5,
            -0.25,
            4_095.999_8,
        ];
        // Every float of a few binades around the integers, and a sweep of bit patterns.
        let mut bits = 0u32;
        while bits < u32::MAX - 9_973 {
            special.push(f32::from_bits(bits));
            bits += 9_973;
        }
        for i in -4096..4096 {
            for k in 0..8 {
                special.push(i as f32 + k as f32 / 8.0);
            }
        }
        // NaNs: `floor_emulated` returns its argument, while `f32::floor` may quiet a
        // signalling NaN (`roundss` does), so only `floor` is compared with it bit for bit.
        for x in special {
            if x.is_nan() {
                assert_eq!(floor_emulated(x).to_bits(), x.to_bits());
                if NATIVE_FLOOR {
                    assert_eq!(floor(x).to_bits(), x.floor().to_bits());
                }
                assert!(floor(x).is_nan() && round(x).is_nan());
            } else {
                assert_eq!(floor(x).to_bits(), x.floor().to_bits(), "floor({x:e})");
                assert_eq!(floor_emulated(x).to_bits(), x.floor().to_bits(), "floor_emulated({x:e})");
                assert_eq!(round(x).to_bits(), x.round().to_bits(), "round({x:e})");
            }
        }
    }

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
