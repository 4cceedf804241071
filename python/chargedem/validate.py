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


def run_all(config: Config | None = None) -> list[CaseResult]:
    """Run every registered case on the material of ``config`` (default: the paper's)."""
    cfg = config or Config()
    out: list[CaseResult] = []
    for _, f in _CASES:
        out.extend(f(cfg))
    return out
