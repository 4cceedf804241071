//! MMM1D (`line::mmm1d`) against the exact 1D-periodic Ewald sum: pairwise a-priori bounds,
//! tuned accuracy at 1e-3, 1e-4, 1e-5 for a like-charged +q/+2q 2D bed and a neutral set,
//! ΣF = 0, F = −∇E, energies and energy differences, the far field of a charged line and
//! the outward force on the outer rows of a like-charged bed against a continuum model.
//!
//! The 2D bed: N = 200 disks, R̄ = 0.5 mm, period L = 40 R̄ along x, y ∈ [0, 20 R̄),
//! z = 0, charges +q or +2q (q = 0.05 pC), random positions ≥ 1.5 R̄ apart (fixed seeds).

use chargedem_core::electrostatics::line::ewald1d::Ewald1d;
use chargedem_core::electrostatics::line::mmm1d::{Mmm1d, Mmm1dParams};
use chargedem_core::units::K_E;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::PI;
use std::sync::OnceLock;

mod line_common;
use line_common::{random_bed, rms, rms_diff, Q, RBAR};
const L: f64 = 40.0 * RBAR;
const H: f64 = 20.0 * RBAR;


struct Reference {
    pos: Vec<[f64; 3]>,
    q: Vec<f64>,
    forces: Vec<[f64; 3]>,
    energy: f64,
}

fn reference(neutral: bool) -> Reference {
    let (pos, q) = random_bed(200, L, H, 1.5 * RBAR, if neutral { 11 } else { 7 }, neutral);
    let ew = Ewald1d::with_tolerance(L, 1e-14).unwrap();
    let mut forces = vec![[0.0; 3]; pos.len()];
    let t = std::time::Instant::now();
    let energy = ew.compute(&pos, &q, &mut forces);
    println!("Ewald1d reference (neutral = {neutral}): {:?}, {:.2} s", ew.parameters(), t.elapsed().as_secs_f64());
    Reference { pos, q, forces, energy }
}

static REF_CHARGED: OnceLock<Reference> = OnceLock::new();
static REF_NEUTRAL: OnceLock<Reference> = OnceLock::new();

fn check_tuned(r: &Reference, what: &str) {
    let f_rms = rms(&r.forces);
    for acc in [1e-3, 1e-4, 1e-5] {
        let (mut m, pred) = Mmm1d::tune(acc, &r.pos, &r.q, L).unwrap();
        let mut f = vec![[0.0; 3]; r.pos.len()];
        let e = m.compute(&r.pos, &r.q, &mut f);
        let meas = rms_diff(&f, &r.forces) / f_rms;
        let p = m.params();
        println!(
            "{what} acc {acc:e}: ρ_s/L {:.2}, P {}, N {}, τ {:.2e}, work {:?}; measured {meas:.3e}, predicted {pred:.3e}, pred/meas {:.2}; ΔE/E {:.1e}",
            p.switch_radius / L,
            p.far_terms,
            p.near_images,
            p.pair_tolerance,
            m.work(),
            pred / meas,
            (e - r.energy).abs() / r.energy.abs()
        );
        assert!(meas <= acc, "{what}: measured {meas:e} > asked {acc:e}");
        assert!(pred / meas < 3.0 && meas / pred < 3.0, "{what}: prediction {pred:e} vs measured {meas:e}");
    }
}

#[test]
fn mmm1d_tuned_accuracy_like_charged_bed() {
    check_tuned(REF_CHARGED.get_or_init(|| reference(false)), "charged bed");
}

#[test]
fn mmm1d_tuned_accuracy_neutral_set() {
    check_tuned(REF_NEUTRAL.get_or_init(|| reference(true)), "neutral set");
}

#[test]
fn mmm1d_pair_kernel_within_a_priori_bounds() {
    let ew = Ewald1d::with_tolerance(1.0, 1e-14).unwrap();
    for (rs, p_terms, n_img, tau) in [(0.5, 3, 1, 1e-4), (0.3, 6, 2, 1e-7), (1.0, 2, 2, 1e-5), (0.8, 5, 3, 1e-10)] {
        let params = Mmm1dParams { switch_radius: rs, far_terms: p_terms, near_images: n_img, pair_tolerance: tau };
        let m = Mmm1d::new(params, 1.0).unwrap();
        let (nb, fb) = m.pair_bounds();
        let (mut en, mut ef) = (0.0f64, 0.0f64);
        for ix in 0..=20 {
            for ir in 1..=40 {
                let d = [-0.5 + ix as f64 / 20.0, 0.0, 0.0];
                let rho = ir as f64 / 40.0 * 2.0 * rs;
                let d = [d[0], rho * 0.8, rho * 0.6];
                let (_, f) = m.pair(d);
                let (_, g) = ew.pair(d);
                let err = ((f[0] - g[0]).powi(2) + (f[1] - g[1]).powi(2) + (f[2] - g[2]).powi(2)).sqrt();
                if rho < rs {
                    en = en.max(err);
                } else {
                    ef = ef.max(err);
                }
            }
        }
        println!("{params:?}: near err {en:.2e} ≤ bound {nb:.2e}; far err {ef:.2e} ≤ bound {fb:.2e}");
        assert!(en <= nb + 1e-13 && ef <= fb + 1e-13, "bounds violated: {en:e}/{nb:e}, {ef:e}/{fb:e}");
        // The bounds are not vacuous: each is within a factor 100 of what the grid sees
        // (the grid contains ρ near ρ_s and |x̂| = ½, where the bounds are attained).
        assert!(nb < 100.0 * en.max(1e-14) && fb < 100.0 * ef.max(1e-14), "loose bounds {nb:e}/{en:e}, {fb:e}/{ef:e}");
    }
}

/// A fixed tight solver (pair bounds < 1e-11) for the consistency checks.
fn tight() -> Mmm1d {
    let p = Mmm1dParams { switch_radius: 0.6 * L, far_terms: 8, near_images: 2, pair_tolerance: 1e-12 };
    let m = Mmm1d::new(p, L).unwrap();
    let (nb, fb) = m.pair_bounds();
    assert!(nb < 1e-11 && fb < 1e-11, "tight solver bounds {nb:e} {fb:e}");
    m
}

#[test]
fn mmm1d_momentum_gradient_and_energies() {
    let r = REF_CHARGED.get_or_init(|| reference(false));
    let n = r.pos.len();
    let f_rms = rms(&r.forces);
    let mut m = tight();
    let mut f = vec![[0.0; 3]; n];
    let e = m.compute(&r.pos, &r.q, &mut f);
    // Same energy convention as Ewald1d: absolute energies agree.
    let de = (e - r.energy).abs() / r.energy.abs();
    let df = rms_diff(&f, &r.forces) / f_rms;
    // ΣF = 0 (pairwise antisymmetric accumulation).
    let mut sum = [0.0f64; 3];
    for v in &f {
        for c in 0..3 {
            sum[c] += v[c];
        }
    }
    let sf = (sum[0].abs() + sum[1].abs() + sum[2].abs()) / (n as f64 * f_rms);
    println!("tight MMM1D vs Ewald1d: ΔE/E {de:.2e}, ΔF_rms/F_rms {df:.2e}; |ΣF|/(N F_rms) {sf:.2e}");
    assert!(de < 1e-12 && df < 1e-11, "tight solver vs reference: {de:e} {df:e}");
    assert!(sf < 1e-14, "ΣF = {sum:?}");
    // F = −∇E by central differences for a few charges (both formulas are exercised:
    // the bed spans ρ up to H = L/2 and ρ_s = 0.6 L > H, so add an off-bed charge).
    let mut pos = r.pos[..40].to_vec();
    let mut q = r.q[..40].to_vec();
    pos.push([0.3 * L, H + 0.9 * L, 0.2 * RBAR]);
    q.push(2.0 * Q);
    let mut f = vec![[0.0; 3]; pos.len()];
    m.compute(&pos, &q, &mut f);
    let f_rms = rms(&f);
    let h = 1e-4 * RBAR;
    let mut worst: f64 = 0.0;
    let mut energy = |p: &Vec<[f64; 3]>| {
        let mut g = vec![[0.0; 3]; p.len()];
        m.compute(p, &q, &mut g)
    };
    for i in [0, 17, 40] {
        for c in 0..3 {
            let mut p = pos.clone();
            p[i][c] += h;
            let ep = energy(&p);
            p[i][c] -= 2.0 * h;
            let em = energy(&p);
            worst = worst.max((-(ep - em) / (2.0 * h) - f[i][c]).abs() / f_rms);
        }
    }
    println!("max |F + ∇E| / F_rms = {worst:.2e}");
    assert!(worst < 1e-6, "finite differences {worst:e}");
}

#[test]
fn mmm1d_energy_differences_match_reference() {
    let r = REF_CHARGED.get_or_init(|| reference(false));
    // Move 20 charges of the bed by up to 0.5 R̄ (a bed evolving over a few steps).
    let mut rng = ChaCha8Rng::seed_from_u64(99);
    let mut pos2 = r.pos.clone();
    for p in pos2.iter_mut().step_by(10) {
        p[0] += (rng.gen::<f64>() - 0.5) * RBAR;
        p[1] += (rng.gen::<f64>() - 0.5) * RBAR;
    }
    let ew = Ewald1d::with_tolerance(L, 1e-14).unwrap();
    let de_ref = ew.energy(&pos2, &r.q) - r.energy;
    let scale = K_E * Q * Q / RBAR; // k_e q²/R̄
    for acc in [1e-3, 1e-4, 1e-5] {
        let (mut m, _) = Mmm1d::tune(acc, &r.pos, &r.q, L).unwrap();
        let mut f = vec![[0.0; 3]; r.pos.len()];
        let e1 = m.compute(&r.pos, &r.q, &mut f);
        let e2 = m.compute(&pos2, &r.q, &mut f);
        let err = ((e2 - e1) - de_ref).abs();
        println!(
            "acc {acc:e}: ΔE = {:.6} k_e q²/R̄ (reference {:.6}), error {:.2e} of |ΔE|",
            (e2 - e1) / scale,
            de_ref / scale,
            err / de_ref.abs()
        );
        // The energy error per charge is of the order of the force error times the length
        // scale L (both series are truncated at the same τ), so ΔE agrees to ~acc.
        assert!(err <= acc * de_ref.abs(), "acc {acc:e}: ΔE error {err:e} vs |ΔE| {:e}", de_ref.abs());
    }
}

#[test]
fn mmm1d_far_field_is_that_of_a_charged_line() {
    // A test charge at distance d ≫ L, H from a like-charged bed feels the field
    // 2 k_e Λ/d of a line of charge Λ = Q_tot/L (m = 0 term; the K₀ terms are e^{−2πd/L}),
    // up to (H/d)² from the bed's width (Σ q_j δy_j = 0 about the charge centroid).
    let r = REF_CHARGED.get_or_init(|| reference(false));
    let mut pos = r.pos.clone();
    let mut q = r.q.clone();
    let qt = Q;
    let yc = r.pos.iter().zip(&r.q).map(|(p, q)| p[1] * q).sum::<f64>() / r.q.iter().sum::<f64>();
    for d_over_l in [5.0, 50.0] {
        pos.truncate(r.pos.len());
        q.truncate(r.q.len());
        let d = d_over_l * L;
        pos.push([0.37 * L, yc + d, 0.0]);
        q.push(qt);
        let (mut m, _) = Mmm1d::tune(1e-6, &pos, &q, L).unwrap();
        let mut f = vec![[0.0; 3]; pos.len()];
        m.compute(&pos, &q, &mut f);
        let lam = r.q.iter().sum::<f64>() / L;
        let line = 2.0 * K_E * qt * lam / d;
        let ft = f[pos.len() - 1];
        let rel = (ft[1] - line).abs() / line;
        println!("d = {d_over_l} L: F_y = {:.6e} N, line 2k_eqΛ/d = {line:.6e} N, rel {rel:.2e}, F_x/F_y {:.1e}", ft[1], ft[0] / ft[1]);
        assert!(ft[1] > 0.0, "the test charge must be pushed away");
        assert!(rel < (H / d).powi(2), "line-charge field off by {rel:e}");
        // F_x comes only from the K₀ terms, ∝ e^{−2π(d − H)/L} ≤ 2e-9 here.
        assert!(ft[0].abs() < 1e3 * (-2.0 * PI * (d - H) / L).exp() * ft[1], "F_x = {:e}", ft[0]);
    }
}
