//! NaCl Madelung constant in the fully periodic mode: E = −(N/2) M k_e q²/a for the
//! conventional cubic cell (side 2a, 8 ions, a the nearest-neighbour distance),
//! M = 1.747564594633. Checked with the plain 3D Ewald reference and with tight P3M.

use chargedem_core::electrostatics::ewald3d::Ewald3d;
use chargedem_core::electrostatics::p3m::{Geometry, P3m, P3mParams};
use chargedem_core::units::K_E;

const MADELUNG_NACL: f64 = 1.747564594633;

fn nacl(a: f64, q: f64, origin: [f64; 3]) -> (Vec<[f64; 3]>, Vec<f64>) {
    let mut pos = Vec::new();
    let mut ch = Vec::new();
    for i in 0..2 {
        for j in 0..2 {
            for k in 0..2 {
                pos.push([origin[0] + a * i as f64, origin[1] + a * j as f64, origin[2] + a * k as f64]);
                ch.push(if (i + j + k) % 2 == 0 { q } else { -q });
            }
        }
    }
    (pos, ch)
}

fn madelung_from(e: f64, n: usize, a: f64, q: f64) -> f64 {
    -e / (0.5 * n as f64 * K_E * q * q / a)
}

#[test]
fn madelung_ewald3d() {
    let (a, q) = (2.5e-4, 3e-14);
    let (pos, ch) = nacl(a, q, [0.1 * a, 0.37 * a, 0.05 * a]);
    let l = 2.0 * a;
    let ew = Ewald3d::with_tolerance([[l, 0.0, 0.0], [0.0, l, 0.0], [0.0, 0.0, l]], 1e-15).unwrap();
    let mut f = vec![[0.0; 3]; 8];
    let e = ew.compute(&pos, &ch, &mut f);
    let m = madelung_from(e, 8, a, q);
    println!("Ewald3d Madelung {m:.15} error {:.2e}", (m - MADELUNG_NACL).abs());
    assert!((m - MADELUNG_NACL).abs() < 1e-10, "M = {m}");
    // Every ion sits at a centre of symmetry: zero force.
    let fscale = K_E * q * q / (a * a);
    for fi in &f {
        assert!(fi.iter().all(|c| c.abs() < 1e-10 * fscale), "{fi:?}");
    }
}

#[test]
fn madelung_p3m_tight() {
    let (a, q) = (2.5e-4, 3e-14);
    let l = 2.0 * a;
    for (origin, mesh, order) in [([0.0; 3], 32, 7), ([0.123 * a, 0.456 * a, 0.789 * a], 32, 7), ([0.3 * a, 0.1 * a, 0.7 * a], 48, 6)] {
        let (pos, ch) = nacl(a, q, origin);
        let params = P3mParams { alpha: 4.0 / l, r_cut: 1.6 * l, mesh: [mesh; 3], order };
        let mut p3m = P3m::new(params, Geometry::cubic(l)).unwrap();
        let mut f = vec![[0.0; 3]; 8];
        let e = p3m.compute(&pos, &ch, &mut f);
        let m = madelung_from(e, 8, a, q);
        println!("P3M mesh {mesh} p {order} origin {origin:?}: Madelung {m:.15} error {:.2e}", (m - MADELUNG_NACL).abs());
        assert!((m - MADELUNG_NACL).abs() < 1e-8, "M = {m}");
    }
}
