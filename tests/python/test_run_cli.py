"""``chargedem run`` on bad input and faults: one clear line each, and nothing destroyed."""

from __future__ import annotations

import hashlib
import shutil
import subprocess
import sys

import pytest

from chargedem import Config, ConfigError
from chargedem.presets import PRESETS, preset, smoke
from chargedem.run import RunError, SteadyStateError, resolve, resume, run


def chargedem_subprocess(*args: str) -> subprocess.CompletedProcess:
    """The real command line, in a new process."""
    return subprocess.run([sys.executable, "-m", "chargedem", *args], capture_output=True, text=True, timeout=300)


def chargedem(*args: str) -> subprocess.CompletedProcess:
    """The command line in this process (typer's runner; no start-up cost)."""
    from typer.testing import CliRunner

    from chargedem.cli import app

    r = CliRunner().invoke(app, list(args))
    if r.exception is not None and not isinstance(r.exception, SystemExit):
        raise r.exception
    return subprocess.CompletedProcess(args, r.exit_code, r.stdout, r.stderr)


def tree_digest(path) -> dict:
    return {str(p.relative_to(path)): hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(path.rglob("*")) if p.is_file()}


def one_error_line(p: subprocess.CompletedProcess) -> str:
    assert p.returncode == 2, (p.stdout, p.stderr)
    lines = [line for line in p.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), p.stderr
    return lines[0]


@pytest.mark.parametrize(
    "toml, expected",
    [
        ("[protocol]\nsteady_windws = 3\n", "unknown key 'protocol.steady_windws'"),
        ("[preparation]\nphi = 0.7\n", "preparation.phi = 0.7"),
        ("[shear]\nv_s = -1\n", "shear.v_s = -1"),
        ("[shear]\nv_s = 0\n", "shear.v_s = 0 is not allowed"),
        ("[charges]\nq = -5e-14\n", "charges.q = -5e-14"),
        ("[charges]\nstrong = 1.0\nweak = 2.0\n", "charges.strong = 1.0 must be > charges.weak = 2.0"),
        ("[charges]\nsplit = \"half\"\n", "charges.split = 'half'"),
        ("[protocol]\nproduction_time = 0\n", "protocol.production_time = 0"),
        ("[observables]\ninterval = 0.3\n", "protocol.production_time = 500.0 s is not allowed: it must be a whole multiple of observables.interval = 0.3 s"),
        ("[observables]\ninterval = 1.00001\n", "observables.interval = 1.00001 s is not allowed: it must be a whole number"),
        ("[output]\ncheckpoint_interval = 2.5\n", "output.checkpoint_interval = 2.5 s is not allowed"),
    ],
)
def test_bad_config_gives_one_line_and_creates_nothing(tmp_path, toml, expected):
    cfg = tmp_path / "bad.toml"
    cfg.write_text(toml)
    out = tmp_path / "out"
    # The first case goes through a real process (exit status and stderr as a shell sees them).
    invoke = chargedem_subprocess if "steady_windws" in toml else chargedem
    line = one_error_line(invoke("run", str(cfg), "--out", str(out), "--quiet"))
    assert expected in line
    assert not out.exists()


def test_presets_resolve_and_18pc_says_why_it_is_not_the_default():
    for name in PRESETS:
        resolve(preset(name))
    assert preset("paper-3d") == Config()
    assert preset("paper-3d-18pC").charges.q == 1.8e-11
    assert "cannot give the paper's" in PRESETS["paper-3d-18pC"].__doc__
    with pytest.raises(ConfigError, match="preset 'nope' does not exist"):
        preset("nope")


def test_finished_run_is_refused_without_overwrite(smoke_run, tmp_path):
    reference, _ = smoke_run
    out = tmp_path / "run"
    shutil.copytree(reference, out)
    (out / "notes.txt").write_text("mine")
    before = tree_digest(out)
    line = one_error_line(chargedem("run", "--preset", "smoke", "--out", str(out), "--quiet"))
    assert "already holds a finished run; pass --overwrite" in line
    line = one_error_line(chargedem("run", "--resume", str(out), "--quiet"))
    assert "finished run; there is nothing to resume" in line
    assert tree_digest(out) == before
    # --overwrite replaces the run's files and keeps the others; --set changes one value.
    p = chargedem("run", "--preset", "smoke", "--out", str(out), "--overwrite", "--quiet", "--set", "observables.n_shuffles=10", "--set", "output.figures=false")
    assert p.returncode == 0, p.stderr
    after = tree_digest(out)
    assert after["notes.txt"] == before["notes.txt"]
    assert after["timeseries.h5"] != before["timeseries.h5"]
    assert Config.from_toml(out / "config.toml").observables.n_shuffles == 10
    assert "; preset smoke with --set observables.n_shuffles=10 output.figures=false" in (out / "config.toml").read_text()


def test_unfinished_run_needs_resume_and_a_corrupt_checkpoint_is_named(smoke_run, tmp_path):
    reference, _ = smoke_run
    out = tmp_path / "run"
    shutil.copytree(reference, out)
    (out / "summary.json").unlink()
    line = one_error_line(chargedem("run", "--preset", "smoke", "--out", str(out), "--quiet"))
    assert f"holds an unfinished run; continue it with --resume {out}" in line
    data = (out / "checkpoint.h5").read_bytes()
    (out / "checkpoint.h5").write_bytes(data[: len(data) // 3])
    before = tree_digest(out)
    line = one_error_line(chargedem("run", "--resume", str(out), "--quiet"))
    assert "checkpoint.h5 is corrupt or truncated" in line and "unchanged" in line
    assert tree_digest(out) == before


def test_edited_config_is_refused_on_resume(smoke_run, tmp_path):
    reference, _ = smoke_run
    out = tmp_path / "run"
    shutil.copytree(reference, out)
    (out / "summary.json").unlink()
    text = (out / "config.toml").read_text().replace("n_shuffles = 20", "n_shuffles = 21")
    (out / "config.toml").write_text(text)
    before = tree_digest(out)
    with pytest.raises(RunError, match="differs from the config stored"):
        resume(out, quiet=True)
    assert tree_digest(out) == before


def test_cli_argument_errors(tmp_path):
    assert "does not exist" in one_error_line(chargedem("run", "--resume", str(tmp_path / "nothing")))
    assert "not both" in one_error_line(chargedem("run", "x.toml", "--preset", "smoke"))
    assert "give a CONFIG file or --preset NAME (presets: paper-3d," in one_error_line(chargedem("run"))
    assert "config file does not exist" in one_error_line(chargedem("run", str(tmp_path / "x.toml"), "--out", str(tmp_path / "o")))
    assert "--set" in one_error_line(chargedem("run", "--preset", "smoke", "--set", "novalue", "--out", str(tmp_path / "o")))
    assert not (tmp_path / "o").exists()


def test_a_bed_that_cannot_settle_fails_with_the_reason(tmp_path):
    cfg = smoke().with_updates(**{"preparation.settle_max_time": 0.05})
    with pytest.raises(RunError, match="preparation failed: settling did not finish.*settle_max_time = 0.05 s"):
        run(cfg, tmp_path / "run", quiet=True)


def test_a_shear_that_never_settles_fails_loudly_at_the_cap(tmp_path):
    cfg = smoke().with_updates(**{"protocol.max_shear_time": 0.5, "protocol.temperature_tolerance": 1e-6, "output.figures": False})
    with pytest.raises(SteadyStateError, match=r"did not reach a steady state within protocol.max_shear_time = 0.5 s.*temperature_tolerance = 1e-06"):
        run(cfg, tmp_path / "run", quiet=True)
    # The pre-shear windows are kept for diagnosis.
    from chargedem.output import read_timeseries

    pre = read_timeseries(tmp_path / "run" / "timeseries.h5")["preshear"]
    assert len(pre["t"]) == 2 and not pre["agree"].any()
