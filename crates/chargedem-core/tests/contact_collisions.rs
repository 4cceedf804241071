//! Binary collisions against analytic Walton–Braun results, friction under load, and momentum
//! balance (the cases of `chargedem validate`).

use chargedem_core::validation::{head_on_collision, oblique_impact_momentum, sliding_under_load, CaseParams};

#[test]
fn restitution_and_contact_time_grain_grain_and_grain_wall() {
    let p = CaseParams::paper();
    for &against_wall in &[false, true] {
        for &v in &[1e-3, 10e-3, 60e-3] {
            let c = head_on_collision(&p, v, against_wall).unwrap();
            assert!((c.restitution / c.expected_restitution - 1.0).abs() < 5e-3, "wall={against_wall} v={v}: {c:?}");
            assert!((c.duration / c.expected_duration - 1.0).abs() < 0.02, "wall={against_wall} v={v}: {c:?}");
        }
    }
}

#[test]
fn oblique_impact_conserves_linear_and_angular_momentum() {
    let (dp, dl, contact_steps) = oblique_impact_momentum(&CaseParams::paper()).unwrap();
    assert!(contact_steps > 50, "the grains must collide (contact for {contact_steps} steps)");
    assert!(dp < 1e-12, "linear momentum drift {dp}");
    assert!(dl < 1e-12, "angular momentum drift {dl}");
}

#[test]
fn sliding_under_load_gives_mu_fn_and_matching_torque() {
    let s = sliding_under_load(&CaseParams::paper(), 1e-6, 5e-3, 10).unwrap();
    assert!(s.worst_friction_ratio_error < 1e-2, "{s:?}");
    assert!(s.worst_torque_error < 1e-9, "{s:?}");
    assert!((s.acceleration / s.expected_acceleration - 1.0).abs() < 1e-2, "{s:?}");
    assert!((s.spin_up / s.expected_spin_up - 1.0).abs() < 1e-2, "{s:?}");
}

/// Disks (2D beds): the same laws with I = (1/2) m R²; the collision happens in the x–z plane
/// and the spin-up under sliding follows l μ F_n / I with the disk's inertia.
#[test]
fn disks_restitution_and_sliding() {
    let p = CaseParams { moment_factor: 0.5, ..CaseParams::paper() };
    for &v in &[1e-3, 60e-3] {
        let c = head_on_collision(&p, v, true).unwrap();
        assert!((c.restitution / c.expected_restitution - 1.0).abs() < 5e-3, "{c:?}");
        assert!((c.duration / c.expected_duration - 1.0).abs() < 0.02, "{c:?}");
    }
    let s = sliding_under_load(&p, 1e-6, 5e-3, 10).unwrap();
    assert!(s.worst_friction_ratio_error < 1e-2, "{s:?}");
    assert!((s.spin_up / s.expected_spin_up - 1.0).abs() < 1e-2, "{s:?}");
    assert!((s.acceleration / s.expected_acceleration - 1.0).abs() < 1e-2, "{s:?}");
}
