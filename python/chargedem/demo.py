"""``make demo``: the reference bed (φ = 0.55, v_s = 10), prepared and sheared, shortened."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from chargedem.config import Config
from chargedem.io import atomic_write_text
from chargedem.simulation import Simulation


def run_demo(out: Path, shear_time: float = 10.0, quiet: bool = False) -> dict:
    """Prepare the reference bed, shear it for ``shear_time`` [s], write results to ``out``."""
    console = Console(quiet=quiet)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cfg = Config()
    cfg.write_toml(out / "config.toml")
    sim = Simulation(cfg)
    with Progress(TextColumn("{task.description}"), BarColumn(), TextColumn("{task.percentage:>3.0f}%"), TimeElapsedColumn(), TimeRemainingColumn(), console=console, disable=quiet) as bar:
        tasks: dict[str, int] = {}

        def progress(phase: str, done: float, total: float) -> None:
            if phase not in tasks:
                tasks[phase] = bar.add_task(phase, total=total)
            bar.update(tasks[phase], completed=min(done, total))

        sim.prepare(progress=progress)
        sim.save_checkpoint(out / "prepared.h5")
        sim.start_shear()
        sim.run_for(shear_time, progress=progress, phase="shear")
    sim.save_checkpoint(out / "sheared.h5")
    z, ux = sim.velocity_profile(10)
    vw = cfg.wall_speed
    rbar = cfg.particles.radius_mean
    result = {
        "phi": sim.solid_fraction,
        "v_s": cfg.shear.v_s,
        "wall_speed_m_per_s": vw,
        "shear_time_s": shear_time,
        "slice_centre_over_rbar": list((z - sim.wall_z[0]) / rbar),
        "ux_over_vw": list(ux / vw),
        "T_z_J": sim.kinetic_energy_z(),
        "max_overlap_over_rbar": sim.max_overlap() / rbar,
        "contacts_per_grain": 2 * sim.contact_count() / cfg.particles.n,
    }
    atomic_write_text(out / "velocity_profile.json", json.dumps(result, indent=2))
    _plot_profile(out / "velocity_profile.png", np.asarray(result["slice_centre_over_rbar"]), np.asarray(result["ux_over_vw"]))
    console.print(f"phi = {result['phi']:.4f}, v_s = {cfg.shear.v_s:g}, after {shear_time:g} s of shear:")
    for zc, u in zip(result["slice_centre_over_rbar"], result["ux_over_vw"]):
        console.print(f"  z = {zc:6.2f} R   u_x/v_w = {u:+.3f}")
    console.print(f"results in {out}/ (velocity_profile.json, velocity_profile.png, checkpoints)")
    return result


def _plot_profile(path: Path, z: np.ndarray, u: np.ndarray) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from chargedem.io import atomic_path

    fig, ax = plt.subplots(figsize=(4, 4))
    ax.plot(u, z, "o-")
    ax.axvline(0, color="grey", lw=0.5)
    ax.set_xlabel("$u_x / v_w$")
    ax.set_ylabel("height above bottom wall plane / $\\bar R$")
    ax.set_title("velocity profile")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=120)
    plt.close(fig)
