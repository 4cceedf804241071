"""``chargedem bench``: steps per second of the production loop of the reference bed.

The reference bed is the paper's: N = 1000 free grains, φ = 0.55, v_s = 10, sheared after
preparation. Preparing it takes about a minute, so the prepared and pre-sheared state is
cached as a checkpoint keyed by the hash of its config; later benches load it in a second.
"""

from __future__ import annotations

import hashlib
import os
import statistics
import time
from pathlib import Path
from typing import Optional

from chargedem.config import Config
from chargedem.simulation import Simulation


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


def prepared_state(cfg: Config, pre_shear: float = 1.0, quiet: bool = True) -> Simulation:
    """The prepared bed, sheared for ``pre_shear`` [s], from the cache or made now."""
    key = hashlib.sha256((cfg.to_toml() + f"pre_shear={pre_shear}").encode()).hexdigest()[:16]
    path = cache_dir() / f"bench-{key}.h5"
    if path.is_file():
        try:
            return Simulation.load_checkpoint(path)
        except Exception:
            path.unlink(missing_ok=True)
    if not quiet:
        print(f"preparing the reference bed (N = {cfg.particles.n}); cached in {path}")
    sim = Simulation(cfg)
    sim.prepare()
    sim.start_shear()
    sim.run_for(pre_shear)
    sim.save_checkpoint(path)
    return sim


def run_bench(n: int = 1000, steps: int = 20_000, repeats: int = 5, threads: int = 1, quiet: bool = True, config: Optional[Config] = None) -> dict:
    """Time ``repeats`` runs of ``steps`` steps; report the median and the spread."""
    cfg = config if config is not None else reference_config(n)
    base = prepared_state(cfg, quiet=quiet)
    snapshot_path = cache_dir() / "bench-current.h5"
    base.save_checkpoint(snapshot_path)
    rates = []
    stage_runs = []
    for _ in range(repeats):
        sim = Simulation.load_checkpoint(snapshot_path, threads=threads)
        sim.reset_timers()
        t0 = time.perf_counter()
        sim.step(steps)
        elapsed = time.perf_counter() - t0
        rates.append(steps / elapsed)
        stage_runs.append(sim.timers())
    snapshot_path.unlink(missing_ok=True)
    median = statistics.median(rates)
    mid = rates.index(sorted(rates)[len(rates) // 2])
    stages = stage_runs[mid]
    n_free = cfg.particles.n
    return {
        "model": "mechanics",
        "n_particles": n_free,
        "n_wall_grains": 2 * cfg.domain.wall_nx * cfg.domain.wall_ny,
        "threads": threads,
        "steps": steps,
        "repeats": repeats,
        "steps_per_second": median,
        "steps_per_second_min": min(rates),
        "steps_per_second_max": max(rates),
        "ns_per_particle_step": 1e9 / (median * n_free),
        "stages": {k: v for k, v in stages.items()},
        "contacts": sim.contact_count(),
    }
