//! The threaded P3M passes (assignment, FFTs, interpolation) give the serial forces and
//! energies bit for bit, whatever the thread count: slab (ik and ad) and periodic cells,
//! orders 1–7, meshes with odd sizes and with so few rows along y that every worker's halo
//! wraps round the mesh.

use chargedem_core::electrostatics::p3m::fft3d::Fft3d;
use chargedem_core::electrostatics::p3m::{Differentiation, Geometry, P3m, P3mParams, Precision};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rustfft::num_complex::Complex64;
use std::sync::Arc;

fn pool(threads: usize) -> Arc<rayon::ThreadPool> {
    Arc::new(rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap())
}

/// `n` charges +q/+2q at random in [0, l)² × [0, h) (no minimum distance: only the bits count).
fn charges(n: usize, l: f64, h: f64, seed: u64) -> (Vec<[f64; 3]>, Vec<f64>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let pos = (0..n).map(|_| [rng.gen::<f64>() * l, rng.gen::<f64>() * l, rng.gen::<f64>() * h]).collect();
    let q = (0..n).map(|_| if rng.gen::<bool>() { 1e-13 } else { 5e-14 }).collect();
    (pos, q)
}

/// The forces and energy of `compute`, then the forces of `try_compute_forces` (the path of
/// a run, which skips the energy sums).
fn forces_and_energy(params: P3mParams, geometry: Geometry, pos: &[[f64; 3]], q: &[f64], threads: Option<usize>) -> (Vec<[f64; 3]>, f64, Vec<[f64; 3]>) {
    let mut p = P3m::new(params, geometry).unwrap();
    p.set_pool(threads.map(pool));
    let mut f = vec![[0.0; 3]; pos.len()];
    // Twice: the second call reuses the mesh, the pair list and every buffer.
    p.compute(pos, q, &mut f);
    let e = p.compute(pos, q, &mut f);
    let mut fo = vec![[0.0; 3]; pos.len()];
    p.try_compute_forces(pos, q, &mut fo).unwrap();
    (f, e, fo)
}

#[test]
fn threaded_p3m_gives_the_serial_bits() {
    // (box side [m], order, mesh, differentiation, slab)
    let cases: [(f64, usize, [usize; 3], Differentiation, bool); 7] = [
        (0.01, 5, [24, 26, 48], Differentiation::Analytical, true),
        (0.01, 4, [21, 30, 40], Differentiation::Ik, true),
        (0.01, 7, [16, 8, 36], Differentiation::Analytical, true),
        (0.01, 1, [12, 9, 20], Differentiation::Ik, true),
        (0.01, 3, [18, 15, 17], Differentiation::Ik, false),
        (0.01, 6, [20, 7, 24], Differentiation::Ik, false),
        // A wide slab: hundreds of lateral modes carry images (the threaded image sweeps).
        (0.04, 5, [48, 48, 40], Differentiation::Analytical, true),
    ];
    // Every case in both mesh precisions (the f32 mesh runs the same threaded passes).
    for (k, &(l, order, mesh, differentiation, slab), precision) in cases.iter().enumerate().flat_map(|(k, c)| [Precision::Double, Precision::Single].map(|p| (k, c, p))) {
        let (pos, q) = charges(2500, l, if slab { 0.6 * l } else { l }, 11 + k as u64);
        let params = P3mParams { alpha: 900.0, r_cut: 2.5e-3, mesh, order, differentiation, precision };
        let geometry = if slab { Geometry::slab(l, l) } else { Geometry::cubic(l) };
        let (f1, e1, fo1) = forces_and_energy(params, geometry, &pos, &q, None);
        assert!(f1.iter().all(|f| f.iter().all(|x| x.is_finite())) && e1.is_finite());
        let same = |a: &[[f64; 3]], b: &[[f64; 3]], what: &str| {
            for (i, (a, b)) in a.iter().zip(b).enumerate() {
                assert!(a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits()), "case {k} {precision:?}, {what}, charge {i}: {a:?} vs {b:?}");
            }
        };
        // The forces-only path gives the forces of the full call.
        same(&fo1, &f1, "forces only, serial");
        for threads in [1, 2, 3] {
            let (ft, et, fot) = forces_and_energy(params, geometry, &pos, &q, Some(threads));
            assert_eq!(et.to_bits(), e1.to_bits(), "case {k} {precision:?}, {threads} threads: energy {et} vs {e1}");
            same(&ft, &f1, &format!("{threads} threads"));
            same(&fot, &f1, &format!("{threads} threads, forces only"));
        }
    }
}

#[test]
fn threaded_fft_gives_the_serial_bits() {
    for m in [[16usize, 12, 20], [9, 10, 7], [24, 5, 33]] {
        let n = m[0] * m[1] * m[2];
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let data: Vec<f64> = (0..n).map(|_| rng.gen::<f64>() - 0.5).collect();
        // Some planes empty: they are skipped on the way in.
        let mut planes = vec![true; m[2]];
        let plane = m[0] * m[1];
        let mut data = data;
        for z in [0, m[2] / 2, m[2] - 1] {
            planes[z] = false;
            data[z * plane..(z + 1) * plane].fill(0.0);
        }
        let run = |threads: Option<usize>| {
            let mut f = Fft3d::new(m);
            f.set_pool(threads.map(pool));
            let mut d = data.clone();
            let mut spec = vec![Complex64::new(0.0, 0.0); f.spectrum_len()];
            f.forward_planes(&mut d, &mut spec, &planes);
            f.forward_z(&mut spec);
            let forward = spec.clone();
            f.inverse_z(&mut spec);
            let mut out = vec![[0.0f64; 2]; n];
            f.inverse_planes_into(&mut spec, &planes, &mut out, |o, row| {
                for (v, &r) in o.iter_mut().zip(row) {
                    v[1] = r;
                }
            });
            (forward, out)
        };
        let (s1, o1) = run(None);
        for threads in [2, 3, 4] {
            let (st, ot) = run(Some(threads));
            assert!(st.iter().zip(&s1).all(|(a, b)| a.re.to_bits() == b.re.to_bits() && a.im.to_bits() == b.im.to_bits()), "{m:?} {threads} threads: spectrum");
            assert!(ot.iter().zip(&o1).all(|(a, b)| a[0] == 0.0 && a[1].to_bits() == b[1].to_bits()), "{m:?} {threads} threads: inverse");
        }
        // The inverse is the input again (times the mesh size) on the planes asked for.
        for z in 0..m[2] {
            for i in z * plane..(z + 1) * plane {
                let want = if planes[z] { data[i] } else { 0.0 };
                assert!((o1[i][1] / n as f64 - want).abs() < 1e-12, "{m:?} at {i}");
            }
        }
    }
}

/// `try_compute_parts`: the real-space part is the erfc-screened pair sum within r_c (a brute-force
/// minimum-image sum over all pairs), the parts computed alone are those computed together,
/// bit for bit and whatever the thread count, and real + mesh is the force of
/// `try_compute_forces` to rounding (slab and periodic cells, both mesh precisions).
#[test]
fn the_split_parts_are_the_real_space_sum_and_the_rest() {
    use chargedem_core::electrostatics::special::erfc;
    use chargedem_core::units::K_E;
    let l = 0.01;
    for (k, slab, precision) in [(0, true, Precision::Double), (1, true, Precision::Single), (2, false, Precision::Double)] {
        let (pos, q) = charges(400, l, if slab { 0.6 * l } else { l }, 40 + k);
        let (alpha, r_cut) = (900.0, 2.5e-3);
        let differentiation = if slab { Differentiation::Analytical } else { Differentiation::Ik };
        let params = P3mParams { alpha, r_cut, mesh: [16, 16, 32], order: 5, differentiation, precision };
        let geometry = if slab { Geometry::slab(l, l) } else { Geometry::cubic(l) };
        let n = q.len();
        let mut p = P3m::new(params, geometry).unwrap();
        let mut whole = vec![[0.0; 3]; n];
        p.try_compute_forces(&pos, &q, &mut whole).unwrap();
        let (mut real, mut mesh) = (vec![[0.0; 3]; n], vec![[0.0; 3]; n]);
        p.try_compute_parts(&pos, &q, Some(&mut real), Some(&mut mesh)).unwrap();
        let rms = (whole.iter().map(|f| f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sum::<f64>() / n as f64).sqrt();
        for i in 0..n {
            for d in 0..3 {
                let sum = real[i][d] + mesh[i][d];
                assert!((sum - whole[i][d]).abs() < 1e-12 * rms, "case {k}, charge {i}: real + mesh {sum:e} vs {:e}", whole[i][d]);
            }
        }
        // Brute force: every pair by minimum image (r_c < L/2; z open for the slab).
        let mut brute = vec![[0.0f64; 3]; n];
        for i in 0..n {
            for j in 0..n {
                if i == j {
                    continue;
                }
                let mut r = [0.0; 3];
                for d in 0..3 {
                    r[d] = pos[i][d] - pos[j][d];
                    if d < 2 || !slab {
                        r[d] -= l * (r[d] / l).round();
                    }
                }
                let r2 = r[0] * r[0] + r[1] * r[1] + r[2] * r[2];
                let d = r2.sqrt();
                if d < r_cut {
                    let f = K_E * q[i] * q[j] * (erfc(alpha * d) / d + 2.0 * alpha / std::f64::consts::PI.sqrt() * (-alpha * alpha * r2).exp()) / r2;
                    for c in 0..3 {
                        brute[i][c] += f * r[c];
                    }
                }
            }
        }
        let real_rms = (brute.iter().map(|f| f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sum::<f64>() / n as f64).sqrt();
        assert!(real_rms > 1e-3 * rms, "case {k}: the real-space part should not be negligible here");
        for i in 0..n {
            for d in 0..3 {
                assert!((real[i][d] - brute[i][d]).abs() < 1e-11 * real_rms, "case {k}, charge {i}: real {:e} vs brute force {:e}", real[i][d], brute[i][d]);
            }
        }
        // Alone = together, serial and threaded.
        for threads in [None, Some(2)] {
            let mut p = P3m::new(params, geometry).unwrap();
            p.set_pool(threads.map(pool));
            let (mut r, mut m) = (vec![[1.0; 3]; n], vec![[1.0; 3]; n]);
            p.try_compute_parts(&pos, &q, Some(&mut r), None).unwrap();
            p.try_compute_parts(&pos, &q, None, Some(&mut m)).unwrap();
            let bits = |a: &[[f64; 3]]| a.iter().flat_map(|f| f.map(f64::to_bits)).collect::<Vec<_>>();
            assert_eq!(bits(&r), bits(&real), "case {k}, {threads:?} threads: real part alone");
            assert_eq!(bits(&m), bits(&mesh), "case {k}, {threads:?} threads: mesh part alone");
        }
        // A part array of the wrong length is refused, naming it.
        let mut short = vec![[0.0; 3]; n - 1];
        let err = p.try_compute_parts(&pos, &q, None, Some(&mut short)).unwrap_err();
        assert!(err.contains("mesh") && err.contains(&format!("{}", n - 1)), "{err}");
    }
}
