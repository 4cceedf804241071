"""Config validation: each bad input gives one clear line naming the value and what is allowed."""

from __future__ import annotations

import pytest

from chargedem import Config, ConfigError, Simulation


def write(tmp_path, text: str):
    p = tmp_path / "run.toml"
    p.write_text(text)
    return p


def test_defaults_round_trip_through_toml(tmp_path):
    cfg = Config()
    path = tmp_path / "c.toml"
    cfg.write_toml(path)
    again = Config.from_toml(path)
    assert again == cfg
    assert "k_load = 0.07" in path.read_text()


def test_unknown_key_is_named_with_the_allowed_keys(tmp_path):
    p = write(tmp_path, "[particles]\nradius = 1e-3\n")
    with pytest.raises(ConfigError) as e:
        Config.from_toml(p)
    msg = str(e.value)
    assert "unknown key 'particles.radius'" in msg and "radius_mean" in msg
    assert "\n" not in msg


def test_negative_stiffness(tmp_path):
    with pytest.raises(ConfigError) as e:
        Config.from_toml(write(tmp_path, "[contact]\nk_load = -0.07\n"))
    msg = str(e.value)
    assert "contact.k_load = -0.07" in msg and "greater than 0" in msg and "\n" not in msg


def test_unloading_softer_than_loading_is_refused():
    with pytest.raises(ConfigError, match="k_unload = 0.05 must be >= contact.k_load = 0.07"):
        Config.from_dict({"contact": {"k_unload": 0.05}})


@pytest.mark.parametrize("phi", [0.0, 0.64, 0.7, -0.1])
def test_phi_out_of_range(phi):
    with pytest.raises(ConfigError) as e:
        Config.from_dict({"preparation": {"phi": phi}})
    msg = str(e.value)
    assert f"preparation.phi = {phi!r}" in msg and ("greater than 0" in msg or "less than 0.64" in msg)


def test_dt_above_tc_over_20_names_both_numbers():
    cfg = Config().with_updates(**{"integrator.dt": 1e-3, "particles.n": 10, "contact.sticking_time": 1e-2})
    with pytest.raises(ConfigError) as e:
        Simulation(cfg)
    msg = str(e.value)
    assert "dt = 1.0000e-3 s" in msg and "t_c/20 = 4.5541e-4 s" in msg and "\n" not in msg


def test_invalid_toml_and_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="not valid TOML"):
        Config.from_toml(write(tmp_path, "[particles\n"))
    with pytest.raises(ConfigError, match="does not exist"):
        Config.from_toml(tmp_path / "nope.toml")


def test_with_updates_rejects_unknown_section():
    with pytest.raises(ConfigError, match="unknown section 'particle'"):
        Config().with_updates(**{"particle.n": 3})


def test_friction_damping_does_not_follow_dt():
    """γ_t = m_t/τ_t with τ_t fixed: the paper's 0.2 m_t/dt at dt = 50 µs, unchanged at 100 µs."""
    base = Config()
    m = base.grain_mass
    assert base.core_params()["gamma_grain"] == pytest.approx(0.2 * (2 / 7) * 0.5 * m / 5e-5, rel=1e-12)
    assert base.core_params()["gamma_wall"] == pytest.approx(0.2 * (2 / 7) * m / 5e-5, rel=1e-12)
    coarse = Config.from_dict({"integrator": {"dt": 1e-4}})
    assert coarse.core_params()["gamma_grain"] == base.core_params()["gamma_grain"]


def test_dt_above_sticking_time_is_refused():
    with pytest.raises(ConfigError) as e:
        Config.from_dict({"integrator": {"dt": 3e-4}})
    msg = str(e.value)
    assert "integrator.dt = 0.0003" in msg and "sticking_time = 0.00025" in msg
    with pytest.raises(ConfigError, match="gamma_t"):
        Config.from_dict({"contact": {"gamma_t": 1e-2}})


def test_disks_take_their_own_tangential_mass():
    """m_t = κ/(1+κ) m* with κ = I/(mR²): 2/7 for spheres, 1/3 for disks (κ = 1/2)."""
    m = Config().grain_mass
    sphere = Config().core_params()
    disk = Config.from_dict({"dimension": 2, "domain": {"ly": 1e-2, "wall_ny": 1}, "preparation": {"phi": 0.75}}).core_params()
    assert sphere["gamma_grain"] == (2.0 / 7.0) * 0.5 * m / 2.5e-4
    assert disk["gamma_grain"] == pytest.approx((1.0 / 3.0) * 0.5 * m / 2.5e-4, rel=1e-15)
    assert disk["gamma_wall"] == pytest.approx((1.0 / 3.0) * m / 2.5e-4, rel=1e-15)


def test_every_preset_resolves_for_the_pipeline():
    """`make demo` and `chargedem run --preset X` start from these: each must schedule."""
    from chargedem.presets import PRESETS
    from chargedem.run import resolve

    for name, make in PRESETS.items():
        cfg = resolve(make())
        assert cfg.protocol.production_time > 0, name
    assert resolve(PRESETS["demo"]()).electrostatics.update == "extrapolated"


def test_sort_interval_reaches_the_core_and_is_checked():
    from chargedem import _core

    # The config's default is the core's (the binding's default for params without the key).
    assert Config().core_params()["sort_interval"] == _core.DEFAULT_SORT_INTERVAL == 1000
    assert _core.SORT_MIN_PARTICLES == 10_000
    cfg = Config.from_dict({"integrator": {"sort_interval": 0}})
    assert cfg.core_params()["sort_interval"] == 0
    with pytest.raises(ConfigError) as e:
        Config.from_dict({"integrator": {"sort_interval": -5}})
    msg = str(e.value)
    assert "integrator.sort_interval = -5" in msg and "greater than or equal to 0" in msg and "\n" not in msg


def test_mesh_precision_allows_auto_and_double_only():
    assert Config().electrostatics.mesh_precision == "auto"
    assert Config.from_dict({"electrostatics": {"mesh_precision": "double"}}).electrostatics.mesh_precision == "double"
    with pytest.raises(ConfigError) as e:
        Config.from_dict({"electrostatics": {"mesh_precision": "single"}})
    msg = str(e.value)
    assert "electrostatics.mesh_precision = 'single'" in msg and "'auto'" in msg and "'double'" in msg and "\n" not in msg
