//! Conservation of linear momentum in a periodic box, bit-for-bit reproducibility with 1 and 2
//! threads, and bit-identical continuation from a snapshot.

mod common;
use common::*;

use chargedem_core::builder::{build_walled_bed, BedParams};
use chargedem_core::domain::Domain;
use chargedem_core::state::{Kind, ParticleState};
use chargedem_core::system::System;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn periodic_gas(n: usize, seed: u64) -> (ParticleState, Domain) {
    let l = 14.0 * RBAR;
    let domain = Domain::periodic(l, l, l).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut grains: Vec<(Kind, [f64; 3], [f64; 3], f64)> = Vec::new();
    // Simple cubic start, random velocities with a net drift so that P is not zero.
    let per = (n as f64).cbrt().ceil() as usize;
    let a = l / per as f64;
    'outer: for ix in 0..per {
        for iy in 0..per {
            for iz in 0..per {
                if grains.len() == n {
                    break 'outer;
                }
                let v = [0.02 * (rng.gen::<f64>() - 0.5) + 3e-3, 0.02 * (rng.gen::<f64>() - 0.5), 0.02 * (rng.gen::<f64>() - 0.5) - 1e-3];
                grains.push((Kind::Free, [(ix as f64 + 0.5) * a, (iy as f64 + 0.5) * a, (iz as f64 + 0.5) * a], v, RBAR * (0.9 + 0.2 * rng.gen::<f64>())));
            }
        }
    }
    (state(&grains), domain)
}

#[test]
fn periodic_box_conserves_linear_momentum() {
    let (s, d) = periodic_gas(125, 3);
    let mut sys = System::new(s, d, params(1)).unwrap();
    let momentum = |s: &System| -> [f64; 3] {
        let mut p = [0.0; 3];
        for i in 0..s.state.len() {
            for a in 0..3 {
                p[a] += s.state.mass[i] * s.state.velocity[i][a];
            }
        }
        p
    };
    let p0 = momentum(&sys);
    let mut collisions = 0usize;
    for _ in 0..100 {
        sys.step(1000).unwrap();
        collisions += sys.contact_count();
    }
    assert!(collisions > 100, "the gas must collide ({collisions} contacts sampled)");
    assert!(sys.neighbor_list().builds > 5);
    let p1 = momentum(&sys);
    let dp = norm([p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2]]) / norm(p0);
    assert!(dp < 1e-12, "relative momentum drift {dp}");
}

fn sheared_bed(threads: usize) -> System {
    let p = BedParams { n_free: 300, radius_mean: RBAR, radius_rel_sd: 0.05, density: 2400.0, lx: 14.0 * RBAR, ly: 14.0 * RBAR, wall_nx: 7, wall_ny: 7, phi_insert: 0.25 };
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

#[test]
fn time_step_above_tc_over_20_is_refused() {
    let (s, d) = periodic_gas(8, 1);
    let mut p = params(1);
    p.dt = 1e-3;
    let err = System::new(s, d, p).err().expect("must refuse").to_string();
    assert!(err.contains("dt = 1.0000e-3 s") && err.contains("t_c/20 = 4.55"), "{err}");
}
