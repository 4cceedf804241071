//! Plain 3D Ewald sum on a general periodic cell, with the neutralising background.
//!
//! E = k_e [ Σ_{i<j} Σ_n q_i q_j erfc(α|r_ij+n|)/|r_ij+n| + ½ Σ_i q_i² Σ_{n≠0} erfc(α|n|)/|n|
//!     + (2π/V) Σ_{k≠0} e^{−k²/4α²}/k² |S(k)|² − (α/√π) Σ_i q_i² − π Q²/(2Vα²) ],
//! S(k) = Σ_j q_j e^{ik·r_j}, k = 2π Σ n_d b_d, tinfoil (conducting) boundary at infinity.
//! The last term is the energy of a uniform neutralising background for Q = Σq ≠ 0; it
//! makes E independent of α and adds no force.
//!
//! Reference: P. P. Ewald, Ann. Phys. 369, 253 (1921); the background term as in
//! physics.md §4 (Hub et al., JCTC 10, 381 (2014)). O(N² images + N K); the oracle for the
//! fully periodic mode of [`super::p3m`] and for the NaCl Madelung test.
//!
//! Parameters: cell vectors \[m\], `alpha` [1/m], `r_cut` \[m\] (any size; every image within
//! it is summed), `k_cut` [1/m].

use super::cell::Cell;
use super::special::{erfc, FRAC_1_SQRT_PI};
use crate::units::K_E;
use std::f64::consts::PI;

/// The 3D Ewald reference solver.
#[derive(Clone, Debug)]
pub struct Ewald3d {
    cell: Cell,
    alpha: f64,
    r_cut: f64,
    /// Half-space k-vectors [1/m] and their factors e^{−k²/4α²}/k² [m²].
    kv: Vec<([f64; 3], f64)>,
    images: [i32; 3],
    /// Σ_{n≠0} erfc(α|n|)/(2|n|) − α/√π [1/m].
    self_const: f64,
}

impl Ewald3d {
    /// Builds the solver for cell vectors `cell` (rows) \[m\], `alpha` [1/m], real-space
    /// cutoff `r_cut` \[m\] and reciprocal cutoff `k_cut` [1/m].
    ///
    /// # Errors
    /// If the cell is degenerate or a parameter is not finite and positive.
    pub fn new(cell: [[f64; 3]; 3], alpha: f64, r_cut: f64, k_cut: f64) -> Result<Self, String> {
        let cell = Cell::new(cell)?;
        for (name, v) in [("alpha", alpha), ("r_cut", r_cut), ("k_cut", k_cut)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("Ewald3d: {name} must be finite and positive, got {v}"));
            }
        }
        let lens = cell.lengths();
        let nmax = lens.map(|l| (k_cut * l / (2.0 * PI)).floor() as i32);
        let mut kv = Vec::new();
        for n2 in 0..=nmax[2] {
            for n1 in -nmax[1]..=nmax[1] {
                for n0 in -nmax[0]..=nmax[0] {
                    // Half space: first non-zero of (n2, n1, n0) positive.
                    let half = n2 > 0 || (n2 == 0 && (n1 > 0 || (n1 == 0 && n0 > 0)));
                    if !half {
                        continue;
                    }
                    let k = cell.kvec([n0 as f64, n1 as f64, n2 as f64]);
                    let k2 = k[0] * k[0] + k[1] * k[1] + k[2] * k[2];
                    if k2 <= k_cut * k_cut {
                        kv.push((k, (-k2 / (4.0 * alpha * alpha)).exp() / k2));
                    }
                }
            }
        }
        let w = cell.widths();
        let images = w.map(|wd| (r_cut / wd).ceil() as i32 + 1);
        let mut img = 0.0;
        for n2 in -images[2]..=images[2] {
            for n1 in -images[1]..=images[1] {
                for n0 in -images[0]..=images[0] {
                    if (n0, n1, n2) == (0, 0, 0) {
                        continue;
                    }
                    let r = cell.cart([n0 as f64, n1 as f64, n2 as f64]);
                    let d = (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt();
                    if d < r_cut {
                        img += erfc(alpha * d) / d;
                    }
                }
            }
        }
        let self_const = 0.5 * img - alpha * FRAC_1_SQRT_PI;
        Ok(Ewald3d { cell, alpha, r_cut, kv, images, self_const })
    }

    /// Solver with truncation errors near `tol` (relative): r_c = min width, α = √(−ln tol)/r_c,
    /// k_c = 2α√(−ln tol).
    ///
    /// # Errors
    /// As [`Ewald3d::new`], or if `tol` is not in (0, 1).
    pub fn with_tolerance(cell: [[f64; 3]; 3], tol: f64) -> Result<Self, String> {
        if !(tol > 0.0 && tol < 1.0) {
            return Err(format!("Ewald3d: tolerance must be in (0, 1), got {tol}"));
        }
        let c = Cell::new(cell)?;
        let w = c.widths();
        let r_cut = w[0].min(w[1]).min(w[2]);
        let s = (-tol.ln()).sqrt();
        let alpha = s / r_cut;
        Ewald3d::new(cell, alpha, r_cut, 2.0 * alpha * s)
    }

    /// Computes forces \[N\] (overwriting `forces`) and returns the energy \[J\].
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
        let alpha = self.alpha;
        let rc2 = self.r_cut * self.r_cut;
        let two_a_sqrtpi = 2.0 * alpha * FRAC_1_SQRT_PI;
        let mut e_real = 0.0;
        let m = self.images;
        for i in 0..n {
            for j in (i + 1)..n {
                let d0 = [pos[i][0] - pos[j][0], pos[i][1] - pos[j][1], pos[i][2] - pos[j][2]];
                let s = self.cell.frac(d0).map(|x| x - x.round());
                let base = self.cell.cart(s);
                let qq = q[i] * q[j];
                for n2 in -m[2]..=m[2] {
                    for n1 in -m[1]..=m[1] {
                        for n0 in -m[0]..=m[0] {
                            let sh = self.cell.cart([n0 as f64, n1 as f64, n2 as f64]);
                            let d = [base[0] + sh[0], base[1] + sh[1], base[2] + sh[2]];
                            let r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
                            if r2 < rc2 {
                                let r = r2.sqrt();
                                let ec = erfc(alpha * r) / r;
                                e_real += qq * ec;
                                let fr = K_E * qq * (ec + two_a_sqrtpi * (-alpha * alpha * r2).exp()) / r2;
                                for c in 0..3 {
                                    forces[i][c] += fr * d[c];
                                    forces[j][c] -= fr * d[c];
                                }
                            }
                        }
                    }
                }
            }
        }
        let v = self.cell.volume;
        let mut e_k = 0.0;
        let mut phase = vec![(0.0, 0.0); n];
        for &(k, g) in &self.kv {
            let (mut sr, mut si) = (0.0, 0.0);
            for j in 0..n {
                let (s, c) = (k[0] * pos[j][0] + k[1] * pos[j][1] + k[2] * pos[j][2]).sin_cos();
                phase[j] = (c, s);
                sr += q[j] * c;
                si += q[j] * s;
            }
            e_k += 2.0 * g * (sr * sr + si * si);
            // F_i = (4π k_e q_i / V) Σ_full g k Im(e^{ik·r_i} S*), full = 2 × half.
            let pf = 8.0 * PI * K_E * g / v;
            for i in 0..n {
                let (c, s) = phase[i];
                let imag = s * sr - c * si;
                let a = pf * q[i] * imag;
                for cc in 0..3 {
                    forces[i][cc] += a * k[cc];
                }
            }
        }
        let q2: f64 = q.iter().map(|x| x * x).sum();
        let qt: f64 = q.iter().sum();
        let bg = -PI * qt * qt / (2.0 * v * alpha * alpha);
        K_E * (e_real + (2.0 * PI / v) * e_k + self.self_const * q2 + bg)
    }
}
