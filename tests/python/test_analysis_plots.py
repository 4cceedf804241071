"""Plots write valid PNGs atomically (light checks only)."""

import os

import numpy as np
import pytest

from chargedem.analysis import plots
from chargedem.analysis.chain import chain_json, enumerate_chain
from chargedem.analysis.profiles import height_histograms, velocity_profile

PNG = b"\x89PNG\r\n\x1a\n"


def assert_png(path):
    assert path.is_file()
    with open(path, "rb") as fh:
        assert fh.read(8) == PNG
    # No temporary files left behind next to it.
    assert [p.name for p in path.parent.iterdir() if p.name.endswith(".tmp")] == []


def test_all_plots_write_png(tmp_path):
    rng = np.random.default_rng(40)
    z = rng.uniform(0, 1e-2, 400)
    labels = np.where(rng.uniform(size=400) < 0.3 + 80 * np.abs(z - 5e-3), 2, 1)  # strong near walls
    hist = height_histograms(z, labels, 0.0, 1e-2)
    prof = velocity_profile(z, 1e-3 * np.tanh((z - 5e-3) / 2e-3), 0.0, 1e-2)
    t = np.linspace(0, 500, 51)
    s = 0.08 + 0.06 * (1 - np.exp(-t / 80))
    out = [
        plots.plot_chain(enumerate_chain(), tmp_path / "chain.png"),
        plots.plot_chain(chain_json(), tmp_path / "chain_json.png"),
        plots.plot_height_histograms(hist, tmp_path / "hist.png", title="phi=0.55"),
        plots.plot_velocity_profile(prof, tmp_path / "u.png", v_wall=1e-3),
        plots.plot_velocity_profile(prof, str(tmp_path / "u_abs.png")),
        plots.plot_segregation_timeseries(t, s, np.full_like(t, 0.08), tmp_path / "s.png",
                                          s_shuf_std=np.full_like(t, 0.006)),
        plots.plot_s_and_energy(t, s, 1 - 0.015 * (1 - np.exp(-t / 80)), tmp_path / "se.png"),
    ]
    for p in out:
        assert_png(p)


def test_chain_rows_are_alternating_plus_two_ground_states():
    rows = plots._chain_rows(enumerate_chain())
    assert [r[1] for r in rows] == ["2121212121", "2121121122", "2211121122"]
    assert rows[1][2] == rows[2][2] == pytest.approx(25381 / 630)


def test_failed_plot_keeps_previous_file(tmp_path, monkeypatch):
    target = tmp_path / "s.png"
    t = np.arange(5.0)
    plots.plot_s_and_energy(t, t, t, target)
    before = target.read_bytes()

    def boom(*args, **kwargs):
        raise RuntimeError("disk full")

    from matplotlib.figure import Figure

    monkeypatch.setattr(Figure, "savefig", boom)
    with pytest.raises(RuntimeError, match="disk full"):
        plots.plot_s_and_energy(t, 2 * t, t, target)
    assert target.read_bytes() == before
    assert sorted(os.listdir(tmp_path)) == ["s.png"]


def test_plot_validation(tmp_path):
    t = np.arange(3.0)
    with pytest.raises(ValueError, match="must end in .png"):
        plots.plot_s_and_energy(t, t, t, tmp_path / "x.pdf")
    with pytest.raises(ValueError, match="directory of path does not exist"):
        plots.plot_s_and_energy(t, t, t, tmp_path / "missing" / "x.png")
    with pytest.raises(ValueError, match="length of t"):
        plots.plot_s_and_energy(t, t[:2], t, tmp_path / "x.png")
