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
    assert "6 runs" in r.output and "lees-edwards" in r.output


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
    assert r.exit_code == 2 and "quick, paper" in r.output
