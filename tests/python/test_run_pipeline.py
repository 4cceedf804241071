"""``chargedem run`` end to end on the smoke preset: every file exists and reads back, and the
observables agree with independent brute-force computations on the stored frames."""

from __future__ import annotations

import json

import gsd.hoomd
import numpy as np
import pytest

from chargedem import Config
from chargedem.observables import Frame, diffusion_columns, preshear_columns, production_columns, structural_observables
from chargedem.observables import Geometry, electrostatic_energies, shuffle_rng
from chargedem.output import GSD_TYPES, TYPE_STRONG, TYPE_WALL, TYPE_WEAK, read_timeseries
from chargedem.presets import smoke
from chargedem.run import read_checkpoint, resolve

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def data(smoke_run):
    out, _ = smoke_run
    return read_timeseries(out / "timeseries.h5")


@pytest.fixture(scope="module")
def frames(smoke_run):
    out, _ = smoke_run
    with gsd.hoomd.open(str(out / "trajectory.gsd")) as traj:
        return list(traj)


def test_run_directory_holds_every_file(smoke_run):
    out, summary = smoke_run
    for name in ("config.toml", "timeseries.h5", "trajectory.gsd", "checkpoint.h5", "summary.json"):
        assert (out / name).is_file(), name
    names = {"segregation.png", "s_and_energy.png", "height_histograms.png", "velocity_profile.png", "snapshot.png"}
    assert {p.name for p in (out / "figures").iterdir()} == names
    for p in (out / "figures").iterdir():
        assert p.read_bytes()[:8] == PNG, p
    on_disk = json.loads((out / "summary.json").read_text())
    assert on_disk["status"] == "finished" and on_disk["seed"] == 7 and on_disk["preset"] == "smoke"
    assert set(on_disk["figures"]) == {f"figures/{n}" for n in names}
    assert summary["samples_averaged"] == 11  # t = 1.0, 1.1, ..., 2.0 s
    assert np.isfinite(summary["S_inf_delta"]["mean"]) and np.isfinite(summary["D_z_m2_per_s"])
    assert not list(out.glob(".*.tmp")), "no temporary file left behind"


def test_config_toml_is_the_resolved_config_with_version_and_seed(smoke_run):
    out, _ = smoke_run
    text = (out / "config.toml").read_text()
    from chargedem import __version__

    assert f"# chargedem {__version__}; seed 7; preset smoke" in text
    cfg = Config.from_toml(out / "config.toml")
    assert cfg == resolve(smoke())
    # The automatic values are written out, so the file alone reruns the case.
    assert cfg.protocol.max_shear_time == 10.0 and cfg.observables.r_cut == pytest.approx(1.5e-3)
    assert cfg.observables.msd_interval == pytest.approx(0.01) and cfg.protocol.average_from == 1.0
    sim, state = read_checkpoint(out / "checkpoint.h5")
    assert sim.config == cfg and state.stage == "done"


def test_time_series_has_every_column_with_units(data):
    n_slices = 10
    for table, cols in (("production", production_columns(n_slices)), ("preshear", preshear_columns(n_slices)), ("diffusion", diffusion_columns(50))):
        assert set(data[table]) == {c.name for c in cols}, table
        for c in cols:
            assert data["units"][table][c.name] == c.units
            assert data[table][c.name].shape[1:] == c.shape, (table, c.name)
    prod = data["production"]
    assert len(prod["t"]) == 21
    np.testing.assert_allclose(prod["t"], 0.1 * np.arange(21), atol=1e-12)
    assert np.all(np.diff(prod["step"]) == 2000)
    assert prod["E_MI_rel"][0] == 1.0 and prod["E_dir_rel"][0] == 1.0
    assert np.all(prod["hist_strong"].sum(axis=1) + prod["hist_weak"].sum(axis=1) == 150)
    assert data["slice_edges"].shape == (11,)
    assert data["attrs"]["format"] == "chargedem-timeseries" and "config_toml" in data["attrs"]
    assert len(data["diffusion"]["t_start"]) == 2  # blocks [0, 1] and [1, 2] s
    pre = data["preshear"]
    assert pre["agree"][-1] == 1 and pre["strain"][-1] >= 2.0


def test_gsd_frames_have_types_counts_and_fields(frames, data, smoke_run):
    out, _ = smoke_run
    assert len(frames) == 5  # t = 0, 0.5, ..., 2 s
    steps = data["production"]["step"][::5]
    sim, state = read_checkpoint(out / "checkpoint.h5")
    n_strong = int(np.count_nonzero(state.labels))
    for fr, step in zip(frames, steps):
        assert fr.configuration.step == step
        assert fr.particles.N == 150 + 2 * 25
        assert fr.particles.types == GSD_TYPES
        counts = np.bincount(fr.particles.typeid, minlength=3)
        assert counts[TYPE_WALL] == 50 and counts[TYPE_STRONG] == n_strong and counts[TYPE_WEAK] == 150 - n_strong
        q = fr.particles.charge
        assert np.all(q[fr.particles.typeid == TYPE_WALL] == 0)
        np.testing.assert_allclose(q[fr.particles.typeid == TYPE_STRONG], 1e-13, rtol=1e-6)
        np.testing.assert_allclose(q[fr.particles.typeid == TYPE_WEAK], 5e-14, rtol=1e-6)
        np.testing.assert_allclose(fr.particles.diameter, 1e-3, rtol=0.16)
        assert fr.particles.velocity.shape == (200, 3)
        lx, ly, lz = fr.configuration.box[:3]
        assert (lx, ly) == pytest.approx((5e-3, 5e-3))
        assert np.all(np.abs(fr.particles.position) <= 0.5 * np.array([lx, ly, lz]) + 1e-9)
    np.testing.assert_allclose(frames[-1].log["chargedem/time"], [2.0])


def test_shuffled_baseline_of_a_freshly_charged_bed_equals_s_raw_within_its_spread(data):
    p = data["production"]
    assert abs(p["S_raw"][0] - p["S_shuf"][0]) < 3.0 * p["S_shuf_std"][0]
    assert p["delta_S"][0] == p["S_raw"][0] - p["S_shuf"][0]
    # The shuffled baseline is close to the binomial expectation <1/n> (physics.md §7).
    assert p["S_shuf"][0] == pytest.approx(p["mean_inverse_n"][0], abs=0.02)


def _brute_force(fr, lx, ly, lz_lo, lz_hi, r_cut, n_slices=10):
    """S (Eq. 1) by an O(N²) loop, height histograms by counting, E_MI by a pair loop, <r_d>."""
    free = fr.particles.typeid != TYPE_WALL
    pos = np.asarray(fr.particles.position, dtype=float)[free]
    strong = fr.particles.typeid[free] == TYPE_STRONG
    q = np.asarray(fr.particles.charge, dtype=float)[free]
    n = len(pos)
    terms, nearest = [], []
    e_mi = 0.0
    for i in range(n):
        like = unlike = 0
        dmin = np.inf
        for j in range(n):
            if i == j:
                continue
            d = pos[i] - pos[j]
            d[0] -= lx * round(d[0] / lx)
            d[1] -= ly * round(d[1] / ly)
            r = float(np.sqrt(d @ d))
            dmin = min(dmin, r)
            if j > i:
                e_mi += q[i] * q[j] / r / (4.0 * np.pi * 8.8541878128e-12)
            if r < r_cut:
                if strong[i] == strong[j]:
                    like += 1
                else:
                    unlike += 1
        nearest.append(dmin)
        if like + unlike:
            terms.append((like - unlike) ** 2 / (like + unlike) ** 2)
    hs, hw = np.zeros(n_slices), np.zeros(n_slices)
    width = (lz_hi - lz_lo) / n_slices
    for z, s in zip(pos[:, 2], strong):
        k = min(int((z - lz_lo) // width), n_slices - 1)
        (hs if s else hw)[k] += 1
    return {"S_raw": float(np.mean(terms)), "hist_strong": hs, "hist_weak": hw, "E_MI": e_mi, "r_d": float(np.mean(nearest))}


def test_observables_agree_with_brute_force_on_stored_frames(frames, data, smoke_run):
    out, _ = smoke_run
    cfg = Config.from_toml(out / "config.toml")
    rbar = cfg.particles.radius_mean
    p = data["production"]
    edges = data["slice_edges"]
    # Frame coordinates are centred on the walls' mid-plane: shift the slice range the same way.
    box = frames[0].configuration.box
    z_mid = 0.5 * (edges[0] + edges[-1])
    z_lo, z_hi = edges[0] - z_mid, edges[-1] - z_mid
    assert z_hi - z_lo == pytest.approx(box[2] - 4 * rbar)
    for k, fr in zip(range(0, 21, 5), frames):
        bf = _brute_force(fr, box[0], box[1], z_lo, z_hi, 3 * rbar)
        # The pipeline's value at the same step (computed in double precision before the float32 frame was written).
        assert p["S_raw"][k] == pytest.approx(bf["S_raw"], abs=1e-12)
        np.testing.assert_array_equal(p["hist_strong"][k], bf["hist_strong"])
        np.testing.assert_array_equal(p["hist_weak"][k], bf["hist_weak"])
        assert p["E_MI"][k] == pytest.approx(bf["E_MI"], rel=1e-5)
        assert p["r_d"][k] == pytest.approx(bf["r_d"], rel=1e-5)
        # And the observables code itself, fed the stored frame, matches the loop exactly.
        typeid = fr.particles.typeid
        frame = Frame(ids=np.arange(fr.particles.N), kinds=np.where(typeid == TYPE_WALL, 1, 0),
                      positions=np.asarray(fr.particles.position, dtype=float), velocities=np.asarray(fr.particles.velocity, dtype=float),
                      radii=0.5 * np.asarray(fr.particles.diameter, dtype=float), masses=np.full(fr.particles.N, cfg.grain_mass),
                      charges=np.asarray(fr.particles.charge, dtype=float))
        labels = (typeid[typeid != TYPE_WALL] == TYPE_STRONG).astype(int)
        geom = Geometry(box[0], box[1], z_lo, z_hi, 3 * rbar, rbar, 10)
        row = structural_observables(frame, labels, geom, 20, shuffle_rng(7, k))
        assert row["S_raw"] == pytest.approx(bf["S_raw"], abs=1e-15)
        np.testing.assert_array_equal(row["hist_strong"], bf["hist_strong"])
        assert row["S_shuf"] == pytest.approx(p["S_shuf"][k], abs=1e-12)


def test_energy_observables_match_a_pair_loop(smoke_run):
    out, _ = smoke_run
    sim, _ = read_checkpoint(out / "checkpoint.h5")
    e = electrostatic_energies(sim)
    q, x = sim.charges, sim.positions
    lx, ly = sim.box
    e_mi = e_dir = 0.0
    idx = np.flatnonzero(q)
    for a in range(len(idx)):
        for b in range(a + 1, len(idx)):
            i, j = idx[a], idx[b]
            d = x[i] - x[j]
            e_dir += q[i] * q[j] / np.linalg.norm(d)
            d[0] -= lx * round(d[0] / lx)
            d[1] -= ly * round(d[1] / ly)
            e_mi += q[i] * q[j] / np.linalg.norm(d)
    k_e = 1.0 / (4.0 * np.pi * 8.8541878128e-12)
    assert e["E_MI"] == pytest.approx(k_e * e_mi, rel=1e-12)
    assert e["E_dir"] == pytest.approx(k_e * e_dir, rel=1e-12)
    assert set(e) == {"E_MI", "E_dir", "E_2D"}
    # The smoke run has Coulomb forces off; with them on, the solver's energies agree with these.
    sim.config.electrostatics.enabled = True
    assert sim.assign_charges(sim.charges)["enabled"]
    e_on = electrostatic_energies(sim)
    assert e_on["E_MI"] == pytest.approx(e["E_MI"], rel=1e-12) and e_on["E_dir"] == pytest.approx(e["E_dir"], rel=1e-12)
    assert e_on["E_2D"] == pytest.approx(e["E_2D"], rel=1e-5)
