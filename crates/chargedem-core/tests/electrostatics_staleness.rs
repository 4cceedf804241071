//! The adaptive Coulomb update (`UpdatePolicy::Auto`, which resolves to the `Relative`
//! criterion with a per-step mean field) keeps the staleness of the forces in use below half
//! the accuracy target on the thin small bed of the Python test (N = 300, L = 14 R̄, v_s = 10),
//! skips steps, and continues bit for bit from a snapshot.

#[path = "../examples/common/bed.rs"]
mod bed;

use chargedem_core::electrostatics::ewald2d::Ewald2d;
use chargedem_core::electrostatics::term::{staleness_budget, UpdatePolicy};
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

/// Relative rms difference of the forces in use from the exact 2D Ewald forces on the same
/// charges.
fn total_error(sys: &System) -> f64 {
    let c = sys.coulomb().unwrap();
    let pos: Vec<[f64; 3]> = c.charged().iter().map(|&i| sys.state.position[i as usize]).collect();
    let q: Vec<f64> = c.charged().iter().map(|&i| sys.state.charge[i as usize]).collect();
    let mut exact = vec![[0.0; 3]; q.len()];
    Ewald2d::with_tolerance(sys.domain.lx, sys.domain.ly, 1e-12).unwrap().compute(&pos, &q, &mut exact);
    let used = c.applied_forces();
    let num: f64 = exact.iter().zip(&used).map(|(a, b)| (0..3).map(|k| (a[k] - b[k]).powi(2)).sum::<f64>()).sum();
    let den: f64 = exact.iter().map(|a| a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sum();
    (num / den).sqrt()
}

/// `AutoExtrapolated`: the budget is what the target leaves beside P3M's predicted error; the
/// controller's intervals grow past those of `Relative`; the forces in use stay within the
/// accuracy target of the exact 2D Ewald forces at every probe (the solver's error and the
/// staleness together) and within the budget of the fresh forces; the error the controller
/// measures at each evaluation is within its budget on average; and a continuation from a
/// snapshot (mid-interval, with two threads) is bit-identical.
#[test]
fn extrapolated_update_keeps_the_total_error_within_the_target_with_longer_intervals_and_restores_bit_for_bit() {
    let mut relative = bed::charged(bed::small_bed(), UpdatePolicy::Auto);
    let mut sys = bed::charged(bed::small_bed(), UpdatePolicy::AutoExtrapolated);
    let UpdatePolicy::Extrapolated { budget, .. } = sys.coulomb().unwrap().state().policy else { panic!("AutoExtrapolated did not resolve") };
    // The target is 1e-4 of the rms force of the first evaluation.
    let f = &sys.coulomb().unwrap().state().forces;
    let rms = (f.iter().map(|v| v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sum::<f64>() / f.len() as f64).sqrt();
    let report = sys.coulomb().unwrap().report().unwrap();
    let s = report.predicted_rms_error_newton / report.target_newton;
    assert!(s > 0.1 && s < 0.9, "predicted P3M error {s} of the target: this bed should leave a budget between the floor and the target");
    let expected = (1.0 - s * s).sqrt() * 1e-4 * rms;
    assert!((budget / expected - 1.0).abs() < 1e-12, "budget {budget:e} N, expected √(1 − {s:.3}²) of the target = {expected:e} N");
    assert_eq!(budget, staleness_budget(1e-4 * rms, Some(s)));
    sys.step(200).unwrap();
    relative.step(200).unwrap();
    let snap = sys.snapshot();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let (ev0, st0) = { let s = sys.coulomb().unwrap().state(); (s.evaluations, s.steps) };
    let rel0 = relative.coulomb().unwrap().state().evaluations;
    let (mut worst, mut worst_total): (f64, f64) = (0.0, 0.0);
    let mut controller_errors = Vec::new();
    for _ in 0..30 {
        let k = rng.gen_range(1..=40);
        sys.step(k).unwrap();
        relative.step(k).unwrap();
        worst = worst.max(staleness(&mut sys));
        worst_total = worst_total.max(total_error(&sys));
        controller_errors.push(sys.coulomb().unwrap().state().extrapolation.as_ref().unwrap().last_error);
    }
    eprintln!("budget {:.3e} of the rms force; worst staleness {worst:.3e}, worst total error against Ewald2d {worst_total:.3e}", budget / rms);
    let s = sys.coulomb().unwrap().state();
    let (evals, steps) = (s.evaluations - ev0, s.steps - st0);
    let rel_evals = relative.coulomb().unwrap().state().evaluations - rel0;
    assert!(3 * evals < rel_evals, "extrapolated: {evals} evaluations in {steps} steps; relative: {rel_evals} (expected at least 3x fewer)");
    assert!(worst < budget / rms, "worst rms staleness {worst:e} is not below the budget {:e}", budget / rms);
    assert!(worst_total < 1e-4, "worst rms error of the forces in use against the exact forces {worst_total:e} is not below the target 1e-4");
    let mean_err = controller_errors.iter().sum::<f64>() / controller_errors.len() as f64;
    assert!(mean_err < budget, "mean measured end-of-interval error {mean_err:e} N exceeds the budget {budget:e} N");

    let mut a = System::restore(snap.clone(), sys.params().clone()).unwrap();
    let mut p2 = sys.params().clone();
    p2.threads = 2;
    let mut b = System::restore(snap, p2).unwrap();
    a.step(137).unwrap();
    let mid = a.snapshot();
    a.step(150).unwrap();
    b.step(137).unwrap();
    b.step(150).unwrap();
    let mut c = System::restore(mid, sys.params().clone()).unwrap();
    c.step(150).unwrap();
    assert_eq!(a.state.position, b.state.position);
    assert_eq!(a.state.force, b.state.force);
    assert_eq!(a.state.position, c.state.position);
    assert_eq!(a.state.force, c.state.force);
    assert_eq!(a.coulomb().unwrap().state(), c.coulomb().unwrap().state());
}

/// A saved extrapolation state that cannot be continued is refused with a clear message: an
/// order other than 1 or 2, and stored forces of the wrong length (which would otherwise
/// leave some charges without their extrapolated force).
#[test]
fn restore_refuses_a_bad_extrapolation_state() {
    let mut sys = bed::charged(bed::small_bed(), UpdatePolicy::AutoExtrapolated);
    sys.step(60).unwrap();
    let snap = sys.snapshot();
    let params = sys.params().clone();
    let mut bad_order = snap.clone();
    let cs = bad_order.coulomb.as_mut().unwrap();
    let UpdatePolicy::Extrapolated { budget, width, max_interval, order } = cs.policy else { panic!("AutoExtrapolated did not resolve") };
    assert_eq!(order, 2);
    cs.policy = UpdatePolicy::Extrapolated { budget, width, max_interval, order: 3 };
    let err = System::restore(bad_order, params.clone()).err().expect("order 3 must be refused").to_string();
    assert!(err.contains("extrapolation_order") && err.contains('3'), "{err}");
    let mut bad_rows = snap.clone();
    let ex = bad_rows.coulomb.as_mut().unwrap().extrapolation.as_mut().unwrap();
    assert!(!ex.older.is_empty(), "three evaluations by now");
    ex.older.pop();
    let err = System::restore(bad_rows, params.clone()).err().expect("short rows must be refused").to_string();
    assert!(err.contains("older") && err.contains("rows"), "{err}");
    assert!(System::restore(snap, params).is_ok());
}
