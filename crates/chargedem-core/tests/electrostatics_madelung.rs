//! NaCl Madelung constant in the fully periodic mode: E = −(N/2) M k_e q²/a for the
//! conventional cubic cell (side 2a, 8 ions, a the nearest-neighbour distance),
//! M = 1.747564594633. Checked with the plain 3D Ewald reference and with tight P3M at
//! several origins (the cases of `chargedem validate`).

use chargedem_core::validation::{madelung_nacl_ewald, madelung_nacl_p3m};

const MADELUNG_NACL: f64 = 1.747564594633;

#[test]
fn madelung_ewald3d() {
    let m = madelung_nacl_ewald([0.1, 0.37, 0.05]).unwrap();
    assert!((m - MADELUNG_NACL).abs() < 1e-10, "M = {m}");
}

#[test]
fn madelung_p3m_tight() {
    for (origin, mesh, order) in [([0.0; 3], 32, 7), ([0.123, 0.456, 0.789], 32, 7), ([0.3, 0.1, 0.7], 48, 6)] {
        let m = madelung_nacl_p3m(origin, mesh, order).unwrap();
        println!("P3M mesh {mesh} p {order} origin {origin:?}: Madelung {m:.15} error {:.2e}", (m - MADELUNG_NACL).abs());
        assert!((m - MADELUNG_NACL).abs() < 1e-8, "M = {m}");
    }
}
