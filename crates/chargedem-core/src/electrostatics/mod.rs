//! Electrostatics of point charges in slab (2D-periodic) and fully periodic geometries.
//!
//! Coulomb's law U = k_e q_i q_j / r with k_e = 1/(4π ε0) ([`crate::units::K_E`]), SI units
//! throughout: positions \[m\], charges \[C\], energies \[J\], forces \[N\].
//!
//! Solvers, one per file, each with its short-range and long-range parts side by side:
//! - [`direct`]: the pair sum over one cell, minimum image in x, y (E_MI) or no images (E_dir);
//!   the paper's "total electrostatic energy" (Yoshimatsu et al. 2017).
//! - [`ewald2d`]: the exact 2D-periodic Ewald sum (Parry 1975, Heyes 1977) for a slab that
//!   may carry a net charge; O(N² K), the oracle for the other solvers.
//! - [`ewald3d`]: the plain 3D Ewald sum on a general (triclinic) cell with the neutralising
//!   background; the reference for the fully periodic mode.
//! - [`p3m`]: particle–particle particle–mesh (Hockney–Eastwood), slab mode with the
//!   Ballenegger–Arnold–Cerdà correction for a non-neutral slab, or fully periodic.
//! - [`tune`]: picks α, r_c, mesh and assignment order from a-priori error estimates.
//! - [`special`]: erf, erfc and erfcx (the standard library has no erfc).
//! - [`line`](mod@line): 1D-periodic (x) 3D Coulomb for the 2D bed: the exact Ewald1d oracle and MMM1D.
//!
//! Energy conventions. E_MI and E_dir are plain pair sums. E_2D (returned by
//! [`ewald2d::Ewald2d::compute`] and by [`p3m::P3m::compute`] in slab geometry) is the
//! physical energy of the 2D-periodic system up to a configuration-independent constant:
//! only its differences are meaningful (a charged sheet has an infinite self-energy).

pub mod cell;
pub mod direct;
pub mod ewald2d;
pub mod ewald3d;
pub mod line;
pub mod p3m;
pub mod special;
pub mod term;
pub mod tune;
