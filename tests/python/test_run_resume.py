"""A stopped run continues with ``--resume`` and gives the same result as an uninterrupted one, bit
for bit: after a kill without warning (rows and frames written after the last checkpoint are
dropped), after SIGKILL of the command line, and after SIGINT (which writes a checkpoint).

The stopped runs draw no figures (``output.figures = false``): figures take most of a smoke
run's wall time, do not enter the comparison, and are tested on the reference run."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import h5py
import pytest

from chargedem.output import read_timeseries
from chargedem.presets import smoke
from chargedem.run import RunInterrupted, read_checkpoint, resume, run
from conftest import assert_runs_identical

NO_FIGURES = {"output.figures": False}


def _production_rows(path) -> int:
    try:
        return len(read_timeseries(path)["production"]["t"])
    except (OSError, KeyError):
        return 0


def test_killed_run_resumes_bit_identically(smoke_run, tmp_path):
    reference, _ = smoke_run
    out = tmp_path / "run"
    # Checkpoints fall on samples 0, 5, 10, ...; stop without warning after sample 13.
    with pytest.raises(RunInterrupted):
        run(smoke().with_updates(**NO_FIGURES), out, quiet=True, preset="smoke", abort_after_sample=13)
    assert not (out / "summary.json").exists()
    # The time series of the stopped run is readable and holds the rows past the checkpoint.
    assert _production_rows(out / "timeseries.h5") == 14
    sim, state = read_checkpoint(out / "checkpoint.h5")
    assert state.stage == "production" and sim.step_count - state.charge_step == 10 * 2000
    summary = resume(out, quiet=True)
    assert summary["status"] == "finished"
    assert_runs_identical(reference, out)


def _chargedem(*args, **kw) -> subprocess.Popen:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.Popen([sys.executable, "-m", "chargedem", *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, **kw)


def _wait_for_rows(proc, path, rows: int, timeout: float = 120.0) -> None:
    t0 = time.monotonic()
    while _production_rows(path) < rows:
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() - t0 < timeout, "the run did not get far enough in time"
        time.sleep(0.02)


def test_sigkill_of_the_command_line_then_resume(smoke_run, tmp_path):
    reference, _ = smoke_run
    out = tmp_path / "run"
    proc = _chargedem("run", "--preset", "smoke", "--out", str(out), "--quiet", "--set", "output.figures=false")
    _wait_for_rows(proc, out / "timeseries.h5", 7)
    proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=30)
    assert not (out / "summary.json").exists(), "the run finished before it was killed"
    assert resume(out, quiet=True)["status"] == "finished"
    assert_runs_identical(reference, out)


def test_sigint_writes_a_checkpoint_and_says_how_to_resume(smoke_run, tmp_path):
    reference, _ = smoke_run
    out = tmp_path / "run"
    proc = _chargedem("run", "--preset", "smoke", "--out", str(out), "--quiet", "--set", "output.figures=false")
    _wait_for_rows(proc, out / "timeseries.h5", 3)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert f"--resume {out}" in err
    with h5py.File(out / "checkpoint.h5") as f:
        stage = str(f["pipeline"].attrs["stage"])
    assert stage in ("production", "done")
    if stage == "done":
        pytest.skip("the run reached its end before SIGINT arrived")
    assert resume(out, quiet=True)["status"] == "finished"
    assert_runs_identical(reference, out)


def test_resume_with_coulomb_forces_is_bit_identical(tmp_path):
    """The production configuration (P3M on, adaptive updates): the Coulomb state is checkpointed too."""
    cfg = smoke().with_updates(**{
        "electrostatics.enabled": True,
        "electrostatics.accuracy": 1e-3,
        "protocol.production_time": 0.5,
        "protocol.average_from": 0.2,
        "observables.msd_block": 0.2,
        "output.trajectory_interval": 0.2,
        "output.checkpoint_interval": 0.2,
        **NO_FIGURES,
    })
    ref = run(cfg, tmp_path / "ref", quiet=True)
    assert ref["electrostatics"]["enabled"] and ref["electrostatics"]["method"] == "p3m"
    out = tmp_path / "run"
    with pytest.raises(RunInterrupted):
        run(cfg, out, quiet=True, abort_after_sample=3)  # last checkpoint at sample 2
    assert resume(out, quiet=True)["status"] == "finished"
    assert_runs_identical(tmp_path / "ref", out)
