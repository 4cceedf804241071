"""The Python API end to end on a small bed: preparation, shear, reproducibility, checkpoints."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from chargedem import CheckpointError, Simulation
from conftest import small_config


@pytest.fixture(scope="module")
def prepared(tmp_path_factory):
    sim = Simulation(small_config())
    sim.prepare(phi=0.55)
    path = tmp_path_factory.mktemp("prep") / "prepared.h5"
    sim.save_checkpoint(path)
    return sim, path


def test_preparation_reaches_the_target_solid_fraction(prepared):
    sim, _ = prepared
    assert sim.solid_fraction == pytest.approx(0.55, rel=1e-9)
    assert sim.phase == "prepared"
    # At rest, no grain escaped, overlaps small (soft but not crushed).
    assert sim.mean_speed() < 1e-3
    free = sim.free
    z = sim.positions[free, 2]
    assert np.all((z > sim.wall_z[0]) & (z < sim.wall_z[1]))
    assert sim.max_overlap() < 0.1 * sim.config.particles.radius_mean


def test_arrays_have_documented_shapes(prepared):
    sim, _ = prepared
    n = 150 + 2 * 25
    assert sim.positions.shape == (n, 3) and sim.velocities.shape == (n, 3)
    assert sim.forces.shape == (n, 3) and sim.torques.shape == (n, 3)
    assert sim.radii.shape == (n,) and sim.ids.shape == (n,)
    assert sorted(sim.ids.tolist()) == list(range(n))
    assert np.count_nonzero(sim.kinds == 0) == 150
    ids, dmax = sim.contacts()
    assert ids.shape[1] == 2 and len(dmax) == len(ids) == sim.contact_count() > 0
    assert np.all(dmax > 0)
    r = sim.radii[sim.free]
    assert np.all(np.abs(r - 5e-4) <= 3 * 0.05 * 5e-4)


def test_shear_gives_an_antisymmetric_profile(prepared):
    _, path = prepared
    sim = Simulation.load_checkpoint(path)
    sim.start_shear(v_s=20.0)
    sim.run_for(1.0)
    _, ux = sim.velocity_profile(4)
    vw = 20.0 * 2 * 5e-4
    assert ux[0] < -0.1 * vw and ux[-1] > 0.1 * vw
    assert ux[0] < ux[1] < ux[2] < ux[3]


def test_checkpoint_gives_bit_identical_continuation_with_any_thread_count(prepared, tmp_path):
    _, path = prepared
    a = Simulation.load_checkpoint(path)
    a.start_shear()
    a.step(500)
    mid = tmp_path / "mid.h5"
    a.save_checkpoint(mid)
    a.step(1500)
    b = Simulation.load_checkpoint(mid, threads=2)
    assert b.phase == "shear"
    b.step(1500)
    assert a.step_count == b.step_count
    for name in ("positions", "velocities", "angular_velocities", "forces"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name


def test_sort_reorders_the_arrays_and_the_frames_stay_in_id_order(prepared, tmp_path):
    from chargedem.observables import frame

    _, path = prepared
    sim = Simulation.load_checkpoint(path)
    before, contacts_before = frame(sim), sim.contact_count()
    ids_before = sim.ids.copy()
    sim.sort_particles()
    assert not np.array_equal(sim.ids, ids_before), "the prepared bed is not in cell order already"
    after = frame(sim)
    assert np.array_equal(after.ids, before.ids)
    # Positions move only where the sort's rebuild wraps them into the periodic box.
    lx, ly = sim.box
    d = after.positions - before.positions
    d[:, 0] -= lx * np.round(d[:, 0] / lx)
    d[:, 1] -= ly * np.round(d[:, 1] / ly)
    assert np.all(d == 0.0)
    for name in ("velocities", "radii", "masses", "charges", "kinds"):
        assert np.array_equal(getattr(after, name), getattr(before, name)), name
    assert sim.contact_count() == contacts_before
    # A sorted simulation checkpoints and continues bit for bit like any other.
    sim.save_checkpoint(tmp_path / "sorted.h5")
    again = Simulation.load_checkpoint(tmp_path / "sorted.h5")
    sim.step(300)
    again.step(300)
    assert np.array_equal(sim.ids, again.ids) and np.array_equal(sim.positions, again.positions)


def charged_sheared_bed(**updates):
    """The small bed prepared at φ = 0.55, sheared, with charges +q/+2q (q = 0.1 pC, every other
    free grain strong) and Coulomb forces at 1e-4; config ``updates`` on top. Returns the
    simulation and what the tuner chose."""
    cfg = small_config().with_updates(**{"electrostatics.enabled": True, "electrostatics.accuracy": 1e-4, **updates})
    sim = Simulation(cfg)
    sim.prepare(phi=0.55)
    sim.start_shear()
    q = np.where(sim.free, 1e-13, 0.0)
    q[np.flatnonzero(sim.free)[::2]] = 2e-13
    return sim, sim.assign_charges(q)


def test_checkpoint_keeps_the_coulomb_solver_and_continues_bit_identically(tmp_path):
    """With Coulomb forces on (the small bed tunes to analytical differentiation and an f32
    mesh at 1e-4), the checkpoint carries the solver's setting, and the continuation has the
    same bits. A checkpoint written before f32 meshes existed continues in f64."""
    a, chosen = charged_sheared_bed()
    assert chosen["differentiation"] == "ad" and chosen["mesh_precision"] == "single"
    a.step(200)
    mid = tmp_path / "mid.h5"
    a.save_checkpoint(mid)
    a.step(300)
    b = Simulation.load_checkpoint(mid)
    info = b.electrostatics_info()
    for key in ("alpha", "r_cut", "mesh", "order", "differentiation", "mesh_precision"):
        assert info[key] == chosen[key], key
    b.step(300)
    for name in ("positions", "velocities", "forces"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name

    legacy = tmp_path / "legacy.h5"
    legacy.write_bytes(mid.read_bytes())
    with h5py.File(legacy, "r+") as f:
        del f["coulomb"].attrs["mesh_precision"]
    c = Simulation.load_checkpoint(legacy)
    assert c.electrostatics_info()["mesh_precision"] == "double"
    c.step(300)
    assert np.abs(c.positions - a.positions).max() < 1e-9


def test_mesh_precision_double_keeps_the_tuned_setting_in_f64(tmp_path):
    """electrostatics.mesh_precision = "double" overrides the tuner's f32 mesh (the small bed
    at 1e-4 tunes to analytical differentiation, which takes f32 under "auto") and nothing
    else: the same α, r_cut, mesh, order and L_z, Coulomb forces that differ from the f32
    mesh's by its rounding only, and a checkpoint that keeps the choice."""
    (auto, chosen), (double, forced) = charged_sheared_bed(), charged_sheared_bed(**{"electrostatics.mesh_precision": "double"})
    assert chosen["mesh_precision"] == "single" and forced["mesh_precision"] == "double"
    for key in ("alpha", "r_cut", "mesh", "order", "differentiation", "lz"):
        assert forced[key] == chosen[key], key
    assert np.array_equal(auto.positions, double.positions)
    # The f32 mesh moves the forces by ~2e-7 of their rms (tests/electrostatics_slab.rs
    # bounds it by 5e-7), far below the 1e-4 target.
    f_auto, f_double = auto._system.coulomb_staleness()[0], double._system.coulomb_staleness()[0]
    f_rms = np.sqrt(np.mean(np.sum(f_double**2, axis=1)))
    moved = np.sqrt(np.mean(np.sum((f_auto - f_double) ** 2, axis=1))) / f_rms
    assert 0 < moved < 5e-7, moved
    double.save_checkpoint(tmp_path / "double.h5")
    again = Simulation.load_checkpoint(tmp_path / "double.h5")
    assert again.config.electrostatics.mesh_precision == "double"
    assert again.electrostatics_info()["mesh_precision"] == "double"


def test_same_seed_same_state_different_seed_different_state():
    a = Simulation(small_config(seed=3))
    b = Simulation(small_config(seed=3))
    c = Simulation(small_config(seed=4))
    for s in (a, b, c):
        s.step(300)
    assert np.array_equal(a.positions, b.positions)
    assert not np.array_equal(a.positions, c.positions)


def test_missing_truncated_and_foreign_checkpoints(prepared, tmp_path):
    _, path = prepared
    with pytest.raises(CheckpointError, match="does not exist"):
        Simulation.load_checkpoint(tmp_path / "nope.h5")
    data = path.read_bytes()
    cut = tmp_path / "cut.h5"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match="corrupt or truncated"):
        Simulation.load_checkpoint(cut)
    junk = tmp_path / "junk.h5"
    junk.write_bytes(b"not a checkpoint at all")
    with pytest.raises(CheckpointError, match="corrupt or truncated"):
        Simulation.load_checkpoint(junk)


def test_failed_checkpoint_write_keeps_the_previous_file(prepared, tmp_path, monkeypatch):
    sim, path = prepared
    target = tmp_path / "keep.h5"
    sim.save_checkpoint(target)
    before = target.read_bytes()

    def boom(*args, **kwargs):
        raise OSError("disk full")

    import h5py

    monkeypatch.setattr(h5py.File, "create_dataset", boom, raising=False)
    monkeypatch.setattr(h5py.Group, "create_dataset", boom)
    with pytest.raises(OSError, match="disk full"):
        sim.save_checkpoint(target)
    assert target.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["keep.h5"]
