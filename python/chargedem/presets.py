"""Named run configurations: ``chargedem run --preset NAME``.

Each preset is a function returning a :class:`~chargedem.config.Config`; its docstring says what
it is for. ``PRESETS`` maps the names to them.
"""

from __future__ import annotations

from typing import Callable

from chargedem.config import Config, ConfigError


def _electrostatics_off() -> dict:
    """``electrostatics.enabled = false`` where this chargedem has the section (feature check)."""
    return {"electrostatics.enabled": False} if "electrostatics" in Config.model_fields else {}


def paper_3d() -> Config:
    """The paper's reference case (Yoshimatsu et al. 2017, Figs. 2 and 4b): N = 1000, φ = 0.55, v_s = 10,
    +q/+2q with q = 0.05 pC (physics.md §1), 500 s of production after a steady pre-shear.

    These are the defaults of :class:`Config`.
    """
    return Config()


def paper_3d_18pc() -> Config:
    """The reference case with the paper's printed charge, q = 18 pC ("1.8×10 pC").

    Not the default, and only a stress test: physics.md §1 shows that 18 pC cannot give the paper's
    physics. The wall field, σ/(2ε0) ≈ 1.5e7 V/m, is five times the breakdown field of air; the
    electrostatic pressure on the walls (≈ 1e3 Pa) strains the k_l = 0.07 N/m contacts fifteen
    times over, so the bed is crushed onto the walls (overlaps ≈ 20 R̄); and the competition measure
    Γ = qΔφ_cw/(m⟨v_z²⟩) is ~1e4–1e5 at every v_s, which means complete segregation and no optimal
    shear velocity. Expect ``max_overlap_over_R`` far above 1 in the time series.
    """
    return Config().with_updates(**{"charges.q": 1.8e-11})


def smoke() -> Config:
    """A small, short case for tests and quick checks (seconds): 150 grains in a 10R̄ × 10R̄ box with
    5 × 5 grains per wall, loose steady-state tolerances, 2 s of production sampled every 0.1 s.

    Electrostatic forces are switched off where the engine has them (the observables, E_MI
    included, are still computed from the charges), so the preset tests the pipeline, not the
    Coulomb solver.
    """
    return Config().with_updates(
        **{
            "seed": 7,
            "particles.n": 150,
            "domain.lx": 5e-3,
            "domain.ly": 5e-3,
            "domain.wall_nx": 5,
            "domain.wall_ny": 5,
            "preparation.compress_speed": 5e-3,
            "preparation.hold_time": 0.1,
            "protocol.steady_window": 0.25,
            "protocol.steady_probe_interval": 0.025,
            "protocol.steady_windows": 2,
            "protocol.profile_tolerance": 0.5,
            "protocol.temperature_tolerance": 0.8,
            "protocol.min_strain": 2.0,
            "protocol.max_shear_time": 10.0,
            "protocol.production_time": 2.0,
            "protocol.average_from": 1.0,
            "observables.interval": 0.1,
            "observables.n_shuffles": 20,
            "observables.msd_interval": 0.01,
            "observables.msd_block": 1.0,
            "observables.msd_origin_interval": 0.05,
            "observables.msd_lower": 0.01,
            "output.trajectory_interval": 0.5,
            "output.checkpoint_interval": 0.5,
            **_electrostatics_off(),
        }
    )


def demo() -> Config:
    """``make demo``: the reference case (paper-3d) shortened to finish in about 10 minutes on a
    2-core machine: 120 s of production (not 500), sampled every 1 s, frames every 10 s,
    averages over the last 60 s, two MSD blocks of 60 s, and the Coulomb solver tuned to
    electrostatics.accuracy = 1e-3 instead of 1e-4.

    Why the looser accuracy: it keeps the demo within its ten minutes on a 2-core machine with
    room to spare (an rms force error 1e-3 of the Coulomb force, itself ~1e-2 of the contact
    forces). At the paper's 1e-4 the reference bed runs at ~4 000 steps/s with the default
    extrapolated Coulomb update (docs/performance.md), so the same run takes about 12 minutes:
    ``chargedem run --preset demo --set electrostatics.accuracy=1e-4``.
    """
    return Config().with_updates(
        **{
            "electrostatics.accuracy": 1e-3,
            "protocol.production_time": 120.0,
            "protocol.average_from": 60.0,
            "observables.msd_block": 60.0,
            "output.checkpoint_interval": 30.0,
        }
    )


def paper_2d() -> Config:
    """The paper's two-dimensional variant (Fig. 3d): disks in the x–z plane between two rows of
    wall disks sheared along ±x, periodic in x. The paper gives no size for it; this preset takes
    N = 400 disks in a strip L_x = 40R̄ with 20 wall disks per wall, area fraction
    φ = Σ πR²/(L_x H_eff) = 0.75 (so H_eff ≈ 42R̄), v_s = 10, 500 s of production.
    Disks keep the grains' mass (4/3)π R̄³ ρ and have I = m R²/2.
    """
    rbar = 5e-4
    return Config().with_updates(
        **{
            "dimension": 2,
            "particles.n": 400,
            "domain.lx": 40 * rbar,
            "domain.ly": 20 * rbar,
            "domain.wall_nx": 20,
            "domain.wall_ny": 1,
            "preparation.phi": 0.75,
        }
    )


def paper_lees_edwards() -> Config:
    """The Lees–Edwards control of the reference case (the paper's closing remark, physics.md §5):
    the same N = 1000 grains, φ = 0.55, v_s = 10 and charges, but no walls: z periodic with
    L_z = H_eff = ΣV/(φA) and the images above and below offset along x at γ̇ = 2v_w/H_eff.
    Expected: no segregation (ΔS ≈ 0, flat histograms across z).
    """
    return Config().with_updates(**{"domain.boundary": "lees-edwards"})


PRESETS: dict[str, Callable[[], Config]] = {
    "paper-3d": paper_3d,
    "paper-lees-edwards": paper_lees_edwards,
    "paper-3d-18pC": paper_3d_18pc,
    "paper-2d": paper_2d,
    "smoke": smoke,
    "demo": demo,
}


def preset(name: str) -> Config:
    """The config of preset ``name``; :class:`ConfigError` lists the names if it is unknown."""
    try:
        return PRESETS[name]()
    except KeyError:
        raise ConfigError(f"preset {name!r} does not exist (presets: {', '.join(PRESETS)})") from None


__all__ = ["PRESETS", "preset", "paper_2d", "paper_3d", "paper_lees_edwards", "paper_3d_18pc", "smoke", "demo"]
