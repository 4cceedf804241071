//! Physical constants in SI units. The Coulomb constant is explicit everywhere it is used.

/// Vacuum permittivity ε0 [F/m] (CODATA 2018).
pub const EPSILON_0: f64 = 8.8541878128e-12;

/// Coulomb constant k_e = 1/(4π ε0) [N m²/C²].
pub const K_E: f64 = 1.0 / (4.0 * std::f64::consts::PI * EPSILON_0);
