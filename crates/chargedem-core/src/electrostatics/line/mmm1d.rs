//! MMM1D: Coulomb forces and energy of point charges periodic along x (period L), open in
//! y, z, net charge allowed; O(N²) with a-priori error control. The production solver
//! for the 2D bed (its oracle is [`super::ewald1d`]).
//!
//! Reference: A. Arnold, C. Holm, "MMM1D: A method for calculating electrostatic
//! interactions in one-dimensional periodic geometries", J. Chem. Phys. 123, 144103
//! (2005), doi:10.1063/1.2052647. The near formula here sums N ≥ 1 images per side
//! explicitly (ESPResSo's `mmm1d.cpp` uses N = 1) and expands the rest about n₀ = N + 1.
//!
//! Pair function (k_e = 1, dimensionless x̂ = x/L ∈ [−½, ½), ρ̂ = ρ/L, ρ² = y² + z²):
//! φ = (1/L) φ̂ with φ̂ = lim_M [Σ_{|n|≤M} 1/|r̂_n| − 2H_M], the harmonic convention of
//! [`super::ewald1d`] (same energy, not just the same differences).
//!
//! Far formula (ρ ≥ ρ_s), exact as P → ∞ (Poisson summation along x):
//!   φ̂ = 4 Σ_{p=1}^{P} K₀(2πpρ̂) cos(2πpx̂) − 2[ln(ρ̂/2) + γ],
//!   F̂_x = 8π Σ p K₀(2πpρ̂) sin(2πpx̂),  F̂_ρ = 8π Σ p K₁(2πpρ̂) cos(2πpx̂) + 2/ρ̂.
//! The −2 ln ρ̂ term is the m = 0 (line-charge) term: it carries the net charge exactly;
//! its field 2/ρ̂ is the field 2k_eλ/ρ of a line of density λ = q/L.
//!
//! Near formula (ρ < ρ_s), exact as the series is extended:
//!   φ̂ = Σ_{|n|≤N} 1/|r̂_n| − 2H_N + Σ_{k,j≥0} d_kj ρ̂^{2k} x̂^{2j},
//!   d_kj = 2 (−½ choose k) (2k+2j choose 2j) ζ(2k+2j+1, n₀), d₀₀ = 0,
//! from 1/√(u² + ρ²) = Σ_k (−½ choose k) ρ^{2k} u^{−2k−1} for the images |n| ≥ n₀ and the
//! Taylor series of ζ(s, n₀ ± x̂) in x̂ (its k = 0 part is the polygamma combination
//! 2ψ(n₀) − ψ(n₀+x̂) − ψ(n₀−x̂) of the paper). It converges absolutely for ρ̂ + |x̂| < n₀;
//! the code restricts ρ̂_s ≤ N.
//!
//! Error control (all bounds per pair, on the dimensionless force F̂, i.e. in units of
//! k_e q_i q_j / L²):
//! - Far: for ρ ≥ ρ_s, |δF̂| ≤ 8π Σ_{p>P} p [K₀ + K₁](2πpρ̂_s) (K_ν decreasing).
//! - Near: with T_kj = |d_kj| ρ̂_s^{2k} 4^{−j} (|x̂| ≤ ½), a term contributes at most
//!   F_kj = T_kj (4j + 2k/ρ̂_s) to |F̂| and T_kj to φ̂; the code keeps, for each k, all
//!   j ≤ J_k with J_k the last j where max(F_kj, T_kj) > τ, and the bound is the sum of
//!   the F_kj left out (scanned to k, j < 120; the rest is below 1e-30).
//! - Bessel functions in the hot loop: K_ν(w) = √(π/2w) e^{−w} G_ν(w) with
//!   e^{−pw₁} = (e^{−w₁})^p and G_ν fitted by a Chebyshev series in t = 2πρ̂_s/w ∈ (0, 1],
//!   its degree raised until the fit error costs < 1 % of τ (checked on 257 points
//!   against [`super::special::bessel_k01_scaled`], ≈ 1e-15).
//! - [`Mmm1d::tune`] turns a requested relative rms force error into (ρ_s, P, N, τ):
//!   it evaluates, for the configuration, the leading omitted terms of both series pair by
//!   pair (far: p = P+1..P+4; near: the omitted terms within 10³ of τ) summed per charge
//!   with signs, and reports their rms over charges relative to F_rms.
//!
//! Parameters ([`Mmm1dParams`]): `switch_radius` ρ_s \[m\]; `far_terms` P; `near_images` N;
//! `pair_tolerance` τ (dimensionless, units of k_e q_i q_j / L²). Positions \[m\] (n, 3),
//! charges \[C\], energy \[J\] (physical up to a configuration-independent constant when
//! Σq ≠ 0; identical to [`super::ewald1d`]), forces \[N\]. Deterministic; the hot loop does
//! not allocate.

use super::special::{bessel_k01, bessel_k01_scaled, chebyshev_eval, chebyshev_fit, hurwitz_zeta_int, EULER_GAMMA};
use crate::units::K_E;
use std::f64::consts::PI;

const SCAN: usize = 120;

/// MMM1D parameters (see the module doc).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Mmm1dParams {
    /// Switching radius ρ_s \[m\] between the near (ρ < ρ_s) and far (ρ ≥ ρ_s) formulas,
    /// with 0.05 L ≤ ρ_s ≤ N L.
    pub switch_radius: f64,
    /// Number P ≥ 1 of Bessel terms in the far formula.
    pub far_terms: usize,
    /// Number N ≥ 1 of images per side summed explicitly in the near formula.
    pub near_images: usize,
    /// Near-series truncation τ > 0 (dimensionless pairwise force, units k_e q_i q_j / L²).
    pub pair_tolerance: f64,
}

/// The MMM1D solver for one period L.
#[derive(Clone, Debug)]
pub struct Mmm1d {
    params: Mmm1dParams,
    lx: f64,
    /// ρ̂_s and ρ̂_s².
    rs: f64,
    rs2: f64,
    /// 2 H_N.
    harm: f64,
    /// Near coefficients d_kj, k = 0..=K, j = 0..=J_k, flattened; offsets per k.
    koff: Vec<usize>,
    coef: Vec<f64>,
    /// Chebyshev series of G₀, G₁ in t.
    cheb0: Vec<f64>,
    cheb1: Vec<f64>,
    /// 1/p and 1/√p for p = 1..=P.
    inv_p: Vec<f64>,
    inv_sqrt_p: Vec<f64>,
    near_bound: f64,
    far_bound: f64,
    /// Per-i pair scratch (structure of arrays), sized to the charge count on first use.
    scratch: Scratch,
}

/// Scratch arrays for one row i of the pair loop: compacted near and far pairs
/// (structure of arrays) and `NTMP` temporaries of the same length in one buffer.
#[derive(Clone, Debug, Default)]
struct Scratch {
    cap: usize,
    idx: Vec<usize>,
    x: Vec<f64>,
    y: Vec<f64>,
    z: Vec<f64>,
    w: Vec<f64>,
    phi: Vec<f64>,
    fx: Vec<f64>,
    c: Vec<f64>,
    tmp: Vec<f64>,
}

const NTMP: usize = 16;

impl Scratch {
    fn ensure(&mut self, n: usize) {
        if self.cap < n {
            self.cap = n;
            for v in [&mut self.x, &mut self.y, &mut self.z, &mut self.w, &mut self.phi, &mut self.fx, &mut self.c] {
                v.resize(n, 0.0);
            }
            self.idx.resize(n, 0);
            self.tmp.resize(NTMP * n, 0.0);
        }
    }
}

/// Near-series data for (ρ̂_s, N, τ): per k the last kept j, the kept coefficient list,
/// the omitted bound, and the omitted terms within 1e4 of τ (k, j, d_kj).
struct NearSeries {
    koff: Vec<usize>,
    coef: Vec<f64>,
    bound: f64,
    band: Vec<(usize, usize, f64)>,
}

/// ζ(s, N + 1) for s = 0..=4·SCAN+2 (entries below s = 2 unused).
fn zeta_table(n_img: usize) -> Vec<f64> {
    let n0 = (n_img + 1) as u32;
    (0..=(4 * SCAN + 2)).map(|s| if s >= 2 { hurwitz_zeta_int(s as f64, n0) } else { 0.0 }).collect()
}

fn near_series(rs: f64, zeta: &[f64], tau: f64, with_band: bool) -> NearSeries {
    let rs2 = rs * rs;
    let mut koff = vec![0];
    let mut coef = Vec::new();
    let mut bound = 0.0;
    let mut band = Vec::new();
    let mut ck = 1.0; // (−½ choose k)
    let mut wk = 1.0; // ρ̂_s^{2k}
    let mut kept_any = true;
    for k in 0..SCAN {
        if k > 0 {
            ck *= -((2 * k - 1) as f64) / ((2 * k) as f64);
            wk *= rs2;
        }
        let mut d = vec![0.0; SCAN];
        let mut tb = vec![0.0; SCAN];
        let mut binom = 1.0; // (2k+2j choose 2j)
        let mut uj = 1.0; // 4^{−j}
        let mut last = None;
        for j in 0..SCAN {
            if j > 0 {
                let (a, b) = ((2 * k + 2 * j) as f64, (2 * j) as f64);
                binom *= a * (a - 1.0) / (b * (b - 1.0));
                uj *= 0.25;
            }
            if k == 0 && j == 0 {
                continue;
            }
            d[j] = 2.0 * ck * binom * zeta[2 * k + 2 * j + 1];
            let t = d[j].abs() * wk * uj;
            let f = t * (4.0 * j as f64 + 2.0 * k as f64 / rs);
            tb[j] = f.max(t);
            if tb[j] > tau {
                last = Some(j);
            }
        }
        match last {
            Some(jl) if kept_any => {
                coef.extend_from_slice(&d[..=jl]);
                koff.push(coef.len());
                for j in (jl + 1)..SCAN {
                    bound += tb[j];
                    if with_band && tb[j] > 1e-3 * tau {
                        band.push((k, j, d[j]));
                    }
                }
            }
            _ => {
                kept_any = false;
                for j in 0..SCAN {
                    bound += tb[j];
                    if with_band && tb[j] > 1e-3 * tau {
                        band.push((k, j, d[j]));
                    }
                }
            }
        }
    }
    NearSeries { koff, coef, bound, band }
}

/// 8π Σ_{p>P} p [K₀ + K₁](2πpρ̂) (pairwise far-formula force bound).
fn far_bound(rs: f64, p_terms: usize) -> f64 {
    let z = 2.0 * PI * rs;
    let mut s = 0.0;
    for p in (p_terms + 1)..(p_terms + 400) {
        let (k0, k1) = bessel_k01(p as f64 * z);
        let t = p as f64 * (k0 + k1);
        s += t;
        if t < 1e-20 * s {
            break;
        }
    }
    8.0 * PI * s
}

/// Round to nearest (ties to even) for |x| < 2^51 without a libm call.
#[inline(always)]
fn round_fast(x: f64) -> f64 {
    const M: f64 = 6_755_399_441_055_744.0; // 1.5 · 2^52
    (x + M) - M
}

impl Mmm1d {
    /// Builds the solver for period `lx` \[m\].
    ///
    /// # Errors
    /// If `lx` or a parameter is out of range (see [`Mmm1dParams`]).
    pub fn new(params: Mmm1dParams, lx: f64) -> Result<Self, String> {
        if !(lx.is_finite() && lx > 0.0) {
            return Err(format!("Mmm1d: lx must be finite and positive, got {lx}"));
        }
        let p = params;
        if p.near_images < 1 || p.near_images > 8 {
            return Err(format!("Mmm1d: near_images must be in 1..=8, got {}", p.near_images));
        }
        let rs = p.switch_radius / lx;
        if !(rs >= 0.05 - 1e-12 && rs <= p.near_images as f64 + 1e-12) {
            return Err(format!(
                "Mmm1d: switch_radius/lx must be in [0.05, near_images = {}], got {rs}",
                p.near_images
            ));
        }
        if p.far_terms < 1 || p.far_terms > 400 {
            return Err(format!("Mmm1d: far_terms must be in 1..=400, got {}", p.far_terms));
        }
        if !(p.pair_tolerance.is_finite() && p.pair_tolerance > 0.0) {
            return Err(format!("Mmm1d: pair_tolerance must be positive, got {}", p.pair_tolerance));
        }
        let ns = near_series(rs, &zeta_table(p.near_images), p.pair_tolerance, false);
        let harm: f64 = (1..=p.near_images).map(|n| 2.0 / n as f64).sum();
        // Bessel fits.
        let zs = 2.0 * PI * rs;
        let mut fscale = 0.0;
        for pp in 1..=p.far_terms {
            let (k0, k1) = bessel_k01(pp as f64 * zs);
            fscale += 8.0 * PI * pp as f64 * (k0 + k1);
        }
        let fit_tol = (0.01 * p.pair_tolerance / fscale.max(1e-300)).max(2e-15);
        let g = |t: f64, nu: usize| -> f64 {
            if t <= 0.0 {
                1.0
            } else {
                let (a, b) = bessel_k01_scaled(zs / t);
                if nu == 0 {
                    a
                } else {
                    b
                }
            }
        };
        let test: Vec<(f64, f64, f64)> = (0..=256)
            .map(|i| {
                let t = i as f64 / 256.0;
                (t, g(t, 0), g(t, 1))
            })
            .collect();
        let mut fit = None;
        for n in 3..=60 {
            let c0 = chebyshev_fit(|t| g(t, 0), n);
            let c1 = chebyshev_fit(|t| g(t, 1), n);
            let err = test
                .iter()
                .map(|&(t, a, b)| (chebyshev_eval(&c0, t) - a).abs().max((chebyshev_eval(&c1, t) - b).abs()))
                .fold(0.0, f64::max);
            if err <= fit_tol || n == 60 {
                fit = Some((c0, c1));
                break;
            }
        }
        let (cheb0, cheb1) = fit.unwrap();
        let inv_p = (1..=p.far_terms).map(|k| 1.0 / k as f64).collect();
        let inv_sqrt_p = (1..=p.far_terms).map(|k| 1.0 / (k as f64).sqrt()).collect();
        Ok(Mmm1d {
            params: p,
            lx,
            rs,
            rs2: rs * rs,
            harm,
            koff: ns.koff,
            coef: ns.coef,
            cheb0,
            cheb1,
            inv_p,
            inv_sqrt_p,
            near_bound: ns.bound,
            far_bound: far_bound(rs, p.far_terms),
            scratch: Scratch::default(),
        })
    }

    /// The parameters in use.
    pub fn params(&self) -> Mmm1dParams {
        self.params
    }

    /// Rigorous pairwise force bounds (near, far), dimensionless (units k_e q_i q_j / L²).
    pub fn pair_bounds(&self) -> (f64, f64) {
        (self.near_bound, self.far_bound)
    }

    /// Work counts: (near coefficients, highest k, Chebyshev length, far terms).
    pub fn work(&self) -> (usize, usize, usize, usize) {
        (self.coef.len(), self.koff.len() - 1, self.cheb0.len(), self.params.far_terms)
    }

    /// Near formula: (φ̂, F̂_x, c) with F̂_⊥ = c ρ⃗̂.
    #[inline(always)]
    fn near(&self, xh: f64, w: f64) -> (f64, f64, f64) {
        let u = xh * xh;
        let mut phi = -self.harm;
        let mut fx = 0.0;
        let mut fr = 0.0;
        let n = self.params.near_images as i32;
        for m in -n..=n {
            let xn = xh + m as f64;
            let r2 = xn * xn + w;
            let ir = 1.0 / r2.sqrt();
            let ir3 = ir * ir * ir;
            phi += ir;
            fx += xn * ir3;
            fr += ir3;
        }
        let (mut r, mut ru, mut rw) = (0.0, 0.0, 0.0);
        let nk = self.koff.len() - 1;
        for k in (0..nk).rev() {
            let c = &self.coef[self.koff[k]..self.koff[k + 1]];
            let (mut s, mut sd) = (0.0, 0.0);
            for &cj in c.iter().rev() {
                sd = sd * u + s;
                s = s * u + cj;
            }
            rw = rw * w + r;
            r = r * w + s;
            ru = ru * w + sd;
        }
        (phi + r, fx - 2.0 * xh * ru, fr - 2.0 * rw)
    }

    /// Far formula: (φ̂, F̂_x, c) with F̂_⊥ = c ρ⃗̂.
    #[inline(always)]
    fn far(&self, xh: f64, w: f64) -> (f64, f64, f64) {
        let rho = w.sqrt();
        let z = 2.0 * PI * rho;
        let e1 = (-z).exp();
        let hs = 0.5 / rho.sqrt();
        let t1 = self.rs / rho;
        let (s1, c1) = (2.0 * PI * xh).sin_cos();
        let (mut sp, mut cp, mut ep) = (0.0, 1.0, hs);
        let (mut e, mut fx, mut fr) = (0.0, 0.0, 0.0);
        for p in 0..self.params.far_terms {
            let t = sp * c1 + cp * s1;
            cp = cp * c1 - sp * s1;
            sp = t;
            ep *= e1;
            let tp = t1 * self.inv_p[p];
            let pre = ep * self.inv_sqrt_p[p];
            let k0 = pre * chebyshev_eval(&self.cheb0, tp);
            let k1 = pre * chebyshev_eval(&self.cheb1, tp);
            let pf = (p + 1) as f64;
            e += k0 * cp;
            fx += pf * k0 * sp;
            fr += pf * k1 * cp;
        }
        let phi = 4.0 * e - 2.0 * ((0.5 * rho).ln() + EULER_GAMMA);
        let irho = 1.0 / rho;
        (phi, 8.0 * PI * fx, (8.0 * PI * fr + 2.0 * irho) * irho)
    }

    /// Dimensionless pair kernel for separation `d` = r_i − r_j \[m\]: (φ̂, F̂) with
    /// φ = φ̂/L [1/m] and −∇φ = F̂/L² [1/m²].
    pub fn pair(&self, d: [f64; 3]) -> (f64, [f64; 3]) {
        let il = 1.0 / self.lx;
        let xh0 = d[0] * il;
        let xh = xh0 - round_fast(xh0);
        let (yh, zh) = (d[1] * il, d[2] * il);
        let w = yh * yh + zh * zh;
        let (phi, fx, c) = if w < self.rs2 { self.near(xh, w) } else { self.far(xh, w) };
        (phi, [fx, c * yh, c * zh])
    }

    /// Computes the Coulomb forces \[N\] (overwriting `forces`) and returns the energy \[J\]
    /// (same convention and value as [`super::ewald1d::Ewald1d::compute`]).
    ///
    /// `pos` (n, 3) \[m\]: any x (periodic), any y, z; `q` (n) \[C\]. Two charges must not
    /// coincide (modulo L).
    ///
    /// Row by row (charge i), the pairs j > i are split branch-free into compacted near
    /// and far lists, and each list is evaluated as structure of arrays (the Horner and
    /// Clenshaw steps run across pairs, so they pipeline and vectorise). The scratch
    /// arrays are allocated once per charge count, outside the loops.
    ///
    /// # Panics
    /// If the slice lengths differ.
    pub fn compute(&mut self, pos: &[[f64; 3]], q: &[f64], forces: &mut [[f64; 3]]) -> f64 {
        let n = pos.len();
        assert_eq!(q.len(), n, "q must have the length of pos");
        assert_eq!(forces.len(), n, "forces must have the length of pos");
        for f in forces.iter_mut() {
            *f = [0.0; 3];
        }
        let mut sc = std::mem::take(&mut self.scratch);
        sc.ensure(n);
        let il = 1.0 / self.lx;
        let rs2 = self.rs2;
        let mut e = 0.0;
        for i in 0..n {
            let pi = [pos[i][0] * il, pos[i][1] * il, pos[i][2] * il];
            let qi = q[i];
            // Branch-free split: near pairs fill the arrays from the front, far pairs from the back.
            let (mut nn, mut nf) = (0usize, n);
            for j in (i + 1)..n {
                let xh0 = pi[0] - pos[j][0] * il;
                let xh = xh0 - round_fast(xh0);
                let yh = pi[1] - pos[j][1] * il;
                let zh = pi[2] - pos[j][2] * il;
                let w = yh * yh + zh * zh;
                let is_near = w < rs2;
                let slot = if is_near { nn } else { nf - 1 };
                sc.idx[slot] = j;
                sc.x[slot] = xh;
                sc.y[slot] = yh;
                sc.z[slot] = zh;
                sc.w[slot] = w;
                nn += is_near as usize;
                nf -= (!is_near) as usize;
            }
            self.near_soa(&mut sc, 0, nn);
            self.far_soa(&mut sc, nf, n);
            let (mut fxi, mut fyi, mut fzi, mut ei) = (0.0, 0.0, 0.0, 0.0);
            for s in (0..nn).chain(nf..n) {
                let j = sc.idx[s];
                let qj = q[j];
                ei += qj * sc.phi[s];
                let (gx, gy, gz) = (qj * sc.fx[s], qj * sc.c[s] * sc.y[s], qj * sc.c[s] * sc.z[s]);
                fxi += gx;
                fyi += gy;
                fzi += gz;
                forces[j][0] -= qi * gx;
                forces[j][1] -= qi * gy;
                forces[j][2] -= qi * gz;
            }
            forces[i][0] += qi * fxi;
            forces[i][1] += qi * fyi;
            forces[i][2] += qi * fzi;
            e += qi * ei;
        }
        self.scratch = sc;
        let fs = K_E * il * il;
        for f in forces.iter_mut() {
            f[0] *= fs;
            f[1] *= fs;
            f[2] *= fs;
        }
        K_E * il * e
    }

    /// Near formula on scratch slots lo..hi (structure of arrays): fills phi, fx, c.
    fn near_soa(&self, sc: &mut Scratch, lo: usize, hi: usize) {
        if lo >= hi {
            return;
        }
        let m = hi - lo;
        let (x, w) = (&sc.x[lo..hi], &sc.w[lo..hi]);
        let (phi, fx, c) = (&mut sc.phi[lo..hi], &mut sc.fx[lo..hi], &mut sc.c[lo..hi]);
        let mut it = sc.tmp.chunks_mut(sc.cap);
        let mut take = || &mut it.next().unwrap()[lo..hi];
        let (r, ru, rw, s, sd, u) = (take(), take(), take(), take(), take(), take());
        for p in 0..m {
            phi[p] = -self.harm;
            fx[p] = 0.0;
            c[p] = 0.0;
            u[p] = x[p] * x[p];
            r[p] = 0.0;
            ru[p] = 0.0;
            rw[p] = 0.0;
        }
        let nimg = self.params.near_images as i32;
        for img in -nimg..=nimg {
            let sh = img as f64;
            for p in 0..m {
                let xn = x[p] + sh;
                let r2 = xn * xn + w[p];
                let ir = 1.0 / r2.sqrt();
                let ir3 = ir * ir * ir;
                phi[p] += ir;
                fx[p] += xn * ir3;
                c[p] += ir3;
            }
        }
        let nk = self.koff.len() - 1;
        for k in (0..nk).rev() {
            let cf = &self.coef[self.koff[k]..self.koff[k + 1]];
            let top = cf[cf.len() - 1];
            for p in 0..m {
                s[p] = top;
                sd[p] = 0.0;
            }
            for &cj in cf[..cf.len() - 1].iter().rev() {
                for p in 0..m {
                    sd[p] = sd[p] * u[p] + s[p];
                    s[p] = s[p] * u[p] + cj;
                }
            }
            for p in 0..m {
                rw[p] = rw[p] * w[p] + r[p];
                r[p] = r[p] * w[p] + s[p];
                ru[p] = ru[p] * w[p] + sd[p];
            }
        }
        for p in 0..m {
            phi[p] += r[p];
            fx[p] -= 2.0 * x[p] * ru[p];
            c[p] -= 2.0 * rw[p];
        }
    }

    /// Far formula on scratch slots lo..hi (structure of arrays): fills phi, fx, c.
    /// Same arithmetic as [`Mmm1d::far`], with the Clenshaw steps run across pairs.
    fn far_soa(&self, sc: &mut Scratch, lo: usize, hi: usize) {
        if lo >= hi {
            return;
        }
        let m = hi - lo;
        let (x, w) = (&sc.x[lo..hi], &sc.w[lo..hi]);
        let (phi, fx, c) = (&mut sc.phi[lo..hi], &mut sc.fx[lo..hi], &mut sc.c[lo..hi]);
        let mut it = sc.tmp.chunks_mut(sc.cap);
        let mut take = || &mut it.next().unwrap()[lo..hi];
        let (rho, e1, ep, s1, c1, sp, cp, t1) = (take(), take(), take(), take(), take(), take(), take(), take());
        let (fr, ek, y2, a1, a2, b1, b2) = (take(), take(), take(), take(), take(), take(), take());
        for p in 0..m {
            let r = w[p].sqrt();
            rho[p] = r;
            e1[p] = (-2.0 * PI * r).exp();
            ep[p] = 0.5 / r.sqrt();
            let (sn, cs) = (2.0 * PI * x[p]).sin_cos();
            s1[p] = sn;
            c1[p] = cs;
            sp[p] = 0.0;
            cp[p] = 1.0;
            t1[p] = self.rs / r;
            phi[p] = -2.0 * ((0.5 * r).ln() + EULER_GAMMA);
            fx[p] = 0.0;
            fr[p] = 0.0;
            ek[p] = 0.0;
        }
        let (ch0, ch1) = (&self.cheb0, &self.cheb1);
        let nc = ch0.len();
        for t in 0..self.params.far_terms {
            let (ip, isp, pf) = (self.inv_p[t], self.inv_sqrt_p[t], (t + 1) as f64);
            for p in 0..m {
                let ns = sp[p] * c1[p] + cp[p] * s1[p];
                cp[p] = cp[p] * c1[p] - sp[p] * s1[p];
                sp[p] = ns;
                ep[p] *= e1[p];
                y2[p] = 2.0 * (2.0 * t1[p] * ip - 1.0);
                a1[p] = 0.0;
                a2[p] = 0.0;
                b1[p] = 0.0;
                b2[p] = 0.0;
            }
            for k in (1..nc).rev() {
                let (k0, k1) = (ch0[k], ch1[k]);
                for p in 0..m {
                    let a0 = k0 + y2[p] * a1[p] - a2[p];
                    a2[p] = a1[p];
                    a1[p] = a0;
                    let b0 = k1 + y2[p] * b1[p] - b2[p];
                    b2[p] = b1[p];
                    b1[p] = b0;
                }
            }
            for p in 0..m {
                let pre = ep[p] * isp;
                let k0 = pre * (0.5 * ch0[0] + 0.5 * y2[p] * a1[p] - a2[p]);
                let k1 = pre * (0.5 * ch1[0] + 0.5 * y2[p] * b1[p] - b2[p]);
                ek[p] += k0 * cp[p];
                fx[p] += pf * k0 * sp[p];
                fr[p] += pf * k1 * cp[p];
            }
        }
        for p in 0..m {
            phi[p] += 4.0 * ek[p];
            fx[p] *= 8.0 * PI;
            let ir = 1.0 / rho[p];
            c[p] = (8.0 * PI * fr[p] + 2.0 * ir) * ir;
        }
    }
}

/// Cost model of one pair evaluation (arbitrary units ≈ cycles; deterministic, no timing).
fn cost_near(n_img: usize, n_coef: usize, n_k: usize) -> f64 {
    12.0 + 7.0 * (2 * n_img + 1) as f64 + 2.0 * n_coef as f64 + 3.0 * n_k as f64
}
fn cost_far(p_terms: usize) -> f64 {
    90.0 + 45.0 * p_terms as f64
}

/// Leading omitted terms of the far formula, p = P+1..=P+4, for one far pair:
/// (δF̂_x, c) with δF̂_⊥ = c ρ⃗̂.
fn far_omitted(p_terms: usize, xh: f64, rho: f64) -> (f64, f64) {
    let (mut fx, mut fr) = (0.0, 0.0);
    for p in (p_terms + 1)..=(p_terms + 4) {
        let pf = p as f64;
        let (k0, k1) = bessel_k01(2.0 * PI * pf * rho);
        let (sn, cs) = (2.0 * PI * pf * xh).sin_cos();
        fx += pf * k0 * sn;
        fr += pf * k1 * cs;
    }
    (8.0 * PI * fx, 8.0 * PI * fr / rho)
}

impl Mmm1d {
    /// Picks parameters for a requested relative rms force error `accuracy_relative`
    /// (‖F − F_exact‖_rms / ‖F_exact‖_rms, e.g. 1e-4) for this configuration (`pos` (n, 3)
    /// \[m\], `q` \[C\]) and period `lx` \[m\]. Returns the solver and the predicted relative
    /// rms error.
    ///
    /// Method: (1) F_rms from an evaluation with τ = 1e-13 (bounds below 1e-13).
    /// (2) For a pairwise tolerance ε, every (N ∈ {1, 2, 3}, ρ̂_s on a 0.05 grid in
    /// [0.1, N]) gets the least P with far bound ≤ ε and the near truncation τ = ε; the
    /// cheapest by the operation-count model (pair counts of this configuration) wins.
    /// (3) The predicted error is the configuration sum, with signs, of the leading omitted
    /// terms of both series (module doc); ε is rescaled by target/predicted until the
    /// prediction lands in [target/3, target] (at most 10 rounds), keeping the cheapest
    /// feasible set.
    ///
    /// # Errors
    /// If the inputs are invalid, fewer than two charges are given, the forces vanish,
    /// or no parameters meet the target.
    pub fn tune(accuracy_relative: f64, pos: &[[f64; 3]], q: &[f64], lx: f64) -> Result<(Self, f64), String> {
        if !(accuracy_relative > 0.0 && accuracy_relative < 1.0) {
            return Err(format!("Mmm1d::tune: accuracy must be in (0, 1), got {accuracy_relative}"));
        }
        if !(lx.is_finite() && lx > 0.0) {
            return Err(format!("Mmm1d::tune: lx must be finite and positive, got {lx}"));
        }
        if pos.len() != q.len() || pos.len() < 2 {
            return Err("Mmm1d::tune: need pos and q of equal length ≥ 2".into());
        }
        let n = pos.len();
        let il = 1.0 / lx;
        // Sorted ρ̂² of all pairs, for the pair counts.
        let mut w_all: Vec<f64> = Vec::with_capacity(n * (n - 1) / 2);
        for i in 0..n {
            for j in (i + 1)..n {
                let (y, z) = ((pos[i][1] - pos[j][1]) * il, (pos[i][2] - pos[j][2]) * il);
                w_all.push(y * y + z * z);
            }
        }
        w_all.sort_by(|a, b| a.partial_cmp(b).unwrap());
        let n_pairs = w_all.len() as f64;
        let zetas: Vec<Vec<f64>> = (1..=3).map(zeta_table).collect();
        // Far-term table per grid radius: suffix sums of 8π p (K0 + K1)(2πpρ̂_s).
        let grid: Vec<f64> = (2..=60).map(|i| 0.05 * i as f64).collect();
        let far_tail: Vec<Vec<f64>> = grid
            .iter()
            .map(|&rs| {
                let mut t = Vec::new();
                for p in 1..=400 {
                    let (k0, k1) = bessel_k01(2.0 * PI * p as f64 * rs);
                    let v = 8.0 * PI * p as f64 * (k0 + k1);
                    t.push(v);
                    if v < 1e-30 {
                        break;
                    }
                }
                // tail[P] = Σ_{p>P} t_p
                let mut tail = vec![0.0; t.len() + 1];
                for p in (0..t.len()).rev() {
                    tail[p] = tail[p + 1] + t[p];
                }
                tail
            })
            .collect();
        let select = |eps: f64| -> (Mmm1dParams, f64) {
            let mut best: Option<(Mmm1dParams, f64)> = None;
            for n_img in 1..=3usize {
                for (g, &rs) in grid.iter().enumerate() {
                    if rs > n_img as f64 + 1e-9 {
                        break;
                    }
                    let tail = &far_tail[g];
                    let Some(pt) = (1..tail.len()).find(|&p| tail[p] <= eps) else { continue };
                    let ns = near_series(rs, &zetas[n_img - 1], eps, false);
                    let n_near = w_all.partition_point(|&w| w < rs * rs) as f64;
                    let cost = n_near * cost_near(n_img, ns.coef.len(), ns.koff.len() - 1)
                        + (n_pairs - n_near) * cost_far(pt);
                    if best.is_none_or(|b| cost < b.1) {
                        let params =
                            Mmm1dParams { switch_radius: rs * lx, far_terms: pt, near_images: n_img, pair_tolerance: eps };
                        best = Some((params, cost));
                    }
                }
            }
            best.expect("a far bound is always reachable")
        };
        // (1) F_rms.
        let (hi, _) = select(1e-13);
        let mut f_ref = vec![[0.0; 3]; n];
        Mmm1d::new(hi, lx)?.compute(pos, q, &mut f_ref);
        let f_rms = (f_ref.iter().map(|f| f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sum::<f64>() / n as f64).sqrt();
        if !(f_rms > 0.0) {
            return Err("Mmm1d::tune: the forces vanish; a relative accuracy is undefined".into());
        }
        // (2)-(3).
        let q_rms2 = q.iter().map(|x| x * x).sum::<f64>() / n as f64;
        let f_hat = f_rms / (K_E * il * il * q_rms2);
        let mut eps = accuracy_relative * f_hat / (n as f64).sqrt();
        let mut feasible: Option<(Mmm1dParams, f64, f64)> = None;
        for _ in 0..10 {
            let (params, cost) = select(eps);
            let pred = Self::predict(params, pos, q, lx, f_rms, &zetas[params.near_images - 1]);
            if pred <= accuracy_relative && feasible.is_none_or(|f| cost < f.2) {
                feasible = Some((params, pred, cost));
            }
            let ratio = accuracy_relative / pred.max(1e-300);
            // Stop once a prediction lands in [target/3, target].
            if (1.0..=3.0).contains(&ratio) {
                break;
            }
            eps *= (0.8 * ratio).clamp(0.01, 30.0);
        }
        let (params, pred, _) = feasible.ok_or("Mmm1d::tune: no parameters meet the requested accuracy")?;
        Ok((Mmm1d::new(params, lx)?, pred))
    }

    /// Predicted relative rms force error of `params` for this configuration (see
    /// [`Mmm1d::tune`]); `f_rms` \[N\] the rms of the exact forces.
    pub fn predicted_error(params: Mmm1dParams, pos: &[[f64; 3]], q: &[f64], lx: f64, f_rms: f64) -> f64 {
        Self::predict(params, pos, q, lx, f_rms, &zeta_table(params.near_images))
    }

    fn predict(params: Mmm1dParams, pos: &[[f64; 3]], q: &[f64], lx: f64, f_rms: f64, zeta: &[f64]) -> f64 {
        let n = pos.len();
        let il = 1.0 / lx;
        let rs = params.switch_radius * il;
        let ns = near_series(rs, zeta, params.pair_tolerance, true);
        let kmax = ns.band.iter().map(|b| b.0).max().unwrap_or(0) + 1;
        let jmax = ns.band.iter().map(|b| b.1).max().unwrap_or(0) + 1;
        let mut wp = vec![0.0; kmax + 1];
        let mut up = vec![0.0; jmax + 1];
        let mut df = vec![[0.0; 3]; n];
        for i in 0..n {
            for j in (i + 1)..n {
                let xh0 = (pos[i][0] - pos[j][0]) * il;
                let xh = xh0 - round_fast(xh0);
                let (yh, zh) = ((pos[i][1] - pos[j][1]) * il, (pos[i][2] - pos[j][2]) * il);
                let w = yh * yh + zh * zh;
                let (fx, c) = if w < rs * rs {
                    let u = xh * xh;
                    wp[0] = 1.0;
                    up[0] = 1.0;
                    for k in 1..=kmax {
                        wp[k] = wp[k - 1] * w;
                    }
                    for k in 1..=jmax {
                        up[k] = up[k - 1] * u;
                    }
                    let (mut gx, mut gr) = (0.0, 0.0);
                    for &(k, jj, d) in &ns.band {
                        if jj > 0 {
                            gx += jj as f64 * d * wp[k] * up[jj - 1];
                        }
                        if k > 0 {
                            gr += k as f64 * d * wp[k - 1] * up[jj];
                        }
                    }
                    (-2.0 * xh * gx, -2.0 * gr)
                } else {
                    far_omitted(params.far_terms, xh, w.sqrt())
                };
                let qq = q[i] * q[j];
                let g = [qq * fx, qq * c * yh, qq * c * zh];
                for a in 0..3 {
                    df[i][a] += g[a];
                    df[j][a] -= g[a];
                }
            }
        }
        let s = df.iter().map(|f| f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sum::<f64>() / n as f64;
        K_E * il * il * s.sqrt() / f_rms
    }
}
