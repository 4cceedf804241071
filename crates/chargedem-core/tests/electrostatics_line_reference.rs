//! The exact 1D-periodic Ewald sum (`line::ewald1d`) against an independent image sum with
//! the proven analytic tail, for a neutral and a like-charged pair; independence of α;
//! the self term of the harmonic convention; forces = −∇E.
//!
//! Geometry of the 2D bed: period L = 40 R̄ along x, charges in z = 0 (R̄ = 0.5 mm,
//! q = 0.05 pC), y in [0, 20 R̄); one test also uses z ≠ 0.

use chargedem_core::electrostatics::line::ewald1d::{image_sum_pair, Ewald1d};
use chargedem_core::units::K_E;

mod line_common;
use line_common::{rms, rms_diff, Q, RBAR};
const L: f64 = 40.0 * RBAR;
const H: f64 = 20.0 * RBAR;

fn random_bed(n: usize, dmin: f64, seed: u64, neutral: bool) -> (Vec<[f64; 3]>, Vec<f64>) {
    line_common::random_bed(n, L, H, dmin, seed, neutral)
}

#[test]
fn ewald1d_self_term_vanishes_in_the_harmonic_convention() {
    // φ_self = lim_{r→0}[φ − 1/r] = 0 exactly; the Ewald form of it is a sum of five
    // α-dependent pieces, so this checks the m = 0 constant (2/L)[ln 2L − γ].
    for al in [0.7, 1.37, 3.0] {
        let alpha = al / L;
        let rc = 6.0 / alpha;
        let m_max = (2.0 * alpha * 6.0 * L / (2.0 * std::f64::consts::PI)).ceil() as usize + 1;
        let ew = Ewald1d::new(L, alpha, rc, m_max).unwrap();
        println!("αL = {al}: φ_self L = {:e}", ew.phi_self() * L);
        assert!((ew.phi_self() * L).abs() < 1e-13, "αL = {al}: φ_self L = {:e}", ew.phi_self() * L);
    }
}

#[test]
fn ewald1d_matches_image_sum_with_tail_for_neutral_and_like_charged_pairs() {
    let ew = Ewald1d::with_tolerance(L, 1e-14).unwrap();
    let seps = [
        [0.3 * L, 0.45 * L, 0.0],
        [0.49 * L, 0.01 * L, 0.0],
        [-0.1 * L, 3.0 * L, 0.0],
        [0.0, 0.12 * L, 0.05 * L],
        [0.77 * L, -0.6 * L, 0.0],
    ];
    for (q1, q2, what) in [(Q, -Q, "neutral"), (Q, 2.0 * Q, "like-charged")] {
        for d in seps {
            let pos = [[0.1 * L + d[0], 0.3 * H + d[1], d[2]], [0.1 * L, 0.3 * H, 0.0]];
            let q = [q1, q2];
            let mut f = [[0.0; 3]; 2];
            let e = ew.compute(&pos, &q, &mut f);
            let (phi, g) = image_sum_pair(L, d, 200_000);
            let e_ref = K_E * q1 * q2 * phi;
            let f_ref = [K_E * q1 * q2 * g[0], K_E * q1 * q2 * g[1], K_E * q1 * q2 * g[2]];
            // Scales: k_e q1 q2/L for E, k_e q1 q2/L² for F.
            let (es, fs) = (K_E * (q1 * q2).abs() / L, K_E * (q1 * q2).abs() / (L * L));
            let de = (e - e_ref).abs() / es;
            let df = (0..3).map(|c| (f[0][c] - f_ref[c]).abs()).fold(0.0, f64::max) / fs;
            println!("{what} d/L = {:?}: |ΔE| = {de:.2e}, |ΔF| = {df:.2e} (units k_e|q1q2|/L, /L²)", d.map(|v| v / L));
            assert!(de < 1e-10, "{what} {d:?}: energy off by {de:e}");
            assert!(df < 1e-11, "{what} {d:?}: force off by {df:e}");
            // Newton's third law for the pair.
            assert!((0..3).all(|c| (f[0][c] + f[1][c]).abs() < 1e-14 * fs));
        }
    }
}

#[test]
fn ewald1d_is_independent_of_alpha() {
    let (pos, q) = random_bed(60, 1.5 * RBAR, 3, false);
    let mut res = Vec::new();
    for al in [0.8, 1.37, 2.5] {
        let alpha = al / L;
        let rc = 6.2 / alpha;
        let m_max = (2.0 * alpha * 6.2 * L / (2.0 * std::f64::consts::PI)).ceil() as usize + 1;
        let ew = Ewald1d::new(L, alpha, rc, m_max).unwrap();
        let mut f = vec![[0.0; 3]; pos.len()];
        let e = ew.compute(&pos, &q, &mut f);
        res.push((al, e, f));
    }
    let f_rms = rms(&res[0].2);
    for r in &res[1..] {
        let de = (r.1 - res[0].1).abs() / res[0].1.abs();
        let df = rms_diff(&r.2, &res[0].2) / f_rms;
        println!("αL = {} vs {}: ΔE/E = {de:.2e}, ΔF_rms/F_rms = {df:.2e}", r.0, res[0].0);
        assert!(de < 1e-12 && df < 1e-12, "α dependence: ΔE/E {de:e}, ΔF {df:e}");
    }
}

#[test]
fn ewald1d_forces_are_minus_the_energy_gradient() {
    let (mut pos, q) = random_bed(12, 2.0 * RBAR, 5, false);
    pos[3][2] = 0.7 * RBAR; // one charge off the plane, to test F_z
    let ew = Ewald1d::with_tolerance(L, 1e-14).unwrap();
    let mut f = vec![[0.0; 3]; pos.len()];
    ew.compute(&pos, &q, &mut f);
    let f_rms = rms(&f);
    let h = 1e-4 * RBAR;
    let mut worst: f64 = 0.0;
    for i in [0, 3, 7] {
        for c in 0..3 {
            let mut p = pos.clone();
            p[i][c] += h;
            let ep = ew.energy(&p, &q);
            p[i][c] -= 2.0 * h;
            let em = ew.energy(&p, &q);
            let fd = -(ep - em) / (2.0 * h);
            worst = worst.max((fd - f[i][c]).abs() / f_rms);
        }
    }
    println!("max |F + ∇E| / F_rms = {worst:.2e}");
    assert!(worst < 1e-6, "finite-difference mismatch {worst:e}");
}
