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


# -- run pipeline ------------------------------------------------------------------------------------
@pytest.fixture(scope="session")
def smoke_run(tmp_path_factory):
    """One uninterrupted run of the smoke preset (the reference of the resume tests): (dir, summary)."""
    from chargedem.presets import smoke
    from chargedem.run import run

    out = tmp_path_factory.mktemp("smoke") / "run"
    summary = run(smoke(), out, quiet=True, preset="smoke")
    return out, summary


def assert_runs_identical(a, b) -> None:
    """Two run directories hold bit-identical results (time series, trajectory, final state)."""
    import gsd.hoomd
    import h5py
    import numpy as np

    from chargedem.output import read_timeseries

    ta, tb = read_timeseries(a / "timeseries.h5"), read_timeseries(b / "timeseries.h5")
    for table in ("production", "preshear", "diffusion"):
        assert set(ta[table]) == set(tb[table])
        for col in ta[table]:
            np.testing.assert_array_equal(ta[table][col], tb[table][col], err_msg=f"{table}/{col}")
    with gsd.hoomd.open(str(a / "trajectory.gsd")) as fa, gsd.hoomd.open(str(b / "trajectory.gsd")) as fb:
        assert len(fa) == len(fb)
        for x, y in zip(fa, fb):
            assert x.configuration.step == y.configuration.step
            for name in ("position", "velocity", "typeid", "charge", "diameter"):
                np.testing.assert_array_equal(getattr(x.particles, name), getattr(y.particles, name), err_msg=name)
    with h5py.File(a / "checkpoint.h5") as fa, h5py.File(b / "checkpoint.h5") as fb:
        assert fa.attrs["step"] == fb.attrs["step"]
        for key in fa["particles"]:
            np.testing.assert_array_equal(fa["particles"][key][()], fb["particles"][key][()], err_msg=key)
