//! The outward force on the outermost rows of a like-charged 2D bed (disks in z = 0,
//! periodic in x with period L, bed 0 ≤ y < H) against a continuum model of a charged strip.
//!
//! Continuum model. A strip of uniform charge density σ (per area, in the plane) between
//! y = 0 and y = H, uniform along x. Its in-plane field at height y inside is the sum of
//! line charges σ dy' (field 2k_eσ dy'/(y − y')):
//!   E_y(y) = 2k_eσ ln(y/(H − y)),
//! which diverges (logarithmically, integrably) at the edges, so the force on a single
//! edge charge is not a clean observable. The total force on the band 0 ≤ y < b is: the
//! band's own forces cancel (Newton), so it is the force of the rest (b ≤ y' < H),
//!   F_band = −2k_eσ² L ∫₀^b dy ∫_b^H dy'/(y' − y) = −2k_eσ²L [H ln H − (H−b) ln(H−b) − b ln b]
//! (outward, i.e. along −y for the bottom band; by symmetry +y for the top band).
//! Discreteness: the grains are ≥ d apart, so pairs closer than d (present in the
//! continuum) are missing. With the pair correlation g(r) = 1 + h(r) of the bed, pairs
//! at in-plane separation r, angle θ contribute s/r³ with s = r sinθ, and the measure of
//! cross-interface pairs at y-separation s ≪ b is s, so the correction is
//!   δF_band = −k_eσ²L (π/2) ∫₀^∞ h(r) dr,
//! which for a bare hole (h = −1 for r < d, 0 beyond) is +k_eσ²L πd/2, about 10 % here.
//! The model: F_band = −k_eσ_bσ_rL [2(H ln H − (H−b) ln(H−b) − b ln b) − πd/2], with the
//! band's and the rest's own mean densities σ_b, σ_r (removes the charge-count noise of a
//! random bed; σ_b = σ_r = σ for the ideal strip). It neglects the contact peak of g(r)
//! (random sequential addition raises ∫h dr above −d by a few tenths of d, i.e. ≲ 3 %)
//! and the density layering at the walls.
//!
//! Tolerance: the mean of measured/model over 8 bands (4 beds × 2 edges) within 5 %, each
//! band within 15 %; both bounds are the neglected-g(r)-structure estimate (3 %) plus
//! three standard errors of the band-to-band scatter seen here (sd ≈ 4 % per band).

use chargedem_core::electrostatics::line::mmm1d::Mmm1d;
use chargedem_core::units::K_E;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const RBAR: f64 = 5e-4;
const Q: f64 = 5e-14;

#[test]
fn outward_force_on_outer_rows_matches_charged_strip() {
    let (lx, h, b, dmin) = (40.0 * RBAR, 20.0 * RBAR, 5.0 * RBAR, 1.5 * RBAR);
    let n = 200;
    let mut ratios = Vec::new();
    let mut ratios_bare = Vec::new();
    for seed in 0..4u64 {
        let mut rng = ChaCha8Rng::seed_from_u64(100 + seed);
        let mut pos: Vec<[f64; 3]> = Vec::new();
        while pos.len() < n {
            let p = [rng.gen::<f64>() * lx, rng.gen::<f64>() * h, 0.0];
            if pos.iter().all(|o| {
                let dx = (p[0] - o[0]) - lx * ((p[0] - o[0]) / lx).round();
                dx * dx + (p[1] - o[1]).powi(2) >= dmin * dmin
            }) {
                pos.push(p);
            }
        }
        let q: Vec<f64> = (0..n).map(|_| if rng.gen::<bool>() { 2.0 * Q } else { Q }).collect();
        let (mut m, _) = Mmm1d::tune(1e-5, &pos, &q, lx).unwrap();
        let mut f = vec![[0.0; 3]; n];
        m.compute(&pos, &q, &mut f);
        let i = h * h.ln() - (h - b) * (h - b).ln() - b * b.ln();
        let total: f64 = f.iter().map(|f| f[1]).sum();
        let q_all: f64 = q.iter().sum();
        for (name, in_band, sign) in [("bottom", 0usize, -1.0), ("top", 1usize, 1.0)] {
            let sel = |p: &[f64; 3]| if in_band == 0 { p[1] < b } else { p[1] >= h - b };
            let q_band: f64 = pos.iter().zip(&q).filter(|(p, _)| sel(p)).map(|(_, q)| q).sum();
            let (sb, sr) = (q_band / (lx * b), (q_all - q_band) / (lx * (h - b)));
            let model = K_E * sb * sr * lx * (2.0 * i - std::f64::consts::PI * dmin / 2.0);
            let model_bare = 2.0 * K_E * sb * sr * lx * i;
            let fy: f64 = pos.iter().zip(&f).filter(|(p, _)| sel(p)).map(|(_, f)| f[1]).sum();
            let outward = sign * fy;
            println!(
                "seed {seed} {name}: outward force {outward:.4e} N; model {model:.4e} N (bare continuum {model_bare:.4e}); ratio {:.4}; ΣF_y(all) {total:.1e} N",
                outward / model
            );
            assert!(outward > 0.0, "the outer rows must be pushed outward");
            ratios.push(outward / model);
            ratios_bare.push(outward / model_bare);
        }
    }
    let mean = ratios.iter().sum::<f64>() / ratios.len() as f64;
    let sd = (ratios.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / (ratios.len() - 1) as f64).sqrt();
    let mean_bare = ratios_bare.iter().sum::<f64>() / ratios_bare.len() as f64;
    println!("measured/model: mean {mean:.4}, sd {sd:.4} (8 bands); measured/bare continuum {mean_bare:.4}");
    assert!((mean - 1.0).abs() < 0.05, "mean measured/model {mean}");
    assert!(ratios.iter().all(|r| (r - 1.0).abs() < 0.15), "a band is off: {ratios:?}");
}
