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
