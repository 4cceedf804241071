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
//! ΔF the target rms error \[N\], F_near = k_e⟨q²⟩/d² and d = (V_occ/N)^{1/3}, or when the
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
//! `Extrapolated` (what `AutoExtrapolated` resolves to, the default of a run) takes the
//! limit above at its word: the forces age by ~1e-5 F_rms per step because the grains move
//! smoothly (a collision lasts t_c ≈ 180 steps), so the rest F − F_mf is extrapolated
//! linearly in time from the last two evaluations instead of held, with the mean field fresh
//! every step as above. The error of a linear extrapolation grows as τ² (measured on the
//! reference bed, `examples/predictor.rs`, rms over the interval relative to F_rms: τ = 10, 25,
//! 50 steps: held 7.6e-5, 1.9e-4, 3.9e-4; extrapolated 4.4e-6, 2.4e-5, 9.1e-5), and it is
//! measured at every evaluation — the extrapolation to that step against the fresh forces —
//! so a controller sets the next interval, τ ← τ·clamp(0.9 √(budget/e), ½, 2), with the budget
//! half the target (at the end of an interval, where the error is largest) and τ at most
//! [`AUTO_MAX_INTERVAL`]. Same probes as above: reference bed 24.0 steps per evaluation, worst
//! staleness 3.5e-5 (mean 1.4e-5); small bed 13.1 and 3.1e-5 (`examples/staleness.rs … extrap1-mf`).
//!
//! `order = 2` (what `AutoExtrapolated` takes since session 10) extrapolates with the
//! quadratic through the last three evaluations (Lagrange form, unequal intervals), whose error
//! grows as τ³, so the controller takes the cube root: τ ← τ·clamp(0.9 ∛(budget/e), ½, 2).
//! And `AutoExtrapolated` no longer splits off the mean field: the extrapolation follows the
//! slab's mean field as well as it follows the near field (the grains' z move as smoothly as
//! their lateral positions), so the O(N) per-step mean field (7 µs per step on the reference
//! bed, 9 % of a step) bought nothing. `examples/staleness.rs` with `STALENESS_PROBES=300`
//! (6 000 steps; v_s = 60 with `STALENESS_VS=60`, 200 probes), worst (mean) staleness:
//!
//! | policy | ref: steps/eval. | ref: worst (mean) | small | small: worst (mean) | ref v_s = 60 | worst (mean) |
//! |---|---|---|---|---|---|---|
//! | linear, mean field split (`extrap1-mf`, the default before) | 22.0 | 4.19e-5 (1.54e-5) | 11.4 | 3.64e-5 (1.40e-5) | 15.3 | 4.08e-5 (1.49e-5) |
//! | quadratic, split (`extrap2-mf`) | 29.0 | 4.07e-5 (1.35e-5) | 18.0 | 4.04e-5 (1.28e-5) | 22.2 | 3.56e-5 (1.26e-5) |
//! | quadratic, no split (`extrap2`, `AutoExtrapolated`) | 28.3 | 3.88e-5 (1.29e-5) | 17.6 | 3.44e-5 (1.28e-5) | 21.3 | 3.72e-5 (1.21e-5) |
//!
//! Checkpoints written before carry no order and continue with the linear form, bit for bit.
//!
//! The budget (session 21). Sessions 10–20 took half the target, whatever the solver's own
//! error. P3M's error (mesh and cutoff: a function of the configuration) and the staleness
//! (the configuration's drift since the last evaluation) are independent and add in
//! quadrature, so `AutoExtrapolated` now takes what the target leaves beside the tuner's
//! prediction, √(1 − s²) of the target with s the predicted P3M error over the target
//! ([`staleness_budget`]; never below [`AUTO_BUDGET_FLOOR`], half the target for the solvers
//! without a prediction), and the forces in use stay within the target at the end of every
//! interval. `examples/staleness.rs … extrap` with `STALENESS_PROBES=300` (200 at v_s = 60) and
//! `STALENESS_EXACT=1`, which also measures the forces in use against the exact 2D Ewald sum;
//! `STALENESS_HALF_BUDGET=1` gives the old budget:
//!
//! | bed | s | budget / target | steps/eval. (half → now) | worst (mean) staleness, now | worst (mean) error against exact, half → now |
//! |---|---|---|---|---|---|
//! | reference, v_s = 10 | 0.57 | 0.82 | 28.2 → 33.9 | 6.21e-5 (2.09e-5) | 5.64e-5 (4.58e-5) → 7.47e-5 (4.98e-5) |
//! | small, v_s = 10 | 0.60 | 0.80 | 17.6 → 21.0 | 5.55e-5 (2.12e-5) | 6.87e-5 (5.63e-5) → 7.85e-5 (5.98e-5) |
//! | reference, v_s = 60 | 0.57 | 0.82 | 21.4 → 25.9 | 6.13e-5 (2.27e-5) | 5.51e-5 (4.53e-5) → 7.56e-5 (5.01e-5) |
//!
//! (s is the tuner's prediction; P3M's measured error on these beds is below it, 3.8e-5 of
//! F_rms on the reference bed, `examples/p3m_scan`, so the totals stay well inside the target.)
//!
//! Evaluating the two parts of the Ewald split on intervals of their own buys nothing here:
//! the mesh part (99 % of the rms force, 1.94e-9 N of 1.96e-9 on the reference bed; the
//! slab's mean field is in it) and the real-space
//! part age at the same rate in absolute terms (`examples/split_predictor.rs`: quadratic
//! extrapolation over τ = 25 steps, rms error at the end of the interval 1.92e-5 of F_rms for
//! the real space, 1.93e-5 for the mesh, 2.32e-5 for the sum); and extrapolating with cubics
//! or quartics in time does not lengthen the intervals (end-of-interval error at τ = 35:
//! quadratic 5.67e-5, cubic 5.12e-5, quartic 6.40e-5): the forces are only as smooth in time
//! as the grains' paths, whose accelerations jump at every contact.
//!
//! The slab mesh box height L_z is fixed when the term is created, from the span between the
//! two walls (so that no configuration between the walls can outgrow it) plus the vacuum gap
//! of the setting the tuner chose (`p3m::slab_box_height`); the solver never re-fits during
//! a run, which keeps a run and its continuation from a checkpoint bit-identical.
//!
//! Lees–Edwards (or plain periodic) domains (physics.md §5). The charges and their images form
//! the lattice a_1 = (L_x,0,0), a_2 = (0,L_y,0), a_3 = (δ,0,L_z), δ the image offset remapped
//! into [−L_x/2, L_x/2) ([`super::cell::Cell::lees_edwards`]); `Method::P3m` is then the fully
//! periodic P3M on that cell (tinfoil, neutralising background for Q ≠ 0, no slab term) and
//! `Method::Ewald3d` the exact 3D Ewald sum on it (reference). Every evaluation first sets the
//! solver's cell from the domain's current offset (P3M recomputes its influence functions when
//! the tilt changed), so the result depends only on the configuration and the offset; the
//! remap δ → δ − L_x at δ = L_x/2 changes the forces by no more than the mesh error. The mesh
//! is tuned once, on the most skewed cell (|δ| = L_x/2), so that the accuracy holds at every
//! tilt. Policies: there is no mean field in a periodic box (the field of a neutralised,
//! statistically homogeneous lattice has no z profile to split off), so `Relative` runs without
//! the mean-field split and without its z guard: only the pair criterion, with displacements
//! taken by the Lees–Edwards minimum image (a grain wrapped through the top or bottom does not
//! count as moved by L_z). `Auto` resolves to that `Relative` with
//! pair = C_PAIR ΔF d/F_near, d = (L_x L_y L_z/N)^{1/3}; C_PAIR was calibrated on the slab's
//! near field, which is what the whole periodic force is (not separately calibrated for the
//! sheared bed). The energy returned as the third observable is then the 3D (tinfoil,
//! background) Ewald energy, and E_MI takes the Lees–Edwards minimum image.

use super::cell::Cell;
use super::direct;
use super::ewald2d::Ewald2d;
use super::ewald3d::Ewald3d;
use super::line::{Mmm1d, Mmm1dParams};
use super::p3m::assignment::cubic_weights;
use super::p3m::{Differentiation, Geometry, P3m, P3mParams, Precision};
use super::tune::{tune, tune_slab_spanning, Accuracy, TuneReport};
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
    /// The exact 3D Ewald sum on the (Lees–Edwards) periodic cell (reference; O(N² + NK),
    /// small systems only; periodic domains only).
    Ewald3d,
}

/// When the forces are recomputed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum UpdatePolicy {
    /// Every step.
    EveryStep,
    /// When some charge has moved more than this distance \[m\] since the last evaluation.
    Displacement(f64),
    /// When the displacements since the last evaluation are large *relative to each other*,
    /// in the rms sense of the accuracy target: the rms over neighbor-list pairs of charges
    /// of |δr_i − δr_j| exceeds `pair` \[m\], or the q²-weighted rms over charges of
    /// δz_i − ⟨δz⟩ exceeds `z` \[m\] (lateral components of δ by minimum image). A common
    /// motion of neighbours (the streaming of a sheared bed) does not age the forces, and a
    /// few fast grains (rattlers, the layer sliding on a wall) do not set the rate.
    Relative {
        /// Limit on the relative displacement of neighbouring charges \[m\].
        pair: f64,
        /// Limit on the z displacement relative to the mean z displacement \[m\].
        z: f64,
        /// Smoothing width of the mean field that is recomputed every step \[m\] (see
        /// [`CoulombTerm::add_forces`]).
        width: f64,
    },
    /// `Relative`, with the limits chosen from the accuracy (see the module docs); resolved
    /// to a `Relative` when the term is made.
    Auto,
    /// Evaluations at intervals set by a controller, with the forces between them extrapolated
    /// in time from the last two (linear) or three (quadratic) evaluations, optionally less a
    /// mean field that is fresh every step, as for `Relative`. At each evaluation the
    /// extrapolation to that step is compared with the fresh forces: the rms error e \[N\] sets
    /// the next interval, τ ← τ·clamp(0.9 (budget/e)^(1/(order+1)), ½, 2), since the error of
    /// a degree-d extrapolation grows as τ^(d+1). See the module docs.
    Extrapolated {
        /// Allowed rms error of the extrapolated forces at the end of an interval \[N\].
        budget: f64,
        /// Smoothing width of the mean field \[m\] (as for `Relative`); none: no mean-field split
        /// (2D beds, where the slab's sheet field does not apply).
        width: Option<f64>,
        /// Longest interval \[steps\].
        max_interval: u64,
        /// Degree of the extrapolating polynomial in time: 1 (through the last two
        /// evaluations, error ∝ τ²) or 2 (through the last three, error ∝ τ³).
        order: u8,
    },
    /// `Extrapolated`, with the budget that the accuracy target leaves beside the solver's
    /// predicted error ([`staleness_budget`]), order 2 and no mean-field split; resolved when
    /// the term is made.
    AutoExtrapolated,
}

/// Longest interval of `AutoExtrapolated` \[steps\]: 5 ms at dt = 50 µs, about half the binary
/// contact time, so that the velocities (hence the forces' rates of change) cannot turn over
/// unseen between two evaluations.
pub const AUTO_MAX_INTERVAL: u64 = 100;

/// Least staleness budget of `AutoExtrapolated`, as a fraction of the accuracy target (see
/// [`staleness_budget`]).
pub const AUTO_BUDGET_FLOOR: f64 = 0.25;

/// Budget of `AutoExtrapolated` \[N\]: the rms error the extrapolated forces may reach at the
/// end of an interval, given the accuracy target `target` \[N\] and the solver's own predicted
/// rms error relative to that target, `solver_relative` (P3M: the tuner's prediction; `None`
/// for the other solvers).
///
/// The two errors are independent (one is the mesh and cutoff error of a configuration, the
/// other the drift of the configuration since the last evaluation), so they add in
/// quadrature; the budget is what the target leaves beside the solver's error,
/// √(1 − s²)·target, so that the total stays within the target at every step. It is never
/// below [`AUTO_BUDGET_FLOOR`] of the target: as s → 1 the budget would vanish and force an
/// evaluation every step. The floor holds from s = 0.968 on, where the total is at most
/// √(1 + 1/16) = 1.03 of the target (the tuner keeps s ≤ 1). Without a prediction the budget
/// is half the target.
pub fn staleness_budget(target: f64, solver_relative: Option<f64>) -> f64 {
    match solver_relative {
        Some(s) if s.is_finite() && s >= 0.0 => target * (1.0 - s.min(1.0).powi(2)).sqrt().max(AUTO_BUDGET_FLOOR),
        _ => 0.5 * target,
    }
}

/// Degree of the extrapolation of `AutoExtrapolated` (see the module docs).
pub const AUTO_ORDER: u8 = 2;

/// State of the `Extrapolated` policy between evaluations (checkpointed).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Extrapolation {
    /// Forces less the mean field (the part that is extrapolated) at the evaluation before the
    /// last \[N\], in particle order of `charged`; empty until there have been two evaluations.
    pub previous: Vec<[f64; 3]>,
    /// Term step (`CoulombState::steps`) of that evaluation.
    pub previous_step: u64,
    /// Forces less the mean field at the evaluation before `previous` \[N\] (order 2 only);
    /// empty until there have been three evaluations.
    pub older: Vec<[f64; 3]>,
    /// Term step of that evaluation.
    pub older_step: u64,
    /// Term step of the last evaluation.
    pub last_step: u64,
    /// Steps from the last evaluation to the next.
    pub interval: u64,
    /// rms error of the extrapolation at the last evaluation \[N\] (0 before the second).
    pub last_error: f64,
}

/// What is needed to rebuild a term exactly (checkpoints).
#[derive(Debug, Clone, PartialEq)]
pub struct CoulombState {
    /// Solver.
    pub method: Method,
    /// P3M parameters (mesh as in use); unused for Ewald2d.
    pub params: P3mParams,
    /// Mesh box height L_z \[m\] (P3M; the domain's L_z in a periodic domain) or the Ewald
    /// tolerance (Ewald2d, Ewald3d).
    pub lz: f64,
    /// Update policy.
    pub policy: UpdatePolicy,
    /// Cached forces on the charged particles \[N\], in particle order of `charged`.
    pub forces: Vec<[f64; 3]>,
    /// Positions of the charged particles at the last evaluation \[m\].
    pub reference: Vec<[f64; 3]>,
    /// Energy E_2D of the last evaluation \[J\]; `None` where that evaluation computed forces
    /// only (P3M in a run: [`CoulombTerm::energies`] gives fresh energies).
    pub energy: Option<f64>,
    /// Evaluations so far.
    pub evaluations: u64,
    /// Steps since the term was created.
    pub steps: u64,
    /// MMM1D parameters (`Method::Mmm1d` only).
    pub line: Option<Mmm1dParams>,
    /// `Extrapolated` policy only.
    pub extrapolation: Option<Extrapolation>,
}

enum Solver {
    P3m(Box<P3m>),
    Ewald2d(Box<Ewald2d>),
    Mmm1d(Box<Mmm1d>),
    /// The Ewald tolerance and the solver for the last tilt (rebuilt when the tilt changes).
    Ewald3d(f64, Option<(f64, Box<Ewald3d>)>),
}

/// The periodic box [L_x, L_y, L_z] [m] of a periodic-z domain.
#[derive(Clone, Copy, Debug)]
struct PeriodicBox([f64; 3]);

impl PeriodicBox {
    fn cell(&self, offset: f64) -> Result<Cell> {
        let [lx, ly, lz] = self.0;
        Cell::lees_edwards(lx, ly, lz, offset).map_err(Error::Setup)
    }
}

impl Solver {
    /// Overwrite `forces` [N] and return the energy [J]; the P3M box never re-fits. In a
    /// periodic box the cell first follows the image offset `offset` [m]. Without `energy`,
    /// P3M computes the forces only (the same bits, ~8 % faster) and returns NaN.
    fn compute(&mut self, pos: &[[f64; 3]], q: &[f64], forces: &mut [[f64; 3]], periodic: Option<PeriodicBox>, offset: f64, energy: bool) -> Result<f64> {
        match self {
            Solver::P3m(p) => {
                if let Some(b) = periodic {
                    p.set_cell(b.cell(offset)?.a).map_err(Error::Setup)?;
                }
                if energy {
                    p.try_compute(pos, q, forces).map_err(Error::Unstable)
                } else {
                    p.try_compute_forces(pos, q, forces).map_err(Error::Unstable).map(|()| f64::NAN)
                }
            }
            Solver::Ewald2d(e) => Ok(e.compute(pos, q, forces)),
            Solver::Mmm1d(m) => Ok(m.compute(pos, q, forces)),
            Solver::Ewald3d(tol, cached) => {
                let cell = periodic.ok_or_else(|| Error::Setup("Ewald3d needs a periodic domain".into()))?.cell(offset)?;
                let tilt = cell.a[2][0];
                if cached.as_ref().is_none_or(|c| c.0 != tilt) {
                    *cached = Some((tilt, Box::new(Ewald3d::with_tolerance(cell.a, *tol).map_err(Error::Setup)?)));
                }
                Ok(cached.as_ref().expect("just built").1.compute(pos, q, forces))
            }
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
    /// The periodic box of a periodic-z (Lees–Edwards) domain; `None` for a slab.
    periodic: Option<PeriodicBox>,
    /// Per particle: displacement since the last evaluation [m] (charged) and 1.0/0.0 for
    /// charged/uncharged, scratch of the `Relative` criterion.
    disp: Vec<[f64; 4]>,
    /// `Relative` only: the cached forces minus the mean field at the evaluation [N].
    rest: Vec<[f64; 3]>,
    /// `Relative` only: mean-field force F_z [N] at the current positions.
    mf: Vec<f64>,
    zbuf: Vec<f64>,
    mf_rho: Vec<f64>,
    /// Per-node partial sums of the mean-field charge (see `mean_field`).
    mf_lanes: Vec<[f64; 4]>,
    /// `Extrapolated` only: the extrapolated rest at an evaluation, to measure its error [N].
    pred: Vec<[f64; 3]>,
    /// P3M only: seconds in the real-space and in the mesh part, summed over evaluations.
    solver_seconds: (f64, f64),
    /// Seconds inside evaluations (gathering the charges, the solver, the mean-field split
    /// and the extrapolation bookkeeping), summed over evaluations.
    evaluation_seconds: f64,
    /// Workers for the solver and the per-step force sum ([`CoulombTerm::set_pool`]).
    pool: Option<std::sync::Arc<rayon::ThreadPool>>,
}

/// Charges per task of the threaded force sum ([`CoulombTerm::add_forces`]).
const ADD_CHUNK: usize = 4096;

const EWALD_TOLERANCE: f64 = 1e-12;

impl CoulombTerm {
    /// Make the term for the charges currently in `particles`, tuned for `accuracy`, and
    /// evaluate the forces once. `mesh_precision` sets the P3M mesh's floating-point type;
    /// `None` leaves it to the tuner ([`super::tune::mesh_precision`]). The other methods
    /// compute in `f64` whatever it says.
    ///
    /// # Errors
    /// No charged particle, a method that does not fit the domain (Ewald2d and Mmm1d need
    /// walls in z, Ewald3d a periodic z), or a tuning failure.
    pub fn new(method: Method, accuracy: Accuracy, policy: UpdatePolicy, mesh_precision: Option<Precision>, particles: &ParticleState, domain: &Domain) -> Result<Self> {
        let charged = charged_indices(particles);
        if charged.is_empty() {
            return Err(Error::Setup("electrostatics needs at least one charged grain; assign charges first".into()));
        }
        let periodic = periodic_box(domain);
        match (method, periodic.is_some()) {
            (Method::Ewald2d | Method::Mmm1d, true) => {
                return Err(Error::Setup(format!(
                    "electrostatics method {method:?} needs a domain bounded by walls in z; a periodic (Lees–Edwards) domain takes P3m or Ewald3d"
                )))
            }
            (Method::Ewald3d, false) => {
                return Err(Error::Setup("electrostatics method Ewald3d needs a periodic (Lees–Edwards) domain; a walled domain takes P3m, Ewald2d or Mmm1d".into()))
            }
            _ => {}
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
        if let UpdatePolicy::Extrapolated { budget, width, max_interval, order } = policy {
            check_order(order)?;
            for (name, d) in [("electrostatics.extrapolation_budget", budget), ("electrostatics.mean_field_width", width.unwrap_or(1.0))] {
                if !(d.is_finite() && d > 0.0) {
                    return Err(Error::invalid(name, d, "must be finite and > 0"));
                }
            }
            if max_interval == 0 {
                return Err(Error::invalid("electrostatics.max_interval", 0.0, "must be at least 1 step"));
            }
        }
        let pos: Vec<[f64; 3]> = charged.iter().map(|&i| particles.position[i as usize]).collect();
        let q: Vec<f64> = charged.iter().map(|&i| particles.charge[i as usize]).collect();
        let mut line = None;
        let (solver, params, lz, report) = match method {
            Method::P3m if periodic.is_some() => {
                let b = periodic.expect("checked");
                let mut rep = tune_lees_edwards(accuracy, &pos, &q, b.0)?;
                rep.params.precision = mesh_precision.unwrap_or(rep.params.precision);
                let solver = P3m::new(rep.params, Geometry::Periodic { cell: b.cell(domain.shear_offset())?.a }).map_err(Error::Setup)?;
                (Solver::P3m(Box::new(solver)), rep.params, b.0[2], Some(rep))
            }
            Method::Ewald3d => (Solver::Ewald3d(EWALD_TOLERANCE, None), NO_P3M, EWALD_TOLERANCE, None),
            Method::P3m => {
                // The box covers every configuration between the wall planes with the tuned
                // gap, and the mesh is searched in that box.
                let h_walls = domain.wall_z[1] - domain.wall_z[0];
                let mut rep = tune_slab_spanning(accuracy, &pos, &q, domain.lx, domain.ly, h_walls).map_err(Error::Setup)?;
                rep.params.precision = mesh_precision.unwrap_or(rep.params.precision);
                let lz = match rep.geometry {
                    Geometry::Slab { lz: Some(l), .. } => l,
                    _ => return Err(Error::Setup("tuner returned a slab without L_z".into())),
                };
                let params = rep.params;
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
        let state = CoulombState { method, params, lz, policy, forces: vec![[0.0; 3]; n], reference: pos.clone(), energy: None, evaluations: 0, steps: 0, line, extrapolation: None };
        let mut term = CoulombTerm::assemble(solver, state, charged, q, pos, report, domain, periodic);
        if let UpdatePolicy::Extrapolated { .. } = policy {
            term.state.extrapolation = Some(Extrapolation { interval: 1, ..Default::default() });
        }
        term.evaluate(particles, domain)?;
        if policy == UpdatePolicy::Auto || policy == UpdatePolicy::AutoExtrapolated {
            let target = target(term.rms_force());
            let relative = if method == Method::Mmm1d {
                auto_line_policy(target, &term.pos, &term.q, domain)
            } else if let Some(b) = periodic {
                auto_periodic_policy(target, &term.q, b.0)
            } else {
                auto_policy(target, &term.pos, &term.q, domain)
            };
            term.state.policy = match (policy, relative) {
                (UpdatePolicy::AutoExtrapolated, _) => {
                    // No mean-field split: the extrapolation follows the mean field as well as
                    // the split does, at no per-step cost (module docs).
                    let width = None;
                    term.state.extrapolation = Some(Extrapolation { interval: 1, last_step: term.state.steps, ..Default::default() });
                    let solver_relative = term.report.as_ref().map(|r| r.predicted_rms_error_newton / r.target_newton);
                    UpdatePolicy::Extrapolated { budget: staleness_budget(target, solver_relative), width, max_interval: AUTO_MAX_INTERVAL, order: AUTO_ORDER }
                }
                _ => relative,
            };
            term.split_mean_field();
        }
        Ok(term)
    }

    /// The term around a solver and its state, with empty work buffers (made and restored terms alike).
    #[allow(clippy::too_many_arguments)]
    fn assemble(solver: Solver, state: CoulombState, charged: Vec<u32>, q: Vec<f64>, pos: Vec<[f64; 3]>, report: Option<TuneReport>, domain: &Domain, periodic: Option<PeriodicBox>) -> Self {
        let n = charged.len();
        CoulombTerm {
            solver,
            state,
            charged,
            q,
            pos,
            scratch: vec![[0.0; 3]; n],
            report,
            lx: domain.lx,
            ly: domain.ly,
            periodic,
            disp: Vec::new(),
            rest: Vec::new(),
            mf: Vec::new(),
            zbuf: Vec::new(),
            mf_rho: Vec::new(),
            mf_lanes: Vec::new(),
            pred: Vec::new(),
            solver_seconds: (0.0, 0.0),
            evaluation_seconds: 0.0,
            pool: None,
        }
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
        if let UpdatePolicy::Extrapolated { order, .. } = saved.policy {
            check_order(order)?;
        }
        if let Some(ex) = &saved.extrapolation {
            for (name, rows) in [("previous", ex.previous.len()), ("older", ex.older.len())] {
                if rows != 0 && rows != charged.len() {
                    return Err(Error::Shape(format!("saved extrapolation state '{name}' has {rows} rows, the particles {} charges", charged.len())));
                }
            }
        }
        let periodic = periodic_box(domain);
        let solver = match saved.method {
            Method::P3m if periodic.is_some() => {
                let b = periodic.expect("checked");
                if saved.lz != b.0[2] {
                    return Err(Error::Shape(format!("saved periodic electrostatics has L_z = {} m, the domain {} m", saved.lz, b.0[2])));
                }
                Solver::P3m(Box::new(P3m::new(saved.params, Geometry::Periodic { cell: b.cell(domain.shear_offset())?.a }).map_err(Error::Setup)?))
            }
            Method::Ewald3d => {
                if periodic.is_none() {
                    return Err(Error::Setup("saved Ewald3d electrostatics needs a periodic domain".into()));
                }
                Solver::Ewald3d(saved.lz, None)
            }
            Method::P3m => Solver::P3m(Box::new(build_p3m(saved.params, saved.lz, domain)?)),
            Method::Ewald2d => Solver::Ewald2d(Box::new(Ewald2d::with_tolerance(domain.lx, domain.ly, saved.lz).map_err(Error::Setup)?)),
            Method::Mmm1d => {
                let params = saved.line.ok_or_else(|| Error::Shape("saved MMM1D electrostatics lacks its parameters".into()))?;
                Solver::Mmm1d(Box::new(Mmm1d::new(params, domain.lx).map_err(Error::Setup)?))
            }
        };
        let q: Vec<f64> = charged.iter().map(|&i| particles.charge[i as usize]).collect();
        let pos = saved.reference.clone();
        let mut term = CoulombTerm::assemble(solver, saved, charged, q, pos, None, domain, periodic);
        // The split depends only on the saved forces and reference positions: same bits.
        term.split_mean_field();
        Ok(term)
    }

    /// Follows a reordering of the particles: `order[k]` is the former index of particle k of
    /// `particles` (already reordered, see [`ParticleState::permute`]). The charges stay in
    /// increasing particle index, so the saved forces, reference positions and extrapolation
    /// rows are reordered with them, and the rest is split again as [`CoulombTerm::restore`]
    /// does: the term then continues exactly as one restored from a snapshot of the
    /// reordered particles.
    ///
    /// # Panics
    /// If the charged particles are not the same set as before.
    pub fn permute(&mut self, order: &[u32], particles: &ParticleState) {
        let mut slot_of = vec![u32::MAX; order.len()];
        for (k, &i) in self.charged.iter().enumerate() {
            slot_of[i as usize] = k as u32;
        }
        let charged = charged_indices(particles);
        assert_eq!(charged.len(), self.charged.len(), "the reordered particles carry {} charges, the term {}", charged.len(), self.charged.len());
        let slots: Vec<usize> = charged
            .iter()
            .map(|&i| {
                let s = slot_of[order[i as usize] as usize];
                assert!(s != u32::MAX, "particle {i} is charged now but was not before the reordering");
                s as usize
            })
            .collect();
        let take = |v: &[[f64; 3]]| -> Vec<[f64; 3]> { slots.iter().map(|&s| v[s]).collect() };
        self.state.forces = take(&self.state.forces);
        self.state.reference = take(&self.state.reference);
        if let Some(ex) = &mut self.state.extrapolation {
            for rows in [&mut ex.previous, &mut ex.older] {
                if !rows.is_empty() {
                    *rows = take(rows);
                }
            }
        }
        self.q = charged.iter().map(|&i| particles.charge[i as usize]).collect();
        self.pos.clone_from(&self.state.reference);
        self.charged = charged;
        self.split_mean_field();
        if let Solver::P3m(p) = &mut self.solver {
            p.forget_pairs();
        }
    }

    fn gather(&mut self, particles: &ParticleState) {
        let charged = &self.charged[..];
        crate::parallel::for_chunks_mut(self.pool.as_deref(), &mut self.pos, ADD_CHUNK, |lo, c| {
            for (p, &i) in c.iter_mut().zip(&charged[lo..]) {
                *p = particles.position[i as usize];
            }
        });
    }

    fn evaluate(&mut self, particles: &ParticleState, domain: &Domain) -> Result<()> {
        let extrapolating = self.state.extrapolation.is_some() && !self.rest.is_empty();
        let w = if extrapolating {
            // The extrapolation to this step, before the fresh forces replace it.
            let w = self.extrapolation_weights();
            let keep_older = matches!(self.state.policy, UpdatePolicy::Extrapolated { order: 2, .. });
            let ex = self.state.extrapolation.as_mut().expect("checked");
            self.pred.clear();
            self.pred.resize(self.rest.len(), [0.0; 3]);
            let (rest, previous, older) = (&self.rest[..], &ex.previous[..], &ex.older[..]);
            // Per charge, so on the pool (the same bits).
            crate::parallel::for_chunks_mut(self.pool.as_deref(), &mut self.pred, ADD_CHUNK, |lo, c| {
                let r = lo..lo + c.len();
                for_each_extrapolated(w, &rest[r.clone()], part_of(previous, &r), part_of(older, &r), |k, v| c[k] = v);
            });
            // older ← previous ← rest (rest is then refilled from the fresh forces).
            if keep_older {
                std::mem::swap(&mut ex.older, &mut ex.previous);
                ex.older_step = ex.previous_step;
            }
            std::mem::swap(&mut self.rest, &mut ex.previous);
            w
        } else {
            Weights::Hold
        };
        self.gather(particles);
        // Runs need the forces only; observables ask for fresh energies (`energies`).
        let e = self.solver.compute(&self.pos, &self.q, &mut self.state.forces, self.periodic, domain.shear_offset(), false)?;
        self.state.energy = Some(e).filter(|e| !e.is_nan());
        if let Solver::P3m(p) = &self.solver {
            let t = p.timings();
            self.solver_seconds.0 += t.real_space;
            self.solver_seconds.1 += t.mesh();
        }
        let pos = &self.pos[..];
        crate::parallel::for_chunks_mut(self.pool.as_deref(), &mut self.state.reference, ADD_CHUNK, |lo, c| c.copy_from_slice(&pos[lo..lo + c.len()]));
        self.state.evaluations += 1;
        self.split_mean_field();
        if extrapolating {
            let UpdatePolicy::Extrapolated { budget, max_interval, .. } = self.state.policy else { unreachable!("extrapolation state without the policy") };
            // The error of a polynomial of degree d grows as τ^(d+1): the next interval is
            // scaled by the (d+1)-th root of budget/error, d that of this prediction (lower
            // early in a run; a hold is treated as linear).
            let root = |r: f64| match w {
                Weights::Quadratic(..) => r.cbrt(),
                Weights::Hold | Weights::Linear(_) => r.sqrt(),
            };
            let n = self.rest.len().max(1) as f64;
            let e2: f64 = self.rest.iter().zip(&self.pred).map(|(r, p)| (r[0] - p[0]).powi(2) + (r[1] - p[1]).powi(2) + (r[2] - p[2]).powi(2)).sum::<f64>() / n;
            let e = e2.sqrt();
            let ex = self.state.extrapolation.as_mut().expect("checked");
            ex.previous_step = ex.last_step;
            ex.last_step = self.state.steps;
            ex.last_error = e;
            let factor = if e > 0.0 { (0.9 * root(budget / e)).clamp(0.5, 2.0) } else { 2.0 };
            ex.interval = ((ex.interval as f64 * factor).floor() as u64).clamp(1, max_interval);
        }
        Ok(())
    }

    /// Runs the solver's threaded passes (P3M: assignment, FFTs, interpolation) and the
    /// per-step force sum on `pool`; the forces are the same bit for bit. The other solvers
    /// run on the calling thread.
    pub fn set_pool(&mut self, pool: Option<std::sync::Arc<rayon::ThreadPool>>) {
        if let Solver::P3m(p) = &mut self.solver {
            p.set_pool(pool.clone());
        }
        self.pool = pool;
    }

    /// The weights of the extrapolation to the current step (see [`Weights`]).
    fn extrapolation_weights(&self) -> Weights {
        let Some(ex) = &self.state.extrapolation else { return Weights::Hold };
        let quadratic = matches!(self.state.policy, UpdatePolicy::Extrapolated { order: 2, .. });
        if ex.previous.is_empty() || ex.last_step <= ex.previous_step {
            return Weights::Hold;
        }
        let t = self.state.steps as f64;
        let (t2, t1) = (ex.last_step as f64, ex.previous_step as f64);
        if quadratic && !ex.older.is_empty() && ex.previous_step > ex.older_step {
            let (w2, w1, w0) = lagrange_weights(t, [ex.older_step as f64, t1, t2]);
            return Weights::Quadratic(w2, w1, w0);
        }
        Weights::Linear((t - t2) / (t2 - t1))
    }

    /// `Relative` policy: rest = cached forces − mean field at the reference positions (and
    /// the current mean field set to that of the reference). A no-op for other policies.
    fn split_mean_field(&mut self) {
        let width = match self.state.policy {
            UpdatePolicy::Relative { width, .. } => width,
            UpdatePolicy::Extrapolated { width: Some(w), .. } => w,
            UpdatePolicy::Extrapolated { width: None, .. } => {
                self.rest.clear();
                self.rest.extend_from_slice(&self.state.forces);
                self.mf.clear();
                self.mf.resize(self.charged.len(), 0.0);
                return;
            }
            _ => return,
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
        if self.periodic.is_some() {
            // No mean field in a periodic box (module docs): the whole force is cached.
            self.mf.fill(0.0);
            return;
        }
        if n == 0 {
            return;
        }
        let inv = 1.0 / width;
        // The weights are computed again in each pass instead of stored (40 bytes per charge
        // written and read back every step, from memory at 10⁵ charges). The first node j0 rises with z,
        // so the lowest and highest nodes are those of the lowest and highest charge.
        let (zlo, zhi) = self.zbuf.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &z| (a.min(z), b.max(z)));
        let (lo, hi) = (cubic_weights(zlo * inv).1, cubic_weights(zhi * inv).1 + P as i64 - 1);
        let nodes = (hi - lo + 1) as usize;
        // Four partial sums per node, charge k into lane k mod 4: with a few nodes per slab
        // height, one sum per node would chain every charge's update through store-to-load
        // forwarding of the same few addresses.
        self.mf_lanes.clear();
        self.mf_lanes.resize(nodes, [0.0; 4]);
        for (k, &z) in self.zbuf.iter().enumerate() {
            let (w, j0) = cubic_weights(z * inv);
            let base = (j0 - lo) as usize;
            for a in 0..P {
                self.mf_lanes[base + a][k & 3] += self.q[k] * w[a];
            }
        }
        self.mf_rho.clear();
        self.mf_rho.extend(self.mf_lanes.iter().map(|l| (l[0] + l[1]) + (l[2] + l[3])));
        let qt: f64 = self.mf_rho.iter().sum();
        let pf = 1.0 / (2.0 * crate::units::EPSILON_0 * self.lx * self.ly);
        // Node field: Q_below − Q_above with Q_above = Q − Q_below − ρ_m (sign(0) = 0).
        let mut below = 0.0;
        for r in self.mf_rho.iter_mut() {
            let rho = *r;
            *r = pf * (below - (qt - below - rho));
            below += rho;
        }
        for ((m, &z), &q) in self.mf.iter_mut().zip(&self.zbuf).zip(&self.q) {
            let (w, j0) = cubic_weights(z * inv);
            let base = (j0 - lo) as usize;
            let mut e = 0.0;
            for a in 0..P {
                e += w[a] * self.mf_rho[base + a];
            }
            *m = q * e;
        }
    }

    /// Called once per step before the forces are summed: re-evaluate if the policy says so.
    /// `first`/`second` are the neighbor-list pairs (particle indices) that the `Relative`
    /// criterion compares; `domain` gives the current Lees–Edwards offset. Returns whether it
    /// evaluated.
    ///
    /// # Errors
    /// The solver failed (a charge left the region the mesh covers).
    pub fn update(&mut self, particles: &ParticleState, domain: &Domain, first: &[u32], second: &[u32]) -> Result<bool> {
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
            UpdatePolicy::Relative { pair, z, .. } => self.relative_due(particles, domain.shear_offset(), first, second, pair, z),
            UpdatePolicy::Extrapolated { .. } | UpdatePolicy::AutoExtrapolated => match &self.state.extrapolation {
                Some(ex) => self.state.steps >= ex.last_step + ex.interval,
                None => true,
            },
        };
        if due {
            let t = std::time::Instant::now();
            self.evaluate(particles, domain)?;
            self.evaluation_seconds += t.elapsed().as_secs_f64();
        } else if let UpdatePolicy::Relative { width, .. } | UpdatePolicy::Extrapolated { width: Some(width), .. } = self.state.policy {
            // The mean field depends on z only: fresh every step.
            self.zbuf.clear();
            self.zbuf.extend(self.charged.iter().map(|&i| particles.position[i as usize][2]));
            self.mean_field(width);
        }
        Ok(due)
    }

    /// The `Relative` criterion (see [`UpdatePolicy::Relative`]): O(N + pairs), no allocation
    /// once sized, no branches in the pair loop.
    fn relative_due(&mut self, particles: &ParticleState, offset: f64, first: &[u32], second: &[u32], pair: f64, z: f64) -> bool {
        let np = particles.len();
        self.disp.clear();
        self.disp.resize(np, [0.0; 4]);
        let (lx, ly) = (self.lx, self.ly);
        let mut sum_dz = 0.0;
        for (&i, r) in self.charged.iter().zip(&self.state.reference) {
            let p = particles.position[i as usize];
            let mut d = [p[0] - r[0], p[1] - r[1], p[2] - r[2]];
            if let Some(b) = self.periodic {
                // A grain wrapped through the top or bottom sits at its image −n a_3 of the
                // current lattice: undo that before the lateral minimum image.
                let n = (d[2] / b.0[2]).round();
                d[2] -= n * b.0[2];
                d[0] -= n * offset;
            }
            // Positions are wrapped at neighbor-list rebuilds: take the lateral minimum image.
            d[0] -= lx * (d[0] / lx).round();
            d[1] -= ly * (d[1] / ly).round();
            sum_dz += d[2];
            self.disp[i as usize] = [d[0], d[1], d[2], 1.0];
        }
        let nc = self.charged.len().max(1) as f64;
        let mean_dz = sum_dz / nc;
        // The z guard protects the slab's mean-field split, which a periodic box does not have.
        let z = if self.periodic.is_some() { f64::INFINITY } else { z };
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

    /// Add the Coulomb forces in use to `force` (n, 3) \[N\]: the cached ones, or for the
    /// `Relative` policy the cached forces less their mean field plus the current mean field.
    pub fn add_forces(&self, force: &mut [[f64; 3]]) {
        let charged = &self.charged;
        let add = |t: &mut [f64; 3], v: [f64; 3]| {
            t[0] += v[0];
            t[1] += v[1];
            t[2] += v[2];
        };
        match self.pool.as_deref() {
            Some(pool) if charged.len() > ADD_CHUNK => {
                use rayon::prelude::*;
                assert!(charged.last().is_none_or(|&i| (i as usize) < force.len()), "forces for every charged particle");
                let out = crate::parallel::SharedMut::new(force);
                pool.install(|| {
                    (0..charged.len().div_ceil(ADD_CHUNK)).into_par_iter().for_each(|c| {
                        let range = c * ADD_CHUNK..((c + 1) * ADD_CHUNK).min(charged.len());
                        // SAFETY: `charged` is strictly increasing, so each particle once.
                        self.for_each_in_use_in(range, |k, v| add(unsafe { out.get(charged[k] as usize) }, v));
                    });
                });
            }
            _ => self.for_each_in_use(|k, v| add(&mut force[charged[k] as usize], v)),
        }
    }

    /// The Coulomb forces in use on the charged particles \[N\] (see [`CoulombTerm::add_forces`]).
    pub fn applied_forces(&self) -> Vec<[f64; 3]> {
        let mut out = vec![[0.0; 3]; self.charged.len()];
        self.for_each_in_use(|k, v| out[k] = v);
        out
    }

    /// Calls `f(k, F_k)` for every charge k (in `charged` order) with the force in use [N]:
    /// the cached force (held policies), the cached rest plus the current mean field
    /// (`Relative`), or the rest extrapolated from the last two evaluations plus the mean
    /// field (`Extrapolated`; held until there are two). One loop per policy, no branch inside.
    #[inline(always)]
    fn for_each_in_use(&self, f: impl FnMut(usize, [f64; 3])) {
        self.for_each_in_use_in(0..self.charged.len(), f);
    }

    /// [`CoulombTerm::for_each_in_use`] for the charges k in `range` only.
    #[inline(always)]
    fn for_each_in_use_in(&self, range: std::ops::Range<usize>, mut f: impl FnMut(usize, [f64; 3])) {
        let lo = range.start;
        let extrapolated = match (self.state.policy, &self.state.extrapolation) {
            (UpdatePolicy::Extrapolated { .. }, Some(ex)) if !ex.previous.is_empty() => Some(ex),
            _ => None,
        };
        let (rest, forces) = (part_of(&self.rest, &range), part_of(&self.state.forces, &range));
        let mf = part_of(&self.mf, &range);
        match (self.state.policy, extrapolated) {
            (UpdatePolicy::Extrapolated { width: None, .. }, Some(ex)) => for_each_extrapolated(self.extrapolation_weights(), rest, part_of(&ex.previous, &range), part_of(&ex.older, &range), |k, v| f(lo + k, v)),
            (_, Some(ex)) => {
                for_each_extrapolated(self.extrapolation_weights(), rest, part_of(&ex.previous, &range), part_of(&ex.older, &range), |k, v| f(lo + k, [v[0], v[1], v[2] + mf[k]]));
            }
            (UpdatePolicy::Relative { .. } | UpdatePolicy::Extrapolated { .. }, None) => {
                for (k, (r, m)) in rest.iter().zip(mf).enumerate() {
                    f(lo + k, [r[0], r[1], r[2] + m]);
                }
            }
            _ => {
                for (k, v) in forces.iter().enumerate() {
                    f(lo + k, *v);
                }
            }
        }
    }

    /// Fresh energies of the current configuration \[J\]: (E_MI, E_dir, E_2D), without touching
    /// the cached forces. In a periodic (Lees–Edwards) domain the third is the 3D Ewald energy
    /// of the tilted cell and E_MI takes the Lees–Edwards minimum image (module docs).
    ///
    /// # Errors
    /// The solver failed.
    pub fn energies(&mut self, particles: &ParticleState, domain: &Domain) -> Result<(f64, f64, f64)> {
        self.gather(particles);
        let e_mi = match self.periodic {
            Some(b) => direct::energy_minimum_image_sheared(&self.pos, &self.q, b.0, domain.shear_offset()),
            None => direct::energy_minimum_image_on(self.pool.as_deref(), &self.pos, &self.q, domain.lx, domain.ly),
        };
        let e_dir = direct::energy_no_images_on(self.pool.as_deref(), &self.pos, &self.q);
        let e_2d = self.solver.compute(&self.pos, &self.q, &mut self.scratch, self.periodic, domain.shear_offset(), true)?;
        Ok((e_mi, e_dir, e_2d))
    }

    /// Fresh forces of the current configuration on the charged particles \[N\] (for staleness checks).
    ///
    /// # Errors
    /// The solver failed.
    pub fn fresh_forces(&mut self, particles: &ParticleState, domain: &Domain) -> Result<Vec<[f64; 3]>> {
        self.gather(particles);
        self.solver.compute(&self.pos, &self.q, &mut self.scratch, self.periodic, domain.shear_offset(), false)?;
        Ok(self.scratch.clone())
    }

    /// Seconds spent by the P3M solver in its real-space and in its mesh part (assignment,
    /// FFTs, interpolation, slab correction), summed over the evaluations of this term
    /// ((0, 0) for Ewald2d and MMM1D).
    pub fn solver_seconds(&self) -> (f64, f64) {
        self.solver_seconds
    }

    /// Seconds spent inside the evaluations of [`CoulombTerm::update`] (the solver plus the
    /// gathering and the policy's bookkeeping at an evaluation), summed over this term's
    /// evaluations; the rest of the term's time is the per-step work of the update policy
    /// (mean field, extrapolated forces) and adding the forces.
    pub fn evaluation_seconds(&self) -> f64 {
        self.evaluation_seconds
    }

    /// Indices of the charged particles.
    pub fn charged(&self) -> &[u32] {
        &self.charged
    }

    /// Builds of the P3M real-space pair list so far (0 for other solvers).
    pub fn pair_list_builds(&self) -> usize {
        match &self.solver {
            Solver::P3m(p) => p.pair_list_builds(),
            _ => 0,
        }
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

/// How the rest (forces less the mean field) is predicted from the stored evaluations: held
/// (one evaluation so far), linear through the last two, r + (r − p)·x with
/// x = (t − t_last)/(t_last − t_prev), or the Lagrange polynomial through the last three,
/// w_r·r + w_p·p + w_o·o.
#[derive(Debug, Clone, Copy)]
enum Weights {
    Hold,
    Linear(f64),
    Quadratic(f64, f64, f64),
}

/// An extrapolation order the policy supports (1 or 2).
fn check_order(order: u8) -> Result<()> {
    match order {
        1 | 2 => Ok(()),
        _ => Err(Error::invalid("electrostatics.extrapolation_order", order as f64, "must be 1 (linear) or 2 (quadratic)")),
    }
}

/// The Lagrange basis through the nodes t0 < t1 < t2, evaluated at t: (w2, w1, w0), the
/// weights of the values at t2, t1 and t0 (they sum to 1; exact for quadratics).
fn lagrange_weights(t: f64, [t0, t1, t2]: [f64; 3]) -> (f64, f64, f64) {
    let w2 = (t - t0) * (t - t1) / ((t2 - t0) * (t2 - t1));
    let w1 = (t - t0) * (t - t2) / ((t1 - t0) * (t1 - t2));
    let w0 = (t - t1) * (t - t2) / ((t0 - t1) * (t0 - t2));
    (w2, w1, w0)
}

/// The values `r` of a per-charge array, or the array itself where the policy does not use
/// it (empty).
fn part_of<'a, T>(v: &'a [T], r: &std::ops::Range<usize>) -> &'a [T] {
    if v.is_empty() {
        v
    } else {
        &v[r.clone()]
    }
}

/// Calls `f(k, prediction_k)` for every charge k; one loop per form, no branch inside.
#[inline(always)]
fn for_each_extrapolated(w: Weights, rest: &[[f64; 3]], previous: &[[f64; 3]], older: &[[f64; 3]], mut f: impl FnMut(usize, [f64; 3])) {
    match w {
        Weights::Hold => {
            for (k, r) in rest.iter().enumerate() {
                f(k, *r);
            }
        }
        Weights::Linear(x) => {
            for (k, (r, p)) in rest.iter().zip(previous).enumerate() {
                f(k, [r[0] + (r[0] - p[0]) * x, r[1] + (r[1] - p[1]) * x, r[2] + (r[2] - p[2]) * x]);
            }
        }
        Weights::Quadratic(wr, wp, wo) => {
            for (k, ((r, p), o)) in rest.iter().zip(previous).zip(older).enumerate() {
                f(k, [wr * r[0] + wp * p[0] + wo * o[0], wr * r[1] + wp * p[1] + wo * o[1], wr * r[2] + wp * p[2] + wo * o[2]]);
            }
        }
    }
}

/// Limits of [`UpdatePolicy::Auto`] for the target rms force error `target` \[N\]:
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

/// `Auto` for a periodic (Lees–Edwards) box [L_x, L_y, L_z] `l` \[m\]: `Relative` with
/// pair = C_PAIR ΔF d/F_near, d = (L_x L_y L_z/N)^{1/3}, F_near = k_e⟨q²⟩/d²; no mean field,
/// so `z` (set equal to `pair`) and `width` (2d) are unused (module docs).
pub fn auto_periodic_policy(target: f64, q: &[f64], l: [f64; 3]) -> UpdatePolicy {
    let n = q.len().max(1) as f64;
    let d = (l[0] * l[1] * l[2] / n).cbrt();
    let q2 = q.iter().map(|x| x * x).sum::<f64>() / n;
    let f_near = crate::units::K_E * q2 / (d * d);
    let pair = AUTO_PAIR * target * d / f_near;
    UpdatePolicy::Relative { pair, z: pair, width: AUTO_WIDTH * d }
}

/// P3M parameters for `accuracy` in the periodic Lees–Edwards box `l` = [L_x, L_y, L_z] \[m\],
/// valid at every tilt: tuned on the most skewed representative cell, δ = −L_x/2 (longest a_3,
/// smallest widths, hence the largest predicted mesh and real-space errors). The mesh is then
/// kept for the whole run while the cell follows the offset.
///
/// # Errors
/// No charge, or no setting reaches the accuracy.
pub fn tune_lees_edwards(accuracy: Accuracy, pos: &[[f64; 3]], q: &[f64], l: [f64; 3]) -> Result<TuneReport> {
    let cell = PeriodicBox(l).cell(-0.5 * l[0])?;
    tune(accuracy, pos, q, &Geometry::Periodic { cell: cell.a }).map_err(Error::Setup)
}

fn periodic_box(domain: &Domain) -> Option<PeriodicBox> {
    domain.lz.map(|lz| PeriodicBox([domain.lx, domain.ly, lz]))
}

const NO_P3M: P3mParams = P3mParams { alpha: 0.0, r_cut: 0.0, mesh: [0; 3], order: 0, differentiation: Differentiation::Ik, precision: Precision::Double };

/// Calibration constant of the pair limit of [`auto_policy`].
pub const AUTO_PAIR: f64 = 0.13;
/// Calibration constant of the z limit of [`auto_policy`].
pub const AUTO_Z: f64 = 2.0;
/// Mean-field smoothing width of [`auto_policy`] in mean spacings.
pub const AUTO_WIDTH: f64 = 2.0;

fn build_p3m(params: P3mParams, lz: f64, domain: &Domain) -> Result<P3m> {
    P3m::new(params, Geometry::Slab { lx: domain.lx, ly: domain.ly, lz: Some(lz) })
        .map_err(Error::Setup)
}

fn charged_indices(p: &ParticleState) -> Vec<u32> {
    (0..p.len()).filter(|&i| p.charge[i] != 0.0).map(|i| i as u32).collect()
}

fn z_span(pos: &[[f64; 3]]) -> f64 {
    let (lo, hi) = pos.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| (a.min(p[2]), b.max(p[2])));
    (hi - lo).max(0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_staleness_budget_is_what_the_target_leaves_beside_the_solver_error() {
        let t = 2.0e-13;
        assert!((staleness_budget(t, Some(0.6)) - 0.8 * t).abs() < 1e-12 * t);
        assert_eq!(staleness_budget(t, Some(0.0)), t);
        // Within 3 % of the target, and beyond it, the floor.
        assert_eq!(staleness_budget(t, Some(0.99)), AUTO_BUDGET_FLOOR * t);
        assert_eq!(staleness_budget(t, Some(1.5)), AUTO_BUDGET_FLOOR * t);
        // No prediction (or a meaningless one): half the target, as before.
        assert_eq!(staleness_budget(t, None), 0.5 * t);
        assert_eq!(staleness_budget(t, Some(f64::NAN)), 0.5 * t);
        assert_eq!(staleness_budget(t, Some(-0.1)), 0.5 * t);
    }

    /// The quadratic extrapolation reproduces any quadratic in time exactly, at unequal
    /// intervals and beyond the last node (where the policy uses it); the linear form any line.
    #[test]
    fn extrapolation_weights_are_exact_for_their_degree() {
        let nodes = [100.0, 117.0, 151.0];
        let f = |t: f64| [3.0 - 0.2 * t + 1e-3 * t * t, -1.5 + 0.05 * t - 4e-4 * t * t, 7.0];
        let rows = |t: f64| vec![f(t), [0.5 * t, -t, 2.0]];
        for t in [151.0, 160.0, 175.5, 251.0] {
            let (w2, w1, w0) = lagrange_weights(t, nodes);
            assert!((w2 + w1 + w0 - 1.0).abs() < 1e-12);
            let mut got = Vec::new();
            for_each_extrapolated(Weights::Quadratic(w2, w1, w0), &rows(nodes[2]), &rows(nodes[1]), &rows(nodes[0]), |_, v| got.push(v));
            for (g, e) in got.iter().zip(rows(t)) {
                for c in 0..3 {
                    assert!((g[c] - e[c]).abs() <= 1e-10 * (1.0 + e[c].abs()), "t = {t}: got {g:?}, expected {e:?}");
                }
            }
            // The linear form through the last two nodes is exact for the second (linear) row.
            let x = (t - nodes[2]) / (nodes[2] - nodes[1]);
            let mut lin = Vec::new();
            for_each_extrapolated(Weights::Linear(x), &rows(nodes[2]), &rows(nodes[1]), &[], |_, v| lin.push(v));
            for c in 0..3 {
                assert!((lin[1][c] - rows(t)[1][c]).abs() <= 1e-10 * (1.0 + rows(t)[1][c].abs()));
            }
        }
    }
}
