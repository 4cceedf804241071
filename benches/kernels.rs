//! Criterion benches of the kernels on the reference bed (N = 1000 + 200 wall grains,
//! φ = 0.55, v_s = 10; charges +q/+2q, P3M tuned for 1e-4 relative, as a run resolves it):
//! the Verlet-list build, the contact forces, one mechanics step, B-spline weights, the FFT
//! round trip (r2c forward + c2r inverse, single precision), and one P3M evaluation (forces only, as in a run) with its real space, charge
//! assignment and force interpolation timed apart.
//!
//! `make bench`, or `CARGO_TARGET_DIR=target cargo bench --manifest-path benches/Cargo.toml
//! [-- FILTER]` from the repository root (the root's `.cargo/config.toml` builds for the host
//! CPU, as `make build` does). The prepared bed is cached in `target/` (`bed.rs`), so a bench
//! run does not prepare it again. `FFT_MESH=MX,MY,MZ` times the FFT round trip on another mesh.
//!
//! The three P3M phases are measured with the solver's own stage timers
//! (`P3m::timings`, `Instant` around each stage inside one evaluation) through
//! `iter_custom`: criterion gets the time of that phase alone over its iterations.

#[path = "../crates/chargedem-core/examples/common/bed.rs"]
mod bed;

use chargedem_core::electrostatics::p3m::assignment::{bspline_weights, MAX_ORDER};
use chargedem_core::electrostatics::p3m::fft3d::Fft3d;
use chargedem_core::electrostatics::p3m::{P3m, Timings};
use chargedem_core::electrostatics::term::UpdatePolicy;
use chargedem_core::neighbor::VerletList;
use criterion::{BenchmarkId, Criterion, Throughput};
use rustfft::num_complex::Complex32;
use std::hint::black_box;
use std::time::Duration;

fn mechanics(c: &mut Criterion) {
    let mut g = c.benchmark_group("mechanics");
    g.sample_size(30).measurement_time(Duration::from_secs(4));
    let mut sys = bed::reference_bed();
    let mut list = VerletList::new(sys.params().skin);
    let (p, r, k, d) = (sys.state.position.clone(), sys.state.radius.clone(), sys.state.kind.clone(), sys.domain.clone());
    g.bench_function("neighbor_build", |b| b.iter(|| list.build(black_box(&p), &r, &k, &d).unwrap()));
    g.bench_function("contact_forces", |b| b.iter(|| sys.compute_forces().unwrap()));
    let mut stepping = bed::reference_bed();
    g.bench_function("step", |b| b.iter(|| stepping.step(1).unwrap()));
    g.finish();
}

fn mesh_kernels(c: &mut Criterion) {
    let mut g = c.benchmark_group("mesh");
    g.sample_size(30).measurement_time(Duration::from_secs(3));
    let sys = bed::reference_bed();
    let u: Vec<f64> = sys.state.position.iter().take(1000).map(|p| p[2] * 2000.0).collect();
    let mut w = [0.0; MAX_ORDER];
    g.throughput(Throughput::Elements(3 * u.len() as u64));
    g.bench_function("bspline_weights_order5", |b| {
        b.iter(|| {
            for &x in &u {
                for d in 0..3 {
                    black_box(bspline_weights(5, x + d as f64, &mut w));
                }
            }
        })
    });
    let m: [usize; 3] = match std::env::var("FFT_MESH") {
        Ok(v) => {
            let v: Vec<usize> = v.split(',').map(|x| x.parse().expect("FFT_MESH=MX,MY,MZ")).collect();
            assert_eq!(v.len(), 3, "FFT_MESH=MX,MY,MZ");
            [v[0], v[1], v[2]]
        }
        Err(_) => [24, 24, 48],
    };
    // In single precision, as the tuner sets the mesh at 1e-4.
    let mut fft = Fft3d::<f32>::new(m);
    let mut data = vec![0.0f32; m[0] * m[1] * m[2]];
    let mut spec = vec![Complex32::new(0.0, 0.0); fft.spectrum_len()];
    // The middle half of the planes filled, as in a slab.
    let planes: Vec<bool> = (0..m[2]).map(|z| (m[2] / 4..3 * m[2] / 4).contains(&z)).collect();
    g.throughput(Throughput::Elements((m[0] * m[1] * m[2]) as u64));
    g.bench_with_input(BenchmarkId::new("fft_round_trip_f32", format!("{}x{}x{}", m[0], m[1], m[2])), &m, |b, _| {
        b.iter(|| {
            fft.forward(&mut data, &mut spec, &planes);
            fft.inverse(&mut spec, &mut data, &planes);
        })
    });
    g.finish();
}

fn p3m(c: &mut Criterion) {
    let sys = bed::charged(bed::reference_bed(), UpdatePolicy::EveryStep);
    let term = sys.coulomb().unwrap();
    let pos: Vec<[f64; 3]> = term.charged().iter().map(|&i| sys.state.position[i as usize]).collect();
    let q: Vec<f64> = term.charged().iter().map(|&i| sys.state.charge[i as usize]).collect();
    let geometry = term.report().unwrap().geometry;
    let mut solver = P3m::new(term.state().params, geometry).unwrap();
    let mut f = vec![[0.0; 3]; pos.len()];
    solver.try_compute_forces(&pos, &q, &mut f).unwrap();
    eprintln!("p3m: {:?}, {} charges", term.state().params, pos.len());
    let mut g = c.benchmark_group("p3m");
    g.sample_size(30).measurement_time(Duration::from_secs(4));
    g.bench_function("evaluation", |b| b.iter(|| solver.try_compute_forces(black_box(&pos), &q, &mut f).unwrap()));
    // One phase of an evaluation, by the solver's stage timers.
    let phases: [(&str, fn(&Timings) -> f64); 3] = [("real_space", |t| t.real_space), ("charge_assignment", |t| t.assignment), ("force_interpolation", |t| t.interpolation)];
    for (name, phase) in phases {
        g.bench_function(name, |b| {
            b.iter_custom(|iters| {
                let mut seconds = 0.0;
                for _ in 0..iters {
                    solver.try_compute_forces(black_box(&pos), &q, &mut f).unwrap();
                    seconds += phase(&solver.timings());
                }
                Duration::from_secs_f64(seconds)
            })
        });
    }
    g.finish();
}

fn main() {
    // `bed.rs` caches the prepared bed in CARGO_TARGET_DIR, or else in the target directory
    // two levels above its crate: from here, that is this repository's `target/`.
    if std::env::var_os("CARGO_TARGET_DIR").is_none() {
        std::env::set_var("CARGO_TARGET_DIR", concat!(env!("CARGO_MANIFEST_DIR"), "/../target"));
    }
    let mut c = Criterion::default().configure_from_args();
    mechanics(&mut c);
    mesh_kernels(&mut c);
    p3m(&mut c);
    c.final_summary();
}
