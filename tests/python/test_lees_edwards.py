"""The Lees–Edwards control from Python: config validation, a charged smoke run, checkpoints."""

from __future__ import annotations

import numpy as np
import pytest

from chargedem import Simulation
from chargedem.config import ConfigError
from conftest import small_config


def le_config(**updates):
    base = {"domain.boundary": "lees-edwards", "electrostatics.accuracy": 1e-3}
    base.update(updates)
    return small_config(**base)


def test_boundary_is_validated():
    assert small_config().domain.boundary == "walls"
    assert le_config().domain.boundary == "lees-edwards"
    with pytest.raises(ConfigError, match=r"domain.boundary = 'periodic' is not allowed: use one of 'walls', 'lees-edwards'"):
        small_config(**{"domain.boundary": "periodic"})
    with pytest.raises(ConfigError, match="ewald2d"):
        le_config(**{"electrostatics.method": "ewald2d"})
    with pytest.raises(ConfigError, match="needs domain.boundary = 'lees-edwards'"):
        small_config(**{"electrostatics.method": "ewald3d"})


@pytest.fixture(scope="module")
def sheared(tmp_path_factory):
    sim = Simulation(le_config())
    assert sim.lees_edwards and np.all(sim.free)
    sim.prepare(phi=0.55)
    # At rest after the hold, like the walled preparation test: soft but not crushed.
    assert sim.mean_speed() < 1e-3
    assert sim.max_overlap() < 0.1 * sim.config.particles.radius_mean
    sim.start_shear(v_s=20.0)
    rng = np.random.default_rng(3)
    q = np.where(rng.random(len(sim.ids)) < 0.5, 3e-14, 1e-14)
    info = sim.assign_charges(q)
    assert info and info["method"] == "p3m"
    sim.step(200)
    path = tmp_path_factory.mktemp("le") / "le.h5"
    sim.save_checkpoint(path)
    return sim, path


def test_lees_edwards_box_has_the_walled_height_and_phi(sheared):
    sim, _ = sheared
    # L_z = H_eff = ΣV/(φ A): the same φ as the walled case.
    assert sim.solid_fraction == pytest.approx(0.55, rel=1e-9)
    assert sim.effective_height == pytest.approx(sim._system.box_lengths[2], rel=1e-12)
    z = sim.positions[:, 2]
    assert np.all((z >= 0) & (z < sim.effective_height))
    # The shear runs: the offset grows at γ̇ L_z = 2 v_w.
    rate, offset = sim._system.lees_edwards
    vw = 20.0 * 2 * 5e-4
    assert rate == pytest.approx(2 * vw / sim.effective_height, rel=1e-12)
    e = sim.electrostatic_energies()
    assert all(np.isfinite(v) for v in e.values())


def test_lees_edwards_checkpoint_is_bit_identical(sheared, tmp_path):
    sim, path = sheared
    a = Simulation.load_checkpoint(path)
    b = Simulation.load_checkpoint(path, threads=2)
    assert a._system.lees_edwards == sim._system.lees_edwards
    assert a.shear_offset == sim.shear_offset  # exact: the offset round-trips bit for bit
    for s in (sim, a, b):
        s.step(150)
    assert a.shear_offset == sim.shear_offset == b.shear_offset
    for s in (a, b):
        assert np.array_equal(s.positions, sim.positions) and np.array_equal(s.velocities, sim.velocities)
        assert np.array_equal(s.forces, sim.forces)


def test_lees_edwards_run_unwraps_z_for_the_msd(tmp_path):
    """`chargedem run` of the control: positions come wrapped into the periodic cell, and a grain
    crossing the top would add ~L_z² to the MSD of z unless it is unwrapped (as it is)."""
    import h5py

    from chargedem.presets import smoke
    from chargedem.run import run

    cfg = smoke().with_updates(**{"domain.boundary": "lees-edwards"})
    summary = run(cfg, tmp_path / "le", quiet=True, preset="smoke")
    assert summary["status"] == "finished"
    sim = Simulation.load_checkpoint(tmp_path / "le" / "checkpoint.h5")
    lz = sim.periodic_height
    with h5py.File(tmp_path / "le" / "timeseries.h5") as f:
        msd = f["diffusion/msd"][()]
    # Measured 1.4e-7 m² at the longest lag (D_z = 3.0e-7 m²/s); wrapped heights gave D_z = 3.4e-6.
    assert 0 < msd.max() < lz**2 / 100, f"MSD of z up to {msd.max():.3e} m² in a box of L_z = {lz:.3e} m"
    assert 0 < summary["D_z_m2_per_s"] < 1e-6
