//! Physical validation cases with analytic answers, shared by the test suite and by
//! `chargedem validate`. Each case runs a small system and returns what it measured; the
//! callers compare against the analytic value.

use crate::contact::{ContactModel, Friction, HaffWerner, WaltonBraun};
use crate::domain::Domain;
use crate::electrostatics::p3m::{Differentiation, Precision};
use crate::error::Result;
use crate::state::{Kind, ParticleState};
use crate::system::{System, SystemParams};

/// Material and step of a validation case (SI).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CaseParams {
    /// Grain radius R̄ \[m\].
    pub radius: f64,
    /// Grain mass m \[kg\].
    pub mass: f64,
    /// Loading stiffness k_l [N/m].
    pub k_load: f64,
    /// Unloading stiffness k_u [N/m].
    pub k_unload: f64,
    /// Friction coefficient μ \[1\].
    pub mu: f64,
    /// Time step \[s\].
    pub dt: f64,
    /// Moment of inertia factor I/(m R²): 2/5 for spheres, 1/2 for disks.
    pub moment_factor: f64,
}

impl CaseParams {
    /// The paper's grains: R̄ = 0.5 mm, ρ = 2400 kg/m³, k_l = 0.07, k_u = 0.08 N/m, μ = 0.4, dt = 50 µs.
    pub fn paper() -> Self {
        let radius = 5e-4;
        CaseParams { radius, mass: crate::builder::grain_mass(radius, 2400.0), k_load: 0.07, k_unload: 0.08, mu: 0.4, dt: 5e-5, moment_factor: 0.4 }
    }

    /// System parameters with Haff–Werner friction, γ_t = 0.2 m_t/dt.
    pub fn system_params(&self, threads: usize) -> SystemParams {
        let gamma = |m_star: f64| 0.2 * (2.0 / 7.0) * m_star / self.dt;
        SystemParams {
            dt: self.dt,
            skin: 0.2 * self.radius,
            contact: ContactModel {
                normal: WaltonBraun::new(self.k_load, self.k_unload).expect("valid stiffness"),
                friction: Friction::HaffWerner(HaffWerner { mu: self.mu, gamma_grain: gamma(0.5 * self.mass), gamma_wall: gamma(self.mass) }),
            },
            gravity: [0.0; 3],
            drag_time: None,
            threads,
            sort_interval: crate::system::DEFAULT_SORT_INTERVAL,
        }
    }

    fn state(&self, grains: &[(Kind, [f64; 3], [f64; 3], f64)]) -> ParticleState {
        let mut s = ParticleState::default();
        for (k, g) in grains.iter().enumerate() {
            s.push(k as u32, g.0, g.1, g.2, g.3, self.mass, self.moment_factor);
        }
        s
    }
}

fn norm(a: [f64; 3]) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

/// Outcome of a head-on collision.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Collision {
    /// Measured restitution |v_rel after| / |v_rel before| \[1\].
    pub restitution: f64,
    /// Measured time with a non-zero contact force \[s\] (resolution dt).
    pub duration: f64,
    /// Analytic restitution sqrt(k_l/k_u).
    pub expected_restitution: f64,
    /// Analytic duration (π/2)(sqrt(m*/k_l) + sqrt(m*/k_u)) \[s\].
    pub expected_duration: f64,
}

/// Head-on collision at relative speed `speed` [m/s], grain–grain or grain–wall-grain.
///
/// # Errors
/// Propagates a failing step.
pub fn head_on_collision(p: &CaseParams, speed: f64, against_wall: bool) -> Result<Collision> {
    let r = p.radius;
    let gap = 0.02 * r;
    let (grains, domain) = if against_wall {
        let z0 = 5.0 * r;
        (
            vec![(Kind::Free, [5.0 * r, 5.0 * r, z0 + 2.0 * r + gap], [0.0, 0.0, -speed], r), (Kind::WallBottom, [5.0 * r, 5.0 * r, z0], [0.0; 3], r)],
            Domain::slab(20.0 * r, 20.0 * r, [z0, z0 + 20.0 * r])?,
        )
    } else {
        (
            vec![(Kind::Free, [9.0 * r - 0.5 * gap, 10.0 * r, 10.0 * r], [0.5 * speed, 0.0, 0.0], r), (Kind::Free, [11.0 * r + 0.5 * gap, 10.0 * r, 10.0 * r], [-0.5 * speed, 0.0, 0.0], r)],
            Domain::periodic(20.0 * r, 20.0 * r, 20.0 * r)?,
        )
    };
    let mut sys = System::new(p.state(&grains), domain, p.system_params(1))?;
    let rel = |s: &System| {
        let (v, w) = (s.state.velocity[0], s.state.velocity[1]);
        norm([v[0] - w[0], v[1] - w[1], v[2] - w[2]])
    };
    let before = rel(&sys);
    let (mut touching_steps, mut was_touching) = (0u32, false);
    let max_steps = (100.0 * (gap / speed + 1.0 / (p.k_load / p.mass).sqrt()) / p.dt) as u64 + 1000;
    for _ in 0..max_steps {
        sys.step(1)?;
        let touching = norm(sys.state.force[0]) > 0.0;
        touching_steps += touching as u32;
        if was_touching && !touching {
            break;
        }
        was_touching = touching;
    }
    let wb = WaltonBraun::new(p.k_load, p.k_unload)?;
    let m_star = if against_wall { p.mass } else { 0.5 * p.mass };
    Ok(Collision { restitution: rel(&sys) / before, duration: touching_steps as f64 * p.dt, expected_restitution: wb.restitution(), expected_duration: wb.contact_time(m_star) })
}

/// Outcome of the sliding-under-load case.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sliding {
    /// Largest |(|F_t|/(μ F_n)) − 1| over the run \[1\].
    pub worst_friction_ratio_error: f64,
    /// Largest relative deviation of the torque from −l n̂ × F_t \[1\].
    pub worst_torque_error: f64,
    /// Measured acceleration of the grain along the sliding direction [m/s²].
    pub acceleration: f64,
    /// μ F_n / m [m/s²].
    pub expected_acceleration: f64,
    /// Measured spin-up rate |dω/dt| [rad/s²].
    pub spin_up: f64,
    /// l μ F_n / I [rad/s²].
    pub expected_spin_up: f64,
}

/// A grain pressed by a constant load `load` \[N\] onto a wall grain that slides under it at
/// `v_slide` [m/s], for `steps` steps.
///
/// # Errors
/// Propagates a failing step.
pub fn sliding_under_load(p: &CaseParams, load: f64, v_slide: f64, steps: u32) -> Result<Sliding> {
    let r = p.radius;
    let delta = load / p.k_load;
    let z0 = 5.0 * r;
    let grains = vec![(Kind::Free, [5.0 * r, 5.0 * r, z0 + 2.0 * r - delta], [0.0; 3], r), (Kind::WallBottom, [5.0 * r, 5.0 * r, z0], [0.0; 3], r)];
    let mut s0 = p.state(&grains);
    s0.external_force[0] = [0.0, 0.0, -load];
    let mut sys = System::new(s0, Domain::slab(20.0 * r, 20.0 * r, [z0, z0 + 20.0 * r])?, p.system_params(1))?;
    sys.set_wall_velocity(0, [v_slide, 0.0, 0.0]);
    sys.compute_forces()?;
    let (v0, w0) = (sys.state.velocity[0][0], sys.state.omega[0][1]);
    let (mut worst_f, mut worst_t) = (0.0f64, 0.0f64);
    for _ in 0..steps {
        sys.step(1)?;
        let f = sys.state.force[0];
        let fc = [f[0], f[1], f[2] + load];
        let x = &sys.state.position;
        let d = [x[0][0] - x[1][0], x[0][1] - x[1][1], x[0][2] - x[1][2]];
        let dn = norm(d);
        let n = [d[0] / dn, d[1] / dn, d[2] / dn];
        let f_n = fc[0] * n[0] + fc[1] * n[1] + fc[2] * n[2];
        let ft = [fc[0] - f_n * n[0], fc[1] - f_n * n[1], fc[2] - f_n * n[2]];
        worst_f = worst_f.max((norm(ft) / (p.mu * f_n) - 1.0).abs());
        let lever = r - 0.5 * (2.0 * r - dn);
        let e = cross(n, ft);
        let tau = sys.state.torque[0];
        let dev = norm([tau[0] + lever * e[0], tau[1] + lever * e[1], tau[2] + lever * e[2]]) / (lever * norm(ft));
        worst_t = worst_t.max(dev);
    }
    let t = steps as f64 * p.dt;
    let lever = r - 0.5 * delta;
    Ok(Sliding {
        worst_friction_ratio_error: worst_f,
        worst_torque_error: worst_t,
        acceleration: (sys.state.velocity[0][0] - v0) / t,
        expected_acceleration: p.mu * load / p.mass,
        spin_up: ((sys.state.omega[0][1] - w0) / t).abs(),
        expected_spin_up: lever * p.mu * load / (p.moment_factor * p.mass * r * r),
    })
}

/// Relative drift of total linear and angular momentum (orbital plus spin) over an oblique,
/// frictional grain–grain impact with spins. Returns (dP/|P|, dL/|L|, steps in contact).
///
/// # Errors
/// Propagates a failing step.
pub fn oblique_impact_momentum(p: &CaseParams) -> Result<(f64, f64, u32)> {
    let r = p.radius;
    let grains = vec![
        (Kind::Free, [8.0 * r, 10.0 * r, 10.0 * r], [0.02, 0.003, -0.001], 1.04 * r),
        (Kind::Free, [10.5 * r, 10.6 * r, 10.3 * r], [-0.01, -0.002, 0.0], 0.95 * r),
    ];
    let mut s0 = p.state(&grains);
    s0.omega[0] = [3.0, -5.0, 10.0];
    s0.omega[1] = [-20.0, 1.0, 4.0];
    let mut sys = System::new(s0, Domain::periodic(20.0 * r, 20.0 * r, 20.0 * r)?, p.system_params(1))?;
    let (p0, l0) = momenta(&sys);
    let mut contact_steps = 0;
    for _ in 0..2000 {
        sys.step(1)?;
        contact_steps += (norm(sys.state.force[0]) > 0.0) as u32;
    }
    let (p1, l1) = momenta(&sys);
    let dp = norm([p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2]]) / norm(p0);
    let dl = norm([l1[0] - l0[0], l1[1] - l0[1], l1[2] - l0[2]]) / norm(l0);
    Ok((dp, dl, contact_steps))
}

/// Total linear momentum Σ m v and angular momentum Σ (m x × v + I ω) about the origin.
pub fn momenta(s: &System) -> ([f64; 3], [f64; 3]) {
    let (mut p, mut l) = ([0.0; 3], [0.0; 3]);
    for i in 0..s.state.len() {
        if s.state.inv_mass[i] == 0.0 {
            continue;
        }
        let m = s.state.mass[i];
        let (v, x, w) = (s.state.velocity[i], s.state.position[i], s.state.omega[i]);
        let inertia = 1.0 / s.state.inv_inertia[i];
        let orb = cross(x, v);
        for a in 0..3 {
            p[a] += m * v[a];
            l[a] += m * orb[a] + inertia * w[a];
        }
    }
    (p, l)
}

/// Relative drift of the total linear momentum of a frictional gas of `n` grains in a fully
/// periodic box over `steps` steps. Returns (dP/|P|, contacts summed over samples).
///
/// # Errors
/// Propagates a failing step.
pub fn periodic_momentum_drift(p: &CaseParams, n: usize, steps: u64, seed: u64) -> Result<(f64, usize)> {
    use rand::{Rng, SeedableRng};
    let l = 14.0 * p.radius;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let per = (n as f64).cbrt().ceil() as usize;
    let a = l / per as f64;
    let mut grains = Vec::new();
    'outer: for ix in 0..per {
        for iy in 0..per {
            for iz in 0..per {
                if grains.len() == n {
                    break 'outer;
                }
                let v = [0.02 * (rng.gen::<f64>() - 0.5) + 3e-3, 0.02 * (rng.gen::<f64>() - 0.5), 0.02 * (rng.gen::<f64>() - 0.5) - 1e-3];
                let x = [(ix as f64 + 0.5) * a, (iy as f64 + 0.5) * a, (iz as f64 + 0.5) * a];
                grains.push((Kind::Free, x, v, p.radius * (0.9 + 0.2 * rng.gen::<f64>())));
            }
        }
    }
    let mut sys = System::new(p.state(&grains), Domain::periodic(l, l, l)?, p.system_params(1))?;
    let p0 = momenta(&sys).0;
    let mut contacts = 0usize;
    let chunk = (steps / 100).max(1);
    let mut done = 0;
    while done < steps {
        let k = chunk.min(steps - done);
        sys.step(k)?;
        done += k;
        contacts += sys.contact_count();
    }
    let p1 = momenta(&sys).0;
    Ok((norm([p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2]]) / norm(p0), contacts))
}

/// The NaCl Madelung constant M = 1.747564594633 measured with the fully periodic P3M (tight
/// settings, mesh 32³, order 7) on the conventional cubic cell shifted to `origin_frac` (in
/// units of the ion spacing a): E = −(N/2) M k_e q²/a for the 8 ions of the cell.
///
/// # Errors
/// Invalid solver settings.
pub fn madelung_nacl_p3m(origin_frac: [f64; 3], mesh: usize, order: usize) -> Result<f64> {
    use crate::electrostatics::p3m::{Geometry, P3m, P3mParams};
    let (pos, q, a, charge) = nacl_cell(origin_frac);
    let l = 2.0 * a;
    let params = P3mParams { alpha: 4.0 / l, r_cut: 1.6 * l, mesh: [mesh; 3], order, differentiation: Differentiation::Ik, precision: Precision::Double };
    let mut p3m = P3m::new(params, Geometry::cubic(l)).map_err(crate::Error::Setup)?;
    let mut f = vec![[0.0; 3]; 8];
    let e = p3m.try_compute(&pos, &q, &mut f).map_err(crate::Error::Setup)?;
    Ok(-e / (0.5 * 8.0 * crate::units::K_E * charge * charge / a))
}

/// The NaCl Madelung constant from the plain 3D Ewald sum (reference).
///
/// # Errors
/// Invalid solver settings.
pub fn madelung_nacl_ewald(origin_frac: [f64; 3]) -> Result<f64> {
    use crate::electrostatics::ewald3d::Ewald3d;
    let (pos, q, a, charge) = nacl_cell(origin_frac);
    let l = 2.0 * a;
    let ew = Ewald3d::with_tolerance([[l, 0.0, 0.0], [0.0, l, 0.0], [0.0, 0.0, l]], 1e-15).map_err(crate::Error::Setup)?;
    let mut f = vec![[0.0; 3]; 8];
    let e = ew.compute(&pos, &q, &mut f);
    Ok(-e / (0.5 * 8.0 * crate::units::K_E * charge * charge / a))
}

/// Conventional NaCl cell: (positions, charges, spacing a [m], |q| [C]).
fn nacl_cell(origin_frac: [f64; 3]) -> (Vec<[f64; 3]>, Vec<f64>, f64, f64) {
    let (a, charge) = (2.5e-4, 3e-14);
    let mut pos = Vec::new();
    let mut q = Vec::new();
    for i in 0..2 {
        for j in 0..2 {
            for k in 0..2 {
                pos.push([a * (origin_frac[0] + i as f64), a * (origin_frac[1] + j as f64), a * (origin_frac[2] + k as f64)]);
                q.push(if (i + j + k) % 2 == 0 { charge } else { -charge });
            }
        }
    }
    (pos, q, a, charge)
}
