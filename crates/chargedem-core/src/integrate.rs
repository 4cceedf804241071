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

/// Particles per task of the threaded pass: a fixed size, so that the work split (and with it
/// nothing else: every particle's arithmetic is its own) does not depend on the thread count.
pub const CHUNK: usize = 2048;

/// `KICKS` half kicks (1 or 2) and one drift in a single pass over the particles, with the
/// displacement checks of the neighbor lists folded in. Each particle gets exactly the
/// operations of [`kick`] (`KICKS` times) followed by [`drift`], in the same order, so the
/// result is bit-identical to calling them one after the other; two kicks are the closing
/// half kick of one step and the opening one of the next (the forces do not change between).
/// `list_ref`/`near_ref` are the reference positions and `list_limit2`/`near_limit2` the
/// squared displacement limits \[m²\]; a reference array of the wrong length counts as stale,
/// and a limit of +∞ is never exceeded, so that reference array is not read (24 bytes per
/// particle less to stream).
/// With a `pool`, runs of [`CHUNK`] particles go to its threads (the same bits: nothing is
/// summed across particles, and the stale flags are ORed).
///
/// With `body = Some(load)` the same pass then sets, once a particle's kicks have used them,
/// its force to the body force of the next evaluation, F = m g + F_ext for free grains and 0
/// for wall grains (gravity g (3,) [m/s²]), and its torque to 0: the bits of the separate pass
/// that `System` otherwise runs before the contacts, without a second trip through the force
/// arrays. Only for loads that do not depend on the velocity (no drag).
/// [`BodyLoad::external`] false promises that every F_ext is zero: the pass then does not read
/// them (24 bytes per particle; the same bits, since the sum is taken after a leading `0.0 +`,
/// which gives a zero the same sign either way).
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
    body: Option<BodyLoad>,
    pool: Option<&rayon::ThreadPool>,
) -> Stale {
    use rayon::prelude::*;
    let n = state.len();
    let mut stale = Stale { list: list_ref.len() != n, near: near_ref.len() != n };
    // No displacement exceeds an infinite limit (a NaN d² is passed over in any case): such a
    // list is not read.
    let check_list = !stale.list && list_limit2 < f64::INFINITY;
    let limits = Limits { list: check_list.then_some((list_ref, list_limit2)), near: (!stale.near).then_some((near_ref, near_limit2)) };
    let wv = domain.wall_velocity;
    let s = &mut *state;
    let (kind, inv_mass, inv_inertia) = (&s.kind[..n], &s.inv_mass[..n], &s.inv_inertia[..n]);
    let (mass, external) = (&s.mass[..n], &s.external_force[..n]);
    let (force, torque) = (&mut s.force[..n], &mut s.torque[..n]);
    let (velocity, omega, position) = (&mut s.velocity[..n], &mut s.omega[..n], &mut s.position[..n]);
    let consts = KickDrift { half_dt, dt, wv, body };
    let (far_list, far_near) = match pool {
        Some(pool) if n > CHUNK => pool.install(|| {
            velocity
                .par_chunks_mut(CHUNK)
                .zip(omega.par_chunks_mut(CHUNK))
                .zip(position.par_chunks_mut(CHUNK))
                .zip(force.par_chunks_mut(CHUNK).zip(torque.par_chunks_mut(CHUNK)))
                .enumerate()
                .map(|(c, (((v, w), x), (f, t)))| {
                    let lo = c * CHUNK;
                    let hi = lo + v.len();
                    let inputs = Inputs { kind: &kind[lo..hi], inv_mass: &inv_mass[lo..hi], inv_inertia: &inv_inertia[lo..hi], mass: &mass[lo..hi], external: &external[lo..hi] };
                    kick_drift_rows::<KICKS>(&consts, &inputs, f, t, v, w, x, &limits, lo)
                })
                .reduce(|| (false, false), |a, b| (a.0 | b.0, a.1 | b.1))
        }),
        _ => {
            let inputs = Inputs { kind, inv_mass, inv_inertia, mass, external };
            kick_drift_rows::<KICKS>(&consts, &inputs, force, torque, velocity, omega, position, &limits, 0)
        }
    };
    for w in 0..2 {
        domain.wall_z[w] += dt * domain.wall_velocity[w][2];
    }
    // Lees–Edwards: the image offset Δ grows by γ̇ L_z dt (wrapped only at a rebuild).
    domain.advance_shear(dt);
    stale.list |= far_list;
    stale.near |= far_near;
    stale
}

/// The load that does not depend on the motion: m g + F_ext \[N\] on a free grain of mass `mass`
/// \[kg\] (gravity `g` (3,) [m/s²], constant external force `external` (3,) \[N\]), 0 on a wall
/// grain. Added to zero, as the force sums start from zero: the one expression both the
/// kick–drift pass and `System`'s body-force pass use, so that they give the same bits.
#[inline(always)]
pub fn body_force(kind: Kind, mass: f64, g: [f64; 3], external: [f64; 3]) -> [f64; 3] {
    match kind {
        Kind::Free => [0.0 + (mass * g[0] + external[0]), 0.0 + (mass * g[1] + external[1]), 0.0 + (mass * g[2] + external[2])],
        _ => [0.0; 3],
    }
}

/// The body load that [`kick_drift_check`] sets for the next evaluation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyLoad {
    /// Gravity g (3,) [m/s²].
    pub gravity: [f64; 3],
    /// Whether some grain has a non-zero constant external force (false: all are zero and
    /// are not read).
    pub external: bool,
}

impl BodyLoad {
    /// The load of gravity `g` [m/s²] and the external forces of `state`, checked once.
    pub fn of(g: [f64; 3], state: &ParticleState) -> BodyLoad {
        BodyLoad { gravity: g, external: state.external_force.iter().any(|f| f.iter().any(|&v| v != 0.0)) }
    }
}

struct KickDrift {
    half_dt: f64,
    dt: f64,
    wv: [[f64; 3]; 2],
    /// The load when the pass sets the body forces.
    body: Option<BodyLoad>,
}

struct Inputs<'a> {
    kind: &'a [Kind],
    inv_mass: &'a [f64],
    inv_inertia: &'a [f64],
    mass: &'a [f64],
    external: &'a [[f64; 3]],
}

/// Reference positions (whole arrays) and squared limits [m²] of the lists still to check.
struct Limits<'a> {
    list: Option<(&'a [[f64; 3]], f64)>,
    near: Option<(&'a [[f64; 3]], f64)>,
}

/// The pass of [`kick_drift_check`] over one run of particles, `lo` the index of its first;
/// returns whether some particle is past the list and the near-list limits; sets the body
/// forces and clears the torques when `c.body` is given (the same for every particle: a
/// branch that is always predicted).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn kick_drift_rows<const KICKS: usize>(
    c: &KickDrift,
    inp: &Inputs,
    force: &mut [[f64; 3]],
    torque: &mut [[f64; 3]],
    velocity: &mut [[f64; 3]],
    omega: &mut [[f64; 3]],
    position: &mut [[f64; 3]],
    limits: &Limits,
    lo: usize,
) -> (bool, bool) {
    let m = velocity.len();
    let (kind, inv_mass, inv_inertia, mass, external) = (&inp.kind[..m], &inp.inv_mass[..m], &inp.inv_inertia[..m], &inp.mass[..m], &inp.external[..m]);
    let (force, torque, omega, position) = (&mut force[..m], &mut torque[..m], &mut omega[..m], &mut position[..m]);
    let list = limits.list.map(|(r, l)| (&r[lo..lo + m], l));
    let near = limits.near.map(|(r, l)| (&r[lo..lo + m], l));
    // Largest squared displacements, compared once after the loop: a running maximum stays in
    // a register, where `far |= d² > l²` went through the stack on every particle.
    let (mut list_d2, mut near_d2) = (0.0f64, 0.0f64);
    for i in 0..m {
        let a = c.half_dt * inv_mass[i];
        let b = c.half_dt * inv_inertia[i];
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
        if let Some(load) = c.body {
            let e = if load.external { external[i] } else { [0.0; 3] };
            force[i] = body_force(kind[i], mass[i], load.gravity, e);
            torque[i] = [0.0; 3];
        }
        match kind[i] {
            Kind::Free => {}
            Kind::WallBottom => v = c.wv[0],
            Kind::WallTop => v = c.wv[1],
        }
        velocity[i] = v;
        let x = &mut position[i];
        x[0] += c.dt * v[0];
        x[1] += c.dt * v[1];
        x[2] += c.dt * v[2];
        let x = *x;
        if let Some((r, _)) = list {
            let r = r[i];
            let d = [x[0] - r[0], x[1] - r[1], x[2] - r[2]];
            let d2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
            // One `maxsd` (a NaN d² is passed over, as `d² > l²` would be): f64::max's NaN
            // handling put a compare and a blend on the loop-carried chain.
            list_d2 = if d2 > list_d2 { d2 } else { list_d2 };
        }
        if let Some((r, _)) = near {
            let r = r[i];
            let d = [x[0] - r[0], x[1] - r[1], x[2] - r[2]];
            let d2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
            near_d2 = if d2 > near_d2 { d2 } else { near_d2 };
        }
    }
    (list.is_some_and(|(_, l2)| list_d2 > l2), near.is_some_and(|(_, l2)| near_d2 > l2))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// 5000 particles (three chunks, walls among them): the fused pass gives the bits of two
    /// kicks then a drift, with and without threads, and the same stale flags.
    #[test]
    fn fused_pass_matches_separate_passes_with_and_without_threads() {
        let n = 5000;
        let mut s = ParticleState::default();
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(12345);
        let mut rnd = || rng.gen::<f64>() - 0.5;
        for i in 0..n {
            let kind = match i % 97 {
                0 => Kind::WallBottom,
                1 => Kind::WallTop,
                _ => Kind::Free,
            };
            s.push(i as u32, kind, [rnd(), rnd(), rnd()], [rnd(), rnd(), rnd()], 0.01, 1e-3 * (1.0 + rnd()), 0.4);
            s.force[i] = [rnd(), rnd(), rnd()];
            s.torque[i] = [rnd(), rnd(), rnd()];
        }
        let mut d = Domain::slab(1.0, 1.0, [-1.0, 1.0]).unwrap();
        d.wall_velocity = [[0.1, 0.0, 0.0], [-0.1, 0.0, 0.0]];
        let (half, dt) = (0.5e-3, 1e-3);
        let mut serial = (s.clone(), d.clone());
        kick(&mut serial.0, half);
        kick(&mut serial.0, half);
        drift(&mut serial.0, &mut serial.1, dt);
        let reference = s.position.clone();
        // Limits that the largest displacement crosses (list) and does not (near).
        let d2 = |a: &[f64; 3], b: &[f64; 3]| (0..3).map(|k| (a[k] - b[k]).powi(2)).sum::<f64>();
        let max2 = serial.0.position.iter().zip(&reference).map(|(x, r)| d2(x, r)).fold(0.0, f64::max);
        let (l_list, l_near) = (0.25 * max2, 1.21 * max2);
        let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
        for p in [None, Some(&pool)] {
            let (mut st, mut dm) = (s.clone(), d.clone());
            let stale = kick_drift_check::<2>(&mut st, &mut dm, half, dt, &reference, l_list, &reference, l_near, None, p);
            assert_eq!(st.position, serial.0.position);
            assert_eq!(st.velocity, serial.0.velocity);
            assert_eq!(st.omega, serial.0.omega);
            assert_eq!(dm.wall_z, serial.1.wall_z);
            let moved = |l2: f64| st.position.iter().zip(&reference).any(|(x, r)| d2(x, r) > l2);
            assert_eq!(stale, Stale { list: moved(l_list), near: moved(l_near) });
            assert!(stale.list && !stale.near, "the limits must split the particles: {stale:?}");
            // An infinite list limit: never passed, the same motion and near test.
            let (mut st2, mut dm2) = (s.clone(), d.clone());
            let deferred = kick_drift_check::<2>(&mut st2, &mut dm2, half, dt, &reference, f64::INFINITY, &reference, l_near, None, p);
            assert_eq!(deferred, Stale { list: false, near: stale.near });
            assert_eq!((st2.position, st2.velocity, st2.omega), (st.position.clone(), st.velocity.clone(), st.omega.clone()));
        }
        // With the body forces set in the pass: the same motion, and every force the body
        // force of its grain, every torque zero.
        let g = [0.3, -0.2, -9.81];
        for (i, f) in s.external_force.iter_mut().enumerate() {
            *f = [1e-3 * fixed_pattern(i, 0), 1e-3 * fixed_pattern(i, 1), 1e-3 * fixed_pattern(i, 2)];
        }
        for p in [None, Some(&pool)] {
            let (mut st, mut dm) = (s.clone(), d.clone());
            kick_drift_check::<2>(&mut st, &mut dm, half, dt, &reference, l_list, &reference, l_near, Some(BodyLoad::of(g, &s)), p);
            assert_eq!(st.position, serial.0.position);
            assert_eq!(st.velocity, serial.0.velocity);
            assert_eq!(st.omega, serial.0.omega);
            for i in 0..n {
                assert_eq!(st.force[i], body_force(s.kind[i], s.mass[i], g, s.external_force[i]), "force {i}");
                assert_eq!(st.torque[i], [0.0; 3]);
            }
            assert!(st.force.iter().zip(&s.kind).all(|(f, k)| (*k == Kind::Free) == (f[2] != 0.0)));
        }
        // Zero external forces, of either sign, not read: the bits of the full sum, including
        // the sign of every zero component (a gravity with a negative zero).
        let g = [0.0, -0.0, -9.81];
        for (i, f) in s.external_force.iter_mut().enumerate() {
            *f = if i % 2 == 0 { [0.0; 3] } else { [-0.0; 3] };
        }
        let load = BodyLoad::of(g, &s);
        assert!(!load.external);
        for p in [None, Some(&pool)] {
            let (mut st, mut dm) = (s.clone(), d.clone());
            kick_drift_check::<2>(&mut st, &mut dm, half, dt, &reference, l_list, &reference, l_near, Some(load), p);
            for i in 0..n {
                let want = body_force(s.kind[i], s.mass[i], g, s.external_force[i]);
                assert_eq!(st.force[i].map(f64::to_bits), want.map(f64::to_bits), "force {i}");
            }
        }
    }

    fn fixed_pattern(i: usize, c: usize) -> f64 {
        ((i * 7 + c * 13) % 17) as f64 - 8.0
    }
}
