//! The Coulomb force term of a [`crate::System`]: which solver, how often it is evaluated,
//! and the cached forces between evaluations.
//!
//! Electrostatic forces between grains are 1e-3 to 1e-2 of the contact forces and vary on
//! lengths ≥ R̄, so they may be recomputed only when the charges have moved enough since the
//! last evaluation, and reused in between (impulse multiple time stepping). `EveryStep`
//! recomputes every step; `Displacement` when the largest absolute displacement of a charge
//! exceeds a distance.
//!
//! `Relative` (what `Auto` resolves to) looks at what ages the forces. The Coulomb force on a
//! charge is the mean field of the slab, which depends on z only (97 % of the rms force on the
//! reference bed), plus the near field, which depends on positions relative to neighbours.
//! (1) The mean field is recomputed every step, cheaply (O(N), a 1D B-spline mesh in z,
//! smoothed over a width w = 2 d so that it is a smooth function of the positions; see
//! `mean_field`): the cached part is F − F_mf. (2) The rest is recomputed when the rms over
//! neighbor-list pairs of charges of |δr_i − δr_j| exceeds δ_pair = C_PAIR ΔF d/F_near, with
//! ΔF the target rms error [N], F_near = k_e⟨q²⟩/d² and d = (V_occ/N)^{1/3}, or when the
//! q²-weighted rms of δz_i − ⟨δz⟩ exceeds δ_z = C_Z ΔF ε0 A H/(q_rms |Q|) (a guard on the
//! mean-field smoothing; it does not bind on the beds below). rms rather than max, because
//! the target is an rms error: a few fast grains (the layer sliding on a wall) must not set
//! the rate; relative displacements, because a common motion does not age the forces.
//!
//! Calibration (`examples/staleness.rs`: 40 probes at random 1–40 step intervals after a
//! 200-step warm-up, staleness = rms|F_used − F_fresh|/rms|F_fresh|, target 1e-4 relative,
//! v_s = 10). Reference bed (N = 1000, L = 20 R̄, H ≈ 19 R̄) and the thin small bed of the
//! Python test (N = 300, L = 14 R̄, H ≈ 12 R̄):
//!
//! | rule | ref: steps/evaluation | ref: worst staleness | small: steps/eval. | small: worst |
//! |---|---|---|---|---|
//! | previous Auto (max abs. displacement ½ΔF d/F_near) | 4.6 | 5.5e-5 | 2.1 | 7.3e-5 |
//! | Relative, C_PAIR = 0.12 | 5.0 | 3.9e-5 | 2.0 | 2.8e-5 |
//! | Relative, C_PAIR = 0.15 | 6.1 | 4.8e-5 | 2.5 | 5.3e-5 |
//! | `Auto` (C_PAIR = 0.13, C_Z = 2, w = 2d) | 6.0 | 4.9e-5 | 2.0 | 2.8e-5 |
//!
//! `Auto` takes C_PAIR = 0.13, which keeps the worst staleness below half the target on both
//! beds (the previous rule did not); the margin on the reference bed is thin (4.9e-5), 0.12
//! gives 3.9e-5 at 5.0 steps per evaluation. The staleness grows by ~1e-5 of the rms force per step
//! on the reference bed whatever the criterion: at 1e-4 the near field itself ages that fast
//! (the relative displacement of neighbours is as large as the absolute one near the walls),
//! so the gain from the criterion is modest; it is larger at lower accuracy.
//!
//! The slab mesh box height L_z is fixed when the term is created, from the span between the
//! two walls (so that no configuration between the walls can outgrow it) times the gap factor
//! that the tuner chose for the accuracy asked; the solver never re-fits during a run, which
//! keeps a run and its continuation from a checkpoint bit-identical.

use super::direct;
use super::ewald2d::Ewald2d;
use super::line::{Mmm1d, Mmm1dParams};
use super::p3m::assignment::{bspline_weights, MAX_ORDER};
use super::p3m::{fft_friendly, Geometry, P3m, P3mParams};
use super::tune::{tune, Accuracy, TuneReport};
use crate::domain::Domain;
use crate::error::{Error, Result};
use crate::state::ParticleState;

/// Which solver computes the forces.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Method {
    /// P3M with the Ballenegger–Arnold–Cerdà slab correction (the fast solver).
    P3m,
    /// The exact 2D-periodic Ewald sum (reference; O(N²K), small systems only).
    Ewald2d,
    /// MMM1D for charges periodic along x only (2D beds of disks in the x–z plane).
    Mmm1d,
}

/// When the forces are recomputed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum UpdatePolicy {
    /// Every step.
    EveryStep,
    /// When some charge has moved more than this distance [m] since the last evaluation.
    Displacement(f64),
    /// When the displacements since the last evaluation are large *relative to each other*,
    /// in the rms sense of the accuracy target: the rms over neighbor-list pairs of charges
    /// of |δr_i − δr_j| exceeds `pair` [m], or the q²-weighted rms over charges of
    /// δz_i − ⟨δz⟩ exceeds `z` [m] (lateral components of δ by minimum image). A common
    /// motion of neighbours (the streaming of a sheared bed) does not age the forces, and a
    /// few fast grains (rattlers, the layer sliding on a wall) do not set the rate.
    Relative {
        /// Limit on the relative displacement of neighbouring charges [m].
        pair: f64,
        /// Limit on the z displacement relative to the mean z displacement [m].
        z: f64,
        /// Smoothing width of the mean field that is recomputed every step [m] (see
        /// [`CoulombTerm::add_forces`]).
        width: f64,
    },
    /// `Relative`, with the limits chosen from the accuracy (see the module docs); resolved
    /// to a `Relative` when the term is made.
    Auto,
}

/// What is needed to rebuild a term exactly (checkpoints).
#[derive(Debug, Clone, PartialEq)]
pub struct CoulombState {
    /// Solver.
    pub method: Method,
    /// P3M parameters (mesh as in use); unused for Ewald2d.
    pub params: P3mParams,
    /// Mesh box height L_z [m] (P3M) or the Ewald tolerance (Ewald2d).
    pub lz: f64,
    /// Update policy.
    pub policy: UpdatePolicy,
    /// Cached forces on the charged particles [N], in particle order of `charged`.
    pub forces: Vec<[f64; 3]>,
    /// Positions of the charged particles at the last evaluation [m].
    pub reference: Vec<[f64; 3]>,
    /// Energy E_2D of the last evaluation [J].
    pub energy: f64,
    /// Evaluations so far.
    pub evaluations: u64,
    /// Steps since the term was created.
    pub steps: u64,
    /// MMM1D parameters (`Method::Mmm1d` only).
    pub line: Option<Mmm1dParams>,
}

enum Solver {
    P3m(Box<P3m>),
    Ewald2d(Box<Ewald2d>),
    Mmm1d(Box<Mmm1d>),
}

impl Solver {
    /// Overwrite `forces` [N] and return the energy [J]; the P3M box never re-fits.
    fn compute(&mut self, pos: &[[f64; 3]], q: &[f64], forces: &mut [[f64; 3]]) -> Result<f64> {
        match self {
            Solver::P3m(p) => p.try_compute(pos, q, forces).map_err(Error::Unstable),
            Solver::Ewald2d(e) => Ok(e.compute(pos, q, forces)),
            Solver::Mmm1d(m) => Ok(m.compute(pos, q, forces)),
        }
    }
}

/// Coulomb forces between the charged particles (those with q ≠ 0 when the term was made).
pub struct CoulombTerm {
    solver: Solver,
    state: CoulombState,
    charged: Vec<u32>,
    q: Vec<f64>,
    pos: Vec<[f64; 3]>,
    scratch: Vec<[f64; 3]>,
    report: Option<TuneReport>,
    lx: f64,
    ly: f64,
    /// Per particle: displacement since the last evaluation [m] (charged) and 1.0/0.0 for
    /// charged/uncharged, scratch of the `Relative` criterion.
    disp: Vec<[f64; 4]>,
    /// `Relative` only: the cached forces minus the mean field at the evaluation [N].
    rest: Vec<[f64; 3]>,
    /// `Relative` only: mean-field force F_z [N] at the current positions.
    mf: Vec<f64>,
    zbuf: Vec<f64>,
    mf_w: Vec<([f64; MAX_ORDER], i64)>,
    mf_rho: Vec<f64>,
    /// P3M only: seconds in the real-space and in the mesh part, summed over evaluations.
    solver_seconds: (f64, f64),
}

const EWALD_TOLERANCE: f64 = 1e-12;

impl CoulombTerm {
    /// Make the term for the charges currently in `particles`, tuned for `accuracy`, and
    /// evaluate the forces once.
    ///
    /// # Errors
    /// No charged particle, a non-slab domain, or a tuning failure.
    pub fn new(method: Method, accuracy: Accuracy, policy: UpdatePolicy, particles: &ParticleState, domain: &Domain) -> Result<Self> {
        let charged = charged_indices(particles);
        if charged.is_empty() {
            return Err(Error::Setup("electrostatics needs at least one charged grain; assign charges first".into()));
        }
        if domain.lz.is_some() {
            return Err(Error::Setup("slab electrostatics needs a domain bounded by walls in z".into()));
        }
        if let UpdatePolicy::Displacement(d) = policy {
            if !(d.is_finite() && d > 0.0) {
                return Err(Error::invalid("electrostatics.displacement_threshold", d, "must be a finite length > 0 m"));
            }
        }
        if let UpdatePolicy::Relative { pair, z, width } = policy {
            for (name, d) in [("electrostatics.pair_threshold", pair), ("electrostatics.z_threshold", z), ("electrostatics.mean_field_width", width)] {
                if !(d.is_finite() && d > 0.0) {
                    return Err(Error::invalid(name, d, "must be a finite length > 0 m"));
                }
            }
        }
        let pos: Vec<[f64; 3]> = charged.iter().map(|&i| particles.position[i as usize]).collect();
        let q: Vec<f64> = charged.iter().map(|&i| particles.charge[i as usize]).collect();
        let mut line = None;
        let (solver, params, lz, report) = match method {
            Method::P3m => {
                let rep = tune(accuracy, &pos, &q, &Geometry::slab(domain.lx, domain.ly)).map_err(Error::Setup)?;
                let (tuned_lz, h_data) = match rep.geometry {
                    Geometry::Slab { lz: Some(l), .. } => (l, z_span(&pos)),
                    _ => return Err(Error::Setup("tuner returned a slab without L_z".into())),
                };
                // Cover every configuration between the wall planes with the tuned gap.
                let h_walls = domain.wall_z[1] - domain.wall_z[0];
                let lz = tuned_lz + (h_walls - h_data).max(0.0);
                let mut params = rep.params;
                params.mesh[2] = fft_friendly((params.mesh[2] as f64 * lz / tuned_lz).ceil() as usize, true);
                let solver = build_p3m(params, lz, domain)?;
                (Solver::P3m(Box::new(solver)), params, lz, Some(rep))
            }
            Method::Ewald2d => {
                let e = Ewald2d::with_tolerance(domain.lx, domain.ly, EWALD_TOLERANCE).map_err(Error::Setup)?;
                (Solver::Ewald2d(Box::new(e)), NO_P3M, EWALD_TOLERANCE, None)
            }
            Method::Mmm1d => {
                let rel = match accuracy {
                    Accuracy::Relative(r) => r,
                    Accuracy::Absolute(_) => return Err(Error::Setup("MMM1D is tuned for a relative accuracy".into())),
                };
                let (m, _) = Mmm1d::tune(rel, &pos, &q, domain.lx).map_err(Error::Setup)?;
                line = Some(m.params());
                (Solver::Mmm1d(Box::new(m)), NO_P3M, 0.0, None)
            }
        };
        let n = charged.len();
        let target = |f_rms: f64| match accuracy {
            Accuracy::Absolute(a) => a,
            Accuracy::Relative(r) => r * f_rms,
        };
        let mut term = CoulombTerm {
            solver,
            state: CoulombState { method, params, lz, policy, forces: vec![[0.0; 3]; n], reference: pos.clone(), energy: 0.0, evaluations: 0, steps: 0, line },
            charged,
            q,
            pos,
            scratch: vec![[0.0; 3]; n],
            report,
            lx: domain.lx,
            ly: domain.ly,
            disp: Vec::new(),
            rest: Vec::new(),
            mf: Vec::new(),
            zbuf: Vec::new(),
            mf_w: Vec::new(),
            mf_rho: Vec::new(),
            solver_seconds: (0.0, 0.0),
        };
        term.evaluate(particles)?;
        if policy == UpdatePolicy::Auto {
            let target = target(term.rms_force());
            term.state.policy = if method == Method::Mmm1d { auto_line_policy(target, &term.pos, &term.q, domain) } else { auto_policy(target, &term.pos, &term.q, domain) };
            term.split_mean_field();
        }
        Ok(term)
    }

    fn rms_force(&self) -> f64 {
        let f = &self.state.forces;
        (f.iter().map(|v| v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sum::<f64>() / f.len().max(1) as f64).sqrt()
    }

    /// Rebuild a term from a saved [`CoulombState`] without evaluating (bit-identical continuation).
    ///
    /// # Errors
    /// A state that does not match the charged particles, or invalid solver parameters.
    pub fn restore(saved: CoulombState, particles: &ParticleState, domain: &Domain) -> Result<Self> {
        let charged = charged_indices(particles);
        if charged.len() != saved.forces.len() || charged.len() != saved.reference.len() {
            return Err(Error::Shape(format!(
                "saved electrostatics has {} charges, the particles {}",
                saved.forces.len(),
                charged.len()
            )));
        }
        let solver = match saved.method {
            Method::P3m => Solver::P3m(Box::new(build_p3m(saved.params, saved.lz, domain)?)),
            Method::Ewald2d => Solver::Ewald2d(Box::new(Ewald2d::with_tolerance(domain.lx, domain.ly, saved.lz).map_err(Error::Setup)?)),
            Method::Mmm1d => {
                let params = saved.line.ok_or_else(|| Error::Shape("saved MMM1D electrostatics lacks its parameters".into()))?;
                Solver::Mmm1d(Box::new(Mmm1d::new(params, domain.lx).map_err(Error::Setup)?))
            }
        };
        let q: Vec<f64> = charged.iter().map(|&i| particles.charge[i as usize]).collect();
        let n = charged.len();
        let mut term = CoulombTerm {
            solver,
            pos: saved.reference.clone(),
            scratch: vec![[0.0; 3]; n],
            state: saved,
            charged,
            q,
            report: None,
            lx: domain.lx,
            ly: domain.ly,
            disp: Vec::new(),
            rest: Vec::new(),
            mf: Vec::new(),
            zbuf: Vec::new(),
            mf_w: Vec::new(),
            mf_rho: Vec::new(),
            solver_seconds: (0.0, 0.0),
        };
        // The split depends only on the saved forces and reference positions: same bits.
        term.split_mean_field();
        Ok(term)
    }

    fn gather(&mut self, particles: &ParticleState) {
        for (k, &i) in self.charged.iter().enumerate() {
            self.pos[k] = particles.position[i as usize];
        }
    }

    fn evaluate(&mut self, particles: &ParticleState) -> Result<()> {
        self.gather(particles);
        self.state.energy = self.solver.compute(&self.pos, &self.q, &mut self.state.forces)?;
        if let Solver::P3m(p) = &self.solver {
            let t = p.timings();
            self.solver_seconds.0 += t.real_space;
            self.solver_seconds.1 += t.mesh();
        }
        self.state.reference.copy_from_slice(&self.pos);
        self.state.evaluations += 1;
        self.split_mean_field();
        Ok(())
    }

    /// `Relative` policy: rest = cached forces − mean field at the reference positions (and
    /// the current mean field set to that of the reference). A no-op for other policies.
    fn split_mean_field(&mut self) {
        let UpdatePolicy::Relative { width, .. } = self.state.policy else {
            return;
        };
        let n = self.charged.len();
        self.zbuf.clear();
        self.zbuf.extend(self.state.reference.iter().map(|p| p[2]));
        self.mean_field(width);
        self.rest.clear();
        self.rest.extend(self.state.forces.iter().zip(&self.mf).map(|(f, m)| [f[0], f[1], f[2] - m]));
        debug_assert_eq!(self.rest.len(), n);
    }

    /// Smoothed mean-field force F_z [N] for the z values in `zbuf`, into `mf`: the field
    /// of uniform sheets, E(z) = (1/2ε0A) Σ_j q_j sign(z − z_j), with each charge smeared
    /// over a cubic B-spline on the lattice w·ℤ (w the smoothing width; anchored at z = 0, so
    /// that the result depends on the z values only) and interpolated back with the same
    /// weights. Assignment and interpolation being symmetric, there is no self-force and the
    /// forces sum to zero. Unlike the exact sheet field (q_i/2ε0A)Σ_j q_j sign(z_i − z_j),
    /// which jumps by q_iq_j/ε0A whenever two charges pass each other in z at any lateral
    /// distance, this is a smooth function of the positions: the cached rest F − F_mf then
    /// ages only with displacements relative to neighbours within ~w.
    fn mean_field(&mut self, width: f64) {
        const P: usize = 4;
        let n = self.charged.len();
        self.mf.resize(n, 0.0);
        self.mf_w.resize(n, ([0.0; MAX_ORDER], 0));
        let inv = 1.0 / width;
        let (mut lo, mut hi) = (i64::MAX, i64::MIN);
        for (k, &z) in self.zbuf.iter().enumerate() {
            let w = &mut self.mf_w[k];
            w.1 = bspline_weights(P, z * inv, &mut w.0);
            lo = lo.min(w.1);
            hi = hi.max(w.1 + P as i64 - 1);
        }
        if n == 0 {
            return;
        }
        let nodes = (hi - lo + 1) as usize;
        self.mf_rho.clear();
        self.mf_rho.resize(nodes, 0.0);
        for (k, w) in self.mf_w.iter().enumerate() {
            let base = (w.1 - lo) as usize;
            for a in 0..P {
                self.mf_rho[base + a] += self.q[k] * w.0[a];
            }
        }
        let qt: f64 = self.mf_rho.iter().sum();
        let pf = 1.0 / (2.0 * crate::units::EPSILON_0 * self.lx * self.ly);
        // Node field: Q_below − Q_above with Q_above = Q − Q_below − ρ_m (sign(0) = 0).
        let mut below = 0.0;
        for r in self.mf_rho.iter_mut() {
            let rho = *r;
            *r = pf * (below - (qt - below - rho));
            below += rho;
        }
        for (k, w) in self.mf_w.iter().enumerate() {
            let base = (w.1 - lo) as usize;
            let mut e = 0.0;
            for a in 0..P {
                e += w.0[a] * self.mf_rho[base + a];
            }
            self.mf[k] = self.q[k] * e;
        }
    }

    /// Called once per step before the forces are summed: re-evaluate if the policy says so.
    /// `first`/`second` are the neighbor-list pairs (particle indices) that the `Relative`
    /// criterion compares. Returns whether it evaluated.
    ///
    /// # Errors
    /// The solver failed (a charge left the region the mesh covers).
    pub fn update(&mut self, particles: &ParticleState, first: &[u32], second: &[u32]) -> Result<bool> {
        self.state.steps += 1;
        let due = match self.state.policy {
            UpdatePolicy::EveryStep | UpdatePolicy::Auto => true,
            UpdatePolicy::Displacement(limit) => {
                let l2 = limit * limit;
                self.charged.iter().zip(&self.state.reference).any(|(&i, r)| {
                    let p = particles.position[i as usize];
                    let d = [p[0] - r[0], p[1] - r[1], p[2] - r[2]];
                    d[0] * d[0] + d[1] * d[1] + d[2] * d[2] > l2
                })
            }
            UpdatePolicy::Relative { pair, z, .. } => self.relative_due(particles, first, second, pair, z),
        };
        if due {
            self.evaluate(particles)?;
        } else if let UpdatePolicy::Relative { width, .. } = self.state.policy {
            // The mean field depends on z only: fresh every step.
            self.zbuf.clear();
            self.zbuf.extend(self.charged.iter().map(|&i| particles.position[i as usize][2]));
            self.mean_field(width);
        }
        Ok(due)
    }

    /// The `Relative` criterion (see [`UpdatePolicy::Relative`]): O(N + pairs), no allocation
    /// once sized, no branches in the pair loop.
    fn relative_due(&mut self, particles: &ParticleState, first: &[u32], second: &[u32], pair: f64, z: f64) -> bool {
        let np = particles.len();
        self.disp.clear();
        self.disp.resize(np, [0.0; 4]);
        let (lx, ly) = (self.lx, self.ly);
        let mut sum_dz = 0.0;
        for (&i, r) in self.charged.iter().zip(&self.state.reference) {
            let p = particles.position[i as usize];
            let mut d = [p[0] - r[0], p[1] - r[1], p[2] - r[2]];
            // Positions are wrapped at neighbor-list rebuilds: take the lateral minimum image.
            d[0] -= lx * (d[0] / lx).round();
            d[1] -= ly * (d[1] / ly).round();
            sum_dz += d[2];
            self.disp[i as usize] = [d[0], d[1], d[2], 1.0];
        }
        let nc = self.charged.len().max(1) as f64;
        let mean_dz = sum_dz / nc;
        // q-weighted mean square of δz − ⟨δz⟩ (the mean field on i is q_i E(z_i)).
        let mut sz = 0.0;
        let mut sq = 0.0;
        for (&i, &qi) in self.charged.iter().zip(&self.q) {
            let dz = self.disp[i as usize][2] - mean_dz;
            sz += qi * qi * dz * dz;
            sq += qi * qi;
        }
        if sz > z * z * sq {
            return true;
        }
        let disp = &self.disp[..];
        let (mut sum2, mut count) = (0.0, 0.0);
        for (&a, &b) in first.iter().zip(second) {
            let (u, v) = (disp[a as usize], disp[b as usize]);
            let d = [u[0] - v[0], u[1] - v[1], u[2] - v[2]];
            // Zero unless both are charged.
            let both = u[3] * v[3];
            sum2 += (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]) * both;
            count += both;
        }
        sum2 > pair * pair * count
    }

    /// Add the Coulomb forces in use to `force` (n, 3) [N]: the cached ones, or for the
    /// `Relative` policy the cached forces less their mean field plus the current mean field.
    pub fn add_forces(&self, force: &mut [[f64; 3]]) {
        if matches!(self.state.policy, UpdatePolicy::Relative { .. }) {
            for ((&i, f), m) in self.charged.iter().zip(&self.rest).zip(&self.mf) {
                let t = &mut force[i as usize];
                t[0] += f[0];
                t[1] += f[1];
                t[2] += f[2] + m;
            }
            return;
        }
        for (&i, f) in self.charged.iter().zip(&self.state.forces) {
            let t = &mut force[i as usize];
            t[0] += f[0];
            t[1] += f[1];
            t[2] += f[2];
        }
    }

    /// The Coulomb forces in use on the charged particles [N] (see [`CoulombTerm::add_forces`]).
    pub fn applied_forces(&self) -> Vec<[f64; 3]> {
        if matches!(self.state.policy, UpdatePolicy::Relative { .. }) {
            return self.rest.iter().zip(&self.mf).map(|(f, m)| [f[0], f[1], f[2] + m]).collect();
        }
        self.state.forces.clone()
    }

    /// Fresh energies of the current configuration [J]: (E_MI, E_dir, E_2D), without touching
    /// the cached forces.
    ///
    /// # Errors
    /// The solver failed.
    pub fn energies(&mut self, particles: &ParticleState, domain: &Domain) -> Result<(f64, f64, f64)> {
        self.gather(particles);
        let e_mi = direct::energy_minimum_image(&self.pos, &self.q, domain.lx, domain.ly);
        let e_dir = direct::energy_no_images(&self.pos, &self.q);
        let e_2d = self.solver.compute(&self.pos, &self.q, &mut self.scratch)?;
        Ok((e_mi, e_dir, e_2d))
    }

    /// Fresh forces of the current configuration on the charged particles [N] (for staleness checks).
    ///
    /// # Errors
    /// The solver failed.
    pub fn fresh_forces(&mut self, particles: &ParticleState) -> Result<Vec<[f64; 3]>> {
        self.gather(particles);
        self.solver.compute(&self.pos, &self.q, &mut self.scratch)?;
        Ok(self.scratch.clone())
    }

    /// Seconds spent by the P3M solver in its real-space and in its mesh part (assignment,
    /// FFTs, interpolation, slab correction), summed over the evaluations of this term
    /// ((0, 0) for Ewald2d and MMM1D).
    pub fn solver_seconds(&self) -> (f64, f64) {
        self.solver_seconds
    }

    /// Indices of the charged particles.
    pub fn charged(&self) -> &[u32] {
        &self.charged
    }

    /// The saved state (for checkpoints).
    pub fn state(&self) -> &CoulombState {
        &self.state
    }

    /// What the tuner chose (`None` after a restore or for Ewald2d).
    pub fn report(&self) -> Option<&TuneReport> {
        self.report.as_ref()
    }
}

/// Limits of [`UpdatePolicy::Auto`] for the target rms force error `target` [N]:
/// pair = C_PAIR ΔF d/F_near, with d = (V_occ/N)^{1/3} the mean spacing and
/// F_near = k_e⟨q²⟩/d² the near-field force scale (the near-field staleness grows as
/// F_near |δr_i − δr_j|/d); z = C_Z ΔF ε0 A H/(q_rms |Q|), the displacement that changes
/// the mean field q_i E(z) (slope q_i Q/(ε0 A H) for a uniform slab of height H and net
/// charge Q) by C_Z ΔF. The constants are calibrated on the reference bed and a thin small
/// bed (see the module docs).
pub fn auto_policy(target: f64, pos: &[[f64; 3]], q: &[f64], domain: &Domain) -> UpdatePolicy {
    let n = q.len().max(1) as f64;
    let area = domain.lx * domain.ly;
    let h = z_span(pos).max(1e-300);
    let d = (area * h / n).cbrt();
    let q2 = q.iter().map(|x| x * x).sum::<f64>() / n;
    let f_near = crate::units::K_E * q2 / (d * d);
    let qt = q.iter().sum::<f64>().abs();
    let pair = AUTO_PAIR * target * d / f_near;
    let z = if qt > 0.0 { AUTO_Z * target * crate::units::EPSILON_0 * area * h / (q2.sqrt() * qt) } else { pair };
    UpdatePolicy::Relative { pair, z, width: AUTO_WIDTH * d }
}

/// `Auto` for a 2D bed (charges in the x–z plane, periodic in x): a `Displacement` limit
/// δ = ½ ΔF d / F_near with the in-plane spacing d = (L_x H / N)^{1/2} and F_near = k_e⟨q²⟩/d²,
/// the staleness estimate of the first calibration (the slab mean-field split does not apply).
pub fn auto_line_policy(target: f64, pos: &[[f64; 3]], q: &[f64], domain: &Domain) -> UpdatePolicy {
    let n = q.len().max(1) as f64;
    let d = (domain.lx * z_span(pos).max(1e-300) / n).sqrt();
    let q2 = q.iter().map(|x| x * x).sum::<f64>() / n;
    let f_near = crate::units::K_E * q2 / (d * d);
    UpdatePolicy::Displacement(0.5 * target * d / f_near)
}

const NO_P3M: P3mParams = P3mParams { alpha: 0.0, r_cut: 0.0, mesh: [0; 3], order: 0 };

/// Calibration constant of the pair limit of [`auto_policy`].
pub const AUTO_PAIR: f64 = 0.13;
/// Calibration constant of the z limit of [`auto_policy`].
pub const AUTO_Z: f64 = 2.0;
/// Mean-field smoothing width of [`auto_policy`] in mean spacings.
pub const AUTO_WIDTH: f64 = 2.0;

fn build_p3m(params: P3mParams, lz: f64, domain: &Domain) -> Result<P3m> {
    P3m::new(params, Geometry::Slab { lx: domain.lx, ly: domain.ly, gap_factor: super::p3m::DEFAULT_GAP_FACTOR.min(lz / (domain.wall_z[1] - domain.wall_z[0])).max(1.0), lz: Some(lz) })
        .map_err(Error::Setup)
}

fn charged_indices(p: &ParticleState) -> Vec<u32> {
    (0..p.len()).filter(|&i| p.charge[i] != 0.0).map(|i| i as u32).collect()
}

fn z_span(pos: &[[f64; 3]]) -> f64 {
    let (lo, hi) = pos.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| (a.min(p[2]), b.max(p[2])));
    (hi - lo).max(0.0)
}
