"""Physical validation cases with analytic answers (``chargedem validate``).

Each case measures something in a small run of the engine and compares it with an analytic
value. Cases are registered with :func:`case`; later models add their own.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Callable, Iterable

from chargedem import _core
from chargedem.config import Config


@dataclass(frozen=True)
class CaseResult:
    """One validation measurement: passes when |measured − expected| <= tolerance."""

    name: str
    measured: float
    expected: float
    tolerance: float
    unit: str = ""

    @property
    def passed(self) -> bool:
        return bool(math.isfinite(self.measured) and abs(self.measured - self.expected) <= self.tolerance)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["passed"] = self.passed
        return d


_CASES: list[tuple[str, Callable[[Config], Iterable[CaseResult]]]] = []


def case(group: str):
    """Register a function ``f(config) -> iterable of CaseResult`` under ``group``."""

    def wrap(f: Callable[[Config], Iterable[CaseResult]]):
        _CASES.append((group, f))
        return f

    return wrap


def _material(cfg: Config) -> dict:
    return {
        "radius": cfg.particles.radius_mean,
        "mass": cfg.grain_mass,
        "k_load": cfg.contact.k_load,
        "k_unload": cfg.contact.k_unload,
        "mu": cfg.contact.mu,
        "dt": cfg.integrator.dt,
    }


@case("contacts")
def _collisions(cfg: Config) -> Iterable[CaseResult]:
    m = _material(cfg)
    for wall in (False, True):
        partner = "wall grain" if wall else "grain"
        for v in (1e-3, 10e-3, 60e-3):
            c = _core.validation_head_on(v, wall, **m)
            e = c["expected_restitution"]
            yield CaseResult(f"restitution grain-{partner} at {v * 1e3:g} mm/s", c["restitution"], e, 5e-3 * e)
            t = c["expected_duration"]
            yield CaseResult(f"contact duration grain-{partner} at {v * 1e3:g} mm/s", c["duration"], t, 0.02 * t, "s")


@case("contacts")
def _sliding(cfg: Config) -> Iterable[CaseResult]:
    s = _core.validation_sliding(1e-6, 5e-3, 10, **_material(cfg))
    yield CaseResult("sliding under load: max | |F_t|/(mu F_n) - 1 |", s["worst_friction_ratio_error"], 0.0, 1e-2)
    yield CaseResult("sliding under load: torque vs -l n x F_t (relative)", s["worst_torque_error"], 0.0, 1e-9)
    a = s["expected_acceleration"]
    yield CaseResult("sliding under load: acceleration mu F_n/m", s["acceleration"], a, 1e-2 * a, "m/s^2")
    w = s["expected_spin_up"]
    yield CaseResult("sliding under load: spin-up l mu F_n/I", s["spin_up"], w, 1e-2 * w, "rad/s^2")


@case("conservation")
def _momentum(cfg: Config) -> Iterable[CaseResult]:
    m = _material(cfg)
    dp, dl, _ = _core.validation_oblique_impact(**m)
    yield CaseResult("oblique impact: relative drift of linear momentum", dp, 0.0, 1e-12)
    yield CaseResult("oblique impact: relative drift of angular momentum (orbital + spin)", dl, 0.0, 1e-12)
    dp, _ = _core.validation_periodic_momentum(125, 100_000, 3, **m)
    yield CaseResult("periodic frictional gas, 1e5 steps: relative drift of linear momentum", dp, 0.0, 1e-12)


@case("electrostatics")
def _madelung(cfg: Config) -> Iterable[CaseResult]:
    m_p3m, m_ewald = _core.validation_madelung([0.123, 0.456, 0.789])
    yield CaseResult("NaCl Madelung constant, periodic P3M (mesh 32^3, order 7)", m_p3m, 1.747564594633, 1e-8)
    yield CaseResult("NaCl Madelung constant, 3D Ewald", m_ewald, 1.747564594633, 1e-10)


@case("electrostatics")
def _slab(cfg: Config) -> Iterable[CaseResult]:
    import numpy as np

    from chargedem.electrostatics import slab_forces

    rbar = cfg.particles.radius_mean
    rng = np.random.default_rng(7)
    n, lx = 500, 20 * rbar
    pos = np.column_stack([rng.random(n) * lx, rng.random(n) * lx, rng.random(n) * 10 * rbar])
    q = np.where(rng.random(n) < 0.5, 5e-14, 1e-13)
    f_ref, _ = slab_forces(pos, q, (lx, lx), method="ewald2d")
    rms = float(np.sqrt(np.mean(np.sum(f_ref**2, axis=1))))
    for acc in (1e-3, 1e-4, 1e-5):
        f, _ = slab_forces(pos, q, (lx, lx), accuracy=acc)
        err = float(np.sqrt(np.mean(np.sum((f - f_ref) ** 2, axis=1)))) / rms
        yield CaseResult(f"slab P3M vs 2D Ewald, rms force error asked {acc:g} (500 charges +q/+2q)", err, 0.0, acc)
    # A uniform sheet: a test charge far above a square lattice of charges feels sigma/(2 eps0).
    m = 10
    a = lx / m
    sheet = np.array([[(i + 0.5) * a, (j + 0.5) * a, 0.0] for i in range(m) for j in range(m)])
    probe = np.array([[0.31 * lx, 0.77 * lx, 5 * lx]])
    qs = np.concatenate([np.full(m * m, 5e-14), [1e-20]])
    f, _ = slab_forces(np.vstack([sheet, probe]), qs, (lx, lx), method="ewald2d")
    field = f[-1, 2] / 1e-20
    expected = 5e-14 * m * m / (lx * lx) / (2 * 8.8541878128e-12)
    yield CaseResult("field of a charged square-lattice sheet at z = 5 L: sigma/(2 eps0)", field, expected, 1e-9 * expected, "V/m")


def run_all(config: Config | None = None) -> list[CaseResult]:
    """Run every registered case on the material of ``config`` (default: the paper's)."""
    cfg = config or Config()
    out: list[CaseResult] = []
    for _, f in _CASES:
        out.extend(f(cfg))
    return out
