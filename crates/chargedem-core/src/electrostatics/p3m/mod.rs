//! Particle–particle particle–mesh (P3M) Coulomb solver: slab (2D-periodic, net charge
//! allowed) or fully periodic on a general cell.
//!
//! Splitting 1/r = erfc(αr)/r + erf(αr)/r, with V the volume of the (extended) mesh box:
//! - real space: E_r = k_e Σ_{i<j,n} q_i q_j erfc(α r)/r over pairs within r_c ([`real_space`]);
//! - mesh: charges assigned with order-p cardinal B-splines ([`assignment`]), one forward
//!   real-to-complex 3D FFT on the half spectrum ([`fft3d`]), Hockney–Eastwood optimal
//!   influence functions ([`influence`]), E_k = (1/2V) Σ_k G_E(k) |ρ̂(k)|², and the forces by
//!   one of two differentiations ([`Differentiation`]):
//!   ik, three inverse FFTs of Ê = −i k G_F ρ̂ and F_i = q_i Σ_mesh W_p E; or analytical
//!   (slab only), one inverse FFT of φ̂ = G_ad ρ̂ and F_i = −q_i Σ_mesh ∇W_p φ, less the
//!   net mesh force shared ∝ q_i²;
//! - self term: −k_e (α/√π) Σ q_i²; neutralising background: −Q²/(8ε0 V α²);
//! - slab only, the z-images of every lateral mode k_∥ ≠ 0 removed on the mesh, between the
//!   z and the y passes of the transforms ([`images`], the electrostatic layer correction);
//! - slab only, the Ballenegger–Arnold–Cerdà correction for a non-neutral slab (the mode
//!   k_∥ = 0):
//!   E_sl = (1/2ε0V)[M_z² − Q Σ q_i z_i² − Q² L_z²/12], F_{i,z} = −(q_i/ε0V)(M_z − Q z_i),
//!   with M_z = Σ q_i z_i. With it the energy is independent of α, of L_z and of a rigid
//!   z-shift, and the forces carry the exact 2D mean field (q_i/2ε0A) Σ_j q_j sign(z_i − z_j).
//!
//! In slab geometry the returned energy is E_2D (physical up to a configuration-independent
//! constant, as [`super::ewald2d`]); in periodic geometry it is the tinfoil Ewald energy with
//! background (as [`super::ewald3d`]).
//!
//! References: R. W. Hockney, J. W. Eastwood, Computer Simulation Using Particles (1988);
//! M. Deserno, C. Holm, J. Chem. Phys. 109, 7678 (1998); V. Ballenegger, A. Arnold,
//! J. J. Cerdà, J. Chem. Phys. 131, 094107 (2009); physics.md §4.
//!
//! Parameters ([`P3mParams`]): α [1/m], r_c \[m\], mesh M_x × M_y × M_z, order p ∈ 1…7
//! (3–7 recommended). A setting for the 1000-grain bed (R̄ = 0.5 mm) at about 1e-4 relative
//! rms force error: r_c = 4.7R̄, α = 1150 m⁻¹, p = 5, mesh 24×24×48, ad, L_z = 20 mm
//! (`examples/p3m_scan -- 1e-4 ab 5,2.335,24,24,48,20`: 4.24e-5 against the 2D Ewald sum).
//!
//! Slab box. The mesh box height is L_z = H_w + 5/α + (p + 1) h_z ([`slab_box_height`]) with
//! H_w the z extent of the charges at setup and h_z = L_z/M_z, unless L_z is given: two
//! half-stencils and the clearance that the image correction needs, independent of L_x, L_y.
//! (Without the correction the gap had to grow with the lateral period, as the image error
//! decays as e^{−2π g/L}.)
//! Each call centres the box on the current slab (all terms are shift invariant). If the
//! slab has grown beyond what L_z covers (by more than 5 %), [`P3m::compute`] sets the
//! mesh box up again (larger L_z, M_z scaled to keep the z spacing; this allocates) and
//! [`P3m::try_compute`] returns an error instead.

pub mod assignment;
pub mod error;
pub mod fft3d;
pub mod images;
pub mod influence;
pub mod real;
pub mod real_space;

use super::cell::{wrap_unit, Cell};
use super::special::FRAC_1_SQRT_PI;
use crate::parallel::for_chunks_mut;
use crate::units::{EPSILON_0, K_E};
use assignment::{with_order, wrap_table, StencilStore, MAX_ORDER};
use fft3d::Fft3d;
use images::{slab_gap, ImageCorrection};
use influence::Influence;
use real_space::{PairGeometry, RealSpace};
use real::MeshReal;
use rustfft::num_complex::Complex;

/// Charges per task of the threaded per-charge loops.
const ROW_CHUNK: usize = 4096;

/// Spectrum values per task of the threaded influence-function products.
const SPECTRUM_CHUNK: usize = 1 << 14;

/// Most bytes of stencils ([`assignment::stencil_bytes`], ~60 p per charge) that the
/// assignment keeps for the interpolation to read back; above, the interpolation computes
/// them again (the same bits). At N = 10⁵ (30 MB at order 5) that saves the memory and ~2 %
/// of the mesh time (`chargedem bench --model full --n 100000`, session 14, both A/B orders,
/// relative to the contact stage); at N = 10⁴ (3 MB) it cost 0.2 ms of 7 per evaluation, and
/// at N = 1000 (300 kB) it made the interpolation ~55 % slower (session 13).
pub const KEEP_STENCIL_BYTES: usize = 16 << 20;

/// Relative growth of the slab height tolerated before the mesh box is set up again.
pub const REFIT_TOLERANCE: f64 = 0.05;

/// Numerical parameters of P3M.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct P3mParams {
    /// Ewald splitting parameter α [1/m].
    pub alpha: f64,
    /// Real-space cutoff r_c \[m\].
    pub r_cut: f64,
    /// Mesh points along the three cell vectors (x, y, z for a slab).
    pub mesh: [usize; 3],
    /// Charge-assignment order p (number of mesh points per axis a charge covers), 1…7.
    pub order: usize,
    /// How the mesh forces are differentiated.
    pub differentiation: Differentiation,
    /// Floating-point type of the mesh passes.
    pub precision: Precision,
}

/// Floating-point type of the mesh passes ([`real`]): the charge mesh, its spectrum, the
/// potential or field mesh and the FFTs. Per-charge quantities are `f64` in both.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Precision {
    /// `f64` throughout.
    #[default]
    Double,
    /// `f32` mesh values and FFTs: half the memory traffic of the mesh passes and twice the
    /// vector width of the FFTs; a rounding of ~1e-7 of the mesh force ([`real`]). With ik the
    /// net force is then zero only to that rounding (analytical differentiation removes it in
    /// f64), which is why the tuner gives `f32` to analytical differentiation only.
    Single,
}

impl Precision {
    /// "double" or "single".
    pub fn name(self) -> &'static str {
        match self {
            Precision::Double => "double",
            Precision::Single => "single",
        }
    }

    /// From "double" or "single".
    ///
    /// # Errors
    /// Any other name.
    pub fn from_name(name: &str) -> Result<Precision, String> {
        match name {
            "double" => Ok(Precision::Double),
            "single" => Ok(Precision::Single),
            other => Err(format!("P3M mesh precision must be \"double\" or \"single\", got {other:?}")),
        }
    }
}

/// Differentiation of the mesh part of P3M.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Differentiation {
    /// ik: the field E = −∇φ in Fourier space (three inverse FFTs), interpolated with the
    /// assignment weights. Conserves momentum exactly.
    #[default]
    Ik,
    /// Analytical: the potential φ (one inverse FFT), differentiated through the gradients of
    /// the assignment weights, F_i = −q_i Σ_j ∇W_p(r_i − r_j) φ_j, with its own optimal
    /// influence function ([`influence`]). About half the FFT work of ik; its error is
    /// 1.0–1.4× that of ik at orders 5–7 on the same mesh (2× at order 4), and
    /// momentum is conserved only to the mesh error, so the net mesh force is removed
    /// (shared ∝ q_i², the scaling of the self-force it comes from). Slab geometry only.
    Analytical,
}

impl Differentiation {
    /// "ik" or "ad".
    pub fn name(self) -> &'static str {
        match self {
            Differentiation::Ik => "ik",
            Differentiation::Analytical => "ad",
        }
    }

    /// From "ik" or "ad".
    ///
    /// # Errors
    /// Any other name.
    pub fn from_name(name: &str) -> Result<Differentiation, String> {
        match name {
            "ik" => Ok(Differentiation::Ik),
            "ad" => Ok(Differentiation::Analytical),
            other => Err(format!("P3M differentiation must be \"ik\" or \"ad\", got {other:?}")),
        }
    }
}

/// Boundary conditions of the Coulomb problem.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Geometry {
    /// Periodic in x and y (lengths `lx`, `ly` \[m\]), open in z; net charge allowed.
    Slab {
        /// Period along x \[m\].
        lx: f64,
        /// Period along y \[m\].
        ly: f64,
        /// Fixed mesh box height L_z \[m\]; `None` derives it from the data at setup
        /// ([`slab_box_height`]).
        lz: Option<f64>,
    },
    /// Fully periodic cell given by three cell vectors (rows) \[m\]; tinfoil boundary and a
    /// neutralising background for Q ≠ 0; no slab term.
    Periodic {
        /// Cell vectors a_1, a_2, a_3 (rows) \[m\].
        cell: [[f64; 3]; 3],
    },
}

impl Geometry {
    /// Slab with periods `lx`, `ly` \[m\] and L_z from the data.
    pub fn slab(lx: f64, ly: f64) -> Geometry {
        Geometry::Slab { lx, ly, lz: None }
    }

    /// Cubic periodic cell of side `l` \[m\].
    pub fn cubic(l: f64) -> Geometry {
        Geometry::Periodic { cell: [[l, 0.0, 0.0], [0.0, l, 0.0], [0.0, 0.0, l]] }
    }
}

/// Slab mesh-box height L_z \[m\] for charges spanning `h_w` \[m\] in z, splitting parameter
/// `alpha` [1/m], order `order` and `mz` mesh points along z: the smallest L_z with
/// L_z ≥ h_w + `slab_gap(α, p, L_z/M_z)` ([`slab_gap`]), so that the image correction holds ([`images`]).
/// Needs `mz` > order + 1 (otherwise the gap rule cannot be met; returns +∞).
pub fn slab_box_height(h_w: f64, alpha: f64, order: usize, mz: usize) -> f64 {
    let fill = (order + 1) as f64 / mz as f64;
    if fill >= 1.0 {
        return f64::INFINITY;
    }
    (h_w + images::IMAGE_CLEARANCE_ALPHA / alpha) / (1.0 - fill)
}

/// Largest slab height \[m\] that a box of height `lz` \[m\] on `mz` mesh points along z covers
/// under the rule of [`slab_box_height`].
pub fn slab_covered_height(lz: f64, alpha: f64, order: usize, mz: usize) -> f64 {
    (lz - slab_gap(alpha, order, lz / mz as f64)).max(0.0)
}

/// Smallest n' ≥ n of the form 2^a 3^b (cheap FFT lengths), even if `even`.
///
/// Factors 5 and 7 are left out on measurement: RustFFT runs lengths 10, 14, 15, 20 and 25
/// at 3–5× the time per point·log₂ of 8, 12, 16, 18, 24 and 27, and the x axis of a
/// real-to-complex mesh of 20 runs at length 10 (`examples/fft_sizes`). A 24×24×54 mesh
/// transforms in the time of a 20×20×42 one and lets the tuner take a shorter cutoff.
pub fn fft_friendly(n: usize, even: bool) -> usize {
    let mut m = n.max(1);
    loop {
        let mut r = m;
        for f in [2, 3] {
            while r.is_multiple_of(f) {
                r /= f;
            }
        }
        if r == 1 && (!even || m.is_multiple_of(2)) {
            return m;
        }
        m += 1;
    }
}

/// The energy of the last call split into its terms \[J\].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct EnergyParts {
    /// Real-space pair sum.
    pub real: f64,
    /// Mesh (reciprocal) part.
    pub kspace: f64,
    /// Self term −k_e α/√π Σq².
    pub self_energy: f64,
    /// Neutralising background −Q²/(8ε0Vα²).
    pub background: f64,
    /// Ballenegger–Arnold–Cerdà slab correction (zero in periodic geometry).
    pub slab: f64,
}

/// Mesh-dependent state, rebuilt when the mesh box changes.
struct MeshSetup {
    cell: Cell,
    mesh: [usize; 3],
    /// Slab: box height and the slab height it covers [m].
    lz: f64,
    h_cover: f64,
    infl: Influence,
    /// Slab only: the removal of the z-images on the mesh ([`images`]).
    images: Option<ImageCorrection>,
    planes: Vec<bool>,
    /// Index tables of [`assignment::wrap_table`] for x, y, z.
    wrap: [Vec<usize>; 3],
    /// The meshes and FFTs, in the precision of the parameters.
    buffers: Buffers,
}

/// The meshes in `f64` or `f32` ([`Precision`]).
enum Buffers {
    Double(MeshBuffers<f64>),
    Single(MeshBuffers<f32>),
}

/// The meshes and FFT plans of one setup, in `T`.
struct MeshBuffers<T: MeshReal> {
    fft: Fft3d<T>,
    /// Half spectra ([`fft3d`]) of ρ and of one field component at a time (one buffer for
    /// E_x, E_y, E_z in turn: less memory to bring back into cache at each evaluation).
    rho: Vec<Complex<T>>,
    spec_e: Vec<Complex<T>>,
    /// Real charge mesh (the forward FFT leaves it zero).
    rho_r: Vec<T>,
    /// Whether `rho_r` may hold charge: set from the assignment until the forward FFT has
    /// cleared it (an evaluation that stopped in between, by a panic, leaves it set).
    rho_r_used: bool,
    /// ik: (E_x, E_y, E_z) per mesh point (unnormalised, as the inverse FFT leaves them);
    /// empty for analytical differentiation.
    field: Vec<[T; 3]>,
    /// Analytical differentiation: the mesh potential (unnormalised); empty for ik.
    pot: Vec<T>,
}

impl<T: MeshReal> MeshBuffers<T> {
    /// Plans the FFTs of `mesh` on `pool` and sizes the meshes that differentiation `ad` (or
    /// ik) fills.
    fn new(mesh: [usize; 3], ad: bool, pool: Option<std::sync::Arc<rayon::ThreadPool>>) -> MeshBuffers<T> {
        let mut fft = Fft3d::<T>::new(mesh);
        fft.set_pool(pool);
        let (half, total) = (fft.spectrum_len(), mesh[0] * mesh[1] * mesh[2]);
        let zero = Complex::new(T::zero(), T::zero());
        MeshBuffers {
            fft,
            rho: vec![zero; half],
            spec_e: vec![zero; half],
            rho_r: vec![T::zero(); total],
            rho_r_used: false,
            // Only the mesh that the differentiation in use fills.
            field: if ad { Vec::new() } else { vec![[T::zero(); 3]; total] },
            pot: if ad { vec![T::zero(); total] } else { Vec::new() },
        }
    }
}

/// Per-visit state of the mesh passes (the charges in mesh-row order), reused between calls.
#[derive(Default)]
struct Visits {
    /// Mesh-row visiting order of the charges and its counting-sort scratch.
    order: Vec<u32>,
    counts: Vec<u32>,
    keys: Vec<u32>,
    /// Per visit: mesh coordinates, charge [C], mesh force [N].
    u: Vec<[f64; 3]>,
    q: Vec<f64>,
    f: Vec<[f64; 3]>,
    stencil: StencilStore,
    /// Per-worker scratch of the threaded assignment.
    scratch: Vec<assignment::AssignScratch>,
    /// Analytical differentiation: the mesh forces before the net-force removal [N].
    mesh_forces: Vec<[f64; 3]>,
}

/// The P3M solver. Owns its FFT plans, influence functions and all scratch, so that a
/// call to [`P3m::compute`] does not allocate once the particle number is fixed.
pub struct P3m {
    params: P3mParams,
    geometry: Geometry,
    setup: Option<MeshSetup>,
    /// Mesh size and box height of the first setup (for rescaling M_z when L_z grows).
    first: Option<([usize; 3], f64)>,
    real: RealSpace,
    cart: Vec<[f64; 3]>,
    frac: Vec<[f64; 3]>,
    cellc: Vec<[f64; 3]>,
    visits: Visits,
    /// Workers for the mesh passes and the per-charge loops ([`P3m::set_pool`]).
    pool: Option<std::sync::Arc<rayon::ThreadPool>>,
    parts: EnergyParts,
    timings: Timings,
}

/// Wall-clock time of the phases of the last call \[s\].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Timings {
    /// Position preparation and the real-space pair sum.
    pub real_space: f64,
    /// B-spline weights and charge assignment.
    pub assignment: f64,
    /// Forward FFT, influence function, three inverse FFTs.
    pub fft: f64,
    /// Force interpolation and the self, background and slab terms.
    pub interpolation: f64,
}

impl Timings {
    /// The mesh part: assignment, FFTs, interpolation and the slab correction \[s\].
    pub fn mesh(&self) -> f64 {
        self.assignment + self.fft + self.interpolation
    }
}

impl std::fmt::Debug for P3m {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("P3m").field("params", &self.params).field("geometry", &self.geometry).field("lz", &self.setup.as_ref().map(|s| s.lz)).finish()
    }
}

impl P3m {
    /// Creates the solver. For a periodic cell, or a slab with a fixed `lz`, the mesh box
    /// and influence functions are set up here; for a slab with `lz: None` at the first
    /// call (or at [`P3m::setup`]), from the z extent of the charges.
    ///
    /// # Errors
    /// If a parameter is out of range (α, r_c not finite and positive; order not in 1…7;
    /// a mesh size below the order) or the geometry is degenerate.
    pub fn new(params: P3mParams, geometry: Geometry) -> Result<P3m, String> {
        let P3mParams { alpha, r_cut, mesh, order, differentiation, .. } = params;
        if !(alpha.is_finite() && alpha > 0.0) {
            return Err(format!("P3M: alpha must be finite and positive, got {alpha}"));
        }
        if !(r_cut.is_finite() && r_cut > 0.0) {
            return Err(format!("P3M: r_cut must be finite and positive, got {r_cut}"));
        }
        if !(1..=MAX_ORDER).contains(&order) {
            return Err(format!("P3M: order must be in 1..={MAX_ORDER}, got {order}"));
        }
        if mesh.iter().any(|&m| m < order.max(2)) {
            return Err(format!("P3M: every mesh size must be at least max(order, 2) = {}, got {mesh:?}", order.max(2)));
        }
        if differentiation == Differentiation::Analytical && !matches!(geometry, Geometry::Slab { .. }) {
            return Err("P3M: analytical differentiation (\"ad\") is implemented for the slab geometry only; use \"ik\" for a periodic cell".into());
        }
        if differentiation == Differentiation::Analytical && order < 2 {
            return Err(format!("P3M: analytical differentiation needs order >= 2 (the weights' gradient), got {order}"));
        }
        match geometry {
            Geometry::Slab { lx, ly, lz } => {
                for (name, v) in [("lx", lx), ("ly", ly)] {
                    if !(v.is_finite() && v > 0.0) {
                        return Err(format!("P3M: slab {name} must be finite and positive, got {v}"));
                    }
                }
                if mesh[2] <= order + 1 {
                    return Err(format!("P3M: a slab mesh needs more than order + 1 = {} points along z (the vacuum gap holds two half-stencils), got {}", order + 1, mesh[2]));
                }
                if let Some(h) = lz {
                    if !(h.is_finite() && h > 0.0) {
                        return Err(format!("P3M: slab lz must be finite and positive, got {h}"));
                    }
                }
            }
            Geometry::Periodic { cell } => {
                Cell::new(cell)?;
            }
        }
        let mut p = P3m {
            params,
            geometry,
            setup: None,
            first: None,
            real: RealSpace::new(alpha, r_cut),
            cart: Vec::new(),
            frac: Vec::new(),
            cellc: Vec::new(),
            visits: Visits::default(),
            pool: None,
            parts: EnergyParts::default(),
            timings: Timings::default(),
        };
        match geometry {
            Geometry::Periodic { cell } => p.build(Cell::new(cell)?, mesh, 0.0, f64::INFINITY),
            Geometry::Slab { lx, ly, lz: Some(lz) } => {
                let cover = slab_covered_height(lz, alpha, order, mesh[2]);
                p.build(Cell::orthorhombic([lx, ly, lz])?, mesh, lz, cover)
            }
            Geometry::Slab { .. } => {}
        }
        Ok(p)
    }

    fn build(&mut self, cell: Cell, mesh: [usize; 3], lz: f64, h_cover: f64) {
        let ad = self.params.differentiation == Differentiation::Analytical;
        let mut infl = influence::compute(&cell, mesh, self.params.order, self.params.alpha, ad);
        // Keep the force coefficients of the differentiation in use only.
        if ad {
            infl.coef = Vec::new();
        }
        // Slab: the z-images of the lateral modes are removed on the mesh. The planes of
        // charge span at most the covered height plus one stencil.
        let images = match self.geometry {
            Geometry::Slab { .. } => {
                let l = [cell.a[0][0], cell.a[1][1], lz];
                let clearance = lz - h_cover - self.params.order as f64 * lz / mesh[2] as f64;
                Some(ImageCorrection::new(l, mesh, self.params.order, clearance))
            }
            Geometry::Periodic { .. } => None,
        };
        let buffers = match self.params.precision {
            Precision::Double => Buffers::Double(MeshBuffers::new(mesh, ad, self.pool.clone())),
            Precision::Single => Buffers::Single(MeshBuffers::new(mesh, ad, self.pool.clone())),
        };
        if self.first.is_none() {
            self.first = Some((mesh, lz));
        }
        self.setup = Some(MeshSetup {
            cell,
            mesh,
            lz,
            h_cover,
            infl,
            images,
            planes: vec![false; mesh[2]],
            wrap: [wrap_table(mesh[0], 1), wrap_table(mesh[1], mesh[0]), wrap_table(mesh[2], mesh[0] * mesh[1])],
            buffers,
        });
    }

    /// Sets up (again) the slab mesh box from the z extent of `pos` \[m\]: at the first setup
    /// L_z from the gap rule [`slab_box_height`] (a fixed `lz` is set up at construction);
    /// later, a box grown to cover the slab with the z mesh spacing of the first setup.
    /// Computes the influence functions and plans the FFTs. A no-op for periodic geometry.
    pub fn setup(&mut self, pos: &[[f64; 3]]) {
        if let Geometry::Slab { lx, ly, .. } = self.geometry {
            let (alpha, order) = (self.params.alpha, self.params.order);
            let (zmin, zmax) = z_extent(pos);
            let h = (zmax - zmin).max(0.0);
            let (mesh, box_h) = match self.first {
                None => (self.params.mesh, slab_box_height(h, alpha, order, self.params.mesh[2])),
                Some((m0, lz0)) => {
                    // Grown: keep the z spacing h_z of the first setup.
                    let hz = lz0 / m0[2] as f64;
                    let need = h + slab_gap(alpha, order, hz);
                    let mz = fft_friendly(((need / hz).ceil() as usize).max(m0[2]), true);
                    ([m0[0], m0[1], mz], mz as f64 * hz)
                }
            };
            let cover = slab_covered_height(box_h, alpha, order, mesh[2]);
            // The orthorhombic constructor only fails for non-positive lengths, excluded above.
            let cell = Cell::orthorhombic([lx, ly, box_h]).expect("valid slab box");
            self.build(cell, mesh, box_h, cover);
        }
    }

    /// Periodic geometry: replaces the cell vectors (rows) \[m\] and, if they changed, recomputes
    /// the influence functions in the new reciprocal lattice, keeping the mesh, the FFT plans
    /// and all scratch (no allocation). This is how the Lees–Edwards tilt follows the image
    /// offset: the result depends on the new cell only, not on the history of calls.
    ///
    /// # Errors
    /// A slab geometry, or a degenerate cell.
    pub fn set_cell(&mut self, cell: [[f64; 3]; 3]) -> Result<(), String> {
        if !matches!(self.geometry, Geometry::Periodic { .. }) {
            return Err("P3M: set_cell needs a periodic geometry".into());
        }
        let c = Cell::new(cell)?;
        let (order, alpha) = (self.params.order, self.params.alpha);
        let st = self.setup.as_mut().expect("periodic mesh is set up at construction");
        if st.cell.a != c.a {
            st.cell = c;
            influence::compute_into(&mut st.infl, &c, st.mesh, order, alpha, false);
            self.geometry = Geometry::Periodic { cell };
        }
        Ok(())
    }

    /// Runs the real-space pair-list build, the charge assignment, the FFTs and the force
    /// interpolation on the workers of `pool` (`None`: on the calling thread). The forces are
    /// the same bit for bit: every mesh value and every force is summed in the order of the
    /// serial passes.
    pub fn set_pool(&mut self, pool: Option<std::sync::Arc<rayon::ThreadPool>>) {
        if let Some(s) = &mut self.setup {
            match &mut s.buffers {
                Buffers::Double(b) => b.fft.set_pool(pool.clone()),
                Buffers::Single(b) => b.fft.set_pool(pool.clone()),
            }
        }
        self.real.set_pool(pool.clone());
        self.pool = pool;
    }

    /// The parameters in use (the mesh of the current setup, which may have grown in z).
    pub fn params(&self) -> P3mParams {
        let mut p = self.params;
        if let Some(s) = &self.setup {
            p.mesh = s.mesh;
        }
        p
    }

    /// The geometry given at construction (for a periodic cell, the last one set by
    /// [`P3m::set_cell`]).
    pub fn geometry(&self) -> Geometry {
        self.geometry
    }

    /// Current mesh box height L_z \[m\] for a slab (`None` before setup or if periodic).
    pub fn lz(&self) -> Option<f64> {
        match (self.geometry, &self.setup) {
            (Geometry::Slab { .. }, Some(s)) => Some(s.lz),
            _ => None,
        }
    }

    /// Wall-clock time of the phases of the last call.
    pub fn timings(&self) -> Timings {
        self.timings
    }

    /// Forgets the real-space pair list (see [`RealSpace::forget_pairs`]); call it when the
    /// charges passed to the next evaluation are in a new order.
    pub fn forget_pairs(&mut self) {
        self.real.forget_pairs();
    }

    /// Number of builds of the real-space pair list so far (slab geometry; 0 otherwise).
    pub fn pair_list_builds(&self) -> usize {
        self.real.list_builds()
    }

    /// The terms of the energy returned by the last call \[J\].
    pub fn energy_parts(&self) -> EnergyParts {
        self.parts
    }

    /// Overwrites `forces` with the Coulomb forces \[N\] and returns the energy \[J\] (E_2D for
    /// a slab). Lateral positions may lie outside [0, L) (they are wrapped); z is arbitrary.
    /// Sets the mesh box up again if the slab outgrew it (see the module docs).
    ///
    /// # Panics
    /// If the slice lengths differ or a position or charge is not finite.
    pub fn compute(&mut self, pos: &[[f64; 3]], q: &[f64], forces: &mut [[f64; 3]]) -> f64 {
        match self.run(pos, q, Sink::Sum(forces), true, true) {
            Ok(e) => e,
            Err(msg) => panic!("{msg}"),
        }
    }

    /// As [`P3m::compute`], but never sets the mesh box up again after the first setup.
    ///
    /// # Errors
    /// If the slab no longer fits the mesh box, the slice lengths differ, or a position or
    /// charge is not finite.
    pub fn try_compute(&mut self, pos: &[[f64; 3]], q: &[f64], forces: &mut [[f64; 3]]) -> Result<f64, String> {
        self.run(pos, q, Sink::Sum(forces), false, true)
    }

    /// As [`P3m::try_compute`], forces only: the same forces bit for bit, without the energy
    /// sums (the real-space E1 table, the mesh energy), about 8 % of an evaluation of the
    /// reference bed. [`P3m::energy_parts`] is then NaN.
    ///
    /// # Errors
    /// As for [`P3m::try_compute`].
    pub fn try_compute_forces(&mut self, pos: &[[f64; 3]], q: &[f64], forces: &mut [[f64; 3]]) -> Result<(), String> {
        self.run(pos, q, Sink::Sum(forces), false, false).map(|_| ())
    }

    /// As [`P3m::try_compute_forces`], with the two parts of the Ewald split apart: `real`
    /// is overwritten with the real-space forces \[N\] (the erfc pair sum within r_c), `mesh`
    /// with the rest \[N\] (the mesh forces and, for a slab, the slab term); either may be
    /// left out, and its part is then not computed. `real + mesh` is the force of
    /// [`P3m::try_compute_forces`] to rounding (the sum there adds the parts in another
    /// order). For callers that follow the parts apart (`examples/split_predictor.rs` measures how
    /// each ages between evaluations).
    ///
    /// # Errors
    /// As for [`P3m::try_compute`].
    pub fn try_compute_parts(&mut self, pos: &[[f64; 3]], q: &[f64], real: Option<&mut [[f64; 3]]>, mesh: Option<&mut [[f64; 3]]>) -> Result<(), String> {
        self.run(pos, q, Sink::Split { real, mesh }, false, false).map(|_| ())
    }

    fn run(&mut self, pos: &[[f64; 3]], q: &[f64], mut sink: Sink<'_>, allow_refit: bool, energy: bool) -> Result<f64, String> {
        let n = pos.len();
        for (name, len) in sink.lengths().into_iter().flatten() {
            if q.len() != n || len != n {
                return Err(format!("P3M: pos ({n}), q ({}) and {name} ({len}) must have the same length", q.len()));
            }
        }
        for (i, (p, &qi)) in pos.iter().zip(q).enumerate() {
            if !(p.iter().all(|x| x.is_finite()) && qi.is_finite()) {
                return Err(format!("P3M: particle {i} has a non-finite position {p:?} or charge {qi}"));
            }
        }
        let (zmin, zmax) = z_extent(pos);
        if let Geometry::Slab { .. } = self.geometry {
            let h = (zmax - zmin).max(0.0);
            let status = match &self.setup {
                None => None,
                Some(s) if h > s.h_cover * (1.0 + REFIT_TOLERANCE) => Some((s.h_cover, s.lz)),
                Some(_) => Some((f64::INFINITY, 0.0)),
            };
            match status {
                None => self.setup(pos),
                Some((cover, lz)) if cover.is_finite() => {
                    if allow_refit {
                        self.setup(pos);
                    } else {
                        return Err(format!(
                            "P3M: slab height {h:.6e} m exceeds the height {cover:.6e} m covered by the mesh box L_z = {lz:.6e} m"
                        ));
                    }
                }
                Some(_) => {}
            }
        }
        let t0 = std::time::Instant::now();
        let params = self.params;
        let p = params.order;
        let alpha = params.alpha;
        let ad = params.differentiation == Differentiation::Analytical;
        let st = self.setup.as_mut().expect("mesh set up");
        let m = st.mesh;
        let v = st.cell.volume;

        // Positions: wrapped Cartesian (real space), fractional (mesh), binning coordinates.
        self.cart.resize(n, [0.0; 3]);
        self.frac.resize(n, [0.0; 3]);
        self.cellc.resize(n, [0.0; 3]);
        let zc = 0.5 * (zmin + zmax);
        let pg = match self.geometry {
            Geometry::Slab { lx, ly, .. } => {
                let h = zmax - zmin;
                let lz = st.lz;
                let rows = |lo: usize, cart: &mut [[f64; 3]], frac: &mut [[f64; 3]], cellc: &mut [[f64; 3]]| {
                    for (k, ((c, f), b)) in cart.iter_mut().zip(frac.iter_mut()).zip(cellc.iter_mut()).enumerate() {
                        let p = pos[lo + k];
                        let sx = wrap_unit(p[0] / lx);
                        let sy = wrap_unit(p[1] / ly);
                        let zr = p[2] - zc;
                        *c = [sx * lx, sy * ly, zr];
                        *f = [sx, sy, zr / lz + 0.5];
                        *b = [sx, sy, if h > 0.0 { (p[2] - zmin) / h } else { 0.0 }];
                    }
                };
                match self.pool.as_deref() {
                    Some(pool) => {
                        use rayon::prelude::*;
                        pool.install(|| {
                            self.cart.par_chunks_mut(ROW_CHUNK).zip(self.frac.par_chunks_mut(ROW_CHUNK)).zip(self.cellc.par_chunks_mut(ROW_CHUNK)).enumerate().for_each(|(c, ((a, f), b))| rows(c * ROW_CHUNK, a, f, b))
                        });
                    }
                    None => rows(0, &mut self.cart, &mut self.frac, &mut self.cellc),
                }
                let (ncell, reach) = self.real.layout([lx, ly, h], [true, true, false]);
                PairGeometry { periodic: [true, true, false], a: [[lx, 0.0, 0.0], [0.0, ly, 0.0], [0.0; 3]], ncell, reach }
            }
            Geometry::Periodic { .. } => {
                for i in 0..n {
                    let s = st.cell.frac(pos[i]).map(wrap_unit);
                    self.frac[i] = s;
                    self.cellc[i] = s;
                    self.cart[i] = st.cell.cart(s);
                }
                let (ncell, reach) = self.real.layout(st.cell.widths(), [true; 3]);
                PairGeometry { periodic: [true; 3], a: st.cell.a, ncell, reach }
            }
        };

        // Real space. (The per-charge passes here and below run on the pool: at 10⁵ charges,
        // serial, they were a tenth of an evaluation's wall time on two threads.)
        let pool = self.pool.as_deref();
        let mut e_real = 0.0;
        if let Some(forces) = sink.real() {
            for_chunks_mut(pool, forces, ROW_CHUNK, |_, c| c.fill([0.0; 3]));
            e_real = self.real.compute(&self.cart, &self.cellc, q, &pg, forces, energy);
            for_chunks_mut(pool, forces, ROW_CHUNK, |_, c| {
                for f in c {
                    for x in f.iter_mut() {
                        *x *= K_E;
                    }
                }
            });
        }

        let t1 = std::time::Instant::now();
        let Some(forces) = sink.mesh() else {
            self.timings = Timings { real_space: (t1 - t0).as_secs_f64(), assignment: 0.0, fft: 0.0, interpolation: 0.0 };
            self.parts = EnergyParts { real: f64::NAN, kspace: f64::NAN, self_energy: f64::NAN, background: f64::NAN, slab: f64::NAN };
            return Ok(f64::NAN);
        };
        let MeshSetup { cell, infl, images, planes, wrap, buffers, .. } = st;
        let mesh = MeshParts { cell, infl, images, planes: &mut planes[..], wrap: &*wrap, mesh: m };
        let q2: f64 = q.iter().map(|x| x * x).sum();
        let (e_kspace, t2, t3) = match buffers {
            Buffers::Double(b) => mesh_pass(mesh, b, &mut self.visits, &self.frac, q, q2, forces, pool, p, ad, energy),
            Buffers::Single(b) => mesh_pass(mesh, b, &mut self.visits, &self.frac, q, q2, forces, pool, p, ad, energy),
        };

        // Self, background and slab terms.
        let qt: f64 = q.iter().sum();
        let e_self = -K_E * alpha * FRAC_1_SQRT_PI * q2;
        let e_bg = -qt * qt / (8.0 * EPSILON_0 * v * alpha * alpha);
        let mut e_slab = 0.0;
        if let Geometry::Slab { .. } = self.geometry {
            let (mut mz, mut qz2) = (0.0, 0.0);
            for i in 0..n {
                let z = self.cart[i][2];
                mz += q[i] * z;
                qz2 += q[i] * z * z;
            }
            let lz = st.lz;
            e_slab = (mz * mz - qt * qz2 - qt * qt * lz * lz / 12.0) / (2.0 * EPSILON_0 * v);
            let pf = 1.0 / (EPSILON_0 * v);
            let cart = &self.cart[..];
            for_chunks_mut(pool, forces, ROW_CHUNK, |lo, c| {
                for (k, f) in c.iter_mut().enumerate() {
                    let i = lo + k;
                    f[2] -= pf * q[i] * (mz - qt * cart[i][2]);
                }
            });
        }
        let t4 = std::time::Instant::now();
        self.timings = Timings {
            real_space: (t1 - t0).as_secs_f64(),
            assignment: (t2 - t1).as_secs_f64(),
            fft: (t3 - t2).as_secs_f64(),
            interpolation: (t4 - t3).as_secs_f64(),
        };
        self.parts = if energy { EnergyParts { real: K_E * e_real, kspace: e_kspace, self_energy: e_self, background: e_bg, slab: e_slab } } else { EnergyParts { real: f64::NAN, kspace: f64::NAN, self_energy: f64::NAN, background: f64::NAN, slab: f64::NAN } };
        Ok(if energy { K_E * e_real + e_kspace + e_self + e_bg + e_slab } else { f64::NAN })
    }
}

/// Where an evaluation writes its forces (n, 3) [N].
enum Sink<'a> {
    /// Both parts, summed: the real space first, the mesh forces added to it.
    Sum(&'a mut [[f64; 3]]),
    /// Each part requested into its own array, overwritten; a part not requested is not
    /// computed.
    Split { real: Option<&'a mut [[f64; 3]]>, mesh: Option<&'a mut [[f64; 3]]> },
}

impl Sink<'_> {
    fn lengths(&self) -> [Option<(&'static str, usize)>; 2] {
        match self {
            Sink::Sum(f) => [Some(("forces", f.len())), None],
            Sink::Split { real, mesh } => [real.as_ref().map(|f| ("real", f.len())), mesh.as_ref().map(|f| ("mesh", f.len()))],
        }
    }

    /// The array the real-space forces go to, if they are computed.
    fn real(&mut self) -> Option<&mut [[f64; 3]]> {
        match self {
            Sink::Sum(f) => Some(f),
            Sink::Split { real, .. } => real.as_deref_mut(),
        }
    }

    /// The array the mesh forces are added to (zeroed first when split), if they are
    /// computed.
    fn mesh(&mut self) -> Option<&mut [[f64; 3]]> {
        match self {
            Sink::Sum(f) => Some(f),
            Sink::Split { mesh, .. } => mesh.as_deref_mut().map(|f| {
                f.fill([0.0; 3]);
                f
            }),
        }
    }
}

/// The setup's parts that the mesh passes read ([`mesh_pass`]).
struct MeshParts<'a> {
    cell: &'a Cell,
    infl: &'a Influence,
    images: &'a mut Option<ImageCorrection>,
    planes: &'a mut [bool],
    wrap: &'a [Vec<usize>; 3],
    mesh: [usize; 3],
}

/// The mesh part of an evaluation in precision `T`: assignment of the charges `q` [C] (Σq² =
/// `q2` [C²]) at fractional coordinates `frac` (n, 3), FFTs and influence function (the slab's
/// image terms between), interpolation of the mesh forces, added to `forces` (n, 3) [N];
/// order `p`, differentiation `ad` (its net mesh force removed, shared ∝ q_i²). Returns the
/// k-space energy [J] (NaN without `energy`) and the end times of the assignment and of the
/// FFT stage.
#[allow(clippy::too_many_arguments)]
fn mesh_pass<T: MeshReal>(mut g: MeshParts<'_>, b: &mut MeshBuffers<T>, vis: &mut Visits, frac: &[[f64; 3]], q: &[f64], q2: f64, forces: &mut [[f64; 3]], pool: Option<&rayon::ThreadPool>, p: usize, ad: bool, energy: bool) -> (f64, std::time::Instant, std::time::Instant) {
    let (n, m) = (q.len(), g.mesh);
    // Charge assignment in mesh-row order (the stencils, sized for the order, are kept for
    // the interpolation).
    if b.rho_r_used {
        for_chunks_mut(pool, &mut b.rho_r, 1 << 16, |_, c| c.fill(T::zero()));
    }
    b.rho_r_used = true;
    g.planes.fill(false);
    assignment::mesh_order(frac, m, &mut vis.counts, &mut vis.keys, &mut vis.order);
    assignment::gather_visits(pool, &vis.order, frac, q, m, &mut vis.u, &mut vis.q);
    let (vu, vq) = (&vis.u[..], &vis.q[..]);
    // The stencils are kept for the interpolation while they fit in cache; beyond, reading
    // them back from memory costs more than computing them again.
    let keep = n * assignment::stencil_bytes(p) <= KEEP_STENCIL_BYTES;
    with_order!(p, P => assignment::assign::<P, _>(pool, vu, vq, &vis.counts, m, g.wrap, &mut vis.scratch, keep.then(|| vis.stencil.slots::<P>(n)), &mut b.rho_r, g.planes, ad));
    vis.f.resize(n, [0.0; 3]);

    let t2 = std::time::Instant::now();
    // Mesh: forward r2c FFT, energy (Hermitian weights in g_energy_w); for ad the potential
    // φ̂ = G_ad ρ̂ and one c2r inverse FFT; for ik the
    // fields Ê_d = −i G_F D_d ρ̂ on the half spectrum, three c2r inverse FFTs. A slab's
    // image sums are gathered, and its image terms added, in the mixed representation
    // between the z and the y passes.
    b.fft.forward_planes(&mut b.rho_r, &mut b.rho, g.planes);
    b.rho_r_used = false;
    if let Some(im) = &mut g.images {
        im.gather(&b.rho, g.planes, pool);
    }
    // ad without the energy: the z pass is fused with the product below.
    let fused = ad && !energy;
    if !fused {
        b.fft.forward_z(&mut b.rho);
    }
    let len = b.rho.len();
    let (rho, gw) = (&b.rho[..], &g.infl.g_energy_w[..len]);
    let mut ek: f64 = if energy { rho.iter().zip(gw).map(|(r, &g)| g * r.norm_sqr().f64()).sum() } else { f64::NAN };
    if let (true, Some(im)) = (energy, &g.images) {
        ek += im.energy_sum();
    }
    let e_kspace = ek / (2.0 * g.cell.volume);
    let inv_v = 1.0 / g.cell.volume;
    let t3;
    if ad {
        let g_ad = &g.infl.g_ad[..len];
        let spec = if fused {
            // Forces only: ρ̂ is not needed after the product, so the z transforms and
            // the product run in one pass, in place (fft3d::Fft3d::convolve_z).
            b.fft.convolve_z(&mut b.rho, g_ad);
            &mut b.rho[..]
        } else {
            let spec = &mut b.spec_e[..len];
            for_chunks_mut(pool, spec, SPECTRUM_CHUNK, |lo, s| {
                for ((s, r), &g) in s.iter_mut().zip(&rho[lo..]).zip(&g_ad[lo..]) {
                    *s = r * T::of(g);
                }
            });
            b.fft.inverse_z(spec);
            spec
        };
        let pot = &mut b.pot;
        if let Some(im) = &mut g.images {
            im.add(spec, g.planes, None, pool);
        }
        b.fft.inverse_planes_into(spec, g.planes, pot, |out, row| out.copy_from_slice(row));
        let basis = g.cell.b;
        let grad_map: [[f64; 3]; 3] = std::array::from_fn(|d| basis[d].map(|x| x * m[d] as f64));
        t3 = std::time::Instant::now();
        // The mesh forces apart, so that their net part can be removed.
        vis.mesh_forces.resize(n, [0.0; 3]);
        match keep {
            true => with_order!(p, P => assignment::interpolate_gradient::<P, _>(pool, vis.stencil.slots::<P>(n), &vis.q, inv_v, grad_map, &b.pot, &mut vis.f)),
            false => with_order!(p, P => assignment::interpolate_gradient_at::<P, _>(pool, &vis.u, g.wrap, &mut vis.scratch, &vis.q, inv_v, grad_map, &b.pot, &mut vis.f)),
        }
        assignment::scatter_visits::<false>(pool, &vis.order, &vis.f, &mut vis.mesh_forces);
        let net: [f64; 3] = std::array::from_fn(|d| vis.mesh_forces.iter().map(|f| f[d]).sum::<f64>());
        let share = if q2 > 0.0 { net.map(|x| x / q2) } else { [0.0; 3] };
        let mesh_forces = &vis.mesh_forces[..];
        for_chunks_mut(pool, forces, ROW_CHUNK, |lo, c| {
            for ((f, m), &qi) in c.iter_mut().zip(&mesh_forces[lo..]).zip(&q[lo..]) {
                let w = qi * qi;
                for d in 0..3 {
                    f[d] += m[d] - w * share[d];
                }
            }
        });
    } else {
        for d in 0..3 {
            let spec = &mut b.spec_e[..len];
            let coef = &g.infl.coef[..len];
            for_chunks_mut(pool, spec, SPECTRUM_CHUNK, |lo, s| {
                for ((s, r), c) in s.iter_mut().zip(&rho[lo..]).zip(&coef[lo..]) {
                    *s = Complex::new(T::of(c[d] * r.im.f64()), T::of(-c[d] * r.re.f64()));
                }
            });
            let field = &mut b.field;
            b.fft.inverse_z(spec);
            if let Some(im) = &mut g.images {
                im.add(spec, g.planes, Some(d), pool);
            }
            b.fft.inverse_planes_into(spec, g.planes, field, |out, row| {
                for (f, &e) in out.iter_mut().zip(row) {
                    f[d] = e;
                }
            });
        }
        t3 = std::time::Instant::now();
        match keep {
            true => with_order!(p, P => assignment::interpolate::<P, _>(pool, vis.stencil.slots::<P>(n), &vis.q, inv_v, &b.field, &mut vis.f)),
            false => with_order!(p, P => assignment::interpolate_at::<P, _>(pool, &vis.u, g.wrap, &mut vis.scratch, &vis.q, inv_v, &b.field, &mut vis.f)),
        }
        assignment::scatter_visits::<true>(pool, &vis.order, &vis.f, forces);
    }
    (e_kspace, t2, t3)
}

/// (min z, max z) of the positions (0, 0 if empty).
fn z_extent(pos: &[[f64; 3]]) -> (f64, f64) {
    if pos.is_empty() {
        return (0.0, 0.0);
    }
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for p in pos {
        lo = lo.min(p[2]);
        hi = hi.max(p[2]);
    }
    (lo, hi)
}
