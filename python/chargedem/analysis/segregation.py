r"""Segregation parameter of a binary (or multi-species) labelled packing.

The paper (Yoshimatsu, Araujo, Shinbrot, Herrmann 2017, Eq. 1) defines

.. math::

    S = \frac{1}{N} \sum_{i=1}^{N} \frac{(n_{i,e} - n_{i,d})^2}{(n_{i,e} + n_{i,d})^2},

where :math:`n_{i,e}` (:math:`n_{i,d}`) counts the grains with the same
(a different) label whose centre lies within :math:`r_{cut} = 3\bar R` of the
centre of grain *i*. Conventions used here (physics.md §7):

* Neighbours are counted with a strict ``distance < r_cut`` using the
  minimum image along periodic axes; a grain is not its own neighbour.
* Grains with no neighbour (:math:`n_i = 0`) are skipped, and *N* counts only
  the grains with :math:`n_i > 0` (otherwise the 0/0 term is undefined and an
  isolated grain would bias S towards 0).
* "Like" means an equal label value; labels may be any hashable dtype, so more
  than two species are allowed.

Reference values. For labels drawn independently with probability ½ each,
:math:`n_{i,e} - n_{i,d}` is a sum of :math:`n_i` independent ±1 steps, so
:math:`E[S] = \langle 1/n \rangle` (binomial baseline, ≈ 0.08 for
:math:`\phi = 0.55`, not 0). Shuffling a fixed set of labels gives the
hypergeometric version (:func:`expected_segregation_shuffled`), slightly
lower. Because the paper's :math:`S_\infty` lies below that baseline, we also
report the baseline-subtracted :math:`\Delta S = S_{raw} - S_{shuf}` and the
unsquared mean :math:`\langle (n_e - n_d)/n \rangle` (physics.md §7); compare the
paper against :math:`\Delta S`. A perfect top/bottom split gives
:math:`S_{raw} \approx 0.84` at :math:`\phi = 0.55`.

Periodicity. ``scipy.spatial.cKDTree`` takes one ``boxsize`` for all axes.
A non-periodic axis is emulated by shifting its coordinates to start at 0 and
giving it a period :math:`L > \text{extent} + r_{cut}`: a pair separated by
:math:`d \le \text{extent}` then has wrapped separation
:math:`L - d > r_{cut}`, so no pair is found through the fake boundary.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.spatial import cKDTree

from ._validate import as_float_array, as_positive_float, as_positive_int, as_rng

__all__ = [
    "SegregationResult",
    "neighbour_pairs",
    "neighbour_counts",
    "segregation_from_counts",
    "segregation_unsquared_from_counts",
    "segregation",
    "segregation_unsquared",
    "segregation_shuffled",
    "segregation_analysis",
    "expected_segregation_random",
    "expected_segregation_shuffled",
]


def _default_periodic(dim):
    return (True, True, False) if dim == 3 else (True, False)


def _check_geometry(positions, box, periodic):
    """Validate positions (n, d), box (d,) and periodic flags; return arrays."""
    pos = as_float_array("positions", positions, ndim=2)
    n, dim = pos.shape
    if dim not in (2, 3):
        raise ValueError(f"positions must have shape (n, 2) or (n, 3), got {pos.shape}")
    if periodic is None:
        periodic = _default_periodic(dim)
    periodic = tuple(bool(p) for p in np.atleast_1d(periodic))
    if len(periodic) != dim:
        raise ValueError(
            f"periodic must have one flag per axis ({dim}), got {periodic!r}"
        )
    box_arr = as_float_array("box", box, ndim=1, finite=False)
    if box_arr.shape != (dim,):
        raise ValueError(f"box must have shape ({dim},) to match positions, got {box_arr.shape}")
    for axis, (p, length) in enumerate(zip(periodic, box_arr)):
        if p and not (np.isfinite(length) and length > 0):
            raise ValueError(
                f"box[{axis}] must be finite and > 0 for a periodic axis, got {length}"
            )
    return pos, box_arr, periodic


def _check_labels(labels, n):
    lab = np.asarray(labels)
    if lab.shape != (n,):
        raise ValueError(f"labels must have shape ({n},) to match positions, got {lab.shape}")
    if lab.dtype.kind in "fc" and np.any(np.isnan(lab)):
        # NaN != NaN would silently make such a grain "unlike" everything.
        raise ValueError(f"labels must not contain NaN (found {int(np.isnan(lab).sum())})")
    return lab


def _tree_coordinates(pos, box, periodic, r_cut):
    """Map positions into [0, L) on every axis for a fully periodic cKDTree.

    Non-periodic axes get the period 2 (extent + r_cut), which exceeds both
    extent + r_cut (no pair within r_cut through the fake boundary) and
    2 extent (the wrapped separation never undercuts the true one), so
    ``r_cut`` may be any positive margin when all distances are wanted.
    """
    coords = np.empty_like(pos)
    boxsize = np.empty(pos.shape[1])
    for axis, p in enumerate(periodic):
        x = pos[:, axis]
        if p:
            length = box[axis]
            w = np.mod(x, length)
            # np.mod of a tiny negative number can round to exactly L.
            w[w >= length] = 0.0
        else:
            lo = x.min() if x.size else 0.0
            w = x - lo
            extent = float(w.max()) if x.size else 0.0
            # Period > extent + r_cut: no pair can be found through the fake boundary.
            length = 2.0 * (extent + r_cut)
        coords[:, axis] = w
        boxsize[axis] = length
    return coords, boxsize


def neighbour_pairs(positions, box, r_cut, periodic=None, shear_offset=None):
    """All unordered pairs of particles closer than ``r_cut``.

    Parameters
    ----------
    positions : array_like, shape (n, 3) or (n, 2)
        Particle centres [m].
    box : array_like, shape (d,)
        Box lengths [m]; only the entries of periodic axes are used (the others
        may be ``numpy.inf``).
    r_cut : float
        Cut-off distance [m]; pairs with ``distance < r_cut`` are returned.
        Must be <= half the box length along every periodic axis so that the
        minimum image is unique.
    periodic : sequence of bool, shape (d,), optional
        Periodic axes. Default ``(True, True, False)`` in 3D (shear cell with
        walls in z) and ``(True, False)`` in 2D.
    shear_offset : float, optional
        Lees–Edwards image offset Δ [m] (3D, every axis periodic): the image of r
        across the top of the box is r + (Δ, 0, L_z). Positions must lie in
        [0, L_z) along z.

    Returns
    -------
    pairs : numpy.ndarray, shape (n_pairs, 2), int
        Index pairs ``(i, j)`` with ``i < j``, sorted lexicographically.
    distances : numpy.ndarray, shape (n_pairs,)
        Minimum-image centre distances [m].
    """
    if shear_offset is not None:
        return _sheared_neighbour_pairs(positions, box, r_cut, float(shear_offset))
    pos, box_arr, periodic = _check_geometry(positions, box, periodic)
    r_cut = as_positive_float("r_cut", r_cut)
    for axis, p in enumerate(periodic):
        if p and r_cut > 0.5 * box_arr[axis]:
            raise ValueError(
                f"r_cut = {r_cut} exceeds half the periodic box length box[{axis}] = "
                f"{box_arr[axis]}; the minimum image would not be unique"
            )
    if pos.shape[0] < 2:
        return np.empty((0, 2), dtype=np.intp), np.empty(0)
    coords, boxsize = _tree_coordinates(pos, box_arr, periodic, r_cut)
    tree = cKDTree(coords, boxsize=boxsize)
    pairs = tree.query_pairs(r_cut, output_type="ndarray").astype(np.intp, copy=False)
    if pairs.size == 0:
        return np.empty((0, 2), dtype=np.intp), np.empty(0)
    # cKDTree uses <=; recompute distances to apply the strict '<' of the paper.
    delta = pos[pairs[:, 0]] - pos[pairs[:, 1]]
    for axis, p in enumerate(periodic):
        if p:
            delta[:, axis] -= box_arr[axis] * np.round(delta[:, axis] / box_arr[axis])
    dist = np.sqrt(np.einsum("ij,ij->i", delta, delta))
    keep = dist < r_cut
    pairs, dist = pairs[keep], dist[keep]
    order = np.lexsort((pairs[:, 1], pairs[:, 0]))
    return pairs[order], dist[order]


def _sheared_neighbour_pairs(positions, box, r_cut, offset):
    """:func:`neighbour_pairs` across a Lees–Edwards boundary: the grains within r_cut of
    the bottom (top) get a ghost at z + L_z, x + Δ (z − L_z, x − Δ); the search then runs
    periodic in x, y and open in z, and ghost indices map back to their grains."""
    pos, box_arr, _ = _check_geometry(positions, box, (True, True, True))
    if pos.shape[1] != 3:
        raise ValueError("shear_offset needs 3D positions (n, 3)")
    r_cut = as_positive_float("r_cut", r_cut)
    lx, ly, lz = (float(b) for b in box_arr)
    for axis, length in enumerate((lx, ly, lz)):
        if r_cut > 0.5 * length:
            raise ValueError(f"r_cut = {r_cut} exceeds half the periodic box length box[{axis}] = {length}; the minimum image would not be unique")
    z = pos[:, 2]
    if pos.size and (z.min() < 0.0 or z.max() >= lz):
        raise ValueError(f"with shear_offset, positions must lie in [0, L_z = {lz}) along z (got {z.min()} .. {z.max()})")
    if pos.shape[0] < 2:
        return np.empty((0, 2), dtype=np.intp), np.empty(0)
    low = np.flatnonzero(z < r_cut)
    high = np.flatnonzero(z >= lz - r_cut)
    ghosts_up = pos[low] + np.array([offset, 0.0, lz])
    ghosts_down = pos[high] - np.array([offset, 0.0, lz])
    ext = np.concatenate([pos, ghosts_up, ghosts_down])
    owner = np.concatenate([np.arange(pos.shape[0]), low, high])
    pairs, dist = neighbour_pairs(ext, (lx, ly, np.inf), r_cut, (True, True, False))
    a, b = owner[pairs[:, 0]], owner[pairs[:, 1]]
    keep = a != b
    a, b, dist = a[keep], b[keep], dist[keep]
    i, j = np.minimum(a, b), np.maximum(a, b)
    # A pair straddling the boundary is found once per ghost of either grain: keep one.
    key = i.astype(np.int64) * pos.shape[0] + j
    _, first = np.unique(key, return_index=True)
    out = np.stack([i[first], j[first]], axis=1).astype(np.intp)
    return out, dist[first]


def _counts_from_pairs(pairs, labels, n):
    same = labels[pairs[:, 0]] == labels[pairs[:, 1]]
    idx_same = pairs[same].ravel()
    idx_diff = pairs[~same].ravel()
    n_like = np.bincount(idx_same, minlength=n)
    n_unlike = np.bincount(idx_diff, minlength=n)
    return n_like, n_unlike


def neighbour_counts(positions, labels, box, r_cut, periodic=None):
    """Count like- and unlike-labelled neighbours of every particle.

    Parameters
    ----------
    positions : array_like, shape (n, 3) or (n, 2)
        Particle centres [m].
    labels : array_like, shape (n,)
        Species label of each particle (e.g. charge in units of q: 1 or 2).
        Two particles are "like" when their labels compare equal.
    box : array_like, shape (d,)
        Box lengths [m] (entries of non-periodic axes are ignored).
    r_cut : float
        Neighbour cut-off [m] (paper: 3 R̄ = 1.5e-3 m); strict ``<``.
    periodic : sequence of bool, shape (d,), optional
        Periodic axes; default ``(True, True, False)`` in 3D, ``(True, False)`` in 2D.

    Returns
    -------
    n_like : numpy.ndarray, shape (n,), int
        Neighbours with the same label, :math:`n_{i,e}`.
    n_unlike : numpy.ndarray, shape (n,), int
        Neighbours with a different label, :math:`n_{i,d}`.
    """
    pos = as_float_array("positions", positions, ndim=2)
    lab = _check_labels(labels, pos.shape[0])
    pairs, _ = neighbour_pairs(pos, box, r_cut, periodic)
    return _counts_from_pairs(pairs, lab, pos.shape[0])


def _check_counts(n_like, n_unlike):
    a = np.asarray(n_like)
    b = np.asarray(n_unlike)
    if a.ndim != 1 or a.shape != b.shape:
        raise ValueError(
            f"n_like and n_unlike must be 1-D arrays of equal length, got shapes {a.shape} and {b.shape}"
        )
    if np.any(a < 0) or np.any(b < 0):
        raise ValueError("n_like and n_unlike must be non-negative counts")
    a = a.astype(np.float64)
    b = b.astype(np.float64)
    total = a + b
    used = total > 0
    if not np.any(used):
        raise ValueError(
            "no particle has a neighbour within r_cut (all n_i = 0); S is undefined"
        )
    return a[used], b[used]


def segregation_from_counts(n_like, n_unlike):
    """Segregation parameter S from neighbour counts (particles with n_i = 0 skipped).

    Parameters
    ----------
    n_like, n_unlike : array_like, shape (n,), int
        Like and unlike neighbour counts, e.g. from :func:`neighbour_counts`.

    Returns
    -------
    float
        :math:`S = \\langle (n_e - n_d)^2 / (n_e + n_d)^2 \\rangle` over particles
        with :math:`n_i > 0` [dimensionless, in [0, 1]].
    """
    a, b = _check_counts(n_like, n_unlike)
    return float(np.mean(((a - b) / (a + b)) ** 2))


def segregation_unsquared_from_counts(n_like, n_unlike):
    """Unsquared segregation :math:`\\langle (n_e - n_d)/(n_e + n_d) \\rangle` (n_i = 0 skipped).

    Parameters
    ----------
    n_like, n_unlike : array_like, shape (n,), int
        Like and unlike neighbour counts.

    Returns
    -------
    float
        Mean signed like-minus-unlike fraction [dimensionless, in [-1, 1]];
        ≈ 0 for a random mixture, 1 for complete segregation.
    """
    a, b = _check_counts(n_like, n_unlike)
    return float(np.mean((a - b) / (a + b)))


def segregation(positions, labels, box, r_cut, periodic=None):
    """Raw segregation parameter S of one configuration (paper Eq. 1).

    Parameters
    ----------
    positions : array_like, shape (n, 3) or (n, 2)
        Centres of the free grains [m] (exclude wall grains).
    labels : array_like, shape (n,)
        Species label per grain (e.g. 1 for +q, 2 for +2q).
    box : array_like, shape (d,)
        Box lengths [m]; entries of non-periodic axes are ignored.
    r_cut : float
        Neighbour cut-off [m] (paper: 3 R̄).
    periodic : sequence of bool, optional
        Periodic axes (default x, y periodic in 3D; x periodic in 2D).

    Returns
    -------
    float
        :math:`S_{raw}` [dimensionless]; *N* counts only grains with n_i > 0.
    """
    return segregation_from_counts(*neighbour_counts(positions, labels, box, r_cut, periodic))


def segregation_unsquared(positions, labels, box, r_cut, periodic=None):
    """Unsquared segregation :math:`\\langle (n_e - n_d)/n \\rangle` of one configuration.

    Parameters are as for :func:`segregation`. Returns a float in [-1, 1]
    [dimensionless]; its random-mixture value is ≈ 0 (physics.md §7).
    """
    return segregation_unsquared_from_counts(
        *neighbour_counts(positions, labels, box, r_cut, periodic)
    )


def segregation_shuffled(positions, labels, box, r_cut, n_shuffles=100, rng=None, periodic=None):
    """Random-mixture baseline: S averaged over random permutations of the labels.

    The geometry (and therefore every n_i) is fixed; only the assignment of the
    given labels to grains is permuted, so the species counts are preserved.

    Parameters
    ----------
    positions : array_like, shape (n, 3) or (n, 2)
        Grain centres [m].
    labels : array_like, shape (n,)
        Species labels to permute.
    box : array_like, shape (d,)
        Box lengths [m].
    r_cut : float
        Neighbour cut-off [m].
    n_shuffles : int
        Number of permutations (>= 1; >= 2 for a standard deviation).
    rng : None, int or numpy.random.Generator
        Source of the permutations.
    periodic : sequence of bool, optional
        Periodic axes.

    Returns
    -------
    mean : float
        :math:`S_{shuf}`, mean of S over the permutations [dimensionless].
    std : float
        Sample standard deviation of S over the permutations (ddof=1; NaN if
        ``n_shuffles == 1``). The standard error of ``mean`` is
        ``std / sqrt(n_shuffles)``.
    """
    pos = as_float_array("positions", positions, ndim=2)
    lab = _check_labels(labels, pos.shape[0])
    n_shuffles = as_positive_int("n_shuffles", n_shuffles)
    gen = as_rng(rng)
    pairs, _ = neighbour_pairs(pos, box, r_cut, periodic)
    values = _shuffled_values(pairs, lab, n_shuffles, gen)
    std = float(np.std(values, ddof=1)) if n_shuffles > 1 else float("nan")
    return float(np.mean(values)), std


def _shuffled_values(pairs, lab, n_shuffles, gen):
    n = lab.shape[0]
    # The permutations drawn one after another, as one shuffle at a time would draw them.
    perms = np.stack([gen.permutation(lab) for _ in range(n_shuffles)])
    n_like = _like_counts(pairs, perms, n)
    # The neighbour count of a grain does not depend on the labels: the grains with n_i = 0
    # are the same in every shuffle, so the checks of `segregation_from_counts` hold once.
    total = np.bincount(pairs.ravel(), minlength=n)
    _check_counts(n_like[0], total - n_like[0])
    used = total > 0
    like = n_like[:, used].astype(np.float64)
    unlike = total[used].astype(np.float64) - like
    # Row by row the arithmetic of `segregation_from_counts` on 1-D rows (the same bits; a
    # mean along an axis of the 2-D array sums in another order).
    return np.array([np.mean(((x - y) / (x + y)) ** 2) for x, y in zip(like, unlike)])


def _like_counts(pairs, labels, n):
    """Like-labelled neighbours of every particle under each row of ``labels`` (k, n): the
    counts n_e of :func:`_counts_from_pairs` for k labellings at once, (k, n) int.

    n_e[k, i] = Σ_j A_ij [L_ki = L_kj] with A the symmetric pair-count matrix: for each label
    value s, with M = [Lᵀ = s] (n, k), the term M ⊙ (A M), one sparse product for all k rows
    (exact: sums of small integers in float64).
    """
    from scipy.sparse import csr_matrix

    i, j = pairs[:, 0], pairs[:, 1]
    rows, cols = np.concatenate([i, j]), np.concatenate([j, i])
    a = csr_matrix((np.ones(rows.shape[0]), (rows, cols)), shape=(n, n))
    by_grain = np.ascontiguousarray(labels.T)
    out = np.zeros(by_grain.shape)
    for value in np.unique(labels):
        m = (by_grain == value).astype(np.float64)
        out += m * (a @ m)
    return np.rint(out).astype(np.int64).T


@dataclasses.dataclass(frozen=True)
class SegregationResult:
    """Segregation observables of one configuration (all dimensionless).

    Attributes
    ----------
    s_raw : float
        Paper's S (Eq. 1) with n_i = 0 skipped.
    s_shuf : float
        Mean S over random permutations of the labels (random-mixture baseline).
    s_shuf_std : float
        Standard deviation of S over the permutations (NaN for one shuffle).
    delta_s : float
        ``s_raw - s_shuf``; the quantity to compare with the paper's S.
    s_unsq : float
        Unsquared mean ⟨(n_e − n_d)/n⟩.
    mean_inverse_n : float
        ⟨1/n⟩ over grains with n_i > 0: the binomial (independent p = ½) expectation of S.
    mean_n : float
        Mean number of neighbours ⟨n⟩ over all grains (including n_i = 0).
    n_used : int
        Grains with n_i > 0 (the N of Eq. 1).
    n_particles : int
        All grains passed in.
    n_shuffles : int
        Permutations used for ``s_shuf``.
    """

    s_raw: float
    s_shuf: float
    s_shuf_std: float
    delta_s: float
    s_unsq: float
    mean_inverse_n: float
    mean_n: float
    n_used: int
    n_particles: int
    n_shuffles: int

    def to_dict(self):
        """Return the fields as a plain ``dict`` of Python scalars."""
        return dataclasses.asdict(self)


def segregation_analysis(positions, labels, box, r_cut, n_shuffles=100, rng=None, periodic=None, shear_offset=None):
    """Compute S_raw, S_shuf, ΔS and the unsquared S with one neighbour search.

    Parameters
    ----------
    positions : array_like, shape (n, 3) or (n, 2)
        Grain centres [m].
    labels : array_like, shape (n,)
        Species labels.
    box : array_like, shape (d,)
        Box lengths [m].
    r_cut : float
        Neighbour cut-off [m].
    n_shuffles : int
        Label permutations for the baseline.
    rng : None, int or numpy.random.Generator
        Source of the permutations.
    periodic : sequence of bool, optional
        Periodic axes.
    shear_offset : float, optional
        Lees–Edwards image offset [m] (see :func:`neighbour_pairs`).

    Returns
    -------
    SegregationResult
    """
    pos = as_float_array("positions", positions, ndim=2)
    lab = _check_labels(labels, pos.shape[0])
    n_shuffles = as_positive_int("n_shuffles", n_shuffles)
    gen = as_rng(rng)
    pairs, _ = neighbour_pairs(pos, box, r_cut, periodic, shear_offset=shear_offset)
    n = pos.shape[0]
    n_like, n_unlike = _counts_from_pairs(pairs, lab, n)
    s_raw = segregation_from_counts(n_like, n_unlike)
    values = _shuffled_values(pairs, lab, n_shuffles, gen)
    total = n_like + n_unlike
    s_shuf = float(np.mean(values))
    return SegregationResult(
        s_raw=s_raw,
        s_shuf=s_shuf,
        s_shuf_std=float(np.std(values, ddof=1)) if n_shuffles > 1 else float("nan"),
        delta_s=s_raw - s_shuf,
        s_unsq=segregation_unsquared_from_counts(n_like, n_unlike),
        mean_inverse_n=float(np.mean(1.0 / total[total > 0])),
        mean_n=float(np.mean(total)),
        n_used=int(np.count_nonzero(total)),
        n_particles=int(n),
        n_shuffles=n_shuffles,
    )


def expected_segregation_random(n_neighbours, p=0.5):
    """Expected S when every label is drawn independently (two species).

    For grain i with n_i neighbours and species probabilities p, 1 − p,
    :math:`E[(n_e - n_d)^2] = 4p(1-p) n_i + (2p-1)^2 n_i^2`, so

    .. math:: E[S] = \\langle 4p(1-p)/n_i \\rangle + (2p - 1)^2,

    which is :math:`\\langle 1/n \\rangle` for p = ½.

    Parameters
    ----------
    n_neighbours : array_like, shape (n,), int
        Total neighbour count n_i per grain; zeros are skipped.
    p : float
        Probability of the first species, in (0, 1).

    Returns
    -------
    float
        Expected S [dimensionless].
    """
    n = np.asarray(n_neighbours, dtype=np.float64)
    if n.ndim != 1 or np.any(n < 0):
        raise ValueError(f"n_neighbours must be a 1-D array of counts >= 0, got shape {n.shape}")
    p = float(p)
    if not 0.0 < p < 1.0:
        raise ValueError(f"p must lie in (0, 1), got {p}")
    n = n[n > 0]
    if n.size == 0:
        raise ValueError("no particle has a neighbour (all n_i = 0); S is undefined")
    return float(np.mean(4.0 * p * (1.0 - p) / n) + (2.0 * p - 1.0) ** 2)


def expected_segregation_shuffled(n_neighbours, labels):
    """Exact expectation of S over uniformly random permutations of ``labels``.

    Under a permutation grain i carries species L with probability N_L/N, and
    its n_i neighbours are a draw without replacement from the other N − 1
    grains, of which N_L − 1 are like: n_e is hypergeometric. Then
    :math:`E[(2n_e - n)^2] = 4(\\mathrm{Var}\\,n_e + E[n_e]^2) - 4nE[n_e] + n^2`.

    Parameters
    ----------
    n_neighbours : array_like, shape (n,), int
        Total neighbour count per grain (the geometry is fixed by the permutation).
    labels : array_like, shape (n,)
        The labels being permuted (any number of species).

    Returns
    -------
    float
        :math:`E[S_{shuf}]` [dimensionless]; slightly below
        :func:`expected_segregation_random` because the species counts are fixed.
    """
    n_i = np.asarray(n_neighbours, dtype=np.float64)
    lab = np.asarray(labels)
    if n_i.ndim != 1 or lab.shape != n_i.shape:
        raise ValueError(
            f"n_neighbours and labels must be 1-D of equal length, got {n_i.shape} and {lab.shape}"
        )
    big_n = n_i.size
    if np.any(n_i < 0) or np.any(n_i > big_n - 1):
        raise ValueError(f"n_neighbours must lie in [0, {big_n - 1}]")
    n_i = n_i[n_i > 0]
    if n_i.size == 0:
        raise ValueError("no particle has a neighbour (all n_i = 0); S is undefined")
    _, species_counts = np.unique(lab, return_counts=True)
    pool = big_n - 1.0
    expect = np.zeros_like(n_i)
    for count in species_counts.astype(np.float64):
        like = count - 1.0
        frac = like / pool
        mean = n_i * frac
        var = n_i * frac * (1.0 - frac) * (pool - n_i) / (pool - 1.0) if pool > 1 else 0.0 * n_i
        x2 = 4.0 * (var + mean**2) - 4.0 * n_i * mean + n_i**2
        expect += (count / big_n) * x2 / n_i**2
    return float(np.mean(expect))
