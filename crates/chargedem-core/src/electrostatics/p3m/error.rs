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
//! Units: Σq² \[C²\], lengths \[m\], α [1/m]; errors \[N\].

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

/// Kolafa–Perram real-space rms force error \[N\].
pub fn real_space_error(sum_q2: f64, n: usize, r_cut: f64, alpha: f64, v_occ: f64) -> f64 {
    2.0 * K_E * sum_q2 * (-alpha * alpha * r_cut * r_cut).exp() / (n as f64 * r_cut * v_occ).sqrt()
}

/// Deserno–Holm k-space rms force error \[N\] for box lengths `l` \[m\], mesh `m`, order `p`.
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

/// Hockney–Eastwood rms k-space force error \[N\] of P3M with the optimal influence function,
/// from the aliasing sums on the mesh itself (no closed-form approximation), for an
/// orthorhombic box `l` \[m\], mesh `m`, order `p`, splitting `alpha` [1/m], N = `n` charges
/// with Σq_i² = `sum_q2` and Σq_i⁴ = `sum_q4` [C², C⁴]; `ad` selects analytical
/// differentiation, otherwise ik.
///
/// Two-particle part, ΔF_pair = Σq_i² √( Σ_{k≠0} Q(k) / (N V²) ), with R(k) = k φ̂(k),
/// φ̂ = e^{−k²/4α²}/(ε0 k²), Û_m = Û(k_m) = Π_d sinc^p(π(n_d + m_d M_d)/M_d), S = Σ_m Û_m²:
/// - ik:  Q = Σ_m |R(k_m)|² − |D·Σ_m Û_m² R(k_m)|² / (|D|² S²), D = k (Nyquist zeroed);
/// - ad:  Q = Σ_m |R(k_m)|² − (Σ_m Û_m² k_m·R(k_m))² / (S Σ_m |k_m|² Û_m²).
///
/// Analytical differentiation also exerts a force of each charge on itself that depends on
/// where it sits in its mesh cell: F_self(r) = −(q²/2V) Σ_{l≠0} (−i g_l) e^{−i g_l·r} C_l,
/// with g_l = 2π (l_d M_d/L_d)_d and C_l = Σ_k G_ad(k) Σ_m Û_m Û_{m−l}; over positions
/// ⟨F_self²⟩ = (q⁴/4V²) Σ_{l≠0} |g_l|² C_l² (l ∈ {−1, 0, 1}³, the leading terms). It is
/// added in quadrature, ΔF² = ΔF_pair² + (Σq_i⁴/N) ⟨F_self²⟩/q⁴. (ik has no self-force: its
/// differentiation operator is odd.) Without it the estimate fell 1.2–1.7× below the
/// measured error of ad at orders 4–7 on the reference slabs.
///
/// Aliases m ∈ {−1..1}³ for p ≥ 4, {−2..2}³ below.
///
/// References: Hockney & Eastwood (1988) §8-22; Deserno & Holm, J. Chem. Phys. 109, 7678
/// (1998) eq. (30)–(32); Ballenegger, Cerdà, Holm, JCTC 8, 936 (2012) (ad, self-force).
#[allow(clippy::too_many_arguments)]
pub fn kspace_error_numeric(sum_q2: f64, sum_q4: f64, n: usize, alpha: f64, p: usize, m: [usize; 3], l: [f64; 3], ad: bool) -> f64 {
    use super::influence::{hermitian_weight, signed};
    use crate::units::EPSILON_0;
    use std::f64::consts::PI;
    let mr: i64 = if p >= 4 { 1 } else { 2 };
    let na = (2 * mr + 1) as usize;
    let inv4a2 = 1.0 / (4.0 * alpha * alpha);
    // Per axis, index and alias: (k, Û², e^{−k²/4α²}); per axis and index the self-force
    // sums A = Σ_m Û_m² and B = Σ_m Û_m Û_{m−1} (one axis of Σ_m Û_m Û_{m−l}).
    let mut ab: Vec<Vec<(f64, f64)>> = Vec::new();
    let tables: Vec<Vec<(f64, f64, f64)>> = (0..3)
        .map(|d| {
            let mut t = Vec::with_capacity(m[d] * na);
            let mut sums = Vec::with_capacity(m[d]);
            for j in 0..m[d] {
                let nj = signed(j, m[d]);
                let mut u1 = Vec::with_capacity(na);
                for a in -mr..=mr {
                    let big = (nj + a * m[d] as i64) as f64;
                    let k = 2.0 * PI * big / l[d];
                    let x = PI * big / m[d] as f64;
                    let s = if x.abs() < 1e-8 { 1.0 } else { x.sin() / x };
                    u1.push(s.powi(p as i32));
                    t.push((k, s.powi(2 * p as i32), (-k * k * inv4a2).exp()));
                }
                let a_sum: f64 = u1.iter().map(|u| u * u).sum();
                let b_sum: f64 = u1.windows(2).map(|w| w[0] * w[1]).sum();
                sums.push((a_sum, b_sum));
            }
            ab.push(sums);
            t
        })
        .collect();
    let dk = |d: usize, j: usize| if m[d].is_multiple_of(2) && 2 * j == m[d] { 0.0 } else { 2.0 * PI * signed(j, m[d]) as f64 / l[d] };
    // Q(n) = Q(−n) axis by axis (symmetric alias range, orthorhombic box), so y and z run
    // over n ≥ 0 only, each n ≠ −n counted twice; x over the half spectrum (its weights).
    let half = |mm: usize| mm / 2 + 1;
    let twice = |j: usize, mm: usize| if j == 0 || 2 * j == mm { 1.0 } else { 2.0 };
    let hx = half(m[0]);
    let mut total = 0.0;
    // C over the 7 patterns of which |l_d| = 1 (bit d of the index), l ≠ 0.
    let mut c_l = [0.0; 8];
    for jz in 0..half(m[2]) {
        let tz = &tables[2][jz * na..(jz + 1) * na];
        for jy in 0..half(m[1]) {
            let ty = &tables[1][jy * na..(jy + 1) * na];
            let wyz = twice(jy, m[1]) * twice(jz, m[2]);
            for jx in 0..hx {
                if jx == 0 && jy == 0 && jz == 0 {
                    continue;
                }
                let tx = &tables[0][jx * na..(jx + 1) * na];
                let (mut r2, mut s, mut sk2, mut num_ad) = (0.0, 0.0, 0.0, 0.0);
                let mut v = [0.0; 3];
                for &(kz, uz, ez) in tz {
                    for &(ky, uy, ey) in ty {
                        let (uyz, eyz, kyz2) = (uy * uz, ey * ez, ky * ky + kz * kz);
                        for &(kx, ux, ex) in tx {
                            let k2 = kx * kx + kyz2;
                            let u = ux * uyz;
                            // |R|² = e²/(ε0² k²); Û² k·R = Û² e/ε0; R = k e/(ε0 k²).
                            let e = ex * eyz;
                            let phi = e / (EPSILON_0 * k2);
                            r2 += phi * phi * k2;
                            s += u;
                            sk2 += u * k2;
                            num_ad += u * phi * k2;
                            let w = u * phi;
                            v[0] += w * kx;
                            v[1] += w * ky;
                            v[2] += w * kz;
                        }
                    }
                }
                let w = wyz * hermitian_weight(jx, m[0]);
                let q = if ad {
                    let g = num_ad / (s * sk2);
                    let j = [jx, jy, jz];
                    for (pattern, c) in c_l.iter_mut().enumerate().skip(1) {
                        let mut prod = g;
                        for d in 0..3 {
                            let (a, b) = ab[d][j[d]];
                            prod *= if pattern >> d & 1 == 1 { b } else { a };
                        }
                        *c += w * prod;
                    }
                    r2 - num_ad * num_ad / (s * sk2)
                } else {
                    let dv = [dk(0, jx), dk(1, jy), dk(2, jz)];
                    let d2 = dv[0] * dv[0] + dv[1] * dv[1] + dv[2] * dv[2];
                    if d2 > 0.0 {
                        let dot = dv[0] * v[0] + dv[1] * v[1] + dv[2] * v[2];
                        r2 - dot * dot / (d2 * s * s)
                    } else {
                        r2
                    }
                };
                total += w * q.max(0.0);
            }
        }
    }
    let vol = l[0] * l[1] * l[2];
    let pair2 = sum_q2 * sum_q2 * total / (n as f64 * vol * vol);
    let mut self2 = 0.0;
    if ad {
        // Σ_{l≠0} |g_l|² C_l²: each pattern stands for 2^{#ones} sign choices of l.
        let g2: [f64; 3] = std::array::from_fn(|d| (2.0 * PI * m[d] as f64 / l[d]).powi(2));
        let mut sum = 0.0;
        for (pattern, &c) in c_l.iter().enumerate().skip(1) {
            let ones = (0..3).filter(|d| pattern >> d & 1 == 1);
            let gl2: f64 = ones.clone().map(|d| g2[d]).sum();
            sum += (1 << ones.count()) as f64 * gl2 * c * c;
        }
        self2 = sum_q4 / n as f64 * sum / (4.0 * vol * vol);
    }
    (pair2 + self2).sqrt()
}
