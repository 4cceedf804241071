//! chargedem-core: a discrete-element engine for charged granular matter.
//!
//! Pure Rust, no Python and no I/O. SI units throughout ([m], [kg], [s], [N], [C]).
#![warn(missing_docs)]

pub mod electrostatics;
pub mod units;
