"""``make demo``: the paper's reference case (φ = 0.55, v_s = 10) through the run pipeline, shortened.

The ``demo`` preset (:func:`chargedem.presets.demo`) is ``paper-3d`` with 120 s of production
instead of 500 s and the Coulomb accuracy 1e-3 (see the preset), so that preparation, pre-shear
and production finish in about 10 minutes on a 2-core machine. The output directory is a normal run directory (see :mod:`chargedem.run`); a run
already in it is replaced, since the demo always starts afresh.
"""

from __future__ import annotations

from pathlib import Path

from rich.console import Console

from chargedem.presets import demo as demo_config
from chargedem.run import FIGURES_DIR, directory_state, run


def run_demo(out: Path, quiet: bool = False) -> dict:
    """Run the demo preset into ``out`` and print where the figures are; returns the summary."""
    out = Path(out)
    console = Console(quiet=quiet)
    summary = run(demo_config(), out, overwrite=directory_state(out) in ("finished", "unfinished"), quiet=quiet, preset="demo")
    s = summary
    console.print(
        f"demo finished in {s['wall_seconds'] / 60:.1f} min ({s['steps']} steps): phi = {s['phi']:.4f}, "
        f"pre-shear {s['preshear_s']:.3g} s (strain {s['preshear_strain']:.1f}), production {s['production_s']:g} s",
        highlight=False,
    )
    ds, e = s["S_inf_delta"]["mean"], s["E_MI_rel"]["mean"]
    console.print(f"over t >= {s['average_from_s']:g} s: dS = S_raw - S_shuf = {ds if ds is None else f'{ds:+.4f}'}, E_MI/E_ini = {e if e is None else f'{e:.5f}'}",
                  highlight=False)
    console.print(f"figures in {out / FIGURES_DIR}/:", highlight=False)
    for f in s["figures"]:
        console.print(f"  {out / f}", highlight=False)
    console.print(f"time series {out / 'timeseries.h5'}, trajectory {out / 'trajectory.gsd'} (opens in OVITO), summary {out / 'summary.json'}", highlight=False)
    return summary
