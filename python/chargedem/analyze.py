"""Ensemble analysis of a study directory: ``chargedem analyze STUDY_DIR``.

Everything is read from the run directories (``runs/<hash>/config.toml`` and ``timeseries.h5``
of every finished run listed in ``points.json``), never from the sweep's memory, and the steady
state is averaged over t >= ``average_from`` (paper: 300 s; default the study file's
``[analysis] average_from``, else each run's ``protocol.average_from``).

Per run (:func:`run_values`): ΔS_∞ (= S_raw − S_shuf, the quantity to compare with the paper's S),
S_∞ (raw), S_unsq, E_MI/E_ini, |ΔE_MI| = |E_MI(0) − E_MI,∞|, ΔE_2D, T_z, D_z, ⟨r_d⟩, the
height histograms. Per point (the runs of one point differ only in the seed): mean, standard
deviation (ddof = 1) and standard error over seeds (:func:`aggregate`). Then the fits of the paper
(:func:`fit_study`) and the figures (:mod:`chargedem.analysis.study_plots`).

Output (``STUDY_DIR/analysis/``): ``table.csv`` (one row per point and one per fit, units in the
column names and a ``unit`` column for fit parameters), ``analysis.json`` (everything, for the
report) and ``figures/*.png``.

Families. The φ × v_s figures use the points of the "main family": one geometry (3D walls where
the study has such points, else its most common dimension and boundary: a 2D or a Lees–Edwards
study; :func:`main_geometry`), charge scale 1 and the most common strong:weak ratio, no ``vary``
axis. The charge figures use every point of that geometry with the main ratio.
"""

from __future__ import annotations

import csv
import json
import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional

import numpy as np

from chargedem.sweep import ERROR_FILE, iter_runs, load_study_dir

ANALYSIS_DIR = "analysis"
FIGURES_DIR = "figures"

#: Per-run quantities: name -> (unit, description).
QUANTITIES = {
    "dS_inf": ("1", "ΔS_∞ = mean of S_raw − S_shuf over the window (compare with the paper's S_∞)"),
    "S_inf": ("1", "S_∞: mean of the raw S (paper Eq. 1) over the window"),
    "S_unsq_inf": ("1", "mean of the unsquared S over the window"),
    "E_rel": ("1", "E_MI/E_ini over the window"),
    "dE_abs": ("J", "|ΔE| = |E_MI(0) − E_MI,∞|"),
    "dE_2D": ("J", "E_2D,∞ − E_2D(0)"),
    "T_z": ("J", "T = Σ ½ m v_z² over free grains, window mean"),
    "D_z": ("m^2 s^-1", "D_z = MSD/t (paper's definition) in the window"),
    "r_d": ("m", "mean nearest-neighbour distance ⟨r_d⟩"),
    "max_overlap": ("1", "largest overlap / R̄ during production"),
}


@dataclass
class RunValues:
    """The steady-state values of one finished run."""

    hash: str
    seed: int
    key: dict
    values: dict
    t: np.ndarray
    dS_t: np.ndarray
    E_rel_t: np.ndarray
    hist_strong: np.ndarray  # summed over the window
    hist_weak: np.ndarray
    n_window: int
    average_from: float


def run_values(run_dir: Path, meta: dict, average_from: Optional[float] = None) -> RunValues:
    """Read one finished run and average over t >= average_from (default: its protocol.average_from)."""
    from chargedem.config import Config
    from chargedem.output import read_timeseries
    from chargedem.run import summarize

    cfg = Config.from_toml(run_dir / "config.toml")
    if average_from is not None:
        cfg = cfg.with_updates(**{"protocol.average_from": float(average_from)})
    data = read_timeseries(run_dir / "timeseries.h5")
    s = summarize(data, cfg)
    prod = data["production"]
    t = prod["t"]
    w = t >= cfg.protocol.average_from - 1e-9 * max(1.0, cfg.protocol.average_from)
    e0 = float(prod["E_MI"][0]) if t.size else float("nan")
    e_inf = float(np.mean(prod["E_MI"][w])) if np.any(w) else float("nan")

    def m(name):
        v = s[name]["mean"]
        return float("nan") if v is None else float(v)

    values = {
        "dS_inf": m("S_inf_delta"),
        "S_inf": m("S_inf_raw"),
        "S_unsq_inf": m("S_inf_unsq"),
        "E_rel": m("E_MI_rel"),
        "dE_abs": abs(e0 - e_inf),
        "dE_2D": m("dE_2D_J"),
        "T_z": m("T_z_J"),
        "D_z": float(s["D_z_m2_per_s"]) if s["D_z_m2_per_s"] is not None else float("nan"),
        "r_d": m("r_d_m"),
        "max_overlap": float(s["max_overlap_over_R_max"]),
    }
    return RunValues(hash=meta["hash"], seed=int(meta["seed"]), key=dict(meta["axes"]), values=values, t=np.asarray(t, float),
                     dS_t=np.asarray(prod["delta_S"], float), E_rel_t=np.asarray(prod["E_MI_rel"], float),
                     hist_strong=prod["hist_strong"][w].sum(axis=0) if np.any(w) else np.zeros(prod["hist_strong"].shape[1:]),
                     hist_weak=prod["hist_weak"][w].sum(axis=0) if np.any(w) else np.zeros(prod["hist_weak"].shape[1:]),
                     n_window=int(np.count_nonzero(w)), average_from=float(cfg.protocol.average_from))


@dataclass
class PointStats:
    """One point of the study: statistics over its seeds."""

    key: dict
    seeds: list
    hashes: list
    mean: dict
    sd: dict
    sem: dict
    t: np.ndarray = field(repr=False)
    dS_t: np.ndarray = field(repr=False)  # mean over seeds
    E_rel_t: np.ndarray = field(repr=False)
    hist_strong: np.ndarray = field(repr=False)  # mean per sample per slice over seeds and window
    hist_weak: np.ndarray = field(repr=False)
    average_from: float = 0.0  # start of the averaging window [s]

    @property
    def n(self) -> int:
        return len(self.seeds)

    def get(self, name: str) -> tuple[float, float, float]:
        return self.mean[name], self.sd[name], self.sem[name]


def _key_tuple(key: dict) -> tuple:
    return tuple(sorted(key.items()))


def aggregate(runs: list[RunValues]) -> list[PointStats]:
    """Group runs by point (all axes but the seed) and take mean, sd and standard error over seeds."""
    groups: dict[tuple, list[RunValues]] = {}
    for r in runs:
        groups.setdefault(_key_tuple(r.key), []).append(r)
    out = []
    for key, rs in groups.items():
        rs = sorted(rs, key=lambda r: r.seed)
        mean, sd, sem = {}, {}, {}
        for q in QUANTITIES:
            v = np.array([r.values[q] for r in rs], float)
            v = v[np.isfinite(v)]
            mean[q] = float(v.mean()) if v.size else float("nan")
            sd[q] = float(v.std(ddof=1)) if v.size > 1 else float("nan")
            sem[q] = sd[q] / math.sqrt(v.size) if v.size > 1 else float("nan")
        n_t = min(r.t.size for r in rs)
        n_w = sum(r.n_window for r in rs) or 1
        out.append(PointStats(key=dict(key), seeds=[r.seed for r in rs], hashes=[r.hash for r in rs], mean=mean, sd=sd, sem=sem,
                              t=rs[0].t[:n_t], dS_t=np.mean([r.dS_t[:n_t] for r in rs], axis=0), E_rel_t=np.mean([r.E_rel_t[:n_t] for r in rs], axis=0),
                              hist_strong=np.sum([r.hist_strong for r in rs], axis=0) / n_w, hist_weak=np.sum([r.hist_weak for r in rs], axis=0) / n_w,
                              average_from=max(r.average_from for r in rs)))
    out.sort(key=lambda p: tuple(str(v) if isinstance(v, str) else v for _, v in sorted(p.key.items())))
    return out


# -- selections ---------------------------------------------------------------------------------------------
def main_ratio(points: list[PointStats]) -> Optional[float]:
    ratios = [p.key["charge_ratio"] for p in points]
    return max(set(ratios), key=ratios.count) if ratios else None


def main_geometry(points: list[PointStats]) -> tuple[int, str]:
    """(dimension, boundary) of the main family: 3D walls where the study has such points (the paper's
    case), else the most common geometry (a 2D or a Lees–Edwards study); (3, "walls") for no points."""
    counts: dict[tuple[int, str], int] = {}
    for p in points:
        g = (int(p.key["dimension"]), str(p.key["boundary"]))
        counts[g] = counts.get(g, 0) + 1
    if not counts or (3, "walls") in counts:
        return 3, "walls"
    return max(sorted(counts), key=lambda g: counts[g])


def main_family(points: list[PointStats], dimension: Optional[int] = None, boundary: Optional[str] = None) -> list[PointStats]:
    """Charge scale 1, the main ratio, no vary axis, in ``dimension`` and ``boundary`` (default: :func:`main_geometry`)."""
    if dimension is None or boundary is None:
        d, b = main_geometry(points)
        dimension = d if dimension is None else dimension
        boundary = b if boundary is None else boundary
    r = main_ratio(points)
    return [p for p in points if p.key["dimension"] == dimension and p.key["boundary"] == boundary and math.isclose(p.key["charge_scale"], 1.0)
            and p.key["charge_ratio"] == r and not any(k.startswith("vary.") for k in p.key)]


def by_phi(points: list[PointStats]) -> dict[float, list[PointStats]]:
    out: dict[float, list[PointStats]] = {}
    for p in points:
        out.setdefault(p.key["phi"], []).append(p)
    return {phi: sorted(ps, key=lambda p: p.key["v_s"]) for phi, ps in sorted(out.items())}


def nearest(values, target: float) -> Optional[float]:
    values = list(values)
    return min(values, key=lambda v: abs(v - target)) if values else None


# -- fits ----------------------------------------------------------------------------------------------------
def _try(fn, *args, **kw):
    """Run a fit; None (with the reason) when the data cannot support it."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return fn(*args, **kw), None
    except (ValueError, RuntimeError, np.linalg.LinAlgError) as e:
        return None, f"{type(e).__name__}: {e}"


def _curve(ps: list[PointStats], q: str = "dS_inf"):
    v = np.array([p.key["v_s"] for p in ps], float)
    m = np.array([p.mean[q] for p in ps], float)
    sd = np.array([p.sd[q] for p in ps], float)
    ok = np.isfinite(m)
    return v[ok], m[ok], sd[ok]


def fit_study(points: list[PointStats], options) -> dict[str, Any]:
    """Every fit of the paper that the points allow; each entry is a dict (``None`` values and a ``reason`` where not possible)."""
    from chargedem.analysis.fits import (PAPER_COLLAPSE_2D, PAPER_COLLAPSE_3D, fit_collapsed_segregation_model, fit_linear, fit_quadratic, fit_segregation_model,
                                         optimum, scaled_collapse)

    dim, bnd = main_geometry(points)
    fam = main_family(points)
    curves = by_phi(fam)
    fits: dict[str, Any] = {"phi": {}, "notes": [], "geometry": {"dimension": dim, "boundary": bnd}}
    # Optimum per φ.
    opt_phi, opt_v, opt_s = [], [], []
    for phi, ps in curves.items():
        v, s, _ = _curve(ps)
        entry: dict[str, Any] = {"v_s": v.tolist(), "dS_inf": s.tolist()}
        if v.size >= 1:
            o, why = _try(optimum, v, s)
            if o is not None:
                entry["optimum"] = o.to_dict()
                if not o.at_boundary:
                    opt_phi.append(phi)
                    opt_v.append(o.v_opt)
                    opt_s.append(o.s_opt)
        if v.size >= 3:
            f, why = _try(fit_segregation_model, v, s)
            entry["model"] = f.to_dict() if f is not None else {"reason": why}
        fits["phi"][str(phi)] = entry
    excluded = [phi for phi in curves if str(phi) in fits["phi"] and fits["phi"][str(phi)].get("optimum", {}).get("at_boundary")]
    if excluded:
        fits["notes"].append(f"optimum at the edge of the sampled v_s range (left out of the φ fits) for φ = {', '.join(f'{p:g}' for p in excluded)}")
    fits["optimal_points"] = {"phi": opt_phi, "v_opt": opt_v, "s_max": opt_s}
    lv, why_v = _try(fit_linear, opt_phi, opt_v) if len(opt_phi) >= 2 else (None, f"{len(opt_phi)} φ with an interior optimum (need 2)")
    ls, why_s = _try(fit_linear, opt_phi, opt_s) if len(opt_phi) >= 2 else (None, f"{len(opt_phi)} φ with an interior optimum (need 2)")
    fits["v_opt_vs_phi"] = lv.to_dict() if lv else {"reason": why_v}
    fits["s_max_vs_phi"] = ls.to_dict() if ls else {"reason": why_s}
    # Collapse: our (α, β) where both lines are positive over the sampled φ, else the paper's.
    all_phi = np.array([p.key["phi"] for p in fam], float)
    all_v = np.array([p.key["v_s"] for p in fam], float)
    all_s = np.array([p.mean["dS_inf"] for p in fam], float)
    ok = np.isfinite(all_s)
    paper_lines = PAPER_COLLAPSE_2D if dim == 2 else PAPER_COLLAPSE_3D
    ab_s, ab_v, source = paper_lines[0], paper_lines[1], "paper"
    if lv and ls and all_phi.size and np.all(lv.slope * all_phi + lv.intercept > 0) and np.all(ls.slope * all_phi + ls.intercept > 0):
        ab_s, ab_v, source = (ls.slope, ls.intercept), (lv.slope, lv.intercept), "ours"
    coll, why = _try(scaled_collapse, all_phi[ok], all_v[ok], all_s[ok], ab_s, ab_v) if ok.sum() else (None, "no points")
    if coll is not None:
        entry = {"alpha_beta_s": list(ab_s), "alpha_beta_v": list(ab_v), "scales_from": source, "x": coll.v_scaled.tolist(), "y": coll.s_scaled.tolist(),
                 "phi": all_phi[ok].tolist()}
        f3, why3 = _try(fit_segregation_model, coll.v_scaled, coll.s_scaled) if ok.sum() >= 3 else (None, "fewer than 3 points")
        f1, why1 = _try(fit_collapsed_segregation_model, coll.v_scaled, coll.s_scaled) if ok.sum() >= 2 else (None, "fewer than 2 points")
        entry["model"] = f3.to_dict() if f3 else {"reason": why3}
        entry["collapsed_model"] = f1.to_dict() if f1 else {"reason": why1}
        fits["collapse"] = entry
    else:
        fits["collapse"] = {"reason": why}
    # Reference φ: T quadratic, D_z linear, S and |ΔE| against v_s.
    phi_ref = nearest(curves, options.reference_phi)
    fits["reference_phi"] = phi_ref
    if phi_ref is not None:
        ps = curves[phi_ref]
        vT, T, _ = _curve(ps, "T_z")
        vD, D, _ = _curve(ps, "D_z")
        q, why = _try(fit_quadratic, vT, T) if vT.size >= 3 else (None, f"{vT.size} v_s values (need 3)")
        fits["T_vs_v"] = q.to_dict() if q else {"reason": why}
        d, why = _try(fit_linear, vD, D) if vD.size >= 2 else (None, f"{vD.size} v_s values (need 2)")
        fits["D_vs_v"] = d.to_dict() if d else {"reason": why}
        vS, S, _ = _curve(ps)
        vE, E, _ = _curve(ps, "dE_abs")
        if vS.size >= 3 and vE.size == vS.size and np.std(S) > 0 and np.std(E) > 0:
            fits["S_dE_correlation"] = float(np.corrcoef(S, E)[0, 1])
        f, why = _try(fit_segregation_model, vS, S) if vS.size >= 3 else (None, f"{vS.size} v_s values (need 3)")
        fits["model_reference_phi"] = f.to_dict() if f else {"reason": why}
    # Charge magnitudes: the optimum per (φ, charge scale).
    r = main_ratio(points)
    charged = [p for p in points if p.key["dimension"] == dim and p.key["boundary"] == bnd and p.key["charge_ratio"] == r
               and not any(k.startswith("vary.") for k in p.key)]
    charge: dict[str, Any] = {}
    for phi, ps in by_phi(charged).items():
        scales = sorted({p.key["charge_scale"] for p in ps})
        if len(scales) < 2:
            continue
        rows = []
        for sc in scales:
            v, s, sd = _curve([p for p in ps if p.key["charge_scale"] == sc])
            o, _ = _try(optimum, v, s) if v.size else (None, None)
            rows.append({"charge_scale": sc, "strong": sc * (r or 2.0), "weak": sc, "v_s": v.tolist(), "dS_inf": s.tolist(), "sd": sd.tolist(),
                         "optimum": o.to_dict() if o else None})
        charge[str(phi)] = rows
    fits["charge"] = charge
    fits["charge_phi"] = nearest([float(k) for k in charge], options.charge_phi)
    return fits


# -- the whole analysis --------------------------------------------------------------------------------------
@dataclass
class Analysis:
    study_dir: Path
    options: Any
    points: list[PointStats]
    fits: dict
    status: list[dict]
    figures: dict[str, str]
    average_from: Optional[float]
    skipped_figures: dict[str, str] = field(default_factory=dict)


def run_statuses(study_dir: Path) -> list[dict]:
    """One entry per planned point: hash, seed, axes, state (finished, failed, unfinished, missing) and error."""
    from chargedem.run import directory_state

    out = []
    for meta, d in iter_runs(study_dir):
        state = directory_state(d)
        entry = {"hash": meta["hash"], "seed": meta["seed"], "axes": meta["axes"], "grids": meta.get("grids", []), "error": None}
        if state == "finished":
            entry["state"] = "finished"
        elif (d / ERROR_FILE).exists():
            entry["state"] = "failed"
            try:
                e = json.loads((d / ERROR_FILE).read_text())
                entry["error"] = f"{e.get('type')}: {e.get('message')}"
            except ValueError:
                entry["error"] = "unreadable error.json"
        elif state == "unfinished":
            entry["state"] = "unfinished"
        else:
            entry["state"] = "missing"
        out.append(entry)
    return out


def analyze(study_dir: str | Path, average_from: Optional[float] = None, figures: bool = True) -> Analysis:
    """Analyse every finished run of ``study_dir``; writes ``analysis/`` and returns the :class:`Analysis`."""
    study_dir = Path(study_dir)
    study = load_study_dir(study_dir)
    options = study.spec.analysis
    window = average_from if average_from is not None else options.average_from
    status = run_statuses(study_dir)
    runs = [run_values(study_dir / "runs" / s["hash"], s, window) for s in status if s["state"] == "finished"]
    points = aggregate(runs)
    fits = fit_study(points, options)
    out = study_dir / ANALYSIS_DIR
    (out / FIGURES_DIR).mkdir(parents=True, exist_ok=True)
    a = Analysis(study_dir=study_dir, options=options, points=points, fits=fits, status=status, figures={}, average_from=window)
    if figures:
        from chargedem.analysis.study_plots import draw_study_figures

        a.figures, a.skipped_figures = draw_study_figures(a, out / FIGURES_DIR)
    write_table(a, out / "table.csv")
    from chargedem.io import atomic_write_text

    atomic_write_text(out / "analysis.json", json.dumps(_plain(to_dict(a)), indent=1, allow_nan=False) + "\n")
    return a


def to_dict(a: Analysis) -> dict:
    return {
        "average_from_s": a.average_from,
        "points": [{"key": p.key, "seeds": p.seeds, "hashes": p.hashes, "mean": p.mean, "sd": p.sd, "sem": p.sem,
                    "hist_strong": p.hist_strong.tolist(), "hist_weak": p.hist_weak.tolist()} for p in a.points],
        "units": {q: u for q, (u, _) in QUANTITIES.items()},
        "fits": a.fits,
        "status": a.status,
        "figures": a.figures,
        "skipped_figures": a.skipped_figures,
    }


def _plain(x):
    if isinstance(x, dict):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, np.ndarray):
        return _plain(x.tolist())
    if isinstance(x, np.generic):
        return _plain(x.item())
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


# -- the table -------------------------------------------------------------------------------------------------
#: Units of the fit parameters: fit -> {parameter: unit}.
FIT_UNITS = {
    "v_opt_vs_phi": {"slope": "2R/s", "intercept": "2R/s"},
    "s_max_vs_phi": {"slope": "1", "intercept": "1"},
    "collapse_model": {"a": "1", "b": "1", "c": "1", "v_star": "1", "s_max": "1"},
    "collapse_one_parameter": {"a": "1"},
    "model_reference_phi": {"a": "(2R/s)^-1", "b": "1", "c": "2R/s", "v_star": "2R/s", "s_max": "1"},
    "T_vs_v": {"a": "J (2R/s)^-2", "b": "J (2R/s)^-1", "c": "J"},
    "D_vs_v": {"slope": "m^2 s^-1 (2R/s)^-1", "intercept": "m^2 s^-1"},
}
PAPER = {"v_opt_vs_phi": {"slope": -170.0, "intercept": 107.0}, "s_max_vs_phi": {"slope": -0.4, "intercept": 0.28},
         "collapse_model": {"r_squared": 0.98}, "T_vs_v": {"r_squared": 0.92}}


def fit_rows(fits: dict) -> list[dict]:
    """(fit, parameter, value, error, unit, r_squared, n_points, paper) rows."""
    named = {
        "v_opt_vs_phi": fits.get("v_opt_vs_phi"),
        "s_max_vs_phi": fits.get("s_max_vs_phi"),
        "collapse_model": (fits.get("collapse") or {}).get("model"),
        "collapse_one_parameter": (fits.get("collapse") or {}).get("collapsed_model"),
        "model_reference_phi": fits.get("model_reference_phi"),
        "T_vs_v": fits.get("T_vs_v"),
        "D_vs_v": fits.get("D_vs_v"),
    }
    rows = []
    for name, f in named.items():
        if not f or "reason" in f:
            rows.append({"fit": name, "parameter": "", "value": "", "error": "", "unit": "", "r_squared": "", "n_points": "",
                         "paper": "", "note": (f or {}).get("reason", "not computed")})
            continue
        for par, unit in FIT_UNITS[name].items():
            rows.append({"fit": name, "parameter": par, "value": f.get(par), "error": f.get(f"{par}_err"), "unit": unit, "r_squared": f.get("r_squared"),
                         "n_points": f.get("n_points"), "paper": PAPER.get(name, {}).get(par, ""), "note": ""})
    return rows


def write_table(a: Analysis, path: Path) -> None:
    """``table.csv``: a row per point (kind = point) and a row per fit parameter (kind = fit)."""
    axes = ["dimension", "boundary", "phi", "v_s", "charge_scale", "charge_ratio"]
    extra = sorted({k for p in a.points for k in p.key if k.startswith("vary.")})
    qcols = []
    for q, (unit, _) in QUANTITIES.items():
        qcols += [f"{q}_mean [{unit}]", f"{q}_sd [{unit}]", f"{q}_sem [{unit}]"]
    fit_cols = ["fit", "parameter", "value", "error", "unit", "r_squared", "n_points", "paper", "note"]
    header = ["kind"] + [f"{c} [2R/s]" if c == "v_s" else c for c in axes] + extra + ["n_seeds", "seeds"] + qcols + fit_cols
    rows = []
    for p in a.points:
        row = {"kind": "point", "n_seeds": p.n, "seeds": " ".join(map(str, p.seeds))}
        for c in axes:
            row[f"{c} [2R/s]" if c == "v_s" else c] = p.key.get(c)
        for c in extra:
            row[c] = p.key.get(c, "")
        for q, (unit, _) in QUANTITIES.items():
            row[f"{q}_mean [{unit}]"] = p.mean[q]
            row[f"{q}_sd [{unit}]"] = p.sd[q]
            row[f"{q}_sem [{unit}]"] = p.sem[q]
        rows.append(row)
    for r in fit_rows(a.fits):
        rows.append({"kind": "fit", **r})
    from chargedem.io import atomic_path

    with atomic_path(path) as tmp:
        with open(tmp, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=header, restval="")
            w.writeheader()
            for row in rows:
                w.writerow({k: ("" if isinstance(v, float) and not math.isfinite(v) else ("" if v is None else v)) for k, v in row.items()})


__all__ = ["analyze", "Analysis", "PointStats", "RunValues", "run_values", "aggregate", "fit_study", "main_family", "main_geometry", "by_phi", "write_table",
           "run_statuses", "QUANTITIES"]
