r"""Height-resolved profiles and bulk kinematic observables of a sheared bed.

* Height histograms (paper Fig. 2b; physics.md §7): the gap
  :math:`[z_{lo}, z_{hi}]` between the inner tangent planes of the wall-grain
  layers is cut into ``n_slices`` equal slices (10 in the paper,
  :math:`H_{eff}/10 \approx 1.9\bar R` at φ = 0.55); the number of strongly
  (+2q) and weakly (+q) charged grains per slice is counted, averaged over
  frames, and their ratio reported per slice.
* Velocity profile :math:`u_x(z)`: slice mean of :math:`v_x` (used for the
  steady-state test of physics.md §6.4 and the S-shaped profile with wall slip).
* Granular temperature as the paper defines it,
  :math:`T = \sum_i \tfrac12 m_i v_{z,i}^2` [J] (a total, not a per-grain
  mean; no profile subtraction since :math:`\langle v_z \rangle = 0`).
* Mean nearest-neighbour distance
  :math:`\langle r_d \rangle = \frac1N\sum_i \min_k r_{ik}` [m] (paper §3;
  ≈ 1.94 R̄ in relaxed packings at φ = 0.50–0.60), minimum image in x, y.

Slices are half-open :math:`[z_k, z_{k+1})` except the last, which also holds
:math:`z = z_{hi}`; grains outside :math:`[z_{lo}, z_{hi}]` are not binned and
are reported as ``n_outside``.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.spatial import cKDTree

from ._validate import as_float_array, as_positive_int, to_plain
from .segregation import _check_geometry, _tree_coordinates

__all__ = [
    "HeightHistograms",
    "VelocityProfile",
    "slice_edges",
    "slice_index",
    "height_histograms",
    "velocity_profile",
    "granular_temperature",
    "nearest_neighbour_distances",
    "nearest_neighbour_distance",
]


def _check_range(z_lo, z_hi):
    for name, v in (("z_lo", z_lo), ("z_hi", z_hi)):
        if not np.isfinite(v):
            raise ValueError(f"{name} must be finite, got {v!r}")
    if not z_hi > z_lo:
        raise ValueError(f"z_hi must be greater than z_lo, got z_lo={z_lo!r}, z_hi={z_hi!r}")
    return float(z_lo), float(z_hi)


def slice_edges(z_lo, z_hi, n_slices=10):
    """Edges of ``n_slices`` equal slices of [z_lo, z_hi].

    Parameters
    ----------
    z_lo, z_hi : float
        Bottom and top of the binned range [m], ``z_hi > z_lo``.
    n_slices : int
        Number of slices (>= 1).

    Returns
    -------
    numpy.ndarray, shape (n_slices + 1,)
        Slice edges [m].
    """
    z_lo, z_hi = _check_range(z_lo, z_hi)
    n_slices = as_positive_int("n_slices", n_slices)
    return np.linspace(z_lo, z_hi, n_slices + 1)


def slice_index(z, z_lo, z_hi, n_slices=10):
    """Slice index of each height, or -1 outside [z_lo, z_hi].

    Parameters
    ----------
    z : array_like, any shape
        Heights [m].
    z_lo, z_hi : float
        Binned range [m].
    n_slices : int
        Number of equal slices.

    Returns
    -------
    numpy.ndarray, same shape as ``z``, int
        Index in ``0 .. n_slices-1``; ``z == z_hi`` goes to the top slice.
    """
    z_lo, z_hi = _check_range(z_lo, z_hi)
    n_slices = as_positive_int("n_slices", n_slices)
    z = as_float_array("z", z)
    idx = np.floor((z - z_lo) / (z_hi - z_lo) * n_slices).astype(np.intp)
    idx[z == z_hi] = n_slices - 1
    idx[(z < z_lo) | (z > z_hi)] = -1
    # Rounding can push a point just below z_hi to n_slices.
    idx[idx >= n_slices] = n_slices - 1
    return idx


@dataclasses.dataclass(frozen=True)
class HeightHistograms:
    """Per-slice species counts, averaged over frames.

    Attributes
    ----------
    edges : numpy.ndarray, shape (n_slices + 1,)
        Slice edges [m].
    centres : numpy.ndarray, shape (n_slices,)
        Slice mid-heights [m].
    labels : numpy.ndarray, shape (n_species,)
        Sorted distinct label values.
    counts : numpy.ndarray, shape (n_species, n_slices)
        Mean number of grains of each label per slice per frame [dimensionless].
    strong_label, weak_label : scalar
        Labels treated as strongly (+2q) and weakly (+q) charged.
    strong, weak : numpy.ndarray, shape (n_slices,)
        Rows of ``counts`` for the strong and weak label.
    ratio : numpy.ndarray, shape (n_slices,)
        ``strong / weak``; NaN where ``weak == 0``.
    strong_fraction : numpy.ndarray, shape (n_slices,)
        ``strong / (strong + weak)``; NaN in empty slices.
    n_frames : int
        Frames averaged.
    n_outside : int
        Grain-frames with z outside [z_lo, z_hi] (not counted).
    """

    edges: np.ndarray
    centres: np.ndarray
    labels: np.ndarray
    counts: np.ndarray
    strong_label: object
    weak_label: object
    strong: np.ndarray
    weak: np.ndarray
    ratio: np.ndarray
    strong_fraction: np.ndarray
    n_frames: int
    n_outside: int

    def to_dict(self):
        """Fields as plain Python lists/scalars (NaN stays float('nan'))."""
        return {f.name: to_plain(getattr(self, f.name)) for f in dataclasses.fields(self)}


def _frames(name, z, other_name, other):
    """Bring z and a per-grain array to shape (n_frames, n)."""
    z = as_float_array(name, z, ndim=(1, 2))
    z2 = z[None, :] if z.ndim == 1 else z
    other = np.asarray(other)
    if other.shape == z2.shape[1:]:
        other = np.broadcast_to(other, z2.shape)
    elif other.shape != z.shape:
        raise ValueError(
            f"{other_name} must have shape {z.shape} (or (n,) = {z2.shape[1:]} for all frames), "
            f"got {other.shape}"
        )
    return z2, other.reshape(z2.shape)


def height_histograms(z, labels, z_lo, z_hi, n_slices=10, strong_label=None, weak_label=None):
    """Count grains of each species in equal height slices.

    Parameters
    ----------
    z : array_like, shape (n,) or (n_frames, n)
        Grain heights [m]; several frames (and seeds) may be stacked.
    labels : array_like, shape (n,) or like ``z``
        Species label per grain (e.g. charge in units of q).
    z_lo, z_hi : float
        Bottom and top of the binned range [m] (inner tangent planes of the walls).
    n_slices : int
        Number of equal slices (paper: 10).
    strong_label, weak_label : scalar, optional
        Labels of the strongly and weakly charged species. By default the data
        must hold exactly two labels; the one with the larger absolute value is "strong".

    Returns
    -------
    HeightHistograms
        Counts are means per frame.
    """
    z2, lab = _frames("z", z, "labels", labels)
    idx = slice_index(z2, z_lo, z_hi, n_slices)
    n_slices = int(n_slices)
    uniq = np.unique(lab)
    if strong_label is None or weak_label is None:
        if strong_label is not None or weak_label is not None:
            raise ValueError("give both strong_label and weak_label, or neither")
        if uniq.size != 2:
            raise ValueError(
                f"labels must hold exactly two species to pick strong/weak automatically, "
                f"found {uniq.size}: {uniq.tolist()}; pass strong_label and weak_label"
            )
        a, b = uniq
        try:
            strong_label, weak_label = (a, b) if abs(a) > abs(b) else (b, a)
        except TypeError:
            raise ValueError(
                f"cannot rank labels {uniq.tolist()} by magnitude; pass strong_label and weak_label"
            ) from None
    if strong_label == weak_label:
        raise ValueError(f"strong_label and weak_label must differ, both are {strong_label!r}")
    # No dtype cast here: an int label array must not truncate a float strong_label.
    species = np.unique(np.concatenate([uniq, np.asarray([strong_label, weak_label])]))
    inside = idx >= 0
    counts = np.zeros((species.size, n_slices))
    for s, value in enumerate(species):
        sel = inside & (lab == value)
        counts[s] = np.bincount(idx[sel], minlength=n_slices)
    n_frames = z2.shape[0]
    counts /= n_frames
    strong = counts[np.searchsorted(species, strong_label)]
    weak = counts[np.searchsorted(species, weak_label)]
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(weak > 0, strong / np.where(weak > 0, weak, 1.0), np.nan)
        tot = strong + weak
        frac = np.where(tot > 0, strong / np.where(tot > 0, tot, 1.0), np.nan)
    edges = slice_edges(z_lo, z_hi, n_slices)
    return HeightHistograms(
        edges=edges,
        centres=0.5 * (edges[1:] + edges[:-1]),
        labels=species,
        counts=counts,
        strong_label=strong_label.item() if isinstance(strong_label, np.generic) else strong_label,
        weak_label=weak_label.item() if isinstance(weak_label, np.generic) else weak_label,
        strong=strong,
        weak=weak,
        ratio=ratio,
        strong_fraction=frac,
        n_frames=int(n_frames),
        n_outside=int(np.count_nonzero(~inside)),
    )


@dataclasses.dataclass(frozen=True)
class VelocityProfile:
    """Slice-averaged streamwise velocity.

    Attributes
    ----------
    edges : numpy.ndarray, shape (n_slices + 1,)
        Slice edges [m].
    centres : numpy.ndarray, shape (n_slices,)
        Slice mid-heights [m].
    u_x : numpy.ndarray, shape (n_slices,)
        Mean v_x of the grains in each slice [m s^-1]; NaN in empty slices.
    counts : numpy.ndarray, shape (n_slices,), int
        Grain-frames averaged in each slice.
    """

    edges: np.ndarray
    centres: np.ndarray
    u_x: np.ndarray
    counts: np.ndarray

    def to_dict(self):
        """Fields as plain Python lists."""
        return {f.name: to_plain(getattr(self, f.name)) for f in dataclasses.fields(self)}


def velocity_profile(z, vx, z_lo, z_hi, n_slices=10):
    """Mean streamwise velocity u_x per height slice.

    Parameters
    ----------
    z : array_like, shape (n,) or (n_frames, n)
        Grain heights [m].
    vx : array_like, same shape as ``z``
        Streamwise (x) velocities [m s^-1].
    z_lo, z_hi : float
        Binned range [m].
    n_slices : int
        Number of equal slices.

    Returns
    -------
    VelocityProfile
        Each grain-frame has equal weight (number average, not mass flux;
        the masses are equal in this model).
    """
    z_arr = as_float_array("z", z, ndim=(1, 2))
    v_arr = as_float_array("vx", vx)
    if v_arr.shape != z_arr.shape:
        raise ValueError(f"vx must have the same shape as z {z_arr.shape}, got {v_arr.shape}")
    idx = slice_index(z_arr, z_lo, z_hi, n_slices).ravel()
    v = v_arr.ravel()
    inside = idx >= 0
    n_slices = int(n_slices)
    counts = np.bincount(idx[inside], minlength=n_slices)
    sums = np.bincount(idx[inside], weights=v[inside], minlength=n_slices)
    with np.errstate(invalid="ignore", divide="ignore"):
        u = np.where(counts > 0, sums / np.maximum(counts, 1), np.nan)
    edges = slice_edges(z_lo, z_hi, n_slices)
    return VelocityProfile(edges=edges, centres=0.5 * (edges[1:] + edges[:-1]), u_x=u, counts=counts)


def granular_temperature(vz, mass):
    """Paper's granular temperature :math:`T = \\sum_i \\tfrac12 m_i v_{z,i}^2`.

    Parameters
    ----------
    vz : array_like, shape (n,) or (n_frames, n)
        Vertical velocities of the free grains [m s^-1].
    mass : float or array_like, shape (n,)
        Grain mass(es) [kg] (1.2566e-6 kg for every free grain in the paper).

    Returns
    -------
    float or numpy.ndarray, shape (n_frames,)
        T [J], summed over grains (one value per frame for 2-D input).
    """
    v = as_float_array("vz", vz, ndim=(1, 2))
    m = as_float_array("mass", mass, ndim=(0, 1))
    if m.ndim == 1 and m.shape[0] != v.shape[-1]:
        raise ValueError(f"mass must be a scalar or have shape ({v.shape[-1]},), got {m.shape}")
    if np.any(m <= 0):
        raise ValueError(f"mass must be > 0, got minimum {m.min()}")
    t = 0.5 * np.sum(m * v**2, axis=-1)
    return float(t) if v.ndim == 1 else t


def nearest_neighbour_distances(positions, box, periodic=None):
    """Distance from every grain to its nearest other grain (minimum image).

    Parameters
    ----------
    positions : array_like, shape (n, 3) or (n, 2), n >= 2
        Grain centres [m].
    box : array_like, shape (d,)
        Box lengths [m]; only periodic axes are used.
    periodic : sequence of bool, optional
        Periodic axes; default x, y in 3D and x in 2D.

    Returns
    -------
    numpy.ndarray, shape (n,)
        Nearest-neighbour centre distance r_ik [m].
    """
    pos, box_arr, periodic = _check_geometry(positions, box, periodic)
    if pos.shape[0] < 2:
        raise ValueError(f"need at least 2 positions for a nearest neighbour, got {pos.shape[0]}")
    scale = max(float(np.ptp(pos, axis=0).max()), float(np.max(box_arr[list(periodic)], initial=0.0)))
    coords, boxsize = _tree_coordinates(pos, box_arr, periodic, scale if scale > 0 else 1.0)
    dist, _ = cKDTree(coords, boxsize=boxsize).query(coords, k=2)
    return dist[:, 1]


def nearest_neighbour_distance(positions, box, periodic=None):
    """Mean nearest-neighbour distance ⟨r_d⟩ (paper §3).

    Parameters
    ----------
    positions : array_like, shape (n, 3) or (n, 2)
        Centres of the free grains [m].
    box : array_like, shape (d,)
        Box lengths [m].
    periodic : sequence of bool, optional
        Periodic axes (default x, y in 3D).

    Returns
    -------
    float
        ⟨r_d⟩ [m].
    """
    return float(np.mean(nearest_neighbour_distances(positions, box, periodic)))
