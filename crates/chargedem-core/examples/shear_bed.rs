//! Profile target: the prepared reference bed (N = 1000, φ = 0.55) sheared at v_s = 10.
//! `cargo run --release --example shear_bed -- STEPS [coulomb]`; used with perf or callgrind
//! (`valgrind --tool=callgrind --collect-atstart=no --toggle-collect='*measured*'` counts
//! only the measured steps). The prepared bed is cached (see `common/bed.rs`). With
//! `coulomb` the free grains carry +q/+2q (q = 0.05 pC) and the tuned P3M term runs with
//! `UpdatePolicy::Auto` at 1e-4 relative accuracy; with `extrap`, `UpdatePolicy::AutoExtrapolated`.

mod common;

use chargedem_core::electrostatics::term::UpdatePolicy;
use chargedem_core::System;

#[inline(never)]
fn measured(sys: &mut System, steps: u64) {
    sys.step(steps).expect("shear");
}

fn main() {
    let steps: u64 = std::env::args().nth(1).and_then(|s| s.parse().ok()).unwrap_or(20_000);
    let coulomb = std::env::args().any(|a| a == "coulomb");
    let extrap = std::env::args().any(|a| a == "extrap");
    let policy = if extrap { UpdatePolicy::AutoExtrapolated } else { UpdatePolicy::Auto };
    let mut sys = if coulomb || extrap { common::bed::charged_bed(policy) } else { common::bed::reference_bed() };
    sys.step(200).expect("warm-up");
    let ev0 = sys.coulomb().map_or(0, |c| c.state().evaluations);
    sys.timers = Default::default();
    // Timed in chunks of 500 steps as well: on a shared machine the fastest chunks (min and
    // first quartile) are a steadier measure than the total.
    let mut chunks = Vec::new();
    let t0 = std::time::Instant::now();
    let mut done = 0;
    while done < steps {
        let c = (steps - done).min(500);
        let t = std::time::Instant::now();
        measured(&mut sys, c);
        chunks.push(t.elapsed().as_secs_f64() / c as f64);
        done += c;
    }
    let el = t0.elapsed().as_secs_f64();
    chunks.sort_by(|a, b| a.partial_cmp(b).unwrap());
    println!("chunks of 500 steps: min {:.2} µs/step, q1 {:.2}, median {:.2}", chunks[0] * 1e6, chunks[chunks.len() / 4] * 1e6, chunks[chunks.len() / 2] * 1e6);
    let l = sys.neighbor_list();
    println!("{:.0} steps/s; pairs {} near {} contacts {} builds {} near builds {}; {:?}", steps as f64 / el, l.len(), l.near().len(), sys.contact_count(), l.builds, l.near_builds, sys.timers);
    // Bit-level fingerprint of the final state (FNV-1a over positions, velocities, spins).
    let mut h: u64 = 0xcbf29ce484222325;
    for v in sys.state.position.iter().chain(&sys.state.velocity).chain(&sys.state.omega).chain(&sys.state.force) {
        for x in v {
            h = (h ^ x.to_bits()).wrapping_mul(0x100000001b3);
        }
    }
    println!("state fingerprint {h:016x}");
    if let Some(c) = sys.coulomb() {
        let ev = c.state().evaluations - ev0;
        println!("coulomb: {:?} lz {:.3e}", c.state().params, c.state().lz);
        if let Some(r) = c.report() {
            println!("coulomb: target {:.3e} N, predicted solver error {:.3e} N ({:.2} of the target)", r.target_newton, r.predicted_rms_error_newton, r.predicted_rms_error_newton / r.target_newton);
        }
        println!("coulomb: {:?}; {} evaluations in {} steps ({:.1} steps per evaluation); {} real-space pair-list builds in all", c.state().policy, ev, steps, steps as f64 / ev.max(1) as f64, c.pair_list_builds());
    }
}
