//! Slab (2D-periodic, charged) electrostatics: P3M with the Ballenegger–Arnold–Cerdà
//! correction against the exact 2D Ewald sum, invariances, mean field and a charged sheet.
//!
//! The bed of physics.md §4: box 20R̄ × 20R̄, R̄ = 0.5 mm, slab height ≈ 19R̄, charges +q or
//! +2q with q = 0.05 pC, random positions at least 1.2R̄ apart (fixed seeds).

use chargedem_core::electrostatics::ewald2d::Ewald2d;
use chargedem_core::electrostatics::p3m::{Differentiation, Geometry, P3m, P3mParams, Precision};
use chargedem_core::electrostatics::tune::{mesh_precision, SINGLE_PRECISION_MIN_RELATIVE, predicted_error, tune, Accuracy};
use chargedem_core::units::EPSILON_0;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::sync::OnceLock;

const RBAR: f64 = 5e-4;
const Q: f64 = 5e-14;
const L: f64 = 20.0 * RBAR;

/// Random slab: `n` charges +q/+2q in [0, L)² × [0, h), pairwise ≥ `dmin` apart (x, y periodic).
fn random_slab(n: usize, h: f64, dmin: f64, seed: u64) -> (Vec<[f64; 3]>, Vec<f64>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut pos: Vec<[f64; 3]> = Vec::with_capacity(n);
    while pos.len() < n {
        let p = [rng.gen::<f64>() * L, rng.gen::<f64>() * L, rng.gen::<f64>() * h];
        let ok = pos.iter().all(|o| {
            let dx = (p[0] - o[0]) - L * ((p[0] - o[0]) / L).round();
            let dy = (p[1] - o[1]) - L * ((p[1] - o[1]) / L).round();
            let dz = p[2] - o[2];
            dx * dx + dy * dy + dz * dz >= dmin * dmin
        });
        if ok {
            pos.push(p);
        }
    }
    let q = (0..n).map(|_| if rng.gen::<bool>() { 2.0 * Q } else { Q }).collect();
    (pos, q)
}

fn rms(f: &[[f64; 3]]) -> f64 {
    (f.iter().map(|v| v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sum::<f64>() / f.len() as f64).sqrt()
}

fn rms_diff(a: &[[f64; 3]], b: &[[f64; 3]]) -> f64 {
    let d: Vec<[f64; 3]> = a.iter().zip(b).map(|(x, y)| [x[0] - y[0], x[1] - y[1], x[2] - y[2]]).collect();
    rms(&d)
}

struct Reference {
    pos: Vec<[f64; 3]>,
    q: Vec<f64>,
    forces: Vec<[f64; 3]>,
    energy: f64,
}

/// Ewald2d reference for `n` charges of the bed (density of the 1000-grain bed).
fn reference(n: usize) -> Reference {
    let h = 19.0 * RBAR * n as f64 / 1000.0;
    let (pos, q) = random_slab(n, h, 1.2 * RBAR, 7);
    let ew = Ewald2d::with_tolerance(L, L, 1e-13).unwrap();
    let mut forces = vec![[0.0; 3]; n];
    let t = std::time::Instant::now();
    let energy = ew.compute(&pos, &q, &mut forces);
    println!("Ewald2d reference N={n}: {} k-vectors, {:.2} s", ew.num_kvectors(), t.elapsed().as_secs_f64());
    Reference { pos, q, forces, energy }
}

static REF300: OnceLock<Reference> = OnceLock::new();
static REF1000: OnceLock<Reference> = OnceLock::new();

fn check_tuned_accuracy(r: &Reference) {
    let geom = Geometry::slab(L, L);
    let f_rms = rms(&r.forces);
    for rel in [1e-3, 1e-4, 1e-5] {
        let rep = tune(Accuracy::Relative(rel), &r.pos, &r.q, &geom).unwrap();
        let mut p3m = P3m::new(rep.params, rep.geometry).unwrap();
        let mut f = vec![[0.0; 3]; r.pos.len()];
        p3m.compute(&r.pos, &r.q, &mut f);
        let err = rms_diff(&f, &r.forces);
        println!(
            "rel {rel:e}: params {:?} lz/H {:.2}; measured {:.3e} N ({:.3e} rel), predicted {:.3e} N ({:.3e} rel), ratio pred/meas {:.2}",
            rep.params,
            p3m.lz().unwrap() / (19.0 * RBAR * r.pos.len() as f64 / 1000.0),
            err,
            err / f_rms,
            rep.predicted_rms_error_newton,
            rep.predicted_relative,
            rep.predicted_rms_error_newton / err
        );
        assert!((rep.rms_force_newton / f_rms - 1.0).abs() < 1e-2);
        assert!(err <= rel * f_rms, "measured {err:e} above the requested {:e}", rel * f_rms);
        let ratio = rep.predicted_rms_error_newton / err;
        assert!(ratio > 0.5 && ratio < 2.0, "a-priori estimate off by {ratio}");
        // The other differentiation on the same setting: within the target too, and its own
        // estimate (Deserno–Holm for ik, the aliasing sums for ad) within 2×.
        let mut other = rep.params;
        other.differentiation = match rep.params.differentiation {
            Differentiation::Ik => Differentiation::Analytical,
            Differentiation::Analytical => Differentiation::Ik,
        };
        let mut p3m = P3m::new(other, rep.geometry).unwrap();
        p3m.compute(&r.pos, &r.q, &mut f);
        let err_other = rms_diff(&f, &r.forces);
        let pred_other = (predicted_error(&other, &r.pos, &r.q, &rep.geometry).unwrap().powi(2) + rep.predicted_gap_newton.powi(2)).sqrt();
        println!("  {}: measured {:.3e} rel, predicted {:.3e} rel", other.differentiation.name(), err_other / f_rms, pred_other / f_rms);
        let ratio = pred_other / err_other;
        assert!(ratio > 0.5 && ratio < 2.0, "{}: a-priori estimate off by {ratio}", other.differentiation.name());
        if other.differentiation == Differentiation::Ik {
            assert!(err_other <= rel * f_rms, "ik on the tuned setting: {err_other:e} above {:e}", rel * f_rms);
        }
    }
}

#[test]
fn p3m_tuned_matches_ewald2d_n300() {
    check_tuned_accuracy(REF300.get_or_init(|| reference(300)));
}

#[test]
fn p3m_tuned_matches_ewald2d_n1000() {
    check_tuned_accuracy(REF1000.get_or_init(|| reference(1000)));
}

/// The tuner's mesh precision: `f32` from a relative target of 1e-5 up with analytical
/// differentiation, `f64` below and with ik. On the
/// tuned settings the `f32` mesh moves the forces from those of the `f64` mesh by less than
/// a twentieth of the smallest target it is used for (rms over the charges, relative to the
/// rms force: added in quadrature to an error at that target, +0.13 % at most), the energy by
/// less than 1e-6 of itself, and both meet the target against the 2D Ewald sum.
#[test]
fn single_precision_mesh_rounds_far_below_the_target() {
    let r = REF1000.get_or_init(|| reference(1000));
    let geom = Geometry::slab(L, L);
    let f_rms = rms(&r.forces);
    let ad = Differentiation::Analytical;
    assert_eq!(mesh_precision(1e-4, ad), Precision::Single);
    assert_eq!(mesh_precision(SINGLE_PRECISION_MIN_RELATIVE, ad), Precision::Single);
    assert_eq!(mesh_precision(0.99 * SINGLE_PRECISION_MIN_RELATIVE, ad), Precision::Double);
    // ik conserves momentum only to the mesh's rounding: it stays in f64.
    assert_eq!(mesh_precision(1e-3, Differentiation::Ik), Precision::Double);
    for rel in [1e-4, 1e-5] {
        let rep = tune(Accuracy::Relative(rel), &r.pos, &r.q, &geom).unwrap();
        assert_eq!(rep.params.differentiation, Differentiation::Analytical, "target {rel:e}");
        assert_eq!(rep.params.precision, Precision::Single, "target {rel:e}");
        let mut double = rep.params;
        double.precision = Precision::Double;
        let (mut fs, mut fd) = (vec![[0.0; 3]; r.pos.len()], vec![[0.0; 3]; r.pos.len()]);
        let es = P3m::new(rep.params, rep.geometry).unwrap().compute(&r.pos, &r.q, &mut fs);
        let ed = P3m::new(double, rep.geometry).unwrap().compute(&r.pos, &r.q, &mut fd);
        let (err_s, err_d, apart) = (rms_diff(&fs, &r.forces) / f_rms, rms_diff(&fd, &r.forces) / f_rms, rms_diff(&fs, &fd) / f_rms);
        println!("target {rel:e} {:?}: error f32 {err_s:.4e}, f64 {err_d:.4e}; f32 − f64 {apart:.2e}; energy {:.2e}", rep.params, (es - ed) / ed.abs());
        assert!(apart < SINGLE_PRECISION_MIN_RELATIVE / 20.0, "f32 moved the forces by {apart:e} of the rms force");
        assert!(((es - ed) / ed).abs() < 1e-6, "energy {es} against {ed}");
        assert!(err_s <= rel && err_d <= rel);
    }
    let tight = tune(Accuracy::Relative(1e-6), &r.pos, &r.q, &geom).unwrap();
    assert_eq!(tight.params.precision, Precision::Double);
}

#[test]
fn production_setting_accuracy_n1000() {
    let r = REF1000.get_or_init(|| reference(1000));
    let params = P3mParams { alpha: 0.5 / RBAR, r_cut: 5.0 * RBAR, mesh: [20, 20, 48], order: 5, differentiation: Differentiation::Ik, precision: Precision::Double };
    let mut p3m = P3m::new(params, Geometry::slab(L, L)).unwrap();
    let mut f = vec![[0.0; 3]; r.pos.len()];
    let e = p3m.compute(&r.pos, &r.q, &mut f);
    let err = rms_diff(&f, &r.forces) / rms(&r.forces);
    println!("production: rel rms error {err:.3e}, E_p3m - E_2d = {:.3e} J ({:.2e} rel)", e - r.energy, (e - r.energy) / r.energy.abs());
    assert!(err < 1.5e-4);
}

/// Sum of the forces on a slab and the spread of an energy under changes that must not
/// matter: α, L_z, a rigid z-shift, lateral wrapping (the reference is Ewald2d).
#[test]
fn p3m_invariances_and_momentum() {
    let n = 400;
    let (pos, q) = random_slab(n, 19.0 * RBAR * 0.4, 1.2 * RBAR, 11);
    let ew = Ewald2d::with_tolerance(L, L, 1e-13).unwrap();
    let mut f_ref = vec![[0.0; 3]; n];
    let e_ref = ew.compute(&pos, &q, &mut f_ref);
    let f_rms = rms(&f_ref);
    let sum: [f64; 3] = f_ref.iter().fold([0.0; 3], |a, f| [a[0] + f[0], a[1] + f[1], a[2] + f[2]]);
    assert!(sum.iter().all(|c| c.abs() < 1e-11 * f_rms * n as f64), "Ewald2d ΣF = {sum:?}");
    let mut energies = Vec::new();
    let hw = 19.0 * RBAR * 0.4;
    // Thin slab (H = 0.38 L). Without the image correction the gap had to be ≥ 2 L for 1e-6
    // (the bare image error decays as e^{−2πg/L}: 1.2 % at g = 0.7 L); with it, 0.7 L holds
    // the stencils and 5/α and gives the same energy and forces.
    let settings = [(0.6, 2.2, 0.0), (0.75, 2.2, 0.0), (0.6, 3.0, 0.0), (0.6, 2.2, 3.7e-3), (0.6, 2.2, -11.0e-3), (0.6, 0.7, 0.0), (0.75, 0.7, 2.1e-3)];
    for (diff, (alpha, gap, shift)) in [Differentiation::Ik, Differentiation::Analytical].into_iter().flat_map(|d| settings.map(|s| (d, s))) {
        let lz = hw + gap * L;
        let params = P3mParams { alpha: alpha / RBAR, r_cut: 7.0 * RBAR, mesh: [40, 40, (40.0 * lz / L) as usize / 2 * 2 + 2], order: 7, differentiation: diff, precision: Precision::Double };
        let geom = Geometry::Slab { lx: L, ly: L, lz: Some(lz) };
        let mut p3m = P3m::new(params, geom).unwrap();
        let shifted: Vec<[f64; 3]> = pos.iter().map(|p| [p[0], p[1], p[2] + shift]).collect();
        let mut f = vec![[0.0; 3]; n];
        let e = p3m.compute(&shifted, &q, &mut f);
        let err = rms_diff(&f, &f_ref) / f_rms;
        let sum: [f64; 3] = f.iter().fold([0.0; 3], |a, f| [a[0] + f[0], a[1] + f[1], a[2] + f[2]]);
        let sum_n = (sum[0].powi(2) + sum[1].powi(2) + sum[2].powi(2)).sqrt() / f_rms;
        println!("{} alpha {alpha} gap {gap} L shift {shift}: E - E_2d = {:.3e} (rel {:.2e}), force err {err:.2e}, |ΣF|/F_rms {sum_n:.2e}", diff.name(), e - e_ref, (e - e_ref) / e_ref.abs());
        assert!(err < 1e-5, "force error {err:e}");
        assert!(sum_n < 1e-4, "|ΣF| = {sum_n:e} F_rms");
        energies.push(e);
    }
    let spread = energies.iter().cloned().fold(f64::MIN, f64::max) - energies.iter().cloned().fold(f64::MAX, f64::min);
    println!("energy spread {:.3e} J ({:.2e} of |E_2D|)", spread, spread / e_ref.abs());
    assert!(spread < 1e-6 * e_ref.abs());
    assert!(energies.iter().all(|e| (e - e_ref).abs() < 1e-6 * e_ref.abs()));
}

/// Energy differences between two configurations agree between P3M and Ewald2d; forces are
/// minus the finite-difference gradient of the energy (Ewald2d exactly, P3M to its accuracy).
#[test]
fn forces_are_minus_energy_gradient() {
    let n = 150;
    let (pos, q) = random_slab(n, 19.0 * RBAR * 0.15, 1.2 * RBAR, 5);
    let ew = Ewald2d::with_tolerance(L, L, 1e-14).unwrap();
    let params = P3mParams { alpha: 0.6 / RBAR, r_cut: 7.0 * RBAR, mesh: [40, 40, 80], order: 7, differentiation: Differentiation::Ik, precision: Precision::Double };
    let mut p3m = P3m::new(params, Geometry::Slab { lx: L, ly: L, lz: Some(2.0 * L) }).unwrap();
    let mut fe = vec![[0.0; 3]; n];
    let mut fp = vec![[0.0; 3]; n];
    ew.compute(&pos, &q, &mut fe);
    p3m.compute(&pos, &q, &mut fp);
    let f_rms = rms(&fe);
    let h = 1e-4 * RBAR;
    for &i in &[0usize, 17, 99] {
        for c in 0..3 {
            let mut pp = pos.clone();
            pp[i][c] += h;
            let ep = (ew.energy(&pp, &q), p3m.compute(&pp, &q, &mut vec![[0.0; 3]; n]));
            pp[i][c] -= 2.0 * h;
            let em = (ew.energy(&pp, &q), p3m.compute(&pp, &q, &mut vec![[0.0; 3]; n]));
            let g_ew = -(ep.0 - em.0) / (2.0 * h);
            let g_p3m = -(ep.1 - em.1) / (2.0 * h);
            println!("i={i} c={c}: Ewald2d F {:.6e} FD {:.6e} | P3M F {:.6e} FD {:.6e}", fe[i][c], g_ew, fp[i][c], g_p3m);
            assert!((g_ew - fe[i][c]).abs() < 1e-6 * f_rms, "Ewald2d FD mismatch");
            assert!((g_p3m - fp[i][c]).abs() < 1e-4 * f_rms, "P3M FD mismatch");
        }
    }
}

/// A square-lattice sheet of charges acts on a distant test charge with E = σ/(2ε0).
#[test]
fn square_sheet_field() {
    let m = 10;
    let a = L / m as f64;
    let mut pos = Vec::new();
    let mut q = Vec::new();
    for i in 0..m {
        for j in 0..m {
            pos.push([(i as f64 + 0.5) * a, (j as f64 + 0.5) * a, 1.0e-3]);
            q.push(Q);
        }
    }
    let sigma = m as f64 * m as f64 * Q / (L * L);
    let qt = 2.0 * Q;
    for &(x, y, dz) in &[(0.31 * L, 0.72 * L, 4.0 * a), (0.5 * L, 0.5 * L, -3.0 * a)] {
        let mut pp = pos.clone();
        pp.push([x, y, 1.0e-3 + dz]);
        let mut qq = q.clone();
        qq.push(qt);
        let expect = qt * sigma / (2.0 * EPSILON_0) * dz.signum();
        let ew = Ewald2d::with_tolerance(L, L, 1e-13).unwrap();
        let mut f = vec![[0.0; 3]; pp.len()];
        ew.compute(&pp, &qq, &mut f);
        let t = f[pp.len() - 1];
        println!("Ewald2d: F_z {:.9e} expected {:.9e} (rel {:.1e}), lateral {:.1e}", t[2], expect, (t[2] - expect) / expect, t[0].hypot(t[1]) / expect.abs());
        let tol = 10.0 * (-2.0 * std::f64::consts::PI * dz.abs() / a).exp();
        assert!(((t[2] - expect) / expect).abs() < tol);
        assert!(t[0].hypot(t[1]) < 1e-9 * expect.abs());
        let rep = tune(Accuracy::Relative(1e-5), &pp, &qq, &Geometry::slab(L, L)).unwrap();
        let mut p3m = P3m::new(rep.params, rep.geometry).unwrap();
        p3m.compute(&pp, &qq, &mut f);
        let t = f[pp.len() - 1];
        println!("P3M {:?}: F_z rel error {:.1e}", rep.params, (t[2] - expect) / expect);
        assert!(((t[2] - expect) / expect).abs() < 1e-4);
    }
}

/// Layers of square lattices (spacing a, 2a apart in z, random lateral offsets, charge q
/// or 2q per layer): the exact force on every charge is the mean field
/// (q_i/2ε0A) Σ_j q_j sign(z_i − z_j) up to e^{−4π} ≈ 3e-6, with no lateral part.
#[test]
fn layered_slab_mean_field() {
    let m = 10;
    let a = L / m as f64;
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut pos = Vec::new();
    let mut q = Vec::new();
    for layer in 0..5 {
        let (ox, oy) = (rng.gen::<f64>() * a, rng.gen::<f64>() * a);
        let ql = if layer % 2 == 0 { 2.0 * Q } else { Q };
        for i in 0..m {
            for j in 0..m {
                pos.push([ox + i as f64 * a, oy + j as f64 * a, layer as f64 * 2.0 * a]);
                q.push(ql);
            }
        }
    }
    let n = pos.len();
    let area = L * L;
    let mf: Vec<[f64; 3]> = (0..n)
        .map(|i| {
            let s: f64 = (0..n).map(|j| q[j] * (pos[i][2] - pos[j][2]).signum() * if (pos[i][2] - pos[j][2]).abs() > 1e-12 { 1.0 } else { 0.0 }).sum();
            [0.0, 0.0, q[i] * s / (2.0 * EPSILON_0 * area)]
        })
        .collect();
    let f_rms = rms(&mf);
    let ew = Ewald2d::with_tolerance(L, L, 1e-13).unwrap();
    let mut f = vec![[0.0; 3]; n];
    ew.compute(&pos, &q, &mut f);
    let e_ew = rms_diff(&f, &mf) / f_rms;
    println!("Ewald2d vs mean field: {e_ew:.2e}");
    assert!(e_ew < 2e-5);
    for rel in [1e-3, 1e-4] {
        let rep = tune(Accuracy::Relative(rel), &pos, &q, &Geometry::slab(L, L)).unwrap();
        let mut p3m = P3m::new(rep.params, rep.geometry).unwrap();
        p3m.compute(&pos, &q, &mut f);
        let e = rms_diff(&f, &mf) / f_rms;
        println!("P3M at {rel:e} {:?}: vs mean field {e:.2e}", rep.params);
        // A lattice is not a random arrangement: its mesh errors are correlated and the
        // statistical estimate can be exceeded slightly.
        assert!(e <= 1.5 * rel);
    }
}

/// Binned F_z/q_i of a uniform random slab follows the mean-field profile.
#[test]
fn random_slab_binned_mean_field() {
    let r = REF1000.get_or_init(|| reference(1000));
    let n = r.pos.len();
    let rep = tune(Accuracy::Relative(1e-4), &r.pos, &r.q, &Geometry::slab(L, L)).unwrap();
    let mut p3m = P3m::new(rep.params, rep.geometry).unwrap();
    let mut f = vec![[0.0; 3]; n];
    p3m.compute(&r.pos, &r.q, &mut f);
    let area = L * L;
    let zmin = r.pos.iter().map(|p| p[2]).fold(f64::MAX, f64::min);
    let zmax = r.pos.iter().map(|p| p[2]).fold(f64::MIN, f64::max);
    let nb = 10;
    let mut acc = vec![(0.0, 0.0, 0.0, 0usize); nb];
    for i in 0..n {
        let s: f64 = (0..n).filter(|&j| j != i).map(|j| r.q[j] * (r.pos[i][2] - r.pos[j][2]).signum()).sum();
        let emf = s / (2.0 * EPSILON_0 * area);
        let b = (((r.pos[i][2] - zmin) / (zmax - zmin) * nb as f64) as usize).min(nb - 1);
        acc[b].0 += f[i][2] / r.q[i];
        acc[b].1 += emf;
        acc[b].2 += r.forces[i][2] / r.q[i];
        acc[b].3 += 1;
    }
    let e_wall = r.q.iter().sum::<f64>() / (2.0 * EPSILON_0 * area);
    for (b, &(fz, mf, fref, c)) in acc.iter().enumerate() {
        let (fz, mf, fref) = (fz / c as f64, mf / c as f64, fref / c as f64);
        println!("slice {b}: <F_z/q> P3M {fz:.5e} Ewald2d {fref:.5e} mean field {mf:.5e} V/m ({:+.2e} of E_wall)", (fz - mf) / e_wall);
        // Discreteness (the correlation hole) shifts the binned field by a few % of E_wall/10.
        assert!((fz - mf).abs() < 0.02 * e_wall, "slice {b}");
        assert!((fz - fref).abs() < 1e-4 * e_wall, "slice {b}");
    }
}

/// Lateral wrapping, determinism, and the behaviour when the slab outgrows the box.
#[test]
fn wrapping_determinism_and_refit() {
    let n = 200;
    let (pos, q) = random_slab(n, 19.0 * RBAR, 1.2 * RBAR, 9);
    let params = P3mParams { alpha: 0.5 / RBAR, r_cut: 5.0 * RBAR, mesh: [20, 20, 32], order: 5, differentiation: Differentiation::Ik, precision: Precision::Double };
    let mut p3m = P3m::new(params, Geometry::slab(L, L)).unwrap();
    let mut f1 = vec![[0.0; 3]; n];
    let mut f2 = vec![[0.0; 3]; n];
    let e1 = p3m.compute(&pos, &q, &mut f1);
    let e2 = p3m.compute(&pos, &q, &mut f2);
    assert_eq!(e1.to_bits(), e2.to_bits());
    assert!(f1.iter().zip(&f2).all(|(a, b)| a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())));
    // Some particles a few % outside [0, L).
    let moved: Vec<[f64; 3]> = pos.iter().enumerate().map(|(i, p)| match i % 4 {
        0 => [p[0] + L, p[1], p[2]],
        1 => [p[0] - L, p[1] + L, p[2]],
        _ => *p,
    }).collect();
    let e3 = p3m.compute(&moved, &q, &mut f2);
    assert!(((e3 - e1) / e1).abs() < 1e-12);
    assert!(rms_diff(&f1, &f2) < 1e-12 * rms(&f1));
    // Grow the slab by 20 %: try_compute refuses, compute sets the box up again.
    let lz0 = p3m.lz().unwrap();
    let grown: Vec<[f64; 3]> = pos.iter().map(|p| [p[0], p[1], 1.2 * p[2]]).collect();
    assert!(p3m.try_compute(&grown, &q, &mut f2).is_err());
    p3m.compute(&grown, &q, &mut f2);
    // The box grows with the slab; its vacuum gap stays (it depends on α, p and h_z only).
    let extent = |p: &[[f64; 3]]| p.iter().map(|x| x[2]).fold(f64::MIN, f64::max) - p.iter().map(|x| x[2]).fold(f64::MAX, f64::min);
    let growth = extent(&grown) - extent(&pos);
    assert!(p3m.lz().unwrap() - lz0 >= growth, "L_z {lz0:e} -> {:e} m for a slab grown by {growth:e} m", p3m.lz().unwrap());
    let ew = Ewald2d::with_tolerance(L, L, 1e-12).unwrap();
    let mut fr = vec![[0.0; 3]; n];
    ew.compute(&grown, &q, &mut fr);
    assert!(rms_diff(&f2, &fr) < 3e-4 * rms(&fr));
}

/// Ewald2d: energy and forces independent of α (including the i = j terms).
#[test]
fn ewald2d_alpha_independent() {
    let n = 80;
    let (pos, q) = random_slab(n, 19.0 * RBAR * 0.08, 1.2 * RBAR, 2);
    let mut res = Vec::new();
    for (alpha, rc) in [(0.3, 20.0), (0.5, 12.0), (0.9, 7.0)] {
        let ew = Ewald2d::new(L, L, alpha / RBAR, rc * RBAR, 2.0 * alpha / RBAR * 5.8).unwrap();
        let mut f = vec![[0.0; 3]; n];
        let e = ew.compute(&pos, &q, &mut f);
        res.push((e, f));
    }
    for k in 1..res.len() {
        let de = (res[k].0 - res[0].0) / res[0].0;
        let df = rms_diff(&res[k].1, &res[0].1) / rms(&res[0].1);
        println!("alpha set {k}: dE/E {de:.2e}, dF {df:.2e}");
        assert!(de.abs() < 1e-11 && df < 1e-11);
    }
}

/// A thin, wide slab (L = 40 mm, H = 3 mm: the box of the gap rule is 5 H high), where the
/// k-space estimates, evaluated in the box itself, fell 2.2× below the measured error and the
/// tuned setting missed the target (1.28e-3 at 1e-3). Tuned at 1e-3 and 1e-4: within the
/// target, and the estimate within 2× of the measured error.
#[test]
fn thin_wide_slab_meets_the_target() {
    let (lw, h, n) = (40e-3, 3e-3, 800);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let pos: Vec<[f64; 3]> = (0..n).map(|_| [rng.gen::<f64>() * lw, rng.gen::<f64>() * lw, rng.gen::<f64>() * h]).collect();
    let q: Vec<f64> = (0..n).map(|_| if rng.gen::<bool>() { 2.0 * Q } else { Q }).collect();
    let ew = Ewald2d::with_tolerance(lw, lw, 1e-12).unwrap();
    let mut f_ref = vec![[0.0; 3]; n];
    ew.compute(&pos, &q, &mut f_ref);
    let f_rms = rms(&f_ref);
    for rel in [1e-3, 1e-4] {
        let rep = tune(Accuracy::Relative(rel), &pos, &q, &Geometry::slab(lw, lw)).unwrap();
        let mut p3m = P3m::new(rep.params, rep.geometry).unwrap();
        let mut f = vec![[0.0; 3]; n];
        p3m.compute(&pos, &q, &mut f);
        let err = rms_diff(&f, &f_ref) / f_rms;
        let ratio = rep.predicted_relative / err;
        println!("thin wide slab, rel {rel:e}: {:?}, L_z/H {:.2}: measured {err:.3e}, predicted {:.3e} (ratio {ratio:.2})", rep.params, p3m.lz().unwrap() / h, rep.predicted_relative);
        assert!(err <= rel, "measured {err:e} above the requested {rel:e}");
        assert!(ratio > 0.5 && ratio < 2.0, "a-priori estimate off by {ratio}");
    }
}
