"""Shared fixtures: a small bed that prepares in seconds."""

from __future__ import annotations

import pytest

from chargedem import Config


def small_config(**updates) -> Config:
    """150 grains in a 10R x 10R box with 5x5 wall grains; fast preparation."""
    cfg = Config()
    base = {
        "particles.n": 150,
        "domain.lx": 5e-3,
        "domain.ly": 5e-3,
        "domain.wall_nx": 5,
        "domain.wall_ny": 5,
        "preparation.compress_speed": 5e-3,
        "preparation.hold_time": 0.1,
        "seed": 7,
    }
    base.update(updates)
    return cfg.with_updates(**base)


@pytest.fixture
def small_cfg() -> Config:
    return small_config()
