//! Direct Coulomb pair sums over one cell: E_MI (minimum image in x, y) and E_dir (no images).
//!
//! E_MI = k_e Σ_{i<j} q_i q_j / |r_ij|_MI, where |r_ij|_MI takes the nearest lateral image
//! (x and y periodic with lengths L_x, L_y; z open).
//! E_dir = k_e Σ_{i<j} q_i q_j / |r_i − r_j| with no images at all.
//!
//! These are the paper's E = (k_e/2) Σ_{i≠j} q_i q_j / r_ij (Yoshimatsu, Araújo, Shinbrot,
//! Herrmann 2017) made well defined; see physics.md §4 "Energy observables". They are
//! observables, not the energy that drives the dynamics (that is E_2D, see
//! [`super::ewald2d`] and [`super::p3m`]). O(N²): each row i sums its partners j > i in four
//! interleaved lanes that vectorize (2.6× the one-accumulator loop on 2·10⁴ charges, 1.08 s
//! for both energies on this host), and with a pool the rows run on its threads; at 10⁵
//! charges a production row's energies took 73 s with the one-accumulator loops.
//!
//! Parameters: positions \[m\], charges \[C\], lateral lengths \[m\]; results in \[J\] and \[N\].

use crate::units::K_E;

/// Minimum-image displacement component: d − L·round(d/L).
#[inline]
fn min_image(d: f64, l: f64) -> f64 {
    d - l * (d / l).round()
}

/// E_MI \[J\]: k_e Σ_{i<j} q_i q_j / r_ij with the minimum image in x and y.
///
/// `pos` \[m\] (any lateral values; they are reduced by the minimum-image rule), `q` \[C\],
/// `lx`, `ly` \[m\] the lateral periods.
///
/// # Panics
/// If `pos` and `q` differ in length, or two charges coincide.
pub fn energy_minimum_image(pos: &[[f64; 3]], q: &[f64], lx: f64, ly: f64) -> f64 {
    energy_minimum_image_on(None, pos, q, lx, ly)
}

/// [`energy_minimum_image`], its rows on `pool` if given: the same bits for any thread count
/// (each row's sum is formed as on one thread, and the rows are added in order).
///
/// # Panics
/// As for [`energy_minimum_image`].
pub fn energy_minimum_image_on(pool: Option<&rayon::ThreadPool>, pos: &[[f64; 3]], q: &[f64], lx: f64, ly: f64) -> f64 {
    assert_eq!(pos.len(), q.len(), "pos and q must have the same length");
    let (x, y, z) = columns(pos);
    K_E * rows_sum(pool, q, |i| row_sum::<true>(i, &x, &y, &z, q, [lx, ly]))
}

/// E_MI \[J\] in a Lees–Edwards box `l` = [L_x, L_y, L_z] \[m\] with image offset `offset` Δ \[m\]:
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

/// E_dir \[J\]: k_e Σ_{i<j} q_i q_j / r_ij with no periodic images.
///
/// # Panics
/// If `pos` and `q` differ in length, or two charges coincide.
pub fn energy_no_images(pos: &[[f64; 3]], q: &[f64]) -> f64 {
    energy_no_images_on(None, pos, q)
}

/// [`energy_no_images`], its rows on `pool` if given (the same bits for any thread count).
///
/// # Panics
/// As for [`energy_no_images`].
pub fn energy_no_images_on(pool: Option<&rayon::ThreadPool>, pos: &[[f64; 3]], q: &[f64]) -> f64 {
    assert_eq!(pos.len(), q.len(), "pos and q must have the same length");
    let (x, y, z) = columns(pos);
    K_E * rows_sum(pool, q, |i| row_sum::<false>(i, &x, &y, &z, q, [1.0, 1.0]))
}

fn columns(pos: &[[f64; 3]]) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    (pos.iter().map(|p| p[0]).collect(), pos.iter().map(|p| p[1]).collect(), pos.iter().map(|p| p[2]).collect())
}

/// Σ_i q_i · row(i) [C²/m], the rows formed on `pool` if given and added in increasing i.
fn rows_sum(pool: Option<&rayon::ThreadPool>, q: &[f64], row: impl Fn(usize) -> f64 + Sync) -> f64 {
    let n = q.len();
    let rows: Vec<f64> = match pool {
        Some(pool) if pool.current_num_threads() > 1 => {
            use rayon::prelude::*;
            // Rows shorten with i: small chunks keep the workers even.
            pool.install(|| (0..n).into_par_iter().with_min_len(16).map(&row).collect())
        }
        _ => (0..n).map(&row).collect(),
    };
    rows.iter().zip(q).fold(0.0, |e, (r, qi)| e + qi * r)
}

/// Lanes of the row sums: the partners j > i go round-robin into this many partial sums.
const LANES: usize = 4;

/// Σ_{j>i} q_j / r_ij [C/m] for row i, with the minimum image in x and y (periods `l` [m]) if
/// `MINIMUM_IMAGE`: four interleaved partial sums (lane k takes j = i + 1 + k, i + 5 + k, …), joined as
/// (s₀ + s₁) + (s₂ + s₃), so that the body vectorizes (the image by `floor`, branch-free, for
/// the same reason).
///
/// # Panics
/// If a partner coincides with charge i (naming both).
fn row_sum<const MINIMUM_IMAGE: bool>(i: usize, x: &[f64], y: &[f64], z: &[f64], q: &[f64], l: [f64; 2]) -> f64 {
    let (xi, yi, zi) = (x[i], y[i], z[i]);
    let inv = [1.0 / l[0], 1.0 / l[1]];
    // The nearest image by floor(d/L + ½): at an exact half period either image is as near.
    let image = |d: f64, l: f64, inv: f64| d - l * (d * inv + 0.5).floor();
    let r2 = |xj: f64, yj: f64, zj: f64| {
        let (mut dx, mut dy) = (xj - xi, yj - yi);
        if MINIMUM_IMAGE {
            dx = image(dx, l[0], inv[0]);
            dy = image(dy, l[1], inv[1]);
        }
        let dz = zj - zi;
        dx * dx + dy * dy + dz * dz
    };
    let (xs, ys, zs, qs) = (&x[i + 1..], &y[i + 1..], &z[i + 1..], &q[i + 1..]);
    let mut acc = [0.0f64; LANES];
    let lanes = xs.chunks_exact(LANES).zip(ys.chunks_exact(LANES)).zip(zs.chunks_exact(LANES)).zip(qs.chunks_exact(LANES));
    for (((cx, cy), cz), cq) in lanes {
        for k in 0..LANES {
            acc[k] += cq[k] / r2(cx[k], cy[k], cz[k]).sqrt();
        }
    }
    let rest = xs.len() / LANES * LANES;
    let mut tail = 0.0;
    for j in rest..xs.len() {
        tail += qs[j] / r2(xs[j], ys[j], zs[j]).sqrt();
    }
    let sum = ((acc[0] + acc[1]) + (acc[2] + acc[3])) + tail;
    // A partner at r = 0 (or NaN) makes its term ±∞ or NaN, and the sum stays non-finite:
    // only then look for it, so that the loops above carry no test.
    if !sum.is_finite() {
        if let Some(j) = (0..xs.len()).find(|&j| !(r2(xs[j], ys[j], zs[j]) > 0.0)) {
            panic!("charges {i} and {} coincide", i + 1 + j);
        }
    }
    sum
}

/// Brute-force open-boundary Coulomb forces \[N\] (overwritten into `forces`); returns E_dir \[J\].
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

    /// The pair sums as first written (one partial sum per row, `f64::round`): the oracle.
    fn plain_sum(pos: &[[f64; 3]], q: &[f64], l: Option<[f64; 2]>) -> f64 {
        let mut e = 0.0;
        for i in 0..pos.len() {
            let mut ei = 0.0;
            for j in (i + 1)..pos.len() {
                let (mut dx, mut dy) = (pos[j][0] - pos[i][0], pos[j][1] - pos[i][1]);
                if let Some([lx, ly]) = l {
                    dx -= lx * (dx / lx).round();
                    dy -= ly * (dy / ly).round();
                }
                let dz = pos[j][2] - pos[i][2];
                ei += q[j] / (dx * dx + dy * dy + dz * dz).sqrt();
            }
            e += q[i] * ei;
        }
        K_E * e
    }

    #[test]
    fn the_lane_sums_match_the_plain_sums_and_do_not_depend_on_the_threads() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(17);
        // Lateral values beyond [0, L) and exact half-period separations (the rounding's ties).
        for n in [1, 2, 5, 8, 203] {
            let (lx, ly) = (0.01, 0.008);
            let mut pos: Vec<[f64; 3]> = (0..n).map(|_| [rng.gen_range(-0.02..0.03), rng.gen_range(-0.01..0.02), rng.gen_range(0.0..0.006)]).collect();
            if n > 2 {
                pos[1] = [pos[0][0] + 0.5 * lx, pos[0][1] - 0.5 * ly, pos[0][2] + 1e-3];
            }
            let q: Vec<f64> = (0..n).map(|_| if rng.gen::<bool>() { 1e-13 } else { 5e-14 }).collect();
            let (mi, dir) = (energy_minimum_image(&pos, &q, lx, ly), energy_no_images(&pos, &q));
            let (mi0, dir0) = (plain_sum(&pos, &q, Some([lx, ly])), plain_sum(&pos, &q, None));
            assert!((mi - mi0).abs() <= 1e-13 * mi0.abs(), "n = {n}: E_MI {mi:e} vs {mi0:e}");
            assert!((dir - dir0).abs() <= 1e-13 * dir0.abs(), "n = {n}: E_dir {dir:e} vs {dir0:e}");
            let mut f = vec![[0.0; 3]; n];
            assert!((forces_no_images(&pos, &q, &mut f) - dir0).abs() <= 1e-13 * dir0.abs());
            for threads in [2, 3] {
                let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
                assert_eq!(energy_minimum_image_on(Some(&pool), &pos, &q, lx, ly).to_bits(), mi.to_bits(), "n = {n}, {threads} threads");
                assert_eq!(energy_no_images_on(Some(&pool), &pos, &q).to_bits(), dir.to_bits(), "n = {n}, {threads} threads");
            }
        }
    }

    #[test]
    fn coinciding_charges_are_named() {
        let pos = [[0.0, 0.0, 0.0], [1e-3, 0.0, 0.0], [2e-3, 1e-3, 0.0], [3e-3, 0.0, 0.0], [0.0, 1e-3, 0.0], [2e-3, 1e-3, 0.0]];
        let q = [1e-13; 6];
        let err = std::panic::catch_unwind(|| energy_no_images(&pos, &q)).unwrap_err();
        assert_eq!(err.downcast_ref::<String>().map(String::as_str), Some("charges 2 and 5 coincide"));
        // One period apart in x: the same point under the minimum image.
        let pos = [[0.0, 0.0, 0.0], [0.01, 0.0, 0.0]];
        let err = std::panic::catch_unwind(|| energy_minimum_image(&pos, &q[..2], 0.01, 0.01)).unwrap_err();
        assert_eq!(err.downcast_ref::<String>().map(String::as_str), Some("charges 0 and 1 coincide"));
    }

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
