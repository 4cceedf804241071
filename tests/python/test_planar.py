"""Two-dimensional beds (disks in the x–z plane): preparation to an area fraction and shear."""

from __future__ import annotations

import numpy as np
import pytest

from chargedem import Config, ConfigError, Simulation

RBAR = 5e-4


def planar_config(**updates) -> Config:
    base = {
        "dimension": 2,
        "particles.n": 120,
        "domain.lx": 30 * RBAR,
        "domain.wall_nx": 15,
        "domain.wall_ny": 1,
        "preparation.phi": 0.75,
        "preparation.compress_speed": 5e-3,
        "preparation.hold_time": 0.1,
        "seed": 2,
    }
    base.update(updates)
    return Config().with_updates(**base)


def test_planar_bed_prepares_to_the_area_fraction_and_shears_in_plane():
    sim = Simulation(planar_config())
    assert sim.config.inertia_factor == 0.5
    sim.prepare()
    assert sim.solid_fraction == pytest.approx(0.75, rel=1e-9)
    r = sim.radii[sim.free]
    h = sim.effective_height
    assert np.sum(np.pi * r**2) / (30 * RBAR * h) == pytest.approx(0.75, rel=1e-9)
    plane = sim.positions[0, 1]
    sim.start_shear(v_s=20)
    sim.run_for(1.0)
    assert np.all(sim.positions[:, 1] == plane)
    assert np.all(sim.velocities[:, 1] == 0.0)
    w = sim.angular_velocities
    assert np.all(w[:, 0] == 0.0) and np.all(w[:, 2] == 0.0)
    _, ux = sim.velocity_profile(4)
    assert ux[0] < 0 < ux[-1]


def test_area_fraction_limits():
    with pytest.raises(ConfigError, match="less than 0.64 in 3D"):
        Config().with_updates(**{"preparation.phi": 0.7})
    planar_config(**{"preparation.phi": 0.8})  # allowed in 2D
    with pytest.raises(ConfigError, match="preparation.phi = 0.95"):
        planar_config(**{"preparation.phi": 0.95})


def test_line_forces_match_the_exact_1d_ewald_sum_and_refuse_bad_input():
    from chargedem.electrostatics import line_forces

    rng = np.random.default_rng(4)
    n, lx = 150, 40 * RBAR
    pos = np.column_stack([rng.random(n) * lx, np.full(n, 5 * RBAR), rng.random(n) * 20 * RBAR])
    q = np.where(rng.random(n) < 0.5, 5e-14, 1e-13)
    f_ref, e_ref = line_forces(pos, q, lx, method="ewald1d")
    rms = np.sqrt(np.mean(np.sum(f_ref**2, axis=1)))
    for acc in (1e-3, 1e-4):
        f, e = line_forces(pos, q, lx, accuracy=acc)
        assert np.sqrt(np.mean(np.sum((f - f_ref) ** 2, axis=1))) <= acc * rms
    # The net charge pushes the outer bands outward on average (near pairs add noise to each one).
    z = pos[:, 2]
    top, bottom = z > 15 * RBAR, z < 5 * RBAR
    assert np.mean(f_ref[top, 2]) > 0 > np.mean(f_ref[bottom, 2])
    bad = pos.copy()
    bad[3, 0] = -1e-9
    with pytest.raises(ValueError, match=r"positions\[3, 0\]"):
        line_forces(bad, q, lx)


def test_planar_run_pipeline_writes_a_2d_trajectory(tmp_path):
    import gsd.hoomd

    from chargedem.presets import smoke
    from chargedem.run import run

    cfg = smoke().with_updates(**{"dimension": 2, "particles.n": 80, "domain.lx": 20 * RBAR, "domain.ly": 20 * RBAR,
                                  "domain.wall_nx": 10, "domain.wall_ny": 1, "preparation.phi": 0.7})
    summary = run(cfg, tmp_path / "run2d", quiet=True)
    assert (tmp_path / "run2d" / "summary.json").is_file()
    assert np.isfinite(summary["S_raw_mean"] if "S_raw_mean" in summary else 0.0)
    with gsd.hoomd.open(str(tmp_path / "run2d" / "trajectory.gsd"), "r") as traj:
        frame = traj[0]
        assert frame.configuration.dimensions == 2
        assert frame.configuration.box[2] == 0.0
        assert np.all(frame.particles.position[:, 2] == 0.0)
        assert frame.particles.N == 80 + 20


@pytest.fixture(scope="module")
def charged_planar(tmp_path_factory):
    sim = Simulation(planar_config())
    sim.prepare()
    sim.start_shear(v_s=10)
    sim.run_for(0.2)
    rng = np.random.default_rng(8)
    q = np.where(sim.free, np.where(rng.random(len(sim.ids)) < 0.5, 5e-14, 1e-13), 0.0)
    info = sim.assign_charges(q)
    path = tmp_path_factory.mktemp("planar") / "charged.h5"
    sim.save_checkpoint(path)
    return sim, path, info


def test_planar_coulomb_term_uses_mmm1d_and_stays_in_plane(charged_planar):
    sim, path, info = charged_planar
    assert info["method"] == "mmm1d"
    a = Simulation.load_checkpoint(path)
    plane = a.positions[0, 1]
    rng = np.random.default_rng(3)
    worst = 0.0
    for _ in range(15):
        a.step(int(rng.integers(1, 30)))
        worst = max(worst, a.coulomb_staleness())
    assert np.all(a.positions[:, 1] == plane) and np.all(a.forces[:, 1] == 0.0)
    assert worst < a.config.electrostatics.accuracy
    e = a.electrostatic_energies()
    assert np.isfinite(e["E_2D"]) and e["E_MI"] > 0


def test_planar_charged_checkpoint_continues_bit_for_bit(charged_planar, tmp_path):
    _, path, _ = charged_planar
    a = Simulation.load_checkpoint(path)
    a.step(200)
    mid = tmp_path / "mid.h5"
    a.save_checkpoint(mid)
    a.step(300)
    b = Simulation.load_checkpoint(mid, threads=2)
    b.step(300)
    assert np.array_equal(a.positions, b.positions) and np.array_equal(a.forces, b.forces)


def test_slab_solver_refused_for_a_planar_bed():
    with pytest.raises(ConfigError, match="needs 'mmm1d'"):
        planar_config(**{"electrostatics.method": "p3m"})
    with pytest.raises(ConfigError, match="'mmm1d' is for 2D beds"):
        Config().with_updates(**{"electrostatics.method": "mmm1d"})
