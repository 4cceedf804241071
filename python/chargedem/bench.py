"""``chargedem bench``: steps per second of the production loop of the reference bed.

The reference bed is the paper's: N = 1000 free grains, φ = 0.55, v_s = 10, sheared after
preparation. Preparing it takes about a minute, so the prepared and pre-sheared state is
cached as a checkpoint keyed by the hash of its config; later benches load it in a second.
"""

from __future__ import annotations

import hashlib
import os
import resource
import statistics
import time
from pathlib import Path
from typing import Callable, Literal, Optional

import numpy as np

from chargedem import _core
from chargedem import observables as obs
from chargedem.config import Config
from chargedem.simulation import SOLVER_KEYS, Simulation


def cache_dir() -> Path:
    """Where prepared benchmark states live (``$CHARGEDEM_CACHE`` or ``~/.cache/chargedem``)."""
    root = os.environ.get("CHARGEDEM_CACHE")
    return Path(root) if root else Path.home() / ".cache" / "chargedem"


def reference_config(n: int = 1000) -> Config:
    """The reference bed; for other N the box is widened in x and y at fixed φ and height."""
    cfg = Config()
    if n != 1000:
        scale = (n / 1000.0) ** 0.5
        walls = max(1, round(10 * scale))
        lx = walls * 2.0 * cfg.particles.radius_mean
        cfg = cfg.with_updates(**{"particles.n": n, "domain.lx": lx, "domain.ly": lx, "domain.wall_nx": walls, "domain.wall_ny": walls})
    return cfg


def _cached(key_text: str, make: Callable[[], Simulation], what: str, quiet: bool) -> Simulation:
    """The state cached under the hash of ``key_text``, or ``make()`` saved there; a cache file
    that does not load (corrupt, older format) is replaced."""
    from chargedem.simulation import CheckpointError

    path = cache_dir() / f"bench-{hashlib.sha256(key_text.encode()).hexdigest()[:16]}.h5"
    if path.is_file():
        try:
            return Simulation.load_checkpoint(path)
        except CheckpointError:
            path.unlink(missing_ok=True)
    if not quiet:
        print(f"{what}; cached in {path}")
    sim = make()
    sim.save_checkpoint(path)
    return sim


def prepared_state(cfg: Config, pre_shear: float = 1.0, quiet: bool = True) -> Simulation:
    """The prepared bed, sheared for ``pre_shear`` [s], from the cache or made now."""

    def make() -> Simulation:
        sim = Simulation(cfg)
        sim.prepare()
        sim.start_shear()
        sim.run_for(pre_shear)
        return sim

    return _cached(cfg.to_toml() + f"pre_shear={pre_shear}", make, f"preparing the reference bed (N = {cfg.particles.n})", quiet)


#: Steps run after charging and before timing (`--model full`).
COULOMB_WARMUP_STEPS = 200


def bench_bed(n: int, quiet: bool = True) -> tuple[Config, Simulation]:
    """The prepared bed of ``n`` free grains: the reference bed itself for n = 1000; for a
    multiple of 1000, the reference bed tiled k_x × k_y times (:mod:`chargedem.tiling`, same φ
    and height) and sheared 0.2 s more so that the copies decorrelate; otherwise prepared from
    scratch (minutes to hours). Cached like :func:`prepared_state`."""
    if n == 1000 or n % 1000:
        cfg = reference_config(n)
        return cfg, prepared_state(cfg, quiet=quiet)
    from chargedem.tiling import tile, tile_counts

    kx, ky = tile_counts(n // 1000)
    base = prepared_state(reference_config(1000), quiet=quiet)

    def make() -> Simulation:
        sim = tile(base, kx, ky)
        sim.run_for(0.2)
        return sim

    sim = _cached(base.config.to_toml() + f"tiled={kx}x{ky};pre_shear=1.0+0.2", make, f"tiling the reference bed {kx} x {ky} (N = {n})", quiet)
    return sim.config, sim


def reference_charges(sim: Simulation, seed: int = 0, q: float = 5e-14) -> np.ndarray:
    """+q or +2q on every free grain (exact 50/50 split, seeded), walls neutral (n,) [C]."""
    free = np.flatnonzero(sim.free)
    rng = np.random.default_rng(seed)
    strong = rng.permutation(free)[: len(free) // 2]
    charges = np.zeros(len(sim.ids))
    charges[free] = q
    charges[strong] = 2 * q
    return charges


def charge_for_model(sim: Simulation, model: str, update: str = "extrapolated") -> None:
    """Sets ``sim`` up for ``model``: ``"mechanics"`` leaves it as it is; ``"full"`` charges it
    (``reference_charges``) with the Coulomb ``update`` policy and steps it
    ``COULOMB_WARMUP_STEPS`` steps, so that what is timed next is the production loop."""
    if model == "full":
        sim.config = sim.config.with_updates(**{"electrostatics.update": update})
        sim.assign_charges(reference_charges(sim))
        # The extrapolated update starts at an interval of one step and doubles it while its
        # error allows: time the production loop, not that ramp.
        sim.step(COULOMB_WARMUP_STEPS)
    elif model != "mechanics":
        raise ValueError(f"model = {model!r} is not allowed: use 'mechanics' or 'full'")


def run_bench(
    n: int = 1000,
    steps: int = 20_000,
    repeats: int = 5,
    threads: int = 1,
    model: Literal["mechanics", "full"] = "mechanics",
    update: Literal["adaptive", "extrapolated", "every-step"] = "extrapolated",
    quiet: bool = True,
    config: Optional[Config] = None,
) -> dict:
    """Time ``repeats`` runs of ``steps`` steps; report the median and the spread.

    ``model="full"`` charges the bed (+q/+2q, q = 0.05 pC) and adds Coulomb forces at
    1e-4 relative rms accuracy, recomputed every step, adaptively (held between evaluations) or
    extrapolated (the default of a run).

    The timed steps are taken as a production run takes them: every ``observables.interval``
    a row of observables (segregation with its shuffled baseline, profiles, the three
    electrostatic energies) and every ``observables.msd_interval`` a z frame for the MSD, timed
    as the stage "observables" (at N = 1000 one row per 20 000 steps, ~2 % of them). Shorter
    runs hold fewer rows (none below 20 000 steps at the defaults), as the same stretch of a
    production run would.
    """
    if config is not None:
        cfg, base = config, prepared_state(config, quiet=quiet)
    else:
        cfg, base = bench_bed(n, quiet=quiet)
    charge_for_model(base, model, update)
    events = production_events(base.config)
    snapshot_path = cache_dir() / f"bench-current-{os.getpid()}.h5"
    base.save_checkpoint(snapshot_path)
    # One simulation in memory at a time, so that peak_rss_bytes is that of one run.
    del base
    rates, runs = [], []
    try:
        for _ in range(repeats):
            sim = Simulation.load_checkpoint(snapshot_path, threads=threads)
            if len(sim.ids) >= _core.SORT_MIN_PARTICLES and sim.config.integrator.sort_interval > 0:
                # Time the order a long run keeps (sorted every sort_interval steps), not the
                # order the bed happened to be saved in.
                sim.sort_particles()
            if model == "full":
                # One step untimed: a restored term sets its mesh up (influence functions) at
                # its first evaluation, once per run; at N = 10^5 that setup alone is ~1 s.
                sim.step(1)
            info0 = sim.electrostatics_info()
            evals0, builds0 = info0.get("evaluations", 0), info0.get("pair_list_builds", 0)
            labels, geom = _production_observers(sim)
            sim.reset_timers()
            elapsed, observing, samples = _timed_production(sim, steps, events, labels, geom)
            rates.append(steps / elapsed)
            info = sim.electrostatics_info()
            runs.append({
                "timers": {**sim.timers(), "observables": observing},
                "samples": samples,
                "evaluations": info.get("evaluations", 0) - evals0,
                "list_builds": info.get("pair_list_builds", 0) - builds0,
                "contacts": sim.contact_count(),
                "info": info,
            })
            del sim
    finally:
        snapshot_path.unlink(missing_ok=True)
    median = statistics.median(rates)
    run = runs[rates.index(sorted(rates)[len(rates) // 2])]
    stages, evaluations, info = run["timers"], run["evaluations"], run["info"]
    n_free = cfg.particles.n
    result = {
        "model": model,
        "n_particles": n_free,
        "n_wall_grains": 2 * cfg.domain.wall_nx * cfg.domain.wall_ny,
        "dimension": cfg.dimension,
        "phi": cfg.preparation.phi,
        "threads": threads,
        "steps": steps,
        "repeats": repeats,
        "steps_per_second": median,
        "steps_per_second_min": min(rates),
        "steps_per_second_max": max(rates),
        "ns_per_particle_step": 1e9 / (median * n_free),
        "stages": _stage_split(stages),
        "observables_samples": run["samples"],
        "observables_interval_steps": events[0],
        "msd_interval_steps": events[1],
        "contacts": run["contacts"],
        "peak_rss_bytes": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024,
    }
    if model == "full":
        result["update"] = update
        result["electrostatics"] = {k: info[k] for k in (*SOLVER_KEYS, "predicted_relative") if k in info}
        result["electrostatics_evaluations"] = evaluations
        # One evaluation: real space, mesh, corrections, gathering the charges and the policy's
        # bookkeeping at an evaluation. The policy's work on the steps between (the fresh mean
        # field and the extrapolated forces of `extrapolated`, the displacement test of
        # `adaptive`) and adding the forces are reported per step.
        per_eval = max(evaluations, 1)
        evaluation = stages.get("electrostatics_evaluation", 0.0)
        result["electrostatics_ms_per_evaluation"] = 1e3 * evaluation / per_eval
        result["electrostatics_real_ms_per_evaluation"] = 1e3 * stages.get("electrostatics_real", 0.0) / per_eval
        result["electrostatics_mesh_ms_per_evaluation"] = 1e3 * stages.get("electrostatics_mesh", 0.0) / per_eval
        result["electrostatics_policy_us_per_step"] = 1e6 * (stages["electrostatics"] - evaluation) / steps
        result["electrostatics_interval_steps"] = steps / per_eval
        result["electrostatics_pair_list_builds"] = run["list_builds"]
        result["warmup_steps"] = COULOMB_WARMUP_STEPS
    return result


def production_events(cfg: Config) -> tuple[int, int]:
    """Steps between two rows of observables and between two z frames of the MSD in a
    production run of ``cfg`` (:func:`chargedem.run.schedule`)."""
    from chargedem.run import resolve, schedule

    sc = schedule(resolve(cfg))
    return sc.sample, sc.msd


def _production_observers(sim: Simulation) -> tuple[np.ndarray, "obs.Geometry"]:
    """What a production run samples with: the strong/weak label of every free grain (id
    order; strong where |q| exceeds 1.5 times the least nonzero |q|, as +2q against +q; drawn
    as a run draws them if the grains are neutral) and the sampling geometry."""
    cfg = sim.config
    fr = obs.frame(sim)
    q = np.abs(fr.charges[fr.free])
    if np.any(q != 0.0):
        labels = (q > 1.5 * np.min(q[q != 0.0])).astype(np.int64)
    else:
        labels = obs.draw_labels(len(q), cfg.seed, cfg.charges.split, cfg.charges.strong_fraction)
    return labels, obs.geometry(sim, cfg.observables.n_slices, cfg.observables.r_cut)


def _timed_production(sim: Simulation, steps: int, events: tuple[int, int], labels: np.ndarray, geom) -> tuple[float, float, int]:
    """``steps`` steps as the production loop takes them (:meth:`chargedem.run.Run.production`):
    a z frame for the MSD every ``events[1]`` steps and a row of observables every
    ``events[0]``. Returns the wall time [s], the part of it spent observing [s] and the
    number of rows."""
    sample_every, msd_every = events
    cfg = sim.config
    observing, samples, done = 0.0, 0, 0
    t0 = time.perf_counter()
    while done < steps:
        nxt = min((done // msd_every + 1) * msd_every, (done // sample_every + 1) * sample_every, steps)
        sim.step(nxt - done)
        done = nxt
        ta = time.perf_counter()
        if done % msd_every == 0:
            obs.free_z(sim)
        if done % sample_every == 0:
            obs.sample(sim, labels, geom, t=done * sim.dt, sample_index=samples, seed=cfg.seed, n_shuffles=cfg.observables.n_shuffles)
            samples += 1
        observing += time.perf_counter() - ta
    return time.perf_counter() - t0, observing, samples


def _stage_split(timers: dict) -> dict:
    """Seconds per stage as a partition of the step: the electrostatics timer is split into
    the P3M real-space and mesh parts, and its remainder (update policy, gathering the
    charges, adding the cached forces) is counted as "other"."""
    t = dict(timers)
    real = t.pop("electrostatics_real", 0.0)
    mesh = t.pop("electrostatics_mesh", 0.0)
    total = t.pop("electrostatics", 0.0)
    t.pop("electrostatics_evaluation", None)  # a part of `total`, not a stage of its own
    return {
        "neighbors": t.pop("neighbors", 0.0),
        "contacts": t.pop("contacts", 0.0),
        "electrostatics real-space": real,
        "electrostatics mesh": mesh,
        "integration": t.pop("integration", 0.0),
        "observables": t.pop("observables", 0.0),
        "other": t.pop("other", 0.0) + max(total - real - mesh, 0.0) + sum(t.values()),
    }

