"""Study files: validation, points, hashes, bundled studies."""

from __future__ import annotations

import pytest

from chargedem.study import Study, StudyError, bundled_studies, config_hash, load_study

BASE = """
[study]
name = "t"
base_preset = "smoke"
"""


def study(text: str) -> Study:
    return Study.from_toml_string(BASE + text, source="t.toml")


def test_grid_product_seeds_and_axes():
    s = study("""
[[grid]]
name = "g"
phi = [0.52, 0.56]
v_s = [5, 20]
seeds = 2
""")
    pts = s.points()
    assert len(pts) == 8
    assert {p.seed for p in pts} == {0, 1}
    p = pts[0]
    assert p.config.preparation.phi == 0.52 and p.config.shear.v_s == 5.0
    assert p.axes == {"boundary": "walls", "charge_ratio": 2.0, "charge_scale": 1.0, "dimension": 3, "phi": 0.52, "v_s": 5.0}
    assert len({p.hash for p in pts}) == 8 and all(len(p.hash) == 16 for p in pts)


def test_hash_is_the_resolved_config():
    s = study('[[grid]]\nname = "g"\nv_s = [5]\n')
    p = s.points()[0]
    assert p.hash == config_hash(p.config)
    # The same study read twice names the same directories.
    assert study('[[grid]]\nname = "g"\nv_s = [5]\n').points()[0].hash == p.hash


def test_charge_scale_and_ratio():
    s = study('[[grid]]\nname = "c"\ncharge_scale = [0.5, 1.5]\ncharge_ratio = [2.0, 3.0]\n')
    cfgs = {(p.axes["charge_scale"], p.axes["charge_ratio"]): p.config.charges for p in s.points()}
    assert (cfgs[(0.5, 2.0)].strong, cfgs[(0.5, 2.0)].weak) == (1.0, 0.5)
    assert (cfgs[(1.5, 3.0)].strong, cfgs[(1.5, 3.0)].weak) == (4.5, 1.5)


def test_grids_share_runs_by_hash():
    s = study("""
[[grid]]
name = "a"
v_s = [5, 20]
[[grid]]
name = "b"
v_s = [5]
charge_scale = [1.0, 0.5]
""")
    pts = s.points()
    assert len(pts) == 3
    shared = [p for p in pts if p.grids == ("a", "b")]
    assert len(shared) == 1 and shared[0].config.shear.v_s == 5.0


def test_vary_and_set():
    s = study('[[grid]]\nname = "g"\nset = { "protocol.production_time" = 1.0 }\nvary = { "observables.n_shuffles" = [10, 20] }\n')
    pts = s.points()
    assert [p.config.observables.n_shuffles for p in pts] == [10, 20]
    assert all(p.config.protocol.production_time == 1.0 for p in pts)
    assert pts[0].axes["vary.observables.n_shuffles"] == 10


@pytest.mark.parametrize(
    "text, match",
    [
        ('[[grid]]\nname = "g"\nphi = [0.5, 0.5]\n', "lists a value twice"),
        ('[[grid]]\nname = "g"\nv_s = [-1]\n', "finite and > 0"),
        ('[[grid]]\nname = "g"\nspeed = [1]\n', "unknown key 'grid.0.speed'"),
        ('[[grid]]\nname = "g"\nseeds = 0\n', "count >= 1"),
        ('[[grid]]\nname = "g"\n[[grid]]\nname = "g"\n', "distinct"),
        ('[[grid]]\nname = "g"\nphi = [0.7]\n', "preparation.phi"),
        ('[[grid]]\nname = "g"\nset = { "particles.nn" = 3 }\n', "unknown key 'particles.nn'"),
        ('[base]\n"shear.v_s" = 0\n[[grid]]\nname = "g"\n', "v_s = 0 is not allowed"),
        ('[[grid]]\nname = "g"\ndimension = [4]\n', "dimension = 4 is not supported by this chargedem"),
        ('[[grid]]\nname = "g"\nboundary = ["open"]\n', "grid.0.boundary.0"),
        ("", "grid is required"),
    ],
)
def test_invalid_studies_fail_with_one_line(text, match):
    with pytest.raises(StudyError, match=match) as e:
        study(text)
    assert "\n" not in str(e.value)


def test_base_config_file(tmp_path):
    (tmp_path / "base.toml").write_text("[particles]\nn = 120\n")
    (tmp_path / "s.toml").write_text('[study]\nname = "f"\nbase_config = "base.toml"\n[[grid]]\nname = "g"\n')
    s = Study.from_toml(tmp_path / "s.toml")
    assert s.points()[0].config.particles.n == 120
    (tmp_path / "s.toml").write_text('[study]\nname = "f"\nbase_config = "none.toml"\n[[grid]]\nname = "g"\n')
    with pytest.raises(StudyError, match="does not exist"):
        Study.from_toml(tmp_path / "s.toml")


def test_bundled_studies():
    names = set(bundled_studies())
    for scale in ("quick", "standard", "paper"):
        assert {f"{scale}-3d", f"{scale}-2d", f"{scale}-lees-edwards"} <= names
    for name, n, production in (("quick-3d", 30, 60.0), ("standard-3d", 50, 120.0)):
        s = load_study(name)
        assert len(s.points()) == n
        assert {p.config.protocol.production_time for p in s.points()} == {production}
        assert s.spec.study.notes  # the trims are stated
    # The quick scale is a subset of the standard one's points in everything but the times.
    assert {(p.axes["phi"], p.axes["v_s"]) for p in load_study("quick-3d").points()} <= {(p.axes["phi"], p.axes["v_s"]) for p in load_study("standard-3d").points()}
    paper = load_study("paper-3d")
    pts = paper.points()
    phase = [p for p in pts if "phase" in p.grids]
    assert len(phase) == 6 * 8 * 20
    assert {p.config.protocol.production_time for p in pts} == {500.0}
    assert paper.spec.analysis.average_from == 300.0
    for name in ("quick-2d", "standard-2d", "paper-2d"):
        pts = load_study(name).points()
        assert pts and all(p.config.dimension == 2 and p.config.domain.wall_ny == 1 for p in pts)
    for name, n in (("quick-lees-edwards", 4), ("standard-lees-edwards", 6), ("paper-lees-edwards", 40)):
        pts = load_study(name).points()
        assert len(pts) == n
        assert all(p.config.domain.boundary == "lees-edwards" and p.axes["boundary"] == "lees-edwards" for p in pts)
        assert {p.config.preparation.phi for p in pts} == {0.55}
