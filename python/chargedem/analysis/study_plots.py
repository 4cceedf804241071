"""Headless PNG figures of a study, in the style of the paper (Figs. 2b, 3a, 3b, 4c, 5a–c, 6a–c).

Built on the helpers of :mod:`chargedem.analysis.plots` (matplotlib ``Figure`` without pyplot,
atomic writes). :func:`draw_study_figures` draws every figure the data allow and says why the
others were skipped. S means ΔS_∞ = S_raw − S_shuf throughout (physics.md §7); v_s is in 2R̄/s.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .plots import STRONG_COLOUR, WEAK_COLOUR, _figure, _save

FIGURES = {
    "fig2b_height_histograms": "Fig. 2b: strong and weak grains per height slice and their ratio at the reference point",
    "fig3a_s_of_t": "Fig. 3a: ΔS(t) per v_s at the reference φ, mean over seeds; black lines: ΔS_∞ over the window",
    "fig3b_phase_diagram": "Fig. 3b: phase diagram ΔS_∞(φ, v_s); red: the maximum per φ",
    "fig4c_s_and_energy": "Fig. 4c: ΔS_∞ and |ΔE| against v_s at the reference φ",
    "fig5a_s_vs_v": "Fig. 5a: ΔS_∞ against v_s per φ, error bars one standard deviation over seeds",
    "fig5b_optimum_vs_phi": "Fig. 5b: optimal v_s and max ΔS_∞ against φ with least-squares lines (dashed: the paper's)",
    "fig5c_collapse": "Fig. 5c: scaled collapse with the fit S ~ v/(a v² + b v + c)",
    "fig6a_charge": "Fig. 6a: ΔS_∞ against v_s for the charge magnitudes",
    "fig6b_charge_optimum": "Fig. 6b: optimal v_s against the charge magnitude",
    "fig6c_temperature_diffusion": "Fig. 6c: T against v_s with a quadratic fit; D_z against v_s with a linear fit",
    "fig4a_chain": "Fig. 4a: the 1D chain, alternating start and the ground states (exact)",
}


def _fmt_err(v, e, spec=".3g"):
    if v is None:
        return "n/a"
    if e is None or not math.isfinite(e):
        return format(v, spec)
    return f"{format(v, spec)} ± {format(e, '.2g')}"


def draw_study_figures(a, out: Path, dpi: int = 110) -> tuple[dict[str, str], dict[str, str]]:
    """Draw every figure into ``out``; returns ({name: file name}, {name: why skipped})."""
    from chargedem.analyze import by_phi, main_family, nearest

    drawn: dict[str, str] = {}
    skipped: dict[str, str] = {}
    fam = main_family(a.points)
    curves = by_phi(fam)
    fits = a.fits
    phi_ref = fits.get("reference_phi")

    def put(name, fn, *args):
        path = out / f"{name}.png"
        try:
            fn(*args, path, dpi)
            drawn[name] = path.name
        except _Skip as e:
            skipped[name] = str(e)

    put("fig2b_height_histograms", _fig2b, a, curves, phi_ref)
    put("fig3a_s_of_t", _fig3a, curves, phi_ref)
    put("fig3b_phase_diagram", _fig3b, curves, fits)
    put("fig4c_s_and_energy", _fig4c, curves, phi_ref)
    put("fig5a_s_vs_v", _fig5a, curves)
    put("fig5b_optimum_vs_phi", _fig5b, fits)
    put("fig5c_collapse", _fig5c, fits)
    put("fig6a_charge", _fig6a, fits)
    put("fig6b_charge_optimum", _fig6b, fits)
    put("fig6c_temperature_diffusion", _fig6c, curves, phi_ref, fits)
    put("fig4a_chain", _fig4a)
    _ = nearest
    return drawn, skipped


class _Skip(Exception):
    """The data do not allow this figure (the message says why)."""


def _fig2b(a, curves, phi_ref, path, dpi):
    from chargedem.analyze import nearest

    if phi_ref is None:
        raise _Skip("no finished point of the main family")
    ps = curves[phi_ref]
    v = nearest([p.key["v_s"] for p in ps], a.options.reference_v_s)
    p = next(p for p in ps if p.key["v_s"] == v)
    strong, weak = p.hist_strong, p.hist_weak
    n = strong.size
    x = np.arange(1, n + 1)
    fig = _figure((7.5, 3.2))
    ax1, ax2 = fig.subplots(1, 2)
    ax1.bar(x - 0.2, strong, 0.4, color=STRONG_COLOUR, label="strong")
    ax1.bar(x + 0.2, weak, 0.4, color=WEAK_COLOUR, label="weak")
    ax1.set_xlabel("height slice (bottom to top)")
    ax1.set_ylabel("grains per slice")
    ax1.legend(fontsize=8)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(weak > 0, strong / np.where(weak > 0, weak, 1), np.nan)
    ax2.plot(x, ratio, "o-", color="k")
    ax2.axhline(1.0, color="0.6", lw=0.8)
    ax2.set_xlabel("height slice")
    ax2.set_ylabel("strong / weak")
    fig.suptitle(f"φ = {phi_ref:g}, v_s = {v:g}, {p.n} seed(s)", fontsize=10)
    _save(fig, path, dpi)


def _fig3a(curves, phi_ref, path, dpi):
    if phi_ref is None:
        raise _Skip("no finished point of the main family")
    ps = curves[phi_ref]
    fig = _figure((5.5, 3.8))
    ax = fig.add_subplot()
    cmap = _cmap(len(ps))
    for i, p in enumerate(ps):
        ax.plot(p.t, p.dS_t, color=cmap[i], lw=1, label=f"v_s = {p.key['v_s']:g}")
        if p.t.size:  # S_∞ over its averaging window, as the paper's black lines
            ax.hlines(p.mean["dS_inf"], max(p.average_from, p.t[0]), p.t[-1], color="k", lw=0.8)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(r"$\Delta S$")
    ax.set_title(f"φ = {phi_ref:g}", fontsize=10)
    ax.legend(fontsize=7, ncol=2)
    _save(fig, path, dpi)


def _cmap(n):
    from matplotlib import colormaps

    cm = colormaps["viridis"]
    return [cm(x) for x in np.linspace(0, 0.9, max(n, 1))]


def _fig3b(curves, fits, path, dpi):
    if len(curves) < 1 or sum(len(v) for v in curves.values()) < 2:
        raise _Skip("fewer than 2 points of the main family")
    phis = sorted(curves)
    vs = sorted({p.key["v_s"] for ps in curves.values() for p in ps})
    grid = np.full((len(phis), len(vs)), np.nan)
    for i, phi in enumerate(phis):
        for p in curves[phi]:
            grid[i, vs.index(p.key["v_s"])] = p.mean["dS_inf"]
    fig = _figure((6.0, 3.8))
    ax = fig.add_subplot()
    m = ax.pcolormesh(np.arange(len(vs) + 1) - 0.5, np.arange(len(phis) + 1) - 0.5, np.ma.masked_invalid(grid), cmap="viridis", shading="flat")
    fig.colorbar(m, ax=ax, label=r"$\Delta S_\infty$")
    for i, phi in enumerate(phis):
        row = grid[i]
        if np.any(np.isfinite(row)):
            j = int(np.nanargmax(row))
            ax.plot(j, i, "o", color="red", ms=8, mec="k")
    ax.set_xticks(range(len(vs)), [f"{v:g}" for v in vs])
    ax.set_yticks(range(len(phis)), [f"{p:g}" for p in phis])
    ax.set_xlabel(r"$v_s$ [$2\bar R$/s]")
    ax.set_ylabel(r"$\phi$")
    _save(fig, path, dpi)


def _fig4c(curves, phi_ref, path, dpi):
    if phi_ref is None or len(curves[phi_ref]) < 2:
        raise _Skip("fewer than 2 v_s at the reference φ")
    ps = curves[phi_ref]
    v = [p.key["v_s"] for p in ps]
    fig = _figure((5.5, 3.6))
    ax = fig.add_subplot()
    ax.errorbar(v, [p.mean["dS_inf"] for p in ps], yerr=[_z(p.sem["dS_inf"]) for p in ps], fmt="o-", color="tab:red", capsize=3)
    ax.set_xlabel(r"$v_s$ [$2\bar R$/s]")
    ax.set_ylabel(r"$\Delta S_\infty$", color="tab:red")
    ax2 = ax.twinx()
    ax2.errorbar(v, [p.mean["dE_abs"] for p in ps], yerr=[_z(p.sem["dE_abs"]) for p in ps], fmt="s-", color="tab:blue", capsize=3)
    ax2.set_ylabel(r"$|\Delta E_{MI}|$ [J]", color="tab:blue")
    ax.set_xscale("log")
    ax.set_title(f"φ = {phi_ref:g} (error bars: standard error)", fontsize=10)
    _save(fig, path, dpi)


def _z(x):
    return 0.0 if x is None or not math.isfinite(x) else x


def _fig5a(curves, path, dpi):
    if not curves or max(len(ps) for ps in curves.values()) < 2:
        raise _Skip("no φ with 2 or more v_s")
    fig = _figure((5.5, 3.8))
    ax = fig.add_subplot()
    cm = _cmap(len(curves))
    for i, (phi, ps) in enumerate(curves.items()):
        ax.errorbar([p.key["v_s"] for p in ps], [p.mean["dS_inf"] for p in ps], yerr=[_z(p.sd["dS_inf"]) for p in ps], fmt="o-", capsize=3,
                    color=cm[i], label=f"φ = {phi:g}")
    ax.set_xscale("log")
    ax.set_xlabel(r"$v_s$ [$2\bar R$/s]")
    ax.set_ylabel(r"$\Delta S_\infty$")
    ax.legend(fontsize=8)
    ax.set_title("error bars: standard deviation over seeds", fontsize=9)
    _save(fig, path, dpi)


def _fig5b(fits, path, dpi):
    pts = fits.get("optimal_points") or {}
    if len(pts.get("phi", [])) < 1:
        raise _Skip("no φ with an interior optimum of ΔS_∞(v_s)")
    phi = np.array(pts["phi"])
    fig = _figure((8.0, 3.4))
    ax1, ax2 = fig.subplots(1, 2)
    xs = np.linspace(min(0.5, phi.min()), max(0.6, phi.max()), 50)
    for ax, ys, key, paper, lab in ((ax1, pts["v_opt"], "v_opt_vs_phi", (-170, 107), r"optimal $v_s$ [$2\bar R$/s]"),
                                    (ax2, pts["s_max"], "s_max_vs_phi", (-0.4, 0.28), r"max $\Delta S_\infty$")):
        ax.plot(phi, ys, "o", color="tab:red")
        f = fits.get(key) or {}
        if "slope" in f:
            ax.plot(xs, f["slope"] * xs + f["intercept"], "k-",
                    label=f"ours: α = {_fmt_err(f['slope'], f.get('slope_err'))}, β = {_fmt_err(f['intercept'], f.get('intercept_err'))}")
        ax.plot(xs, paper[0] * xs + paper[1], "k--", lw=0.8, label=f"paper: ({paper[0]:g}, {paper[1]:g})")
        ax.set_xlabel(r"$\phi$")
        ax.set_ylabel(lab)
        ax.legend(fontsize=7)
    _save(fig, path, dpi)


def _fig5c(fits, path, dpi):
    from chargedem.analysis.fits import segregation_model

    c = fits.get("collapse") or {}
    if "x" not in c or len(c["x"]) < 2:
        raise _Skip(c.get("reason", "fewer than 2 points"))
    x, y, phi = np.array(c["x"]), np.array(c["y"]), np.array(c["phi"])
    fig = _figure((5.5, 3.8))
    ax = fig.add_subplot()
    cm = _cmap(len(set(phi.tolist())))
    for i, ph in enumerate(sorted(set(phi.tolist()))):
        sel = phi == ph
        ax.plot(x[sel], y[sel], "o", color=cm[i], label=f"φ = {ph:g}")
    m = c.get("model") or {}
    if "a" in m:
        xs = np.geomspace(max(x.min() * 0.8, 1e-3), x.max() * 1.2, 200)
        ax.plot(xs, segregation_model(xs, m["a"], m["b"], m["c"]), "k-", label=f"v/(a v² + b v + c), R² = {m['r_squared']:.3f}")
    ax.set_xscale("log")
    ab_s, ab_v = c["alpha_beta_s"], c["alpha_beta_v"]
    ax.set_xlabel(rf"$v_s / ({ab_v[0]:.3g}\phi + {ab_v[1]:.3g})$")
    ax.set_ylabel(rf"$\Delta S_\infty / ({ab_s[0]:.3g}\phi + {ab_s[1]:.3g})$")
    src = "our linear fits" if c["scales_from"] == "ours" else "the paper's lines"
    ax.set_title(f"scales from {src} (paper: R² = 0.98)", fontsize=9)
    ax.legend(fontsize=7)
    _save(fig, path, dpi)


def _fig6a(fits, path, dpi):
    ch = fits.get("charge") or {}
    phi = fits.get("charge_phi")
    if phi is None:
        raise _Skip("no φ with two or more charge magnitudes")
    rows = ch[str(phi)]
    fig = _figure((5.5, 3.8))
    ax = fig.add_subplot()
    colours = ["tab:red", "tab:green", "tab:blue", "tab:purple", "tab:orange"]
    for i, r in enumerate(rows):
        ax.errorbar(r["v_s"], r["dS_inf"], yerr=[_z(s) for s in r["sd"]], fmt="o-", capsize=3, color=colours[i % len(colours)],
                    label=f"{r['strong']:g} : {r['weak']:g}")
    ax.set_xscale("log")
    ax.set_xlabel(r"$v_s$ [$2\bar R$/s]")
    ax.set_ylabel(r"$\Delta S_\infty$")
    ax.set_title(f"φ = {phi:g}, strong : weak in units of q", fontsize=10)
    ax.legend(fontsize=8)
    _save(fig, path, dpi)


def _fig6b(fits, path, dpi):
    ch = fits.get("charge") or {}
    if not ch:
        raise _Skip("no φ with two or more charge magnitudes")
    fig = _figure((5.0, 3.6))
    ax = fig.add_subplot()
    cm = _cmap(len(ch))
    for i, (phi, rows) in enumerate(sorted(ch.items())):
        xs = [r["strong"] for r in rows if r["optimum"]]
        ys = [r["optimum"]["v_opt"] for r in rows if r["optimum"]]
        edge = [r["optimum"]["at_boundary"] for r in rows if r["optimum"]]
        ax.plot(xs, ys, "o-", color=cm[i], label=f"φ = {float(phi):g}")
        for x, y, e in zip(xs, ys, edge):
            if e:
                ax.plot(x, y, "x", color="k")
    ax.set_xlabel("charge magnitude of the strong grains [q]")
    ax.set_ylabel(r"optimal $v_s$ [$2\bar R$/s]")
    ax.set_title("x: optimum at the edge of the sampled range", fontsize=9)
    ax.legend(fontsize=8)
    _save(fig, path, dpi)


def _fig6c(curves, phi_ref, fits, path, dpi):
    if phi_ref is None or len(curves[phi_ref]) < 2:
        raise _Skip("fewer than 2 v_s at the reference φ")
    ps = curves[phi_ref]
    v = np.array([p.key["v_s"] for p in ps])
    fig = _figure((8.0, 3.4))
    ax1, ax2 = fig.subplots(1, 2)
    ax1.errorbar(v, [p.mean["T_z"] for p in ps], yerr=[_z(p.sd["T_z"]) for p in ps], fmt="o", color="tab:red", capsize=3)
    xs = np.linspace(0, v.max() * 1.05, 100)
    q = fits.get("T_vs_v") or {}
    if "a" in q:
        ax1.plot(xs, (q["a"] * xs + q["b"]) * xs + q["c"], "k-", label=f"quadratic, R² = {q['r_squared']:.3f} (paper 0.92)")
        ax1.legend(fontsize=7)
    ax1.set_xlabel(r"$v_s$ [$2\bar R$/s]")
    ax1.set_ylabel(r"$T = \sum \frac{1}{2} m v_z^2$ [J]")
    ax2.errorbar(v, [p.mean["D_z"] for p in ps], yerr=[_z(p.sd["D_z"]) for p in ps], fmt="o", color="tab:red", capsize=3)
    d = fits.get("D_vs_v") or {}
    if "slope" in d:
        ax2.plot(xs, d["slope"] * xs + d["intercept"], "k-", label=f"linear, R² = {d['r_squared']:.3f}")
        ax2.legend(fontsize=7)
    ax2.set_xlabel(r"$v_s$ [$2\bar R$/s]")
    ax2.set_ylabel(r"$D_z$ [m²/s]")
    fig.suptitle(f"φ = {phi_ref:g}", fontsize=10)
    _save(fig, path, dpi)


def _fig4a(path, dpi):
    from .chain import chain_json
    from .plots import plot_chain

    plot_chain(chain_json(), path, dpi=dpi)
