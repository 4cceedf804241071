//! The adaptive Coulomb update (`UpdatePolicy::Auto`, which resolves to the `Relative`
//! criterion with a per-step mean field) keeps the staleness of the forces in use below half
//! the accuracy target on the thin small bed of the Python test (N = 300, L = 14 R̄, v_s = 10),
//! skips steps, and continues bit for bit from a snapshot.

#[path = "../examples/common/bed.rs"]
mod bed;

use chargedem_core::electrostatics::term::UpdatePolicy;
use chargedem_core::System;
use rand::{Rng, SeedableRng};

fn staleness(sys: &mut System) -> f64 {
    let (fresh, used) = sys.coulomb_staleness().unwrap();
    let num: f64 = fresh.iter().zip(&used).map(|(a, b)| (0..3).map(|c| (a[c] - b[c]).powi(2)).sum::<f64>()).sum();
    let den: f64 = fresh.iter().map(|a| a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sum();
    (num / den).sqrt()
}

#[test]
fn auto_update_keeps_staleness_below_half_the_target_and_restores_bit_for_bit() {
    let mut sys = bed::charged(bed::small_bed(), UpdatePolicy::Auto);
    assert!(matches!(sys.coulomb().unwrap().state().policy, UpdatePolicy::Relative { .. }));
    sys.step(200).unwrap();
    let snap = sys.snapshot();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let (ev0, st0) = { let s = sys.coulomb().unwrap().state(); (s.evaluations, s.steps) };
    let mut worst: f64 = 0.0;
    for _ in 0..30 {
        sys.step(rng.gen_range(1..=40)).unwrap();
        worst = worst.max(staleness(&mut sys));
    }
    let s = sys.coulomb().unwrap().state();
    let (evals, steps) = (s.evaluations - ev0, s.steps - st0);
    assert!(evals < steps, "the update must skip steps: {evals} evaluations in {steps} steps");
    assert!(worst < 0.5e-4, "worst rms staleness {worst:e} is not below half the target 1e-4");

    // Continuation from the snapshot (restored with two threads) is bit-identical.
    let mut a = System::restore(snap.clone(), sys.params().clone()).unwrap();
    let mut p2 = sys.params().clone();
    p2.threads = 2;
    let mut b = System::restore(snap, p2).unwrap();
    a.step(150).unwrap();
    let mid = a.snapshot();
    a.step(150).unwrap();
    b.step(150).unwrap();
    let mut c = System::restore(mid, sys.params().clone()).unwrap();
    b.step(150).unwrap();
    c.step(150).unwrap();
    assert_eq!(a.state.position, b.state.position);
    assert_eq!(a.state.force, b.state.force);
    assert_eq!(a.state.position, c.state.position);
    assert_eq!(a.state.force, c.state.force);
    assert_eq!(a.coulomb().unwrap().state().evaluations, c.coulomb().unwrap().state().evaluations);
}
