//! Shared helpers for the integration tests: the paper's grain and contact parameters.
#![allow(dead_code)]

use chargedem_core::builder::grain_mass;
use chargedem_core::contact::{ContactModel, Friction, HaffWerner, WaltonBraun};
use chargedem_core::state::{Kind, ParticleState};
use chargedem_core::system::SystemParams;

pub const RBAR: f64 = 5e-4;
pub const DT: f64 = 5e-5;
pub const K_L: f64 = 0.07;
pub const K_U: f64 = 0.08;

pub fn mass() -> f64 {
    grain_mass(RBAR, 2400.0)
}

/// Haff–Werner damping 0.2 m_t/dt with m_t = (2/7) m*.
pub fn gamma_t(reduced_mass: f64) -> f64 {
    0.2 * (2.0 / 7.0) * reduced_mass / DT
}

pub fn params(threads: usize) -> SystemParams {
    let m = mass();
    SystemParams {
        dt: DT,
        skin: 0.2 * RBAR,
        contact: ContactModel {
            normal: WaltonBraun::new(K_L, K_U).unwrap(),
            friction: Friction::HaffWerner(HaffWerner { mu: 0.4, gamma_grain: gamma_t(0.5 * m), gamma_wall: gamma_t(m) }),
        },
        gravity: [0.0; 3],
        drag_time: None,
        threads,
        sort_interval: chargedem_core::system::DEFAULT_SORT_INTERVAL,
    }
}

/// A state from (kind, position, velocity, radius) tuples, ids 0..n.
pub fn state(grains: &[(Kind, [f64; 3], [f64; 3], f64)]) -> ParticleState {
    let mut s = ParticleState::default();
    for (k, g) in grains.iter().enumerate() {
        s.push(k as u32, g.0, g.1, g.2, g.3, mass(), 0.4);
    }
    s
}

pub fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

pub fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

pub fn norm(a: [f64; 3]) -> f64 {
    dot(a, a).sqrt()
}

/// A walled bed of `n_free` grains inserted dilute (φ = `phi_insert`) in a box `side` R̄ wide
/// with `walls` × `walls` grains per wall (seed `seed`), the free grains charged `strong` [C]
/// on every `every`-th index and `weak` [C] on the others.
#[allow(clippy::too_many_arguments)]
pub fn charged_walled_bed(n_free: usize, side: f64, walls: usize, phi_insert: f64, seed: u64, every: usize, strong: f64, weak: f64) -> (ParticleState, chargedem_core::domain::Domain) {
    use chargedem_core::builder::{build_walled_bed, BedParams};
    let p = BedParams { n_free, radius_mean: RBAR, radius_rel_sd: 0.05, density: 2400.0, lx: side * RBAR, ly: side * RBAR, wall_nx: walls, wall_ny: walls, phi_insert, dimension: 3 };
    let (mut s, d) = build_walled_bed(&p, seed).unwrap();
    for i in 0..s.len() {
        if s.kind[i] == Kind::Free {
            s.charge[i] = if i % every == 0 { strong } else { weak };
        }
    }
    (s, d)
}
