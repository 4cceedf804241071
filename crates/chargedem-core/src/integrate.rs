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
    // Lees–Edwards: the image offset Δ grows by γ̇ L_z dt (wrapped only at a rebuild).
    domain.advance_shear(dt);
}

/// Which lists the displacements since their reference positions invalidate (see
/// [`kick_drift_check`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Stale {
    /// Some particle moved more than the Verlet-list limit.
    pub list: bool,
    /// Some particle moved more than the near-list limit.
    pub near: bool,
}

/// `KICKS` half kicks (1 or 2) and one drift in a single pass over the particles, with the
/// displacement checks of the neighbor lists folded in. Each particle gets exactly the
/// operations of [`kick`] (`KICKS` times) followed by [`drift`], in the same order, so the
/// result is bit-identical to calling them one after the other; two kicks are the closing
/// half kick of one step and the opening one of the next (the forces do not change between).
/// `list_ref`/`near_ref` are the reference positions and `list_limit2`/`near_limit2` the
/// squared displacement limits [m²]; a reference array of the wrong length counts as stale.
#[allow(clippy::too_many_arguments)]
pub fn kick_drift_check<const KICKS: usize>(
    state: &mut ParticleState,
    domain: &mut Domain,
    half_dt: f64,
    dt: f64,
    list_ref: &[[f64; 3]],
    list_limit2: f64,
    near_ref: &[[f64; 3]],
    near_limit2: f64,
) -> Stale {
    let n = state.len();
    let mut stale = Stale { list: list_ref.len() != n, near: near_ref.len() != n };
    let check_list = !stale.list;
    let check_near = !stale.near;
    let wv = domain.wall_velocity;
    let s = &mut *state;
    let (kind, inv_mass, inv_inertia) = (&s.kind[..n], &s.inv_mass[..n], &s.inv_inertia[..n]);
    let (force, torque) = (&s.force[..n], &s.torque[..n]);
    let (velocity, omega, position) = (&mut s.velocity[..n], &mut s.omega[..n], &mut s.position[..n]);
    let (mut far_list, mut far_near) = (false, false);
    for i in 0..n {
        let a = half_dt * inv_mass[i];
        let b = half_dt * inv_inertia[i];
        let f = force[i];
        let t = torque[i];
        let mut v = velocity[i];
        let mut w = omega[i];
        for _ in 0..KICKS {
            v[0] += a * f[0];
            v[1] += a * f[1];
            v[2] += a * f[2];
            w[0] += b * t[0];
            w[1] += b * t[1];
            w[2] += b * t[2];
        }
        omega[i] = w;
        match kind[i] {
            Kind::Free => {}
            Kind::WallBottom => v = wv[0],
            Kind::WallTop => v = wv[1],
        }
        velocity[i] = v;
        let x = &mut position[i];
        x[0] += dt * v[0];
        x[1] += dt * v[1];
        x[2] += dt * v[2];
        let x = *x;
        if check_list {
            let r = list_ref[i];
            let d = [x[0] - r[0], x[1] - r[1], x[2] - r[2]];
            far_list |= d[0] * d[0] + d[1] * d[1] + d[2] * d[2] > list_limit2;
        }
        if check_near {
            let r = near_ref[i];
            let d = [x[0] - r[0], x[1] - r[1], x[2] - r[2]];
            far_near |= d[0] * d[0] + d[1] * d[1] + d[2] * d[2] > near_limit2;
        }
    }
    for w in 0..2 {
        domain.wall_z[w] += dt * domain.wall_velocity[w][2];
    }
    // Lees–Edwards: the image offset Δ grows by γ̇ L_z dt (wrapped only at a rebuild).
    domain.advance_shear(dt);
    stale.list |= far_list;
    stale.near |= far_near;
    stale
}
