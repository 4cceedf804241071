"""Electrostatics from Python: slab_forces against the exact 2D Ewald sum, input errors, and the
Coulomb term of a simulation (staleness of the adaptive update, checkpoint continuation)."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from chargedem import Config, Simulation
from chargedem.config import ConfigError
from chargedem.electrostatics import slab_forces
from conftest import small_config

RBAR = 5e-4


def random_slab(n=300, seed=3):
    rng = np.random.default_rng(seed)
    lx = ly = 20 * RBAR
    pos = np.column_stack([rng.random(n) * lx, rng.random(n) * ly, rng.random(n) * 8 * RBAR])
    q = np.where(rng.random(n) < 0.5, 5e-14, 1e-13)
    return pos, q, (lx, ly)


@pytest.mark.parametrize("accuracy", [1e-3, 1e-4])
def test_p3m_matches_ewald2d_to_the_accuracy_asked(accuracy):
    pos, q, box = random_slab()
    f_ref, e_ref = slab_forces(pos, q, box, method="ewald2d")
    f, e = slab_forces(pos, q, box, accuracy=accuracy, method="p3m")
    rms = np.sqrt(np.mean(np.sum(f_ref**2, axis=1)))
    err = np.sqrt(np.mean(np.sum((f - f_ref) ** 2, axis=1)))
    assert err <= accuracy * rms
    assert np.allclose(np.sum(f, axis=0), 0.0, atol=1e-9 * rms * len(q))


def test_energy_differences_agree_across_methods():
    pos, q, box = random_slab()
    moved = pos.copy()
    moved[:20, 2] += 2 * RBAR
    d_ref = slab_forces(moved, q, box, method="ewald2d")[1] - slab_forces(pos, q, box, method="ewald2d")[1]
    d_p3m = slab_forces(moved, q, box, accuracy=1e-5)[1] - slab_forces(pos, q, box, accuracy=1e-5)[1]
    assert d_p3m == pytest.approx(d_ref, rel=1e-3)


def test_bad_inputs_name_the_problem():
    pos, q, box = random_slab(10)
    bad = pos.copy()
    bad[4, 0] = box[0]
    with pytest.raises(ValueError, match=r"positions\[4, 0\] = .* outside \[0, L_x\)"):
        slab_forces(bad, q, box)
    bad = pos.copy()
    bad[2, 2] = np.nan
    with pytest.raises(ValueError, match="finite"):
        slab_forces(bad, q, box)
    with pytest.raises(ValueError, match=r"charges must have shape \(10,\)"):
        slab_forces(pos, q[:5], box)
    with pytest.raises(ValueError, match=r"shape \(n, 3\)"):
        slab_forces(pos[:, :2], q, box)
    with pytest.raises(ValueError, match="method = 'pppm'"):
        slab_forces(pos, q, box, method="pppm")


@pytest.fixture(scope="module")
def charged(tmp_path_factory):
    sim = Simulation(small_config(**{"particles.n": 300, "domain.lx": 7e-3, "domain.ly": 7e-3, "domain.wall_nx": 7, "domain.wall_ny": 7}))
    sim.prepare(phi=0.55)
    sim.start_shear(v_s=10)
    sim.run_for(0.2)
    rng = np.random.default_rng(5)
    q = np.where(sim.free, np.where(rng.random(len(sim.ids)) < 0.5, 5e-14, 1e-13), 0.0)
    info = sim.assign_charges(q)
    path = tmp_path_factory.mktemp("charged") / "charged.h5"
    sim.save_checkpoint(path)
    return sim, path, info


def test_tuner_report_and_energies(charged):
    sim, _, info = charged
    assert info["method"] == "p3m" and info["predicted_relative"] <= 1e-4
    e = sim.electrostatic_energies()
    assert e["E_MI"] > 0 and e["E_dir"] > 0 and np.isfinite(e["E_2D"])
    # E_MI is the minimum-image pair sum: check it by brute force.
    free = sim.free
    x, q = sim.positions[free], sim.charges[free]
    d = x[:, None, :] - x[None, :, :]
    d[..., 0] -= 7e-3 * np.round(d[..., 0] / 7e-3)
    d[..., 1] -= 7e-3 * np.round(d[..., 1] / 7e-3)
    r = np.linalg.norm(d, axis=2)
    iu = np.triu_indices(len(q), 1)
    e_mi = 8.9875517923e9 * np.sum(q[iu[0]] * q[iu[1]] / r[iu])
    assert e["E_MI"] == pytest.approx(e_mi, rel=1e-12)


def test_adaptive_update_keeps_staleness_below_the_target(charged):
    _, path, _ = charged
    sim = _recharged(path, "adaptive")
    rng = np.random.default_rng(11)
    worst = 0.0
    for _ in range(30):
        sim.step(int(rng.integers(1, 40)))
        worst = max(worst, sim.coulomb_staleness())
    info = sim.electrostatics_info()
    assert info["evaluations"] < info["steps"]  # the update does skip steps
    assert worst < sim.config.electrostatics.accuracy


def test_charged_checkpoint_continues_bit_for_bit(charged, tmp_path):
    _, path, _ = charged
    a = Simulation.load_checkpoint(path)
    a.step(300)
    mid = tmp_path / "mid.h5"
    a.save_checkpoint(mid)
    a.step(700)
    b = Simulation.load_checkpoint(mid, threads=2)
    b.step(700)
    assert np.array_equal(a.positions, b.positions)
    assert np.array_equal(a.forces, b.forces)
    assert a.electrostatics_info()["evaluations"] == b.electrostatics_info()["evaluations"]


def test_wall_charges_are_refused(charged):
    sim, _, _ = charged
    q = np.full(len(sim.ids), 5e-14)
    with pytest.raises(ValueError, match="wall grains are neutral"):
        sim.assign_charges(q)



def _recharged(path, update: str) -> Simulation:
    """The charged fixture's state, its Coulomb term remade under another update policy."""
    sim = Simulation.load_checkpoint(path)
    sim.config = sim.config.with_updates(**{"electrostatics.update": update})
    sim.assign_charges(sim.charges)
    return sim


def test_extrapolated_update_staleness_intervals_and_checkpoint(charged, tmp_path):
    """update = 'extrapolated': fewer evaluations than 'adaptive', staleness within the target,
    and a checkpoint mid-interval continues bit for bit (the extrapolation state is saved)."""
    _, path, _ = charged
    a, b = _recharged(path, "extrapolated"), _recharged(path, "adaptive")
    rng = np.random.default_rng(11)
    worst = 0.0
    for _ in range(20):
        k = int(rng.integers(1, 40))
        a.step(k)
        b.step(k)
        worst = max(worst, a.coulomb_staleness())
    ia, ib = a.electrostatics_info(), b.electrostatics_info()
    assert ia["update"] == "extrapolated" and ia["criterion"] == "extrapolated" and ia["interval"] >= 1
    assert 2 * ia["evaluations"] < ib["evaluations"], (ia["evaluations"], ib["evaluations"])
    assert worst < a.config.electrostatics.accuracy
    while a.electrostatics_info()["steps"] == a.electrostatics_info()["last_evaluation_step"]:
        a.step(1)  # save mid-interval: the checkpoint must carry the extrapolation state
    mid = tmp_path / "mid.h5"
    a.save_checkpoint(mid)
    a.step(250)
    c = Simulation.load_checkpoint(mid, threads=2)
    c.step(250)
    assert np.array_equal(a.positions, c.positions)
    assert np.array_equal(a.forces, c.forces)
    assert a.electrostatics_info()["evaluations"] == c.electrostatics_info()["evaluations"]
    assert ia["extrapolation_order"] == 2 and ia["mean_field_width"] is None

    # A checkpoint written before the quadratic form (no order, no third evaluation) continues
    # with the linear form it was written under.

    legacy = tmp_path / "legacy.h5"
    legacy.write_bytes(mid.read_bytes())
    with h5py.File(legacy, "r+") as f:
        g = f["coulomb"]
        del g.attrs["extrapolation_order"], g.attrs["older_step"], g["older_forces"]
    d = Simulation.load_checkpoint(legacy)
    assert d.electrostatics_info()["extrapolation_order"] == 1
    e0 = d.electrostatics_info()["evaluations"]
    d.step(100)
    assert d.electrostatics_info()["evaluations"] > e0
    assert d.coulomb_staleness() < d.config.electrostatics.accuracy


def test_displacement_threshold_needs_the_adaptive_update():
    with pytest.raises(ConfigError, match="displacement_threshold applies to update = 'adaptive' only"):
        Config.from_dict({"electrostatics": {"update": "extrapolated", "displacement_threshold": 1e-6}})
