//! The Coulomb force term of a [`crate::System`]: which solver, how often it is evaluated,
//! and the cached forces between evaluations.
//!
//! Electrostatic forces between grains are 1e-3 to 1e-2 of the contact forces and vary on
//! lengths ≥ R̄, so they may be recomputed only when the largest displacement of a charge
//! since the last evaluation exceeds a threshold δ, and reused in between (impulse multiple
//! time stepping). `EveryStep` recomputes every step.
//!
//! The staleness of the cached forces grows linearly with δ. Measured on the reference bed
//! (N = 1000, φ = 0.55, v_s = 10, +q/+2q): the worst rms staleness over random times is about
//! F_near δ/d, with F_near = k_e⟨q²⟩/d² the near-field force scale and d = (V_occ/N)^{1/3}
//! the mean spacing (0.005 R̄ gives 8e-5 of the rms force there). [`UpdatePolicy::Auto`]
//! therefore takes δ = ½ ΔF d/F_near for the target rms error ΔF [N], so that the staleness
//! stays below half the target, whatever the bed; a thinner or sparser bed gets a smaller δ.
//!
//! The slab mesh box height L_z is fixed when the term is created, from the span between the
//! two walls (so that no configuration between the walls can outgrow it) times the gap factor
//! that the tuner chose for the accuracy asked; the solver never re-fits during a run, which
//! keeps a run and its continuation from a checkpoint bit-identical.

use super::direct;
use super::ewald2d::Ewald2d;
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
}

/// When the forces are recomputed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum UpdatePolicy {
    /// Every step.
    EveryStep,
    /// When some charge has moved more than this distance [m] since the last evaluation.
    Displacement(f64),
    /// As `Displacement`, with the distance chosen from the accuracy (see the module docs);
    /// resolved to a `Displacement` when the term is made.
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
}

enum Solver {
    P3m(Box<P3m>),
    Ewald2d(Box<Ewald2d>),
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
        let pos: Vec<[f64; 3]> = charged.iter().map(|&i| particles.position[i as usize]).collect();
        let q: Vec<f64> = charged.iter().map(|&i| particles.charge[i as usize]).collect();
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
                (Solver::Ewald2d(Box::new(e)), P3mParams { alpha: 0.0, r_cut: 0.0, mesh: [0; 3], order: 0 }, EWALD_TOLERANCE, None)
            }
        };
        let n = charged.len();
        let target = |f_rms: f64| match accuracy {
            Accuracy::Absolute(a) => a,
            Accuracy::Relative(r) => r * f_rms,
        };
        let mut term = CoulombTerm {
            solver,
            state: CoulombState { method, params, lz, policy, forces: vec![[0.0; 3]; n], reference: pos.clone(), energy: 0.0, evaluations: 0, steps: 0 },
            charged,
            q,
            pos,
            scratch: vec![[0.0; 3]; n],
            report,
        };
        term.evaluate(particles)?;
        if policy == UpdatePolicy::Auto {
            let f = &term.state.forces;
            let f_rms = (f.iter().map(|v| v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sum::<f64>() / n as f64).sqrt();
            let d = (domain.lx * domain.ly * z_span(&term.pos).max(1e-300) / n as f64).cbrt();
            let q2 = term.q.iter().map(|x| x * x).sum::<f64>() / n as f64;
            let f_near = crate::units::K_E * q2 / (d * d);
            term.state.policy = UpdatePolicy::Displacement(0.5 * target(f_rms) * d / f_near);
        }
        Ok(term)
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
        };
        let q: Vec<f64> = charged.iter().map(|&i| particles.charge[i as usize]).collect();
        let n = charged.len();
        Ok(CoulombTerm { solver, pos: saved.reference.clone(), scratch: vec![[0.0; 3]; n], state: saved, charged, q, report: None })
    }

    fn gather(&mut self, particles: &ParticleState) {
        for (k, &i) in self.charged.iter().enumerate() {
            self.pos[k] = particles.position[i as usize];
        }
    }

    fn evaluate(&mut self, particles: &ParticleState) -> Result<()> {
        self.gather(particles);
        let e = match &mut self.solver {
            Solver::P3m(p) => p.try_compute(&self.pos, &self.q, &mut self.state.forces).map_err(Error::Unstable)?,
            Solver::Ewald2d(e) => e.compute(&self.pos, &self.q, &mut self.state.forces),
        };
        self.state.energy = e;
        self.state.reference.copy_from_slice(&self.pos);
        self.state.evaluations += 1;
        Ok(())
    }

    /// Called once per step before the forces are summed: re-evaluate if the policy says so.
    /// Returns whether it evaluated.
    ///
    /// # Errors
    /// The solver failed (a charge left the region the mesh covers).
    pub fn update(&mut self, particles: &ParticleState) -> Result<bool> {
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
        };
        if due {
            self.evaluate(particles)?;
        }
        Ok(due)
    }

    /// Add the cached Coulomb forces to `force` (n, 3) [N].
    pub fn add_forces(&self, force: &mut [[f64; 3]]) {
        for (&i, f) in self.charged.iter().zip(&self.state.forces) {
            let t = &mut force[i as usize];
            t[0] += f[0];
            t[1] += f[1];
            t[2] += f[2];
        }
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
        let e_2d = match &mut self.solver {
            Solver::P3m(p) => p.try_compute(&self.pos, &self.q, &mut self.scratch).map_err(Error::Unstable)?,
            Solver::Ewald2d(e) => e.compute(&self.pos, &self.q, &mut self.scratch),
        };
        Ok((e_mi, e_dir, e_2d))
    }

    /// Fresh forces of the current configuration on the charged particles [N] (for staleness checks).
    ///
    /// # Errors
    /// The solver failed.
    pub fn fresh_forces(&mut self, particles: &ParticleState) -> Result<Vec<[f64; 3]>> {
        self.gather(particles);
        match &mut self.solver {
            Solver::P3m(p) => p.try_compute(&self.pos, &self.q, &mut self.scratch).map_err(Error::Unstable)?,
            Solver::Ewald2d(e) => e.compute(&self.pos, &self.q, &mut self.scratch),
        };
        Ok(self.scratch.clone())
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
