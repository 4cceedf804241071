//! chargedem-core: a discrete-element engine for charged granular matter.
//!
//! Pure Rust, no Python and no I/O. SI units throughout (\[m\], \[kg\], \[s\], \[N\], \[C\]).
//! Modules follow the stages of a step: [`state`] (particles), [`domain`] (box and walls),
//! [`neighbor`] (cell and Verlet lists), [`contact`] (one law per file), [`electrostatics`],
//! [`integrate`], [`observe`]; [`system`] owns everything and advances it with `step(n)`.
#![warn(missing_docs)]
// `!(x > a)` is how this crate rejects a NaN together with the out-of-range values (a NaN
// compares false either way); the `partial_cmp` form the lint asks for would hide that.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod builder;
pub mod contact;
pub mod domain;
pub mod electrostatics;
pub mod error;
pub mod integrate;
pub mod neighbor;
pub mod observe;
pub mod parallel;
mod simd;
pub mod state;
pub mod system;
pub mod units;
pub mod validation;

pub use error::{Error, Result};
pub use system::{System, SystemParams};
