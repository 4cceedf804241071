//! Exact 2D-periodic Ewald sum (Parry/Heyes form) for a slab of point charges, net charge allowed.
//!
//! Charges periodic in x and y with periods L_x, L_y (area A = L_x L_y), open in z.
//! With ρ = (x, y), z the pair separation, u = k/(2α), v = αz (k_e = 1 units):
//!
//! G(r) = Σ_n erfc(α|r+n|)/|r+n|
//!      + (π/A) Σ_{k≠0} cos(k·ρ) [e^{kz} erfc(u+v) + e^{−kz} erfc(u−v)] / k
//!      − (2π/A) [ |z| erf(α|z|) + e^{−α²z²}/(α√π) ],
//!
//! E_2D = k_e [ ½ Σ_{i≠j} q_i q_j G(r_ij) + ½ Σ_i q_i² (G_self − 2α/√π) ],
//!
//! where the i = j terms (lateral self-images, the k ≠ 0 self terms and the self energy
//! −α/√π q_i²) are included so that E_2D is independent of α. The k = 0 term is the finite
//! part of the sheet sum; the divergent part it leaves out is configuration independent,
//! so E_2D is the physical energy up to a constant (valid for Q = Σq_i ≠ 0). Its z-gradient
//! −(2π/A) erf(αz) gives the mean field q_i q_j sign(z_ij)/(2ε0 A) for |z| ≫ 1/α.
//!
//! References: D. E. Parry, Surf. Sci. 49, 433 (1975); D. M. Heyes, M. Barber, J. H. R.
//! Clarke, J. Chem. Soc. Faraday Trans. 2 73, 1485 (1977); physics.md §4 (b).
//! The products e^{±kz} erfc(u ± v) are formed as e^{−u²−v²} erfcx(u ± v) whenever the
//! erfc argument is positive, so nothing overflows at large k or |z|.
//!
//! Cost O(N² K) with K the number of k-vectors (≈ 120 at 1e-12 tolerance); the phases
//! e^{ik·r_i} are built by angle addition and the transcendental part is evaluated once
//! per shell of equal |k|.
//!
//! Parameters: `lx`, `ly` \[m\]; `alpha` [1/m]; `r_cut` \[m\] real-space cutoff (any size:
//! all lateral images within it are summed); `k_cut` [1/m] reciprocal cutoff.

use super::special::{erf, erfc, erfcx, FRAC_1_SQRT_PI};
use crate::units::K_E;
use std::f64::consts::PI;

/// The 2D-periodic Ewald solver (an oracle: exact to its tolerance, O(N² K)).
#[derive(Clone, Debug)]
pub struct Ewald2d {
    lx: f64,
    ly: f64,
    alpha: f64,
    r_cut: f64,
    k_cut: f64,
    /// Half-plane k-vectors (n_x, n_y), sorted by |k|.
    kn: Vec<(i32, i32)>,
    /// Cartesian k-vectors [1/m], same order.
    kv: Vec<[f64; 2]>,
    /// Shell index of each k-vector.
    shell_of: Vec<usize>,
    /// |k| of each shell [1/m].
    shell_k: Vec<f64>,
    nmax: (i32, i32),
    /// Constant c with E_self = k_e c Σ q_i² [1/m].
    self_const: f64,
}

/// Number of lateral images per side needed to cover `r_cut` from a minimum-image start.
fn image_range(r_cut: f64, l: f64) -> i32 {
    (r_cut / l).ceil() as i32 + 1
}

impl Ewald2d {
    /// Builds the solver for lateral periods `lx`, `ly` \[m\], splitting parameter `alpha`
    /// [1/m], real-space cutoff `r_cut` \[m\] and reciprocal cutoff `k_cut` [1/m].
    ///
    /// # Errors
    /// If a length or parameter is not finite and positive.
    pub fn new(lx: f64, ly: f64, alpha: f64, r_cut: f64, k_cut: f64) -> Result<Self, String> {
        for (name, v) in [("lx", lx), ("ly", ly), ("alpha", alpha), ("r_cut", r_cut), ("k_cut", k_cut)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("Ewald2d: {name} must be finite and positive, got {v}"));
            }
        }
        let (kx0, ky0) = (2.0 * PI / lx, 2.0 * PI / ly);
        let nx = (k_cut / kx0).floor() as i32;
        let ny = (k_cut / ky0).floor() as i32;
        let mut list: Vec<(i32, i32, f64)> = Vec::new();
        for iy in 0..=ny {
            for ix in -nx..=nx {
                if iy == 0 && ix <= 0 {
                    continue;
                }
                let k = ((ix as f64 * kx0).powi(2) + (iy as f64 * ky0).powi(2)).sqrt();
                if k <= k_cut {
                    list.push((ix, iy, k));
                }
            }
        }
        list.sort_by(|a, b| a.2.partial_cmp(&b.2).unwrap().then(a.1.cmp(&b.1)).then(a.0.cmp(&b.0)));
        let mut kn = Vec::with_capacity(list.len());
        let mut kv = Vec::with_capacity(list.len());
        let mut shell_of = Vec::with_capacity(list.len());
        let mut shell_k: Vec<f64> = Vec::new();
        for &(ix, iy, k) in &list {
            if shell_k.last().is_none_or(|&s| (k - s).abs() > 1e-12 * k) {
                shell_k.push(k);
            }
            kn.push((ix, iy));
            kv.push([ix as f64 * kx0, iy as f64 * ky0]);
            shell_of.push(shell_k.len() - 1);
        }
        let area = lx * ly;
        // Self constant: ½[lateral self-images + k≠0 self terms + k=0 self term] − α/√π.
        let mut images = 0.0;
        let (mx, my) = (image_range(r_cut, lx), image_range(r_cut, ly));
        for iy in -my..=my {
            for ix in -mx..=mx {
                if ix == 0 && iy == 0 {
                    continue;
                }
                let r = ((ix as f64 * lx).powi(2) + (iy as f64 * ly).powi(2)).sqrt();
                if r < r_cut {
                    images += erfc(alpha * r) / r;
                }
            }
        }
        let mut recip = 0.0;
        for &(_, _, k) in &list {
            // Full k-sum = 2 × half plane; T(k, 0) = 2 erfc(k/2α).
            recip += 2.0 * (PI / area) * 2.0 * erfc(k / (2.0 * alpha)) / k;
        }
        let k0 = -(2.0 * PI / area) * FRAC_1_SQRT_PI / alpha;
        let self_const = 0.5 * (images + recip + k0) - alpha * FRAC_1_SQRT_PI;
        Ok(Ewald2d { lx, ly, alpha, r_cut, k_cut, kn, kv, shell_of, shell_k, nmax: (nx, ny), self_const })
    }

    /// Builds a solver whose truncation errors are about `tol` relative (e.g. 1e-12):
    /// r_c = max(L_x, L_y), α = √(−ln tol)/r_c, k_c = 2α√(−ln tol).
    ///
    /// # Errors
    /// If `lx`, `ly` are not positive or `tol` is not in (0, 1).
    pub fn with_tolerance(lx: f64, ly: f64, tol: f64) -> Result<Self, String> {
        if !(tol > 0.0 && tol < 1.0) {
            return Err(format!("Ewald2d: tolerance must be in (0, 1), got {tol}"));
        }
        let s = (-tol.ln()).sqrt();
        let r_cut = lx.max(ly);
        let alpha = s / r_cut;
        Ewald2d::new(lx, ly, alpha, r_cut, 2.0 * alpha * s)
    }

    /// Splitting parameter α [1/m].
    pub fn alpha(&self) -> f64 {
        self.alpha
    }

    /// Real-space cutoff \[m\] and reciprocal cutoff [1/m].
    pub fn cutoffs(&self) -> (f64, f64) {
        (self.r_cut, self.k_cut)
    }

    /// Number of half-plane k-vectors used.
    pub fn num_kvectors(&self) -> usize {
        self.kn.len()
    }

    /// Energy E_2D \[J\] only (forces are computed and discarded).
    pub fn energy(&self, pos: &[[f64; 3]], q: &[f64]) -> f64 {
        let mut f = vec![[0.0; 3]; pos.len()];
        self.compute(pos, q, &mut f)
    }

    /// Computes the Coulomb forces \[N\] (overwriting `forces`) and returns E_2D \[J\].
    ///
    /// `pos` \[m\]: any x, y (periodic), any z; `q` \[C\].
    ///
    /// # Panics
    /// If the slice lengths differ.
    pub fn compute(&self, pos: &[[f64; 3]], q: &[f64], forces: &mut [[f64; 3]]) -> f64 {
        let n = pos.len();
        assert_eq!(q.len(), n, "q must have the length of pos");
        assert_eq!(forces.len(), n, "forces must have the length of pos");
        let (lx, ly, alpha) = (self.lx, self.ly, self.alpha);
        let area = lx * ly;
        let nk = self.kn.len();
        let ns = self.shell_k.len();
        // Phases e^{i k·r_i} by angle addition: e^{i n_x k_x0 x} e^{i n_y k_y0 y}.
        let (nx, ny) = self.nmax;
        let wx = (2 * nx + 1) as usize;
        let mut re = vec![0.0; n * nk];
        let mut im = vec![0.0; n * nk];
        let mut ex = vec![(0.0, 0.0); wx];
        let mut ey = vec![(0.0, 0.0); (ny + 1) as usize];
        for i in 0..n {
            let (s, c) = (2.0 * PI * pos[i][0] / lx).sin_cos();
            ex[nx as usize] = (1.0, 0.0);
            for m in 1..=nx as usize {
                let (a, b) = ex[nx as usize + m - 1];
                ex[nx as usize + m] = (a * c - b * s, a * s + b * c);
                ex[nx as usize - m] = (a * c - b * s, -(a * s + b * c));
            }
            let (s, c) = (2.0 * PI * pos[i][1] / ly).sin_cos();
            ey[0] = (1.0, 0.0);
            for m in 1..=ny as usize {
                let (a, b) = ey[m - 1];
                ey[m] = (a * c - b * s, a * s + b * c);
            }
            for (kk, &(ix, iy)) in self.kn.iter().enumerate() {
                let (a, b) = ex[(ix + nx) as usize];
                let (c2, d2) = ey[iy as usize];
                re[i * nk + kk] = a * c2 - b * d2;
                im[i * nk + kk] = a * d2 + b * c2;
            }
        }
        let shell_u: Vec<f64> = self.shell_k.iter().map(|k| k / (2.0 * alpha)).collect();
        let shell_emu2: Vec<f64> = shell_u.iter().map(|u| (-u * u).exp()).collect();
        let mut tsum = vec![0.0; ns];
        let mut tdiff = vec![0.0; ns];
        let mut ck = vec![0.0; nk];
        let mut sk = vec![0.0; nk];
        for f in forces.iter_mut() {
            *f = [0.0; 3];
        }
        let (mx, my) = (image_range(self.r_cut, lx), image_range(self.r_cut, ly));
        let rc2 = self.r_cut * self.r_cut;
        let two_a_sqrtpi = 2.0 * alpha * FRAC_1_SQRT_PI;
        let pref = 2.0 * PI / area; // (π/A) × 2 for the half plane
        let mut energy = 0.0;
        for i in 0..n {
            for j in (i + 1)..n {
                let qq = q[i] * q[j];
                let dx0 = pos[i][0] - pos[j][0];
                let dy0 = pos[i][1] - pos[j][1];
                let dz = pos[i][2] - pos[j][2];
                let dx0 = dx0 - lx * (dx0 / lx).round();
                let dy0 = dy0 - ly * (dy0 / ly).round();
                // Real space: all lateral images within r_cut.
                let mut e_pair = 0.0;
                let mut f = [0.0; 3];
                for iy in -my..=my {
                    let dy = dy0 + iy as f64 * ly;
                    for ix in -mx..=mx {
                        let dx = dx0 + ix as f64 * lx;
                        let r2 = dx * dx + dy * dy + dz * dz;
                        if r2 < rc2 {
                            let r = r2.sqrt();
                            let ar = alpha * r;
                            let erfc_r = erfc(ar) / r;
                            e_pair += erfc_r;
                            let fr = (erfc_r + two_a_sqrtpi * (-ar * ar).exp()) / r2;
                            f[0] += fr * dx;
                            f[1] += fr * dy;
                            f[2] += fr * dz;
                        }
                    }
                }
                // Reciprocal space, k ≠ 0.
                let (ri, ii) = (&re[i * nk..(i + 1) * nk], &im[i * nk..(i + 1) * nk]);
                let (rj, ij) = (&re[j * nk..(j + 1) * nk], &im[j * nk..(j + 1) * nk]);
                for kk in 0..nk {
                    ck[kk] = ri[kk] * rj[kk] + ii[kk] * ij[kk];
                    sk[kk] = ii[kk] * rj[kk] - ri[kk] * ij[kk];
                }
                let v = alpha * dz;
                let emv2 = (-v * v).exp();
                for s in 0..ns {
                    let (t1, t2) = t12(shell_u[s], v, shell_emu2[s] * emv2);
                    tsum[s] = (t1 + t2) / self.shell_k[s];
                    tdiff[s] = t1 - t2;
                }
                let (mut ek, mut fx, mut fy, mut fz) = (0.0, 0.0, 0.0, 0.0);
                for kk in 0..nk {
                    let s = self.shell_of[kk];
                    let ts = tsum[s];
                    ek += ck[kk] * ts;
                    fx += self.kv[kk][0] * sk[kk] * ts;
                    fy += self.kv[kk][1] * sk[kk] * ts;
                    fz += ck[kk] * tdiff[s];
                }
                e_pair += pref * ek;
                f[0] += pref * fx;
                f[1] += pref * fy;
                f[2] -= pref * fz;
                // k = 0 term.
                let az = dz.abs();
                e_pair -= pref * (az * erf(alpha * az) + emv2 * FRAC_1_SQRT_PI / alpha);
                f[2] += pref * erf(alpha * dz);
                energy += qq * e_pair;
                for c in 0..3 {
                    forces[i][c] += K_E * qq * f[c];
                    forces[j][c] -= K_E * qq * f[c];
                }
            }
        }
        let q2: f64 = q.iter().map(|x| x * x).sum();
        K_E * (energy + self.self_const * q2)
    }
}

/// (e^{2uv} erfc(u+v), e^{−2uv} erfc(u−v)) without overflow; `g` = e^{−u²−v²}.
#[inline]
fn t12(u: f64, v: f64, g: f64) -> (f64, f64) {
    let a = u + v;
    let t1 = if a >= 0.0 { g * erfcx(a) } else { (2.0 * u * v).exp() * erfc(a) };
    let b = u - v;
    let t2 = if b >= 0.0 { g * erfcx(b) } else { (-2.0 * u * v).exp() * erfc(b) };
    (t1, t2)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kernel_pieces_match_direct_forms() {
        // Moderate arguments where the naive products are safe.
        for &(u, v) in &[(0.3, 0.2), (1.5, -0.7), (2.0, 3.0), (0.1, -4.0)] {
            let g = (-u * u - v * v as f64).exp();
            let (t1, t2) = t12(u, v, g);
            let n1 = (2.0 * u * v).exp() * erfc(u + v);
            let n2 = (-2.0 * u * v).exp() * erfc(u - v);
            assert!(((t1 - n1) / n1).abs() < 1e-13, "{u} {v}: {t1} {n1}");
            assert!(((t2 - n2) / n2).abs() < 1e-13, "{u} {v}: {t2} {n2}");
        }
        // Large arguments stay finite.
        let (t1, t2) = t12(30.0, 40.0, 0.0);
        assert!(t1.is_finite() && t2.is_finite());
    }
}
