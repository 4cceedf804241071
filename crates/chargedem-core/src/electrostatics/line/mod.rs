//! Line geometry: point charges confined to (or anywhere near) a plane, interacting by the
//! three-dimensional Coulomb law 1/r, periodic along x only (period L); open in y and z.
//! This is the 2D sheared bed of the paper (disks in z = 0, walls bounding y). A net
//! charge is allowed: the energy is then defined up to a configuration-independent
//! constant (the charged-line self energy), and the forces are exact.
//!
//! - [`ewald1d`]: the exact 1D-periodic Ewald sum (Porto 2000, Bródka 2002), the oracle.
//! - [`mmm1d`]: MMM1D (Arnold & Holm 2005), the production solver: O(N²) with an exact far
//!   formula (Bessel K₀/K₁ series) and near formula (polygamma/Hurwitz-ζ series), both with
//!   a-priori truncation bounds; [`mmm1d::Mmm1d::tune`] picks its parameters.
//! - [`special`]: K₀, K₁, E₁, Hurwitz ζ at integer shift, Gauss–Legendre, Chebyshev fits.
//!
//! Why MMM1D. With N of a few hundred the O(N²) pair loop is cheap, and MMM1D is the
//! standard method for 1D-periodic Coulomb sums at small N (it is ESPResSo's and it
//! needs no splitting parameter): every pair term is an absolutely convergent
//! series with rigorous, closed-form truncation bounds, so accuracy is set a priori
//! pair by pair, and the net charge enters only through the exact −(2/L) ln ρ pair
//! term. Mesh methods (P3M in 1D periodicity, or Ewald with a Fourier transform along x)
//! pay off only for N ≳ 10³ and need a splitting parameter and a transverse box.
//! Lekner-type sums are MMM1D's far formula without the near formula, and converge
//! badly for ρ → 0.

pub mod ewald1d;
pub mod mmm1d;
pub mod special;

pub use ewald1d::Ewald1d;
pub use mmm1d::{Mmm1d, Mmm1dParams};
