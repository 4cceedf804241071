"""Tiling a prepared bed: k_x k_y exact copies that continue as copies."""

from __future__ import annotations

import numpy as np
import pytest

from chargedem.simulation import Simulation
from chargedem.tiling import tile, tile_counts

from conftest import small_config


@pytest.fixture(scope="module")
def sheared():
    sim = Simulation(small_config())
    sim.prepare()
    sim.start_shear()
    sim.step(400)
    return sim


def _by_copy(sim: Simulation, stride: int, copies: int) -> np.ndarray:
    """Positions (copies, n, 3) ordered by original id."""
    order = np.argsort(sim.ids)
    pos = sim.positions[order]
    return pos.reshape(copies, -1, 3)


def test_tile_counts():
    assert tile_counts(1) == (1, 1)
    assert tile_counts(10) == (2, 5)
    assert tile_counts(100) == (10, 10)
    assert tile_counts(7) == (1, 7)
    with pytest.raises(ValueError, match="factor = 0"):
        tile_counts(0)


def test_tiled_bed_is_copies_and_stays_so(sheared):
    n0 = len(sheared.ids)
    stride = int(sheared.ids.max()) + 1
    assert np.array_equal(np.sort(sheared.ids), np.arange(stride))  # ids are 0..n-1 here
    big = tile(sheared, 2, 3)
    lx, ly = sheared.config.domain.lx, sheared.config.domain.ly
    assert len(big.ids) == 6 * n0 and len(set(big.ids.tolist())) == 6 * n0
    assert big.config.domain.lx == 2 * lx and big.config.domain.ly == 3 * ly
    assert big.contact_count() == 6 * sheared.contact_count()
    # Same solid fraction: same wall heights, area ×6, grains ×6.
    np.testing.assert_array_equal(big.wall_z, sheared.wall_z)
    before = _by_copy(big, stride, 6)
    for c in range(6):
        shift = np.array([(c % 2) * lx, (c // 2) * ly, 0.0])
        np.testing.assert_array_equal(before[c], before[0] + shift)
    big.step(200)
    small = tile(sheared, 1, 1)
    small.step(200)
    after = _by_copy(big, stride, 6)
    single = _by_copy(small, stride, 1)[0]
    for c in range(6):
        shift = np.array([(c % 2) * lx, (c // 2) * ly, 0.0])
        # Copies see the same neighbours; only the order of force summation may differ.
        d = after[c] - shift - single
        d[:, 0] -= lx * np.rint(d[:, 0] / lx)
        d[:, 1] -= ly * np.rint(d[:, 1] / ly)
        assert np.abs(d).max() < 1e-12, f"copy {c} drifted by {np.abs(d).max():.3e} m in 200 steps"


def test_tiling_refuses_bad_counts_and_charged_beds(sheared):
    with pytest.raises(ValueError, match="kx = 0"):
        tile(sheared, 0, 2)
    charged = tile(sheared, 1, 1)
    charged.assign_charges(np.where(charged.free, 5e-14, 0.0))
    with pytest.raises(ValueError, match="Coulomb"):
        tile(charged, 2, 2)
