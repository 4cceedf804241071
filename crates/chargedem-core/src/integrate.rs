//! Velocity Verlet for translation and rotation.
//!
//! ```text
//! v ← v + (dt/2) F/m,   ω ← ω + (dt/2) τ/I        (kick)
//! x ← x + dt v                                    (drift)
//! F, τ ← forces(x, v, ω)                          (with v, ω at the half step)
//! v ← v + (dt/2) F/m,   ω ← ω + (dt/2) τ/I        (kick)
//! ```
//!
//! Wall grains have zero inverse mass and inertia, so kicks leave them alone; the drift moves
//! them with the prescribed velocity of their wall. Orientation is not tracked (charges sit at
//! the centres and contacts are spherical), only ω.
//!
//! Reference: M. P. Allen and D. J. Tildesley, *Computer Simulation of Liquids*, 2nd ed. (2017), §3.2.

use crate::domain::Domain;
use crate::state::{Kind, ParticleState};

/// Half kick: v += (dt/2) F/m and ω += (dt/2) τ/I for every particle.
pub fn kick(state: &mut ParticleState, half_dt: f64) {
    let n = state.len();
    for i in 0..n {
        let a = half_dt * state.inv_mass[i];
        let b = half_dt * state.inv_inertia[i];
        let f = state.force[i];
        let t = state.torque[i];
        let v = &mut state.velocity[i];
        v[0] += a * f[0];
        v[1] += a * f[1];
        v[2] += a * f[2];
        let w = &mut state.omega[i];
        w[0] += b * t[0];
        w[1] += b * t[1];
        w[2] += b * t[2];
    }
}

/// Drift: x += dt v for free grains; wall grains take their wall's velocity and move with it.
pub fn drift(state: &mut ParticleState, domain: &mut Domain, dt: f64) {
    for i in 0..state.len() {
        let wall = match state.kind[i] {
            Kind::Free => None,
            Kind::WallBottom => Some(0),
            Kind::WallTop => Some(1),
        };
        if let Some(w) = wall {
            state.velocity[i] = domain.wall_velocity[w];
        }
        let v = state.velocity[i];
        let x = &mut state.position[i];
        x[0] += dt * v[0];
        x[1] += dt * v[1];
        x[2] += dt * v[2];
    }
    for w in 0..2 {
        domain.wall_z[w] += dt * domain.wall_velocity[w][2];
    }
}
