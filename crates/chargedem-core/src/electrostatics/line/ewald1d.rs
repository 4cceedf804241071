//! Exact 1D-periodic Ewald sum: point charges in 3D space, periodic along x (period L),
//! open in y and z; a net charge is allowed. O(N² (n_r + m_max Q)), the oracle for [`super::mmm1d`].
//!
//! Pair potential (k_e = 1 units; x the pair separation along the period, reduced to
//! [−L/2, L/2), ρ = √(y² + z²) the transverse distance, r_n = |r + nL e_x|):
//!
//! φ(x, ρ) = lim_{M→∞} [ Σ_{|n|≤M} 1/r_n − (2/L) H_M ],   H_M = Σ_{n=1}^{M} 1/n,
//!
//! the image sum with the harmonic (charged-line) divergence subtracted. Splitting
//! 1/r = erfc(αr)/r + erf(αr)/r, writing erf(αr)/r = (2/√π)∫₀^α e^{−t²r²} dt and
//! applying Poisson summation along x gives, with k_m = 2πm/L,
//!
//! φ = Σ_n erfc(α r_n)/r_n
//!   + (2/L) Σ_{m≥1} cos(k_m x) Γ(0, a_m; b_m),   a_m = k_m²/(4α²), b_m = k_m²ρ²/4,
//!   − (2/L) [ ln ρ + ½ E₁(α²ρ²) ] + (2/L) [ ln(2L) − γ ],
//!
//! with the generalised incomplete gamma function Γ(s, a; b) = ∫_a^∞ u^{s−1} e^{−u−b/u} du
//! (Chaudhry & Zubair 1994; for α → ∞, Γ(0, 0; b) = 2K₀(k_mρ), the far formula of MMM1D).
//! The m = 0 term ∫ dt/t e^{−t²ρ²} diverges at t → 0; a cutoff t₀ leaves
//! −ln ρ − ½E₁(α²ρ²) plus a ρ-independent constant, so the net charge only shifts E by a
//! constant ∝ Q². The constant (2/L)[ln(2L) − γ] is fixed by the α → ∞ limit, where φ is
//! the far formula (4/L) Σ K₀(k_mρ) cos(k_m x) − (2/L)[ln(ρ/2L) + γ] of the harmonic
//! convention above (Arnold & Holm 2005, eq. 8; checked against mpmath to 30 digits).
//! ∂φ/∂α = 0 term by term (the α-derivatives of the three parts cancel).
//!
//! Energy (per period, the physical energy up to a configuration-independent constant):
//! E = k_e [ Σ_{i<j} q_i q_j φ(r_ij) + ½ φ_self Σ_i q_i² ],
//! φ_self = lim_{r→0} [φ(r) − 1/r] = Σ_{n≠0} 1/(|n|L) − (2/L) H_∞ = 0 in this convention;
//! the code evaluates φ_self from its Ewald form (it vanishes to ~1e-15/L, a test checks
//! it), so E agrees in absolute value with [`super::mmm1d`]. The forces F_i = −∇_i E are
//! absolutely convergent image sums and exact.
//!
//! Forces per pair (on i, k_e q_i q_j units), ρ⃗ = (0, y, z):
//! real space Σ_n [erfc(αr_n)/r_n² + (2α/√π) e^{−α²r_n²}/r_n] r̂_n;
//! m ≥ 1: (2/L) k_m sin(k_m x) Γ(0, a_m; b_m) ê_x + (2/L) cos(k_m x) (k_m²/2) Γ(−1, a_m; b_m) ρ⃗;
//! m = 0: (2/L) (1 − e^{−α²ρ²})/ρ² ρ⃗.
//!
//! Γ(0, a; b) and Γ(−1, a; b) are evaluated by composite Gauss–Legendre quadrature
//! (12 nodes per panel): in σ = ln u on [a, 1] if a < 1 (panels of width ≤ ln 2), then in u
//! on panels [u, u + min(4, u/2)] up to u_peak + 40 + 10 b^{1/4}, u_peak = max(a, √b), beyond which
//! the integrand is below e^{−40} of its peak. The singularity at u = 0 stays ≥ 5
//! half-widths from every panel centre, so the
//! 12-point rule errs by < 1e-20 per panel; a test checks it against mpmath and E₁.
//!
//! References: M. Porto, J. Phys. A 33, 6211 (2000), doi:10.1088/0305-4470/33/35/309;
//! A. Bródka, Chem. Phys. Lett. 363, 604 (2002), doi:10.1016/S0009-2614(02)01245-3;
//! A. Arnold, C. Holm, J. Chem. Phys. 123, 144103 (2005), doi:10.1063/1.2052647;
//! M. A. Chaudhry, S. M. Zubair, J. Comput. Appl. Math. 55, 99 (1994).
//!
//! Parameters: `lx` L \[m\]; `alpha` α [1/m]; `r_cut` \[m\] (real-space images with r_n < r_cut);
//! `m_max` the number of reciprocal terms. Positions \[m\], charges \[C\], E \[J\], F \[N\].

use super::special::{expint_e1, gauss_legendre, ln_plus_e1, EULER_GAMMA};
use crate::electrostatics::special::{erfc, FRAC_1_SQRT_PI};
use crate::units::K_E;
use std::f64::consts::PI;

const GL_NODES: usize = 12;

/// Quadrature nodes for the integrals over u ≥ a of one reciprocal term.
#[derive(Clone, Debug)]
struct GammaRule {
    /// Node u_i, weight w_i/u_i (the measure du/u folded in), for each node.
    nodes: Vec<(f64, f64)>,
}

impl GammaRule {
    /// Rule for ∫_a^{u_max} f(u) du/u.
    fn new(a: f64, u_max: f64, xg: &[f64], wg: &[f64]) -> GammaRule {
        let mut nodes = Vec::new();
        let mut lo = a;
        if a < 1.0 {
            // σ = ln u: du/u = dσ.
            let (s0, s1) = (a.ln(), 0.0);
            let np = ((s1 - s0) / std::f64::consts::LN_2).ceil().max(1.0) as usize;
            let h = (s1 - s0) / np as f64;
            for p in 0..np {
                let c = s0 + (p as f64 + 0.5) * h;
                for (x, w) in xg.iter().zip(wg) {
                    nodes.push(((c + 0.5 * h * x).exp(), 0.5 * h * w));
                }
            }
            lo = 1.0;
        }
        // Panels [u, u + min(4, u/2)]: the singularity of the integrand at u = 0 stays
        // at ≥ 5 half-widths from each panel centre (Bernstein ellipse ρ ≥ 9.9).
        while lo < u_max {
            let h = (0.5 * lo).min(4.0).min(u_max - lo).max(1e-3);
            let c = lo + 0.5 * h;
            for (x, w) in xg.iter().zip(wg) {
                let u = c + 0.5 * h * x;
                nodes.push((u, 0.5 * h * w / u));
            }
            lo += h;
        }
        GammaRule { nodes }
    }

    /// (Γ(0, a; b), Γ(−1, a; b)).
    #[inline]
    fn eval(&self, b: f64) -> (f64, f64) {
        let (mut g0, mut g1) = (0.0, 0.0);
        for &(u, w) in &self.nodes {
            let f = w * (-u - b / u).exp();
            g0 += f;
            g1 += f / u;
        }
        (g0, g1)
    }
}

/// Upper integration limit for Γ(·, a; b).
fn u_max(a: f64, b: f64) -> f64 {
    a.max(b.sqrt()) + 40.0 + 10.0 * b.sqrt().sqrt()
}

/// Γ(0, a; b), Γ(−1, a; b) by the quadrature of [`Ewald1d`] (a > 0, b ≥ 0); for tests.
pub fn gen_incomplete_gamma(a: f64, b: f64) -> (f64, f64) {
    let (xg, wg) = gauss_legendre(GL_NODES);
    GammaRule::new(a, u_max(a, b), &xg, &wg).eval(b)
}

/// The exact 1D-periodic Ewald solver (an oracle: exact to its tolerance).
#[derive(Clone, Debug)]
pub struct Ewald1d {
    lx: f64,
    alpha: f64,
    r_cut: f64,
    m_max: usize,
    n_real: i64,
    xg: Vec<f64>,
    wg: Vec<f64>,
    /// Per reciprocal term m = 1..=m_max: (k_m [1/m], a_m).
    kterms: Vec<(f64, f64)>,
    /// φ_self [1/m] (≈ 0, see the module doc).
    phi_self: f64,
}

impl Ewald1d {
    /// Builds the solver for period `lx` \[m\], splitting parameter `alpha` [1/m],
    /// real-space cutoff `r_cut` \[m\] and `m_max` reciprocal terms.
    ///
    /// # Errors
    /// If a length or parameter is not finite and positive.
    pub fn new(lx: f64, alpha: f64, r_cut: f64, m_max: usize) -> Result<Self, String> {
        for (name, v) in [("lx", lx), ("alpha", alpha), ("r_cut", r_cut)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("Ewald1d: {name} must be finite and positive, got {v}"));
            }
        }
        let (xg, wg) = gauss_legendre(GL_NODES);
        let kterms: Vec<(f64, f64)> = (1..=m_max)
            .map(|m| {
                let k = 2.0 * PI * m as f64 / lx;
                (k, k * k / (4.0 * alpha * alpha))
            })
            .collect();
        let n_real = (r_cut / lx).ceil() as i64 + 1;
        // φ_self = Σ_{n≠0} erfc(α|n|L)/(|n|L) + (2/L)Σ_m E₁(a_m) + (2/L)(γ/2 + ln α)
        //          + (2/L)(ln 2L − γ) − 2α/√π.
        let mut phi_self = 0.0;
        for n in 1..=n_real {
            let r = n as f64 * lx;
            if r < r_cut {
                phi_self += 2.0 * erfc(alpha * r) / r;
            }
        }
        for &(_, a) in &kterms {
            phi_self += (2.0 / lx) * expint_e1(a);
        }
        phi_self += (2.0 / lx) * (0.5 * EULER_GAMMA + alpha.ln()) + (2.0 / lx) * ((2.0 * lx).ln() - EULER_GAMMA)
            - 2.0 * alpha * FRAC_1_SQRT_PI;
        Ok(Ewald1d { lx, alpha, r_cut, m_max, n_real, xg, wg, kterms, phi_self })
    }

    /// A solver with truncation errors about `tol` relative (e.g. 1e-13):
    /// r_c = 4L, α = √(−ln tol)/r_c, m_max = ⌈2α√(−ln tol) L/(2π)⌉ (so e^{−a_m} < tol
    /// beyond the last term).
    ///
    /// # Errors
    /// If `lx` is not positive or `tol` is not in (0, 1).
    pub fn with_tolerance(lx: f64, tol: f64) -> Result<Self, String> {
        if !(tol > 0.0 && tol < 1.0) {
            return Err(format!("Ewald1d: tolerance must be in (0, 1), got {tol}"));
        }
        if !(lx.is_finite() && lx > 0.0) {
            return Err(format!("Ewald1d: lx must be finite and positive, got {lx}"));
        }
        let s = (-tol.ln()).sqrt();
        let r_cut = 4.0 * lx;
        let alpha = s / r_cut;
        let m_max = (2.0 * alpha * s * lx / (2.0 * PI)).ceil() as usize;
        Ewald1d::new(lx, alpha, r_cut, m_max)
    }

    /// Splitting parameter α [1/m], real-space cutoff \[m\] and number of reciprocal terms.
    pub fn parameters(&self) -> (f64, f64, usize) {
        (self.alpha, self.r_cut, self.m_max)
    }

    /// φ_self [1/m], zero up to rounding in the harmonic convention (module doc).
    pub fn phi_self(&self) -> f64 {
        self.phi_self
    }

    /// The pair kernel for separation `d` = r_i − r_j \[m\]: returns (φ [1/m], −∇φ [1/m²]),
    /// so that the pair energy is k_e q_i q_j φ and the force on i is k_e q_i q_j (−∇φ).
    pub fn pair(&self, d: [f64; 3]) -> (f64, [f64; 3]) {
        let (lx, alpha) = (self.lx, self.alpha);
        let x0 = d[0] - lx * (d[0] / lx).round();
        let rho2 = d[1] * d[1] + d[2] * d[2];
        let rc2 = self.r_cut * self.r_cut;
        let two_a_sqrtpi = 2.0 * alpha * FRAC_1_SQRT_PI;
        let mut phi = 0.0;
        let mut f = [0.0; 3];
        // Real space.
        for n in -self.n_real..=self.n_real {
            let x = x0 + n as f64 * lx;
            let r2 = x * x + rho2;
            if r2 < rc2 {
                let r = r2.sqrt();
                let ar = alpha * r;
                let e = erfc(ar) / r;
                phi += e;
                let fr = (e + two_a_sqrtpi * (-ar * ar).exp()) / r2;
                f[0] += fr * x;
                f[1] += fr * d[1];
                f[2] += fr * d[2];
            }
        }
        // Reciprocal m ≥ 1.
        let (s1, c1) = (2.0 * PI * x0 / lx).sin_cos();
        let (mut sm, mut cm) = (0.0, 1.0);
        let mut fperp = 0.0;
        for &(k, a) in &self.kterms {
            let t = sm * c1 + cm * s1;
            cm = cm * c1 - sm * s1;
            sm = t;
            let b = 0.25 * k * k * rho2;
            let rule = GammaRule::new(a, u_max(a, b), &self.xg, &self.wg);
            let (g0, gm1) = rule.eval(b);
            phi += (2.0 / lx) * cm * g0;
            f[0] += (2.0 / lx) * k * sm * g0;
            fperp += (2.0 / lx) * cm * 0.5 * k * k * gm1;
        }
        // m = 0: −(2/L)[ln ρ + ½E₁(α²ρ²)] = −(2/L)[½(ln v + E₁(v)) − ln α], v = α²ρ².
        let v = alpha * alpha * rho2;
        phi += -(2.0 / lx) * (0.5 * ln_plus_e1(v) - alpha.ln()) + (2.0 / lx) * ((2.0 * lx).ln() - EULER_GAMMA);
        // (1 − e^{−v})/ρ² = α² (1 − e^{−v})/v.
        let g = if v < 1e-12 { 1.0 - 0.5 * v } else { -(-v).exp_m1() / v };
        fperp += (2.0 / lx) * alpha * alpha * g;
        f[1] += fperp * d[1];
        f[2] += fperp * d[2];
        (phi, f)
    }

    /// Energy E \[J\] only (forces computed and discarded).
    pub fn energy(&self, pos: &[[f64; 3]], q: &[f64]) -> f64 {
        let mut f = vec![[0.0; 3]; pos.len()];
        self.compute(pos, q, &mut f)
    }

    /// Computes the Coulomb forces \[N\] (overwriting `forces`) and returns the energy E \[J\]
    /// (module doc: physical up to a configuration-independent constant).
    ///
    /// `pos` (n, 3) \[m\]: any x (periodic with period L), any y, z; `q` (n) \[C\].
    ///
    /// # Panics
    /// If the slice lengths differ.
    pub fn compute(&self, pos: &[[f64; 3]], q: &[f64], forces: &mut [[f64; 3]]) -> f64 {
        let n = pos.len();
        assert_eq!(q.len(), n, "q must have the length of pos");
        assert_eq!(forces.len(), n, "forces must have the length of pos");
        for f in forces.iter_mut() {
            *f = [0.0; 3];
        }
        let mut e = 0.0;
        for i in 0..n {
            for j in (i + 1)..n {
                let d = [pos[i][0] - pos[j][0], pos[i][1] - pos[j][1], pos[i][2] - pos[j][2]];
                let (phi, f) = self.pair(d);
                let qq = q[i] * q[j];
                e += qq * phi;
                for c in 0..3 {
                    forces[i][c] += K_E * qq * f[c];
                    forces[j][c] -= K_E * qq * f[c];
                }
            }
        }
        let q2: f64 = q.iter().map(|x| x * x).sum();
        K_E * (e + 0.5 * self.phi_self * q2)
    }
}

/// Independent reference: the explicit image sum over |n| ≤ M plus the analytic tail of
/// the two semi-infinite lines of images beyond, for the pair separation `d` = r_i − r_j
/// \[m\] in period `lx` \[m\]. Returns (φ [1/m], −∇φ [1/m²]) in the harmonic convention of
/// the module doc (exact as M → ∞).
///
/// Tail correction and its proof. Write s for the distance along x from charge i to an
/// image, so the images with n > M (on either side) sit at s = nL ∓ x̄, x̄ = x reduced.
/// Their force on i per k_e q_i q_j is Σ_{n>M} f(nL ∓ x̄) with f_ρ(s) = ρ/(s²+ρ²)^{3/2}
/// (transverse) and f_x(s) = s/(s²+ρ²)^{3/2} (along x, pointing away from each image).
/// Replace each sum by the integral over n from M + ½ (midpoint rule, spacing L):
/// Σ_{n>M} f(nL ∓ x̄) ≈ (1/L) ∫_{A∓}^∞ f(s) ds with A∓ = (M + ½)L ∓ x̄, which gives
/// - transverse: (1/(Lρ)) [1 − A/√(A² + ρ²)] per side, i.e. together the field
///   2k_eλ/ρ of an infinite line of density λ = q_j/L less the segment |s| < A that the
///   explicit sum has already counted;
/// - along x: (1/L) [1/√(A₊² + ρ²) − 1/√(A₋² + ρ²)] (the two sides nearly cancel).
///
/// On each cell [n − ½, n + ½] the midpoint rule errs by L² f''(ξ)/24 (Taylor with
/// remainder; the L² is d²/dn² = L² d²/ds²). For s ≥ ρ, |f_ρ''| ≤ 15ρ/s⁵ and
/// |f_x''| ≤ 15/s⁴ (f_ρ'' = 3ρ(4s² − ρ²)(s²+ρ²)^{−7/2}, f_x'' = s(6s² − 9ρ²)(s²+ρ²)^{−7/2}),
/// so with A ≥ ρ the error per side is at most (L/24)∫_A^∞ 15ρ/s⁵ ds = 5ρL/(32A⁴)
/// (transverse) and (L/24)∫_A^∞ 15/s⁴ ds = 5L/(24A³) (along x): relative to the force
/// scale 1/L², O(M⁻³). The energy uses the same midpoint tail for
/// Σ_{n>M} [1/r_n + 1/r_{−n} − 2/(nL)], whose integrand decays like 1/n³ (the 1/n² parts of
/// the two sides cancel), giving
/// (1/L)[2 ln(2L(M+½)) − ln(A₋ + √(A₋²+ρ²)) − ln(A₊ + √(A₊²+ρ²))], error O(M⁻²)/L.
///
/// Cost O(M); M ≈ 10⁵ gives ~1e-13 relative. Needs ρ > 0 or x̄ ≠ 0.
pub fn image_sum_pair(lx: f64, d: [f64; 3], m_images: usize) -> (f64, [f64; 3]) {
    let x = d[0] - lx * (d[0] / lx).round();
    let rho2 = d[1] * d[1] + d[2] * d[2];
    let m = m_images as i64;
    let (mut phi, mut fx, mut fp) = (0.0, 0.0, 0.0);
    // Smallest terms first.
    for n in (1..=m).rev() {
        for sgn in [-1.0, 1.0] {
            let dx = x + sgn * n as f64 * lx;
            let r2 = dx * dx + rho2;
            let r = r2.sqrt();
            phi += 1.0 / r;
            let ir3 = 1.0 / (r2 * r);
            fx += dx * ir3;
            fp += ir3;
        }
        phi -= 2.0 / (n as f64 * lx);
    }
    let r2 = x * x + rho2;
    let r = r2.sqrt();
    phi += 1.0 / r;
    fx += x / (r2 * r);
    fp += 1.0 / (r2 * r);
    // Tails.
    let u0 = m as f64 + 0.5;
    let am = u0 * lx - x;
    let ap = u0 * lx + x;
    let (sm, sp) = ((am * am + rho2).sqrt(), (ap * ap + rho2).sqrt());
    // transverse: (1/(Lρ))[2 − A₋/√ − A₊/√] → as a coefficient of ρ⃗: divide by ρ once more,
    // using 1 − A/√(A²+ρ²) = ρ²/(√(A²+ρ²)(√(A²+ρ²) + A)).
    fp += (1.0 / lx) * (1.0 / (sm * (sm + am)) + 1.0 / (sp * (sp + ap)));
    fx += (1.0 / lx) * (1.0 / sp - 1.0 / sm);
    phi += (1.0 / lx) * (2.0 * (2.0 * lx * u0).ln() - (am + sm).ln() - (ap + sp).ln());
    (phi, [fx, fp * d[1], fp * d[2]])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn generalised_gamma_against_references() {
        // mpmath quad of ∫_a^∞ u^{s−1} e^{−u−b/u} du.
        let cases = [
            (0.3, 0.7, 0.317_794_767_818_259_71, 0.408_439_051_277_765_73),
            (2.5, 4.0, 7.204_685_390_059_082e-3, 2.176_652_519_843_791_7e-3),
            (9.0, 0.01, 1.243_471_218_131_714_3e-5, 1.263_553_283_423_360_6e-6),
            (1.0, 400.0, 1.678_572_220_019_927_5e-18, 8.497_131_954_861_231_6e-20),
        ];
        for &(a, b, g0, gm1) in &cases {
            let (x, y) = gen_incomplete_gamma(a, b);
            assert!(((x - g0) / g0).abs() < 1e-13, "Γ(0,{a};{b}) = {x:e} vs {g0:e}");
            assert!(((y - gm1) / gm1).abs() < 1e-13, "Γ(−1,{a};{b}) = {y:e} vs {gm1:e}");
        }
        // b = 0: E₁(a).
        let (x, _) = gen_incomplete_gamma(0.2, 0.0);
        assert!(((x - expint_e1(0.2)) / x).abs() < 1e-14);
    }
}
