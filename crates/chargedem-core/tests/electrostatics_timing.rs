//! Timing harness (ignored by default): ms per P3M evaluation for the 1000-charge bed.
//! Run with `cargo test --release -p chargedem-core --test electrostatics_timing -- --ignored --nocapture`.

use chargedem_core::electrostatics::p3m::{Differentiation, Geometry, P3m, P3mParams, Precision};
use chargedem_core::electrostatics::tune::{tune, Accuracy};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::time::Instant;

const RBAR: f64 = 5e-4;
const Q: f64 = 5e-14;
const L: f64 = 20.0 * RBAR;

fn bed(n: usize, seed: u64) -> (Vec<[f64; 3]>, Vec<f64>) {
    let h = 19.0 * RBAR;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut pos: Vec<[f64; 3]> = Vec::with_capacity(n);
    while pos.len() < n {
        let p = [rng.gen::<f64>() * L, rng.gen::<f64>() * L, rng.gen::<f64>() * h];
        let ok = pos.iter().all(|o| {
            let dx = (p[0] - o[0]) - L * ((p[0] - o[0]) / L).round();
            let dy = (p[1] - o[1]) - L * ((p[1] - o[1]) / L).round();
            let dz = p[2] - o[2];
            dx * dx + dy * dy + dz * dz >= (1.2 * RBAR).powi(2)
        });
        if ok {
            pos.push(p);
        }
    }
    let q = (0..n).map(|_| if rng.gen::<bool>() { 2.0 * Q } else { Q }).collect();
    (pos, q)
}

fn time(label: &str, params: P3mParams, geom: Geometry, pos: &[[f64; 3]], q: &[f64]) -> f64 {
    let t = Instant::now();
    let mut p3m = P3m::new(params, geom).unwrap();
    let mut f = vec![[0.0; 3]; pos.len()];
    p3m.compute(pos, q, &mut f);
    let setup = t.elapsed().as_secs_f64();
    let reps = 200;
    let mut samples = Vec::with_capacity(reps);
    let mut acc = [0.0; 4];
    for _ in 0..reps {
        let t = Instant::now();
        p3m.compute(pos, q, &mut f);
        samples.push(t.elapsed().as_secs_f64());
        let ti = p3m.timings();
        acc[0] += ti.real_space;
        acc[1] += ti.assignment;
        acc[2] += ti.fft;
        acc[3] += ti.interpolation;
    }
    samples.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let med = samples[reps / 2];
    println!(
        "{label}: {params:?}\n  setup {:.1} ms; median {:.3} ms per evaluation (min {:.3}); mean phases: real {:.3}, assign {:.3}, fft {:.3}, interp {:.3} ms",
        setup * 1e3,
        med * 1e3,
        samples[0] * 1e3,
        acc[0] / reps as f64 * 1e3,
        acc[1] / reps as f64 * 1e3,
        acc[2] / reps as f64 * 1e3,
        acc[3] / reps as f64 * 1e3
    );
    med
}

#[test]
#[ignore = "timing harness; run explicitly with --release"]
fn p3m_bed_timing() {
    let (pos, q) = bed(1000, 7);
    let prod = P3mParams { alpha: 0.5 / RBAR, r_cut: 5.0 * RBAR, mesh: [20, 20, 48], order: 5, differentiation: Differentiation::Ik, precision: Precision::Double };
    time("production (physics.md)", prod, Geometry::slab(L, L), &pos, &q);
    for rel in [1e-3, 1e-4, 1e-5] {
        let t = Instant::now();
        let rep = tune(Accuracy::Relative(rel), &pos, &q, &Geometry::slab(L, L)).unwrap();
        println!("tune({rel:e}) took {:.1} ms, model cost {:.3} ms", t.elapsed().as_secs_f64() * 1e3, rep.estimated_cost_seconds * 1e3);
        time(&format!("tuned {rel:e}"), rep.params, rep.geometry, &pos, &q);
    }
}
