"""The user's handle on a run: :class:`Simulation` wraps the compiled core.

A simulation is built from a :class:`~chargedem.config.Config`; ``prepare()`` runs the
preparation protocol (insertion, settling, compression to φ, hold), ``start_shear()`` sets the
walls moving, ``step(n)`` advances. State is read as numpy arrays (copies). Checkpoints are
HDF5 files that hold everything needed for a bit-identical continuation; they contain only
arrays and attributes (no pickled code) and state their format version.

Lees–Edwards control (``domain.boundary = "lees-edwards"``, physics.md §5): the same free
grains as the walled case of the same seed (same radii, so the same ΣV), no walls, z periodic
with L_z = H_eff = ΣV/(φ A), the walled case's effective height at the same φ. Preparation: the
grains are inserted dilute as in the walled case (their heights above the bottom wall's inner
tangent plane; L_z = the walled insertion height), then the periodic box is compressed
affinely along z at ``preparation.compress_speed`` (the top of the box moves as the walled
top wall would) in chunks of 100 steps, each a fresh core System with z and L_z scaled (so
contact history restarts each chunk, under drag, during preparation only), then held with
drag. There is no settling: gravity has no floor to settle on in a periodic box. The shear
starts from u_x = γ̇ (z − L_z/2) added to the (drag-damped) velocities, γ̇ = 2 v_w/H_eff as in
the walled case, with the image offset Δ = 0 growing at γ̇ L_z. :attr:`wall_z` then returns the
virtual planes [−R̄, L_z + R̄] (their inner tangent planes are z = 0 and z = L_z) so that
H_eff, φ and the slices of the walled observables carry over; :attr:`positions` and
:attr:`velocities` are wrapped into the primary cell with the Lees–Edwards rule.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Callable, Optional

import numpy as np

from chargedem import _core
from chargedem.config import Config, ConfigError

KIND_FREE = 0
KIND_WALL_BOTTOM = 1
KIND_WALL_TOP = 2

CHECKPOINT_FORMAT = "chargedem-checkpoint"
CHECKPOINT_VERSION = 1

#: Keys of ``electrostatics_info()`` that name the Coulomb solver's setting (logged by runs,
#: reported by benches).
SOLVER_KEYS = ("method", "alpha", "r_cut", "mesh", "order", "differentiation", "mesh_precision", "lz")

ProgressFn = Callable[[str, float, float], None]
"""Called as ``progress(phase, done, total)`` during long protocol steps."""


class CheckpointError(RuntimeError):
    """A checkpoint is missing, truncated, corrupt or of another format version."""


class Simulation:
    """A discrete-element run of the walled, sheared bed.

    Parameters
    ----------
    config
        The run configuration (defaults: the paper's reference case).
    threads
        Override ``config.integrator.threads``; trajectories do not depend on it.
    """

    def __init__(self, config: Optional[Config] = None, *, threads: Optional[int] = None, _system: Optional[_core.System] = None):
        cfg = config if config is not None else Config()
        if threads is not None:
            cfg = cfg.with_updates(**{"integrator.threads": threads})
        self.config: Config = cfg
        self.phase: str = "built"
        self._gravity = [0.0, 0.0, 0.0]
        self._drag_time: Optional[float] = None
        if _system is not None:
            self._system = _system
            return
        p, d = _core.build_walled_bed(
            n_free=cfg.particles.n,
            radius_mean=cfg.particles.radius_mean,
            radius_rel_sd=cfg.particles.radius_rel_sd,
            density=cfg.particles.density,
            lx=cfg.domain.lx,
            ly=cfg.domain.ly,
            wall_nx=cfg.domain.wall_nx,
            wall_ny=cfg.domain.wall_ny,
            phi_insert=cfg.preparation.phi_insert,
            seed=cfg.seed,
            dimension=cfg.dimension,
        )
        p["inertia_factor"] = cfg.inertia_factor
        if self.lees_edwards:
            p, d = _lees_edwards_insertion(p, d, cfg.particles.radius_mean)
        try:
            self._system = _core.System(p, d, cfg.core_params())
        except ValueError as e:
            raise ConfigError(f"config: {e}") from None

    @property
    def lees_edwards(self) -> bool:
        """Whether this is the Lees–Edwards control (``domain.boundary = "lees-edwards"``)."""
        return self.config.domain.boundary == "lees-edwards"

    @property
    def periodic_height(self) -> Optional[float]:
        """L_z [m] of the Lees–Edwards box; None for a walled bed."""
        return float(self._system.box_lengths[2]) if self.lees_edwards else None

    @property
    def shear_offset(self) -> float:
        """Lees–Edwards image offset Δ [m] (0 for walls); not wrapped between list rebuilds."""
        le = self._system.lees_edwards
        return float(le[1]) if le else 0.0

    def _wrapped(self) -> tuple[np.ndarray, np.ndarray]:
        """Positions (n, 3) [m] and velocities (n, 3) [m/s], Lees–Edwards-wrapped into the cell."""
        pos, vel = self._system.position, self._system.velocity
        if not self.lees_edwards:
            return pos, vel
        lx, ly, lz = self._system.box_lengths
        rate, offset = self._system.lees_edwards
        n = np.floor(pos[:, 2] / lz)
        pos = pos.copy()
        vel = vel.copy()
        pos[:, 2] -= n * lz
        pos[:, 0] -= n * offset
        vel[:, 0] -= n * rate * lz
        pos[:, 0] = np.mod(pos[:, 0], lx)
        pos[:, 1] = np.mod(pos[:, 1], ly)
        pos[:, 2] = np.clip(pos[:, 2], 0.0, np.nextafter(lz, 0.0))
        return pos, vel

    def _le_rebuild(self, positions: np.ndarray, velocities: np.ndarray, lz: float, rate: float) -> None:
        """A fresh core System with these positions, velocities and box height, offset 0."""
        snap = self._system.snapshot()
        p = dict(snap["particles"])
        p["position"] = np.ascontiguousarray(positions, dtype=float)
        p["velocity"] = np.ascontiguousarray(velocities, dtype=float)
        d = snap["domain"]
        dom = {"lx": d["lx"], "ly": d["ly"], "lz": lz, "wall_z": [0.0, lz], "wall_velocity": np.zeros((2, 3)),
               "lees_edwards": {"rate": rate, "offset": 0.0}}
        params = self.config.core_params()
        params["gravity"] = self._gravity
        params["drag_time"] = self._drag_time
        self._system = _core.System(p, dom, params)

    # -- state (copies, SI units) -----------------------------------------------------------------
    @property
    def time(self) -> float:
        """Simulated time since the system was built [s]."""
        return self._system.time

    @property
    def step_count(self) -> int:
        """Steps taken since the system was built."""
        return self._system.step_count

    @property
    def dt(self) -> float:
        """Time step [s]."""
        return self._system.dt

    @property
    def positions(self) -> np.ndarray:
        """Centres (n, 3) [m], free grains and wall grains (see :attr:`kinds`); Lees–Edwards:
        wrapped into the primary cell (0 ≤ z < L_z)."""
        return self._wrapped()[0]

    @property
    def velocities(self) -> np.ndarray:
        """Velocities (n, 3) [m/s]; Lees–Edwards: of the wrapped images (v_x −= n γ̇ L_z)."""
        return self._wrapped()[1]

    @property
    def angular_velocities(self) -> np.ndarray:
        """Angular velocities (n, 3) [rad/s]."""
        return self._system.omega

    @property
    def forces(self) -> np.ndarray:
        """Total forces of the last evaluation (n, 3) [N]."""
        return self._system.force

    @property
    def torques(self) -> np.ndarray:
        """Total torques of the last evaluation (n, 3) [N m]."""
        return self._system.torque

    @property
    def radii(self) -> np.ndarray:
        """Radii (n,) [m]."""
        return self._system.radius

    @property
    def masses(self) -> np.ndarray:
        """Masses (n,) [kg] (wall grains: nominal, they move as if infinitely heavy)."""
        return self._system.mass

    @property
    def charges(self) -> np.ndarray:
        """Charges (n,) [C]."""
        return self._system.charge

    @property
    def ids(self) -> np.ndarray:
        """Stable ids (n,)."""
        return self._system.id

    @property
    def kinds(self) -> np.ndarray:
        """0 free grain, 1 bottom-wall grain, 2 top-wall grain (n,)."""
        return self._system.kind

    @property
    def free(self) -> np.ndarray:
        """Boolean mask of free grains (n,)."""
        return self.kinds == KIND_FREE

    @property
    def box(self) -> tuple[float, float]:
        """Periodic lengths (L_x, L_y) [m]."""
        lx, ly, _ = self._system.box_lengths
        return lx, ly

    @property
    def wall_z(self) -> np.ndarray:
        """Centre planes of the bottom and top wall grains (2,) [m]; Lees–Edwards: the virtual
        planes [−R̄, L_z + R̄], whose inner tangent planes are the cell faces z = 0 and L_z."""
        if self.lees_edwards:
            rbar = self.config.particles.radius_mean
            return np.array([-rbar, self._system.box_lengths[2] + rbar])
        return self._system.wall_z

    @property
    def effective_height(self) -> float:
        """H_eff = z_top − z_bot − 2R̄ between the inner tangent planes [m]."""
        z = self.wall_z
        return float(z[1] - z[0] - 2.0 * self.config.particles.radius_mean)

    @property
    def solid_fraction(self) -> float:
        """φ = Σ V_i / (A H_eff) of the free grains (2D: Σ π R_i² / (L_x H_eff)) [1]."""
        r = self.radii[self.free]
        return float(np.sum(self.config.grain_measure(r)) / (self.config.cross_section * self.effective_height))

    def contacts(self) -> tuple[np.ndarray, np.ndarray]:
        """Pairs in contact: ids (k, 2) and their largest overlap δ_max (k,) [m]."""
        return self._system.contacts()

    def mean_speed(self) -> float:
        """⟨|v|⟩ of the free grains [m/s]."""
        return self._system.mean_speed()

    def kinetic_energy_z(self) -> float:
        """T = Σ ½ m v_z² over free grains [J]."""
        return self._system.kinetic_energy_z()

    def max_overlap(self) -> float:
        """Largest overlap of any pair [m]."""
        return self._system.max_overlap()

    def contact_count(self) -> int:
        """Number of pairs in contact."""
        return self._system.contact_count()

    def timers(self) -> dict[str, float]:
        """Seconds per stage since the last :meth:`reset_timers`."""
        return dict(self._system.timers())

    def reset_timers(self) -> None:
        self._system.reset_timers()

    # -- driving ------------------------------------------------------------------------------------
    def step(self, n: int = 1) -> None:
        """Advance ``n`` steps."""
        if n < 0:
            raise ValueError(f"n = {n} is not allowed: the number of steps must be >= 0")
        self._system.step(int(n))

    def sort_particles(self) -> None:
        """Reorder the particles by neighbor cell now, for memory locality (a run does this every
        ``integrator.sort_interval`` steps from 10 000 particles on). The per-particle arrays
        change order; :attr:`ids` goes with them, and :func:`chargedem.observables.frame` and
        the files written are in id order whatever the order here."""
        self._system.sort_particles()

    def run_for(self, duration: float, chunk: int = 1000, progress: Optional[ProgressFn] = None, phase: str = "run") -> None:
        """Advance by ``duration`` [s] (rounded to whole steps)."""
        total = int(round(duration / self.dt))
        done = 0
        while done < total:
            k = min(chunk, total - done)
            self.step(k)
            done += k
            if progress:
                progress(phase, done * self.dt, total * self.dt)

    def set_gravity(self, g: tuple[float, float, float]) -> None:
        """Gravity on free grains (3,) [m/s²]."""
        self._gravity = [float(x) for x in g]
        self._system.set_gravity(self._gravity)

    def set_drag_time(self, tau: Optional[float]) -> None:
        """Preparation drag F = −m v/τ [s]; ``None`` switches it off."""
        self._drag_time = tau
        self._system.set_drag_time(tau)

    def set_wall_velocity(self, wall: int, v: tuple[float, float, float]) -> None:
        """Prescribed velocity (3,) [m/s] of wall 0 (bottom) or 1 (top)."""
        self._system.set_wall_velocity(int(wall), [float(x) for x in v])

    def set_external_force(self, f: np.ndarray) -> None:
        """Constant external force per particle (n, 3) [N]."""
        self._system.set_external_force(np.ascontiguousarray(f, dtype=float))

    # -- electrostatics ---------------------------------------------------------------------------------
    def assign_charges(self, charges: np.ndarray) -> Optional[dict]:
        """Set the charges (n,) [C] (wall grains must be 0) and, if ``electrostatics.enabled``,
        switch Coulomb forces on, tuned to ``electrostatics.accuracy``. Returns what the tuner
        chose (see :meth:`electrostatics_info`), or None when electrostatics is disabled.
        """
        q = np.ascontiguousarray(charges, dtype=float)
        if q.shape != (self._system.n,):
            raise ValueError(f"charges have shape {q.shape}, expected ({self._system.n},)")
        if not np.all(np.isfinite(q)):
            raise ValueError("charges must be finite")
        if np.any(q[~self.free] != 0.0):
            raise ValueError("wall grains are neutral: charges of wall grains must be 0")
        self._system.set_charges(q.tolist())
        es = self.config.electrostatics
        if not es.enabled or not np.any(q != 0.0):
            self._system.disable_coulomb()
            return None
        threshold = es.displacement_threshold if es.update == "adaptive" else None
        return dict(self._system.enable_coulomb(self.config.coulomb_method, es.accuracy, es.update, threshold, es.mesh_precision))

    def electrostatics_info(self) -> dict:
        """The Coulomb term in use: method, α [1/m], r_cut [m], mesh, order, L_z [m],
        evaluations, builds of the real-space pair list (``pair_list_builds``, 0 for other
        solvers), and the tuner's predicted error (``enabled`` False when off). ``energy``
        [J] is that of the last evaluation, NaN where it computed forces only (P3M in a run);
        :meth:`electrostatic_energies` gives fresh energies."""
        return dict(self._system.coulomb_info())

    def electrostatic_energies(self) -> dict[str, float]:
        """Energies of the current configuration [J]: ``E_MI`` (pair sum, minimum image in x,
        y; the paper's E), ``E_dir`` (pair sum, no images) and ``E_2D`` (the 2D-periodic
        energy up to a constant; only differences are meaningful)."""
        e_mi, e_dir, e_2d = self._system.coulomb_energies()
        return {"E_MI": e_mi, "E_dir": e_dir, "E_2D": e_2d}

    def coulomb_staleness(self) -> float:
        """rms |F_cached − F_fresh| / rms |F_fresh| of the Coulomb forces right now [1]."""
        fresh, cached = self._system.coulomb_staleness()
        return float(np.sqrt(np.mean(np.sum((fresh - cached) ** 2, axis=1)) / np.mean(np.sum(fresh**2, axis=1))))

    # -- protocol ---------------------------------------------------------------------------------------
    def prepare(self, phi: Optional[float] = None, progress: Optional[ProgressFn] = None) -> None:
        """Settle under g_prep with drag, compress to solid fraction ``phi``, hold (physics.md §6.1–6.3).

        ``phi`` defaults to ``config.preparation.phi``. Raises ``RuntimeError`` if settling does
        not finish within ``preparation.settle_max_time``.
        """
        prep = self.config.preparation
        target = prep.phi if phi is None else phi
        limit = 0.64 if self.config.dimension == 3 else 0.9
        if not (0.0 < target < limit):
            raise ConfigError(f"phi = {target} is not allowed: the solid fraction must lie in (0, {limit}) in {self.config.dimension}D")
        if not self.lees_edwards:
            self.settle(progress=progress)
        self.compress(target, progress=progress)
        self.set_drag_time(prep.drag_time)
        self.run_for(prep.hold_time, progress=progress, phase="hold")
        self.set_drag_time(None)
        self.phase = "prepared"

    def settle(self, progress: Optional[ProgressFn] = None, chunk: int = 200) -> None:
        """Fall under g_prep with drag until the mean speed, having risen, drops below the threshold."""
        prep = self.config.preparation
        self.set_gravity((0.0, 0.0, -prep.g_prep))
        self.set_drag_time(prep.drag_time)
        t0 = self.time
        moved = prep.g_prep == 0.0
        while True:
            self.step(chunk)
            speed = self.mean_speed()
            moved = moved or speed > prep.settle_speed
            if progress:
                progress("settle", self.time - t0, prep.settle_max_time)
            if moved and speed < prep.settle_speed:
                break
            if self.time - t0 > prep.settle_max_time:
                raise RuntimeError(
                    f"settling did not finish: mean speed {speed:.3e} m/s is still above preparation.settle_speed = "
                    f"{prep.settle_speed:.3e} m/s after preparation.settle_max_time = {prep.settle_max_time} s"
                )
        self.set_gravity((0.0, 0.0, 0.0))
        self.phase = "settled"

    def compress(self, phi: float, progress: Optional[ProgressFn] = None, chunk: int = 500) -> None:
        """Lower the top wall at ``preparation.compress_speed`` (with drag) until φ is reached.

        The speed is adjusted by less than one step's travel so that the wall lands exactly on
        H_eff = ΣV/(φA).
        """
        prep = self.config.preparation
        measure = float(np.sum(self.config.grain_measure(self.radii[self.free])))
        target_height = measure / (phi * self.config.cross_section)
        travel = self.effective_height - target_height
        self.set_drag_time(prep.drag_time)
        if travel <= 0:
            raise ConfigError(
                f"phi = {phi} is not allowed: it is below the current solid fraction {self.solid_fraction:.4f}; compression only lowers the wall"
            )
        steps = max(1, math.ceil(travel / (prep.compress_speed * self.dt)))
        speed = travel / (steps * self.dt)
        if self.lees_edwards:
            self._compress_periodic(target_height, steps, progress)
            return
        self.set_wall_velocity(1, (0.0, 0.0, -speed))
        done = 0
        while done < steps:
            k = min(chunk, steps - done)
            self.step(k)
            done += k
            if progress:
                progress("compress", done, steps)
        self.set_wall_velocity(1, (0.0, 0.0, 0.0))
        self.phase = "compressed"

    def _compress_periodic(self, target_height: float, steps: int, progress: Optional[ProgressFn], chunk: int = 100) -> None:
        """Lees–Edwards: scale z and L_z from the current height to ``target_height`` [m] linearly
        in time over ``steps`` steps, one affine rescale per ``chunk`` steps (module docs)."""
        h0 = self.effective_height
        done = 0
        while done < steps:
            k = min(chunk, steps - done)
            self.step(k)
            done += k
            pos, vel = self._wrapped()
            lz_old = self.effective_height
            lz_new = h0 + (target_height - h0) * done / steps if done < steps else target_height
            pos[:, 2] *= lz_new / lz_old
            self._le_rebuild(pos, vel, lz_new, 0.0)
            if progress:
                progress("compress", done, steps)
        self.phase = "compressed"

    def start_shear(self, v_s: Optional[float] = None) -> None:
        """Move the walls along ±x at v_w = v_s·2R̄/s (top +x, bottom −x); gravity and drag off.
        Lees–Edwards: shear the images at γ̇ = 2 v_w/L_z from Δ = 0, adding u_x = γ̇ (z − L_z/2)."""
        v = self.config.shear.v_s if v_s is None else v_s
        vw = v * 2.0 * self.config.particles.radius_mean
        self.set_gravity((0.0, 0.0, 0.0))
        self.set_drag_time(None)
        if self.lees_edwards:
            if self._system.coulomb_info().get("enabled"):
                raise RuntimeError("start_shear of the Lees–Edwards control rebuilds the system: assign charges after it")
            pos, vel = self._wrapped()
            lz = self.effective_height
            rate = 2.0 * vw / lz
            vel = vel.copy()
            vel[:, 0] += rate * (pos[:, 2] - 0.5 * lz)
            self._le_rebuild(pos, vel, lz, rate)
            self.phase = "shear"
            return
        self.set_wall_velocity(0, (-vw, 0.0, 0.0))
        self.set_wall_velocity(1, (vw, 0.0, 0.0))
        self.phase = "shear"

    def velocity_profile(self, n_slices: int = 10) -> tuple[np.ndarray, np.ndarray]:
        """Mean u_x of free grains in ``n_slices`` equal slices between the inner tangent planes.

        Returns slice centres (n_slices,) [m] and u_x (n_slices,) [m/s] (NaN for an empty slice).
        """
        from chargedem.analysis.profiles import velocity_profile

        rbar = self.config.particles.radius_mean
        free = self.free
        prof = velocity_profile(self.positions[free, 2], self.velocities[free, 0], self.wall_z[0] + rbar, self.wall_z[1] - rbar, n_slices)
        return prof.centres, prof.u_x

    # -- checkpoints ----------------------------------------------------------------------------------------
    def save_checkpoint(self, path: str | Path) -> Path:
        """Write everything needed for a bit-identical continuation to an HDF5 file, atomically."""
        import h5py

        from chargedem.io import atomic_path

        path = Path(path)
        snap = self._system.snapshot()
        with atomic_path(path) as tmp:
            with h5py.File(tmp, "w") as f:
                f.attrs["format"] = CHECKPOINT_FORMAT
                f.attrs["format_version"] = CHECKPOINT_VERSION
                f.attrs["chargedem_version"] = _core.__version__
                f.attrs["config_toml"] = self.config.to_toml()
                f.attrs["phase"] = self.phase
                f.attrs["time"] = snap["time"]
                f.attrs["step"] = snap["step"]
                f.attrs["gravity"] = np.asarray(self._gravity, dtype=float)
                f.attrs["drag_time"] = np.nan if self._drag_time is None else self._drag_time
                g = f.create_group("particles")
                for key, value in snap["particles"].items():
                    g.create_dataset(key, data=value)
                d = f.create_group("domain")
                dom = snap["domain"]
                d.attrs["lx"] = dom["lx"]
                d.attrs["ly"] = dom["ly"]
                d.attrs["lz"] = np.nan if dom["lz"] is None else dom["lz"]
                d.create_dataset("wall_z", data=dom["wall_z"])
                d.create_dataset("wall_velocity", data=dom["wall_velocity"])
                le = dom.get("lees_edwards")
                d.attrs["lees_edwards_rate"] = np.nan if le is None else le["rate"]
                d.attrs["lees_edwards_offset"] = np.nan if le is None else le["offset"]
                f.attrs["reference_offset"] = snap.get("reference_offset", 0.0)
                for key in ("reference", "contact_ids", "contact_delta_max", "contact_xi"):
                    f.create_dataset(key, data=snap[key])
                if "coulomb" in snap:
                    c = f.create_group("coulomb")
                    for key, value in snap["coulomb"].items():
                        if isinstance(value, np.ndarray):
                            c.create_dataset(key, data=value)
                        else:
                            c.attrs[key] = np.nan if value is None else value
        return path

    @classmethod
    def load_checkpoint(cls, path: str | Path, *, threads: Optional[int] = None) -> "Simulation":
        """Continue from a checkpoint written by :meth:`save_checkpoint`.

        Raises :class:`CheckpointError` naming the file and the problem if it is missing,
        truncated, corrupt or of another format version.
        """
        import h5py

        path = Path(path)
        if not path.is_file():
            raise CheckpointError(f"checkpoint {path} does not exist")
        try:
            f = h5py.File(path, "r")
        except OSError as e:
            raise CheckpointError(f"checkpoint {path} is corrupt or truncated (HDF5 could not open it: {e})") from None
        try:
            with f:
                fmt = f.attrs.get("format")
                if fmt != CHECKPOINT_FORMAT:
                    raise CheckpointError(f"checkpoint {path} is not a chargedem checkpoint (format attribute {fmt!r})")
                version = int(f.attrs.get("format_version", -1))
                if version != CHECKPOINT_VERSION:
                    raise CheckpointError(f"checkpoint {path} has format version {version}; this chargedem reads version {CHECKPOINT_VERSION}")
                config = Config.from_toml_string(str(f.attrs["config_toml"]), source=f"{path}:config_toml")
                particles = {key: f["particles"][key][()] for key in f["particles"]}
                dom = f["domain"]
                lz = float(dom.attrs["lz"])
                domain = {
                    "lx": float(dom.attrs["lx"]),
                    "ly": float(dom.attrs["ly"]),
                    "lz": None if math.isnan(lz) else lz,
                    "wall_z": dom["wall_z"][()],
                    "wall_velocity": dom["wall_velocity"][()],
                }
                rate = float(dom.attrs.get("lees_edwards_rate", np.nan))
                if not math.isnan(rate):
                    domain["lees_edwards"] = {"rate": rate, "offset": float(dom.attrs["lees_edwards_offset"])}
                snap = {
                    "particles": particles,
                    "domain": domain,
                    "time": float(f.attrs["time"]),
                    "step": int(f.attrs["step"]),
                    "reference_offset": float(f.attrs.get("reference_offset", 0.0)),
                    **{key: f[key][()] for key in ("reference", "contact_ids", "contact_delta_max", "contact_xi")},
                }
                if "coulomb" in f:
                    c = f["coulomb"]
                    coulomb = {key: c[key][()] for key in c}
                    for key, value in c.attrs.items():
                        coulomb[key] = value.decode() if isinstance(value, bytes) else value
                    coulomb["method"] = str(coulomb["method"])
                    for key in ("threshold", "threshold_z", "mean_field_width"):
                        if key in coulomb:
                            coulomb[key] = None if np.isnan(coulomb[key]) else float(coulomb[key])
                    for key in ("order", "evaluations", "steps", "max_interval", "previous_step", "last_step", "interval", "extrapolation_order", "older_step"):
                        if key in coulomb:
                            coulomb[key] = int(coulomb[key])
                    for key in ("alpha", "r_cut", "lz", "energy"):
                        coulomb[key] = float(coulomb[key])
                    snap["coulomb"] = coulomb
                gravity = [float(x) for x in f.attrs["gravity"]]
                drag = float(f.attrs["drag_time"])
                phase = str(f.attrs["phase"])
        except CheckpointError:
            raise
        except (KeyError, OSError, ValueError, TypeError) as e:
            raise CheckpointError(f"checkpoint {path} is corrupt or incomplete: {e}") from None
        if threads is not None:
            config = config.with_updates(**{"integrator.threads": threads})
        params = config.core_params()
        params["gravity"] = gravity
        params["drag_time"] = None if math.isnan(drag) else drag
        try:
            system = _core.System.restore(snap, params)
        except (ValueError, KeyError, TypeError) as e:
            raise CheckpointError(f"checkpoint {path} is inconsistent: {e}") from None
        sim = cls(config, _system=system)
        sim._gravity = gravity
        sim._drag_time = params["drag_time"]
        sim.phase = phase
        return sim


def _lees_edwards_insertion(p: dict, d: dict, rbar: float) -> tuple[dict, dict]:
    """The free grains of a walled insertion in a periodic box: heights above the bottom wall's
    inner tangent plane, L_z = the walled insertion height (no overlaps across z: a grain's
    centre is at least its radius from either plane), Lees–Edwards images at rest (γ̇ = 0)."""
    free = np.asarray(p["kind"]) == KIND_FREE
    q = {}
    for key, value in p.items():
        a = np.asarray(value)
        q[key] = a[free] if a.ndim >= 1 and a.shape[0] == free.shape[0] else value
    z_lo = float(d["wall_z"][0]) + rbar
    lz = float(d["wall_z"][1]) - rbar - z_lo
    pos = np.array(q["position"], dtype=float)
    pos[:, 2] -= z_lo
    q["position"] = pos
    dom = {"lx": d["lx"], "ly": d["ly"], "lz": lz, "wall_z": [0.0, lz], "wall_velocity": np.zeros((2, 3)), "lees_edwards": {"rate": 0.0, "offset": 0.0}}
    return q, dom
