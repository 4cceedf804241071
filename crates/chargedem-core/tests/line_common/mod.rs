//! Shared helpers of the line-electrostatics tests: random like-charged 2D beds and rms norms.
#![allow(dead_code)]

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Mean grain radius R̄ [m].
pub const RBAR: f64 = 5e-4;
/// Elementary grain charge q [C] (0.05 pC).
pub const Q: f64 = 5e-14;

/// `n` charges (+q or +2q; with `neutral`, half of them negated) at random in the strip
/// [0, lx) × [0, h) of the plane z = 0, at least `dmin` [m] apart (minimum image in x).
pub fn random_bed(n: usize, lx: f64, h: f64, dmin: f64, seed: u64, neutral: bool) -> (Vec<[f64; 3]>, Vec<f64>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut pos: Vec<[f64; 3]> = Vec::with_capacity(n);
    while pos.len() < n {
        let p = [rng.gen::<f64>() * lx, rng.gen::<f64>() * h, 0.0];
        if pos.iter().all(|o| {
            let dx = (p[0] - o[0]) - lx * ((p[0] - o[0]) / lx).round();
            let dy = p[1] - o[1];
            dx * dx + dy * dy >= dmin * dmin
        }) {
            pos.push(p);
        }
    }
    let q = (0..n)
        .map(|_| {
            let m = if rng.gen::<bool>() { 2.0 * Q } else { Q };
            if neutral && rng.gen::<bool>() {
                -m
            } else {
                m
            }
        })
        .collect();
    (pos, q)
}

/// rms norm of a force set [N].
pub fn rms(f: &[[f64; 3]]) -> f64 {
    (f.iter().map(|v| v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sum::<f64>() / f.len() as f64).sqrt()
}

/// rms norm of the difference of two force sets [N].
pub fn rms_diff(a: &[[f64; 3]], b: &[[f64; 3]]) -> f64 {
    let d: Vec<[f64; 3]> = a.iter().zip(b).map(|(x, y)| [x[0] - y[0], x[1] - y[1], x[2] - y[2]]).collect();
    rms(&d)
}
