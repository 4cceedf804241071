//! Hockney–Eastwood optimal influence functions for ik-differentiated P3M, general cell.
//!
//! With mesh indices n (FFT order, n_d ∈ [−M_d/2, M_d/2)), k = 2π Σ_d n_d b_d, aliases
//! k_m = 2π Σ_d (n_d + m_d M_d) b_d, Û(k_m) = Π_d sinc(π(n_d + m_d M_d)/M_d)^p and the
//! Ewald reciprocal kernel φ̂(k) = e^{−k²/4α²}/(ε0 k²):
//!
//! G_F(k) = Σ_m (D(k)·k_m) Û²(k_m) φ̂(k_m) / ( |D(k)|² [Σ_m Û²(k_m)]² )   (forces),
//! G_E(k) = Σ_m Û²(k_m) φ̂(k_m) / [Σ_m Û²(k_m)]²                          (energy),
//! G_ad(k) = Σ_m |k_m|² Û²(k_m) φ̂(k_m) / ( [Σ_m Û²(k_m)] [Σ_m |k_m|² Û²(k_m)] )
//!                                           (forces, analytical differentiation),
//!
//! with D(k) = k the ik-differentiation operator (the Nyquist component of each n_d set to
//! zero so that the differentiated fields stay real), m ∈ {−2..2}³ and G(0) = 0.
//! The cell enters only through b_d, so triclinic cells work unchanged. The coefficients
//! are kept on the half spectrum k_x ≥ 0 of the real-to-complex FFT ([`Influence`]).
//!
//! Reference: Hockney & Eastwood (1988) §8-22; Deserno & Holm, J. Chem. Phys. 109, 7678
//! (1998), eq. (31); the energy and ad forms as in Ballenegger, Cerdà, Holm, JCTC 8, 936
//! (2012). G_ad is not computed for the sheared Lees–Edwards cell (which uses ik).
//! Units: G [m³ F⁻¹ … ] as φ̂, i.e. [m² /(F/m)]; D [1/m].

use super::super::cell::Cell;
use crate::units::EPSILON_0;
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

/// Precomputed spectral coefficients on the half spectrum of [`super::fft3d::Fft3d`]:
/// k_x = 0…H−1 with H = M_x/2 + 1, \[z\]\[y\]\[k_x\] order, length H M_y M_z. The other half
/// follows from G(−k) = G(k), D(−k) = −D(k).
#[derive(Clone, Debug)]
pub struct Influence {
    /// G_F D (the three components): Ê_d = −i G_F D_d ρ̂.
    pub coef: Vec<[f64; 3]>,
    /// w G_E with the Hermitian weight w of the half spectrum (1 at k_x = 0 and, for even
    /// M_x, at k_x = M_x/2; 2 otherwise), so that Σ over the half spectrum of
    /// w G_E |ρ̂|² is the full-mesh sum Σ_k G_E |ρ̂|².
    pub g_energy_w: Vec<f64>,
    /// G_ad, the optimal influence function of analytical differentiation, φ̂ = G_ad ρ̂;
    /// empty unless asked for (slabs with ad; never for the sheared Lees–Edwards cell).
    pub g_ad: Vec<f64>,
}

/// Number of k_x values of the half spectrum for M_x: M_x/2 + 1.
pub fn half_x(mx: usize) -> usize {
    mx / 2 + 1
}

/// Hermitian weight of half-spectrum index `jx` for M_x = `mx` (see [`Influence`]).
#[inline]
pub fn hermitian_weight(jx: usize, mx: usize) -> f64 {
    if jx == 0 || 2 * jx == mx {
        1.0
    } else {
        2.0
    }
}

fn sinc(x: f64) -> f64 {
    if x.abs() < 1e-8 {
        1.0 - x * x / 6.0
    } else {
        x.sin() / x
    }
}

/// Whether `cell` is a Lees–Edwards cell with a non-zero tilt: a_1 ∥ x, a_2 ∥ y, a_3 in the
/// x–z plane, i.e. b_1 = (b_x, 0, b_xz), b_2 = (0, b_y, 0), b_3 = (0, 0, b_z) with b_xz ≠ 0.
fn is_sheared_xz(cell: &Cell) -> bool {
    let b = &cell.b;
    b[0][1] == 0.0 && b[1][0] == 0.0 && b[1][2] == 0.0 && b[2][0] == 0.0 && b[2][1] == 0.0 && b[0][2] != 0.0
}

/// The aliasing sums of [`compute_into`] for a sheared x–z cell ([`is_sheared_xz`]), where
/// k_x = 2πN_x b_x, k_y = 2πN_y b_y, k_z = 2π(N_x b_xz + N_z b_z) (N = n + mM): the Gaussian
/// factorises, e^{−k²/4α²} = e^{−k_x²/4α²} e^{−k_y²/4α²} e^{−k_z²/4α²}, so every exponential
/// (and Û² factor) comes from per-axis tables (the z one indexed by the x alias too) and the
/// inner loop over the 125 aliases has no transcendental function. The tilt changes at every
/// Lees–Edwards evaluation, so this sets the cost of following it (≈ 15× the generic loop).
/// Same sums, same alias range as the generic loop; equal to it to round-off.
#[allow(clippy::too_many_arguments)]
fn sheared_xz(
    coef: &mut [[f64; 3]],
    g_energy_w: &mut [f64],
    cell: &Cell,
    m: [usize; 3],
    u2: &[Vec<f64>],
    inv4a2: f64,
    mr: i64,
) {
    let nm = (2 * mr + 1) as usize;
    #[allow(non_snake_case)]
    let MR = mr;
    let tp = 2.0 * PI;
    let (bx, bxz, by, bz) = (cell.b[0][0], cell.b[0][2], cell.b[1][1], cell.b[2][2]);
    let big = |j: usize, a: usize, d: usize| (signed(j, m[d]) + (a as i64 - MR) * m[d] as i64) as f64;
    // (k, Û² e^{−k²/4α²}) per axis and alias; z per (x index, x alias, z index, z alias).
    let tx: Vec<(f64, f64)> = (0..m[0] * nm)
        .map(|i| {
            let k = tp * big(i / nm, i % nm, 0) * bx;
            (k, u2[0][i] * (-k * k * inv4a2).exp())
        })
        .collect();
    let ty: Vec<(f64, f64)> = (0..m[1] * nm)
        .map(|i| {
            let k = tp * big(i / nm, i % nm, 1) * by;
            (k, u2[1][i] * (-k * k * inv4a2).exp())
        })
        .collect();
    let zrow = m[2] * nm;
    let hx = half_x(m[0]);
    let tz: Vec<(f64, f64)> = (0..hx * nm * zrow)
        .map(|i| {
            let (ix, iz) = (i / zrow, i % zrow);
            let k = tp * (big(ix / nm, ix % nm, 0) * bxz + big(iz / nm, iz % nm, 2) * bz);
            (k, u2[2][iz] * (-k * k * inv4a2).exp())
        })
        .collect();
    // Σ_m Û²(k_m) is separable.
    let sums: Vec<Vec<f64>> = (0..3).map(|d| (0..m[d]).map(|j| u2[d][j * nm..(j + 1) * nm].iter().sum()).collect()).collect();
    let inv_eps = 1.0 / EPSILON_0;
    for jz in 0..m[2] {
        for jy in 0..m[1] {
            for jx in 0..hx {
                let idx = (jz * m[1] + jy) * hx + jx;
                let j = [jx, jy, jz];
                let n = [0, 1, 2].map(|d| signed(j[d], m[d]));
                if n == [0, 0, 0] {
                    continue;
                }
                let nd = [0, 1, 2].map(|d| if m[d].is_multiple_of(2) && 2 * j[d] == m[d] { 0.0 } else { n[d] as f64 });
                let dk = [tp * nd[0] * bx, tp * nd[1] * by, tp * (nd[0] * bxz + nd[2] * bz)];
                let d2 = dk[0] * dk[0] + dk[1] * dk[1] + dk[2] * dk[2];
                let (mut num_f, mut num_e) = (0.0, 0.0);
                for ax in 0..nm {
                    let (kx, wx) = tx[jx * nm + ax];
                    let zbase = (jx * nm + ax) * zrow + jz * nm;
                    for ay in 0..nm {
                        let (ky, wy) = ty[jy * nm + ay];
                        let kxy2 = kx * kx + ky * ky;
                        let dxy = dk[0] * kx + dk[1] * ky;
                        let wxy = wx * wy;
                        for az in 0..nm {
                            let (kz, wz) = tz[zbase + az];
                            let w = wxy * wz / (kxy2 + kz * kz);
                            num_e += w;
                            num_f += (dxy + dk[2] * kz) * w;
                        }
                    }
                }
                let den = sums[0][jx] * sums[1][jy] * sums[2][jz];
                let den2 = den * den;
                g_energy_w[idx] = hermitian_weight(jx, m[0]) * inv_eps * num_e / den2;
                if d2 > 0.0 {
                    let g = inv_eps * num_f / (d2 * den2);
                    coef[idx] = dk.map(|d| g * d);
                }
            }
        }
    }
}

/// Computes the influence functions for mesh `m`, assignment order `p`, splitting `alpha`;
/// G_ad only `with_ad` (and never for the sheared cell).
pub fn compute(cell: &Cell, m: [usize; 3], p: usize, alpha: f64, with_ad: bool) -> Influence {
    let mut infl = Influence { coef: Vec::new(), g_energy_w: Vec::new(), g_ad: Vec::new() };
    compute_into(&mut infl, cell, m, p, alpha, with_ad);
    infl
}

/// As [`compute`], into the buffers of `infl` (no mesh-sized allocation once they have the
/// mesh size; small per-axis tables are rebuilt):
/// for a cell whose shape changes during a run (the Lees–Edwards tilt), where the aliasing
/// sums must be redone in the new reciprocal lattice at every change.
pub fn compute_into(infl: &mut Influence, cell: &Cell, m: [usize; 3], p: usize, alpha: f64, with_ad: bool) {
    let mr = if is_sheared_xz(cell) { sheared_alias_range(p) } else { ALIAS_RANGE };
    compute_impl(infl, cell, m, p, alpha, true, mr, with_ad);
}

/// Aliases m ∈ {−2..2}³ (the orthorhombic and slab cells: unchanged since they were tested).
const ALIAS_RANGE: i64 = 2;

/// Aliases of the sheared (Lees–Edwards) cell, recomputed at every evaluation: {−1..1}³ for
/// order p ≥ 4 (27 terms, not 125). The first omitted alias weighs Û² ≤ sinc^{2p}(3π/2)/
/// sinc^{2p}(π/2) = 3^{−2p} ≤ 1.5e-4 of the leading one at the Nyquist frequency and far less
/// below it, where the mesh error of any useful setting lives; `alias_range_one_suffices`
/// measures the change of G against {−2..2}³.
pub fn sheared_alias_range(p: usize) -> i64 {
    if p >= 4 {
        1
    } else {
        2
    }
}

#[allow(clippy::too_many_arguments)]
fn compute_impl(infl: &mut Influence, cell: &Cell, m: [usize; 3], p: usize, alpha: f64, fast: bool, mr: i64, with_ad: bool) {
    #[allow(non_snake_case)]
    let MR = mr;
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
    let hx = half_x(m[0]);
    let total = hx * m[1] * m[2];
    let Influence { coef, g_energy_w, g_ad } = infl;
    coef.clear();
    coef.resize(total, [0.0; 3]);
    g_energy_w.clear();
    g_energy_w.resize(total, 0.0);
    g_ad.clear();
    let inv4a2 = 1.0 / (4.0 * alpha * alpha);
    if fast && is_sheared_xz(cell) {
        sheared_xz(coef, g_energy_w, cell, m, &u2, inv4a2, MR);
        return;
    }
    if with_ad {
        g_ad.resize(total, 0.0);
    }
    for jz in 0..m[2] {
        for jy in 0..m[1] {
            for jx in 0..hx {
                let idx = (jz * m[1] + jy) * hx + jx;
                let j = [jx, jy, jz];
                let n = [0, 1, 2].map(|d| signed(j[d], m[d]));
                if n == [0, 0, 0] {
                    continue;
                }
                let nd = [0, 1, 2].map(|d| if m[d].is_multiple_of(2) && 2 * j[d] == m[d] { 0.0 } else { n[d] as f64 });
                let dk = cell.kvec(nd);
                let d2 = dk[0] * dk[0] + dk[1] * dk[1] + dk[2] * dk[2];
                let (mut num_f, mut num_e, mut den) = (0.0, 0.0, 0.0);
                let (mut num_ad, mut den_ad) = (0.0, 0.0);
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
                            num_ad += uu * k2 * phi;
                            den_ad += uu * k2;
                        }
                    }
                }
                let den2 = den * den;
                g_energy_w[idx] = hermitian_weight(jx, m[0]) * num_e / den2;
                if with_ad {
                    g_ad[idx] = num_ad / (den * den_ad);
                }
                if d2 > 0.0 {
                    let g = num_f / (d2 * den2);
                    coef[idx] = dk.map(|d| g * d);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// |Δ(G_F D_x, G_F D_y)|, the change of the packed G_F (D_y − i D_x) these tests bounded.
    fn xy_diff(a: &[f64; 3], b: &[f64; 3]) -> f64 {
        (a[0] - b[0]).hypot(a[1] - b[1])
    }

    #[test]
    fn sheared_fast_path_equals_the_generic_sums() {
        let cell = Cell::new([[3e-3, 0.0, 0.0], [0.0, 2.5e-3, 0.0], [1.1e-3, 0.0, 4e-3]]).unwrap();
        assert!(is_sheared_xz(&cell));
        let (m, p, alpha) = ([8, 6, 10], 5, 2500.0);
        let mut fast = compute(&cell, [2, 2, 2], p, alpha, false);
        compute_impl(&mut fast, &cell, m, p, alpha, true, 2, false);
        let mut slow = compute(&cell, [2, 2, 2], p, alpha, false);
        compute_impl(&mut slow, &cell, m, p, alpha, false, 2, false);
        let scale = fast.g_energy_w.iter().fold(0.0f64, |a, &b| a.max(b.abs()));
        let cscale = fast.coef.iter().fold(0.0f64, |a, b| a.max(b[2].abs()));
        assert!(scale > 0.0 && cscale > 0.0);
        for i in 0..fast.g_energy_w.len() {
            assert!((fast.g_energy_w[i] - slow.g_energy_w[i]).abs() <= 1e-12 * scale, "G_E at {i}");
            assert!((fast.coef[i][2] - slow.coef[i][2]).abs() <= 1e-12 * cscale, "coef_z at {i}");
            assert!(xy_diff(&fast.coef[i], &slow.coef[i]) <= 1e-12 * cscale, "coef_xy at {i}");
        }
    }

    /// The sheared cell's shorter alias range changes the influence functions by far less
    /// than any P3M accuracy asked: max |ΔG| / max |G| over the mesh, orders 4–7.
    #[test]
    fn alias_range_one_suffices_for_the_sheared_cell() {
        let cell = Cell::new([[3e-3, 0.0, 0.0], [0.0, 2.5e-3, 0.0], [1.4e-3, 0.0, 4e-3]]).unwrap();
        for p in 4..=7 {
            let (m, alpha) = ([12, 10, 16], 2500.0);
            let mut one = compute(&cell, [2, 2, 2], p, alpha, false);
            compute_impl(&mut one, &cell, m, p, alpha, true, 1, false);
            let mut two = compute(&cell, [2, 2, 2], p, alpha, false);
            compute_impl(&mut two, &cell, m, p, alpha, true, 2, false);
            let scale = two.coef.iter().fold(0.0f64, |a, b| a.max(b[2].abs()));
            let worst = (0..one.coef.len()).map(|i| (one.coef[i][2] - two.coef[i][2]).abs().max(xy_diff(&one.coef[i], &two.coef[i]))).fold(0.0, f64::max);
            assert!(worst < 1e-5 * scale, "order {p}: max |ΔG| / max |G| = {:e}", worst / scale);
            eprintln!("order {p}: max |dG| / max |G| = {:.2e}", worst / scale);
        }
    }
}
