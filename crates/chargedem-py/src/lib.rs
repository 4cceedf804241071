//! `chargedem._core`: the PyO3 binding of chargedem-core. It converts types only; the physics
//! lives in the core crate and the user-facing API in the Python package.

// PyO3 0.22's `#[pyfunction]`/`#[pymethods]` expansion converts each `PyResult`'s error to
// `PyErr` again, which clippy (1.85 on) reports at every signature; fixed in PyO3 0.23.5
// (PyO3/pyo3#4828, rust-lang/rust-clippy#14272). Nothing in this crate's own code is meant.
#![allow(clippy::useless_conversion)]

mod conv;
mod electrostatics;
mod system;
mod validation;

use pyo3::prelude::*;

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("SORT_MIN_PARTICLES", chargedem_core::system::SORT_MIN_PARTICLES)?;
    m.add("DEFAULT_SORT_INTERVAL", chargedem_core::system::DEFAULT_SORT_INTERVAL)?;
    m.add_class::<system::PySystem>()?;
    m.add_function(wrap_pyfunction!(system::build_walled_bed, m)?)?;
    m.add_function(wrap_pyfunction!(system::contact_time, m)?)?;
    m.add_function(wrap_pyfunction!(electrostatics::slab_forces, m)?)?;
    m.add_function(wrap_pyfunction!(electrostatics::pair_energies, m)?)?;
    m.add_function(wrap_pyfunction!(electrostatics::line_forces, m)?)?;
    m.add_function(wrap_pyfunction!(validation::validation_head_on, m)?)?;
    m.add_function(wrap_pyfunction!(validation::validation_sliding, m)?)?;
    m.add_function(wrap_pyfunction!(validation::validation_oblique_impact, m)?)?;
    m.add_function(wrap_pyfunction!(validation::validation_periodic_momentum, m)?)?;
    m.add_function(wrap_pyfunction!(validation::validation_madelung, m)?)?;
    Ok(())
}
