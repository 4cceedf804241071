"""Study files: a base config and the axes to vary, validated like any config (``chargedem sweep``).

A study file is TOML::

    [study]
    name = "phi-vs"                      # the study directory defaults to runs/<name>
    description = "phi x v_s grid"
    base_preset = "paper-3d"             # or base_config = "base.toml" (relative to the study file)
    scale = "quick"                      # free label shown in the report
    notes = ["N = 250 instead of 1000"]  # what differs from the paper (shown in the report)

    [base]                               # overrides of the base config, nested tables or dotted keys
    "particles.n" = 250
    [base.protocol]
    production_time = 60.0

    [[grid]]                             # one or more grids; the study is the union of their points
    name = "phase"
    phi = [0.52, 0.55, 0.58]             # preparation.phi
    v_s = [2, 5, 10, 20, 45]             # shear.v_s [2R̄/s]
    charge_scale = [1.0]                 # multiplies charges.strong and charges.weak (paper: 0.5, 1, 1.5)
    charge_ratio = [2.0]                 # strong:weak; charges.strong = ratio × charges.weak
    seeds = 3                            # a count (seeds seed_start, seed_start+1, ...) or a list
    seed_start = 0
    dimension = [3]                      # 3, or 2 (use base_preset = "paper-2d" for the 2D bed's box and walls)
    boundary = ["walls"]                 # "walls" (paper) or "lees-edwards" (the control, domain.boundary)
    vary = { "protocol.production_time" = [60.0, 120.0] }   # any other key as an axis
    set = { "electrostatics.accuracy" = 1e-3 }               # fixed overrides of this grid only

    [analysis]
    average_from = 300.0                 # S_∞ window t >= this [s]; none: each run's protocol.average_from
    reference_phi = 0.55                 # Figs. 3a, 4c, 6c (nearest φ present)
    reference_v_s = 10.0                 # Fig. 2b (nearest v_s present)
    charge_phi = 0.56                    # Fig. 6a (nearest φ present with several charge scales)

An axis left out takes the base config's value. Every point's config is resolved with
:func:`chargedem.run.resolve`, so a study whose points the pipeline could not run fails here,
before anything starts. A point's run directory is named by :func:`config_hash` of its
resolved config; points of different grids with the same config share one run.
"""

from __future__ import annotations

import hashlib
import itertools
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Optional, Union

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from chargedem.config import Config, ConfigError, format_validation_error

#: Axes every grid may name, in the order of the run table; "seed" is not part of a point's key.
AXES = ("dimension", "boundary", "phi", "v_s", "charge_scale", "charge_ratio")
STUDIES_DIR = Path(__file__).parent / "studies"


class StudyError(ConfigError):
    """A study file is missing, invalid, or asks for something this chargedem cannot run. One line."""


# -- what the installed chargedem supports ------------------------------------------------------------
def supported_dimensions() -> tuple[int, ...]:
    """The values :class:`Config` accepts for ``dimension``."""
    return (2, 3) if "dimension" in Config.model_fields else (3,)


def supported_boundaries() -> tuple[str, ...]:
    """"walls", plus "lees-edwards" where :class:`Config` accepts ``domain.boundary = "lees-edwards"``."""
    dom = Config.model_fields["domain"].annotation
    if "boundary" not in dom.model_fields:
        return ("walls",)
    try:
        Config.from_dict({"domain": {"boundary": "lees-edwards"}})
    except ConfigError:
        return ("walls",)
    return ("walls", "lees-edwards")


# -- the schema -----------------------------------------------------------------------------------------
class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class StudyMeta(_Section):
    """``[study]``: what the study is and where its base config comes from."""

    name: str = Field(..., min_length=1, max_length=100, pattern=r"^[A-Za-z0-9][A-Za-z0-9._-]*$", description="study name (a file name)")
    description: str = Field("", description="one line shown in the report")
    base_preset: Optional[str] = Field(None, description="preset of the base config (chargedem.presets)")
    base_config: Optional[str] = Field(None, description="TOML config of the base, relative to the study file")
    scale: str = Field("", description="label of the scale (quick, paper, ...)")
    notes: list[str] = Field(default_factory=list, description="what differs from the paper's protocol (shown in the report)")

    @model_validator(mode="after")
    def _one_base(self) -> "StudyMeta":
        if self.base_preset is not None and self.base_config is not None:
            raise ValueError("give study.base_preset or study.base_config, not both")
        return self


def _positive_unique(name: str, values: Optional[list]) -> Optional[list]:
    if values is None:
        return None
    if not values:
        raise ValueError(f"{name} must list at least one value")
    if len(set(values)) != len(values):
        raise ValueError(f"{name} lists a value twice: {values}")
    return values


class Grid(_Section):
    """``[[grid]]``: a full factorial grid of points (the product of its axes) times seeds."""

    name: str = Field(..., min_length=1, pattern=r"^[A-Za-z0-9][A-Za-z0-9._-]*$", description="grid name")
    phi: Optional[list[float]] = Field(None, description="preparation.phi values [1]")
    v_s: Optional[list[float]] = Field(None, description="shear.v_s values [2R̄/s]")
    charge_scale: Optional[list[float]] = Field(None, description="factors on charges.strong and charges.weak [1]")
    charge_ratio: Optional[list[float]] = Field(None, description="strong:weak ratios; charges.strong = ratio × charges.weak [1]")
    seeds: Union[int, list[int]] = Field(1, description="number of seeds, or the seeds themselves")
    seed_start: int = Field(0, ge=0, description="first seed when seeds is a count")
    dimension: Optional[list[int]] = Field(None, description="spatial dimension of the bed (3, or 2 with a 2D base such as the paper-2d preset)")
    boundary: Optional[list[Literal["walls", "lees-edwards"]]] = Field(None, description="walls (paper) or lees-edwards (the control: no walls, sheared periodic z)")
    vary: dict[str, list[Any]] = Field(default_factory=dict, description="further axes: dotted config key -> values")
    set: dict[str, Any] = Field(default_factory=dict, description="fixed overrides of this grid: dotted config key -> value")

    @field_validator("phi", "v_s", "charge_scale", "charge_ratio")
    @classmethod
    def _positive(cls, v, info):
        v = _positive_unique(info.field_name, v)
        if v is not None and any(not (math.isfinite(x) and x > 0) for x in v):
            raise ValueError(f"{info.field_name} values must be finite and > 0, got {v}")
        return v

    @field_validator("dimension", "boundary")
    @classmethod
    def _unique(cls, v, info):
        return _positive_unique(info.field_name, v)

    @field_validator("seeds")
    @classmethod
    def _seeds(cls, v):
        if isinstance(v, int):
            if v < 1:
                raise ValueError(f"seeds = {v}: give a count >= 1 or a list of seeds")
        else:
            _positive_unique("seeds", v)
            if any(s < 0 for s in v):
                raise ValueError(f"seeds must be >= 0, got {v}")
        return v

    @field_validator("vary")
    @classmethod
    def _vary(cls, v):
        for key, values in v.items():
            _positive_unique(f"vary.{key}", values)
        return v

    def seed_list(self) -> list[int]:
        return list(range(self.seed_start, self.seed_start + self.seeds)) if isinstance(self.seeds, int) else list(self.seeds)


class AnalysisOptions(_Section):
    """``[analysis]``: the averaging window and the reference cases of the figures."""

    average_from: Optional[float] = Field(None, ge=0, description="S_∞ window t >= average_from [s]; none: each run's protocol.average_from (paper: 300)")
    reference_phi: float = Field(0.55, gt=0, lt=1, description="φ of Figs. 3a, 4c, 6c (nearest present)")
    reference_v_s: float = Field(10.0, gt=0, description="v_s of Fig. 2b (nearest present) [2R̄/s]")
    charge_phi: float = Field(0.56, gt=0, lt=1, description="φ of Fig. 6a (nearest present with several charge scales)")


class StudyFile(_Section):
    """A whole study file."""

    study: StudyMeta
    base: dict[str, Any] = Field(default_factory=dict, description="overrides of the base config")
    grid: list[Grid] = Field(..., min_length=1, description="the grids")
    analysis: AnalysisOptions = Field(default_factory=AnalysisOptions)

    @model_validator(mode="after")
    def _names(self) -> "StudyFile":
        names = [g.name for g in self.grid]
        dup = {n for n in names if names.count(n) > 1}
        if dup:
            raise ValueError(f"grid names must be distinct, repeated: {sorted(dup)}")
        return self


# -- points -----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Point:
    """One run of a study: its coordinates, its resolved config and the hash that names its directory."""

    key: tuple  # ((axis, value), ...) without the seed; the same for every seed of a point
    seed: int
    config: Config
    hash: str
    grids: tuple[str, ...] = field(default=())

    @property
    def axes(self) -> dict[str, Any]:
        return dict(self.key)

    def meta(self) -> dict[str, Any]:
        """The content of ``point.json``."""
        return {"hash": self.hash, "seed": self.seed, "axes": self.axes, "grids": list(self.grids)}


def config_hash(cfg: Config) -> str:
    """16 hex digits of the SHA-256 of the resolved config's TOML (seed included)."""
    return hashlib.sha256(cfg.to_toml().encode()).hexdigest()[:16]


def flatten(d: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested tables to dotted keys (a key may itself be dotted: ``"particles.n" = 250``)."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(flatten(v, key + "."))
        else:
            out[key] = v
    return out


@dataclass
class Study:
    """A validated study file with its base config; :meth:`points` lists every run."""

    spec: StudyFile
    base: Config
    source: str
    text: str

    @property
    def name(self) -> str:
        return self.spec.study.name

    @classmethod
    def from_toml(cls, path: str | Path) -> "Study":
        p = Path(path)
        if not p.is_file():
            raise StudyError(f"{p}: study file does not exist")
        return cls.from_toml_string(p.read_text(), source=str(p), base_dir=p.parent)

    @classmethod
    def from_toml_string(cls, text: str, source: str = "study", base_dir: Optional[Path] = None) -> "Study":
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as e:
            raise StudyError(f"{source}: not valid TOML: {e}") from None
        try:
            spec = StudyFile.model_validate(data)
        except ValidationError as e:
            raise StudyError(_study_error(e, source)) from None
        base = _base_config(spec, source, base_dir or Path("."))
        study = cls(spec, base, source, text)
        study.points()  # validates every point
        return study

    def points(self) -> list[Point]:
        """Every run of the study, deduplicated by hash, in grid order; raises :class:`StudyError`."""
        cached = self.__dict__.get("_points")
        if cached is None:
            cached = self.__dict__["_points"] = self._plan()
        return list(cached)

    def _plan(self) -> list[Point]:
        from chargedem.run import resolve

        by_hash: dict[str, Point] = {}
        for g in self.spec.grid:
            _check_supported(g, self.source)
            axes: list[tuple[str, list]] = [
                (name, getattr(g, name)) for name in AXES if getattr(g, name) is not None
            ] + [(f"vary.{k}", v) for k, v in g.vary.items()]
            names = [a for a, _ in axes]
            for combo in itertools.product(*[vals for _, vals in axes]):
                coords = dict(zip(names, combo))
                for seed in g.seed_list():
                    cfg = self._config(g, coords, seed)
                    try:
                        resolved = resolve(cfg)
                    except ConfigError as e:
                        raise StudyError(f"{self.source}: grid '{g.name}' point {_fmt_coords(coords)} seed {seed}: {e}") from None
                    h = config_hash(resolved)
                    key = tuple(sorted(self._key(coords, resolved).items()))
                    if h in by_hash:
                        old = by_hash[h]
                        if g.name not in old.grids:
                            by_hash[h] = Point(old.key, old.seed, old.config, h, old.grids + (g.name,))
                    else:
                        by_hash[h] = Point(key, seed, resolved, h, (g.name,))
        return list(by_hash.values())

    def _config(self, g: Grid, coords: dict[str, Any], seed: int) -> Config:
        updates: dict[str, Any] = {"seed": seed}
        updates.update(flatten(g.set))
        base_ch = self.base.charges
        weak = base_ch.weak
        ratio = coords.get("charge_ratio", None)
        scale = coords.get("charge_scale", None)
        if ratio is not None or scale is not None:
            r = ratio if ratio is not None else base_ch.strong / base_ch.weak
            s = scale if scale is not None else 1.0
            updates["charges.weak"] = weak * s
            updates["charges.strong"] = r * weak * s
        if "phi" in coords:
            updates["preparation.phi"] = coords["phi"]
        if "v_s" in coords:
            updates["shear.v_s"] = coords["v_s"]
        if coords.get("dimension", 3) != 3:
            updates["dimension"] = coords["dimension"]
        if coords.get("boundary", "walls") != "walls":
            updates["domain.boundary"] = coords["boundary"]
        for k, v in coords.items():
            if k.startswith("vary."):
                updates[k[len("vary."):]] = v
        try:
            return self.base.with_updates(**updates)
        except ConfigError as e:
            raise StudyError(f"{self.source}: grid '{g.name}' point {_fmt_coords(coords)}: {e}") from None

    def _key(self, coords: dict[str, Any], cfg: Config) -> dict[str, Any]:
        """Every axis of :data:`AXES` (from the config where the grid does not name it), plus the vary axes."""
        base_ch = self.base.charges
        key = {
            "dimension": coords.get("dimension", 3),
            "boundary": coords.get("boundary", "walls"),
            "phi": float(cfg.preparation.phi),
            "v_s": float(cfg.shear.v_s),
            "charge_scale": float(round(cfg.charges.weak / base_ch.weak, 12)),
            "charge_ratio": float(round(cfg.charges.strong / cfg.charges.weak, 12)),
        }
        key.update({k: v for k, v in coords.items() if k.startswith("vary.")})
        return key


def _fmt_coords(coords: dict[str, Any]) -> str:
    return "(" + ", ".join(f"{k} = {v}" for k, v in coords.items()) + ")"


def _check_supported(g: Grid, source: str) -> None:
    dims, bounds = supported_dimensions(), supported_boundaries()
    for d in g.dimension or ():
        if d not in dims:
            raise StudyError(f"{source}: grid '{g.name}': dimension = {d} is not supported by this chargedem (supported: {', '.join(map(str, dims))}); "
                             "the 2D variant is not implemented yet")
    for b in g.boundary or ():
        if b not in bounds:
            raise StudyError(f"{source}: grid '{g.name}': boundary = {b!r} is not supported by this chargedem (supported: {', '.join(bounds)})")


def _base_config(spec: StudyFile, source: str, base_dir: Path) -> Config:
    from chargedem.presets import preset

    m = spec.study
    try:
        if m.base_config is not None:
            p = Path(m.base_config)
            cfg = Config.from_toml(p if p.is_absolute() else base_dir / p)
        else:
            cfg = preset(m.base_preset) if m.base_preset is not None else Config()
        return cfg.with_updates(**flatten(spec.base)) if spec.base else cfg
    except ConfigError as e:
        raise StudyError(f"{source}: base config: {e}") from None


def _study_error(e: ValidationError, source: str) -> str:
    lines = []
    for err in e.errors():
        loc = ".".join(str(p) for p in err["loc"])
        msg = err["msg"]
        if msg.startswith("Value error, "):
            msg = msg[len("Value error, "):]
        if err["type"] == "extra_forbidden":
            lines.append(f"{source}: unknown key '{loc}'")
        elif err["type"] == "missing":
            lines.append(f"{source}: {loc} is required")
        else:
            lines.append(f"{source}: {loc}: {msg}" if loc else f"{source}: {msg}")
    return "; ".join(lines)


def bundled_studies() -> dict[str, Path]:
    """The study files shipped in ``chargedem/studies``, by stem."""
    return {p.stem: p for p in sorted(STUDIES_DIR.glob("*.toml"))}


def load_study(name_or_path: str | Path) -> Study:
    """A study file by path, or a bundled study by name (``quick-3d``, ``paper-3d``, ...)."""
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists():
        return Study.from_toml(p)
    studies = bundled_studies()
    if str(name_or_path) in studies:
        return Study.from_toml(studies[str(name_or_path)])
    raise StudyError(f"{name_or_path}: no such study file, and no bundled study of that name (bundled: {', '.join(studies)})")


__all__ = ["Study", "StudyFile", "Grid", "Point", "StudyError", "AXES", "config_hash", "load_study", "bundled_studies", "supported_dimensions",
           "supported_boundaries", "format_validation_error"]
