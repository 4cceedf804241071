"""The study's fits recover known parameters from synthetic ensembles; the chain model in the report."""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest

from chargedem.analyze import QUANTITIES, RunValues, aggregate, fit_study
from chargedem.analysis.fits import collapsed_segregation_model
from chargedem.study import AnalysisOptions

ALPHA_S, BETA_S = -0.4, 0.28  # max S = α φ + β
ALPHA_V, BETA_V = -170.0, 107.0  # optimal v_s = α φ + β
SHAPE = 0.3  # a of the collapsed model
T_ABC = (2e-12, 5e-12, 1e-11)  # T = a v² + b v + c [J]
D_SLOPE, D_ICPT = 4e-9, 1e-9  # D_z = slope v + intercept [m²/s]


def _run(phi, v, scale, seed, rng, noise):
    s = (ALPHA_S * phi + BETA_S) * collapsed_segregation_model(v / (ALPHA_V * phi + BETA_V), SHAPE)
    if scale != 1.0:  # charge magnitude: the optimum moves as v_opt ∝ scale
        s = (ALPHA_S * phi + BETA_S) * collapsed_segregation_model(v / ((ALPHA_V * phi + BETA_V) * scale), SHAPE)
    vals = {q: 0.0 for q in QUANTITIES}
    vals.update(dS_inf=s + noise * rng.standard_normal(), T_z=(T_ABC[0] * v + T_ABC[1]) * v + T_ABC[2], D_z=D_SLOPE * v + D_ICPT, E_rel=1 - s / 10,
                dE_abs=s * 1e-12)
    key = {"dimension": 3, "boundary": "walls", "phi": phi, "v_s": v, "charge_scale": scale, "charge_ratio": 2.0}
    t = np.linspace(0, 10, 11)
    return RunValues(hash=f"{phi}-{v}-{scale}-{seed}", seed=seed, key=key, values=vals, t=t, dS_t=s * (1 - np.exp(-t)), E_rel_t=np.ones_like(t),
                     hist_strong=np.ones(10), hist_weak=np.ones(10), n_window=5, average_from=5.0)


@pytest.fixture(scope="module")
def fits():
    rng = np.random.default_rng(1)
    v = np.geomspace(1, 60, 31)
    runs = [_run(phi, x, 1.0, seed, rng, 1e-5) for phi in (0.50, 0.52, 0.55, 0.56, 0.58) for x in v for seed in (0, 1)]
    runs += [_run(0.56, x, sc, seed, rng, 1e-5) for sc in (0.5, 1.5) for x in v for seed in (0, 1)]
    points = aggregate(runs)
    return points, fit_study(points, AnalysisOptions(reference_phi=0.55, charge_phi=0.56))


def test_seed_statistics(fits):
    points, _ = fits
    p = points[0]
    assert p.n == 2 and p.seeds == [0, 1]
    assert p.sem["dS_inf"] == pytest.approx(p.sd["dS_inf"] / np.sqrt(2))


def test_lines_in_phi_recover_alpha_beta(fits):
    _, f = fits
    vo, sm = f["v_opt_vs_phi"], f["s_max_vs_phi"]
    assert vo["slope"] == pytest.approx(ALPHA_V, rel=0.03) and vo["intercept"] == pytest.approx(BETA_V, rel=0.03)
    assert sm["slope"] == pytest.approx(ALPHA_S, rel=0.03) and sm["intercept"] == pytest.approx(BETA_S, rel=0.03)
    assert vo["slope_err"] > 0 and vo["n_points"] == 5


def test_collapse_and_model(fits):
    _, f = fits
    c = f["collapse"]
    assert c["scales_from"] == "ours"
    assert c["model"]["r_squared"] > 0.995
    assert c["collapsed_model"]["a"] == pytest.approx(SHAPE, rel=0.05)
    m = f["model_reference_phi"]
    assert m["v_star"] == pytest.approx(ALPHA_V * 0.55 + BETA_V, rel=0.01)
    assert m["s_max"] == pytest.approx(ALPHA_S * 0.55 + BETA_S, rel=0.01)


def test_temperature_and_diffusion(fits):
    _, f = fits
    q = f["T_vs_v"]
    assert (q["a"], q["b"], q["c"]) == pytest.approx(T_ABC, rel=1e-6)
    assert q["r_squared"] == pytest.approx(1.0)
    d = f["D_vs_v"]
    assert d["slope"] == pytest.approx(D_SLOPE, rel=1e-6) and d["intercept"] == pytest.approx(D_ICPT, rel=1e-6)


def test_charge_optimum_scales_with_charge(fits):
    _, f = fits
    assert f["charge_phi"] == 0.56
    rows = f["charge"]["0.56"]
    v_opt = [r["optimum"]["v_opt"] for r in rows]
    expected = (ALPHA_V * 0.56 + BETA_V) * np.array([0.5, 1.0, 1.5])
    np.testing.assert_allclose(v_opt, expected, rtol=0.03)
    assert [r["strong"] for r in rows] == [1.0, 2.0, 3.0]


def test_claims_on_synthetic_data(fits):
    from chargedem.analyze import Analysis
    from chargedem.report import claims_3d

    points, f = fits
    a = Analysis(study_dir=None, options=AnalysisOptions(), points=points, fits=f, status=[], figures={}, average_from=5.0)
    verdicts = {c.text.split(" (")[0]: c.verdict for c in claims_3d(a)}
    assert verdicts["The maximum S_∞ decreases linearly with φ"] == "supported"
    assert verdicts["The optimal v_s decreases linearly with φ"] == "supported"
    assert verdicts["Larger charges raise the optimal v_s"] == "supported"
    assert verdicts["S_∞ depends non-monotonically on v_s: maximal at a moderate shear velocity"] == "supported"
    assert verdicts["T is fitted well by a quadratic in v_s"] == "supported"


def test_chain_ground_state():
    from chargedem.analysis.chain import ground_states
    from chargedem.report import claim_chain

    g = ground_states(10, 5)
    assert g.energy_exact == Fraction(25381, 630)
    assert set(g.sequences) == {"2121121122", "2211211212", "2211121122", "2211211122"}
    c = claim_chain()
    assert c.verdict == "supported" and "25381/630" in c.evidence and "4 degenerate" in c.evidence


def _geometry_runs(dimension, boundary, lines, phis, rng, noise=1e-5, v=None, amplitude=1.0, offset=0.0):
    """Synthetic runs of one geometry whose optimum lines are ``lines`` = ((α_s, β_s), (α_v, β_v))."""
    (a_s, b_s), (a_v, b_v) = lines
    out = []
    for phi in phis:
        for x in (np.geomspace(1, 120, 25) if v is None else v):
            for seed in (0, 1):
                s = amplitude * (a_s * phi + b_s) * collapsed_segregation_model(x / (a_v * phi + b_v), SHAPE) + offset
                vals = {q: 0.0 for q in QUANTITIES}
                vals.update(dS_inf=s + noise * rng.standard_normal(), T_z=1.0, D_z=1.0, E_rel=1.0, dE_abs=0.0)
                key = {"dimension": dimension, "boundary": boundary, "phi": phi, "v_s": float(x), "charge_scale": 1.0, "charge_ratio": 2.0}
                t = np.linspace(0, 10, 11)
                out.append(RunValues(hash=f"{dimension}{boundary}{phi}-{x}-{seed}", seed=seed, key=key, values=vals, t=t, dS_t=s * (1 - np.exp(-t)),
                                     E_rel_t=np.ones_like(t), hist_strong=np.ones(10), hist_weak=np.ones(10), n_window=5, average_from=5.0))
    return out


def test_a_2d_study_is_its_own_main_family_with_the_papers_2d_lines():
    """A study of 2D points only: the fits use them (not an empty 3D family), and the 2D claims
    carry the paper's 2D numbers."""
    from chargedem.analyze import Analysis, main_geometry
    from chargedem.analysis.fits import PAPER_COLLAPSE_2D
    from chargedem.report import claims_3d

    rng = np.random.default_rng(2)
    points = aggregate(_geometry_runs(2, "walls", PAPER_COLLAPSE_2D, (0.72, 0.76, 0.80), rng))
    assert main_geometry(points) == (2, "walls")
    f = fit_study(points, AnalysisOptions(reference_phi=0.76))
    assert f["geometry"] == {"dimension": 2, "boundary": "walls"}
    assert f["v_opt_vs_phi"]["slope"] == pytest.approx(-360.0, rel=0.03)
    assert f["s_max_vs_phi"]["slope"] == pytest.approx(-0.53, rel=0.03)
    a = Analysis(study_dir=None, options=AnalysisOptions(reference_phi=0.76), points=points, fits=f, status=[], figures={}, average_from=5.0)
    claims = claims_3d(a, dimension=2)
    assert all(c.text.startswith("2D: ") for c in claims)
    by_text = {c.text.split(" (")[0]: c for c in claims}
    assert by_text["2D: The optimal v_s decreases linearly with φ"].verdict == "supported"
    assert "α = -360" in next(c.text for c in claims if "optimal v_s decreases" in c.text)
    assert not any("charges raise" in c.text for c in claims)


def _le_analysis(amplitude, rng, noise):
    from chargedem.analyze import Analysis

    v = (2.0, 10.0, 45.0)
    lines = ((-0.4, 0.28), (-170.0, 107.0))
    pts = aggregate(_geometry_runs(3, "lees-edwards", lines, (0.55,), rng, noise=noise, v=v, amplitude=amplitude))
    return Analysis(study_dir=None, options=AnalysisOptions(), points=pts, fits=fit_study(pts, AnalysisOptions()), status=[], figures={}, average_from=5.0)


@pytest.mark.parametrize("amplitude, expected", [(0.0, "supported"), (1.0, "not supported")])
def test_lees_edwards_claim_compares_with_the_walled_bed(amplitude, expected):
    """LE ΔS_∞ at zero where the walled bed segregates: supported; LE segregating like the walls: not supported."""
    from chargedem.analyze import Analysis
    from chargedem.report import claim_lees_edwards

    rng = np.random.default_rng(3)
    walled_pts = aggregate(_geometry_runs(3, "walls", ((-0.4, 0.28), (-170.0, 107.0)), (0.55,), rng, noise=1e-3, v=(2.0, 10.0, 45.0)))
    walled = Analysis(study_dir=None, options=AnalysisOptions(), points=walled_pts, fits=fit_study(walled_pts, AnalysisOptions()), status=[], figures={},
                      average_from=5.0)
    le = _le_analysis(amplitude, rng, noise=1e-3)
    c = claim_lees_edwards(le, walled)
    assert c.verdict == expected, c.evidence
    assert "walls" in c.evidence and "v_s = 10" in c.evidence
    # Without a walled bed to compare with, a null LE result has no power: inconclusive.
    if amplitude == 0.0:
        assert claim_lees_edwards(le, None).verdict == "inconclusive"


def test_growth_claim_needs_a_positive_s_inf():
    """S(t) that moves but stays negative (anti-segregation) does not support "S grows until it saturates"."""
    from chargedem.analyze import Analysis
    from chargedem.report import claims_3d

    rng = np.random.default_rng(4)
    points = aggregate(_geometry_runs(3, "walls", ((-0.4, 0.28), (-170.0, 107.0)), (0.55,), rng, v=(2.0, 10.0, 45.0), amplitude=-1.0))
    a = Analysis(study_dir=None, options=AnalysisOptions(), points=points, fits=fit_study(points, AnalysisOptions()), status=[], figures={}, average_from=5.0)
    growth = next(c for c in claims_3d(a) if c.text.startswith("S grows with time"))
    assert growth.verdict == "not supported", growth.evidence


@pytest.mark.parametrize("offset, expected", [(0.0, "supported"), (-0.5, "not supported")])
def test_non_monotonic_claim_needs_a_positive_maximum(offset, expected):
    """An interior maximum of a ΔS_∞ that is negative everywhere (as the quick 2D strip gave) is no
    support for "maximal at a moderate shear velocity"; the same curve above zero is."""
    from chargedem.analyze import Analysis
    from chargedem.report import claims_3d

    rng = np.random.default_rng(5)
    points = aggregate(_geometry_runs(3, "walls", ((-0.4, 0.28), (-170.0, 107.0)), (0.55,), rng, v=(2.0, 10.0, 45.0), noise=1e-4, offset=offset))
    a = Analysis(study_dir=None, options=AnalysisOptions(), points=points, fits=fit_study(points, AnalysisOptions()), status=[], figures={}, average_from=5.0)
    claim = next(c for c in claims_3d(a) if c.text.startswith("S_∞ depends non-monotonically"))
    assert claim.verdict == expected, claim.evidence


def test_phi_line_through_two_points_is_reported_as_exact():
    """With two φ the lines of Fig. 5b pass through both points: the report must not print the
    R² = 1 of that fit as if it were a good fit, and the verdict stays inconclusive."""
    from chargedem.analyze import Analysis
    from chargedem.report import claims_3d

    rng = np.random.default_rng(7)
    for phis, exact in (((0.52, 0.58), True), ((0.52, 0.55, 0.58), False)):
        points = aggregate(_geometry_runs(3, "walls", ((-0.4, 0.28), (-170.0, 107.0)), phis, rng, v=(2.0, 10.0, 45.0), noise=1e-4))
        a = Analysis(study_dir=None, options=AnalysisOptions(), points=points, fits=fit_study(points, AnalysisOptions()), status=[], figures={}, average_from=5.0)
        claim = next(c for c in claims_3d(a) if c.text.startswith("The maximum S_∞ decreases linearly"))
        assert ("exact, no R²" in claim.evidence) is exact, claim.evidence
        assert ("R² = " in claim.evidence) is not exact, claim.evidence
        if exact:
            assert claim.verdict == "inconclusive"
