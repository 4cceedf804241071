"""The command line: validate and bench."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np

from chargedem.bench import run_bench
from conftest import small_config


def chargedem(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "chargedem", *args], capture_output=True, text=True, timeout=600)


def test_validate_json_lists_passing_cases():
    p = chargedem("validate", "--json")
    assert p.returncode == 0, p.stderr
    cases = json.loads(p.stdout)
    assert len(cases) >= 15
    for c in cases:
        assert set(c) >= {"name", "measured", "expected", "tolerance", "passed"}
        assert c["passed"] is True, c
    names = " ".join(c["name"] for c in cases)
    assert "restitution" in names and "angular momentum" in names and "mu F_n" in names


def test_bench_reports_rate_and_stages(tmp_path, monkeypatch):
    monkeypatch.setenv("CHARGEDEM_CACHE", str(tmp_path))
    r = run_bench(steps=200, repeats=2, config=small_config())
    assert r["model"] == "mechanics" and r["n_particles"] == 150
    assert r["steps_per_second"] > 0
    assert r["ns_per_particle_step"] == 1e9 / (r["steps_per_second"] * 150)
    assert set(r["stages"]) == {"neighbors", "contacts", "electrostatics real-space", "electrostatics mesh", "integration", "observables", "other"}
    assert r["stages"]["electrostatics real-space"] == 0.0 and r["stages"]["electrostatics mesh"] == 0.0
    assert r["stages"]["contacts"] > 0
    # 200 steps are shorter than the production sampling interval (1 s = 20 000 steps): no rows.
    assert r["observables_interval_steps"] == 20_000 and r["observables_samples"] == 0
    # The prepared state is cached: a second bench does not prepare again.
    cached = list(tmp_path.glob("bench-*.h5"))
    assert len(cached) == 1
    mtime = cached[0].stat().st_mtime_ns
    run_bench(steps=10, repeats=1, config=small_config())
    assert cached[0].stat().st_mtime_ns == mtime


def test_bench_takes_the_production_observables_on_their_schedule(tmp_path, monkeypatch):
    """The timed steps sample the observables as a production run does: one row every
    observables.interval, a z frame every msd_interval; the rows' time is the stage
    "observables", within the timed loop, and sampling leaves the trajectory alone."""
    monkeypatch.setenv("CHARGEDEM_CACHE", str(tmp_path))
    cfg = small_config()
    dt = cfg.integrator.dt
    cfg = cfg.with_updates(**{"observables.interval": 100 * dt, "observables.msd_interval": 20 * dt})
    r = run_bench(steps=250, repeats=1, model="full", config=cfg)
    assert r["observables_interval_steps"] == 100 and r["msd_interval_steps"] == 20
    assert r["observables_samples"] == 2
    assert r["stages"]["observables"] > 0
    assert sum(r["stages"].values()) <= 250 / r["steps_per_second"] * (1 + 1e-9)

    from chargedem import observables as obs
    from chargedem.bench import _production_observers, _timed_production, prepared_state, reference_charges

    def charged():
        sim = prepared_state(cfg)
        sim.assign_charges(reference_charges(sim))
        return sim

    a, b = charged(), charged()
    labels, geom = _production_observers(a)
    # The labels are those of the charges: +2q strong.
    fr = obs.frame(a)
    q = fr.charges[fr.free]
    assert set(np.unique(labels)) == {0, 1} and np.array_equal(labels == 1, q == q.max())
    _, observing, rows = _timed_production(a, 250, (100, 20), labels, geom)
    b.step(250)
    assert rows == 2 and observing > 0
    assert np.array_equal(a.positions, b.positions) and np.array_equal(a.forces, b.forces)


def test_bench_tiles_the_reference_bed_for_multiples_of_1000(tmp_path, monkeypatch):
    """--n 2000 tiles a prepared 1000-grain bed 1 x 2 (here the small bed stands in for it)."""
    import chargedem.bench as bench

    monkeypatch.setenv("CHARGEDEM_CACHE", str(tmp_path))
    monkeypatch.setattr(bench, "reference_config", lambda n=1000: small_config())
    cfg, sim = bench.bench_bed(2000)
    assert cfg.particles.n == 300 and len(sim.ids) == 2 * (150 + 50)
    assert cfg.domain.ly == 2 * small_config().domain.ly and cfg.domain.wall_ny == 10
    assert sim.time > 0.2  # sheared on after tiling


def test_bench_refuses_bad_dimension_and_n_in_2d():
    p = chargedem("bench", "--dimension", "4")
    assert p.returncode != 0 and "--dimension 4 is not allowed" in p.stderr + p.stdout
    p = chargedem("bench", "--dimension", "2", "--n", "5000")
    assert p.returncode != 0 and "--n applies to the 3D bed" in p.stderr + p.stdout


def test_chain_json_gives_the_exact_four_fold_ground_state(tmp_path):
    fig = tmp_path / "chain.png"
    p = chargedem("chain", "--sites", "10", "--strong", "5", "--json", "--figure", str(fig))
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    assert len(d["orderings"]) == 252
    energies = [o["energy"] for o in d["orderings"]]
    assert energies == sorted(energies)
    assert d["orderings"][0]["energy_exact"] == "25381/630"
    ground = {o["sequence"] for o in d["orderings"] if o["energy_exact"] == "25381/630"}
    assert ground == {"2121121122", "2211211212", "2211121122", "2211211122"}
    assert d["alternating_energy"] == 21061 / 504
    assert fig.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_chain_refuses_more_strong_sites_than_sites():
    p = chargedem("chain", "--sites", "4", "--strong", "5")
    assert p.returncode == 2 and "--strong 5 is not allowed" in p.stderr


def test_bench_full_model_reports_the_coulomb_split(tmp_path, monkeypatch):
    monkeypatch.setenv("CHARGEDEM_CACHE", str(tmp_path))
    r = run_bench(steps=100, repeats=1, model="full", config=small_config())
    assert r["model"] == "full" and r["update"] == "extrapolated" and r["warmup_steps"] == 200
    assert r["stages"]["electrostatics real-space"] > 0 and r["stages"]["electrostatics mesh"] > 0
    assert r["electrostatics_evaluations"] >= 1 and r["electrostatics_interval_steps"] >= 1
    total = r["electrostatics_real_ms_per_evaluation"] + r["electrostatics_mesh_ms_per_evaluation"]
    assert 0 < total <= r["electrostatics_ms_per_evaluation"] * (1 + 1e-12)
    # The evaluations and the policy's per-step work partition the electrostatics time.
    assert r["electrostatics_policy_us_per_step"] >= 0
    assert 0 <= r["electrostatics_pair_list_builds"] <= r["electrostatics_evaluations"]
    # The stages partition the timed loop (the evaluation timer is not counted twice).
    assert sum(r["stages"].values()) <= 100 / r["steps_per_second"] * (1 + 1e-9)
