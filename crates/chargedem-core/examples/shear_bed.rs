//! Profile target: a quickly prepared reference bed (N = 1000) sheared at v_s = 10.
//! `cargo run --release --example shear_bed -- STEPS`; used with perf or callgrind.

use chargedem_core::builder::{build_walled_bed, height_for_phi, BedParams};
use chargedem_core::state::Kind;
use chargedem_core::validation::CaseParams;
use chargedem_core::System;

fn main() {
    let steps: u64 = std::env::args().nth(1).and_then(|s| s.parse().ok()).unwrap_or(20_000);
    let rbar = 5e-4;
    let p = BedParams { n_free: 1000, radius_mean: rbar, radius_rel_sd: 0.05, density: 2400.0, lx: 20.0 * rbar, ly: 20.0 * rbar, wall_nx: 10, wall_ny: 10, phi_insert: 0.25, dimension: 3 };
    let (state, domain) = build_walled_bed(&p, 1).expect("bed");
    let radii: Vec<f64> = (0..state.len()).filter(|&i| state.kind[i] == Kind::Free).map(|i| state.radius[i]).collect();
    let target = height_for_phi(&radii, p.lx * p.ly, 0.55);
    let mut params = CaseParams::paper().system_params(1);
    params.drag_time = Some(0.05);
    let mut sys = System::new(state, domain, params).expect("system");
    // Fast compression with drag (a profiling state, not the study's protocol).
    let speed = 0.02;
    let travel = sys.domain.wall_z[1] - sys.domain.wall_z[0] - 2.0 * rbar - target;
    let n = (travel / (speed * 5e-5)).ceil() as u64;
    sys.set_wall_velocity(1, [0.0, 0.0, -travel / (n as f64 * 5e-5)]);
    sys.step(n).expect("compress");
    sys.set_wall_velocity(1, [0.0; 3]);
    sys.step(4000).expect("relax");
    sys.set_drag_time(None).unwrap();
    let vw = 10.0 * 2.0 * rbar;
    sys.set_wall_velocity(0, [-vw, 0.0, 0.0]);
    sys.set_wall_velocity(1, [vw, 0.0, 0.0]);
    sys.step(4000).expect("shear");
    sys.timers = Default::default();
    let t0 = std::time::Instant::now();
    sys.step(steps).expect("shear");
    let el = t0.elapsed().as_secs_f64();
    println!("{:.0} steps/s; pairs {} contacts {} builds {}; {:?}", steps as f64 / el, sys.neighbor_list().len(), sys.contact_count(), sys.neighbor_list().builds, sys.timers);
}
