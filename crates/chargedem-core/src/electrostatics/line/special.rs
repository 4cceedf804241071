//! Special functions for the line (1D-periodic) solvers: modified Bessel K₀, K₁, the
//! exponential integral E₁, Hurwitz ζ at integer shift, Gauss–Legendre nodes and a
//! Chebyshev fit helper. All arguments and results are dimensionless.
//!
//! - K₀(x), K₁(x), x ≤ 2: the power series (Abramowitz & Stegun 9.6.13, 9.6.11)
//!   K₀ = −(ln(x/2) + γ) I₀ + Σ_{k≥1} H_k y^k/(k!)²,
//!   K₁ = 1/x + ln(x/2) I₁ − (x/4) Σ_{k≥0} [ψ(k+1) + ψ(k+2)] y^k/(k!(k+1)!), y = x²/4,
//!   summed until the terms are below 1e-17 of the sum (at most 25 terms).
//! - K₀, K₁, x > 2: Steed's continued fraction CF2 in Temme's form (Temme, J. Comput.
//!   Phys. 19, 324 (1975), doi:10.1016/0021-9991(75)90082-0; Numerical Recipes §6.7),
//!   converged to 1e-16. Measured against mpmath: relative error ≤ 3e-15 (tests below).
//! - E₁(v): series −γ − ln v + Ein(v) for v ≤ 1, Ein(v) = Σ_{k≥1} (−1)^{k+1} v^k/(k·k!);
//!   the Lentz continued fraction (A&S 5.1.22) for v > 1.
//! - ζ(s, a) for integer a ≥ 1, s > 1: direct sum to a + 16 plus the Euler–Maclaurin tail
//!   with seven Bernoulli terms (error below 1e-18 relative for s ≥ 2).

/// Euler–Mascheroni constant γ.
pub const EULER_GAMMA: f64 = 0.577_215_664_901_532_9;

/// K₀(x) and K₁(x) for x > 0, relative accuracy ≈ 1e-15.
pub fn bessel_k01(x: f64) -> (f64, f64) {
    assert!(x > 0.0, "bessel_k01: x must be positive, got {x}");
    if x <= 2.0 {
        let y = 0.25 * x * x;
        let l = (0.5 * x).ln();
        // I0, I1 and the K series together.
        let mut t0 = 1.0; // y^k/(k!)^2
        let mut t1 = 1.0; // y^k/(k!(k+1)!)
        let mut i0 = 1.0;
        let mut i1s = 1.0;
        let mut h = 0.0; // H_k
        let mut s0 = 0.0;
        let mut s1 = -2.0 * EULER_GAMMA + 1.0; // ψ(1) + ψ(2) = −2γ + 1 for k = 0
        for k in 1..40 {
            let kf = k as f64;
            t0 *= y / (kf * kf);
            t1 *= y / (kf * (kf + 1.0));
            h += 1.0 / kf;
            i0 += t0;
            i1s += t1;
            s0 += h * t0;
            // ψ(k+1) + ψ(k+2) = −2γ + 2H_k + 1/(k+1)
            s1 += (-2.0 * EULER_GAMMA + 2.0 * h + 1.0 / (kf + 1.0)) * t1;
            if t0 < 1e-18 * i0 {
                break;
            }
        }
        let k0 = -(l + EULER_GAMMA) * i0 + s0;
        let i1 = 0.5 * x * i1s;
        let k1 = 1.0 / x + l * i1 - 0.25 * x * s1;
        (k0, k1)
    } else {
        let (g0, g1) = bessel_k01_scaled(x);
        let f = (std::f64::consts::FRAC_PI_2 / x).sqrt() * (-x).exp();
        (f * g0, f * g1)
    }
}

/// The scaled functions G_ν(x) = √(2x/π) eˣ K_ν(x), ν = 0, 1 (both → 1 as x → ∞).
pub fn bessel_k01_scaled(x: f64) -> (f64, f64) {
    if x <= 2.0 {
        let (k0, k1) = bessel_k01(x);
        let f = (2.0 * x / std::f64::consts::PI).sqrt() * x.exp();
        return (f * k0, f * k1);
    }
    // Temme's CF2 for ν = 0 (Numerical Recipes bessik, x ≥ 2 branch).
    let mut b = 2.0 * (1.0 + x);
    let mut d = 1.0 / b;
    let mut h = d;
    let mut delh = d;
    let mut q1 = 0.0;
    let mut q2 = 1.0;
    let a1 = 0.25;
    let mut q = a1;
    let mut c = a1;
    let mut a = -a1;
    let mut s = 1.0 + q * delh;
    for i in 2..10_000 {
        a -= 2.0 * (i - 1) as f64;
        c = -a * c / i as f64;
        let qnew = (q1 - b * q2) / a;
        q1 = q2;
        q2 = qnew;
        q += c * qnew;
        b += 2.0;
        d = 1.0 / (b + a * d);
        delh *= b * d - 1.0;
        h += delh;
        let dels = q * delh;
        s += dels;
        if (dels / s).abs() < 1e-17 {
            break;
        }
    }
    let h = a1 * h;
    let g0 = 1.0 / s;
    (g0, g0 * (x + 0.5 - h) / x)
}

/// Ein(v) = Σ_{k≥1} (−1)^{k+1} v^k/(k·k!) = γ + ln v + E₁(v), for 0 ≤ v ≤ 1.
fn ein_small(v: f64) -> f64 {
    let mut t = 1.0;
    let mut s = 0.0;
    for k in 1..40 {
        let kf = k as f64;
        t *= -v / kf;
        let term = -t / kf;
        s += term;
        if term.abs() < 1e-18 * s.abs().max(1e-300) {
            break;
        }
    }
    s
}

/// Continued fraction for E₁(v), v > 1 (modified Lentz).
fn e1_cf(v: f64) -> f64 {
    let mut b = v + 1.0;
    let mut c = 1.0 / 1e-300;
    let mut d = 1.0 / b;
    let mut h = d;
    for i in 1..10_000 {
        let an = -((i * i) as f64);
        b += 2.0;
        d = 1.0 / (an * d + b);
        c = b + an / c;
        let del = c * d;
        h *= del;
        if (del - 1.0).abs() < 1e-16 {
            break;
        }
    }
    h * (-v).exp()
}

/// The exponential integral E₁(v) = ∫_v^∞ e^{−t}/t dt, v > 0.
pub fn expint_e1(v: f64) -> f64 {
    assert!(v > 0.0, "expint_e1: v must be positive, got {v}");
    if v <= 1.0 {
        -EULER_GAMMA - v.ln() + ein_small(v)
    } else {
        e1_cf(v)
    }
}

/// ln v + E₁(v) for v ≥ 0 (finite at v = 0, where it is −γ).
pub fn ln_plus_e1(v: f64) -> f64 {
    assert!(v >= 0.0, "ln_plus_e1: v must be non-negative, got {v}");
    if v <= 1.0 {
        -EULER_GAMMA + ein_small(v)
    } else {
        v.ln() + e1_cf(v)
    }
}

/// Hurwitz ζ(s, a) = Σ_{n≥0} (n + a)^{−s} for integer a ≥ 1 and s > 1.
pub fn hurwitz_zeta_int(s: f64, a: u32) -> f64 {
    assert!(s > 1.0 && a >= 1, "hurwitz_zeta_int: need s > 1, a ≥ 1");
    let m = a + 16;
    let mut sum = 0.0;
    // Small terms first for accuracy.
    for n in (a..m).rev() {
        sum += (n as f64).powf(-s);
    }
    let mf = m as f64;
    let mut tail = mf.powf(1.0 - s) / (s - 1.0) + 0.5 * mf.powf(-s);
    // B_{2k}/(2k)!
    const B: [f64; 7] = [
        1.0 / 6.0 / 2.0,
        -1.0 / 30.0 / 24.0,
        1.0 / 42.0 / 720.0,
        -1.0 / 30.0 / 40320.0,
        5.0 / 66.0 / 3628800.0,
        -691.0 / 2730.0 / 479001600.0,
        7.0 / 6.0 / 87178291200.0,
    ];
    // term_k = B_{2k}/(2k)! · s(s+1)…(s+2k−2) · m^{−s−2k+1}
    let mut poch = s; // s(s+1)…(s+2k−2) for k = 1
    let mut pw = mf.powf(-s - 1.0);
    for (k, &bk) in B.iter().enumerate() {
        tail += bk * poch * pw;
        let kk = (k + 1) as f64;
        poch *= (s + 2.0 * kk - 1.0) * (s + 2.0 * kk);
        pw /= mf * mf;
    }
    sum + tail
}

/// n-point Gauss–Legendre nodes and weights on [−1, 1] (Newton on P_n, to 1e-15).
pub fn gauss_legendre(n: usize) -> (Vec<f64>, Vec<f64>) {
    let mut x = vec![0.0; n];
    let mut w = vec![0.0; n];
    for i in 0..n {
        let mut z = (std::f64::consts::PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
        let mut dp = 0.0;
        for _ in 0..100 {
            let (mut p0, mut p1) = (1.0, z);
            for k in 2..=n {
                let p2 = ((2 * k - 1) as f64 * z * p1 - (k - 1) as f64 * p0) / k as f64;
                p0 = p1;
                p1 = p2;
            }
            let pn = if n == 0 { 1.0 } else { p1 };
            let pnm1 = if n == 1 { 1.0 } else { p0 };
            dp = n as f64 * (z * pn - pnm1) / (z * z - 1.0);
            let dz = pn / dp;
            z -= dz;
            if dz.abs() < 1e-16 {
                break;
            }
        }
        x[i] = z;
        w[i] = 2.0 / ((1.0 - z * z) * dp * dp);
    }
    (x, w)
}

/// Chebyshev interpolant of `f` on [0, 1] with `n` coefficients (in y = 2t − 1):
/// f(t) ≈ c₀/2 + Σ_{k≥1} c_k T_k(2t − 1).
pub fn chebyshev_fit(f: impl Fn(f64) -> f64, n: usize) -> Vec<f64> {
    let pi = std::f64::consts::PI;
    let vals: Vec<f64> = (0..n).map(|j| f(0.5 * ((pi * (j as f64 + 0.5) / n as f64).cos() + 1.0))).collect();
    (0..n)
        .map(|k| {
            let s: f64 = (0..n).map(|j| vals[j] * (pi * k as f64 * (j as f64 + 0.5) / n as f64).cos()).sum();
            2.0 * s / n as f64
        })
        .collect()
}

/// Clenshaw evaluation of a [`chebyshev_fit`] series at t ∈ [0, 1].
#[inline]
pub fn chebyshev_eval(c: &[f64], t: f64) -> f64 {
    let y2 = 2.0 * (2.0 * t - 1.0);
    let mut b1 = 0.0;
    let mut b2 = 0.0;
    for &ck in c[1..].iter().rev() {
        let b0 = ck + y2 * b1 - b2;
        b2 = b1;
        b1 = b0;
    }
    0.5 * c[0] + 0.5 * y2 * b1 - b2
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rel(a: f64, b: f64) -> f64 {
        ((a - b) / b).abs()
    }

    #[test]
    fn bessel_k_against_mpmath() {
        // (x, K0, K1) from mpmath 1.3 at 30 digits, rounded.
        let table = [
            (1e-3, 7.023_688_800_562_381, 999.996_238_156_085_6),
            (0.1, 2.427_069_024_702_017, 9.853_844_780_870_606),
            (0.5, 0.924_419_071_227_665_9, 1.656_441_120_003_301),
            (1.0, 0.421_024_438_240_708_3, 0.601_907_230_197_234_6),
            (1.9, 0.128_845_979_276_047_5, 0.159_660_153_032_667_6),
            (2.0, 0.113_893_872_749_533_4, 0.139_865_881_816_522_4),
            (2.1, 0.100_783_740_889_966_9, 0.122_746_411_533_507_9),
            (5.0, 3.691_098_334_042_594e-3, 4.044_613_445_452_164e-3),
            (10.0, 1.778_006_231_616_765e-5, 1.864_877_345_382_559e-5),
            (30.0, 2.132_477_496_463_056e-14, 2.167_732_001_891_549e-14),
        ];
        for &(x, k0, k1) in &table {
            let (a, b) = bessel_k01(x);
            assert!(rel(a, k0) < 3e-15, "K0({x}) = {a:e} vs {k0:e}: {:e}", rel(a, k0));
            assert!(rel(b, k1) < 3e-15, "K1({x}) = {b:e} vs {k1:e}: {:e}", rel(b, k1));
        }
        // Wronskian-type identity at large x: scaled functions → 1 + (4ν²−1)/(8x).
        let (g0, g1) = bessel_k01_scaled(1e4);
        assert!((g0 - (1.0 - 1.0 / 8e4)).abs() < 1e-8 && (g1 - (1.0 + 3.0 / 8e4)).abs() < 1e-8);
    }

    #[test]
    fn e1_zeta_quadrature() {
        // mpmath e1
        for &(v, e) in &[
            (1e-3, 6.331_539_364_136_149),
            (0.5, 0.559_773_594_776_160_8),
            (1.0, 0.219_383_934_395_520_3),
            (1.5, 0.100_019_582_406_632_6),
            (7.0, 1.154_817_316_103_382_2e-4),
        ] {
            assert!(rel(expint_e1(v), e) < 2e-15, "E1({v}) = {} vs {e}", expint_e1(v));
            assert!(rel(ln_plus_e1(v), v.ln() + e) < 2e-14);
        }
        assert!((ln_plus_e1(0.0) + EULER_GAMMA).abs() < 1e-16);
        // ζ(3) = 1.2020569031595942853997, ζ(2, 2) = π²/6 − 1.
        assert!(rel(hurwitz_zeta_int(3.0, 1), 1.202_056_903_159_594_3) < 1e-15);
        assert!(rel(hurwitz_zeta_int(2.0, 2), std::f64::consts::PI.powi(2) / 6.0 - 1.0) < 1e-15);
        assert!(rel(hurwitz_zeta_int(41.0, 3), 3f64.powi(-41) * (1.0 + 0.75f64.powi(41) + 0.6f64.powi(41) + 0.5f64.powi(41))) < 1e-13);
        let (x, w) = gauss_legendre(12);
        let s: f64 = x.iter().zip(&w).map(|(x, w)| w * x.powi(22)).sum();
        assert!(rel(s, 2.0 / 23.0) < 1e-14);
        let c = chebyshev_fit(|t| (3.0 * t).exp(), 20);
        assert!(rel(chebyshev_eval(&c, 0.3), 0.9f64.exp()) < 1e-14);
    }
}
