//! Coulomb forces on the Lees–Edwards (tilted) lattice a_1 = (L_x,0,0), a_2 = (0,L_y,0),
//! a_3 = (δ,0,L_z) (physics.md §5): the 3D Ewald reference against lattice-equivalent
//! descriptions and against an orthorhombic supercell, P3M against that reference at several
//! tilts and accuracies, and the continuity of the P3M forces across the tilt remap
//! δ = L_x/2 → −L_x/2.
//!
//! Charges: random non-overlapping points (minimum distance 0.7 of the mean spacing) with
//! charges ±q and a net charge, in SI units (grain-sized box, q ~ 1e-14 C).

use chargedem_core::electrostatics::cell::{lees_edwards_tilt, Cell};
use chargedem_core::electrostatics::ewald3d::Ewald3d;
use chargedem_core::electrostatics::p3m::{Geometry, P3m};
use chargedem_core::electrostatics::term::tune_lees_edwards;
use chargedem_core::electrostatics::tune::Accuracy;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const L: [f64; 3] = [3.0e-3, 2.5e-3, 4.0e-3];

/// `n` charges in the box `L` (positions in [0, L)), 60 % positive, |q| in [0.5, 1.5] × 1e-14 C.
fn charges(seed: u64, n: usize) -> (Vec<[f64; 3]>, Vec<f64>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let d = (L[0] * L[1] * L[2] / n as f64).cbrt();
    let mut pos: Vec<[f64; 3]> = Vec::new();
    while pos.len() < n {
        let p = [rng.gen::<f64>() * L[0], rng.gen::<f64>() * L[1], rng.gen::<f64>() * L[2]];
        // Orthorhombic minimum image: the tilt changes which image is nearest, but any image
        // closer than 0.7 d in one description is closer than ~d in the other.
        let close = pos.iter().any(|o| {
            let mut r2 = 0.0;
            for c in 0..3 {
                let x = p[c] - o[c];
                let x = x - L[c] * (x / L[c]).round();
                r2 += x * x;
            }
            r2 < (0.7 * d) * (0.7 * d)
        });
        if !close {
            pos.push(p);
        }
    }
    let q = (0..n).map(|i| (if i % 5 < 3 { 1.0 } else { -1.0 }) * (0.5 + rng.gen::<f64>()) * 1e-14).collect();
    (pos, q)
}

fn tilted(delta: f64) -> [[f64; 3]; 3] {
    [[L[0], 0.0, 0.0], [0.0, L[1], 0.0], [delta, 0.0, L[2]]]
}

fn ewald(cell: [[f64; 3]; 3], pos: &[[f64; 3]], q: &[f64]) -> (Vec<[f64; 3]>, f64) {
    let e = Ewald3d::with_tolerance(cell, 1e-13).unwrap();
    let mut f = vec![[0.0; 3]; pos.len()];
    let en = e.compute(pos, q, &mut f);
    (f, en)
}

fn rms(f: &[[f64; 3]]) -> f64 {
    (f.iter().map(|v| v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sum::<f64>() / f.len() as f64).sqrt()
}

/// rms |a − b| / rms |b|.
fn rel_err(a: &[[f64; 3]], b: &[[f64; 3]]) -> f64 {
    let d: Vec<[f64; 3]> = a.iter().zip(b).map(|(x, y)| [x[0] - y[0], x[1] - y[1], x[2] - y[2]]).collect();
    rms(&d) / rms(b)
}

#[test]
fn lees_edwards_cell_at_zero_tilt_is_the_orthorhombic_cell() {
    assert_eq!(Cell::lees_edwards(L[0], L[1], L[2], 0.0).unwrap(), Cell::orthorhombic(L).unwrap());
    // A whole period of offset is the same lattice, and the constructor remaps it to δ = 0.
    assert_eq!(Cell::lees_edwards(L[0], L[1], L[2], 3.0 * L[0]).unwrap(), Cell::orthorhombic(L).unwrap());
}

#[test]
fn ewald3d_tilted_cell_is_lattice_equivalent() {
    let (pos, q) = charges(1, 40);
    // δ = 0 against δ = ±L_x (a different, skewed description of the same lattice) and
    // δ = 0.17 L_x against δ = 1.17 L_x and −0.83 L_x: the truncated sums use other images
    // and k-vectors, so they agree to the truncation, ≈ 1e-12.
    for &(d0, shifts) in &[(0.0, [1.0, -1.0]), (0.17, [1.0, -1.0]), (-0.41, [1.0, 2.0])] {
        let (f0, e0) = ewald(tilted(d0 * L[0]), &pos, &q);
        for &s in &shifts {
            let (f1, e1) = ewald(tilted((d0 + s) * L[0]), &pos, &q);
            let ef = rel_err(&f1, &f0);
            let ee = ((e1 - e0) / e0).abs();
            println!("Ewald3d δ/L_x = {d0} vs {}: force {ef:.2e}, energy {ee:.2e}", d0 + s);
            assert!(ef < 1e-10 && ee < 1e-10, "δ/L_x = {d0} vs {}: force {ef:e}, energy {ee:e}", d0 + s);
        }
    }
}

#[test]
fn ewald3d_rational_tilt_equals_orthorhombic_supercell() {
    // With δ = L_x/k the lattice contains the orthorhombic one L_x × L_y × k L_z, with the k
    // copies r + j a_3 (j = 0 … k−1) as basis: same forces, k times the energy (the
    // background term scales the same way, Q → kQ, V → kV). An oracle independent of the
    // tilted code paths (the orthorhombic sum is the one of the Madelung test).
    let (pos, q) = charges(2, 30);
    for k in [2usize, 3] {
        let delta = L[0] / k as f64;
        let (ft, et) = ewald(tilted(delta), &pos, &q);
        let mut pos_s = Vec::new();
        let mut q_s = Vec::new();
        for j in 0..k {
            for (p, &qi) in pos.iter().zip(&q) {
                pos_s.push([p[0] + j as f64 * delta, p[1], p[2] + j as f64 * L[2]]);
                q_s.push(qi);
            }
        }
        let (fs, es) = ewald([[L[0], 0.0, 0.0], [0.0, L[1], 0.0], [0.0, 0.0, k as f64 * L[2]]], &pos_s, &q_s);
        let ef = rel_err(&ft, &fs[..pos.len()]);
        let ee = ((k as f64 * et - es) / es).abs();
        println!("Ewald3d δ = L_x/{k} vs supercell: force {ef:.2e}, energy {ee:.2e}");
        assert!(ef < 1e-10 && ee < 1e-10, "k = {k}: force {ef:e}, energy {ee:e}");
    }
}

#[test]
fn p3m_on_tilted_cells_matches_tilted_ewald() {
    let (pos, q) = charges(3, 300);
    for acc in [1e-4, 1e-5] {
        let rep = tune_lees_edwards(Accuracy::Relative(acc), &pos, &q, L).unwrap();
        let mut p3m = P3m::new(rep.params, Geometry::Periodic { cell: tilted(0.0) }).unwrap();
        for frac in [0.0, 0.17, -0.41, 0.5 - 1e-9] {
            let cell = Cell::lees_edwards(L[0], L[1], L[2], frac * L[0]).unwrap();
            let (fe, ee) = ewald(cell.a, &pos, &q);
            p3m.set_cell(cell.a).unwrap();
            let mut f = vec![[0.0; 3]; pos.len()];
            let e = p3m.try_compute(&pos, &q, &mut f).unwrap();
            let ef = rel_err(&f, &fe);
            let en = ((e - ee) / ee).abs();
            println!(
                "P3M acc {acc:.0e} (mesh {:?}, p {}, r_c {:.3e}) δ/L_x = {frac}: rms force error {ef:.2e}, energy {en:.2e}",
                rep.params.mesh, rep.params.order, rep.params.r_cut
            );
            assert!(ef <= acc, "accuracy {acc:e} at δ/L_x = {frac}: rms relative force error {ef:e}");
            // The influence functions depend on the cell only: a solver built for this cell
            // gives the same bits (checkpoint continuations rely on it).
            let mut fresh = P3m::new(rep.params, Geometry::Periodic { cell: cell.a }).unwrap();
            let mut g = vec![[0.0; 3]; pos.len()];
            let e2 = fresh.try_compute(&pos, &q, &mut g).unwrap();
            assert_eq!(e.to_bits(), e2.to_bits());
            assert!(f.iter().flatten().zip(g.iter().flatten()).all(|(a, b)| a.to_bits() == b.to_bits()));
        }
    }
}

#[test]
fn p3m_forces_are_continuous_across_the_tilt_remap() {
    // As the offset passes L_x/2 the cell flips from δ ≈ L_x/2 to δ ≈ −L_x/2: same lattice,
    // another mesh, so the forces jump by at most the discretisation error.
    let (pos, q) = charges(4, 300);
    let acc = 1e-4;
    let rep = tune_lees_edwards(Accuracy::Relative(acc), &pos, &q, L).unwrap();
    let mut p3m = P3m::new(rep.params, Geometry::Periodic { cell: tilted(0.0) }).unwrap();
    let eps = 1e-9 * L[0];
    let mut out = Vec::new();
    for off in [0.5 * L[0] - eps, 0.5 * L[0] + eps] {
        let cell = Cell::lees_edwards(L[0], L[1], L[2], off).unwrap();
        p3m.set_cell(cell.a).unwrap();
        let mut f = vec![[0.0; 3]; pos.len()];
        let e = p3m.try_compute(&pos, &q, &mut f).unwrap();
        out.push((cell.a[2][0], f, e, ewald(cell.a, &pos, &q)));
    }
    assert!(out[0].0 > 0.49 * L[0] && out[1].0 < -0.49 * L[0], "the remap happened: {} → {}", out[0].0, out[1].0);
    assert!((lees_edwards_tilt(0.5 * L[0] + eps, L[0]) + 0.5 * L[0] - eps).abs() < 1e-15);
    let jump = rel_err(&out[1].1, &out[0].1);
    let jump_e = ((out[1].2 - out[0].2) / out[0].2).abs();
    let ref_jump = rel_err(&out[1].3 .0, &out[0].3 .0);
    println!("remap at δ = L_x/2: P3M force jump {jump:.2e} (energy {jump_e:.2e}), Ewald {ref_jump:.2e}, accuracy {acc:.0e}");
    assert!(jump <= acc, "force jump {jump:e} across the remap exceeds the accuracy {acc:e}");
    assert!(ref_jump < 1e-8, "Ewald reference jump {ref_jump:e}");
}

