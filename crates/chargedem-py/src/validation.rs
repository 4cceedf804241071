//! Validation cases of the core, exposed for `chargedem validate`.

use chargedem_core::validation::{self as v, CaseParams};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::conv::to_py;

fn case(radius: f64, mass: f64, k_load: f64, k_unload: f64, mu: f64, dt: f64) -> CaseParams {
    CaseParams { radius, mass, k_load, k_unload, mu, dt, moment_factor: 0.4 }
}

/// Head-on collision: restitution and duration with their analytic values.
#[pyfunction]
#[pyo3(signature = (speed, against_wall, *, radius, mass, k_load, k_unload, mu, dt))]
#[allow(clippy::too_many_arguments)]
pub fn validation_head_on<'py>(py: Python<'py>, speed: f64, against_wall: bool, radius: f64, mass: f64, k_load: f64, k_unload: f64, mu: f64, dt: f64) -> PyResult<Bound<'py, PyDict>> {
    let c = v::head_on_collision(&case(radius, mass, k_load, k_unload, mu, dt), speed, against_wall).map_err(to_py)?;
    let d = PyDict::new_bound(py);
    d.set_item("restitution", c.restitution)?;
    d.set_item("expected_restitution", c.expected_restitution)?;
    d.set_item("duration", c.duration)?;
    d.set_item("expected_duration", c.expected_duration)?;
    Ok(d)
}

/// Sliding under a constant load.
#[pyfunction]
#[pyo3(signature = (load, v_slide, steps, *, radius, mass, k_load, k_unload, mu, dt))]
#[allow(clippy::too_many_arguments)]
pub fn validation_sliding<'py>(py: Python<'py>, load: f64, v_slide: f64, steps: u32, radius: f64, mass: f64, k_load: f64, k_unload: f64, mu: f64, dt: f64) -> PyResult<Bound<'py, PyDict>> {
    let s = v::sliding_under_load(&case(radius, mass, k_load, k_unload, mu, dt), load, v_slide, steps).map_err(to_py)?;
    let d = PyDict::new_bound(py);
    d.set_item("worst_friction_ratio_error", s.worst_friction_ratio_error)?;
    d.set_item("worst_torque_error", s.worst_torque_error)?;
    d.set_item("acceleration", s.acceleration)?;
    d.set_item("expected_acceleration", s.expected_acceleration)?;
    d.set_item("spin_up", s.spin_up)?;
    d.set_item("expected_spin_up", s.expected_spin_up)?;
    Ok(d)
}

/// Oblique impact: (dP/|P|, dL/|L|, steps in contact).
#[pyfunction]
#[pyo3(signature = (*, radius, mass, k_load, k_unload, mu, dt))]
pub fn validation_oblique_impact(radius: f64, mass: f64, k_load: f64, k_unload: f64, mu: f64, dt: f64) -> PyResult<(f64, f64, u32)> {
    v::oblique_impact_momentum(&case(radius, mass, k_load, k_unload, mu, dt)).map_err(to_py)
}

/// Periodic frictional gas: (dP/|P|, contacts sampled).
#[pyfunction]
#[pyo3(signature = (n, steps, seed, *, radius, mass, k_load, k_unload, mu, dt))]
#[allow(clippy::too_many_arguments)]
pub fn validation_periodic_momentum(py: Python<'_>, n: usize, steps: u64, seed: u64, radius: f64, mass: f64, k_load: f64, k_unload: f64, mu: f64, dt: f64) -> PyResult<(f64, usize)> {
    let p = case(radius, mass, k_load, k_unload, mu, dt);
    py.allow_threads(|| v::periodic_momentum_drift(&p, n, steps, seed)).map_err(to_py)
}

/// NaCl Madelung constant from P3M (fully periodic) and from 3D Ewald: (p3m, ewald).
#[pyfunction]
pub fn validation_madelung(origin_frac: [f64; 3]) -> PyResult<(f64, f64)> {
    Ok((v::madelung_nacl_p3m(origin_frac, 32, 7).map_err(to_py)?, v::madelung_nacl_ewald(origin_frac).map_err(to_py)?))
}
