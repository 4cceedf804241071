//! Binary collisions against analytic Walton–Braun results, and momentum balance.

mod common;
use common::*;

use chargedem_core::domain::Domain;
use chargedem_core::state::Kind;
use chargedem_core::system::System;

/// Run a head-on collision; return (restitution, contact duration [s]).
fn head_on(speed: f64, against_wall: bool) -> (f64, f64) {
    let r = RBAR;
    let gap = 0.02 * r;
    let (grains, domain) = if against_wall {
        let z0 = 5.0 * r;
        (
            vec![(Kind::Free, [5.0 * r, 5.0 * r, z0 + 2.0 * r + gap], [0.0, 0.0, -speed], r), (Kind::WallBottom, [5.0 * r, 5.0 * r, z0], [0.0; 3], r)],
            Domain::slab(20.0 * r, 20.0 * r, [z0, z0 + 20.0 * r]).unwrap(),
        )
    } else {
        (
            vec![(Kind::Free, [9.0 * r - 0.5 * gap, 10.0 * r, 10.0 * r], [0.5 * speed, 0.0, 0.0], r), (Kind::Free, [11.0 * r + 0.5 * gap, 10.0 * r, 10.0 * r], [-0.5 * speed, 0.0, 0.0], r)],
            Domain::periodic(20.0 * r, 20.0 * r, 20.0 * r).unwrap(),
        )
    };
    let mut sys = System::new(state(&grains), domain, params(1)).unwrap();
    let rel = |s: &System| -> f64 {
        let v = s.state.velocity[0];
        let w = s.state.velocity[1];
        norm([v[0] - w[0], v[1] - w[1], v[2] - w[2]])
    };
    let before = rel(&sys);
    let mut touching_steps = 0u32;
    let mut was_touching = false;
    for _ in 0..20_000 {
        sys.step(1).unwrap();
        let touching = norm(sys.state.force[0]) > 0.0;
        if touching {
            touching_steps += 1;
        }
        if was_touching && !touching {
            break;
        }
        was_touching = touching;
    }
    (rel(&sys) / before, touching_steps as f64 * DT)
}

#[test]
fn restitution_and_contact_time_grain_grain_and_grain_wall() {
    let e = (K_L / K_U).sqrt();
    let wb = chargedem_core::contact::WaltonBraun::new(K_L, K_U).unwrap();
    for &against_wall in &[false, true] {
        let m_star = if against_wall { mass() } else { 0.5 * mass() };
        let tc = wb.contact_time(m_star);
        for &v in &[1e-3, 10e-3, 60e-3] {
            let (measured, duration) = head_on(v, against_wall);
            assert!((measured / e - 1.0).abs() < 5e-3, "wall={against_wall} v={v}: e = {measured}, expected {e}");
            assert!((duration / tc - 1.0).abs() < 0.02, "wall={against_wall} v={v}: t_c = {duration}, expected {tc}");
        }
    }
}

fn momenta(s: &System) -> ([f64; 3], [f64; 3]) {
    let mut p = [0.0; 3];
    let mut l = [0.0; 3];
    for i in 0..s.state.len() {
        let m = s.state.mass[i];
        let v = s.state.velocity[i];
        let x = s.state.position[i];
        let spin = s.state.omega[i];
        let inertia = 1.0 / s.state.inv_inertia[i];
        let orb = cross(x, v);
        for a in 0..3 {
            p[a] += m * v[a];
            l[a] += m * orb[a] + inertia * spin[a];
        }
    }
    (p, l)
}

#[test]
fn oblique_impact_conserves_linear_and_angular_momentum() {
    let r = RBAR;
    let grains = vec![
        (Kind::Free, [8.0 * r, 10.0 * r, 10.0 * r], [0.02, 0.003, -0.001], 1.04 * r),
        (Kind::Free, [10.5 * r, 10.6 * r, 10.3 * r], [-0.01, -0.002, 0.0], 0.95 * r),
    ];
    let mut s0 = state(&grains);
    s0.omega[0] = [3.0, -5.0, 10.0];
    s0.omega[1] = [-20.0, 1.0, 4.0];
    let mut sys = System::new(s0, Domain::periodic(20.0 * r, 20.0 * r, 20.0 * r).unwrap(), params(1)).unwrap();
    let (p0, l0) = momenta(&sys);
    let mut contact_steps = 0;
    for _ in 0..2000 {
        sys.step(1).unwrap();
        if norm(sys.state.force[0]) > 0.0 {
            contact_steps += 1;
        }
    }
    assert!(contact_steps > 50, "the grains must collide (contact for {contact_steps} steps)");
    let (p1, l1) = momenta(&sys);
    let dp = norm([p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2]]) / norm(p0);
    let dl = norm([l1[0] - l0[0], l1[1] - l0[1], l1[2] - l0[2]]) / norm(l0);
    assert!(dp < 1e-12, "linear momentum drift {dp}");
    assert!(dl < 1e-12, "angular momentum drift {dl}");
    // The collision transferred spin: friction acted.
    assert!((sys.state.omega[0][0] - 3.0).abs() > 1e-3);
}

/// A grain pressed by a constant load F_n onto a wall grain that slides under it: the
/// tangential contact force is μ F_n, the torque is −l n̂ × F_t, and the grain accelerates at
/// μ F_n / m and spins up at l μ F_n / I.
#[test]
fn sliding_under_load_gives_mu_fn_and_matching_torque() {
    let r = RBAR;
    let f_load = 1e-6;
    let delta = f_load / K_L;
    let z0 = 5.0 * r;
    let v_slide = 5e-3;
    let grains = vec![(Kind::Free, [5.0 * r, 5.0 * r, z0 + 2.0 * r - delta], [0.0; 3], r), (Kind::WallBottom, [5.0 * r, 5.0 * r, z0], [v_slide, 0.0, 0.0], r)];
    let mut s0 = state(&grains);
    s0.external_force[0] = [0.0, 0.0, -f_load];
    let mut sys = System::new(s0, Domain::slab(20.0 * r, 20.0 * r, [z0, z0 + 20.0 * r]).unwrap(), params(1)).unwrap();
    sys.set_wall_velocity(0, [v_slide, 0.0, 0.0]);
    sys.compute_forces();
    let v_start = sys.state.velocity[0][0];
    let w_start = sys.state.omega[0][1];
    let steps = 10;
    for _ in 0..steps {
        sys.step(1).unwrap();
        let f = sys.state.force[0];
        let fc = [f[0], f[1], f[2] + f_load];
        let d = [sys.state.position[0][0] - sys.state.position[1][0], sys.state.position[0][1] - sys.state.position[1][1], sys.state.position[0][2] - sys.state.position[1][2]];
        let n = [d[0] / norm(d), d[1] / norm(d), d[2] / norm(d)];
        let f_n = dot(fc, n);
        let ft = [fc[0] - f_n * n[0], fc[1] - f_n * n[1], fc[2] - f_n * n[2]];
        assert!((norm(ft) / (0.4 * f_n) - 1.0).abs() < 1e-2, "|F_t|/(mu F_n) = {}", norm(ft) / (0.4 * f_n));
        assert!((f_n / f_load - 1.0).abs() < 1e-2, "normal force {f_n} vs load {f_load}");
        let l = r - 0.5 * (2.0 * r - norm(d));
        let expected = cross(n, ft);
        let tau = sys.state.torque[0];
        for a in 0..3 {
            assert!((tau[a] + l * expected[a]).abs() <= 1e-9 * l * norm(ft), "torque {:?} vs {:?}", tau, expected);
        }
    }
    let t = steps as f64 * DT;
    let a = (sys.state.velocity[0][0] - v_start) / t;
    let a_expected = 0.4 * f_load / mass();
    assert!((a / a_expected - 1.0).abs() < 1e-2, "acceleration {a} vs mu F_n/m = {a_expected}");
    let alpha = -(sys.state.omega[0][1] - w_start) / t; // the wall drags the bottom along +x: spin about -y
    let lever = r - 0.5 * delta;
    let alpha_expected = lever * 0.4 * f_load / (0.4 * mass() * r * r);
    assert!((alpha / alpha_expected - 1.0).abs() < 1e-2, "spin-up {alpha} vs {alpha_expected}");
}
