"""chargedem sweep / analyze / reproduce: argument handling (no runs)."""

from __future__ import annotations

from typer.testing import CliRunner

from chargedem.cli import app

runner = CliRunner()


def test_sweep_dry_run_lists_runs(tmp_path):
    study = tmp_path / "s.toml"
    study.write_text('[study]\nname = "s"\nbase_preset = "smoke"\n[[grid]]\nname = "g"\nv_s = [5, 20]\nseeds = 2\n')
    r = runner.invoke(app, ["sweep", str(study), "--out", str(tmp_path / "out"), "--dry-run"])
    assert r.exit_code == 0, r.output
    assert "s: 4 runs" in r.output and "new" in r.output
    assert not (tmp_path / "out").exists()


def test_sweep_dry_run_of_the_lees_edwards_control():
    r = runner.invoke(app, ["sweep", "quick-lees-edwards", "--dry-run"])
    assert r.exit_code == 0, r.output
    assert "4 runs" in r.output and "lees-edwards" in r.output


def test_sweep_refuses_an_unsupported_study(tmp_path):
    study = tmp_path / "s.toml"
    study.write_text('[study]\nname = "s"\n[[grid]]\nname = "g"\ndimension = [4]\n')
    r = runner.invoke(app, ["sweep", str(study), "--dry-run"])
    assert r.exit_code == 2
    assert "dimension = 4 is not supported by this chargedem" in r.output


def test_sweep_unknown_study():
    r = runner.invoke(app, ["sweep", "no-such-study"])
    assert r.exit_code == 2 and "bundled: " in r.output


def test_analyze_needs_a_study_directory(tmp_path):
    r = runner.invoke(app, ["analyze", str(tmp_path)])
    assert r.exit_code == 2 and "not a study directory" in r.output


def test_reproduce_scale_is_checked(tmp_path):
    r = runner.invoke(app, ["reproduce", "--scale", "huge", "--out", str(tmp_path / "r"), "--quiet"])
    assert r.exit_code == 2 and "quick, standard, paper" in r.output


def test_describe_fit_says_when_a_fit_is_exact():
    from chargedem.cli import describe_fit

    two = {"slope": 0.22, "intercept": -0.17, "slope_err": None, "intercept_err": None, "r_squared": 1.0, "n_points": 2}
    assert describe_fit("max dS_inf vs phi", two).endswith("R2 = 1.000 (through 2 points: exact, no uncertainty)")
    five = {"slope": 6.2e-9, "intercept": -2.9e-9, "slope_err": 3e-10, "intercept_err": 6.9e-9, "r_squared": 0.993, "n_points": 5}
    assert describe_fit("D_z vs v_s", five) == "D_z vs v_s: slope 6.2e-09 +- 3e-10, intercept -2.9e-09 +- 6.9e-09, R2 = 0.993, 5 points"
    parabola = {"a": 1.0, "b": 2.0, "c": 3.0, "r_squared": 1.0, "n_points": 3}
    assert describe_fit("T vs v_s (quadratic)", parabola) == "T vs v_s (quadratic): R2 = 1.000 (through 3 points: exact, no uncertainty)"
    assert describe_fit("optimal v_s vs phi", {"reason": "1 φ with an interior optimum (need 2)"}) == "optimal v_s vs phi: 1 φ with an interior optimum (need 2)"
