//! Conservation of linear momentum in a periodic box, bit-for-bit reproducibility with 1 and 2
//! threads, and bit-identical continuation from a snapshot.

mod common;
use common::*;

use chargedem_core::builder::{build_walled_bed, BedParams};
use chargedem_core::domain::Domain;
use chargedem_core::state::Kind;
use chargedem_core::system::System;
use chargedem_core::validation::{periodic_momentum_drift, CaseParams};

#[test]
fn periodic_box_conserves_linear_momentum() {
    let (dp, contacts) = periodic_momentum_drift(&CaseParams::paper(), 125, 100_000, 3).unwrap();
    assert!(contacts > 100, "the gas must collide ({contacts} contacts sampled)");
    assert!(dp < 1e-12, "relative momentum drift {dp}");
}

fn sheared_bed(threads: usize) -> System {
    let p = BedParams { n_free: 300, radius_mean: RBAR, radius_rel_sd: 0.05, density: 2400.0, lx: 14.0 * RBAR, ly: 14.0 * RBAR, wall_nx: 7, wall_ny: 7, phi_insert: 0.25, dimension: 3 };
    let (s, d) = build_walled_bed(&p, 42).unwrap();
    let mut params = params(threads);
    params.gravity = [0.0, 0.0, -0.1];
    let mut sys = System::new(s, d, params).unwrap();
    sys.set_wall_velocity(0, [-0.01, 0.0, 0.0]);
    sys.set_wall_velocity(1, [0.01, 0.0, -1e-3]);
    sys
}

fn assert_same(a: &System, b: &System) {
    assert_eq!(a.step_count, b.step_count);
    for i in 0..a.state.len() {
        for c in 0..3 {
            assert_eq!(a.state.position[i][c].to_bits(), b.state.position[i][c].to_bits(), "position {i},{c}");
            assert_eq!(a.state.velocity[i][c].to_bits(), b.state.velocity[i][c].to_bits(), "velocity {i},{c}");
            assert_eq!(a.state.omega[i][c].to_bits(), b.state.omega[i][c].to_bits(), "omega {i},{c}");
        }
    }
}

#[test]
fn same_trajectory_with_one_and_two_threads_and_after_snapshot() {
    let mut one = sheared_bed(1);
    let mut two = sheared_bed(2);
    one.step(5_000).unwrap();
    two.step(5_000).unwrap();
    assert_same(&one, &two);
    assert!(one.contact_count() > 50, "the bed must be in contact ({})", one.contact_count());
    let snap = one.snapshot();
    let params = one.params().clone();
    let mut resumed = System::restore(snap, params).unwrap();
    one.step(5_000).unwrap();
    two.step(5_000).unwrap();
    resumed.step(5_000).unwrap();
    assert_same(&one, &two);
    assert_same(&one, &resumed);
}

/// A bed large enough that a step uses the pool (`system::PARALLEL_MIN_PARTICLES`) and the
/// threaded passes split their work (more than `integrate::CHUNK` particles and
/// `contact::TOUCH_CHUNK` near pairs): the same bits with 1 and 2 threads (the threaded
/// scatter sums by owner of the grains, the serial one in pair order; three threads split the
/// grains at two boundaries).
#[test]
fn large_bed_same_trajectory_with_one_two_and_three_threads() {
    use chargedem_core::contact::TOUCH_CHUNK;
    use chargedem_core::integrate::CHUNK;
    let bed = |threads: usize| {
        let p = BedParams { n_free: 10_000, radius_mean: RBAR, radius_rel_sd: 0.05, density: 2400.0, lx: 50.0 * RBAR, ly: 50.0 * RBAR, wall_nx: 25, wall_ny: 25, phi_insert: 0.3, dimension: 3 };
        let (s, d) = build_walled_bed(&p, 7).unwrap();
        let mut params = params(threads);
        params.gravity = [0.0, 0.0, -9.81];
        let mut sys = System::new(s, d, params).unwrap();
        sys.set_wall_velocity(1, [0.01, 0.0, -5e-3]);
        sys
    };
    let (mut one, mut two, mut three) = (bed(1), bed(2), bed(3));
    one.step(400).unwrap();
    two.step(400).unwrap();
    three.step(400).unwrap();
    assert!(one.state.len() > 2 * CHUNK && one.state.len() >= chargedem_core::system::PARALLEL_MIN_PARTICLES, "{} particles", one.state.len());
    let near = one.neighbor_list().near().len();
    assert!(near > 2 * TOUCH_CHUNK, "{near} near pairs");
    assert!(one.contact_count() > 1000, "the bed must be in contact ({})", one.contact_count());
    assert_same(&one, &two);
    assert_same(&one, &three);
}

/// The same with charges and the slab P3M term under the extrapolated update: the threaded
/// Coulomb evaluation (assignment, FFTs, interpolation) and the threaded per-step force sum
/// give the serial bits, including across the evaluations and the extrapolated steps between.
#[test]
fn large_charged_bed_same_trajectory_with_one_and_two_threads() {
    use chargedem_core::electrostatics::term::{Method, UpdatePolicy};
    use chargedem_core::electrostatics::tune::Accuracy;
    let bed = |threads: usize| {
        let (s, d) = charged_walled_bed(10_000, 50.0, 25, 0.3, 7, 3, 1e-13, 5e-14);
        let mut sys = System::new(s, d, params(threads)).unwrap();
        sys.set_wall_velocity(1, [0.01, 0.0, 0.0]);
        let policy = UpdatePolicy::Extrapolated { budget: 2e-5, width: None, max_interval: 8, order: 2 };
        sys.enable_coulomb(Method::P3m, Accuracy::Relative(1e-3), policy).unwrap();
        sys
    };
    let (mut one, mut two) = (bed(1), bed(2));
    one.step(40).unwrap();
    two.step(40).unwrap();
    let evaluations = one.coulomb().unwrap().state().evaluations;
    assert!(evaluations >= 4, "{evaluations} evaluations");
    assert_same(&one, &two);
}

#[test]
fn time_step_above_tc_over_20_is_refused() {
    let r = RBAR;
    let s = state(&[(Kind::Free, [5.0 * r, 5.0 * r, 5.0 * r], [0.0; 3], r)]);
    let d = Domain::periodic(10.0 * r, 10.0 * r, 10.0 * r).unwrap();
    let mut p = params(1);
    p.dt = 1e-3;
    let err = System::new(s, d, p).err().expect("must refuse").to_string();
    assert!(err.contains("dt = 1.0000e-3 s") && err.contains("t_c/20 = 4.55"), "{err}");
}

/// A bed of disks in the x–z plane stays exactly in its plane under gravity, compression and
/// shear: every y equals the plane, v_y = 0, and spins are about y only.
#[test]
fn planar_bed_stays_in_its_plane() {
    let p = BedParams { n_free: 120, radius_mean: RBAR, radius_rel_sd: 0.05, density: 2400.0, lx: 30.0 * RBAR, ly: 20.0 * RBAR, wall_nx: 15, wall_ny: 1, phi_insert: 0.25, dimension: 2 };
    let (s, d) = build_walled_bed(&p, 9).unwrap();
    let plane = 10.0 * RBAR;
    assert!(s.position.iter().all(|x| x[1] == plane));
    let mut params = params(1);
    params.gravity = [0.0, 0.0, -0.1];
    let mut sys = System::new(s, d, params).unwrap();
    sys.set_wall_velocity(0, [-0.01, 0.0, 0.0]);
    sys.set_wall_velocity(1, [0.01, 0.0, -2e-3]);
    sys.step(6_000).unwrap();
    assert!(sys.contact_count() > 20, "the disks must touch ({})", sys.contact_count());
    for i in 0..sys.state.len() {
        assert_eq!(sys.state.position[i][1], plane, "grain {i} left the plane");
        assert_eq!(sys.state.velocity[i][1], 0.0);
        assert_eq!(sys.state.omega[i][0], 0.0);
        assert_eq!(sys.state.omega[i][2], 0.0);
    }
    assert!(sys.state.omega.iter().any(|w| w[1] != 0.0), "friction must spin the disks about y");
}
