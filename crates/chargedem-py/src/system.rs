//! `System`: a thin wrapper of `chargedem_core::System`.

use chargedem_core::builder::{build_walled_bed as core_build, BedParams};
use chargedem_core::contact::WaltonBraun;
use chargedem_core::observe;
use chargedem_core::state::ParticleState;
use chargedem_core::system::{Snapshot, System};
use numpy::{PyArrayMethods, PyReadonlyArray1};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::conv::*;

/// Arrays of a particle state as a dict of numpy arrays.
fn state_dict<'py>(py: Python<'py>, s: &ParticleState) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new_bound(py);
    d.set_item("id", vec_to_py(py, s.id.iter().map(|&v| v as i64).collect::<Vec<i64>>()))?;
    d.set_item("kind", vec_to_py(py, s.kind.iter().map(|&k| k as u8 as i64).collect::<Vec<i64>>()))?;
    d.set_item("position", rows_to_py(py, &s.position)?)?;
    d.set_item("velocity", rows_to_py(py, &s.velocity)?)?;
    d.set_item("omega", rows_to_py(py, &s.omega)?)?;
    d.set_item("force", rows_to_py(py, &s.force)?)?;
    d.set_item("torque", rows_to_py(py, &s.torque)?)?;
    d.set_item("external_force", rows_to_py(py, &s.external_force)?)?;
    d.set_item("radius", vec_to_py(py, s.radius.clone()))?;
    d.set_item("mass", vec_to_py(py, s.mass.clone()))?;
    d.set_item("charge", vec_to_py(py, s.charge.clone()))?;
    Ok(d)
}

/// Build the walled bed of the study; returns (particles dict, domain dict).
#[pyfunction]
#[pyo3(signature = (*, n_free, radius_mean, radius_rel_sd, density, lx, ly, wall_nx, wall_ny, phi_insert, seed))]
#[allow(clippy::too_many_arguments)]
pub fn build_walled_bed<'py>(
    py: Python<'py>,
    n_free: usize,
    radius_mean: f64,
    radius_rel_sd: f64,
    density: f64,
    lx: f64,
    ly: f64,
    wall_nx: usize,
    wall_ny: usize,
    phi_insert: f64,
    seed: u64,
) -> PyResult<(Bound<'py, PyDict>, Bound<'py, PyDict>)> {
    let p = BedParams { n_free, radius_mean, radius_rel_sd, density, lx, ly, wall_nx, wall_ny, phi_insert };
    let (s, dom) = py.allow_threads(|| core_build(&p, seed)).map_err(to_py)?;
    let sd = state_dict(py, &s)?;
    let dd = domain_dict(py, &dom)?;
    Ok((sd, dd))
}

/// Binary Walton–Braun contact time [s] for reduced mass `reduced_mass` [kg].
#[pyfunction]
pub fn contact_time(k_load: f64, k_unload: f64, reduced_mass: f64) -> PyResult<f64> {
    Ok(WaltonBraun::new(k_load, k_unload).map_err(to_py)?.contact_time(reduced_mass))
}

fn domain_dict<'py>(py: Python<'py>, d: &chargedem_core::domain::Domain) -> PyResult<Bound<'py, PyDict>> {
    let out = PyDict::new_bound(py);
    out.set_item("lx", d.lx)?;
    out.set_item("ly", d.ly)?;
    out.set_item("lz", d.lz)?;
    out.set_item("wall_z", vec_to_py(py, d.wall_z.to_vec()))?;
    out.set_item("wall_velocity", rows_to_py(py, &d.wall_velocity)?)?;
    Ok(out)
}

/// A DEM system (see `chargedem._core.pyi`).
#[pyclass(name = "System", module = "chargedem._core")]
pub struct PySystem {
    inner: System,
}

#[pymethods]
impl PySystem {
    #[new]
    fn new(particles: &Bound<'_, PyDict>, domain: &Bound<'_, PyDict>, params: &Bound<'_, PyDict>) -> PyResult<Self> {
        let s = state_from_dict(particles)?;
        let d = domain_from_dict(domain)?;
        let p = params_from_dict(params)?;
        Ok(PySystem { inner: System::new(s, d, p).map_err(to_py)? })
    }

    /// Restore from a snapshot dict (see `snapshot`) and run parameters.
    #[staticmethod]
    fn restore(snapshot: &Bound<'_, PyDict>, params: &Bound<'_, PyDict>) -> PyResult<Self> {
        let particles: Bound<'_, PyDict> = snapshot.get_item("particles")?.ok_or_else(|| PyValueError::new_err("snapshot lacks 'particles'"))?.downcast_into()?;
        let domain: Bound<'_, PyDict> = snapshot.get_item("domain")?.ok_or_else(|| PyValueError::new_err("snapshot lacks 'domain'"))?.downcast_into()?;
        let state = state_from_dict(&particles)?;
        let dom = domain_from_dict(&domain)?;
        let n = state.len();
        let reference = get_rows(snapshot, "reference", n)?;
        let a: PyReadonlyArray1<i64> = snapshot.get_item("contact_ids")?.ok_or_else(|| PyValueError::new_err("snapshot lacks 'contact_ids'"))?.extract()?;
        let ids = a.as_array().to_vec();
        if ids.len() % 2 != 0 {
            return Err(PyValueError::new_err("snapshot 'contact_ids' must hold pairs"));
        }
        let nc = ids.len() / 2;
        let dmax = get_vec(snapshot, "contact_delta_max", Some(nc))?;
        let xi = get_rows(snapshot, "contact_xi", nc)?;
        let contacts = (0..nc).map(|k| (ids[2 * k] as u32, ids[2 * k + 1] as u32, dmax[k], xi[k])).collect();
        let time = get_f64(snapshot, "time")?;
        let step: u64 = snapshot.get_item("step")?.ok_or_else(|| PyValueError::new_err("snapshot lacks 'step'"))?.extract()?;
        let snap = Snapshot { state, domain: dom, time, step, reference, contacts };
        let p = params_from_dict(params)?;
        Ok(PySystem { inner: System::restore(snap, p).map_err(to_py)? })
    }

    /// Everything needed for a bit-identical continuation, as a dict of arrays and scalars.
    fn snapshot<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let snap = self.inner.snapshot();
        let d = PyDict::new_bound(py);
        let particles = state_dict(py, &snap.state)?;
        particles.set_item("inv_inertia", vec_to_py(py, snap.state.inv_inertia.clone()))?;
        d.set_item("particles", particles)?;
        d.set_item("domain", domain_dict(py, &snap.domain)?)?;
        d.set_item("time", snap.time)?;
        d.set_item("step", snap.step)?;
        d.set_item("reference", rows_to_py(py, &snap.reference)?)?;
        d.set_item("contact_ids", vec_to_py(py, snap.contacts.iter().flat_map(|c| [c.0 as i64, c.1 as i64]).collect::<Vec<i64>>()))?;
        d.set_item("contact_delta_max", vec_to_py(py, snap.contacts.iter().map(|c| c.2).collect::<Vec<f64>>()))?;
        let xi: Vec<[f64; 3]> = snap.contacts.iter().map(|c| c.3).collect();
        d.set_item("contact_xi", rows_to_py(py, &xi)?)?;
        Ok(d)
    }

    /// Advance `n` steps (releases the GIL).
    fn step(&mut self, py: Python<'_>, n: u64) -> PyResult<()> {
        let inner = &mut self.inner;
        py.allow_threads(|| inner.step(n)).map_err(to_py)
    }

    /// Re-evaluate forces at the current state (after changing loads or velocities by hand).
    fn compute_forces(&mut self) {
        self.inner.compute_forces();
    }

    #[getter]
    fn time(&self) -> f64 {
        self.inner.time
    }
    #[getter]
    fn step_count(&self) -> u64 {
        self.inner.step_count
    }
    #[getter]
    fn n(&self) -> usize {
        self.inner.state.len()
    }
    #[getter]
    fn dt(&self) -> f64 {
        self.inner.params().dt
    }
    #[getter]
    fn position<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        rows_to_py(py, &self.inner.state.position)
    }
    #[getter]
    fn velocity<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        rows_to_py(py, &self.inner.state.velocity)
    }
    #[getter]
    fn omega<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        rows_to_py(py, &self.inner.state.omega)
    }
    #[getter]
    fn force<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        rows_to_py(py, &self.inner.state.force)
    }
    #[getter]
    fn torque<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        rows_to_py(py, &self.inner.state.torque)
    }
    #[getter]
    fn radius<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        vec_to_py(py, self.inner.state.radius.clone())
    }
    #[getter]
    fn mass<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        vec_to_py(py, self.inner.state.mass.clone())
    }
    #[getter]
    fn charge<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        vec_to_py(py, self.inner.state.charge.clone())
    }
    #[getter]
    fn id<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        vec_to_py(py, self.inner.state.id.iter().map(|&v| v as i64).collect::<Vec<i64>>())
    }
    #[getter]
    fn kind<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        vec_to_py(py, self.inner.state.kind.iter().map(|&k| k as u8 as i64).collect::<Vec<i64>>())
    }
    #[getter]
    fn wall_z<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        vec_to_py(py, self.inner.domain.wall_z.to_vec())
    }
    #[getter]
    fn box_lengths(&self) -> (f64, f64, Option<f64>) {
        (self.inner.domain.lx, self.inner.domain.ly, self.inner.domain.lz)
    }

    /// Contacts in force: (ids (k, 2), delta_max (k,) [m]).
    fn contacts<'py>(&self, py: Python<'py>) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
        let c = self.inner.contact_history().active(self.inner.neighbor_list(), &self.inner.state.id);
        let ids: Vec<i64> = c.iter().flat_map(|c| [c.0 as i64, c.1 as i64]).collect();
        let arr = numpy::PyArray1::from_vec_bound(py, ids).reshape([c.len(), 2])?.into_any();
        Ok((arr, vec_to_py(py, c.iter().map(|c| c.2).collect::<Vec<f64>>())))
    }

    fn set_wall_velocity(&mut self, wall: usize, v: [f64; 3]) -> PyResult<()> {
        if wall > 1 {
            return Err(PyValueError::new_err(format!("wall = {wall} is not allowed: use 0 (bottom) or 1 (top)")));
        }
        self.inner.set_wall_velocity(wall, v);
        Ok(())
    }
    fn set_gravity(&mut self, g: [f64; 3]) {
        self.inner.set_gravity(g);
    }
    #[pyo3(signature = (tau))]
    fn set_drag_time(&mut self, tau: Option<f64>) -> PyResult<()> {
        self.inner.set_drag_time(tau).map_err(to_py)
    }
    fn set_external_force(&mut self, f: &Bound<'_, PyAny>) -> PyResult<()> {
        let n = self.inner.state.len();
        let d = PyDict::new_bound(f.py());
        d.set_item("f", f)?;
        self.inner.state.external_force = get_rows(&d, "f", n)?;
        Ok(())
    }
    fn set_charges(&mut self, q: Vec<f64>) -> PyResult<()> {
        if q.len() != self.inner.state.len() {
            return Err(PyValueError::new_err(format!("charges have length {}, expected {}", q.len(), self.inner.state.len())));
        }
        self.inner.state.charge = q;
        Ok(())
    }

    fn mean_speed(&self) -> f64 {
        observe::mean_speed(&self.inner.state)
    }
    fn kinetic_energy_z(&self) -> f64 {
        observe::kinetic_energy_z(&self.inner.state)
    }
    fn max_overlap(&self) -> f64 {
        observe::max_overlap(&self.inner.state, self.inner.neighbor_list())
    }
    fn contact_count(&self) -> usize {
        self.inner.contact_count()
    }
    fn neighbor_pairs(&self) -> usize {
        self.inner.neighbor_list().len()
    }
    fn neighbor_builds(&self) -> u64 {
        self.inner.neighbor_list().builds
    }
    fn wall_forces(&self) -> [[f64; 3]; 2] {
        observe::wall_forces(&self.inner.state)
    }

    /// Seconds per stage since the last reset.
    fn timers<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let t = self.inner.timers;
        let d = PyDict::new_bound(py);
        d.set_item("neighbors", t.neighbors)?;
        d.set_item("contacts", t.contacts)?;
        d.set_item("electrostatics", t.electrostatics)?;
        d.set_item("integration", t.integration)?;
        d.set_item("other", t.other)?;
        Ok(d)
    }
    fn reset_timers(&mut self) {
        self.inner.timers = Default::default();
    }
}
