//! `System`: a thin wrapper of `chargedem_core::System`.

use chargedem_core::builder::{build_walled_bed as core_build, BedParams};
use chargedem_core::contact::WaltonBraun;
use chargedem_core::observe;
use chargedem_core::state::ParticleState;
use chargedem_core::electrostatics::line::Mmm1dParams;
use chargedem_core::electrostatics::p3m::{Differentiation, P3mParams, Precision};
use chargedem_core::electrostatics::term::{CoulombState, Extrapolation, Method, UpdatePolicy};
use chargedem_core::electrostatics::tune::Accuracy;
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
#[pyo3(signature = (*, n_free, radius_mean, radius_rel_sd, density, lx, ly, wall_nx, wall_ny, phi_insert, seed, dimension=3))]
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
    dimension: u8,
) -> PyResult<(Bound<'py, PyDict>, Bound<'py, PyDict>)> {
    let p = BedParams { n_free, radius_mean, radius_rel_sd, density, lx, ly, wall_nx, wall_ny, phi_insert, dimension };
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

pub(crate) fn parse_method(m: &str) -> PyResult<Method> {
    match m {
        "p3m" => Ok(Method::P3m),
        "ewald2d" => Ok(Method::Ewald2d),
        "mmm1d" => Ok(Method::Mmm1d),
        "ewald3d" => Ok(Method::Ewald3d),
        other => Err(PyValueError::new_err(format!("electrostatics method = '{other}' is not allowed: use 'p3m', 'ewald2d', 'mmm1d' or 'ewald3d'"))),
    }
}

fn method_name(m: Method) -> &'static str {
    match m {
        Method::P3m => "p3m",
        Method::Ewald2d => "ewald2d",
        Method::Mmm1d => "mmm1d",
        Method::Ewald3d => "ewald3d",
    }
}

fn domain_dict<'py>(py: Python<'py>, d: &chargedem_core::domain::Domain) -> PyResult<Bound<'py, PyDict>> {
    let out = PyDict::new_bound(py);
    out.set_item("lx", d.lx)?;
    out.set_item("ly", d.ly)?;
    out.set_item("lz", d.lz)?;
    out.set_item("wall_z", vec_to_py(py, d.wall_z.to_vec()))?;
    out.set_item("wall_velocity", rows_to_py(py, &d.wall_velocity)?)?;
    match d.lees_edwards {
        Some(le) => {
            let l = PyDict::new_bound(py);
            l.set_item("rate", le.rate)?;
            l.set_item("offset", le.offset)?;
            out.set_item("lees_edwards", l)?;
        }
        None => out.set_item("lees_edwards", py.None())?,
    }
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
        if !ids.len().is_multiple_of(2) {
            return Err(PyValueError::new_err("snapshot 'contact_ids' must hold pairs"));
        }
        let nc = ids.len() / 2;
        let dmax = get_vec(snapshot, "contact_delta_max", Some(nc))?;
        let xi = get_rows(snapshot, "contact_xi", nc)?;
        let contacts = (0..nc).map(|k| (ids[2 * k] as u32, ids[2 * k + 1] as u32, dmax[k], xi[k])).collect();
        let time = get_f64(snapshot, "time")?;
        let step: u64 = snapshot.get_item("step")?.ok_or_else(|| PyValueError::new_err("snapshot lacks 'step'"))?.extract()?;
        let coulomb = match snapshot.get_item("coulomb")? {
            Some(c) if !c.is_none() => {
                let c: Bound<'_, PyDict> = c.downcast_into()?;
                let method = parse_method(&c.get_item("method")?.ok_or_else(|| PyValueError::new_err("snapshot coulomb lacks 'method'"))?.extract::<String>()?)?;
                let mesh = get_vec(&c, "mesh", Some(3))?;
                let forces = {
                    let a: numpy::PyReadonlyArray2<f64> = c.get_item("forces")?.ok_or_else(|| PyValueError::new_err("snapshot coulomb lacks 'forces'"))?.extract()?;
                    a.as_array().shape()[0]
                };
                let threshold = get_opt_f64(&c, "threshold")?;
                // Relative policy: also the z limit and the mean-field width (NaN or absent: none).
                let finite = |v: Option<f64>| v.filter(|x| x.is_finite());
                let relative = (finite(get_opt_f64(&c, "threshold_z")?), finite(get_opt_f64(&c, "mean_field_width")?));
                Some(CoulombState {
                    method,
                    params: P3mParams { alpha: get_f64(&c, "alpha")?, r_cut: get_f64(&c, "r_cut")?, mesh: [mesh[0] as usize, mesh[1] as usize, mesh[2] as usize], order: c.get_item("order")?.ok_or_else(|| PyValueError::new_err("snapshot coulomb lacks 'order'"))?.extract()?,
                        // Snapshots written before analytical differentiation existed used ik.
                        differentiation: match c.get_item("differentiation")? {
                            Some(v) => Differentiation::from_name(&v.extract::<String>()?).map_err(|e| PyValueError::new_err(format!("snapshot coulomb: {e}")))?,
                            None => Differentiation::Ik,
                        },
                        // Snapshots written before single-precision meshes existed used f64.
                        precision: match c.get_item("mesh_precision")? {
                            Some(v) => Precision::from_name(&v.extract::<String>()?).map_err(|e| PyValueError::new_err(format!("snapshot coulomb: {e}")))?,
                            None => Precision::Double,
                        },
                    },
                    lz: get_f64(&c, "lz")?,
                    policy: match (get_opt_f64(&c, "extrapolation_budget")?, threshold, relative) {
                        (Some(budget), _, (_, width)) => UpdatePolicy::Extrapolated {
                            budget,
                            width,
                            max_interval: c.get_item("max_interval")?.ok_or_else(|| PyValueError::new_err("snapshot coulomb lacks 'max_interval'"))?.extract()?,
                            // Snapshots written before the quadratic form extrapolated linearly.
                            order: match c.get_item("extrapolation_order")? {
                                Some(v) => v.extract()?,
                                None => 1,
                            },
                        },
                        (None, None, _) => UpdatePolicy::EveryStep,
                        (None, Some(pair), (Some(z), Some(width))) => UpdatePolicy::Relative { pair, z, width },
                        (None, Some(t), _) => UpdatePolicy::Displacement(t),
                    },
                    forces: get_rows(&c, "forces", forces)?,
                    reference: get_rows(&c, "reference", forces)?,
                    // NaN: the last evaluation computed forces only.
                    energy: Some(get_f64(&c, "energy")?).filter(|e| !e.is_nan()),
                    evaluations: c.get_item("evaluations")?.ok_or_else(|| PyValueError::new_err("snapshot coulomb lacks 'evaluations'"))?.extract()?,
                    steps: c.get_item("steps")?.ok_or_else(|| PyValueError::new_err("snapshot coulomb lacks 'steps'"))?.extract()?,
                    line: match get_opt_f64(&c, "line_switch_radius")? {
                        None => None,
                        Some(switch_radius) => Some(Mmm1dParams {
                            switch_radius,
                            far_terms: get_f64(&c, "line_far_terms")? as usize,
                            near_images: get_f64(&c, "line_near_images")? as usize,
                            pair_tolerance: get_f64(&c, "line_pair_tolerance")?,
                        }),
                    },
                    extrapolation: match get_opt_f64(&c, "extrapolation_budget")? {
                        None => None,
                        Some(_) => {
                            let int = |key: &str| -> PyResult<u64> { c.get_item(key)?.ok_or_else(|| PyValueError::new_err(format!("snapshot coulomb lacks '{key}'")))?.extract() };
                            let rows = {
                                let a: numpy::PyReadonlyArray2<f64> = c.get_item("previous_forces")?.ok_or_else(|| PyValueError::new_err("snapshot coulomb lacks 'previous_forces'"))?.extract()?;
                                a.as_array().shape()[0]
                            };
                            if rows != 0 && rows != forces {
                                return Err(PyValueError::new_err(format!("'previous_forces' has {rows} rows, expected 0 or {forces}")));
                            }
                            let older_rows = match c.get_item("older_forces")? {
                                Some(v) => {
                                    let a: numpy::PyReadonlyArray2<f64> = v.extract()?;
                                    a.as_array().shape()[0]
                                }
                                None => 0,
                            };
                            if older_rows != 0 && older_rows != forces {
                                return Err(PyValueError::new_err(format!("'older_forces' has {older_rows} rows, expected 0 or {forces}")));
                            }
                            Some(Extrapolation {
                                previous: get_rows(&c, "previous_forces", rows)?,
                                previous_step: int("previous_step")?,
                                older: if older_rows == 0 { Vec::new() } else { get_rows(&c, "older_forces", older_rows)? },
                                older_step: if older_rows == 0 { 0 } else { int("older_step")? },
                                last_step: int("last_step")?,
                                interval: int("interval")?,
                                last_error: get_f64(&c, "last_error")?,
                            })
                        }
                    },
                })
            }
            _ => None,
        };
        let reference_offset = get_opt_f64(snapshot, "reference_offset")?.unwrap_or(0.0);
        let snap = Snapshot { state, domain: dom, time, step, reference, reference_offset, contacts, coulomb };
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
        d.set_item("reference_offset", snap.reference_offset)?;
        d.set_item("contact_ids", vec_to_py(py, snap.contacts.iter().flat_map(|c| [c.0 as i64, c.1 as i64]).collect::<Vec<i64>>()))?;
        d.set_item("contact_delta_max", vec_to_py(py, snap.contacts.iter().map(|c| c.2).collect::<Vec<f64>>()))?;
        let xi: Vec<[f64; 3]> = snap.contacts.iter().map(|c| c.3).collect();
        d.set_item("contact_xi", rows_to_py(py, &xi)?)?;
        if let Some(c) = &snap.coulomb {
            let cd = PyDict::new_bound(py);
            cd.set_item("method", method_name(c.method))?;
            cd.set_item("alpha", c.params.alpha)?;
            cd.set_item("r_cut", c.params.r_cut)?;
            cd.set_item("mesh", vec_to_py(py, c.params.mesh.iter().map(|&m| m as i64).collect::<Vec<i64>>()))?;
            cd.set_item("order", c.params.order)?;
            cd.set_item("differentiation", c.params.differentiation.name())?;
            cd.set_item("mesh_precision", c.params.precision.name())?;
            cd.set_item("lz", c.lz)?;
            let (threshold, threshold_z, width) = match c.policy {
                UpdatePolicy::Displacement(t) => (Some(t), None, None),
                UpdatePolicy::Relative { pair, z, width } => (Some(pair), Some(z), Some(width)),
                UpdatePolicy::Extrapolated { width, .. } => (None, None, width),
                _ => (None, None, None),
            };
            if let (UpdatePolicy::Extrapolated { budget, max_interval, order, .. }, Some(ex)) = (c.policy, &c.extrapolation) {
                cd.set_item("extrapolation_budget", budget)?;
                cd.set_item("max_interval", max_interval)?;
                cd.set_item("extrapolation_order", order)?;
                cd.set_item("previous_forces", rows_to_py(py, &ex.previous)?)?;
                cd.set_item("previous_step", ex.previous_step)?;
                cd.set_item("older_forces", rows_to_py(py, &ex.older)?)?;
                cd.set_item("older_step", ex.older_step)?;
                cd.set_item("last_step", ex.last_step)?;
                cd.set_item("interval", ex.interval)?;
                cd.set_item("last_error", ex.last_error)?;
            }
            cd.set_item("threshold", threshold)?;
            cd.set_item("threshold_z", threshold_z)?;
            cd.set_item("mean_field_width", width)?;
            cd.set_item("forces", rows_to_py(py, &c.forces)?)?;
            cd.set_item("reference", rows_to_py(py, &c.reference)?)?;
            cd.set_item("energy", c.energy.unwrap_or(f64::NAN))?;
            cd.set_item("evaluations", c.evaluations)?;
            cd.set_item("steps", c.steps)?;
            if let Some(l) = &c.line {
                cd.set_item("line_switch_radius", l.switch_radius)?;
                cd.set_item("line_far_terms", l.far_terms)?;
                cd.set_item("line_near_images", l.near_images)?;
                cd.set_item("line_pair_tolerance", l.pair_tolerance)?;
            }
            d.set_item("coulomb", cd)?;
        }
        Ok(d)
    }

    /// Advance `n` steps (releases the GIL).
    fn step(&mut self, py: Python<'_>, n: u64) -> PyResult<()> {
        let inner = &mut self.inner;
        py.allow_threads(|| inner.step(n)).map_err(to_py)
    }

    /// Re-evaluate forces at the current state (after changing loads or velocities by hand).
    fn compute_forces(&mut self) -> PyResult<()> {
        self.inner.compute_forces().map_err(to_py)
    }

    /// Reorder the particles by neighbor cell now (ids go with them; see the core's
    /// `System::sort_particles`).
    fn sort_particles(&mut self, py: Python<'_>) -> PyResult<()> {
        let inner = &mut self.inner;
        py.allow_threads(|| inner.sort_particles()).map_err(to_py)
    }

    /// Switch Coulomb forces on for the charges now set; returns what the tuner chose.
    #[pyo3(signature = (method, accuracy, update, threshold=None, mesh_precision="auto"))]
    fn enable_coulomb<'py>(&mut self, py: Python<'py>, method: &str, accuracy: f64, update: &str, threshold: Option<f64>, mesh_precision: &str) -> PyResult<Bound<'py, PyDict>> {
        let m = parse_method(method)?;
        let precision = match mesh_precision {
            "auto" => None,
            "double" => Some(Precision::Double),
            other => return Err(PyValueError::new_err(format!("electrostatics.mesh_precision = '{other}' is not allowed: use 'auto' or 'double'"))),
        };
        let policy = match (update, threshold) {
            ("every-step", _) => UpdatePolicy::EveryStep,
            ("adaptive", Some(t)) => UpdatePolicy::Displacement(t),
            ("adaptive", None) => UpdatePolicy::Auto,
            ("extrapolated", None) => UpdatePolicy::AutoExtrapolated,
            ("extrapolated", Some(_)) => return Err(PyValueError::new_err("update = 'extrapolated' sets its own intervals: leave the displacement threshold unset")),
            (other, _) => return Err(PyValueError::new_err(format!("update = '{other}' is not allowed: use 'adaptive', 'extrapolated' or 'every-step'"))),
        };
        if !(accuracy.is_finite() && accuracy > 0.0 && accuracy < 1.0) {
            return Err(PyValueError::new_err(format!("electrostatics.accuracy = {accuracy} is not allowed: a relative rms force error in (0, 1)")));
        }
        let inner = &mut self.inner;
        py.allow_threads(|| inner.enable_coulomb_with(m, Accuracy::Relative(accuracy), policy, precision)).map_err(to_py)?;
        self.coulomb_info(py)
    }

    fn disable_coulomb(&mut self) {
        self.inner.disable_coulomb();
    }

    /// The Coulomb term: method, parameters, evaluations, tuner report (None if disabled).
    fn coulomb_info<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new_bound(py);
        let Some(c) = self.inner.coulomb() else {
            d.set_item("enabled", false)?;
            return Ok(d);
        };
        let st = c.state();
        d.set_item("enabled", true)?;
        d.set_item("method", method_name(st.method))?;
        d.set_item("alpha", st.params.alpha)?;
        d.set_item("r_cut", st.params.r_cut)?;
        d.set_item("mesh", st.params.mesh.to_vec())?;
        d.set_item("order", st.params.order)?;
        d.set_item("differentiation", st.params.differentiation.name())?;
        d.set_item("mesh_precision", st.params.precision.name())?;
        d.set_item("lz", st.lz)?;
        d.set_item("evaluations", st.evaluations)?;
        d.set_item("steps", st.steps)?;
        d.set_item("energy", st.energy.unwrap_or(f64::NAN))?;
        d.set_item("n_charged", c.charged().len())?;
        d.set_item("pair_list_builds", c.pair_list_builds())?;
        d.set_item("update", match st.policy { UpdatePolicy::EveryStep => "every-step", UpdatePolicy::Extrapolated { .. } => "extrapolated", _ => "adaptive" })?;
        if let (UpdatePolicy::Extrapolated { budget, width, max_interval, order }, Some(ex)) = (st.policy, &st.extrapolation) {
            d.set_item("criterion", "extrapolated")?;
            d.set_item("extrapolation_budget", budget)?;
            d.set_item("extrapolation_order", order)?;
            d.set_item("mean_field_width", width)?;
            d.set_item("max_interval", max_interval)?;
            d.set_item("interval", ex.interval)?;
            d.set_item("last_evaluation_step", ex.last_step)?;
            d.set_item("last_error", ex.last_error)?;
        }
        if let UpdatePolicy::Relative { pair, z, width } = st.policy {
            d.set_item("criterion", "relative")?;
            d.set_item("threshold", pair)?;
            d.set_item("threshold_z", z)?;
            d.set_item("mean_field_width", width)?;
        }
        if let UpdatePolicy::Displacement(t) = st.policy {
            d.set_item("criterion", "displacement")?;
            d.set_item("threshold", t)?;
        }
        if let Some(r) = c.report() {
            d.set_item("predicted_rms_error", r.predicted_rms_error_newton)?;
            d.set_item("predicted_relative", r.predicted_relative)?;
            d.set_item("rms_force", r.rms_force_newton)?;
            d.set_item("target", r.target_newton)?;
        }
        Ok(d)
    }

    /// Fresh (E_MI, E_dir, E_2D) [J].
    fn coulomb_energies(&mut self, py: Python<'_>) -> PyResult<(f64, f64, f64)> {
        let inner = &mut self.inner;
        py.allow_threads(|| inner.coulomb_energies()).map_err(to_py)
    }

    /// Fresh and cached Coulomb forces on the charged particles, (k, 3) [N] each.
    fn coulomb_staleness<'py>(&mut self, py: Python<'py>) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
        let (fresh, cached) = self.inner.coulomb_staleness().map_err(to_py)?;
        Ok((rows_to_py(py, &fresh)?, rows_to_py(py, &cached)?))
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

    /// Lees–Edwards (rate γ̇ [1/s], offset Δ [m]), or None.
    #[getter]
    fn lees_edwards(&self) -> Option<(f64, f64)> {
        self.inner.domain.lees_edwards.map(|le| (le.rate, le.offset))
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
        d.set_item("electrostatics_real", t.electrostatics_real)?;
        d.set_item("electrostatics_mesh", t.electrostatics_mesh)?;
        d.set_item("electrostatics_evaluation", t.electrostatics_evaluation)?;
        d.set_item("integration", t.integration)?;
        d.set_item("other", t.other)?;
        Ok(d)
    }
    fn reset_timers(&mut self) {
        self.inner.timers = Default::default();
    }
}
