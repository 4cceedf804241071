//! Conversions between Python objects (dicts of numpy arrays and floats) and core types.
//! No physics here.

use chargedem_core::contact::{ContactModel, CundallStrack, Friction, HaffWerner, WaltonBraun};
use chargedem_core::domain::Domain;
use chargedem_core::state::{Kind, ParticleState};
use chargedem_core::system::SystemParams;
use chargedem_core::Error;
use numpy::{PyArray1, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::{PyKeyError, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// Map a core error to the Python exception a user expects.
pub fn to_py(e: Error) -> PyErr {
    match e {
        Error::InvalidParameter { .. } | Error::Shape(_) => PyValueError::new_err(e.to_string()),
        Error::Unstable(_) | Error::Setup(_) => PyRuntimeError::new_err(e.to_string()),
    }
}

fn item<'py>(d: &Bound<'py, PyDict>, key: &str) -> PyResult<Bound<'py, PyAny>> {
    d.get_item(key)?.ok_or_else(|| PyKeyError::new_err(format!("missing key '{key}'")))
}

/// A float from a dict.
pub fn get_f64(d: &Bound<'_, PyDict>, key: &str) -> PyResult<f64> {
    item(d, key)?.extract::<f64>()
}

/// An optional float (absent or None gives None).
pub fn get_opt_f64(d: &Bound<'_, PyDict>, key: &str) -> PyResult<Option<f64>> {
    match d.get_item(key)? {
        None => Ok(None),
        Some(v) if v.is_none() => Ok(None),
        Some(v) => Ok(Some(v.extract::<f64>()?)),
    }
}

/// A (n, 3) float array as rows.
pub fn get_rows(d: &Bound<'_, PyDict>, key: &str, n: usize) -> PyResult<Vec<[f64; 3]>> {
    let a: PyReadonlyArray2<f64> = item(d, key)?.extract().map_err(|_| PyValueError::new_err(format!("'{key}' must be a float array of shape ({n}, 3)")))?;
    let s = a.shape();
    if s[0] != n || s[1] != 3 {
        return Err(PyValueError::new_err(format!("'{key}' has shape ({}, {}), expected ({n}, 3)", s[0], s[1])));
    }
    let v = a.as_array();
    Ok((0..n).map(|i| [v[[i, 0]], v[[i, 1]], v[[i, 2]]]).collect())
}

/// Optional (n, 3) rows; zeros when absent.
pub fn get_rows_or_zero(d: &Bound<'_, PyDict>, key: &str, n: usize) -> PyResult<Vec<[f64; 3]>> {
    if d.get_item(key)?.is_some() {
        get_rows(d, key, n)
    } else {
        Ok(vec![[0.0; 3]; n])
    }
}

/// A 1-D float array of length n.
pub fn get_vec(d: &Bound<'_, PyDict>, key: &str, n: Option<usize>) -> PyResult<Vec<f64>> {
    let obj = item(d, key)?;
    let v = match obj.extract::<PyReadonlyArray1<f64>>() {
        Ok(a) => a.as_array().to_vec(),
        Err(_) => obj.extract::<Vec<f64>>().map_err(|_| PyValueError::new_err(format!("'{key}' must be a 1-D float array")))?,
    };
    if let Some(n) = n {
        if v.len() != n {
            return Err(PyValueError::new_err(format!("'{key}' has length {}, expected {n}", v.len())));
        }
    }
    Ok(v)
}

/// (n, 3) rows to a numpy array.
pub fn rows_to_py<'py>(py: Python<'py>, rows: &[[f64; 3]]) -> PyResult<Bound<'py, PyAny>> {
    let flat: Vec<f64> = rows.iter().flat_map(|r| r.iter().copied()).collect();
    Ok(PyArray1::from_vec_bound(py, flat).reshape([rows.len(), 3])?.into_any())
}

/// A vector to a numpy array.
pub fn vec_to_py<'py, T: numpy::Element>(py: Python<'py>, v: Vec<T>) -> Bound<'py, PyAny> {
    PyArray1::from_vec_bound(py, v).into_any()
}

/// Particle arrays from a dict with keys id, kind, position, velocity, omega, radius, mass,
/// inertia_factor (scalar), and optional charge, force, torque, external_force.
pub fn state_from_dict(d: &Bound<'_, PyDict>) -> PyResult<ParticleState> {
    let ids: PyReadonlyArray1<i64> = item(d, "id")?.extract().map_err(|_| PyValueError::new_err("'id' must be a 1-D integer array"))?;
    let ids = ids.as_array().to_vec();
    let n = ids.len();
    let kinds: PyReadonlyArray1<i64> = item(d, "kind")?.extract().map_err(|_| PyValueError::new_err("'kind' must be a 1-D integer array"))?;
    let kinds = kinds.as_array().to_vec();
    if kinds.len() != n {
        return Err(PyValueError::new_err(format!("'kind' has length {}, expected {n}", kinds.len())));
    }
    let position = get_rows(d, "position", n)?;
    let velocity = get_rows_or_zero(d, "velocity", n)?;
    let omega = get_rows_or_zero(d, "omega", n)?;
    let radius = get_vec(d, "radius", Some(n))?;
    let mass = get_vec(d, "mass", Some(n))?;
    // Either the exact inverse inertia (snapshots) or I/(m R²) (2/5 spheres, 1/2 disks).
    let inv_inertia = if d.get_item("inv_inertia")?.is_some() { Some(get_vec(d, "inv_inertia", Some(n))?) } else { None };
    let factor = if inv_inertia.is_some() { 0.4 } else { get_f64(d, "inertia_factor")? };
    let mut s = ParticleState::default();
    for i in 0..n {
        let id = u32::try_from(ids[i]).map_err(|_| PyValueError::new_err(format!("id {} out of range [0, 2^32)", ids[i])))?;
        let kind = Kind::from_u8(kinds[i] as u8).filter(|_| (0..=2).contains(&kinds[i])).ok_or_else(|| PyValueError::new_err(format!("kind {} of particle {i} is not 0 (free), 1 (bottom wall) or 2 (top wall)", kinds[i])))?;
        s.push(id, kind, position[i], velocity[i], radius[i], mass[i], factor);
        s.omega[i] = omega[i];
    }
    if let Some(inv) = inv_inertia {
        for i in 0..n {
            if !s.kind[i].is_wall() {
                s.inv_inertia[i] = inv[i];
            }
        }
    }
    if d.get_item("charge")?.is_some() {
        s.charge = get_vec(d, "charge", Some(n))?;
    }
    s.force = get_rows_or_zero(d, "force", n)?;
    s.torque = get_rows_or_zero(d, "torque", n)?;
    s.external_force = get_rows_or_zero(d, "external_force", n)?;
    Ok(s)
}

/// Domain from a dict: lx, ly, optional lz (fully periodic), wall_z (2,), wall_velocity (2, 3),
/// optional lees_edwards {rate: γ̇ [1/s], offset: Δ [m]} (needs lz).
pub fn domain_from_dict(d: &Bound<'_, PyDict>) -> PyResult<Domain> {
    let lx = get_f64(d, "lx")?;
    let ly = get_f64(d, "ly")?;
    let mut dom = match get_opt_f64(d, "lz")? {
        Some(lz) => Domain::periodic(lx, ly, lz).map_err(to_py)?,
        None => {
            let wz = get_vec(d, "wall_z", Some(2))?;
            Domain::slab(lx, ly, [wz[0], wz[1]]).map_err(to_py)?
        }
    };
    if d.get_item("wall_velocity")?.is_some() {
        let wv = get_rows(d, "wall_velocity", 2)?;
        dom.wall_velocity = [wv[0], wv[1]];
    }
    if dom.lz.is_some() && d.get_item("wall_z")?.is_some() {
        let wz = get_vec(d, "wall_z", Some(2))?;
        dom.wall_z = [wz[0], wz[1]];
    }
    match d.get_item("lees_edwards")? {
        Some(le) if !le.is_none() => {
            let le: Bound<'_, PyDict> = le.downcast_into().map_err(|_| PyValueError::new_err("'lees_edwards' must be a dict {rate: 1/s, offset: m} or None"))?;
            let lz = dom.lz.ok_or_else(|| PyValueError::new_err("'lees_edwards' needs a periodic z axis: give 'lz' (L_z = H_eff)"))?;
            let offset = get_opt_f64(&le, "offset")?.unwrap_or(0.0);
            // Validated by the constructor; the offset itself is kept as given (a snapshot's Δ
            // may lie outside [0, L_x) between rebuilds; a new System wraps it).
            let rate = get_f64(&le, "rate")?;
            Domain::lees_edwards(lx, ly, lz, rate, offset).map_err(to_py)?;
            dom.lees_edwards = Some(chargedem_core::domain::LeesEdwards { rate, offset });
        }
        _ => {}
    }
    Ok(dom)
}

/// Run parameters from a dict (see `_core.pyi`).
pub fn params_from_dict(d: &Bound<'_, PyDict>) -> PyResult<SystemParams> {
    let normal = WaltonBraun::new(get_f64(d, "k_load")?, get_f64(d, "k_unload")?).map_err(to_py)?;
    let friction_name: String = item(d, "friction")?.extract()?;
    let mu = get_f64(d, "mu")?;
    let friction = match friction_name.as_str() {
        "haff-werner" => Friction::HaffWerner(HaffWerner { mu, gamma_grain: get_f64(d, "gamma_grain")?, gamma_wall: get_f64(d, "gamma_wall")? }),
        "cundall-strack" => Friction::CundallStrack(CundallStrack { mu, k_tangential: get_f64(d, "k_tangential")? }),
        other => return Err(PyValueError::new_err(format!("friction = '{other}' is not allowed: use 'haff-werner' or 'cundall-strack'"))),
    };
    let g = get_vec(d, "gravity", Some(3))?;
    let threads: usize = item(d, "threads")?.extract()?;
    Ok(SystemParams {
        dt: get_f64(d, "dt")?,
        skin: get_f64(d, "skin")?,
        contact: ContactModel { normal, friction },
        gravity: [g[0], g[1], g[2]],
        drag_time: get_opt_f64(d, "drag_time")?,
        threads,
        sort_interval: match d.get_item("sort_interval")? {
            Some(v) if !v.is_none() => v.extract().map_err(|_| PyValueError::new_err(format!("sort_interval = {v} is not allowed: a whole number of steps >= 0 (0: never sort)")))?,
            _ => chargedem_core::system::DEFAULT_SORT_INTERVAL,
        },
    })
}
