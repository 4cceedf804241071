//! Direct Coulomb pair sums over one cell: E_MI (minimum image in x, y) and E_dir (no images).
//!
//! E_MI = k_e Σ_{i<j} q_i q_j / |r_ij|_MI, where |r_ij|_MI takes the nearest lateral image
//! (x and y periodic with lengths L_x, L_y; z open).
//! E_dir = k_e Σ_{i<j} q_i q_j / |r_i − r_j| with no images at all.
//!
//! These are the paper's E = (k_e/2) Σ_{i≠j} q_i q_j / r_ij (Yoshimatsu, Araújo, Shinbrot,
//! Herrmann 2017) made well defined; see physics.md §4 "Energy observables". They are
//! observables, not the energy that drives the dynamics (that is E_2D, see
//! [`super::ewald2d`] and [`super::p3m`]). O(N²).
//!
//! Parameters: positions [m], charges [C], lateral lengths [m]; results in [J] and [N].

use crate::units::K_E;

/// Minimum-image displacement component: d − L·round(d/L).
#[inline]
fn min_image(d: f64, l: f64) -> f64 {
    d - l * (d / l).round()
}

/// E_MI [J]: k_e Σ_{i<j} q_i q_j / r_ij with the minimum image in x and y.
///
/// `pos` [m] (any lateral values; they are reduced by the minimum-image rule), `q` [C],
/// `lx`, `ly` [m] the lateral periods.
///
/// # Panics
/// If `pos` and `q` differ in length, or two charges coincide.
pub fn energy_minimum_image(pos: &[[f64; 3]], q: &[f64], lx: f64, ly: f64) -> f64 {
    assert_eq!(pos.len(), q.len(), "pos and q must have the same length");
    let mut e = 0.0;
    for i in 0..pos.len() {
        let mut ei = 0.0;
        for j in (i + 1)..pos.len() {
            let dx = min_image(pos[j][0] - pos[i][0], lx);
            let dy = min_image(pos[j][1] - pos[i][1], ly);
            let dz = pos[j][2] - pos[i][2];
            let r = (dx * dx + dy * dy + dz * dz).sqrt();
            assert!(r > 0.0, "charges {i} and {j} coincide");
            ei += q[j] / r;
        }
        e += q[i] * ei;
    }
    K_E * e
}

/// E_MI [J] in a Lees–Edwards box `l` = [L_x, L_y, L_z] [m] with image offset `offset` Δ [m]:
/// the pair vector takes n = round(dz/L_z), dz −= n L_z, dx −= n Δ, then the minimum image in
/// x and y (physics.md §5), i.e. the nearest image of the sheared lattice up to the tilt.
///
/// # Panics
/// If `pos` and `q` differ in length, or two charges coincide.
pub fn energy_minimum_image_sheared(pos: &[[f64; 3]], q: &[f64], l: [f64; 3], offset: f64) -> f64 {
    assert_eq!(pos.len(), q.len(), "pos and q must have the same length");
    let mut e = 0.0;
    for i in 0..pos.len() {
        let mut ei = 0.0;
        for j in (i + 1)..pos.len() {
            let mut dz = pos[j][2] - pos[i][2];
            let n = (dz / l[2]).round();
            dz -= n * l[2];
            let dx = min_image(pos[j][0] - pos[i][0] - n * offset, l[0]);
            let dy = min_image(pos[j][1] - pos[i][1], l[1]);
            let r = (dx * dx + dy * dy + dz * dz).sqrt();
            assert!(r > 0.0, "charges {i} and {j} coincide");
            ei += q[j] / r;
        }
        e += q[i] * ei;
    }
    K_E * e
}

/// E_dir [J]: k_e Σ_{i<j} q_i q_j / r_ij with no periodic images.
///
/// # Panics
/// If `pos` and `q` differ in length, or two charges coincide.
pub fn energy_no_images(pos: &[[f64; 3]], q: &[f64]) -> f64 {
    let mut f = vec![[0.0; 3]; pos.len()];
    forces_no_images(pos, q, &mut f)
}

/// Brute-force open-boundary Coulomb forces [N] (overwritten into `forces`); returns E_dir [J].
///
/// F_i = k_e q_i Σ_{j≠i} q_j (r_i − r_j)/|r_i − r_j|³.
///
/// # Panics
/// If the slices differ in length, or two charges coincide.
pub fn forces_no_images(pos: &[[f64; 3]], q: &[f64], forces: &mut [[f64; 3]]) -> f64 {
    assert_eq!(pos.len(), q.len(), "pos and q must have the same length");
    assert_eq!(pos.len(), forces.len(), "forces must have the length of pos");
    for f in forces.iter_mut() {
        *f = [0.0; 3];
    }
    let mut e = 0.0;
    for i in 0..pos.len() {
        for j in (i + 1)..pos.len() {
            let d = [pos[i][0] - pos[j][0], pos[i][1] - pos[j][1], pos[i][2] - pos[j][2]];
            let r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
            assert!(r2 > 0.0, "charges {i} and {j} coincide");
            let r = r2.sqrt();
            let qq = K_E * q[i] * q[j];
            e += qq / r;
            let s = qq / (r2 * r);
            for c in 0..3 {
                forces[i][c] += s * d[c];
                forces[j][c] -= s * d[c];
            }
        }
    }
    e
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_charges() {
        let q = [1e-12, 2e-12];
        let pos = [[0.0, 0.0, 0.0], [0.9, 0.0, 0.0]];
        let e_dir = energy_no_images(&pos, &q);
        assert!((e_dir - K_E * 2e-24 / 0.9).abs() < 1e-15 * e_dir.abs());
        // With L_x = 1 the minimum image is at distance 0.1.
        let e_mi = energy_minimum_image(&pos, &q, 1.0, 1.0);
        assert!((e_mi - K_E * 2e-24 / 0.1).abs() < 1e-12 * e_mi.abs());
        let mut f = [[0.0; 3]; 2];
        forces_no_images(&pos, &q, &mut f);
        assert!(f[0][0] < 0.0 && (f[0][0] + f[1][0]).abs() < 1e-30);
    }
}
