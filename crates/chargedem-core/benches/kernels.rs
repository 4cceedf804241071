//! Kernel benches on the reference bed (N = 1000 + 200 wall grains, φ = 0.55, v_s = 10;
//! charges +q/+2q, P3M tuned for 1e-4 relative): neighbor build, contact forces, one
//! mechanics step, B-spline weights, FFT round trip, one full P3M evaluation (with its phase
//! split: real space, assignment, FFTs, interpolation). A `harness = false` bench timed with
//! `std::time`, median and min–max of repeated samples (criterion is not used: it would add
//! a large dev-dependency tree for six numbers).
//!
//! `cargo bench -p chargedem-core --bench kernels -- [FILTER] [--reps N]`; with `--reps 3`
//! it is short enough for `valgrind --tool=callgrind` (instruction counts, load-independent).

#[path = "../examples/common/bed.rs"]
mod bed;

use chargedem_core::electrostatics::p3m::assignment::{bspline_weights, MAX_ORDER};
use chargedem_core::electrostatics::p3m::fft3d::Fft3d;
use chargedem_core::electrostatics::p3m::P3m;
use chargedem_core::electrostatics::term::UpdatePolicy;
use chargedem_core::neighbor::VerletList;
use rustfft::num_complex::Complex64;
use std::hint::black_box;
use std::time::Instant;

fn report(name: &str, mut samples: Vec<f64>, per: &str) {
    samples.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let med = samples[samples.len() / 2];
    println!("{name:<22} median {:>9.2} µs{per}  (min {:.2}, max {:.2}; {} samples)", med * 1e6, samples[0] * 1e6, samples[samples.len() - 1] * 1e6, samples.len());
}

fn sample<F: FnMut()>(reps: usize, inner: usize, mut f: F) -> Vec<f64> {
    (0..reps)
        .map(|_| {
            let t = Instant::now();
            for _ in 0..inner {
                f();
            }
            t.elapsed().as_secs_f64() / inner as f64
        })
        .collect()
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).filter(|a| a != "--bench").collect();
    let reps = args.iter().position(|a| a == "--reps").and_then(|k| args.get(k + 1)).and_then(|v| v.parse().ok()).unwrap_or(30);
    let filter = args.iter().find(|a| !a.starts_with("--") && a.parse::<usize>().is_err()).cloned().unwrap_or_default();
    let on = |name: &str| name.contains(&filter);
    let inner = if reps <= 5 { 1 } else { 10 };

    let mut sys = bed::reference_bed();
    if on("neighbor_build") {
        let mut list = VerletList::new(sys.params().skin);
        let (p, r, k, d) = (sys.state.position.clone(), sys.state.radius.clone(), sys.state.kind.clone(), sys.domain.clone());
        report("neighbor_build", sample(reps, inner, || list.build(black_box(&p), &r, &k, &d).unwrap()), "");
    }
    if on("contact_forces") {
        report("contact_forces", sample(reps, inner, || sys.compute_forces().unwrap()), "");
    }
    if on("mechanics_step") {
        let mut s = bed::reference_bed();
        report("mechanics_step", sample(reps, inner * 10, || s.step(1).unwrap()), " per step");
    }
    if on("bspline_weights") {
        let u: Vec<f64> = sys.state.position.iter().take(1000).map(|p| p[2] * 2000.0).collect();
        let mut w = [0.0; MAX_ORDER];
        report("bspline_weights", sample(reps, inner, || {
            for &x in &u {
                for d in 0..3 {
                    black_box(bspline_weights(5, x + d as f64, &mut w));
                }
            }
        }), " per 1000 charges");
    }
    if on("fft_round_trip") {
        // FFT_MESH=MX,MY,MZ: another mesh (how the cost per point grows with the mesh), the
        // middle half of its planes filled as in a slab.
        let m: [usize; 3] = match std::env::var("FFT_MESH") {
            Ok(v) => {
                let v: Vec<usize> = v.split(',').map(|x| x.parse().expect("FFT_MESH=MX,MY,MZ")).collect();
                assert_eq!(v.len(), 3, "FFT_MESH=MX,MY,MZ");
                [v[0], v[1], v[2]]
            }
            Err(_) => [20, 20, 48],
        };
        let mut fft = Fft3d::new(m);
        let mut data = vec![0.0; m[0] * m[1] * m[2]];
        let mut spec = vec![Complex64::new(0.0, 0.0); fft.spectrum_len()];
        let planes: Vec<bool> = (0..m[2]).map(|z| (m[2] / 4..3 * m[2] / 4).contains(&z)).collect();
        report("fft_round_trip", sample(reps, inner, || {
            fft.forward(&mut data, &mut spec, &planes);
            fft.inverse(&mut spec, &mut data, &planes);
        }), &format!(" (r2c fwd + c2r inv, {}x{}x{})", m[0], m[1], m[2]));
    }
    if on("p3m") {
        let sys = bed::charged(bed::reference_bed(), UpdatePolicy::EveryStep);
        let c = sys.coulomb().unwrap();
        let st = c.state();
        let pos: Vec<[f64; 3]> = c.charged().iter().map(|&i| sys.state.position[i as usize]).collect();
        let q: Vec<f64> = c.charged().iter().map(|&i| sys.state.charge[i as usize]).collect();
        let geom = c.report().unwrap().geometry;
        let mut p3m = P3m::new(st.params, geom).unwrap();
        let mut f = vec![[0.0; 3]; pos.len()];
        p3m.compute(&pos, &q, &mut f);
        let mut phases = [Vec::new(), Vec::new(), Vec::new(), Vec::new()];
        let s = sample(reps, inner, || {
            p3m.compute(black_box(&pos), &q, &mut f);
            let t = p3m.timings();
            for (v, x) in phases.iter_mut().zip([t.real_space, t.assignment, t.fft, t.interpolation]) {
                v.push(x);
            }
        });
        println!("p3m parameters {:?}", st.params);
        report("p3m_evaluation", s, "");
        for (name, v) in ["  real_space", "  assignment", "  fft", "  interpolation"].iter().zip(phases) {
            report(name, v, "");
        }
    }
}
