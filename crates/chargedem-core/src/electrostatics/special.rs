//! Error function family: `erf`, `erfc` and the scaled `erfcx(x) = e^{x²} erfc(x)`.
//!
//! erf(x) = (2/√π) ∫₀ˣ e^{−t²} dt,  erfc(x) = 1 − erf(x),  erfcx(x) = e^{x²} erfc(x).
//!
//! Reference: the rational approximations of FreeBSD `msun/src/s_erf.c` (fdlibm, Sun
//! Microsystems 1993; relative error below one ulp for erf, a few ulp for erfc). The
//! scaled form reuses the fdlibm fit g(1/x²) = ln(x erfc x) + x² + 0.5625 for x ≥ 1.25,
//! so erfcx never forms e^{x²} and e^{−x²} separately; above x = 28 it uses the
//! asymptotic series. The Rust standard library has no erfc, hence this module.
//!
//! The fdlibm notice, which its licence requires to be preserved:
//! Copyright (C) 1993 by Sun Microsystems, Inc. All rights reserved.
//! Developed at SunPro, a Sun Microsystems, Inc. business.
//! Permission to use, copy, modify, and distribute this software is freely granted,
//! provided that this notice is preserved.

// The coefficients keep fdlibm's printed digits, so that they can be checked against the
// source; each parses to the f64 that fdlibm's own parse gives.
#![allow(clippy::excessive_precision)]

const ERX: f64 = 8.45062911510467529297e-01;
const EFX8: f64 = 1.02703333676410069053e+00;
const PP0: f64 = 1.28379167095512558561e-01;
const PP1: f64 = -3.25042107247001499370e-01;
const PP2: f64 = -2.84817495755985104766e-02;
const PP3: f64 = -5.77027029648944159157e-03;
const PP4: f64 = -2.37630166566501626084e-05;
const QQ1: f64 = 3.97917223959155352819e-01;
const QQ2: f64 = 6.50222499887672944485e-02;
const QQ3: f64 = 5.08130628187576562776e-03;
const QQ4: f64 = 1.32494738004321644526e-04;
const QQ5: f64 = -3.96022827877536812320e-06;
const PA0: f64 = -2.36211856075265944077e-03;
const PA1: f64 = 4.14856118683748331666e-01;
const PA2: f64 = -3.72207876035701323847e-01;
const PA3: f64 = 3.18346619901161753674e-01;
const PA4: f64 = -1.10894694282396677476e-01;
const PA5: f64 = 3.54783043256182359371e-02;
const PA6: f64 = -2.16637559486879084300e-03;
const QA1: f64 = 1.06420880400844228286e-01;
const QA2: f64 = 5.40397917702171048937e-01;
const QA3: f64 = 7.18286544141962662868e-02;
const QA4: f64 = 1.26171219808761642112e-01;
const QA5: f64 = 1.36370839120290507362e-02;
const QA6: f64 = 1.19844998467991074170e-02;
const RA0: f64 = -9.86494403484714822705e-03;
const RA1: f64 = -6.93858572707181764372e-01;
const RA2: f64 = -1.05586262253232909814e+01;
const RA3: f64 = -6.23753324503260060396e+01;
const RA4: f64 = -1.62396669462573470355e+02;
const RA5: f64 = -1.84605092906711035994e+02;
const RA6: f64 = -8.12874355063065934246e+01;
const RA7: f64 = -9.81432934416914548592e+00;
const SA1: f64 = 1.96512716674392571292e+01;
const SA2: f64 = 1.37657754143519042600e+02;
const SA3: f64 = 4.34565877475229228821e+02;
const SA4: f64 = 6.45387271733267880336e+02;
const SA5: f64 = 4.29008140027567833386e+02;
const SA6: f64 = 1.08635005541779435134e+02;
const SA7: f64 = 6.57024977031928170135e+00;
const SA8: f64 = -6.04244152148580987438e-02;
const RB0: f64 = -9.86494292470009928597e-03;
const RB1: f64 = -7.99283237680523006574e-01;
const RB2: f64 = -1.77579549177547519889e+01;
const RB3: f64 = -1.60636384855821916062e+02;
const RB4: f64 = -6.37566443368389627722e+02;
const RB5: f64 = -1.02509513161107724954e+03;
const RB6: f64 = -4.83519191608651397019e+02;
const SB1: f64 = 3.03380607434824582924e+01;
const SB2: f64 = 3.25792512996573918826e+02;
const SB3: f64 = 1.53672958608443695994e+03;
const SB4: f64 = 3.19985821950859553908e+03;
const SB5: f64 = 2.55305040643316442583e+03;
const SB6: f64 = 4.74528541206955367215e+02;
const SB7: f64 = -2.24409524465858183362e+01;

/// 1/√π.
pub const FRAC_1_SQRT_PI: f64 = 0.564_189_583_547_756_3;

/// erf(x)/x − 1 on |x| < 0.84375 (fdlibm R = P/Q).
#[inline]
fn small_ratio(x: f64) -> f64 {
    let z = x * x;
    let r = PP0 + z * (PP1 + z * (PP2 + z * (PP3 + z * PP4)));
    let s = 1.0 + z * (QQ1 + z * (QQ2 + z * (QQ3 + z * (QQ4 + z * QQ5))));
    r / s
}

/// erf(1 + s) − ERX for |x| in [0.84375, 1.25], s = |x| − 1.
#[inline]
fn near_one(ax: f64) -> f64 {
    let s = ax - 1.0;
    let p = PA0 + s * (PA1 + s * (PA2 + s * (PA3 + s * (PA4 + s * (PA5 + s * PA6)))));
    let q = 1.0 + s * (QA1 + s * (QA2 + s * (QA3 + s * (QA4 + s * (QA5 + s * QA6)))));
    p / q
}

/// g = ln(x erfc x) + x² + 0.5625 for x ≥ 1.25 (fdlibm R/S in 1/x²).
#[inline]
fn tail_log(ax: f64) -> f64 {
    let s = 1.0 / (ax * ax);
    if ax < 1.0 / 0.35 {
        let r = RA0 + s * (RA1 + s * (RA2 + s * (RA3 + s * (RA4 + s * (RA5 + s * (RA6 + s * RA7))))));
        let bs = 1.0
            + s * (SA1 + s * (SA2 + s * (SA3 + s * (SA4 + s * (SA5 + s * (SA6 + s * (SA7 + s * SA8)))))));
        r / bs
    } else {
        let r = RB0 + s * (RB1 + s * (RB2 + s * (RB3 + s * (RB4 + s * (RB5 + s * RB6)))));
        let bs = 1.0 + s * (SB1 + s * (SB2 + s * (SB3 + s * (SB4 + s * (SB5 + s * (SB6 + s * SB7))))));
        r / bs
    }
}

/// erfc(x) for x ≥ 1.25 with the fdlibm split of x² to keep e^{−x²} accurate.
#[inline]
fn erfc_tail(ax: f64) -> f64 {
    if ax >= 28.0 {
        return 0.0;
    }
    // z = ax with the low 32 bits cleared, so z*z is exact.
    let z = f64::from_bits(ax.to_bits() & 0xffff_ffff_0000_0000);
    (-z * z - 0.5625).exp() * ((z - ax) * (z + ax) + tail_log(ax)).exp() / ax
}

/// The error function erf(x) (dimensionless), accurate to about one ulp.
pub fn erf(x: f64) -> f64 {
    if x.is_nan() {
        return x;
    }
    let ax = x.abs();
    if ax < 0.84375 {
        if ax < 3.725_290_298_461_914e-9 {
            return 0.125 * (8.0 * x + EFX8 * x);
        }
        return x + x * small_ratio(x);
    }
    let y = if ax < 1.25 {
        ERX + near_one(ax)
    } else if ax < 6.0 {
        1.0 - erfc_tail(ax)
    } else {
        1.0
    };
    if x < 0.0 {
        -y
    } else {
        y
    }
}

/// The complementary error function erfc(x) = 1 − erf(x) (dimensionless), accurate to a
/// few ulp in relative terms for all x (no cancellation for large positive x).
pub fn erfc(x: f64) -> f64 {
    if x.is_nan() {
        return x;
    }
    let ax = x.abs();
    if ax < 0.84375 {
        let y = small_ratio(x);
        if x < 0.25 {
            return 1.0 - (x + x * y);
        }
        return 0.5 - (x - 0.5 + x * y);
    }
    let t = if ax < 1.25 { 1.0 - ERX - near_one(ax) } else { erfc_tail(ax) };
    if x < 0.0 {
        2.0 - t
    } else {
        t
    }
}

/// The scaled complementary error function erfcx(x) = e^{x²} erfc(x) (dimensionless).
///
/// Finite and accurate (a few ulp) for all x ≥ 0, where e^{x²} alone would overflow; for
/// x < 0 it is 2e^{x²} − erfcx(−x), which overflows to +∞ below x ≈ −26.6.
pub fn erfcx(x: f64) -> f64 {
    if x.is_nan() {
        return x;
    }
    if x < 0.0 {
        return 2.0 * (x * x).exp() - erfcx(-x);
    }
    if x < 1.25 {
        return (x * x).exp() * erfc(x);
    }
    if x < 28.0 {
        return (tail_log(x) - 0.5625).exp() / x;
    }
    // Asymptotic series 1/(x√π) Σ (−1)^n (2n−1)!! / (2x²)^n; 7 terms reach 1e-16 at x = 28.
    let s = 1.0 / (2.0 * x * x);
    let mut term = 1.0;
    let mut sum = 1.0;
    for n in 1..8 {
        term *= -((2 * n - 1) as f64) * s;
        sum += term;
    }
    sum * FRAC_1_SQRT_PI / x
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rel(a: f64, b: f64) -> f64 {
        ((a - b) / b).abs()
    }

    #[test]
    fn known_values() {
        // Reference values from Abramowitz & Stegun / mpmath (30 digits, rounded).
        let table = [
            (0.1, 0.887_537_083_981_715_1),
            (0.5, 0.479_500_122_186_953_5),
            (1.0, 0.157_299_207_050_285_1),
            (1.5, 0.033_894_853_524_689_27),
            (2.0, 4.677_734_981_047_266e-3),
            (3.0, 2.209_049_699_858_544e-5),
            (5.0, 1.537_459_794_428_035e-12),
            (10.0, 2.088_487_583_762_545e-45),
            (20.0, 5.395_865_611_607_901e-176),
        ];
        for &(x, v) in &table {
            assert!(rel(erfc(x), v) < 4e-15, "erfc({x}) = {} vs {v}", erfc(x));
            assert!(rel(erfcx(x), v * (x * x).exp()) < 1e-13 || x > 20.0);
        }
        assert!(rel(erf(0.5), 0.520_499_877_813_046_5) < 2e-16);
        assert!(rel(erfc(-1.0), 1.842_700_792_949_715) < 2e-16);
        // erfcx at large argument against the asymptotic expansion.
        assert!(rel(erfcx(100.0), 5.641_613_782_989_433e-3) < 1e-14);
        assert!(rel(erfcx(27.0), 2.088_160_799_042_094e-2) < 1e-14);
        assert!(rel(erfcx(30.0), 1.879_588_886_141_675e-2) < 1e-14);
    }

    #[test]
    fn erfcx_continuous_at_branches() {
        for &x in &[1.25, 1.0 / 0.35, 28.0] {
            let a = erfcx(x * (1.0 - 1e-15));
            let b = erfcx(x * (1.0 + 1e-15));
            assert!(rel(a, b) < 2e-14, "jump at {x}: {a} {b}");
        }
    }
}
