//! The floating-point type of the P3M mesh: the charge mesh, its spectrum, the potential or
//! field mesh and the FFTs run in `f64` or in `f32` ([`super::Precision`]); the sums along a
//! stencil's x runs in the mesh's type, everything else per charge (positions, weights, the
//! rest of the stencil sums, forces) in `f64`.
//!
//! Single precision halves the bytes that the mesh passes move and doubles the width of the
//! FFT's vectors. Its rounding, ~6e-8 of the rms mesh value per operation and growing as
//! √log M through an FFT, stays three orders below the 1e-4 force accuracy of a run (the
//! measured error against the 2D Ewald sum is that of f64 to two digits at 1e-4 and 1e-5;
//! `tests/electrostatics_slab.rs`); the tuner keeps f64 for tighter targets and for ik, whose
//! momentum conservation is only as exact as the mesh sums
//! ([`crate::electrostatics::tune::mesh_precision`]).

use rustfft::num_traits::NumAssign;
use rustfft::FftNum;

/// A mesh scalar: `f64` or `f32`.
pub trait MeshReal: FftNum + NumAssign {
    /// The nearest value of this type to `x`.
    fn of(x: f64) -> Self;
    /// The value as `f64` (exact).
    fn f64(self) -> f64;
}

impl MeshReal for f64 {
    #[inline(always)]
    fn of(x: f64) -> f64 {
        x
    }
    #[inline(always)]
    fn f64(self) -> f64 {
        self
    }
}

impl MeshReal for f32 {
    #[inline(always)]
    fn of(x: f64) -> f32 {
        x as f32
    }
    #[inline(always)]
    fn f64(self) -> f64 {
        self as f64
    }
}
