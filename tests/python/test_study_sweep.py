"""Sweeps on a LocalCluster of 2 workers; analysis and report of the result (one tiny study, reused)."""

from __future__ import annotations

import json
import os
import re
import socket
import time
from html.parser import HTMLParser
from pathlib import Path

import pytest

from chargedem.study import Study

# 2 phi x 2 v_s x 2 seeds of 1 s production, plus one point that cannot reach a steady state.
TINY = """
[study]
name = "tiny"
base_preset = "smoke"

[base.protocol]
production_time = 1.0
average_from = 0.5
[base.output]
figures = false
checkpoint_interval = 0.5

[[grid]]
name = "grid"
phi = [0.52, 0.56]
v_s = [5, 20]
seeds = 2

[[grid]]
name = "bad"
phi = [0.54]
v_s = [10]
set = { "protocol.max_shear_time" = 0.5, "protocol.temperature_tolerance" = 1e-9 }

[analysis]
reference_phi = 0.56
reference_v_s = 5
"""


@pytest.fixture(scope="module")
def client():
    from dask.distributed import Client

    from chargedem.sweep import _local_cluster

    cluster = _local_cluster(2, None)
    c = Client(cluster)
    yield c
    c.close()
    cluster.close()


@pytest.fixture(scope="module")
def swept(tmp_path_factory, client):
    """(study, study_dir, first result, second result, resumed hash); one point was killed mid-way before the sweep."""
    from chargedem.run import RunInterrupted, directory_state, run
    from chargedem.sweep import prepare_study_dir, sweep

    study = Study.from_toml_string(TINY, source="tiny.toml")
    d = tmp_path_factory.mktemp("study") / "tiny"
    points = prepare_study_dir(study, d)
    killed = next(p for p in points if "grid" in p.grids)
    kdir = d / "runs" / killed.hash
    with pytest.raises(RunInterrupted):
        run(killed.config, kdir, quiet=True, abort_after_sample=4)  # stops without a checkpoint, as a SIGKILL would
    assert directory_state(kdir) == "unfinished"
    seen = []
    t0 = time.perf_counter()
    first = sweep(study, d, client=client, on_result=lambda r, n, total: seen.append((n, total)))
    wall_first = time.perf_counter() - t0
    second = sweep(study, d, client=client)
    print(f"tiny sweep: {len(points)} runs in {wall_first:.1f} s on 2 workers")
    return study, d, first, second, killed.hash, seen


def test_first_sweep_runs_everything_and_records_the_failure(swept):
    study, d, first, _, killed, seen = swept
    c = first.counts()
    assert c["done"] == 7 and c["resumed"] == 1 and c["failed"] == 1 and c["skipped"] == 0
    assert [n for n, _ in seen] == list(range(1, 10)) and {t for _, t in seen} == {9}
    bad = next(r for r in first.results if r["status"] == "failed")
    assert "SteadyStateError" in bad["error"]
    err = json.loads((Path(bad["dir"]) / "error.json").read_text())
    assert err["type"] == "SteadyStateError" and "steady state" in err["message"] and err["traceback"]
    resumed = next(r for r in first.results if r["status"] == "resumed")
    assert resumed["hash"] == killed
    for p in study.points():
        rd = d / "runs" / p.hash
        assert json.loads((rd / "point.json").read_text())["hash"] == p.hash
        assert not (rd / "lock").exists()
        assert (rd / "summary.json").exists() == ("grid" in p.grids)
    sw = json.loads((d / "sweep.json").read_text())
    assert len(sw["results"]) == 9  # written by the last sweep (the second one, below)


def test_second_sweep_runs_nothing_new(swept):
    _, d, _, second, _, _ = swept
    c = second.counts()
    assert c["skipped"] == 8 and c["failed-before"] == 1
    assert c["done"] == c["resumed"] == c["failed"] == 0
    assert "SteadyStateError" in next(r for r in second.results if r["status"] == "failed-before")["error"]


def test_resumed_run_matches_an_uninterrupted_one(swept, tmp_path):
    from chargedem.config import Config
    from chargedem.output import read_timeseries
    from chargedem.run import run

    import numpy as np

    _, d, _, _, killed, _ = swept
    cfg = Config.from_toml(d / "runs" / killed / "config.toml")
    run(cfg, tmp_path / "ref", quiet=True)
    a = read_timeseries(d / "runs" / killed / "timeseries.h5")["production"]
    b = read_timeseries(tmp_path / "ref" / "timeseries.h5")["production"]
    np.testing.assert_array_equal(a["delta_S"], b["delta_S"])
    np.testing.assert_array_equal(a["T_z"], b["T_z"])


def test_study_directory_refuses_another_study(swept):
    from chargedem.sweep import SweepError, prepare_study_dir

    _, d, _, _, _, _ = swept
    other = Study.from_toml_string(TINY.replace('name = "tiny"', 'name = "other"'), source="other.toml")
    with pytest.raises(SweepError, match="holds study 'tiny'"):
        prepare_study_dir(other, d)


def test_locks(tmp_path):
    from chargedem.sweep import LockBusy, RunLock, lock_owner, run_point

    d = tmp_path / "run"
    d.mkdir()
    # A lock left by a dead process on this host is taken over.
    (d / "lock").write_text(json.dumps({"host": socket.gethostname(), "pid": 2**22 + 12345, "since": 0}))
    lock = RunLock(d, heartbeat=0.05)
    lock.acquire()
    assert lock.took_over["pid"] == 2**22 + 12345
    assert lock_owner(d)["pid"] == os.getpid()
    # A live owner keeps it; a task for the same directory reports "busy" and touches nothing.
    with pytest.raises(LockBusy):
        RunLock(d).acquire(wait=0.1, poll=0.05)
    res = run_point(str(d), "", {"hash": "x"}, lock_wait=0.1)
    assert res["status"] == "busy" and not (d / "config.toml").exists()
    time.sleep(0.2)
    assert lock_owner(d)["age_s"] < 0.2  # the heartbeat refreshes it
    lock.release()
    assert lock_owner(d) is None
    # A lock from another host whose heartbeat stopped is stale.
    (d / "lock").write_text(json.dumps({"host": "elsewhere", "pid": 1, "since": 0}))
    old = time.time() - 1000
    os.utime(d / "lock", (old, old))
    lock = RunLock(d, stale_after=60)
    lock.acquire()
    assert lock.took_over["host"] == "elsewhere"
    lock.release()


@pytest.fixture(scope="module")
def analysed(swept):
    from chargedem.analyze import analyze

    return analyze(swept[1], average_from=0.5)


def test_analysis_from_the_run_directories(swept, analysed):
    from chargedem.analyze import analyze

    _, d, _, _, _, _ = swept
    a = analysed
    assert len(a.points) == 4 and all(p.n == 2 for p in a.points)
    p = a.points[0]
    assert set(p.mean) >= {"dS_inf", "S_inf", "E_rel", "dE_abs", "T_z", "D_z"}
    assert p.sem["T_z"] == pytest.approx(p.sd["T_z"] / 2**0.5)
    states = {s["state"] for s in a.status}
    assert states == {"finished", "failed"}
    lines = (d / "analysis" / "table.csv").read_text().splitlines()
    header = lines[0].split(",")
    assert "dS_inf_mean [1]" in header and "T_z_sd [J]" in header and "D_z_sem [m^2 s^-1]" in header and "v_s [2R/s]" in header
    kinds = [line.split(",")[0] for line in lines[1:]]
    assert kinds.count("point") == 4 and kinds.count("fit") >= 7
    for name in a.figures.values():
        assert (d / "analysis" / "figures" / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert {"fig3a_s_of_t", "fig3b_phase_diagram", "fig5a_s_vs_v", "fig2b_height_histograms", "fig4a_chain"} <= set(a.figures)
    assert "fig6a_charge" in a.skipped_figures  # no charge grid in this study
    # A different window changes the averages, read again from disk.
    b = analyze(d, average_from=0.0, figures=False)
    assert b.points[0].mean["T_z"] != a.points[0].mean["T_z"]


class _Refs(HTMLParser):
    def __init__(self):
        super().__init__()
        self.refs = []

    def handle_starttag(self, tag, attrs):
        for k, v in attrs:
            if k in ("src", "href") and v is not None:
                self.refs.append(v)


def test_report_references_only_files_that_exist(swept, analysed):
    from chargedem.report import Part, write_report

    _, d, _, _, _, _ = swept
    a = analysed
    path = write_report(d / "report.html", [Part("tiny-3d", "tiny study", analysis=a, notes=("trimmed",)), Part("tiny-2d", "2D", reason="dimension = 2 is not supported")],
                        scale="test")
    text = path.read_text()
    parser = _Refs()
    parser.feed(text)
    assert len(parser.refs) >= len(a.figures)
    for ref in parser.refs:
        if ref.startswith("data:image/png;base64,"):
            continue
        assert not re.match(r"^[a-z]+://", ref), f"network reference {ref}"
        assert (path.parent / ref).is_file(), ref
    assert "not run" in text and "25381/630" in text
    assert "-0.4 φ + 0.28" in text and "-170 φ + 107" in text and "-0.53 φ + 0.45" in text and "-360 φ + 300" in text


def test_cli_analyze(swept):
    from typer.testing import CliRunner

    from chargedem.cli import app

    _, d, _, _, _, _ = swept
    r = CliRunner().invoke(app, ["analyze", str(d), "--no-figures"])
    assert r.exit_code == 0, r.output
    assert "4 points from 8 finished runs of 9" in r.output


def test_cli_sweep_again_runs_nothing(swept):
    from typer.testing import CliRunner

    from chargedem.cli import app

    _, d, _, _, _, _ = swept
    r = CliRunner().invoke(app, ["sweep", str(d / "study.toml"), "--out", str(d), "--quiet"])
    assert r.exit_code == 1, r.output  # the failed point is reported again
    assert "0 done, 0 resumed, 8 already finished, 0 failed, 1 failed before" in r.output


def test_reproduce_runs_nothing_new_and_writes_the_report(swept, tmp_path, monkeypatch):
    import chargedem.reproduce as rp
    from chargedem.study import bundled_studies

    _, d, _, _, _, _ = swept
    out = tmp_path / "repro"
    out.mkdir()
    (out / "quick-3d").symlink_to(d, target_is_directory=True)  # the tiny study stands in for quick-3d
    # The tiny study stands in for quick-3d; quick-2d and quick-lees-edwards are left out (real
    # sweeps are too long for the default run), so their parts report "no bundled study file".
    studies = {k: v for k, v in bundled_studies().items() if k not in ("quick-2d", "quick-lees-edwards")}
    studies["quick-3d"] = d / "study.toml"
    monkeypatch.setattr(rp, "bundled_studies", lambda: studies)
    seen = []
    path = rp.reproduce("quick", out, retry_failed=False, on_result=lambda n, r, k, t: seen.append(r["status"]), log=lambda m: None)
    assert sorted(set(seen)) == ["failed-before", "skipped"]
    text = path.read_text()
    assert path == out / "report.html"
    assert "not run: " in text and "no bundled study file" in text and "lees-edwards" in text
    parser = _Refs()
    parser.feed(text)
    assert parser.refs and all(r.startswith("data:image/png;base64,") for r in parser.refs)


def test_reproduce_no_run_reports_what_is_there(tmp_path):
    from chargedem.reproduce import reproduce

    path = reproduce("quick", tmp_path / "empty", no_run=True, log=lambda m: None)
    text = path.read_text()
    assert "not swept yet" in text and "25381/630" in text


def test_worker_killed_mid_run_is_rescheduled_and_resumed(tmp_path, client):
    """SIGKILL the worker that owns a run: Dask reschedules the task, which takes over the stale lock and resumes."""
    import signal
    import threading

    from chargedem.sweep import lock_owner, sweep

    study = Study.from_toml_string(TINY.split("[[grid]]")[0] + '[[grid]]\nname = "one"\nv_s = [10]\nseeds = [11]\n', source="one.toml")
    d = tmp_path / "one"
    out = {}
    th = threading.Thread(target=lambda: out.setdefault("res", sweep(study, d, client=client)))
    th.start()
    (p,) = study.points()
    rd = d / "runs" / p.hash
    deadline = time.monotonic() + 120
    killed = None
    while time.monotonic() < deadline and killed is None:
        info = lock_owner(rd) if rd.exists() else None
        if info is not None and (rd / "checkpoint.h5").exists():
            os.kill(info["pid"], signal.SIGKILL)
            killed = info["pid"]
        time.sleep(0.05)
    th.join(timeout=240)
    assert killed is not None and not th.is_alive()
    (r,) = out["res"].results
    assert r["status"] == "resumed" and r["pid"] != killed
    assert (rd / "summary.json").exists() and not (rd / "lock").exists()
