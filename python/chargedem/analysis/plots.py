"""Headless PNG figures of the analysis results (paper Figs. 2b, 3a, 4a, 4b).

Figures are built with :class:`matplotlib.figure.Figure` directly, never
``pyplot``: no GUI backend is selected, no global figure state is touched,
and the module works on a headless machine without ``matplotlib.use("Agg")``
(saving to PNG always goes through the Agg renderer). matplotlib is imported
inside the functions so that ``import chargedem.analysis`` stays cheap.

Every function writes its PNG atomically: the figure goes to a temporary file
in the target directory, which is then moved over ``path`` with
:func:`os.replace`; a reader never sees a half-written file and a failed
plot leaves any previous file untouched. Each returns the path written as a
:class:`pathlib.Path`.

Colours follow the paper: red for +2q (strong), blue for +q (weak); S red and
E/E_ini green in Fig. 4b.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np

from ._validate import as_float_array

__all__ = [
    "plot_chain",
    "plot_height_histograms",
    "plot_velocity_profile",
    "plot_segregation_timeseries",
    "plot_s_and_energy",
]

STRONG_COLOUR = "tab:red"
WEAK_COLOUR = "tab:blue"
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _check_path(path):
    path = Path(path)
    if path.suffix.lower() != ".png":
        raise ValueError(f"path must end in .png, got {str(path)!r}")
    if not path.parent.is_dir():
        raise ValueError(f"directory of path does not exist: {str(path.parent)!r}")
    return path


def _figure(figsize):
    from matplotlib.figure import Figure

    return Figure(figsize=figsize, layout="constrained")


def _save(fig, path, dpi):
    """Write ``fig`` to ``path`` via a temporary file in the same directory."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fig.savefig(fh, format="png", dpi=dpi)
        # mkstemp creates 0600 files; give the figure ordinary permissions.
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    return path


def _series(name, values, n=None):
    arr = as_float_array(name, values, ndim=1, finite=False)
    if n is not None and arr.size != n:
        raise ValueError(f"{name} must have the length of t ({n}), got {arr.size}")
    return arr


def _chain_rows(result):
    """(label, sequence, energy) rows: alternating start, then distinct ground states."""
    from .chain import alternating_sequence, mirror

    if isinstance(result, dict):
        entries = [(o["sequence"], float(o["energy"])) for o in result["orderings"]]
    else:
        entries = [(o[0], float(o[1])) for o in result]
    if not entries:
        raise ValueError("result holds no orderings")
    energy = dict(entries)
    seq0 = entries[0][0]
    alt = alternating_sequence(len(seq0), seq0.count("2"))
    rows = [("alternating", alt, energy[alt])]
    e0 = min(e for _, e in entries)
    # Floats of equal Fractions are bit-identical, so == finds the degenerate set.
    seen = set()
    for seq, e in sorted(entries, key=lambda x: (x[1], x[0])):
        if e != e0:
            break
        rep = min(seq, mirror(seq))
        if rep not in seen:
            seen.add(rep)
            rows.append(("ground state", rep, e))
    return rows


def plot_chain(result, path, dpi=150):
    """Paper Fig. 4a: the alternating chain and the distinct ground states.

    Parameters
    ----------
    result : list of ChainOrdering or dict
        Output of :func:`chargedem.analysis.chain.enumerate_chain` or
        :func:`chargedem.analysis.chain.chain_json`; must contain the
        alternating ordering (|strong − weak| <= 1).
    path : str or os.PathLike
        Target ``.png`` file; its directory must exist.
    dpi : int
        Resolution.

    Returns
    -------
    pathlib.Path
        The file written. Rows: red circles +2q, blue +q, energy in k_e q²/a
        and relative to the alternating start.
    """
    path = _check_path(path)
    rows = _chain_rows(result)
    n = len(rows[0][1])
    fig = _figure((0.55 * n + 3.5, 0.75 * len(rows) + 0.6))
    ax = fig.add_subplot()
    e_alt = rows[0][2]
    for r, (label, seq, e) in enumerate(rows):
        y = len(rows) - 1 - r
        colours = [STRONG_COLOUR if c == "2" else WEAK_COLOUR for c in seq]
        ax.scatter(np.arange(n), np.full(n, y), s=260, c=colours, edgecolors="k", zorder=2)
        rel = "" if r == 0 else f"  ({100.0 * (e - e_alt) / e_alt:+.2f} %)"
        ax.text(n - 0.3, y, f"E = {e:.4f}{rel}", va="center", fontsize=9)
        ax.text(-0.8, y, label, va="center", ha="right", fontsize=9)
    ax.set_xlim(-4.0, n + 3.2)
    ax.set_ylim(-0.7, len(rows) - 0.3)
    ax.set_axis_off()
    ax.set_title("1D chain, energies in $k_e q^2/a$ (red $+2q$, blue $+q$)", fontsize=10)
    return _save(fig, path, dpi)


def plot_height_histograms(hist, path, dpi=150, title=None):
    """Paper Fig. 2b: strong/weak counts per height slice and their ratio.

    Parameters
    ----------
    hist : HeightHistograms
        From :func:`chargedem.analysis.profiles.height_histograms`.
    path : str or os.PathLike
        Target ``.png`` file.
    dpi : int
        Resolution.
    title : str, optional
        Figure title.

    Returns
    -------
    pathlib.Path
        Heights are shown in mm.
    """
    path = _check_path(path)
    z_mm = 1e3 * np.asarray(hist.centres)
    width = 1e3 * float(np.min(np.diff(hist.edges))) * 0.4
    fig = _figure((8.0, 3.6))
    ax, ax_r = fig.subplots(1, 2)
    ax.bar(z_mm - width / 2, hist.strong, width, color=STRONG_COLOUR, label=f"strong ({hist.strong_label})")
    ax.bar(z_mm + width / 2, hist.weak, width, color=WEAK_COLOUR, label=f"weak ({hist.weak_label})")
    ax.set_xlabel("height z [mm]")
    ax.set_ylabel("mean grains per slice")
    ax.legend(fontsize=8)
    ax_r.plot(z_mm, hist.ratio, "o-", color="k")
    ax_r.axhline(1.0, color="0.6", ls="--", lw=1)
    ax_r.set_xlabel("height z [mm]")
    ax_r.set_ylabel("strong / weak")
    if title:
        fig.suptitle(title)
    return _save(fig, path, dpi)


def plot_velocity_profile(profile, path, v_wall=None, dpi=150, title=None):
    """Streamwise velocity profile u_x(z) (steady-state check, physics.md §6.4).

    Parameters
    ----------
    profile : VelocityProfile
        From :func:`chargedem.analysis.profiles.velocity_profile`.
    path : str or os.PathLike
        Target ``.png`` file.
    v_wall : float, optional
        Wall speed v_w [m s^-1]; when given u_x is plotted as u_x / v_w.
    dpi : int
        Resolution.
    title : str, optional
        Figure title.

    Returns
    -------
    pathlib.Path
    """
    path = _check_path(path)
    u = np.asarray(profile.u_x, dtype=float)
    if v_wall is not None:
        if not (np.isfinite(v_wall) and v_wall > 0):
            raise ValueError(f"v_wall must be finite and > 0, got {v_wall!r}")
        u, xlabel = u / v_wall, "$u_x / v_w$"
    else:
        u, xlabel = 1e3 * u, "$u_x$ [mm/s]"
    fig = _figure((4.0, 4.0))
    ax = fig.add_subplot()
    ax.plot(u, 1e3 * np.asarray(profile.centres), "o-", color="k")
    ax.axvline(0.0, color="0.6", lw=1)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("height z [mm]")
    if title:
        ax.set_title(title)
    return _save(fig, path, dpi)


def plot_segregation_timeseries(t, s_raw, s_shuf, path, s_shuf_std=None, dpi=150, title=None):
    """S_raw(t), the shuffled baseline S_shuf(t) and ΔS(t) (paper Fig. 3a analogue).

    Parameters
    ----------
    t : array_like, shape (n,)
        Times since charging [s].
    s_raw, s_shuf : array_like, shape (n,)
        Raw S and random-label baseline [dimensionless].
    path : str or os.PathLike
        Target ``.png`` file.
    s_shuf_std : array_like, shape (n,), optional
        Spread of the baseline, drawn as a ±1σ band.
    dpi : int
        Resolution.
    title : str, optional
        Axes title.

    Returns
    -------
    pathlib.Path
    """
    path = _check_path(path)
    t = _series("t", t)
    s_raw = _series("s_raw", s_raw, t.size)
    s_shuf = _series("s_shuf", s_shuf, t.size)
    fig = _figure((6.0, 3.8))
    ax = fig.add_subplot()
    ax.plot(t, s_raw, color=STRONG_COLOUR, label="$S_{raw}$")
    ax.plot(t, s_shuf, color="0.4", label="$S_{shuf}$")
    if s_shuf_std is not None:
        sd = _series("s_shuf_std", s_shuf_std, t.size)
        ax.fill_between(t, s_shuf - sd, s_shuf + sd, color="0.4", alpha=0.25, lw=0)
    ax.plot(t, s_raw - s_shuf, color="k", label=r"$\Delta S = S_{raw} - S_{shuf}$")
    ax.axhline(0.0, color="0.7", lw=0.8)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("S")
    ax.legend(fontsize=8)
    if title:
        ax.set_title(title)
    return _save(fig, path, dpi)


def plot_s_and_energy(t, s, e_over_eini, path, dpi=150, title=None):
    """Paper Fig. 4b: S(t) (red, left axis) and E/E_ini(t) (green, right axis).

    Parameters
    ----------
    t : array_like, shape (n,)
        Times since charging [s].
    s : array_like, shape (n,)
        Segregation parameter [dimensionless].
    e_over_eini : array_like, shape (n,)
        Electrostatic energy normalised by its t = 0 value [dimensionless]
        (use E_MI, physics.md §4).
    path : str or os.PathLike
        Target ``.png`` file.
    dpi : int
        Resolution.
    title : str, optional
        Axes title.

    Returns
    -------
    pathlib.Path
    """
    path = _check_path(path)
    t = _series("t", t)
    s = _series("s", s, t.size)
    e = _series("e_over_eini", e_over_eini, t.size)
    fig = _figure((6.0, 3.8))
    ax = fig.add_subplot()
    ax.plot(t, s, color=STRONG_COLOUR)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("S", color=STRONG_COLOUR)
    ax.tick_params(axis="y", colors=STRONG_COLOUR)
    ax_e = ax.twinx()
    ax_e.plot(t, e, color="tab:green")
    ax_e.set_ylabel("$E / E_{ini}$", color="tab:green")
    ax_e.tick_params(axis="y", colors="tab:green")
    if title:
        ax.set_title(title)
    return _save(fig, path, dpi)
