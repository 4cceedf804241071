//! The [`System`]: particles, domain, neighbor list, contact model and integrator; `step(n)`.
//!
//! One step (velocity Verlet, see [`crate::integrate`]):
//! 1. half kick; 2. drift (walls move with their prescribed velocity);
//! 3. rebuild the Verlet list if some particle moved more than skin/2 (wrapping positions and
//!    carrying contact history over by id pair), and every `sort_interval` steps from
//!    [`SORT_MIN_PARTICLES`] on, first sorting the particles by cell
//!    ([`System::sort_particles`]); 4. forces: body forces (gravity, preparation drag,
//!    constant external forces; without drag already set by the pass of steps 1–2), then
//!    contacts, then any cached long-range forces;
//! 5. half kick.
//!
//! Lees–Edwards (physics.md §5, no walls, z periodic): the drift also advances the image
//! offset Δ by γ̇ L_z dt; each step the x shifts of the listed pairs that cross the top/bottom
//! are reset from the current Δ ([`VerletList::set_offset`]) and the contact kernel offsets
//! their relative velocity by n γ̇ L_z; the list limits include the image drift |Δ − Δ_build|;
//! a rebuild wraps Δ into [0, L_x) and moves grains that left through the top or bottom by
//! ∓a3 with v_x ∓= γ̇ L_z ([`Domain::wrap_lees_edwards`]). Electrostatics run on the tilted
//! cell a3 = (Δ, 0, L_z) that follows Δ at each evaluation (see [`crate::electrostatics::term`]).
//!
//! Forces are accumulated in pair order, so the result is bit-identical whatever the number
//! of threads: with several threads the pair kernels run in parallel into a per-pair buffer,
//! which each thread then sums, in the same order as the serial loop, into the grains of its
//! own range ([`crate::contact::owner_scatter`]). The serial parts of a step (rebuild
//! bookkeeping, the Coulomb term) run on a worker of the pool.

use std::time::Instant;

use rayon::prelude::*;

use crate::contact::owner_scatter::scatter_by_owner;
use crate::contact::lanes::{evaluate_lanes, lanes_after, prefetch_grains, LANES, PREFETCH_MIN_PARTICLES};
use crate::contact::{find_touching, ContactHistory, ContactModel, Friction, PairForce, SharedHistory, TangentialLaw};
use crate::domain::Domain;
use crate::electrostatics::p3m::Precision;
use crate::electrostatics::term::{CoulombState, CoulombTerm, Method, UpdatePolicy};
use crate::electrostatics::tune::Accuracy;
use crate::error::{Error, Result};
use crate::integrate;
use crate::neighbor::VerletList;
use crate::state::{Kind, ParticleState};

/// Run parameters of a [`System`].
#[derive(Debug, Clone, PartialEq)]
pub struct SystemParams {
    /// Time step \[s\].
    pub dt: f64,
    /// Verlet skin \[m\].
    pub skin: f64,
    /// Contact model.
    pub contact: ContactModel,
    /// Gravitational acceleration applied to free grains (3,) [m/s²].
    pub gravity: [f64; 3],
    /// Relaxation time τ_d \[s\] of the preparation drag F = −m v/τ_d; `None` for no drag.
    pub drag_time: Option<f64>,
    /// Worker threads for the pair loop (1 = serial).
    pub threads: usize,
    /// Steps between spatial sorts of the particles (0: never). Every `sort_interval` steps
    /// a system of at least [`SORT_MIN_PARTICLES`] particles is reordered cell by cell at a
    /// neighbor-list rebuild ([`System::sort_particles`]); the schedule depends on the step
    /// count alone, so a restored system sorts at the same steps.
    pub sort_interval: u64,
}

/// Steps between spatial sorts by default (LAMMPS `atom_modify sort` sorts every 1000 steps,
/// HOOMD-blue's sorter every 300). A sheared bed of 10⁵ grains tiled from one of 10³, so in
/// good order at the start, slowed from 62 to 115 ns per particle-step within 10 000 steps
/// unsorted (docs/performance-history.md, session 12).
pub const DEFAULT_SORT_INTERVAL: u64 = 1000;

/// Fewest particles for which the periodic sort runs: below, the whole state fits in the
/// cache and the order does not matter (N = 1000: random order as fast as the prepared one),
/// and the small systems of the paper keep their trajectories.
pub const SORT_MIN_PARTICLES: usize = PARALLEL_MIN_PARTICLES;

/// Seconds spent per stage of the step since the last reset.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StageTimes {
    /// Neighbor-list checks and rebuilds \[s\].
    pub neighbors: f64,
    /// Contact forces \[s\].
    pub contacts: f64,
    /// Electrostatic forces \[s\] (all of it: solver, update policy, bookkeeping).
    pub electrostatics: f64,
    /// Of `electrostatics`: the P3M real-space pair sum \[s\].
    pub electrostatics_real: f64,
    /// Of `electrostatics`: the P3M mesh part (assignment, FFTs, interpolation, slab
    /// correction) \[s\].
    pub electrostatics_mesh: f64,
    /// Of `electrostatics`: the evaluations (solver, gathering, the policy's bookkeeping at
    /// an evaluation) \[s\]; the remainder is the policy's per-step work and adding the forces.
    pub electrostatics_evaluation: f64,
    /// Kicks and drifts \[s\].
    pub integration: f64,
    /// Everything else: the pass that clears the forces and sets the body forces, bookkeeping \[s\].
    pub other: f64,
}

/// Saved dynamic state sufficient for a bit-identical continuation.
#[derive(Debug, Clone)]
pub struct Snapshot {
    /// Particle arrays, including the forces and torques of the last evaluation.
    pub state: ParticleState,
    /// Domain, including the wall positions and velocities.
    pub domain: Domain,
    /// Simulated time \[s\].
    pub time: f64,
    /// Steps taken.
    pub step: u64,
    /// Positions at the last neighbor-list build (n, 3) \[m\].
    pub reference: Vec<[f64; 3]>,
    /// Lees–Edwards offset Δ \[m\] at the last neighbor-list build (0 without Lees–Edwards); the
    /// current Δ and γ̇ are in `domain.lees_edwards`.
    pub reference_offset: f64,
    /// Active contacts: (id_a, id_b, δ_max \[m\], ξ \[m\]).
    pub contacts: Vec<(u32, u32, f64, [f64; 3])>,
    /// The Coulomb term, if any.
    pub coulomb: Option<CoulombState>,
}

/// A simulation: it owns everything it uses.
pub struct System {
    /// Particle arrays.
    pub state: ParticleState,
    /// Box and walls.
    pub domain: Domain,
    params: SystemParams,
    list: VerletList,
    history: ContactHistory,
    coulomb: Option<CoulombTerm>,
    touching: Vec<u32>,
    pair_buffer: Vec<PairForce>,
    touching_runs: Vec<Vec<u32>>,
    pool: Option<std::sync::Arc<rayon::ThreadPool>>,
    /// Simulated time \[s\].
    pub time: f64,
    /// Steps taken.
    pub step_count: u64,
    /// Time per stage.
    pub timers: StageTimes,
}

/// Shortest binary contact time \[s\] of the model for free grains of mass `mass` \[kg\]
/// (grain–grain, reduced mass m/2).
pub fn shortest_contact_time(contact: &ContactModel, mass: f64) -> f64 {
    contact.normal.contact_time(0.5 * mass)
}

impl System {
    /// Build a system and evaluate the initial forces.
    ///
    /// # Errors
    /// Invalid parameters (time step above t_c/20, skin, thread count), inconsistent arrays.
    pub fn new(state: ParticleState, domain: Domain, params: SystemParams) -> Result<Self> {
        let mut sys = Self::assemble(state, domain, params)?;
        sys.domain.wrap_lees_edwards(&mut sys.state.position, &mut sys.state.velocity);
        sys.list.build(&sys.state.position, &sys.state.radius, &sys.state.kind, &sys.domain)?;
        sys.history.carry_over(&sys.list, &sys.state.id);
        sys.list.build_near(&sys.state.position, &sys.state.radius, &sys.history.delta_max);
        sys.compute_forces()?;
        Ok(sys)
    }

    /// Rebuild a system from a [`Snapshot`] without re-evaluating forces, so that stepping
    /// continues bit for bit as if it had never stopped.
    ///
    /// # Errors
    /// As [`System::new`], or a snapshot whose arrays disagree in length.
    pub fn restore(snapshot: Snapshot, params: SystemParams) -> Result<Self> {
        if snapshot.reference.len() != snapshot.state.len() {
            return Err(Error::Shape(format!(
                "snapshot has {} reference positions for {} particles",
                snapshot.reference.len(),
                snapshot.state.len()
            )));
        }
        let mut sys = Self::assemble(snapshot.state, snapshot.domain, params)?;
        sys.time = snapshot.time;
        sys.step_count = snapshot.step;
        // The list as it was built: from the reference positions at the offset of that build,
        // then with the crossing shifts moved on to the current offset.
        let mut built = sys.domain.clone();
        if let Some(le) = &mut built.lees_edwards {
            le.offset = snapshot.reference_offset;
        }
        sys.list.build(&snapshot.reference, &sys.state.radius, &sys.state.kind, &built)?;
        sys.list.set_offset(sys.domain.shear_offset());
        sys.history.restore(&sys.list, &sys.state.id, &snapshot.contacts);
        sys.list.build_near(&sys.state.position, &sys.state.radius, &sys.history.delta_max);
        if let Some(c) = snapshot.coulomb {
            let mut term = CoulombTerm::restore(c, &sys.state, &sys.domain)?;
            term.set_pool(sys.coulomb_pool());
            sys.coulomb = Some(term);
        }
        Ok(sys)
    }

    fn assemble(state: ParticleState, domain: Domain, params: SystemParams) -> Result<Self> {
        validate_state(&state)?;
        validate_params(&params, &state)?;
        validate_lees_edwards(&domain, &state)?;
        let pool = if params.threads > 1 {
            Some(std::sync::Arc::new(
                rayon::ThreadPoolBuilder::new()
                    .num_threads(params.threads)
                    .build()
                    .map_err(|e| Error::Setup(format!("cannot start {} threads: {e}", params.threads)))?,
            ))
        } else {
            None
        };
        let list = VerletList::new(params.skin);
        Ok(System {
            state,
            domain,
            params,
            list,
            history: ContactHistory::default(),
            coulomb: None,
            touching: Vec::new(),
            pair_buffer: Vec::new(),
            touching_runs: Vec::new(),
            pool,
            time: 0.0,
            step_count: 0,
            timers: StageTimes::default(),
        })
    }

    /// The run parameters.
    pub fn params(&self) -> &SystemParams {
        &self.params
    }

    /// Change the gravity (3,) [m/s²] (used by preparation protocols).
    pub fn set_gravity(&mut self, g: [f64; 3]) {
        self.params.gravity = g;
    }

    /// Change the preparation drag time \[s\] (`None` switches drag off).
    ///
    /// # Errors
    /// A non-positive drag time.
    pub fn set_drag_time(&mut self, tau: Option<f64>) -> Result<()> {
        if let Some(t) = tau {
            if !(t.is_finite() && t > 0.0) {
                return Err(Error::invalid("drag_time", t, "must be a finite time > 0 s, or none"));
            }
        }
        self.params.drag_time = tau;
        Ok(())
    }

    /// Set the prescribed velocity (3,) [m/s] of wall `wall` (0 bottom, 1 top).
    pub fn set_wall_velocity(&mut self, wall: usize, v: [f64; 3]) {
        self.domain.wall_velocity[wall] = v;
        let kind = if wall == 0 { Kind::WallBottom } else { Kind::WallTop };
        for i in 0..self.state.len() {
            if self.state.kind[i] == kind {
                self.state.velocity[i] = v;
            }
        }
    }

    /// The Verlet list.
    pub fn neighbor_list(&self) -> &VerletList {
        &self.list
    }

    /// Per-pair contact state, aligned with [`System::neighbor_list`].
    pub fn contact_history(&self) -> &ContactHistory {
        &self.history
    }

    /// Advance `n` steps.
    ///
    /// # Errors
    /// [`Error::Unstable`] if a grain leaves the domain or a coordinate becomes non-finite;
    /// the state is then that of the failing step.
    pub fn step(&mut self, n: u64) -> Result<()> {
        // With threads, the serial parts of a step run on a worker of the pool too: the
        // calling thread would otherwise be a third runnable thread, competing with the
        // workers (which spin a while after each parallel pass) for the cores.
        let pooled = active(&self.pool, self.state.len()).is_some();
        match self.pool.clone().filter(|_| pooled) {
            Some(pool) => pool.install(|| self.step_here(n)),
            None => self.step_here(n),
        }
    }

    fn step_here(&mut self, n: u64) -> Result<()> {
        let dt = self.params.dt;
        let half = 0.5 * dt;
        // The closing half kick of one step and the opening one of the next run in the same
        // pass as the drift (bit-identical to separate passes, see integrate::kick_drift_check).
        // Without drag the body forces do not depend on the velocities: the kick–drift pass
        // sets them once its kicks have used the old forces (the external forces, fixed during
        // the call, checked for zeros once).
        let load = self.params.drag_time.is_none().then(|| integrate::BodyLoad::of(self.params.gravity, &self.state));
        for s in 0..n {
            let t0 = Instant::now();
            let (list_ref, near_ref) = (&self.list.reference, self.list.near_reference());
            let (l2, n2) = match self.domain.lees_edwards {
                None => (self.list.limit2(), self.list.near_limit2()),
                // The image drift of this step counts against the skins (verlet_list docs).
                Some(_) => {
                    let next = self.domain.shear_offset() + dt * self.domain.image_velocity();
                    (self.list.limit2_sheared(next), self.list.near_limit2_sheared(next))
                }
            };
            let pool = active(&self.pool, self.state.len());
            let body = load;
            // While a fresh near list bounds the list's displacements, the list is tested only
            // on the steps that find the near list stale: the same decisions.
            let deferred = self.domain.lees_edwards.is_none() && self.list.near_bounds_list();
            let l2_now = if deferred { f64::INFINITY } else { l2 };
            let mut stale = if s == 0 {
                integrate::kick_drift_check::<1>(&mut self.state, &mut self.domain, half, dt, list_ref, l2_now, near_ref, n2, body, pool)
            } else {
                integrate::kick_drift_check::<2>(&mut self.state, &mut self.domain, half, dt, list_ref, l2_now, near_ref, n2, body, pool)
            };
            if deferred && stale.near {
                stale.list = self.list.needs_rebuild(&self.state.position);
            }
            let t1 = Instant::now();
            let sort = self.sort_due();
            if self.domain.lees_edwards.is_some() && !(stale.list || sort) {
                self.list.set_offset(self.domain.shear_offset());
            }
            if stale.list || sort {
                self.rebuild(sort)?;
            } else if stale.near {
                self.list.build_near_on(&self.state.position, &self.state.radius, &self.history.delta_max, pool);
            }
            let t2 = Instant::now();
            self.forces_from(body.is_some())?;
            let t3 = Instant::now();
            if s + 1 == n {
                integrate::kick(&mut self.state, half);
            }
            self.step_count += 1;
            self.time = self.step_count as f64 * dt;
            let t4 = Instant::now();
            self.timers.integration += (t1 - t0).as_secs_f64() + (t4 - t3).as_secs_f64();
            self.timers.neighbors += (t2 - t1).as_secs_f64();
        }
        Ok(())
    }

    /// Whether the step about to be taken sorts the particles (see [`SystemParams::sort_interval`]).
    fn sort_due(&self) -> bool {
        let every = self.params.sort_interval;
        every > 0 && self.state.len() >= SORT_MIN_PARTICLES && (self.step_count + 1).is_multiple_of(every)
    }

    /// Wrap positions, check that every grain is inside, sort the particles if `sort`,
    /// rebuild the list, carry history over.
    fn rebuild(&mut self, sort: bool) -> Result<()> {
        self.check_inside()?;
        let workers = self.pool.clone();
        let pool = active(&workers, self.state.len());
        self.history.stash_on(&self.list, &self.state.id, pool);
        // Lees–Edwards: also wraps Δ and moves grains across top/bottom by a3 (v_x −= n γ̇ L_z).
        self.domain.wrap_lees_edwards(&mut self.state.position, &mut self.state.velocity);
        if sort {
            self.reorder()?;
        }
        self.list.build_on(&self.state.position, &self.state.radius, &self.state.kind, &self.domain, pool)?;
        self.history.carry_over_on(&self.list, &self.state.id, pool);
        self.list.build_near_on(&self.state.position, &self.state.radius, &self.history.delta_max, pool);
        Ok(())
    }

    /// Puts the particles in the order of the neighbor-list cells (x, then y, then z fastest),
    /// so that the grains a pair loop visits together sit together in memory, and rebuilds
    /// the list. A sheared bed loses its order: without sorting, a bed of 10⁵ grains slows by
    /// ~1.8× within 10 000 steps. The contact history follows by id pair and the Coulomb term
    /// reorders its state ([`CoulombTerm::permute`]); the forces are those of the same
    /// positions, summed in the new pair order. Steps at multiples of
    /// [`SystemParams::sort_interval`] call this on their own.
    ///
    /// # Errors
    /// As a rebuild: a grain outside the domain.
    pub fn sort_particles(&mut self) -> Result<()> {
        self.rebuild(true)
    }

    /// Reorders every per-particle array (wrapped positions) by cell; the list is rebuilt
    /// after.
    fn reorder(&mut self) -> Result<()> {
        let order = self.list.cell_order(&self.state.position, &self.state.radius, &self.domain)?.to_vec();
        self.state.permute(&order);
        if let Some(c) = &mut self.coulomb {
            c.permute(&order, &self.state);
        }
        Ok(())
    }

    /// The pool for the Coulomb evaluation: the system's, when the particles are enough to use it.
    fn coulomb_pool(&self) -> Option<std::sync::Arc<rayon::ThreadPool>> {
        self.pool.clone().filter(|_| active(&self.pool, self.state.len()).is_some())
    }

    fn check_inside(&self) -> Result<()> {
        for i in 0..self.state.len() {
            let p = self.state.position[i];
            if !(p[0].is_finite() && p[1].is_finite() && p[2].is_finite()) {
                return Err(Error::Unstable(format!(
                    "grain id {} has a non-finite position {:?} at t = {:.6e} s (step {})",
                    self.state.id[i], p, self.time, self.step_count
                )));
            }
            if self.domain.lz.is_none() && self.state.kind[i] == Kind::Free {
                let (lo, hi) = (self.domain.wall_z[0], self.domain.wall_z[1]);
                if p[2] < lo || p[2] > hi {
                    return Err(Error::Unstable(format!(
                        "grain id {} escaped through a wall: z = {:.6e} m outside the wall planes [{:.6e}, {:.6e}] m at t = {:.6e} s; \
                         the contacts are too soft for the load (reduce gravity or compression speed)",
                        self.state.id[i], p[2], lo, hi, self.time
                    )));
                }
            }
        }
        Ok(())
    }

    /// Switch Coulomb forces on for the charges now set (tuned for `accuracy`), evaluating
    /// them once; replaces any previous term.
    ///
    /// # Errors
    /// No charges, a method that does not fit the domain, or a tuning failure.
    pub fn enable_coulomb(&mut self, method: Method, accuracy: Accuracy, policy: UpdatePolicy) -> Result<()> {
        self.enable_coulomb_with(method, accuracy, policy, None)
    }

    /// [`System::enable_coulomb`] with the P3M mesh's floating-point type set
    /// (`mesh_precision`; `None`: the tuner's choice, see [`crate::electrostatics::tune::mesh_precision`]).
    ///
    /// # Errors
    /// As [`System::enable_coulomb`].
    pub fn enable_coulomb_with(&mut self, method: Method, accuracy: Accuracy, policy: UpdatePolicy, mesh_precision: Option<Precision>) -> Result<()> {
        self.coulomb = None;
        let mut term = CoulombTerm::new(method, accuracy, policy, mesh_precision, &self.state, &self.domain)?;
        term.set_pool(self.coulomb_pool());
        self.coulomb = Some(term);
        self.compute_forces()
    }

    /// Switch Coulomb forces off.
    pub fn disable_coulomb(&mut self) {
        self.coulomb = None;
    }

    /// The Coulomb term, if enabled.
    pub fn coulomb(&self) -> Option<&CoulombTerm> {
        self.coulomb.as_ref()
    }

    /// Fresh Coulomb energies (E_MI, E_dir, E_2D) \[J\] of the current configuration.
    ///
    /// # Errors
    /// Electrostatics not enabled, or the solver failed.
    pub fn coulomb_energies(&mut self) -> Result<(f64, f64, f64)> {
        match &mut self.coulomb {
            Some(c) => c.energies(&self.state, &self.domain),
            None => Err(Error::Setup("electrostatics is not enabled".into())),
        }
    }

    /// Fresh Coulomb forces on the charged particles \[N\] and the cached ones in use.
    ///
    /// # Errors
    /// Electrostatics not enabled, or the solver failed.
    pub fn coulomb_staleness(&mut self) -> Result<(Vec<[f64; 3]>, Vec<[f64; 3]>)> {
        match &mut self.coulomb {
            Some(c) => Ok((c.fresh_forces(&self.state, &self.domain)?, c.applied_forces())),
            None => Err(Error::Setup("electrostatics is not enabled".into())),
        }
    }

    /// Evaluate all forces and torques at the current positions and velocities.
    ///
    /// # Errors
    /// The electrostatics solver failed.
    pub fn compute_forces(&mut self) -> Result<()> {
        self.forces_from(false)
    }

    /// [`System::compute_forces`]; `body_set`: the forces already hold the body forces and
    /// the torques are zero (set by the kick–drift pass of this step).
    fn forces_from(&mut self, body_set: bool) -> Result<()> {
        let t0 = Instant::now();
        // Body forces first, in the pass that clears the forces and torques: the contacts
        // then add to them.
        if !body_set {
            self.body_forces();
        }
        let tb = Instant::now();
        let u = self.domain.image_velocity();
        match (self.params.contact.friction, self.domain.lees_edwards.is_some()) {
            (Friction::HaffWerner(law), false) => self.contact_forces::<_, false>(law, 0.0),
            (Friction::CundallStrack(law), false) => self.contact_forces::<_, false>(law, 0.0),
            (Friction::HaffWerner(law), true) => self.contact_forces::<_, true>(law, u),
            (Friction::CundallStrack(law), true) => self.contact_forces::<_, true>(law, u),
        }
        let t1 = Instant::now();
        if let Some(c) = &mut self.coulomb {
            let (before, evaluation_before) = (c.solver_seconds(), c.evaluation_seconds());
            c.update(&self.state, &self.domain, self.list.first(), self.list.second())?;
            c.add_forces(&mut self.state.force);
            let after = c.solver_seconds();
            self.timers.electrostatics_real += after.0 - before.0;
            self.timers.electrostatics_mesh += after.1 - before.1;
            self.timers.electrostatics_evaluation += c.evaluation_seconds() - evaluation_before;
        }
        let t2 = Instant::now();
        self.timers.contacts += (t1 - tb).as_secs_f64();
        self.timers.other += (tb - t0).as_secs_f64();
        self.timers.electrostatics += (t2 - t1).as_secs_f64();
        Ok(())
    }

    /// Contact forces; `SHEARED` selects the Lees–Edwards kernel (image velocity `u` = γ̇ L_z).
    fn contact_forces<T: TangentialLaw, const SHEARED: bool>(&mut self, law: T, u: f64) {
        let normal = self.params.contact.normal;
        let dt = self.params.dt;
        let list = &self.list;
        let state = &mut self.state;
        let history = &mut self.history;
        // Pass 1 (branch-free): the few listed pairs that touch. Pass 2: their forces.
        let pool = active(&self.pool, state.len());
        find_touching(list, state, history, &mut self.touching, pool, &mut self.touching_runs);
        let touching = &self.touching;
        match pool {
            None => {
                let hist = SharedHistory::new(history, list.len());
                let mut out = [PairForce::APART; LANES];
                assert!(list.max_index() <= state.force.len() && list.max_index() <= state.torque.len(), "force and torque arrays shorter than the neighbor list needs");
                let prefetch = state.len() >= PREFETCH_MIN_PARTICLES;
                let (first, second) = (list.first(), list.second());
                for (c, ks) in touching.chunks(LANES).enumerate() {
                    if prefetch {
                        prefetch_grains(lanes_after(touching, c), list, state, hist);
                    }
                    let out = &mut out[..ks.len()];
                    // SAFETY: `touching` is strictly increasing, below list.len() = the views'
                    // length, and `history` is borrowed only through `hist` here.
                    unsafe { evaluate_lanes::<T, SHEARED>(ks, list, state, &normal, &law, dt, u, hist, out) };
                    // Through pointers taken once per chunk: with the slices' headers reloaded
                    // after every store and each index checked, the scatter was a fifth of the
                    // pair loop.
                    let (force, torque) = (state.force.as_mut_ptr(), state.torque.as_mut_ptr());
                    for (&k, p) in ks.iter().zip(out.iter()) {
                        if !p.is_apart() {
                            // SAFETY: k < list.len() (touching), and the list's particle indices
                            // are distinct and below max_index(), at most the length of the force
                            // and torque arrays (asserted above).
                            unsafe { scatter_raw(force, torque, *first.get_unchecked(k as usize) as usize, *second.get_unchecked(k as usize) as usize, p) };
                        }
                    }
                }
            }
            Some(pool) => {
                // Every slot is written below: grow the buffer, but do not clear it each step
                // (5 MB of stores at N = 10⁵, on one thread).
                if self.pair_buffer.len() < touching.len() {
                    self.pair_buffer.resize(touching.len(), PairForce::APART);
                }
                let buffer = &mut self.pair_buffer[..touching.len()];
                let shared: &ParticleState = state;
                let hist = SharedHistory::new(history, list.len());
                pool.install(|| {
                    let prefetch = shared.len() >= PREFETCH_MIN_PARTICLES;
                    buffer.par_chunks_mut(PAIR_RUN).zip(touching.par_chunks(PAIR_RUN)).for_each(|(out, run)| {
                        for (c, (out, ks)) in out.chunks_mut(LANES).zip(run.chunks(LANES)).enumerate() {
                            if prefetch {
                                prefetch_grains(lanes_after(run, c), list, shared, hist);
                            }
                            // SAFETY: `touching` is strictly increasing (a subsequence of the
                            // near list) and below list.len(), so no two tasks get the same pair.
                            unsafe { evaluate_lanes::<T, SHEARED>(ks, list, shared, &normal, &law, dt, u, hist, out) };
                        }
                    });
                });
                // Each grain sums its own pairs in pair order: the bits of the serial scatter.
                scatter_by_owner(list, touching, buffer, state, pool);
            }
        }
    }

    /// Sets the forces to gravity, the constant external forces and the preparation drag
    /// (free grains; zero for the others) and the torques to zero; per grain, so the same bits
    /// in chunks on the pool.
    fn body_forces(&mut self) {
        let g = self.params.gravity;
        let inv_tau = self.params.drag_time.map(|t| 1.0 / t);
        let s = &mut self.state;
        let n = s.len();
        let (kind, mass, external, velocity) = (&s.kind[..n], &s.mass[..n], &s.external_force[..n], &s.velocity[..n]);
        let rows = |lo: usize, force: &mut [[f64; 3]], torque: &mut [[f64; 3]]| {
            torque.fill([0.0; 3]);
            for (k, f) in force.iter_mut().enumerate() {
                let i = lo + k;
                *f = integrate::body_force(kind[i], mass[i], g, external[i]);
                if kind[i] != Kind::Free {
                    continue;
                }
                let m = mass[i];
                if let Some(r) = inv_tau {
                    let v = velocity[i];
                    for a in 0..3 {
                        f[a] -= m * r * v[a];
                    }
                }
            }
        };
        match active(&self.pool, n) {
            Some(pool) if n > integrate::CHUNK => {
                pool.install(|| s.force[..n].par_chunks_mut(integrate::CHUNK).zip(s.torque[..n].par_chunks_mut(integrate::CHUNK)).enumerate().for_each(|(c, (f, t))| rows(c * integrate::CHUNK, f, t)));
            }
            _ => rows(0, &mut s.force[..n], &mut s.torque[..n]),
        }
    }

    /// Save the dynamic state for [`System::restore`].
    pub fn snapshot(&self) -> Snapshot {
        Snapshot {
            state: self.state.clone(),
            domain: self.domain.clone(),
            time: self.time,
            step: self.step_count,
            reference: self.list.reference.clone(),
            reference_offset: self.list.build_offset(),
            contacts: self.history.active(&self.list, &self.state.id),
            coulomb: self.coulomb.as_ref().map(|c| c.state().clone()),
        }
    }

    /// Number of pairs in contact (δ > 0), grain–grain and grain–wall.
    pub fn contact_count(&self) -> usize {
        self.history.delta_max.iter().filter(|d| **d > 0.0).count()
    }
}

/// Touching pairs per task of the threaded pair loop (a multiple of [`LANES`]).
const PAIR_RUN: usize = 16 * LANES;

/// Fewest particles for which a step uses the thread pool. Below it the threaded passes cost
/// more than they save (N = 1000 free grains: 13 900 steps/s with 2 threads against 27 000
/// with one; N = 4000: 0.87–0.90×; N = 10⁴, 12 000 particles: 1.02–1.13×); the serial passes
/// give the same bits, so the choice is invisible in the results.
pub const PARALLEL_MIN_PARTICLES: usize = 10_000;

/// The pool, if there is one and `n` particles are enough to use it.
fn active(pool: &Option<std::sync::Arc<rayon::ThreadPool>>, n: usize) -> Option<&rayon::ThreadPool> {
    pool.as_deref().filter(|_| n >= PARALLEL_MIN_PARTICLES)
}

/// Adds pair force `p` to grains i (+F, −l_i n × F_t) and j (−F, −l_j n × F_t) of the force
/// and torque arrays (n, 3) [N], [N m], in the order the pair loop's sums take.
///
/// # Safety
/// i ≠ j, both below the arrays' length, and no reference into the arrays is live.
#[inline(always)]
unsafe fn scatter_raw(force: *mut [f64; 3], torque: *mut [f64; 3], i: usize, j: usize, p: &PairForce) {
    let fi = &mut *force.add(i);
    fi[0] += p.force[0];
    fi[1] += p.force[1];
    fi[2] += p.force[2];
    let fj = &mut *force.add(j);
    fj[0] -= p.force[0];
    fj[1] -= p.force[1];
    fj[2] -= p.force[2];
    let (tau_i, tau_j) = (p.torque_first(), p.torque_second());
    let ti = &mut *torque.add(i);
    ti[0] += tau_i[0];
    ti[1] += tau_i[1];
    ti[2] += tau_i[2];
    let tj = &mut *torque.add(j);
    tj[0] += tau_j[0];
    tj[1] += tau_j[1];
    tj[2] += tau_j[2];
}

fn validate_state(s: &ParticleState) -> Result<()> {
    let n = s.len();
    let lens = [
        ("kind", s.kind.len()),
        ("position", s.position.len()),
        ("velocity", s.velocity.len()),
        ("omega", s.omega.len()),
        ("force", s.force.len()),
        ("torque", s.torque.len()),
        ("external_force", s.external_force.len()),
        ("radius", s.radius.len()),
        ("mass", s.mass.len()),
        ("inv_mass", s.inv_mass.len()),
        ("inv_inertia", s.inv_inertia.len()),
        ("charge", s.charge.len()),
    ];
    for (name, l) in lens {
        if l != n {
            return Err(Error::Shape(format!("particle array {name} has length {l}, expected {n} (the number of ids)")));
        }
    }
    for i in 0..n {
        let r = s.radius[i];
        if !(r.is_finite() && r > 0.0) {
            return Err(Error::invalid(&format!("radius of grain id {}", s.id[i]), r, "must be a finite length > 0 m"));
        }
        if s.kind[i] == Kind::Free && !(s.mass[i].is_finite() && s.mass[i] > 0.0) {
            return Err(Error::invalid(&format!("mass of grain id {}", s.id[i]), s.mass[i], "must be a finite mass > 0 kg"));
        }
    }
    let mut ids = s.id.clone();
    ids.sort_unstable();
    if ids.windows(2).any(|w| w[0] == w[1]) {
        return Err(Error::Shape("particle ids must be unique".into()));
    }
    Ok(())
}

fn validate_lees_edwards(d: &Domain, s: &ParticleState) -> Result<()> {
    let Some(le) = d.lees_edwards else { return Ok(()) };
    if d.lz.is_none() {
        return Err(Error::Setup("Lees–Edwards boundaries need a periodic z axis (domain.lz)".into()));
    }
    if !(le.rate.is_finite() && le.offset.is_finite()) {
        return Err(Error::invalid("domain.lees_edwards", format!("{le:?}"), "rate and offset must be finite"));
    }
    if s.kind.iter().any(|k| k.is_wall()) {
        return Err(Error::Setup("Lees–Edwards boundaries replace the walls: the state must hold free grains only".into()));
    }
    Ok(())
}

fn validate_params(p: &SystemParams, s: &ParticleState) -> Result<()> {
    if !(p.skin.is_finite() && p.skin > 0.0) {
        return Err(Error::invalid("neighbor.skin", p.skin, "must be a finite length > 0 m"));
    }
    if p.threads == 0 {
        return Err(Error::invalid("threads", 0, "must be at least 1"));
    }
    if !(p.dt.is_finite() && p.dt > 0.0) {
        return Err(Error::invalid("dt", p.dt, "must be a finite time > 0 s"));
    }
    let m_min = (0..s.len()).filter(|&i| s.kind[i] == Kind::Free).map(|i| s.mass[i]).fold(f64::INFINITY, f64::min);
    if m_min.is_finite() {
        let tc = shortest_contact_time(&p.contact, m_min);
        if p.dt > tc / 20.0 {
            return Err(Error::invalid(
                "dt",
                format!("{:.4e} s", p.dt),
                &format!("must be at most t_c/20 = {:.4e} s (binary contact time t_c = {:.4e} s from k_l, k_u and m)", tc / 20.0, tc),
            ));
        }
    }
    match p.contact.friction {
        Friction::HaffWerner(h) => {
            if !(h.mu.is_finite() && h.mu >= 0.0) {
                return Err(Error::invalid("friction.mu", h.mu, "must be finite and >= 0"));
            }
            if !(h.gamma_grain.is_finite() && h.gamma_grain >= 0.0 && h.gamma_wall.is_finite() && h.gamma_wall >= 0.0) {
                return Err(Error::invalid("friction.gamma_t", h.gamma_grain, "must be finite and >= 0 kg/s"));
            }
        }
        Friction::CundallStrack(c) => {
            if !(c.mu.is_finite() && c.mu >= 0.0) {
                return Err(Error::invalid("friction.mu", c.mu, "must be finite and >= 0"));
            }
            if !(c.k_tangential.is_finite() && c.k_tangential > 0.0) {
                return Err(Error::invalid("friction.k_tangential", c.k_tangential, "must be a finite stiffness > 0 N/m"));
            }
        }
    }
    if let Some(t) = p.drag_time {
        if !(t.is_finite() && t > 0.0) {
            return Err(Error::invalid("drag_time", t, "must be a finite time > 0 s, or none"));
        }
    }
    Ok(())
}
