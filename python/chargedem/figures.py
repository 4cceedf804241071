"""The figures of a run directory (``figures/``), drawn headless from the time series.

- ``segregation.png``: S_raw(t), the shuffled baseline S_shuf(t) with its ±1σ band, ΔS(t).
- ``s_and_energy.png``: ΔS(t) beside E_MI/E_ini(t) (paper Fig. 4b).
- ``height_histograms.png``: strong/weak grains per height slice and their ratio, averaged over
  the steady-state window (paper Fig. 2b).
- ``velocity_profile.png``: u_x(z)/v_w averaged over the same window.
- ``snapshot.png``: the last trajectory frame, strong grains opaque red, weak grains faint blue,
  wall grains grey (paper Fig. 2a).
"""

from __future__ import annotations

import warnings
from pathlib import Path
import numpy as np

from chargedem.analysis.plots import plot_height_histograms, plot_s_and_energy, plot_segregation_timeseries, plot_velocity_profile
from chargedem.analysis.profiles import HeightHistograms, VelocityProfile, slice_edges
from chargedem.output import TYPE_STRONG, TYPE_WALL, TYPE_WEAK


def draw_all(out: Path, production: dict[str, np.ndarray], edges: np.ndarray, average_from: float, v_wall: float, trajectory: Path,
             strong_name: str = "strong", weak_name: str = "weak") -> list[Path]:
    """Draw every figure into ``out`` (created if needed); returns the files written."""
    out.mkdir(parents=True, exist_ok=True)
    t = production["t"]
    written = [
        plot_segregation_timeseries(t, production["S_raw"], production["S_shuf"], out / "segregation.png", s_shuf_std=production["S_shuf_std"],
                                    title="segregation: raw, shuffled baseline, difference"),
        plot_s_and_energy(t, production["delta_S"], production["E_MI_rel"], out / "s_and_energy.png", title=r"$\Delta S$ (red) and $E_{MI}/E_{ini}$ (green)"),
    ]
    window = t >= average_from
    if not np.any(window):
        window = np.ones_like(t, dtype=bool)
    centres = 0.5 * (edges[1:] + edges[:-1])
    strong = production["hist_strong"][window].mean(axis=0)
    weak = production["hist_weak"][window].mean(axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(weak > 0, strong / np.where(weak > 0, weak, 1.0), np.nan)
        frac = np.where(strong + weak > 0, strong / np.where(strong + weak > 0, strong + weak, 1.0), np.nan)
    hist = HeightHistograms(edges=edges, centres=centres, labels=np.array([0, 1]), counts=np.vstack([weak, strong]), strong_label=strong_name, weak_label=weak_name,
                            strong=strong, weak=weak, ratio=ratio, strong_fraction=frac, n_frames=int(np.count_nonzero(window)), n_outside=0)
    written.append(plot_height_histograms(hist, out / "height_histograms.png", title=f"t >= {t[window][0]:g} s, {hist.n_frames} samples"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a slice that stayed empty in every sample gives NaN
        ux = np.nanmean(production["u_x"][window], axis=0)
    prof = VelocityProfile(edges=edges, centres=centres, u_x=ux, counts=np.zeros(len(centres), dtype=int))
    written.append(plot_velocity_profile(prof, out / "velocity_profile.png", v_wall=v_wall if v_wall > 0 else None, title="u_x(z), steady-state mean"))
    if trajectory.exists():
        written.append(plot_snapshot(trajectory, out / "snapshot.png"))
    return written


def plot_snapshot(trajectory: Path, path: Path, frame_index: int = -1, dpi: int = 150) -> Path:
    """Render one GSD frame: strong grains opaque red, weak grains faint blue, wall grains grey."""
    import gsd.hoomd
    from matplotlib.figure import Figure

    from chargedem.io import atomic_path

    with gsd.hoomd.open(str(trajectory), mode="r") as traj:
        fr = traj[frame_index]
    pos = np.asarray(fr.particles.position, dtype=float)
    typeid = np.asarray(fr.particles.typeid)
    diam = np.asarray(fr.particles.diameter, dtype=float)
    box = fr.configuration.box
    styles = {TYPE_WALL: ("0.55", 0.3), TYPE_WEAK: ("tab:blue", 0.12), TYPE_STRONG: ("tab:red", 1.0)}
    t = fr.log.get("chargedem/time", np.array([np.nan]))[0]
    title = f"t = {t:.3g} s: strong (red), weak (faint blue), walls (grey)"
    if fr.configuration.dimensions == 2:
        # Disks in the plane of the frame: true-size circles in data coordinates.
        from matplotlib.collections import EllipseCollection

        fig = Figure(figsize=(7.0, 7.0 * box[1] / box[0] + 0.8))
        ax = fig.add_subplot()
        for tid in (TYPE_WALL, TYPE_WEAK, TYPE_STRONG):
            sel = typeid == tid
            colour, alpha = styles[tid]
            d = 1e3 * diam[sel]
            ax.add_collection(EllipseCollection(d, d, np.zeros(len(d)), units="xy", offsets=1e3 * pos[sel, :2],
                                                offset_transform=ax.transData, facecolors=colour, alpha=alpha, edgecolors="none"))
        half = 0.5e3 * np.asarray(box[:2])
        ax.set_xlim(-half[0], half[0])
        ax.set_ylim(-half[1], half[1])
        ax.set_aspect("equal")
        ax.set_xlabel("x [mm] (shear)")
        ax.set_ylabel("z [mm] (gap)")
        ax.set_title(title, fontsize=9)
        fig.tight_layout()
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format="png", dpi=dpi)
        path.chmod(0o644)
        return path
    fig = Figure(figsize=(6.0, 6.0))
    ax = fig.add_subplot(projection="3d")
    span = max(box[0], box[1], box[2])
    # Marker area in points²: the diameter as a fraction of the axes width (about 4 inches = 288 pt).
    size = (diam / span * 288.0 * 0.55) ** 2
    for tid in (TYPE_WALL, TYPE_WEAK, TYPE_STRONG):
        sel = typeid == tid
        colour, alpha = styles[tid]
        ax.scatter(1e3 * pos[sel, 0], 1e3 * pos[sel, 1], 1e3 * pos[sel, 2], s=size[sel], c=colour, alpha=alpha, edgecolors="none", depthshade=False)
    ax.view_init(elev=10, azim=-75)
    half = 0.5e3 * np.asarray(box[:3])
    ax.set_xlim(-half[0], half[0])
    ax.set_ylim(-half[1], half[1])
    ax.set_zlim(-half[2], half[2])
    ax.set_box_aspect(tuple(half / half.max()))
    ax.set_xlabel("x [mm] (shear)")
    ax.set_ylabel("y [mm]")
    ax.set_zlabel("z [mm]")
    ax.set_title(title, fontsize=9)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=dpi)
    path.chmod(0o644)
    return path


def slice_edges_of(z_lo: float, z_hi: float, n: int) -> np.ndarray:
    """Edges of the height slices (re-exported for the run driver)."""
    return slice_edges(z_lo, z_hi, n)


__all__ = ["draw_all", "plot_snapshot", "slice_edges_of"]
