"""``report.html``: one self-contained page for a reproduction (``chargedem reproduce``).

Every figure is embedded as a base64 PNG data URI, there is no script, no style sheet and no
font from elsewhere, so the page opens in a browser with no server and no network. It holds the
numbers of our fits beside the paper's, a list of the paper's claims each with our measured
verdict, every figure, the run status and the table of points.

Verdicts: ``supported`` (the measurement agrees with the claim beyond its uncertainty),
``not supported`` (it contradicts it), ``inconclusive`` (the data are too few or too noisy to
say), ``not run`` (the study part does not exist yet in this chargedem).
"""

from __future__ import annotations

import base64
import datetime as _dt
import html
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Optional

from chargedem.analysis.study_plots import FIGURES

#: The paper's numbers (Yoshimatsu et al. 2017; physics.md §7).
PAPER_NUMBERS = {
    "3d_s_max": (-0.4, 0.28),
    "3d_v_opt": (-170.0, 107.0),
    "2d_s_max": (-0.53, 0.45),
    "2d_v_opt": (-360.0, 300.0),
    "collapse_r2": 0.98,
    "temperature_r2": 0.92,
}


@dataclass
class Part:
    """One study of a reproduction: its analysis, or why it was not run."""

    name: str
    title: str
    analysis: Any = None  # chargedem.analyze.Analysis
    reason: Optional[str] = None  # why not run
    notes: tuple = ()
    sweep: Optional[dict] = None  # counts of the last sweep


@dataclass
class Claim:
    text: str
    where: str
    verdict: str
    evidence: str


# -- verdicts ----------------------------------------------------------------------------------------------
def _f(x, spec=".3g"):
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "n/a"
    return format(x, spec)


def _pe(v, e, spec=".3g"):
    if v is None:
        return "n/a"
    if e is None or not math.isfinite(e):
        return _f(v, spec)
    return f"{_f(v, spec)} ± {_f(e, '.2g')}"


def _line_quality(f: dict) -> str:
    """R² and the point count of a line fit in φ; a line through two points is exact, so it gets
    neither an R² nor an uncertainty, and the text says so."""
    n = f.get("n_points")
    if n is not None and n <= 2:
        return f"through {n} φ: exact, no R² or uncertainty"
    return f"R² = {_f(f.get('r_squared'))}, {n} φ"


def claims_3d(a, dimension: int = 3) -> list[Claim]:
    """The paper's claims, each with the verdict of the analysis ``a``: all of them for the 3D walled
    study; for the 2D study (``dimension=2``, paper Fig. 5d) those of segregation, its
    non-monotonic v_s dependence, the two lines in φ (with the paper's 2D numbers) and the
    collapse, each text prefixed with "2D:"."""
    if dimension == 2:
        return [Claim("2D: " + c.text, f"Fig. 5d; {c.where}", c.verdict, c.evidence) for c in _claims_walled(a, 2)]
    return _claims_walled(a, 3)


def _claims_walled(a, dimension: int) -> list[Claim]:
    from chargedem.analyze import by_phi, main_family, nearest

    out: list[Claim] = []
    fits = a.fits
    curves = by_phi(main_family(a.points))
    phi_ref = fits.get("reference_phi")
    ps = curves.get(phi_ref, []) if phi_ref is not None else []

    # 1. Strong grains at the walls.
    if ps:
        v = nearest([p.key["v_s"] for p in ps], a.options.reference_v_s)
        p = next(p for p in ps if p.key["v_s"] == v)
        st, wk = p.hist_strong, p.hist_weak
        n = st.size
        outer = (st[0] + st[-1]) / max(wk[0] + wk[-1], 1e-300)
        mid = slice(n // 2 - 1, n // 2 + 1) if n >= 4 else slice(0, n)
        centre = st[mid].sum() / max(wk[mid].sum(), 1e-300)
        verdict = "supported" if outer > 1.05 * centre and outer > 1.0 else ("not supported" if outer < 0.95 * centre else "inconclusive")
        out.append(Claim("Strongly charged grains gather at the walls, weakly charged ones in the centre", f"Fig. 2b (φ = {phi_ref:g}, v_s = {v:g})",
                         verdict, f"strong/weak = {outer:.3f} in the two outer slices, {centre:.3f} in the central two ({p.n} seed(s); "
                         "a 5 % margin, no error estimate)"))
    else:
        out.append(Claim("Strongly charged grains gather at the walls", "Fig. 2b", "inconclusive", "no finished point"))

    # 2. S grows with time.
    if ps:
        best = max(ps, key=lambda p: p.mean["dS_inf"] if math.isfinite(p.mean["dS_inf"]) else -1)
        k = max(1, best.t.size // 10)
        early = float(best.dS_t[:k].mean()) if best.dS_t.size else float("nan")
        s_inf, sem = best.mean["dS_inf"], best.sem["dS_inf"]
        err = sem if math.isfinite(sem) else 0.0
        # Growth to a positive S_∞: both beyond twice the standard error; S_∞ below its early
        # value, or significantly negative (the weak grains at the walls), contradicts it.
        if s_inf > 2 * err and s_inf - early > 2 * err:
            verdict = "supported"
        elif s_inf <= early or s_inf < -2 * err:
            verdict = "not supported"
        else:
            verdict = "inconclusive"
        out.append(Claim("S grows with time until it saturates at S_∞", f"Fig. 3a (φ = {phi_ref:g}, v_s = {best.key['v_s']:g})", verdict,
                         f"ΔS over the first tenth of the run {early:+.4f}, ΔS_∞ = {_pe(s_inf, sem, '+.4f')} (standard error)"))

    # 3. Non-monotonic in v_s.
    if len(ps) >= 3:
        vals = [p.mean["dS_inf"] for p in ps]
        errs = [p.sem["dS_inf"] if math.isfinite(p.sem["dS_inf"]) else 0.0 for p in ps]
        k = max(range(len(vals)), key=lambda i: vals[i])
        interior = 0 < k < len(vals) - 1
        margin = min(vals[k] - vals[0] - 2 * math.hypot(errs[k], errs[0]), vals[k] - vals[-1] - 2 * math.hypot(errs[k], errs[-1])) if interior else -1
        # The claim is about the segregation: an interior maximum of a ΔS_∞ that is nowhere
        # positive beyond noise (the weak grains at the walls, or none) does not support it.
        positive = vals[k] > 2 * errs[k]
        if interior and margin > 0 and positive:
            verdict = "supported"
        elif not interior or vals[k] < -2 * errs[k]:
            verdict = "not supported"
        else:
            verdict = "inconclusive"
        out.append(Claim("S_∞ depends non-monotonically on v_s: maximal at a moderate shear velocity", f"Figs. 3b, 5a (φ = {phi_ref:g})", verdict,
                         f"maximum ΔS_∞ = {vals[k]:+.4f} at v_s = {ps[k].key['v_s']:g} " + ("(interior" if interior else "(at the edge")
                         + f" of v_s = {ps[0].key['v_s']:g}…{ps[-1].key['v_s']:g}); ends {vals[0]:+.4f}, {vals[-1]:+.4f}"
                         + ("" if positive else f"; the maximum is not a positive ΔS_∞ beyond 2 s.e. ({2 * errs[k]:.4f})")))
    else:
        out.append(Claim("S_∞ depends non-monotonically on v_s", "Figs. 3b, 5a", "inconclusive", f"{len(ps)} v_s at the reference φ (need 3)"))

    # 4. Energy.
    if len(ps) >= 3 and dimension == 3:
        best = max(ps, key=lambda p: p.mean["dS_inf"] if math.isfinite(p.mean["dS_inf"]) else -1)
        corr = fits.get("S_dE_correlation")
        e_rel, e_sem = best.mean["E_rel"], best.sem["E_rel"]
        drop = math.isfinite(e_rel) and e_rel < 1 - 2 * (e_sem if math.isfinite(e_sem) else 0)
        verdict = "supported" if drop and corr is not None and corr > 0.5 else ("not supported" if not drop or (corr is not None and corr < 0) else "inconclusive")
        out.append(Claim("The electrostatic energy falls as S grows, and |ΔE| behaves like S_∞", f"Figs. 4b, 4c (φ = {phi_ref:g})", verdict,
                         f"E_MI/E_ini = {_pe(e_rel, e_sem, '.5f')} at the maximum of ΔS_∞; correlation of ΔS_∞ and |ΔE| over v_s: {_f(corr, '.2f')}"))

    # 5, 6. Lines in φ.
    dk = f"{dimension}d"
    for key, text, paper in (("s_max_vs_phi", "The maximum S_∞ decreases linearly with φ", PAPER_NUMBERS[f"{dk}_s_max"]),
                             ("v_opt_vs_phi", "The optimal v_s decreases linearly with φ", PAPER_NUMBERS[f"{dk}_v_opt"])):
        f = fits.get(key) or {}
        if "slope" in f:
            s, e = f["slope"], f.get("slope_err")
            e = e if e is not None and math.isfinite(e) else float("nan")
            if math.isfinite(e):
                verdict = "supported" if s + 2 * e < 0 else ("not supported" if s - 2 * e > 0 else "inconclusive")
            else:
                verdict = "inconclusive"
            out.append(Claim(f"{text} (paper: α = {paper[0]:g}, β = {paper[1]:g})", "Fig. 5b", verdict,
                             f"ours: α = {_pe(s, e)}, β = {_pe(f['intercept'], f.get('intercept_err'))}, {_line_quality(f)}"))
        else:
            out.append(Claim(f"{text} (paper: α = {paper[0]:g}, β = {paper[1]:g})", "Fig. 5b", "inconclusive", f.get("reason", "not computed")))

    # 7. Collapse.
    c = fits.get("collapse") or {}
    m = c.get("model") or {}
    if "r_squared" in m and m["r_squared"] is not None:
        r2 = m["r_squared"]
        verdict = "supported" if r2 >= 0.9 else ("inconclusive" if r2 >= 0.7 else "not supported")
        out.append(Claim("Scaled by linear functions of φ, the curves collapse onto S ~ v/(a v² + b v + c) (paper: R² = 0.98)", "Fig. 5c", verdict,
                         f"R² = {r2:.3f} over {m['n_points']} points, scales from {'our' if c.get('scales_from') == 'ours' else 'the paper’s'} lines"))
    else:
        out.append(Claim("The scaled curves collapse onto S ~ v/(a v² + b v + c)", "Fig. 5c", "inconclusive", m.get("reason", c.get("reason", "not computed"))))

    if dimension == 2:
        return out

    # 8. Charge magnitudes.
    ch = fits.get("charge") or {}
    if ch:
        ev, mono = [], []
        for phi, rows in sorted(ch.items()):
            opts = [(r["strong"], r["optimum"]["v_opt"], r["optimum"]["at_boundary"]) for r in rows if r["optimum"]]
            ev.append(f"φ = {float(phi):g}: " + ", ".join(f"{s:g}q → {v:.3g}{' (edge)' if b else ''}" for s, v, b in opts))
            vs = [v for _, v, _ in opts]
            mono.append(all(b > a_ for a_, b in zip(vs, vs[1:])) if len(vs) >= 2 else None)
        known = [x for x in mono if x is not None]
        verdict = "supported" if known and all(known) else ("not supported" if known and not any(known) else "inconclusive")
        out.append(Claim("Larger charges raise the optimal v_s (competition of Coulomb and diffusional fluxes)", "Figs. 6a, 6b", verdict,
                         "optimal v_s by strong charge: " + "; ".join(ev)))
    else:
        out.append(Claim("Larger charges raise the optimal v_s", "Figs. 6a, 6b", "inconclusive", "no φ with two or more charge magnitudes"))

    # 9, 10. T and D_z.
    q = fits.get("T_vs_v") or {}
    if "r_squared" in q and q["r_squared"] is not None:
        r2 = q["r_squared"]
        out.append(Claim("T is fitted well by a quadratic in v_s (paper: R² = 0.92)", "Fig. 6c", "supported" if r2 >= 0.9 else ("inconclusive" if r2 >= 0.7 else "not supported"),
                         f"R² = {r2:.3f}; a = {_pe(q['a'], q.get('a_err'))} J, c = {_pe(q['c'], q.get('c_err'))} J"))
    else:
        out.append(Claim("T is quadratic in v_s (paper: R² = 0.92)", "Fig. 6c", "inconclusive", q.get("reason", "not computed")))
    d = fits.get("D_vs_v") or {}
    if "slope" in d:
        ok = d["slope"] > 0 and (d.get("r_squared") or 0) >= 0.8 and d["n_points"] >= 3
        out.append(Claim("D_z grows linearly with v_s", "Fig. 6c inset", "supported" if ok else ("not supported" if d["slope"] <= 0 and d["n_points"] >= 3 else "inconclusive"),
                         f"slope {_pe(d['slope'], d.get('slope_err'))} m²/s per 2R̄/s, R² = {_f(d.get('r_squared'))}, {d['n_points']} v_s"))
    else:
        out.append(Claim("D_z grows linearly with v_s", "Fig. 6c inset", "inconclusive", d.get("reason", "not computed")))
    return out


def claim_chain() -> Claim:
    from chargedem.analysis.chain import alternating_energy, ground_states

    g = ground_states()
    ends = all(s[0] == "2" and s[-1] == "2" for s in g.sequences)
    centre = all("2" in s[2:-2] for s in g.sequences)
    alt = alternating_energy()
    ok = ends and centre and g.energy < alt.energy
    return Claim("In the 1D chain, the lowest-energy orderings put strong charges at both ends but keep some in the centre (not fully de-mixed)", "Fig. 4a",
                 "supported" if ok else "not supported",
                 f"exact: E_min = {g.energy_exact} = {g.energy:.4f} k_e q²/a, {g.degeneracy} degenerate orderings ({', '.join(g.sequences)}), "
                 f"{len(g.distinct)} distinct up to mirroring; alternating start {alt.sequence}: {alt.energy_exact} = {alt.energy:.4f}")


def claim_lees_edwards(le, walled) -> Claim:
    """The control: with Lees–Edwards boundaries (no walls) ΔS_∞ stays at zero, where the walled bed
    at the same (φ, v_s) segregates. ``le``, ``walled``: analyses (``walled`` may be None)."""
    from chargedem.analyze import main_family

    text = "With Lees–Edwards boundaries (no walls) segregation does not occur"
    where = "text, §3"
    pts = main_family(le.points)
    if not pts:
        return Claim(text, where, "inconclusive", "no finished Lees–Edwards point")
    wall = {(p.key["phi"], p.key["v_s"]): p for p in (main_family(walled.points) if walled is not None else [])}
    rows, sig_le, sig_wall, powered = [], [], [], []
    for p in sorted(pts, key=lambda p: (p.key["phi"], p.key["v_s"])):
        m, e = p.mean["dS_inf"], p.sem["dS_inf"]
        if not math.isfinite(m):
            continue
        err = e if math.isfinite(e) else float("nan")
        sig_le.append(math.isfinite(err) and m > 2 * err)
        w = wall.get((p.key["phi"], p.key["v_s"]))
        txt = f"φ = {p.key['phi']:g}, v_s = {p.key['v_s']:g}: LE {_pe(m, e, '+.4f')}"
        if w is not None and math.isfinite(w.mean["dS_inf"]):
            we = w.sem["dS_inf"] if math.isfinite(w.sem["dS_inf"]) else float("nan")
            txt += f", walls {_pe(w.mean['dS_inf'], w.sem['dS_inf'], '+.4f')}"
            # The control has power where the walled bed segregates significantly more than LE.
            powered.append(math.isfinite(we) and math.isfinite(err) and w.mean["dS_inf"] - m > 2 * math.hypot(we, err))
            sig_wall.append(math.isfinite(we) and w.mean["dS_inf"] > 2 * we)
        rows.append(txt)
    if not rows:
        return Claim(text, where, "inconclusive", "no finite ΔS_∞ at a Lees–Edwards point")
    known = all(math.isfinite(p.sem["dS_inf"]) for p in pts)
    if any(sig_le):
        verdict = "not supported"
    elif known and any(powered):
        verdict = "supported"
    else:
        verdict = "inconclusive"
    why = ("ΔS_∞ ± standard error; supported when no LE point has ΔS_∞ > 2 s.e. and the walled bed segregates "
           "significantly more (by > 2 s.e.) at one of the same points at least")
    return Claim(text, where, verdict, "; ".join(rows) + f" ({why})")


# -- HTML ------------------------------------------------------------------------------------------------------
_CSS = """body{font-family:sans-serif;max-width:1100px;margin:1em auto;padding:0 1em;color:#222}
table{border-collapse:collapse;margin:.5em 0;font-size:90%}td,th{border:1px solid #bbb;padding:3px 6px;text-align:left;vertical-align:top}
th{background:#eee}.supported{background:#d9f2d9}.notsupported{background:#f7d4d4}.inconclusive{background:#fff3c4}.notrun{background:#e4e4e4}
figure{display:inline-block;margin:.5em;vertical-align:top;max-width:520px}figure img{max-width:100%}figcaption{font-size:85%}
.note{color:#555;font-size:90%}code{background:#f3f3f3}"""


def _img(path: Path) -> str:
    return "data:image/png;base64," + base64.b64encode(Path(path).read_bytes()).decode("ascii")


def _esc(x: Any) -> str:
    return html.escape(str(x), quote=True)


def _table(header: list[str], rows: list[list[Any]], classes: Optional[list[str]] = None) -> str:
    h = "<tr>" + "".join(f"<th>{_esc(c)}</th>" for c in header) + "</tr>"
    body = []
    for i, r in enumerate(rows):
        cls = f' class="{classes[i]}"' if classes and classes[i] else ""
        body.append(f"<tr{cls}>" + "".join(f"<td>{_esc(c)}</td>" for c in r) + "</tr>")
    return "<table>" + h + "".join(body) + "</table>"


def _geometry(a) -> tuple[int, str]:
    g = a.fits.get("geometry") or {}
    return int(g.get("dimension", 3)), str(g.get("boundary", "walls"))


def _part_of(parts: list[Part], dimension: int, boundary: str) -> Optional[Part]:
    """The first analysed part whose main family has this geometry."""
    return next((p for p in parts if p.analysis is not None and _geometry(p.analysis) == (dimension, boundary)), None)


def _numbers_table(parts: list[Part]) -> str:
    rows = []
    main = _part_of(parts, 3, "walls")
    fits = main.analysis.fits if main is not None else {}
    two_d = _part_of(parts, 2, "walls")
    fits_2d = two_d.analysis.fits if two_d is not None else {}

    def line(key, fits=fits):
        f = fits.get(key) or {}
        if "slope" not in f:
            return f.get("reason", "not computed")
        return f"{_pe(f['slope'], f.get('slope_err'))} φ + {_pe(f['intercept'], f.get('intercept_err'))}  ({_line_quality(f)})"

    a, b = PAPER_NUMBERS["3d_s_max"]
    rows.append(["3D max S_∞ against φ", f"{a:g} φ + {b:g}", line("s_max_vs_phi")])
    a, b = PAPER_NUMBERS["3d_v_opt"]
    rows.append(["3D optimal v_s against φ [2R̄/s]", f"{a:g} φ + {b:g}", line("v_opt_vs_phi")])
    c = (fits.get("collapse") or {}).get("model") or {}
    rows.append(["3D collapse, R² of S ~ v/(a v² + b v + c)", f"{PAPER_NUMBERS['collapse_r2']:g}",
                 f"{_f(c.get('r_squared'))} (a = {_pe(c.get('a'), c.get('a_err'))}, b = {_pe(c.get('b'), c.get('b_err'))}, c = {_pe(c.get('c'), c.get('c_err'))})"
                 if "a" in c else c.get("reason", "not computed")])
    q = fits.get("T_vs_v") or {}
    rows.append(["T against v_s, R² of the quadratic", f"{PAPER_NUMBERS['temperature_r2']:g}", _f(q.get("r_squared")) if "a" in q else q.get("reason", "not computed")])
    named = next((p for p in parts if "2d" in p.name), None)
    why = named.reason if named is not None and named.reason else "not run"
    a, b = PAPER_NUMBERS["2d_s_max"]
    rows.append(["2D max S_∞ against φ", f"{a:g} φ + {b:g}", line("s_max_vs_phi", fits_2d) if two_d is not None else why])
    a, b = PAPER_NUMBERS["2d_v_opt"]
    rows.append(["2D optimal v_s against φ [2R̄/s]", f"{a:g} φ + {b:g}", line("v_opt_vs_phi", fits_2d) if two_d is not None else why])
    c2 = (fits_2d.get("collapse") or {}).get("model") or {}
    if two_d is not None:
        rows.append(["2D collapse, R² of S ~ v/(a v² + b v + c)", "(Fig. 5d)", _f(c2.get("r_squared")) if "a" in c2 else c2.get("reason", "not computed")])
    from chargedem.analysis.chain import ground_states

    g = ground_states()
    rows.append(["1D chain ground state [k_e q²/a]", "two configurations (Fig. 4a)", f"{g.energy_exact} = {g.energy:.5f}, {g.degeneracy} orderings"])
    return _table(["quantity", "paper", "ours"], rows)


def _points_table(a) -> str:
    rows = []
    for p in a.points:
        k = p.key
        rows.append([f"{k['phi']:g}", f"{k['v_s']:g}", f"{k['charge_scale'] * k['charge_ratio']:g} : {k['charge_scale']:g}", f"{k['dimension']}D {k['boundary']}",
                     p.n, _pe(p.mean["dS_inf"], p.sd["dS_inf"], "+.4f"), _pe(p.mean["S_inf"], p.sd["S_inf"], ".4f"), _pe(p.mean["E_rel"], p.sd["E_rel"], ".5f"),
                     _pe(p.mean["dE_abs"], p.sd["dE_abs"]), _pe(p.mean["T_z"], p.sd["T_z"]), _pe(p.mean["D_z"], p.sd["D_z"])])
    return _table(["φ", "v_s [2R̄/s]", "strong : weak [q]", "geometry", "seeds", "ΔS_∞ (± sd)", "S_∞ raw", "E_MI/E_ini", "|ΔE_MI| [J]", "T [J]", "D_z [m²/s]"], rows)


def _status(a) -> str:
    counts: dict[str, int] = {}
    for s in a.status:
        counts[s["state"]] = counts.get(s["state"], 0) + 1
    text = ", ".join(f"{v} {k}" for k, v in sorted(counts.items()))
    failed = [s for s in a.status if s["state"] == "failed"]
    out = f"<p>Runs: {_esc(text)}.</p>"
    if failed:
        out += _table(["run", "point", "seed", "error"], [[s["hash"], ", ".join(f"{k} = {v}" for k, v in s["axes"].items()), s["seed"], s["error"]] for s in failed])
    return out


def _run_figures(a) -> list[tuple[Path, str]]:
    """The single-run figures (paper Figs. 2a and 4b) of the reference point's first seed, where drawn."""
    from chargedem.analyze import by_phi, main_family, nearest

    phi = a.fits.get("reference_phi")
    if phi is None:
        return []
    ps = by_phi(main_family(a.points))[phi]
    v = nearest([p.key["v_s"] for p in ps], a.options.reference_v_s)
    p = next(p for p in ps if p.key["v_s"] == v)
    run = a.study_dir / "runs" / p.hashes[0] / "figures"
    out = []
    for fname, caption in (("snapshot.png", "Fig. 2a: snapshot at the end of the run (strong red, weak faint blue)"),
                           ("s_and_energy.png", "Fig. 4b: ΔS(t) and E_MI/E_ini(t)")):
        if (run / fname).is_file():
            out.append((run / fname, f"{caption}; φ = {phi:g}, v_s = {v:g}, seed {p.seeds[0]}"))
    return out


def render(parts: list[Part], title: str, scale: str, chain_figure: Optional[Path] = None) -> str:
    """The HTML text of the report."""
    from chargedem import __version__

    main = _part_of(parts, 3, "walls")
    claims = claims_3d(main.analysis) if main is not None else []
    claims.append(claim_chain())
    le = _part_of(parts, 3, "lees-edwards") or next((p for p in parts if "lees" in p.name), None)
    if le is not None and le.analysis is not None:
        claims.append(claim_lees_edwards(le.analysis, main.analysis if main is not None else None))
    else:
        claims.append(Claim("With Lees–Edwards boundaries (no walls) segregation does not occur", "text, §3", "not run",
                            (le.reason if le is not None and le.reason else "no Lees–Edwards study in this reproduction")))
    two_d = _part_of(parts, 2, "walls") or next((p for p in parts if "2d" in p.name), None)
    if two_d is not None and two_d.analysis is not None:
        claims.extend(claims_3d(two_d.analysis, dimension=2))
    else:
        claims.append(Claim("2D simulations show the same segregation and collapse, with (−0.53, 0.45) and (−360, 300)", "Fig. 5d", "not run",
                            (two_d.reason if two_d is not None and two_d.reason else "no 2D study in this reproduction")))
    h = [f"<!DOCTYPE html><html lang=\"en\"><head><meta charset=\"utf-8\"><title>{_esc(title)}</title><style>{_CSS}</style></head><body>"]
    h.append(f"<h1>{_esc(title)}</h1>")
    h.append(f"<p class=\"note\">chargedem {__version__}, scale <b>{_esc(scale)}</b>, written {_dt.datetime.now().isoformat(timespec='seconds')}. "
             "Paper: Yoshimatsu, Araújo, Shinbrot, Herrmann (2017), <i>Segregation of charged particles in shear induced diffusion</i>. "
             "S means ΔS = S_raw − S_shuf (the raw S minus its random-label baseline; physics.md §7); v_s is in units of 2R̄/s.</p>")
    h.append("<h2>Study parts</h2><ul>")
    for p in parts:
        state = "analysed" if p.analysis is not None else f"not run: {p.reason}"
        h.append(f"<li><b>{_esc(p.title)}</b> (<code>{_esc(p.name)}</code>): {_esc(state)}")
        if p.notes:
            h.append("<ul>" + "".join(f"<li>{_esc(n)}</li>" for n in p.notes) + "</ul>")
        h.append("</li>")
    h.append("</ul>")
    h.append("<h2>Our numbers beside the paper's</h2>" + _numbers_table(parts))
    h.append("<h2>The paper's claims and our verdicts</h2>")
    h.append(_table(["claim", "where", "verdict", "evidence"], [[c.text, c.where, c.verdict, c.evidence] for c in claims],
                    [c.verdict.replace(" ", "") for c in claims]))
    for p in parts:
        if p.analysis is None:
            continue
        a = p.analysis
        h.append(f"<h2>{_esc(p.title)}</h2>")
        h.append(f"<p class=\"note\">Steady-state window: t ≥ {_esc(_f(a.average_from, 'g') if a.average_from is not None else 'each run’s protocol.average_from')} s.</p>")
        h.append(_status(a))
        for note in a.fits.get("notes", []):
            h.append(f"<p class=\"note\">{_esc(note)}</p>")
        figdir = a.study_dir / "analysis" / "figures"
        for name, caption in FIGURES.items():
            if name in a.figures and (figdir / a.figures[name]).is_file():
                h.append(f"<figure><img alt=\"{_esc(name)}\" src=\"{_img(figdir / a.figures[name])}\"><figcaption>{_esc(caption)}</figcaption></figure>")
        for name, caption in _run_figures(a):
            h.append(f"<figure><img alt=\"{_esc(name.name)}\" src=\"{_img(name)}\"><figcaption>{_esc(caption)}</figcaption></figure>")
        if a.skipped_figures:
            h.append("<p class=\"note\">Not drawn: " + "; ".join(f"{_esc(k)} ({_esc(v)})" for k, v in a.skipped_figures.items()) + "</p>")
        h.append("<h3>Points</h3>" + _points_table(a))
    h.append("</body></html>")
    return "\n".join(h)


def write_report(path: str | Path, parts: list[Part], title: str = "chargedem: reproduction of Yoshimatsu et al. (2017)", scale: str = "") -> Path:
    """Write the self-contained ``report.html``; returns its path."""
    from chargedem.io import atomic_write_text

    path = Path(path)
    atomic_write_text(path, render(parts, title, scale))
    path.chmod(0o644)
    return path


__all__ = ["write_report", "render", "Part", "Claim", "claims_3d", "claim_chain", "claim_lees_edwards", "PAPER_NUMBERS"]
