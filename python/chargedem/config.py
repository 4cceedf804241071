"""Run configuration: pydantic models, validated once at the edge, TOML in and out.

Every quantity is SI unless its name says otherwise (``v_s`` is the paper's shear velocity in
units of 2R̄ per second). Defaults are the paper's reference case with the model decisions of
``physics.md`` (k in N/m, dt = 50 µs, g_prep = 0.1 m/s²).

Definition of the solid fraction used throughout: φ = Σ V_i / (A H_eff), where A = L_x L_y and
H_eff = z_top − z_bot − 2R̄ is the distance between the inner tangent planes of the two layers
of wall grains (z_top, z_bot are the centre planes of the wall grains).
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any, Literal, Optional

import tomli_w
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator


#: Values of ``domain.boundary``.
BOUNDARIES = ("walls", "lees-edwards")


class ConfigError(ValueError):
    """A configuration value is missing, unknown or out of range. The message is one line."""


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", validate_assignment=True, frozen=False)


class ParticlesConfig(_Section):
    """Free grains."""

    n: int = Field(1000, ge=1, le=10_000_000, description="number of free grains")
    radius_mean: float = Field(5e-4, gt=0, le=1.0, description="mean radius R̄ [m]")
    radius_rel_sd: float = Field(0.05, ge=0, lt=0.3, description="relative standard deviation of the radii (truncated at ±3σ) [1]")
    density: float = Field(2400.0, gt=0, description="grain density ρ [kg/m³]; every grain has mass (4/3)π R̄³ ρ")


class DomainConfig(_Section):
    """Box periodic in x and y, bounded in z by two walls of embedded grains (``boundary =
    "walls"``, the paper), or the Lees–Edwards control (``"lees-edwards"``, physics.md §5): no
    walls, z periodic with L_z = H_eff = ΣV/(φ A) (the walled case's H_eff at the same φ, so φ
    is the same), the images above and below offset along x by the accumulated shear, at the
    walled case's shear rate γ̇ = 2 v_w / H_eff."""

    boundary: str = Field("walls", description='"walls" (paper) or "lees-edwards" (control: no walls, z periodic with L_z = H_eff, sheared images)')

    lx: float = Field(0.01, gt=0, description="box length along x [m] (paper: 20R̄)")
    ly: float = Field(0.01, gt=0, description="box length along y [m] (paper: 20R̄)")
    wall_nx: int = Field(10, ge=1, description="wall grains per wall along x (square grid, radius R̄)")
    wall_ny: int = Field(10, ge=1, description="wall grains per wall along y")

    @field_validator("boundary")
    @classmethod
    def _boundary(cls, v: str) -> str:
        if v not in BOUNDARIES:
            raise ValueError(f"domain.boundary = {v!r} is not allowed: use one of {', '.join(repr(b) for b in BOUNDARIES)}")
        return v


class ContactConfig(_Section):
    """Walton–Braun normal force and a kinetic friction law."""

    k_load: float = Field(0.07, gt=0, description="loading stiffness k_l [N/m]")
    k_unload: float = Field(0.08, gt=0, description="unloading stiffness k_u [N/m]; restitution sqrt(k_l/k_u)")
    friction: Literal["haff-werner", "cundall-strack"] = Field("haff-werner", description="tangential law")
    mu: float = Field(0.4, ge=0, le=10, description="friction coefficient μ [1]")
    gamma_t: Optional[float] = Field(None, ge=0, description="Haff–Werner damping γ_t [kg/s] for every pair type; none: m_t/sticking_time per pair type, m_t = (2/7) m* for spheres, m*/3 for disks")
    sticking_time: float = Field(2.5e-4, gt=0, description="Haff–Werner regularisation time τ_t = m_t/γ_t [s] when gamma_t is unset; the default 250 µs is 5 dt at the paper's dt = 50 µs (γ_t = 0.2 m_t/dt there) and does not follow dt, so that changing dt does not change the friction law")
    k_tangential: Optional[float] = Field(None, gt=0, description="Cundall–Strack stiffness k_t [N/m]; none: (2/7) k_l")

    @model_validator(mode="after")
    def _restitution(self) -> "ContactConfig":
        if self.k_unload < self.k_load:
            raise ValueError(f"contact.k_unload = {self.k_unload} must be >= contact.k_load = {self.k_load} (restitution sqrt(k_l/k_u) <= 1)")
        return self


class IntegratorConfig(_Section):
    """Velocity Verlet and neighbor list."""

    dt: float = Field(5e-5, gt=0, description="time step [s]; refused above t_c/20")
    skin: Optional[float] = Field(None, gt=0, description="Verlet skin [m]; none: 0.2 R̄")
    threads: int = Field(1, ge=1, le=512, description="threads of a step (contacts and Coulomb; used from 10 000 particles on, below which one thread is faster; results are identical for any count)")
    sort_interval: int = Field(1000, ge=0, description="steps between spatial sorts of the particles by neighbor cell, from 10 000 particles on (0: never); a sheared bed left unsorted loses its memory locality and slows ~1.8x at 10^5 grains")


class PreparationConfig(_Section):
    """Insertion, settling, compression to φ, hold (physics.md §6.1–6.3)."""

    phi: float = Field(0.55, gt=0, lt=0.9, description="target solid fraction φ = ΣV/(A H_eff) [1] (3D, below 0.64), or area fraction Σ πR²/(L_x H_eff) (2D, below 0.9)")
    phi_insert: float = Field(0.25, gt=0, lt=0.35, description="solid fraction at random insertion [1]")
    g_prep: float = Field(0.1, ge=0, description="gravity during settling [m/s²] (physics.md §1: g would crush these soft grains)")
    drag_time: float = Field(0.05, gt=0, description="preparation drag time τ_d [s], F = −m v/τ_d")
    settle_speed: float = Field(1e-4, gt=0, description="settling ends when the mean speed falls below this [m/s]")
    settle_max_time: float = Field(60.0, gt=0, description="settling fails if not done after this [s]")
    compress_speed: float = Field(1e-3, gt=0, description="speed of the top wall during compression [m/s]")
    hold_time: float = Field(1.0, ge=0, description="hold at φ after compression [s]")


class ShearConfig(_Section):
    """Shear by the walls moving along ±x."""

    v_s: float = Field(10.0, ge=0, le=1000, description="wall speed in units of 2R̄ per second (paper: 1–60); v_w = v_s·2R̄/s")


class ElectrostaticsConfig(_Section):
    """Coulomb forces between charged free grains (slab: periodic in x, y; open in z)."""

    enabled: bool = Field(True, description="compute Coulomb forces once charges are assigned")
    method: Literal["auto", "p3m", "ewald2d", "mmm1d", "ewald3d"] = Field("auto", description="auto: p3m in 3D, mmm1d in 2D; p3m (slab, tuned; on the tilted periodic cell with lees-edwards) or ewald2d (exact slab reference, small N); mmm1d (periodic in x only, for 2D beds); ewald3d (exact tilted-cell reference for lees-edwards, small N)")
    accuracy: float = Field(1e-4, gt=0, lt=1, description="target rms force error relative to the rms Coulomb force [1]")
    update: Literal["adaptive", "extrapolated", "every-step"] = Field("extrapolated", description="adaptive: recompute when the charges moved enough relative to each other (or more than displacement_threshold) and hold the forces in between; extrapolated: recompute at intervals set by the measured error of a quadratic extrapolation in time (through the last three evaluations) of the forces between evaluations; every-step")
    displacement_threshold: Optional[float] = Field(None, gt=0, description="adaptive update threshold [m]; none: chosen from the accuracy so that the staleness stays below half of it")
    mesh_precision: Literal["auto", "double"] = Field("auto", description="floating-point type of the P3M mesh: auto: single precision with analytical differentiation at accuracy >= 1e-5 (it adds ~3e-7 of the rms force, physics.md §4), double otherwise; double: always (the other methods always compute in double)")

    @model_validator(mode="after")
    def _threshold_needs_adaptive(self) -> "ElectrostaticsConfig":
        if self.displacement_threshold is not None and self.update != "adaptive":
            raise ValueError(f"electrostatics.displacement_threshold applies to update = 'adaptive' only (update = '{self.update}')")
        return self


class ChargesConfig(_Section):
    """Charges given to the free grains at t = 0 (physics.md §6.5); wall grains stay neutral.

    Each free grain is "strong" (charge ``strong·q``) or "weak" (``weak·q``). The paper's case is
    strong:weak = 2:1; the charge-magnitude sweep (paper Fig. 5) uses 1:0.5, 2:1 and 3:1.5.
    """

    q: float = Field(5e-14, gt=0, le=1e-9, description="charge unit q [C]; physics.md §1 calibrates 0.05 pC (the paper prints 18 pC: preset paper-3d-18pC)")
    strong: float = Field(2.0, gt=0, le=100, description="charge of a strong grain in units of q [1] (paper: 2)")
    weak: float = Field(1.0, gt=0, le=100, description="charge of a weak grain in units of q [1] (paper: 1)")
    split: Literal["random", "exact"] = Field("random", description="random: each grain strong with probability strong_fraction; exact: round(strong_fraction·N) strong grains")
    strong_fraction: float = Field(0.5, gt=0, lt=1, description="probability (split = random) or fraction (split = exact) of strong grains [1]")

    @model_validator(mode="after")
    def _order(self) -> "ChargesConfig":
        if not self.strong > self.weak:
            raise ValueError(f"charges.strong = {self.strong} must be > charges.weak = {self.weak} (strong grains carry the larger charge)")
        return self


class ProtocolConfig(_Section):
    """Pre-shear of the neutral bed to a steady state, then production (physics.md §6.4–6.5).

    Steady state: u_x(z) in ``observables.n_slices`` slices and T_z = Σ½ m v_z² are averaged over
    windows; the bed is steady once ``steady_windows`` consecutive windows each agree with the
    window before (max_k |Δu_k| < profile_tolerance·v_w and |ΔT_z|/T_z < temperature_tolerance)
    and the strain γ̇t, γ̇ = 2v_w/H_eff, has reached ``min_strain`` (H_eff from the config alone,
    N(4/3)πR̄³(1 + 3σ_R²)/(φA), so that the automatic choices are fixed before the run starts). At small N the window means
    are noisy: loosen the tolerances or lengthen the window rather than raising the cap.
    """

    steady_window: Optional[float] = Field(None, gt=0, description="averaging window of the steady-state test [s]; none: max(1 s, 2/γ̇)")
    steady_probe_interval: float = Field(0.05, gt=0, description="u_x(z) and T_z are sampled this often inside a window [s]")
    steady_windows: int = Field(3, ge=1, le=1000, description="consecutive windows that must each agree with the window before [1]")
    profile_tolerance: float = Field(0.05, gt=0, description="allowed max_k |Δu_k| between windows, in units of v_w [1]")
    temperature_tolerance: float = Field(0.10, gt=0, description="allowed |ΔT_z|/T_z between windows [1]")
    min_strain: float = Field(10.0, ge=0, description="minimum pre-shear strain γ̇t [1]")
    max_shear_time: Optional[float] = Field(None, gt=0, description="pre-shear fails if not steady after this [s]; none: max(60 s, 10 × the min-strain time)")
    production_time: float = Field(500.0, gt=0, le=1e7, description="production after charging [s] (paper: 500); a multiple of observables.interval")
    average_from: Optional[float] = Field(None, ge=0, description="start of the steady-state averages (S_∞, histograms, profile) [s after charging]; none: 0.6 × production_time (paper: 300 of 500 s)")


class ObservablesConfig(_Section):
    """What is sampled during production and how often (physics.md §7)."""

    interval: float = Field(1.0, gt=0, description="sampling interval of every observable [s]; a multiple of integrator.dt")
    n_slices: int = Field(10, ge=1, le=1000, description="height slices between the inner tangent planes of the walls (paper: 10)")
    r_cut: Optional[float] = Field(None, gt=0, description="neighbour radius of S [m]; none: 3R̄ (paper)")
    n_shuffles: int = Field(50, ge=2, le=100_000, description="label shuffles for the baseline S_shuf (seeded from (seed, sample index)) [1]")
    msd_interval: Optional[float] = Field(None, gt=0, description="spacing of the z frames for the MSD [s]; none: 0.1 s × 10/v_s (at most observables.interval), rounded to whole steps")
    msd_block: Optional[float] = Field(None, gt=0, description="length of one MSD block (one D_z per block, lags up to half a block) [s]; none: 100 s × max(1, 10/v_s), at most production_time")
    msd_origin_interval: float = Field(1.0, gt=0, description="spacing of the MSD time origins [s] (physics.md §7: 1 s)")
    msd_lower: float = Field(0.05, ge=0, description="D_z fit window starts where MSD > msd_lower·(2R̄)² [1]")
    msd_upper: float = Field(1.0, gt=0, description="D_z fit window ends where MSD >= msd_upper·(2R̄)² [1]")


class OutputConfig(_Section):
    """Files of a run directory besides the time series."""

    trajectory_interval: float = Field(10.0, gt=0, description="GSD frame interval during production [s]; a multiple of observables.interval")
    checkpoint_interval: float = Field(50.0, gt=0, description="checkpoint interval in simulated time [s]; a multiple of observables.interval")
    figures: bool = Field(True, description="draw figures/ at the end of the run")


class Config(_Section):
    """A whole run. Build with ``Config()`` (defaults), ``Config.from_toml(path)`` or keywords."""

    seed: int = Field(0, ge=0, lt=2**63, description="seed of every random choice (radii, insertion, charges)")
    dimension: Literal[2, 3] = Field(3, description="3: spheres in a box periodic in x, y; 2: disks in the x–z plane, periodic in x (z is the gap direction in both)")
    particles: ParticlesConfig = Field(default_factory=ParticlesConfig)
    domain: DomainConfig = Field(default_factory=DomainConfig)
    contact: ContactConfig = Field(default_factory=ContactConfig)
    integrator: IntegratorConfig = Field(default_factory=IntegratorConfig)
    preparation: PreparationConfig = Field(default_factory=PreparationConfig)
    shear: ShearConfig = Field(default_factory=ShearConfig)
    electrostatics: ElectrostaticsConfig = Field(default_factory=ElectrostaticsConfig)
    charges: ChargesConfig = Field(default_factory=ChargesConfig)
    protocol: ProtocolConfig = Field(default_factory=ProtocolConfig)
    observables: ObservablesConfig = Field(default_factory=ObservablesConfig)
    output: OutputConfig = Field(default_factory=OutputConfig)

    @property
    def coulomb_method(self) -> str:
        """The solver that ``electrostatics.method`` selects for this dimension."""
        m = self.electrostatics.method
        if m == "auto":
            return "p3m" if self.dimension == 3 else "mmm1d"
        return m

    @model_validator(mode="after")
    def _solver_fits_dimension(self) -> "Config":
        m = self.electrostatics.method
        if self.dimension == 3 and m == "mmm1d":
            raise ValueError("electrostatics.method = 'mmm1d' is for 2D beds (periodic in x only); in 3D use 'p3m' or 'ewald2d'")
        if self.dimension == 2 and m in ("p3m", "ewald2d", "ewald3d"):
            raise ValueError(f"electrostatics.method = '{m}' is a 3D solver; a 2D bed (periodic in x only) needs 'mmm1d' (or 'auto')")
        le = self.domain.boundary == "lees-edwards"
        if le and self.dimension != 3:
            raise ValueError("domain.boundary = 'lees-edwards' is a 3D control; a 2D bed needs domain.boundary = 'walls'")
        if le and m == "ewald2d":
            raise ValueError("electrostatics.method = 'ewald2d' is a slab solver; domain.boundary = 'lees-edwards' needs 'p3m', 'ewald3d' or 'auto'")
        if not le and m == "ewald3d":
            raise ValueError("electrostatics.method = 'ewald3d' needs domain.boundary = 'lees-edwards' (a periodic z); walls take 'p3m' or 'ewald2d'")
        return self

    @model_validator(mode="after")
    def _friction_resolved(self) -> "Config":
        # The explicit update of -γ_t v_t on the tangential mode (effective mass m_t) is stable for
        # dt < 2 m_t/γ_t; refusing dt > m_t/γ_t keeps the regularised sticking resolved in time.
        # Grain–grain pairs have the smaller m_t (m/7), hence the shorter time.
        c = self.contact
        if c.friction != "haff-werner":
            return self
        tau = c.sticking_time if c.gamma_t is None else self.tangential_mass_factor * 0.5 * self.grain_mass / c.gamma_t if c.gamma_t > 0 else float("inf")
        if self.integrator.dt > tau:
            what = f"contact.sticking_time = {c.sticking_time:.4g} s" if c.gamma_t is None else f"m_t/γ_t = {tau:.4g} s (contact.gamma_t = {c.gamma_t:.4g} kg/s, grain–grain m_t = {self.tangential_mass_factor:.4g} m/2)"
            raise ValueError(f"integrator.dt = {self.integrator.dt:.4g} s must be at most the Haff–Werner regularisation time {what}")
        return self

    @model_validator(mode="after")
    def _packing_limit(self) -> "Config":
        if self.dimension == 3 and self.preparation.phi >= 0.64:
            raise ValueError(f"preparation.phi = {self.preparation.phi!r} must be less than 0.64 in 3D (random close packing of spheres)")
        return self

    # -- construction -------------------------------------------------------------------------
    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str = "config") -> "Config":
        """Validate a nested dict; raise :class:`ConfigError` with one line per problem."""
        try:
            return cls.model_validate(data)
        except ValidationError as e:
            raise ConfigError(format_validation_error(e, source)) from None

    @classmethod
    def from_toml(cls, path: str | Path) -> "Config":
        """Read and validate a TOML file."""
        p = Path(path)
        if not p.is_file():
            raise ConfigError(f"{p}: config file does not exist")
        try:
            data = tomllib.loads(p.read_text())
        except tomllib.TOMLDecodeError as e:
            raise ConfigError(f"{p}: not valid TOML: {e}") from None
        return cls.from_dict(data, source=str(p))

    @classmethod
    def from_toml_string(cls, text: str, source: str = "config") -> "Config":
        """Validate TOML text."""
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as e:
            raise ConfigError(f"{source}: not valid TOML: {e}") from None
        return cls.from_dict(data, source=source)

    def to_toml(self) -> str:
        """The resolved config (every default filled in) as TOML."""
        return tomli_w.dumps(_drop_none(self.model_dump()))

    def write_toml(self, path: str | Path) -> None:
        """Write :meth:`to_toml` atomically."""
        from chargedem.io import atomic_write_text

        atomic_write_text(Path(path), self.to_toml())

    def with_updates(self, **dotted: Any) -> "Config":
        """A copy with dotted keys replaced, e.g. ``with_updates(**{"shear.v_s": 20})``."""
        data = self.model_dump()
        for key, value in dotted.items():
            node = data
            parts = key.split(".")
            for part in parts[:-1]:
                if part not in node or not isinstance(node[part], dict):
                    raise ConfigError(f"config: unknown section '{part}' in key '{key}'")
                node = node[part]
            node[parts[-1]] = value
        return Config.from_dict(data)

    # -- derived quantities ---------------------------------------------------------------------
    @property
    def grain_mass(self) -> float:
        """m = (4/3)π R̄³ ρ [kg]."""
        return 4.0 / 3.0 * math.pi * self.particles.radius_mean**3 * self.particles.density

    def grain_measure(self, radius):
        """Volume (3D, 4/3 π R³ [m³]) or area (2D, π R² [m²]) of grains of the given radii."""
        return 4.0 / 3.0 * math.pi * radius**3 if self.dimension == 3 else math.pi * radius**2

    @property
    def cross_section(self) -> float:
        """A = L_x L_y [m²] (3D) or L_x [m] (2D): solid fraction = Σ measure / (cross_section H_eff)."""
        return self.domain.lx * self.domain.ly if self.dimension == 3 else self.domain.lx

    @property
    def inertia_factor(self) -> float:
        """I/(m R²): 2/5 for spheres, 1/2 for disks."""
        return 0.4 if self.dimension == 3 else 0.5

    @property
    def tangential_mass_factor(self) -> float:
        """m_t/m* of the contact's sliding mode, κ/(1 + κ) with κ = I/(m R²): 2/7 for spheres, 1/3 for disks
        (written as those fractions, so that the sphere value keeps its bits)."""
        return 2.0 / 7.0 if self.dimension == 3 else 1.0 / 3.0

    @property
    def wall_speed(self) -> float:
        """v_w = v_s · 2R̄ per second [m/s]."""
        return self.shear.v_s * 2.0 * self.particles.radius_mean

    @property
    def skin(self) -> float:
        """Verlet skin [m]."""
        return self.integrator.skin if self.integrator.skin is not None else 0.2 * self.particles.radius_mean

    def core_params(self) -> dict[str, Any]:
        """Run parameters in the form the compiled core takes."""
        m = self.grain_mass
        dt = self.integrator.dt
        c = self.contact

        def gamma(reduced_mass: float) -> float:
            return c.gamma_t if c.gamma_t is not None else self.tangential_mass_factor * reduced_mass / c.sticking_time

        return {
            "dt": dt,
            "skin": self.skin,
            "k_load": c.k_load,
            "k_unload": c.k_unload,
            "friction": c.friction,
            "mu": c.mu,
            "gamma_grain": gamma(0.5 * m),
            "gamma_wall": gamma(m),
            "k_tangential": c.k_tangential if c.k_tangential is not None else 2.0 / 7.0 * c.k_load,
            "gravity": [0.0, 0.0, 0.0],
            "drag_time": None,
            "threads": self.integrator.threads,
            "sort_interval": self.integrator.sort_interval,
        }


def _drop_none(d: Any) -> Any:
    """TOML has no null: an unset optional is written as absent (and reads back as None)."""
    if isinstance(d, dict):
        return {k: _drop_none(v) for k, v in d.items() if v is not None}
    return d


def format_validation_error(e: ValidationError, source: str) -> str:
    """One line per problem: ``source: key = value: what is allowed``."""
    lines = []
    for err in e.errors():
        loc = ".".join(str(p) for p in err["loc"])
        if err["type"] == "extra_forbidden":
            section = _section_for(err["loc"][:-1])
            allowed = ", ".join(sorted(section.model_fields)) if section else "?"
            lines.append(f"{source}: unknown key '{loc}' (allowed here: {allowed})")
        else:
            value = err.get("input")
            msg = err["msg"]
            if msg.startswith("Value error, "):
                msg = msg[len("Value error, "):]
            if isinstance(value, dict):
                lines.append(f"{source}: {loc}: {msg}" if loc else f"{source}: {msg}")
            else:
                lines.append(f"{source}: {loc} = {value!r}: {msg}")
    return "; ".join(lines)


def _section_for(loc: tuple) -> type[BaseModel] | None:
    model: type[BaseModel] = Config
    for part in loc:
        field = model.model_fields.get(str(part))
        if field is None or not (isinstance(field.annotation, type) and issubclass(field.annotation, BaseModel)):
            return None
        model = field.annotation
    return model
