"""Every observable of the paper (physics.md §7), sampled from a :class:`Simulation`.

Built on :mod:`chargedem.analysis`; this module only gathers the state, picks the geometry and
names the columns (with units) that :mod:`chargedem.run` writes to the time series.

Geometry. Free grains only, in id order; x and y periodic (minimum image), z bounded by the
inner tangent planes of the wall layers, z_lo = z_bot + R̄ and z_hi = z_top − R̄, which are also
the range of the ``n_slices`` height slices. Labels: 1 for strong, 0 for weak grains.

Random numbers. The label shuffles of S_shuf at sample k are drawn from
``SeedSequence([seed, SHUFFLE_STREAM, k])``: a resumed run redraws exactly the same shuffles,
and no generator state has to be checkpointed.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Optional

import numpy as np

from chargedem.analysis.profiles import height_histograms, nearest_neighbour_distance, velocity_profile
from chargedem.analysis.segregation import segregation_analysis
from chargedem.output import Column

SHUFFLE_STREAM = 0x5348  # "SH": stream id of the shuffle seeds
CHARGE_STREAM = 0x4348  # "CH": stream id of the charge labels


@dataclasses.dataclass(frozen=True)
class Geometry:
    """What the observables need to know about the box [m]."""

    lx: float
    ly: float
    z_lo: float
    z_hi: float
    r_cut: float
    radius_mean: float
    n_slices: int

    @property
    def box3(self) -> np.ndarray:
        return np.array([self.lx, self.ly, np.inf])


def geometry(sim, n_slices: int, r_cut: Optional[float] = None) -> Geometry:
    """The geometry of ``sim`` now (the walls do not move in z after compression)."""
    rbar = sim.config.particles.radius_mean
    lx, ly = sim.box
    z = sim.wall_z
    return Geometry(float(lx), float(ly), float(z[0] + rbar), float(z[1] - rbar), float(3.0 * rbar if r_cut is None else r_cut), rbar, int(n_slices))


@dataclasses.dataclass(frozen=True)
class Frame:
    """State arrays of all particles in id order."""

    ids: np.ndarray
    kinds: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    radii: np.ndarray
    masses: np.ndarray
    charges: np.ndarray
    #: Lees–Edwards only: the box height L_z [m] and the image offset Δ [m] (positions wrapped into the cell).
    lz: Optional[float] = None
    shear_offset: float = 0.0

    @property
    def free(self) -> np.ndarray:
        return self.kinds == 0


def frame(sim) -> Frame:
    """Copy the state of ``sim`` into a :class:`Frame` (id order, robust to any reordering by the core)."""
    ids = sim.ids
    order = np.argsort(ids, kind="stable")
    return Frame(
        ids=ids[order],
        kinds=sim.kinds[order],
        positions=sim.positions[order],
        velocities=sim.velocities[order],
        radii=sim.radii[order],
        masses=sim.masses[order],
        charges=sim.charges[order],
        lz=sim.periodic_height,
        shear_offset=sim.shear_offset,
    )


def draw_labels(n_free: int, seed: int, split: str, strong_fraction: float) -> np.ndarray:
    """Strong (1) / weak (0) label of every free grain (id order), from ``(seed, CHARGE_STREAM)``."""
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), CHARGE_STREAM]))
    if split == "exact":
        n_strong = int(round(strong_fraction * n_free))
        labels = np.zeros(n_free, dtype=np.int8)
        labels[rng.permutation(n_free)[:n_strong]] = 1
        return labels
    if split == "random":
        return (rng.random(n_free) < strong_fraction).astype(np.int8)
    raise ValueError(f"charges.split = {split!r} is not allowed: use 'random' or 'exact'")


def shuffle_rng(seed: int, sample_index: int) -> np.random.Generator:
    """Generator of the label shuffles of sample ``sample_index``."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), SHUFFLE_STREAM, int(sample_index)]))


def production_columns(n_slices: int) -> list[Column]:
    """Columns of the ``production`` table, one row per sample."""
    s = (n_slices,)
    return [
        Column("t", "s", "time since charging"),
        Column("step", "1", "step count of the simulation", dtype="i8"),
        Column("S_raw", "1", "paper's S (Eq. 1): neighbours = free grains within r_cut (x,y minimum image), n_i = 0 skipped"),
        Column("S_shuf", "1", "mean S over label shuffles of the same frame (random-mixture baseline)"),
        Column("S_shuf_std", "1", "standard deviation of S over the shuffles"),
        Column("delta_S", "1", "S_raw - S_shuf (compare the paper's S with this)"),
        Column("S_unsq", "1", "unsquared S: mean of (n_e - n_d)/n"),
        Column("mean_n", "1", "mean number of neighbours within r_cut"),
        Column("mean_inverse_n", "1", "mean of 1/n_i over grains with n_i > 0 (binomial expectation of S)"),
        Column("hist_strong", "1", "strong grains per height slice (bottom to top)", s),
        Column("hist_weak", "1", "weak grains per height slice (bottom to top)", s),
        Column("hist_ratio", "1", "hist_strong / hist_weak per slice (NaN where no weak grain)", s),
        Column("E_MI", "J", "minimum-image pair sum (k_e/2) sum_{i!=j} q_i q_j / r_ij (paper-comparable E)"),
        Column("E_MI_rel", "1", "E_MI / E_MI(t = 0)"),
        Column("E_dir", "J", "pair sum without images"),
        Column("E_dir_rel", "1", "E_dir / E_dir(t = 0)"),
        Column("E_2D", "J", "2D-periodic electrostatic energy up to a constant (use differences)"),
        Column("dE_2D", "J", "E_2D - E_2D(t = 0)"),
        Column("T_z", "J", "granular temperature T = sum over free grains of m v_z^2 / 2"),
        Column("u_x", "m s^-1", "mean v_x per height slice (NaN in an empty slice)", s),
        Column("r_d", "m", "mean distance to the nearest free grain <r_d>"),
        Column("contacts_per_grain", "1", "contacts per free grain (grain-grain counted for both, grain-wall once)"),
        Column("max_overlap_over_R", "1", "largest overlap of any pair / mean radius (soft-grain flag)"),
    ]


def preshear_columns(n_slices: int) -> list[Column]:
    """Columns of the ``preshear`` table, one row per steady-state window."""
    return [
        Column("t", "s", "end of the window, time since the shear started"),
        Column("step", "1", "step count at the end of the window", dtype="i8"),
        Column("strain", "1", "shear strain gamma_dot t"),
        Column("u_x", "m s^-1", "window mean of u_x per height slice", (n_slices,)),
        Column("T_z", "J", "window mean of T_z"),
        Column("du_max_over_vw", "1", "max_k |u_k - u_k(previous window)| / v_w (NaN for the first window)"),
        Column("dT_rel", "1", "|T_z - T_z(previous window)| / T_z(previous window) (NaN for the first window)"),
        Column("agree", "1", "1 if the window agrees with the previous one within the tolerances", dtype="i1"),
    ]


def diffusion_columns(n_lags: int) -> list[Column]:
    """Columns of the ``diffusion`` table, one row per MSD block."""
    return [
        Column("t_start", "s", "start of the block, time since charging"),
        Column("t_end", "s", "end of the block, time since charging"),
        Column("step", "1", "step count at the end of the block", dtype="i8"),
        Column("D_z", "m^2 s^-1", "paper's D_z: slope of the MSD of z over the lag window (no factor 2); NaN if no fit"),
        Column("D_z_err", "m^2 s^-1", "least-squares error of the slope (understates the true error)"),
        Column("lag_min", "s", "first lag of the fit window"),
        Column("lag_max", "s", "last lag of the fit window"),
        Column("msd", "m^2", "MSD of z at lags k * msd_interval, k = 1..n_lags", (n_lags,)),
    ]


def structural_observables(frame: Frame, labels: np.ndarray, geom: Geometry, n_shuffles: int, rng: np.random.Generator) -> dict[str, Any]:
    """Observables that depend only on the free grains' positions, velocities and labels.

    ``labels`` are the strong (1) / weak (0) labels of the free grains in id order.
    """
    free = frame.free
    pos = frame.positions[free]
    vel = frame.velocities[free]
    if frame.lz is None:
        seg = segregation_analysis(pos, labels, geom.box3, geom.r_cut, n_shuffles=n_shuffles, rng=rng, periodic=(True, True, False))
    else:
        # Neighbours across the sheared z boundary count too (Lees–Edwards control).
        seg = segregation_analysis(pos, labels, (geom.lx, geom.ly, frame.lz), geom.r_cut, n_shuffles=n_shuffles, rng=rng,
                                   periodic=(True, True, True), shear_offset=frame.shear_offset)
    hist = height_histograms(pos[:, 2], labels, geom.z_lo, geom.z_hi, geom.n_slices, strong_label=1, weak_label=0)
    prof = velocity_profile(pos[:, 2], vel[:, 0], geom.z_lo, geom.z_hi, geom.n_slices)
    return {
        "S_raw": seg.s_raw,
        "S_shuf": seg.s_shuf,
        "S_shuf_std": seg.s_shuf_std,
        "delta_S": seg.delta_s,
        "S_unsq": seg.s_unsq,
        "mean_n": seg.mean_n,
        "mean_inverse_n": seg.mean_inverse_n,
        "hist_strong": hist.strong,
        "hist_weak": hist.weak,
        "hist_ratio": hist.ratio,
        "T_z": float(0.5 * np.sum(frame.masses[free] * vel[:, 2] ** 2)),
        "u_x": prof.u_x,
        "r_d": nearest_neighbour_distance(pos, np.array([geom.lx, geom.ly, np.inf]), periodic=(True, True, False)),
    }


def contacts_per_grain(sim) -> float:
    """Contacts per free grain: each grain-grain contact counts for both grains, a grain-wall contact once."""
    ids, _ = sim.contacts()
    n_free = int(np.count_nonzero(sim.free))
    if n_free == 0 or len(ids) == 0:
        return 0.0
    kind_by_id = np.zeros(int(max(sim.ids.max(), ids.max())) + 1, dtype=np.int64)
    kind_by_id[sim.ids] = sim.kinds
    ends = kind_by_id[np.asarray(ids).ravel()]
    return float(np.count_nonzero(ends == 0) / n_free)


def electrostatic_energies(sim) -> dict[str, float]:
    """E_MI, E_dir, E_2D [J] of the current charges, whether or not Coulomb forces are on.

    With the Coulomb term enabled this is :meth:`Simulation.electrostatic_energies`; with
    ``electrostatics.enabled = false`` the energies are still observables of the configuration:
    E_MI and E_dir by :func:`chargedem.electrostatics.pair_energies`, E_2D by
    :func:`chargedem.electrostatics.slab_forces`.
    """
    if sim.electrostatics_info().get("enabled"):
        return sim.electrostatic_energies()
    q = sim.charges
    if not np.any(q != 0.0):
        return {"E_MI": 0.0, "E_dir": 0.0, "E_2D": 0.0}
    from chargedem.electrostatics import pair_energies, slab_forces

    lx, ly = sim.box
    pos = sim.positions
    e_mi, e_dir = pair_energies(pos, q, (lx, ly))
    keep = q != 0.0
    wrapped = pos[keep].copy()
    for axis, length in ((0, lx), (1, ly)):
        c = np.mod(wrapped[:, axis], length)
        c[c >= length] = 0.0
        wrapped[:, axis] = c
    es = sim.config.electrostatics
    if sim.config.dimension == 2:
        from chargedem.electrostatics import line_forces

        _, e_2d = line_forces(wrapped, q[keep], lx, accuracy=es.accuracy)
    else:
        _, e_2d = slab_forces(wrapped, q[keep], (lx, ly), accuracy=es.accuracy, method=sim.config.coulomb_method)
    return {"E_MI": e_mi, "E_dir": e_dir, "E_2D": e_2d}


def sample(sim, labels: np.ndarray, geom: Geometry, *, t: float, sample_index: int, seed: int, n_shuffles: int,
           e_ini: Optional[dict[str, float]] = None) -> dict[str, Any]:
    """One row of the ``production`` table at the current state of ``sim``.

    ``e_ini`` holds E_MI, E_dir, E_2D at t = 0 (None at t = 0 itself: the row is its own reference).
    """
    fr = frame(sim)
    row = structural_observables(fr, labels, geom, n_shuffles, shuffle_rng(seed, sample_index))
    e = electrostatic_energies(sim)
    ref = e if e_ini is None else e_ini
    with np.errstate(divide="ignore", invalid="ignore"):
        row.update(
            t=t,
            step=sim.step_count,
            E_MI=e["E_MI"],
            E_MI_rel=e["E_MI"] / ref["E_MI"] if ref["E_MI"] != 0 else np.nan,
            E_dir=e["E_dir"],
            E_dir_rel=e["E_dir"] / ref["E_dir"] if ref["E_dir"] != 0 else np.nan,
            E_2D=e["E_2D"],
            dE_2D=e["E_2D"] - ref["E_2D"],
        )
    row["contacts_per_grain"] = contacts_per_grain(sim)
    row["max_overlap_over_R"] = sim.max_overlap() / geom.radius_mean
    return row


def free_z(sim) -> np.ndarray:
    """Heights of the free grains in id order [m] (for the MSD)."""
    ids = sim.ids
    order = np.argsort(ids, kind="stable")
    z = sim.positions[order, 2]
    return z[sim.kinds[order] == 0]


__all__ = [
    "Geometry",
    "geometry",
    "Frame",
    "frame",
    "draw_labels",
    "shuffle_rng",
    "production_columns",
    "preshear_columns",
    "diffusion_columns",
    "structural_observables",
    "contacts_per_grain",
    "sample",
    "electrostatic_energies",
    "free_z",
]
