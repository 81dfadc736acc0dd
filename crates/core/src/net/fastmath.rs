//! Branch-free `exp`, `tanh` and logistic for the activations.
//!
//! Hand-written because std's versions are opaque libm calls: the training kernels spend
//! most of their time in them and cannot vectorise a loop that calls them. These inline,
//! select instead of branching, and so vectorise over samples. They stay within a few ulp
//! of the exact values (tested below against std), which keeps the derivative-from-output
//! forms `1 - a^2` and `a (1 - a)` consistent with the function itself.

// The constants keep the digits of their sources (fdlibm, Cephes) so they can be checked.
#![allow(clippy::excessive_precision)]

/// `e^x` for `x <= 0` (larger arguments are not needed: callers pass `-|x|`). Arguments
/// below -708 are clamped there, which keeps `2^k` a normal number; the callers' results
/// no longer depend on `e^x` at that size.
#[inline(always)]
fn exp_nonpositive(x: f64) -> f64 {
    // Cody-Waite reduction x = k ln2 + r, |r| <= ln2/2, as in fdlibm: LN2_HI has trailing
    // zero bits, so k * LN2_HI is exact.
    const LN2_HI: f64 = 6.931_471_803_691_238_164_90e-1;
    const LN2_LO: f64 = 1.908_214_929_270_587_700_02e-10;
    const LOG2_E: f64 = std::f64::consts::LOG2_E;
    // Adding 1.5 * 2^52 rounds to an integer held in the low mantissa bits.
    const SHIFT: f64 = 6_755_399_441_055_744.0;
    let x = if x < -708.0 { -708.0 } else { x };
    let kd = x * LOG2_E + SHIFT;
    let k_bits = kd.to_bits();
    let k = kd - SHIFT;
    let r = (x - k * LN2_HI) - k * LN2_LO;
    // Taylor series to degree 13: the truncation error on |r| <= 0.347 is below 1e-17.
    let mut p = 1.0 / 6_227_020_800.0;
    for c in [
        1.0 / 479_001_600.0,
        1.0 / 39_916_800.0,
        1.0 / 3_628_800.0,
        1.0 / 362_880.0,
        1.0 / 40_320.0,
        1.0 / 5_040.0,
        1.0 / 720.0,
        1.0 / 120.0,
        1.0 / 24.0,
        1.0 / 6.0,
        0.5,
        1.0,
        1.0,
    ] {
        p = p * r + c;
    }
    // 2^k from the integer's bits: the low bits of `k_bits` are k in two's complement.
    let scale = f64::from_bits(k_bits.wrapping_add(1023) << 52);
    p * scale
}

/// `tanh(x)`: Cephes' rational approximation `x + x^3 P(x^2) / Q(x^2)` for `|x| < 0.625`,
/// `(1 - e^{-2|x|}) / (1 + e^{-2|x|})` with the sign of `x` beyond; one division either way.
/// NaN goes through the first form and stays NaN.
#[inline(always)]
pub fn tanh(x: f64) -> f64 {
    const P: [f64; 3] = [
        -9.643_991_794_250_522_386_28e-1,
        -9.928_772_310_019_185_865_64e1,
        -1.614_687_684_417_084_479_52e3,
    ];
    const Q: [f64; 3] = [
        1.128_116_784_916_329_314_02e2,
        2.235_488_390_601_004_485_83e3,
        4.844_063_053_251_254_860_48e3,
    ];
    let ax = x.abs();
    let z = x * x;
    let p = ((P[0] * z + P[1]) * z + P[2]) * z * x;
    let q = ((z + Q[0]) * z + Q[1]) * z + Q[2];
    let t = exp_nonpositive(-2.0 * ax);
    let small = ax < 0.625 || x.is_nan();
    let (num, den) = if small { (p, q) } else { (1.0 - t, 1.0 + t) };
    let r = num / den;
    if small {
        x + r
    } else {
        r.copysign(x)
    }
}

/// Logistic `1 / (1 + e^{-x})`, through `e^{-|x|}` so that neither side overflows or
/// loses relative accuracy. NaN stays NaN.
#[inline(always)]
pub fn logistic(x: f64) -> f64 {
    let t = exp_nonpositive(-x.abs());
    let num = if x >= 0.0 { 1.0 } else { t };
    num / (1.0 + t)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Largest error in ulp of `f` against `reference` on a dense grid of [-lim, lim].
    fn max_ulp(f: fn(f64) -> f64, reference: fn(f64) -> f64, lim: f64) -> f64 {
        let n = 400_000;
        (0..=n)
            .map(|i| -lim + 2.0 * lim * i as f64 / n as f64)
            .chain([1e-300, -1e-300, 1e-8, -1e-8, 0.625, -0.625, 0.624_999_999])
            .map(|x| {
                let (a, b) = (f(x), reference(x));
                let ulp = f64::from_bits(b.abs().to_bits() + 1) - b.abs();
                if a == b {
                    0.0
                } else {
                    (a - b).abs() / ulp
                }
            })
            .fold(0.0, f64::max)
    }

    #[test]
    fn tanh_is_within_a_few_ulp_of_std() {
        let e = max_ulp(tanh, f64::tanh, 25.0);
        assert!(e <= 4.0, "tanh max error {e} ulp");
        assert_eq!(tanh(0.0), 0.0);
        assert_eq!(tanh(800.0), 1.0);
        assert_eq!(tanh(f64::NEG_INFINITY), -1.0);
        assert!(tanh(f64::NAN).is_nan());
    }

    #[test]
    fn logistic_is_within_a_few_ulp_of_the_exact_form() {
        fn reference(x: f64) -> f64 {
            if x >= 0.0 {
                1.0 / (1.0 + (-x).exp())
            } else {
                x.exp() / (1.0 + x.exp())
            }
        }
        let e = max_ulp(logistic, reference, 700.0);
        assert!(e <= 4.0, "logistic max error {e} ulp");
        assert_eq!(logistic(800.0), 1.0);
        assert!(logistic(f64::NAN).is_nan());
    }
}
