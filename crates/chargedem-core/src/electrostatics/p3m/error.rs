//! A-priori rms force errors of P3M: Kolafa–Perram (real space) and Deserno–Holm (k-space).
//!
//! Real space: ΔF_r = 2 k_e Σq_i² e^{−α² r_c²} / √(N r_c V_occ),
//! k-space (ik-differentiation, optimal influence function), per direction d with
//! h_d = L_d/M_d:
//! ΔF_d = k_e Σq_i² (h_d α)^p √( α L_d √(2π) Σ_{m<p} a_m^{(p)} (h_d α)^{2m} / N ) / L_d²,
//! ΔF_k = √(Σ_d ΔF_d² / 3), and the total ΔF = √(ΔF_r² + ΔF_k²).
//! For a slab V_occ = L_x L_y H_w (the occupied volume) while the k-space L_z is that of
//! the extended box (as in LAMMPS `kspace_modify slab`).
//!
//! References: J. Kolafa, J. W. Perram, Mol. Simul. 9, 351 (1992); M. Deserno, C. Holm,
//! J. Chem. Phys. 109, 7694 (1998), Table I (the a_m^{(p)}; the table below equals the `acons`
//! table of LAMMPS `pppm.cpp`, checked entry by entry); physics.md §4.
//! Units: Σq² [C²], lengths [m], α [1/m]; errors [N].

use crate::units::K_E;

/// Deserno–Holm coefficients a_m^{(p)}, m = 0 … p−1, for p = 1 … 7.
pub fn dh_coefficients(p: usize) -> &'static [f64] {
    const A1: [f64; 1] = [2.0 / 3.0];
    const A2: [f64; 2] = [1.0 / 50.0, 5.0 / 294.0];
    const A3: [f64; 3] = [1.0 / 588.0, 7.0 / 1440.0, 21.0 / 3872.0];
    const A4: [f64; 4] = [1.0 / 4320.0, 3.0 / 1936.0, 7601.0 / 2271360.0, 143.0 / 28800.0];
    const A5: [f64; 5] = [1.0 / 23232.0, 7601.0 / 13628160.0, 143.0 / 69120.0, 517231.0 / 106536960.0, 106640677.0 / 11737571328.0];
    const A6: [f64; 6] = [
        691.0 / 68140800.0,
        13.0 / 57600.0,
        47021.0 / 35512320.0,
        9694607.0 / 2095994880.0,
        733191589.0 / 59609088000.0,
        326190917.0 / 11700633600.0,
    ];
    const A7: [f64; 7] = [
        1.0 / 345600.0,
        3617.0 / 35512320.0,
        745739.0 / 838397952.0,
        56399353.0 / 12773376000.0,
        25091609.0 / 1560084480.0,
        1755948832039.0 / 36229939200000.0,
        4887769399.0 / 37838389248.0,
    ];
    match p {
        1 => &A1,
        2 => &A2,
        3 => &A3,
        4 => &A4,
        5 => &A5,
        6 => &A6,
        7 => &A7,
        _ => panic!("assignment order must be 1..=7, got {p}"),
    }
}

/// Kolafa–Perram real-space rms force error [N].
pub fn real_space_error(sum_q2: f64, n: usize, r_cut: f64, alpha: f64, v_occ: f64) -> f64 {
    2.0 * K_E * sum_q2 * (-alpha * alpha * r_cut * r_cut).exp() / (n as f64 * r_cut * v_occ).sqrt()
}

/// Deserno–Holm k-space rms force error [N] for box lengths `l` [m], mesh `m`, order `p`.
pub fn kspace_error(sum_q2: f64, n: usize, alpha: f64, p: usize, m: [usize; 3], l: [f64; 3]) -> f64 {
    let a = dh_coefficients(p);
    let mut s2 = 0.0;
    for d in 0..3 {
        let ha = l[d] / m[d] as f64 * alpha;
        let sum: f64 = a.iter().enumerate().map(|(k, &c)| c * ha.powi(2 * k as i32)).sum();
        let df = K_E * sum_q2 * ha.powi(p as i32) * (alpha * l[d] * (2.0 * std::f64::consts::PI).sqrt() * sum / n as f64).sqrt() / (l[d] * l[d]);
        s2 += df * df;
    }
    (s2 / 3.0).sqrt()
}
