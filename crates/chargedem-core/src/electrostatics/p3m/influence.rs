//! Hockney–Eastwood optimal influence functions for ik-differentiated P3M, general cell.
//!
//! With mesh indices n (FFT order, n_d ∈ [−M_d/2, M_d/2)), k = 2π Σ_d n_d b_d, aliases
//! k_m = 2π Σ_d (n_d + m_d M_d) b_d, Û(k_m) = Π_d sinc(π(n_d + m_d M_d)/M_d)^p and the
//! Ewald reciprocal kernel φ̂(k) = e^{−k²/4α²}/(ε0 k²):
//!
//! G_F(k) = Σ_m (D(k)·k_m) Û²(k_m) φ̂(k_m) / ( |D(k)|² [Σ_m Û²(k_m)]² )   (forces),
//! G_E(k) = Σ_m Û²(k_m) φ̂(k_m) / [Σ_m Û²(k_m)]²                          (energy),
//!
//! with D(k) = k the ik-differentiation operator (the Nyquist component of each n_d set to
//! zero so that the differentiated fields stay real), m ∈ {−2..2}³ and G(0) = 0.
//! The cell enters only through b_d, so triclinic cells work unchanged.
//!
//! Reference: Hockney & Eastwood (1988) §8-22; Deserno & Holm, J. Chem. Phys. 109, 7678
//! (1998), eq. (31); the energy form as in Ballenegger, Cerdà, Holm, JCTC 8, 936 (2012).
//! Units: G [m³ F⁻¹ … ] as φ̂, i.e. [m² /(F/m)]; D [1/m].

use super::super::cell::Cell;
use crate::units::EPSILON_0;
use rustfft::num_complex::Complex64;
use std::f64::consts::PI;

/// Signed FFT frequency of index j on a mesh of size m.
#[inline]
pub fn signed(j: usize, m: usize) -> i64 {
    if 2 * j < m {
        j as i64
    } else {
        j as i64 - m as i64
    }
}

/// Precomputed spectral coefficients, all in [z][y][x] order.
#[derive(Clone, Debug)]
pub struct Influence {
    /// G_F (D_y − i D_x): multiplies ρ̂ to give Ê_x + iÊ_y.
    pub coef_xy: Vec<Complex64>,
    /// G_F D_z: Ê_z = −i G_F D_z ρ̂.
    pub coef_z: Vec<f64>,
    /// G_E.
    pub g_energy: Vec<f64>,
}

fn sinc(x: f64) -> f64 {
    if x.abs() < 1e-8 {
        1.0 - x * x / 6.0
    } else {
        x.sin() / x
    }
}

/// Computes the influence functions for mesh `m`, assignment order `p`, splitting `alpha`.
pub fn compute(cell: &Cell, m: [usize; 3], p: usize, alpha: f64) -> Influence {
    let mut infl = Influence { coef_xy: Vec::new(), coef_z: Vec::new(), g_energy: Vec::new() };
    compute_into(&mut infl, cell, m, p, alpha);
    infl
}

/// As [`compute`], into the buffers of `infl` (no allocation once they have the mesh size):
/// for a cell whose shape changes during a run (the Lees–Edwards tilt), where the aliasing
/// sums must be redone in the new reciprocal lattice at every change.
pub fn compute_into(infl: &mut Influence, cell: &Cell, m: [usize; 3], p: usize, alpha: f64) {
    const MR: i64 = 2;
    let nm = (2 * MR + 1) as usize;
    // Per-axis tables of Û² factors for each index and alias.
    let u2: Vec<Vec<f64>> = (0..3)
        .map(|d| {
            let mut t = vec![0.0; m[d] * nm];
            for j in 0..m[d] {
                let n = signed(j, m[d]);
                for (a, md) in (-MR..=MR).enumerate() {
                    let x = PI * (n + md * m[d] as i64) as f64 / m[d] as f64;
                    t[j * nm + a] = sinc(x).powi(2 * p as i32);
                }
            }
            t
        })
        .collect();
    let total = m[0] * m[1] * m[2];
    let Influence { coef_xy, coef_z, g_energy } = infl;
    coef_xy.clear();
    coef_xy.resize(total, Complex64::new(0.0, 0.0));
    coef_z.clear();
    coef_z.resize(total, 0.0);
    g_energy.clear();
    g_energy.resize(total, 0.0);
    let inv4a2 = 1.0 / (4.0 * alpha * alpha);
    for jz in 0..m[2] {
        for jy in 0..m[1] {
            for jx in 0..m[0] {
                let idx = (jz * m[1] + jy) * m[0] + jx;
                let j = [jx, jy, jz];
                let n = [0, 1, 2].map(|d| signed(j[d], m[d]));
                if n == [0, 0, 0] {
                    continue;
                }
                let nd = [0, 1, 2].map(|d| if m[d] % 2 == 0 && 2 * j[d] == m[d] { 0.0 } else { n[d] as f64 });
                let dk = cell.kvec(nd);
                let d2 = dk[0] * dk[0] + dk[1] * dk[1] + dk[2] * dk[2];
                let (mut num_f, mut num_e, mut den) = (0.0, 0.0, 0.0);
                for (az, mz) in (-MR..=MR).enumerate() {
                    let uz = u2[2][jz * nm + az];
                    for (ay, my) in (-MR..=MR).enumerate() {
                        let uyz = uz * u2[1][jy * nm + ay];
                        for (ax, mx) in (-MR..=MR).enumerate() {
                            let uu = uyz * u2[0][jx * nm + ax];
                            den += uu;
                            let km = cell.kvec([
                                (n[0] + mx * m[0] as i64) as f64,
                                (n[1] + my * m[1] as i64) as f64,
                                (n[2] + mz * m[2] as i64) as f64,
                            ]);
                            let k2 = km[0] * km[0] + km[1] * km[1] + km[2] * km[2];
                            let phi = (-k2 * inv4a2).exp() / (EPSILON_0 * k2);
                            num_e += uu * phi;
                            num_f += (dk[0] * km[0] + dk[1] * km[1] + dk[2] * km[2]) * uu * phi;
                        }
                    }
                }
                let den2 = den * den;
                g_energy[idx] = num_e / den2;
                if d2 > 0.0 {
                    let g = num_f / (d2 * den2);
                    coef_xy[idx] = Complex64::new(g * dk[1], -g * dk[0]);
                    coef_z[idx] = g * dk[2];
                }
            }
        }
    }
}
