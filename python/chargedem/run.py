"""One sheared charged bed, end to end: ``chargedem run``.

The protocol (physics.md §6): build and prepare the bed (insertion, settling under g_prep with
drag, compression to φ, hold), shear the neutral bed until the steady-state test of §6.4 passes
(or fail loudly at ``protocol.max_shear_time``), give every free grain the strong or weak charge,
set t = 0 and run the production phase, sampling every observable of §7 on a schedule.

Run directory
-------------
``config.toml``
    The resolved config: every default and every automatic value filled in, headed by the
    chargedem version and the seed. ``chargedem run DIR/config.toml`` repeats the run bit for bit.
``timeseries.h5``
    Tables ``production`` (one row per sample), ``preshear`` (one row per steady-state window),
    ``diffusion`` (one row per MSD block) and the slice edges ``slice_edges``; every column has
    ``units`` and ``description`` attributes. Replaced atomically after every write, so it can be
    read while the run goes on (:func:`chargedem.output.read_timeseries`).
``trajectory.gsd``
    Production frames every ``output.trajectory_interval`` (types weak, strong, wall).
``checkpoint.h5``
    The simulation checkpoint plus the pipeline's state (group ``pipeline``), written atomically
    every ``output.checkpoint_interval`` of simulated time, on SIGINT or SIGTERM, and at the end.
``figures/``
    See :mod:`chargedem.figures`.
``summary.json``
    Steady-state means (S_∞ as ΔS, E_MI/E_ini, T_z, D_z, ...), written last: its presence marks
    a finished run.

Resume. ``chargedem run --resume DIR`` loads the checkpoint, drops the rows and frames written
after it, and goes on; the result is bit-identical to an uninterrupted run because every event
sits at a fixed step, stepping does not depend on how steps are chunked, and the shuffles of S_shuf
are seeded from (seed, sample index).
"""

from __future__ import annotations

import dataclasses
import json
import math
import shutil
import signal
import time as _time
from pathlib import Path
from typing import Any, Callable, Optional

import numpy as np

from chargedem import observables as obs
from chargedem.config import Config, ConfigError
from chargedem.io import atomic_path, atomic_write_text
from chargedem.output import TYPE_WALL, OutputError, TimeSeries, Trajectory, read_timeseries
from chargedem.simulation import SOLVER_KEYS, CheckpointError, Simulation

CONFIG_FILE = "config.toml"
TIMESERIES_FILE = "timeseries.h5"
TRAJECTORY_FILE = "trajectory.gsd"
CHECKPOINT_FILE = "checkpoint.h5"
SUMMARY_FILE = "summary.json"
FIGURES_DIR = "figures"
RUN_FILES = (CONFIG_FILE, TIMESERIES_FILE, TRAJECTORY_FILE, CHECKPOINT_FILE, SUMMARY_FILE, FIGURES_DIR)
PIPELINE_VERSION = 1


class RunError(RuntimeError):
    """The run cannot start, continue or finish; the message is one line and says what to do."""


class SteadyStateError(RunError):
    """The pre-shear did not reach the steady state of physics.md §6.4 within the cap."""


class _Stop(Exception):
    """Raised between chunks when a stop was requested (SIGINT); a checkpoint is written."""


class _Abort(Exception):
    """Test hook: leave without a checkpoint, as a SIGKILL would."""


# -- resolving the config -----------------------------------------------------------------------------
def _nominal_height(cfg: Config) -> float:
    """H_eff = ΣV/(φA) from the config alone (mean of R³ for normal radii), for the automatic choices."""
    p = cfg.particles
    # Means of R³ and R² for normal radii (the ±3σ truncation changes them by < 1e-4).
    moment = 1.0 + 3.0 * p.radius_rel_sd**2 if cfg.dimension == 3 else 1.0 + p.radius_rel_sd**2
    measure = p.n * cfg.grain_measure(p.radius_mean) * moment
    return measure / (cfg.preparation.phi * cfg.cross_section)


def shear_rate(cfg: Config) -> float:
    """γ̇ = 2v_w/H_eff [1/s] from the nominal H_eff."""
    return 2.0 * cfg.wall_speed / _nominal_height(cfg)


def _round_steps(value: float, dt: float) -> float:
    return max(1, round(value / dt)) * dt


def resolve(cfg: Config) -> Config:
    """Fill every automatic value of [protocol] and [observables]; check the run can be scheduled.

    Raises :class:`ConfigError` (one line) for a config the pipeline cannot run.
    """
    dt = cfg.integrator.dt
    if cfg.shear.v_s <= 0:
        raise ConfigError("config: shear.v_s = 0 is not allowed for a run: the protocol shears the bed to a steady state (use v_s > 0)")
    rate = shear_rate(cfg)
    pr, ob = cfg.protocol, cfg.observables
    scale = 10.0 / cfg.shear.v_s
    updates: dict[str, Any] = {}
    probe = _round_steps(pr.steady_probe_interval, dt)
    if pr.steady_window is None:
        updates["protocol.steady_window"] = math.ceil(max(1.0, 2.0 / rate) / probe - 1e-9) * probe
    if pr.max_shear_time is None:
        updates["protocol.max_shear_time"] = max(60.0, 10.0 * pr.min_strain / rate)
    if pr.average_from is None:
        updates["protocol.average_from"] = 0.6 * pr.production_time
    msd_dt = ob.msd_interval if ob.msd_interval is not None else _round_steps(min(0.1 * scale, ob.interval), dt)
    if ob.msd_interval is None:
        updates["observables.msd_interval"] = msd_dt
    if ob.msd_block is None:
        # The MSD of z reaches 0.05 (2R̄)² only after lags of 10-25 s at v_s = 10 (N = 1000, neutral
        # bed, measured), so blocks must be long enough for lags of tens of seconds.
        block = min(pr.production_time, 100.0 * max(1.0, scale))
        updates["observables.msd_block"] = max(2, math.floor(block / msd_dt + 1e-9)) * msd_dt
    if ob.r_cut is None:
        updates["observables.r_cut"] = 3.0 * cfg.particles.radius_mean
    out = cfg.with_updates(**updates) if updates else cfg
    schedule(out)  # raises ConfigError if the intervals do not fit together
    return out


@dataclasses.dataclass(frozen=True)
class Schedule:
    """Every interval of a run in whole steps."""

    probe: int
    window: int
    max_shear: int
    min_strain_steps: int
    checkpoint: int
    sample: int
    trajectory: int
    production: int
    msd: int
    block: int
    origin_stride: int
    n_lags: int


def _steps(value: float, dt: float, name: str) -> int:
    k = round(value / dt)
    if k < 1 or abs(k * dt - value) > 1e-6 * dt:
        raise ConfigError(f"config: {name} = {value!r} s is not allowed: it must be a whole number (>= 1) of time steps (integrator.dt = {dt!r} s)")
    return int(k)


def _multiple(a: int, b: int, name_a: str, name_b: str, value_a: float, value_b: float) -> None:
    if a % b != 0:
        raise ConfigError(f"config: {name_a} = {value_a!r} s is not allowed: it must be a whole multiple of {name_b} = {value_b!r} s")


def schedule(cfg: Config) -> Schedule:
    """The :class:`Schedule` of a resolved config; :class:`ConfigError` if intervals do not fit."""
    dt = cfg.integrator.dt
    pr, ob, out = cfg.protocol, cfg.observables, cfg.output
    if pr.steady_window is None or pr.max_shear_time is None or ob.msd_interval is None or ob.msd_block is None:
        raise ConfigError("config: resolve() the config first")
    probe = _steps(pr.steady_probe_interval, dt, "protocol.steady_probe_interval")
    window = _steps(pr.steady_window, dt, "protocol.steady_window")
    _multiple(window, probe, "protocol.steady_window", "protocol.steady_probe_interval", pr.steady_window, pr.steady_probe_interval)
    sample = _steps(ob.interval, dt, "observables.interval")
    production = _steps(pr.production_time, dt, "protocol.production_time")
    _multiple(production, sample, "protocol.production_time", "observables.interval", pr.production_time, ob.interval)
    trajectory = _steps(out.trajectory_interval, dt, "output.trajectory_interval")
    _multiple(trajectory, sample, "output.trajectory_interval", "observables.interval", out.trajectory_interval, ob.interval)
    checkpoint = _steps(out.checkpoint_interval, dt, "output.checkpoint_interval")
    _multiple(checkpoint, sample, "output.checkpoint_interval", "observables.interval", out.checkpoint_interval, ob.interval)
    msd = _steps(ob.msd_interval, dt, "observables.msd_interval")
    block = _steps(ob.msd_block, dt, "observables.msd_block")
    _multiple(block, msd, "observables.msd_block", "observables.msd_interval", ob.msd_block, ob.msd_interval)
    if block > production:
        raise ConfigError(f"config: observables.msd_block = {ob.msd_block!r} s is not allowed: it must not exceed protocol.production_time = {pr.production_time!r} s")
    frames = block // msd
    if frames < 2:
        raise ConfigError(f"config: observables.msd_block = {ob.msd_block!r} s is not allowed: it must hold at least 2 msd_interval = {ob.msd_interval!r} s")
    if not ob.msd_lower < ob.msd_upper:
        raise ConfigError(f"config: observables.msd_lower = {ob.msd_lower!r} must be < observables.msd_upper = {ob.msd_upper!r}")
    if pr.average_from is not None and pr.average_from > pr.production_time:
        raise ConfigError(f"config: protocol.average_from = {pr.average_from!r} s is not allowed: it must not exceed protocol.production_time = {pr.production_time!r} s")
    rate = shear_rate(cfg)
    return Schedule(
        probe=probe,
        window=window,
        max_shear=int(math.ceil(pr.max_shear_time / dt)),
        min_strain_steps=int(math.ceil(pr.min_strain / rate / dt - 1e-9)),
        checkpoint=checkpoint,
        sample=sample,
        trajectory=trajectory,
        production=production,
        msd=msd,
        block=block,
        origin_stride=max(1, round(ob.msd_origin_interval / ob.msd_interval)),
        n_lags=max(1, frames // 2),
    )


def config_header(cfg: Config, preset: Optional[str] = None, overrides: Optional[list[str]] = None) -> str:
    from chargedem import __version__

    lines = [
        "# chargedem run configuration, resolved: every default and automatic value filled in.",
        f"# chargedem {__version__}; seed {cfg.seed}" + (f"; preset {preset}" if preset else "") + (f" with --set {' '.join(overrides)}" if overrides else ""),
        "# Repeat the run bit for bit: chargedem run config.toml --out OTHER_DIR",
        "# Absent optional keys (contact.gamma_t, contact.k_tangential, integrator.skin) take their documented automatic values.",
        "",
    ]
    return "\n".join(lines)


# -- pipeline state -------------------------------------------------------------------------------------
@dataclasses.dataclass
class PipelineState:
    """What the driver needs, besides the simulation, to continue exactly (stored in the checkpoint)."""

    stage: str = "preshear"  # preshear | production | done
    shear_start_step: int = 0
    windows_done: int = 0
    acc_u_sum: Optional[np.ndarray] = None
    acc_u_count: Optional[np.ndarray] = None
    acc_T_sum: float = 0.0
    acc_probes: int = 0
    prev_u: Optional[np.ndarray] = None
    prev_T: float = float("nan")
    agree_run: int = 0
    last_checkpoint_step: int = 0
    charge_step: int = -1
    labels: Optional[np.ndarray] = None
    e_ini: Optional[dict] = None
    msd_steps: list = dataclasses.field(default_factory=list)
    msd_z: list = dataclasses.field(default_factory=list)
    wall_seconds: float = 0.0

    def write(self, group) -> None:
        group.attrs["pipeline_version"] = PIPELINE_VERSION
        for key in ("stage", "shear_start_step", "windows_done", "acc_T_sum", "acc_probes", "prev_T", "agree_run", "last_checkpoint_step", "charge_step", "wall_seconds"):
            group.attrs[key] = getattr(self, key)
        group.attrs["e_ini"] = json.dumps(self.e_ini) if self.e_ini is not None else ""
        for key in ("acc_u_sum", "acc_u_count", "prev_u", "labels"):
            value = getattr(self, key)
            if value is not None:
                group.create_dataset(key, data=value)
        group.create_dataset("msd_steps", data=np.asarray(self.msd_steps, dtype=np.int64))
        n_free = len(self.labels) if self.labels is not None else 0
        group.create_dataset("msd_z", data=np.asarray(self.msd_z, dtype=float).reshape(len(self.msd_z), n_free if self.msd_z else 0))

    @classmethod
    def read(cls, group) -> "PipelineState":
        if int(group.attrs.get("pipeline_version", -1)) != PIPELINE_VERSION:
            raise CheckpointError(f"pipeline state of version {group.attrs.get('pipeline_version')!r}; this chargedem reads version {PIPELINE_VERSION}")
        st = cls()
        for key in ("shear_start_step", "windows_done", "acc_probes", "agree_run", "last_checkpoint_step", "charge_step"):
            setattr(st, key, int(group.attrs[key]))
        for key in ("acc_T_sum", "prev_T", "wall_seconds"):
            setattr(st, key, float(group.attrs[key]))
        st.stage = str(group.attrs["stage"])
        e = str(group.attrs["e_ini"])
        st.e_ini = json.loads(e) if e else None
        for key in ("acc_u_sum", "acc_u_count", "prev_u", "labels"):
            if key in group:
                setattr(st, key, group[key][()])
        st.msd_steps = [int(s) for s in group["msd_steps"][()]]
        st.msd_z = list(group["msd_z"][()])
        return st


def write_checkpoint(path: Path, sim: Simulation, state: PipelineState) -> None:
    """The simulation checkpoint plus group ``pipeline``, in one file replaced atomically."""
    import h5py

    with atomic_path(path) as tmp:
        sim.save_checkpoint(tmp)
        with h5py.File(tmp, "a") as f:
            state.write(f.create_group("pipeline"))
    path.chmod(0o644)


def read_checkpoint(path: Path) -> tuple[Simulation, PipelineState]:
    """Load both parts of a run checkpoint; :class:`CheckpointError` names the file and the problem."""
    import h5py

    sim = Simulation.load_checkpoint(path)
    try:
        with h5py.File(path, "r") as f:
            if "pipeline" not in f:
                raise CheckpointError(f"checkpoint {path} has no pipeline state (it was not written by chargedem run)")
            state = PipelineState.read(f["pipeline"])
    except CheckpointError as e:
        raise CheckpointError(str(e) if str(path) in str(e) else f"checkpoint {path}: {e}") from None
    except (KeyError, OSError, ValueError, TypeError) as e:
        raise CheckpointError(f"checkpoint {path} is corrupt or incomplete: {e}") from None
    return sim, state


# -- progress --------------------------------------------------------------------------------------------
class Reporter:
    """Progress on the terminal (rich): phase, simulated time, steps/s, time left, S and ΔS."""

    def __init__(self, quiet: bool = False):
        from rich.console import Console

        self.quiet = quiet
        self.console = Console(quiet=quiet, stderr=True)
        self._progress = None
        self._task = None
        self._phase = ""
        self._t_wall = _time.perf_counter()
        self._step0 = 0
        self.rate = float("nan")
        self._last_line = _time.perf_counter()
        self.line_interval = 30.0  # [s] of wall time between plain progress lines when not on a terminal

    def __enter__(self) -> "Reporter":
        from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

        if not self.quiet and self.console.is_terminal:
            self._progress = Progress(TextColumn("[bold]{task.description:<10}"), BarColumn(bar_width=12), TextColumn("{task.fields[info]}"),
                                      TimeElapsedColumn(), console=self.console, transient=False)
            self._progress.__enter__()
        return self

    def __exit__(self, *exc) -> None:
        if self._progress is not None:
            self._progress.__exit__(*exc)

    def log(self, message: str) -> None:
        self.console.print(message, highlight=False)

    def phase(self, name: str, total: Optional[float], step: int) -> None:
        self._phase = name
        self._t_wall = _time.perf_counter()
        self._step0 = step
        self.rate = float("nan")
        if self._progress is not None:
            self._task = self._progress.add_task(name, total=total if total else None, info="")

    def update(self, done: float, total: Optional[float], step: int, info: str = "", remaining_steps: Optional[int] = None) -> None:
        elapsed = _time.perf_counter() - self._t_wall
        if elapsed > 0 and step > self._step0:
            self.rate = (step - self._step0) / elapsed
        if self.quiet:
            return
        parts = []
        if total:
            parts.append(f"t = {done:.4g}/{total:.4g} s")
        else:
            parts.append(f"t = {done:.4g} s")
        if math.isfinite(self.rate):
            parts.append(f"{self.rate:,.0f} steps/s")
            if remaining_steps is not None and self.rate > 0:
                parts.append(f"left {_fmt_duration(remaining_steps / self.rate)}")
        if info:
            parts.append(info)
        if self.console.is_terminal:
            if self._progress is not None and self._task is not None:
                self._progress.update(self._task, completed=done, total=total if total else None, info="  ".join(parts))
        elif _time.perf_counter() - self._last_line >= self.line_interval:
            # Not a terminal (a log file, a batch job): a plain line now and then instead of a live bar.
            self._last_line = _time.perf_counter()
            self.log(f"{self._phase}: " + "  ".join(parts))


def _fmt_duration(seconds: float) -> str:
    seconds = int(round(seconds))
    h, rem = divmod(seconds, 3600)
    m, s = divmod(rem, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"


# -- the run directory -------------------------------------------------------------------------------------
def directory_state(out: Path) -> str:
    """``absent``, ``empty`` (nothing of a run), ``unfinished`` or ``finished``."""
    if not out.exists():
        return "absent"
    if (out / SUMMARY_FILE).exists():
        return "finished"
    if any((out / name).exists() for name in RUN_FILES):
        return "unfinished"
    return "empty"


def _clear_run_files(out: Path) -> None:
    """Remove the files of a run (and only those) from ``out``."""
    for name in RUN_FILES:
        p = out / name
        if p.is_dir():
            shutil.rmtree(p)
        elif p.exists():
            p.unlink()
        for tmp in out.glob(f".{name}.*.tmp"):
            tmp.unlink()


# -- the driver ------------------------------------------------------------------------------------------------
class Run:
    """Drives one run in ``out``; use :func:`run` and :func:`resume`."""

    chunk = 2000

    def __init__(self, cfg: Config, out: Path, reporter: Reporter, *, preset: Optional[str] = None, abort_after_sample: Optional[int] = None,
                 overrides: Optional[list[str]] = None):
        self.cfg = cfg
        self.overrides = overrides
        self.out = out
        self.rep = reporter
        self.preset = preset
        self.sched = schedule(cfg)
        self.n_slices = cfg.observables.n_slices
        self.sim: Optional[Simulation] = None
        self.state = PipelineState()
        self.ts = TimeSeries(out / TIMESERIES_FILE, self._tables(), attrs={})
        self.traj = Trajectory(out / TRAJECTORY_FILE)
        self.geom: Optional[obs.Geometry] = None
        self.stop_requested = False
        self.abort_after_sample = abort_after_sample
        self._wall0 = _time.perf_counter()
        self._wall_before = 0.0

    def _tables(self) -> dict:
        return {
            "production": obs.production_columns(self.n_slices),
            "preshear": obs.preshear_columns(self.n_slices),
            "diffusion": obs.diffusion_columns(self.sched.n_lags),
        }

    def _set_attrs(self) -> None:
        from chargedem import __version__

        self.ts.attrs.update(
            chargedem_version=__version__,
            config_toml=self.cfg.to_toml(),
            seed=self.cfg.seed,
            wall_speed=self.cfg.wall_speed,
            dt=self.cfg.integrator.dt,
        )
        g = self.geom
        self.ts.set_static("slice_edges", np.linspace(g.z_lo, g.z_hi, self.n_slices + 1), "m", "edges of the height slices (inner tangent planes of the walls at the ends)")
        self.ts.set_static("r_cut", np.float64(g.r_cut), "m", "neighbour radius of S")

    # -- helpers -------------------------------------------------------------------------------------
    def _advance(self, target: int, on_chunk: Callable[[], None]) -> None:
        # A stop is honoured only before a chunk: every event up to the current step has then been
        # processed, so the checkpoint written on the way out continues exactly.
        sim = self.sim
        while sim.step_count < target:
            if self.stop_requested:
                raise _Stop()
            sim.step(min(self.chunk, target - sim.step_count))
            on_chunk()

    def _checkpoint(self) -> None:
        self.state.last_checkpoint_step = self.sim.step_count
        self.state.wall_seconds = self._wall_before + (_time.perf_counter() - self._wall0)
        write_checkpoint(self.out / CHECKPOINT_FILE, self.sim, self.state)

    # -- stages ----------------------------------------------------------------------------------------
    def start(self) -> None:
        """A new run: write config.toml, prepare the bed, start the shear."""
        _write_text(self.out / CONFIG_FILE, config_header(self.cfg, self.preset, self.overrides) + self.cfg.to_toml())
        self.rep.phase("prepare", None, 0)
        self.sim = Simulation(self.cfg)

        def progress(phase: str, done: float, total: float) -> None:
            self.rep.update(self.sim.time, None, self.sim.step_count, info=phase)

        try:
            self.sim.prepare(progress=progress)
        except RuntimeError as e:
            raise RunError(f"preparation failed: {e}") from None
        self.geom = obs.geometry(self.sim, self.n_slices, self.cfg.observables.r_cut)
        self._set_attrs()
        self.sim.start_shear()
        self.state.shear_start_step = self.sim.step_count
        self.state.acc_u_sum = np.zeros(self.n_slices)
        self.state.acc_u_count = np.zeros(self.n_slices)
        self.state.prev_u = np.full(self.n_slices, np.nan)
        self.ts.flush()
        self._checkpoint()
        self.rep.log(f"prepared: phi = {self.sim.solid_fraction:.4f}, H_eff = {self.sim.effective_height / self.cfg.particles.radius_mean:.2f} R, "
                     f"{self.sim.time:.2f} s simulated")

    def restore(self) -> None:
        """Continue from the checkpoint: load it, drop rows and frames written after it."""
        ckpt = self.out / CHECKPOINT_FILE
        self.sim, self.state = read_checkpoint(ckpt)
        if self.sim.config != self.cfg:
            raise RunError(f"cannot resume: {self.out / CONFIG_FILE} differs from the config stored in {ckpt} (was it edited?)")
        self._wall_before = self.state.wall_seconds
        self.geom = obs.geometry(self.sim, self.n_slices, self.cfg.observables.r_cut)
        self._set_attrs()
        step = self.sim.step_count
        if self.state.stage != "preshear":
            self.ts.attrs["electrostatics"] = json.dumps(_plain(self.sim.electrostatics_info()))
        if (self.out / TIMESERIES_FILE).exists():
            try:
                self.ts.load_rows()
            except OutputError as e:
                raise RunError(f"cannot resume: {e}") from None
            for table in self.ts.tables:
                self.ts.truncate(table, self.ts.column(table, "step") <= step)
        elif self.state.stage != "preshear" or self.state.windows_done > 0:
            raise RunError(f"cannot resume: {self.out / TIMESERIES_FILE} is missing")
        try:
            frames = self.traj.truncate(step)
        except OutputError as e:
            raise RunError(f"cannot resume: {e}") from None
        self.ts.flush()
        for name in (CHECKPOINT_FILE, TIMESERIES_FILE, TRAJECTORY_FILE, CONFIG_FILE, SUMMARY_FILE):
            for tmp in self.out.glob(f".{name}.*.tmp"):  # left by a kill during an atomic write
                tmp.unlink()
        self.rep.log(f"resuming at step {step} ({self.state.stage}, {frames} trajectory frames kept)")

    def preshear(self) -> None:
        st, sc, sim, cfg = self.state, self.sched, self.sim, self.cfg
        pr = cfg.protocol
        vw = cfg.wall_speed
        rate = shear_rate(cfg)
        dt = sim.dt
        self.rep.phase("pre-shear", None, sim.step_count)

        def on_chunk() -> None:
            el = (sim.step_count - st.shear_start_step) * dt
            self.rep.update(el, None, sim.step_count, info=f"strain {el * rate:.1f}/{pr.min_strain:g}, steady windows {st.agree_run}/{pr.steady_windows}")

        while True:
            rel = sim.step_count - st.shear_start_step
            self._advance(st.shear_start_step + (rel // sc.probe + 1) * sc.probe, on_chunk)
            rel = sim.step_count - st.shear_start_step
            _, ux = sim.velocity_profile(self.n_slices)
            ok = np.isfinite(ux)
            st.acc_u_sum[ok] += ux[ok]
            st.acc_u_count[ok] += 1
            st.acc_T_sum += sim.kinetic_energy_z()
            st.acc_probes += 1
            if rel % sc.window != 0:
                continue
            with np.errstate(invalid="ignore", divide="ignore"):
                u = np.where(st.acc_u_count > 0, st.acc_u_sum / np.maximum(st.acc_u_count, 1), np.nan)
            T = st.acc_T_sum / st.acc_probes
            both = np.isfinite(u) & np.isfinite(st.prev_u)  # a slice empty in a whole window is left out
            du = float(np.max(np.abs(u - st.prev_u)[both])) / vw if st.windows_done > 0 and both.any() else float("nan")
            dT = abs(T - st.prev_T) / st.prev_T if st.windows_done > 0 and st.prev_T > 0 else float("nan")
            agree = bool(np.isfinite(du) and np.isfinite(dT) and du < pr.profile_tolerance and dT < pr.temperature_tolerance)
            st.agree_run = st.agree_run + 1 if agree else 0
            st.windows_done += 1
            st.prev_u, st.prev_T = u, T
            st.acc_u_sum, st.acc_u_count, st.acc_T_sum, st.acc_probes = np.zeros(self.n_slices), np.zeros(self.n_slices), 0.0, 0
            self.ts.append("preshear", {"t": rel * dt, "step": sim.step_count, "strain": rel * dt * rate, "u_x": u, "T_z": T,
                                        "du_max_over_vw": du, "dT_rel": dT, "agree": int(agree)})
            self.ts.flush()
            if st.agree_run >= pr.steady_windows and rel >= sc.min_strain_steps:
                on_chunk()
                self.rep.log(f"steady after {rel * dt:.3g} s of shear (strain {rel * dt * rate:.1f}, {st.windows_done} windows)")
                return
            if rel >= sc.max_shear:
                self._checkpoint()
                raise SteadyStateError(
                    f"the shear did not reach a steady state within protocol.max_shear_time = {pr.max_shear_time:g} s "
                    f"(strain {rel * dt * rate:.1f}; last window: max|du|/v_w = {du:.3g} vs protocol.profile_tolerance = {pr.profile_tolerance:g}, "
                    f"|dT|/T = {dT:.3g} vs protocol.temperature_tolerance = {pr.temperature_tolerance:g}, {st.agree_run} of "
                    f"protocol.steady_windows = {pr.steady_windows} windows agreeing); lengthen protocol.steady_window, loosen the tolerances or raise the cap"
                )
            if sim.step_count - st.last_checkpoint_step >= sc.checkpoint:
                self._checkpoint()

    def charge(self) -> None:
        st, sim, ch = self.state, self.sim, self.cfg.charges
        fr = obs.frame(sim)
        n_free = int(np.count_nonzero(fr.free))
        st.labels = obs.draw_labels(n_free, self.cfg.seed, ch.split, ch.strong_fraction)
        q_free = np.where(st.labels == 1, ch.strong * ch.q, ch.weak * ch.q)
        q_by_id = np.zeros(len(fr.ids))
        q_by_id[np.flatnonzero(fr.free)] = q_free
        # Back from id order to the simulation's array order.
        id_pos = np.empty(int(sim.ids.max()) + 1, dtype=np.int64)
        id_pos[fr.ids] = np.arange(len(fr.ids))
        charges = q_by_id[id_pos[sim.ids]]
        info = sim.assign_charges(charges)
        self.ts.attrs["electrostatics"] = json.dumps(_plain(dict(info)) if info else {"enabled": False})
        st.stage = "production"
        st.charge_step = sim.step_count
        st.msd_steps, st.msd_z = [], []
        n_strong = int(np.count_nonzero(st.labels))
        self.rep.log(f"charged: {n_strong} strong (+{ch.strong:g}q) and {n_free - n_strong} weak (+{ch.weak:g}q) grains, q = {ch.q:.3g} C; t = 0")
        if info:
            self.rep.log("Coulomb forces: " + ", ".join(f"{k} = {v}" for k, v in info.items() if k in SOLVER_KEYS))
        else:
            self.rep.log("Coulomb forces: off (electrostatics.enabled = false); the energies are still sampled")
        self._events(0)

    def production(self) -> None:
        st, sc, sim = self.state, self.sched, self.sim
        dt = sim.dt
        total = sc.production * dt
        self.rep.phase("production", total, sim.step_count)
        last = {"info": ""}

        def on_chunk() -> None:
            rel = sim.step_count - st.charge_step
            self.rep.update(rel * dt, total, sim.step_count, info=last["info"], remaining_steps=sc.production - rel)

        while True:
            rel = sim.step_count - st.charge_step
            if rel >= sc.production:
                break
            nxt = min((rel // sc.sample + 1) * sc.sample, (rel // sc.msd + 1) * sc.msd)
            self._advance(st.charge_step + nxt, on_chunk)
            row = self._events(nxt)
            if row is not None:
                last["info"] = f"S = {row['S_raw']:.4f}  ΔS = {row['delta_S']:+.4f}"
        st.stage = "done"
        self._checkpoint()

    def _events(self, rel: int) -> Optional[dict]:
        """Everything scheduled at ``rel`` steps after charging, in a fixed order."""
        st, sc, sim, cfg = self.state, self.sched, self.sim, self.cfg
        dt = sim.dt
        row = None
        if rel % sc.msd == 0:
            st.msd_steps.append(rel)
            z = obs.free_z(sim)
            lz = sim.periodic_height
            if lz is not None and st.msd_z:
                # Positions come wrapped into the periodic cell: unwrap z by continuity with the
                # previous MSD sample (grains move far less than L_z/2 in one msd_interval).
                prev = np.asarray(st.msd_z[-1])
                d = z - prev
                z = prev + d - lz * np.round(d / lz)
            st.msd_z.append(z)
            if rel > 0 and rel % sc.block == 0:
                self._diffusion_block(rel)
        if rel % sc.sample == 0:
            k = rel // sc.sample
            row = obs.sample(sim, st.labels, self.geom, t=rel * dt, sample_index=k, seed=cfg.seed, n_shuffles=cfg.observables.n_shuffles, e_ini=st.e_ini)
            if st.e_ini is None:
                st.e_ini = {key: float(row[key]) for key in ("E_MI", "E_dir", "E_2D")}
            self.ts.append("production", row)
            if rel % sc.trajectory == 0:
                self._frame(rel * dt)
            self.ts.flush()
            if self.abort_after_sample is not None and k >= self.abort_after_sample:
                raise _Abort()
            if rel % sc.checkpoint == 0 and rel < sc.production:
                self._checkpoint()
        return row

    def _diffusion_block(self, rel: int) -> None:
        from chargedem.analysis.diffusion import diffusion_coefficient, msd

        st, sc, cfg, dt = self.state, self.sched, self.cfg, self.sim.dt
        ob = cfg.observables
        steps = np.asarray(st.msd_steps)
        z = np.asarray(st.msd_z)
        lags, m = msd(z, steps * dt, origin_stride=sc.origin_stride, max_lag=sc.n_lags)
        fit = _fit_dz(lags, m, 2.0 * cfg.particles.radius_mean, ob.msd_lower, ob.msd_upper, diffusion_coefficient)
        self.ts.append("diffusion", {"t_start": steps[0] * dt, "t_end": rel * dt, "step": self.sim.step_count, **fit, "msd": m})
        st.msd_steps, st.msd_z = [rel], [st.msd_z[-1]]

    def _frame(self, t: float) -> None:
        fr = obs.frame(self.sim)
        typeid = np.full(len(fr.ids), TYPE_WALL, dtype=np.uint32)
        typeid[np.flatnonzero(fr.free)] = self.state.labels.astype(np.uint32)  # 0 weak, 1 strong
        self.traj.append(step=self.sim.step_count, time=t, positions=fr.positions, velocities=fr.velocities, radii=fr.radii, charges=fr.charges,
                         typeid=typeid, box=self.sim.box, wall_z=self.sim.wall_z, radius_mean=self.cfg.particles.radius_mean,
                         dimension=self.cfg.dimension)

    # -- the end -------------------------------------------------------------------------------------------
    def finish(self) -> dict:
        from chargedem import __version__

        wall = self._wall_before + (_time.perf_counter() - self._wall0)
        data = read_timeseries(self.out / TIMESERIES_FILE)
        prod = data["production"]
        cfg = self.cfg
        figures: list[str] = []
        if cfg.output.figures:
            from chargedem.figures import draw_all

            paths = draw_all(self.out / FIGURES_DIR, prod, data["slice_edges"], cfg.protocol.average_from, cfg.wall_speed, self.out / TRAJECTORY_FILE,
                             strong_name=f"+{cfg.charges.strong:g}q", weak_name=f"+{cfg.charges.weak:g}q")
            figures = [str(p.relative_to(self.out)) for p in paths]
        summary = summarize(data, cfg)
        summary.update(
            status="finished",
            chargedem_version=__version__,
            seed=cfg.seed,
            preset=self.preset,
            phi=self.sim.solid_fraction,
            steps=int(self.sim.step_count),
            wall_seconds=wall,
            figures=figures,
            electrostatics=self.sim.electrostatics_info(),
        )
        _write_text(self.out / SUMMARY_FILE, json.dumps(_plain(summary), indent=2, allow_nan=True) + "\n")
        return summary


def _fit_dz(lags, m, d_grain, lower, upper, diffusion_coefficient) -> dict:
    try:
        f = diffusion_coefficient(lags, m, d_grain, lower=lower, upper=upper)
        return {"D_z": f.d_z, "D_z_err": f.d_z_err, "lag_min": f.lag_min, "lag_max": f.lag_max}
    except ValueError:
        nan = float("nan")
        return {"D_z": nan, "D_z_err": nan, "lag_min": nan, "lag_max": nan}


def summarize(data: dict, cfg: Config) -> dict:
    """Steady-state means over t >= protocol.average_from of the production table."""
    from chargedem.analysis.diffusion import diffusion_coefficient

    prod, dif, pre = data["production"], data["diffusion"], data["preshear"]
    t = prod["t"]
    w = t >= cfg.protocol.average_from - 1e-9 * max(1.0, cfg.protocol.average_from)

    def mean_sd(name: str) -> dict:
        v = prod[name][w]
        return {"mean": float(np.mean(v)) if v.size else float("nan"), "sd": float(np.std(v, ddof=1)) if v.size > 1 else float("nan")}

    out: dict[str, Any] = {
        "average_from_s": cfg.protocol.average_from,
        "samples_averaged": int(np.count_nonzero(w)),
        "S_inf_delta": mean_sd("delta_S"),
        "S_inf_raw": mean_sd("S_raw"),
        "S_inf_shuf": mean_sd("S_shuf"),
        "S_inf_unsq": mean_sd("S_unsq"),
        "E_MI_rel": mean_sd("E_MI_rel"),
        "dE_2D_J": mean_sd("dE_2D"),
        "T_z_J": mean_sd("T_z"),
        "r_d_m": mean_sd("r_d"),
        "contacts_per_grain": mean_sd("contacts_per_grain"),
        "max_overlap_over_R_max": float(np.max(prod["max_overlap_over_R"])) if t.size else float("nan"),
        "hist_strong_mean": prod["hist_strong"][w].mean(axis=0).tolist() if np.any(w) else None,
        "hist_weak_mean": prod["hist_weak"][w].mean(axis=0).tolist() if np.any(w) else None,
        "hist_ratio_of_means": _ratio(prod["hist_strong"][w].sum(axis=0), prod["hist_weak"][w].sum(axis=0)) if np.any(w) else None,
        "preshear_s": float(pre["t"][-1]) if pre["t"].size else float("nan"),
        "preshear_strain": float(pre["strain"][-1]) if pre["strain"].size else float("nan"),
        "production_s": float(t[-1]) if t.size else float("nan"),
    }
    # D_z: the fit on the mean MSD of the blocks inside the averaging window (all blocks if none).
    if dif["t_start"].size:
        sel = dif["t_start"] >= cfg.protocol.average_from - 1e-9
        if not np.any(sel):
            sel = np.ones(dif["t_start"].size, dtype=bool)
        m = dif["msd"][sel].mean(axis=0)
        lags = cfg.observables.msd_interval * np.arange(1, m.size + 1)
        fit = _fit_dz(lags, m, 2.0 * cfg.particles.radius_mean, cfg.observables.msd_lower, cfg.observables.msd_upper, diffusion_coefficient)
        out["D_z_m2_per_s"] = fit["D_z"]
        out["D_z_blocks"] = int(np.count_nonzero(sel))
    else:
        out["D_z_m2_per_s"] = float("nan")
        out["D_z_blocks"] = 0
    return out


def _ratio(a: np.ndarray, b: np.ndarray) -> list:
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(b > 0, a / np.where(b > 0, b, 1.0), np.nan).tolist()


def _write_text(path: Path, text: str) -> None:
    atomic_write_text(path, text)
    path.chmod(0o644)


def _plain(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


# -- entry points -------------------------------------------------------------------------------------------------
def _drive(r: Run, new: bool) -> dict:
    """Run the stages from wherever ``r`` stands.

    SIGINT or SIGTERM stops at the next chunk boundary with a checkpoint (:class:`RunInterrupted`);
    a second SIGINT interrupts at once, leaving the last periodic checkpoint.
    """
    signals = (signal.SIGINT, signal.SIGTERM)
    previous = {s: signal.getsignal(s) for s in signals}

    def on_signal(signum, frame):  # noqa: ARG001
        if r.stop_requested and signum == signal.SIGINT:
            raise KeyboardInterrupt
        r.stop_requested = True

    installed = False
    try:
        for s in signals:
            signal.signal(s, on_signal)
        installed = True
    except ValueError:  # not the main thread: no graceful stop, periodic checkpoints only
        pass
    try:
        with r.rep:
            try:
                if new:
                    r.start()
                if r.state.stage == "preshear":
                    r.preshear()
                    r.charge()
                if r.state.stage == "production":
                    r.production()
            except _Stop:
                r._checkpoint()
                raise RunInterrupted(f"stopped at step {r.sim.step_count}; continue with: chargedem run --resume {r.out}") from None
        return r.finish()
    finally:
        if installed:
            for s, handler in previous.items():
                signal.signal(s, handler)


class RunInterrupted(RunError):
    """The run was stopped by SIGINT or SIGTERM; a checkpoint was written and ``--resume`` continues it."""


def run(cfg: Config, out: str | Path, *, overwrite: bool = False, quiet: bool = False, preset: Optional[str] = None,
        abort_after_sample: Optional[int] = None, overrides: Optional[list[str]] = None) -> dict:
    """Run the whole protocol in a new run directory ``out``; returns the summary.

    Refuses (:class:`RunError`, nothing touched) if ``out`` already holds a run, unless
    ``overwrite`` (which removes only the files of a run). ``abort_after_sample`` is a test hook
    that stops without a checkpoint after that production sample, as a SIGKILL would.
    """
    out = Path(out)
    resolved = resolve(cfg)
    state = directory_state(out)
    if out.exists() and not out.is_dir():
        raise RunError(f"{out} exists and is not a directory")
    if state in ("finished", "unfinished") and not overwrite:
        if state == "finished":
            raise RunError(f"{out} already holds a finished run; pass --overwrite to replace it or choose another --out")
        raise RunError(f"{out} holds an unfinished run; continue it with --resume {out}, or pass --overwrite to start again")
    out.mkdir(parents=True, exist_ok=True)
    if overwrite:
        _clear_run_files(out)
    r = Run(resolved, out, Reporter(quiet), preset=preset, abort_after_sample=abort_after_sample, overrides=overrides)
    try:
        return _drive(r, new=True)
    except _Abort:
        raise RunInterrupted(f"aborted (test hook) at step {r.sim.step_count}") from None


def resume(out: str | Path, *, quiet: bool = False, abort_after_sample: Optional[int] = None) -> dict:
    """Continue the run in ``out`` from its checkpoint (or from the start if it has none); returns the summary."""
    out = Path(out)
    state = directory_state(out)
    if state == "absent":
        raise RunError(f"cannot resume: {out} does not exist")
    if state == "finished":
        raise RunError(f"{out} holds a finished run; there is nothing to resume")
    if not (out / CONFIG_FILE).is_file():
        raise RunError(f"cannot resume: {out} holds no {CONFIG_FILE}, so it is not a chargedem run directory")
    cfg = resolve(Config.from_toml(out / CONFIG_FILE))
    preset = _preset_of(out / CONFIG_FILE)
    ckpt = out / CHECKPOINT_FILE
    if not ckpt.exists():
        # Killed before the first checkpoint (during preparation): start again from config.toml.
        for name in (TIMESERIES_FILE, TRAJECTORY_FILE, FIGURES_DIR):
            p = out / name
            if p.is_dir():
                shutil.rmtree(p)
            elif p.exists():
                p.unlink()
        r = Run(cfg, out, Reporter(quiet), preset=preset, abort_after_sample=abort_after_sample)
        new = True
    else:
        r = Run(cfg, out, Reporter(quiet), preset=preset, abort_after_sample=abort_after_sample)
        try:
            r.restore()
        except CheckpointError as e:
            raise RunError(f"cannot resume: {e}; the run directory is unchanged (start again with --overwrite)") from None
        new = False
        if r.state.stage == "done":
            r.rep.log("the run had finished its production; writing figures and summary")
            return r.finish()
    try:
        return _drive(r, new=new)
    except _Abort:
        raise RunInterrupted(f"aborted (test hook) at step {r.sim.step_count}") from None


def _preset_of(config_file: Path) -> Optional[str]:
    for line in config_file.read_text().splitlines()[:3]:
        if "; preset " in line:
            return line.split("; preset ", 1)[1].split(" with --set ", 1)[0].strip()
    return None


__all__ = ["run", "resume", "resolve", "schedule", "Schedule", "RunError", "SteadyStateError", "RunInterrupted", "directory_state", "summarize",
           "read_checkpoint", "PipelineState"]
