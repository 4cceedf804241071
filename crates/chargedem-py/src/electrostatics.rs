//! Coulomb forces of a configuration without a simulation (`chargedem.electrostatics`).

use chargedem_core::electrostatics::direct;
use chargedem_core::electrostatics::ewald2d::Ewald2d;
use chargedem_core::electrostatics::p3m::{Geometry, P3m};
use chargedem_core::electrostatics::tune::{tune, Accuracy};
use numpy::{PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;

use crate::conv::rows_to_py;
use crate::system::parse_method;

/// Slab (2D-periodic) Coulomb forces (n, 3) [N] and energy E_2D [J] of charges `q` (n,) [C]
/// at `positions` (n, 3) [m], periods `lx`, `ly` [m], relative rms force accuracy `accuracy`.
#[pyfunction]
pub fn slab_forces<'py>(py: Python<'py>, positions: PyReadonlyArray2<'py, f64>, charges: PyReadonlyArray1<'py, f64>, lx: f64, ly: f64, accuracy: f64, method: &str) -> PyResult<(Bound<'py, PyAny>, f64)> {
    let shape = positions.shape();
    if shape.len() != 2 || shape[1] != 3 {
        return Err(PyValueError::new_err(format!("positions must have shape (n, 3), got {shape:?}")));
    }
    let a = positions.as_array();
    let pos: Vec<[f64; 3]> = (0..shape[0]).map(|i| [a[[i, 0]], a[[i, 1]], a[[i, 2]]]).collect();
    let q: Vec<f64> = charges.as_array().to_vec();
    if q.len() != pos.len() {
        return Err(PyValueError::new_err(format!("charges have length {}, positions {}", q.len(), pos.len())));
    }
    let m = parse_method(method)?;
    if m == chargedem_core::electrostatics::term::Method::Mmm1d {
        return Err(PyValueError::new_err("method = 'mmm1d' is not a slab solver: use line_forces for charges periodic in x only"));
    }
    if m == chargedem_core::electrostatics::term::Method::Ewald3d {
        return Err(PyValueError::new_err("method = 'ewald3d' is not a slab solver: it is the periodic (Lees–Edwards) reference of a System"));
    }
    let mut f = vec![[0.0; 3]; pos.len()];
    let energy = py.allow_threads(|| -> Result<f64, String> {
        match m {
            chargedem_core::electrostatics::term::Method::P3m => {
                let rep = tune(Accuracy::Relative(accuracy), &pos, &q, &Geometry::slab(lx, ly))?;
                let mut solver = P3m::new(rep.params, rep.geometry)?;
                solver.try_compute(&pos, &q, &mut f)
            }
            _ => {
                let e = Ewald2d::with_tolerance(lx, ly, (1e-2 * accuracy).clamp(1e-14, 1e-3))?;
                Ok(e.compute(&pos, &q, &mut f))
            }
        }
    });
    let energy = energy.map_err(PyRuntimeError::new_err)?;
    Ok((rows_to_py(py, &f)?, energy))
}

/// Pair-sum energies [J] of charges `q` (n,) [C] at `positions` (n, 3) [m]: (E_MI with the
/// minimum image in x and y for periods `lx`, `ly` [m], E_dir with no images).
#[pyfunction]
pub fn pair_energies(py: Python<'_>, positions: PyReadonlyArray2<'_, f64>, charges: PyReadonlyArray1<'_, f64>, lx: f64, ly: f64) -> PyResult<(f64, f64)> {
    let a = positions.as_array();
    let shape = positions.shape();
    if shape.len() != 2 || shape[1] != 3 {
        return Err(PyValueError::new_err(format!("positions must have shape (n, 3), got {shape:?}")));
    }
    let pos: Vec<[f64; 3]> = (0..shape[0]).map(|i| [a[[i, 0]], a[[i, 1]], a[[i, 2]]]).collect();
    let q = charges.as_array().to_vec();
    if q.len() != pos.len() {
        return Err(PyValueError::new_err(format!("charges have length {}, positions {}", q.len(), pos.len())));
    }
    Ok(py.allow_threads(|| (direct::energy_minimum_image(&pos, &q, lx, ly), direct::energy_no_images(&pos, &q))))
}

/// Line (1D-periodic along x) Coulomb forces (n, 3) [N] and energy [J] of charges `q` (n,) [C]
/// at `positions` (n, 3) [m], period `lx` [m]; `method` "mmm1d" (tuned to the relative rms
/// force `accuracy`) or "ewald1d" (exact reference).
#[pyfunction]
pub fn line_forces<'py>(py: Python<'py>, positions: PyReadonlyArray2<'py, f64>, charges: PyReadonlyArray1<'py, f64>, lx: f64, accuracy: f64, method: &str) -> PyResult<(Bound<'py, PyAny>, f64)> {
    use chargedem_core::electrostatics::line::{Ewald1d, Mmm1d};
    let shape = positions.shape();
    if shape.len() != 2 || shape[1] != 3 {
        return Err(PyValueError::new_err(format!("positions must have shape (n, 3), got {shape:?}")));
    }
    let a = positions.as_array();
    let pos: Vec<[f64; 3]> = (0..shape[0]).map(|i| [a[[i, 0]], a[[i, 1]], a[[i, 2]]]).collect();
    let q: Vec<f64> = charges.as_array().to_vec();
    if q.len() != pos.len() {
        return Err(PyValueError::new_err(format!("charges have length {}, positions {}", q.len(), pos.len())));
    }
    if method != "mmm1d" && method != "ewald1d" {
        return Err(PyValueError::new_err(format!("method = '{method}' is not allowed: use 'mmm1d' or 'ewald1d'")));
    }
    let mut f = vec![[0.0; 3]; pos.len()];
    let energy = py.allow_threads(|| -> Result<f64, String> {
        if method == "mmm1d" {
            let (mut solver, _) = Mmm1d::tune(accuracy, &pos, &q, lx)?;
            Ok(solver.compute(&pos, &q, &mut f))
        } else {
            let e = Ewald1d::with_tolerance(lx, (1e-2 * accuracy).clamp(1e-14, 1e-3))?;
            Ok(e.compute(&pos, &q, &mut f))
        }
    });
    let energy = energy.map_err(PyRuntimeError::new_err)?;
    Ok((rows_to_py(py, &f)?, energy))
}
