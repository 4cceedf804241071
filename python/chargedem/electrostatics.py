"""Coulomb forces of a configuration without a simulation.

``slab_forces`` solves the slab problem: point charges periodic in x and y (periods L_x, L_y),
open in z, with any net charge (Coulomb constant k_e = 1/(4π ε0) = 8.9875517923e9 N m²/C²).
The energy is the E_2D convention: the physical energy of the 2D-periodic system up to a
constant that does not depend on the configuration, so energy differences agree between
methods (a charged sheet has an infinite self-energy, so the absolute value has no meaning).
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from chargedem import _core


def line_forces(positions, charges, period: float, accuracy: float = 1e-4, method: Literal["mmm1d", "ewald1d"] = "mmm1d") -> tuple[np.ndarray, float]:
    """Coulomb forces and energy of point charges periodic along x only (the 2D bed).

    The field is three-dimensional (1/r); the charges may lie anywhere, e.g. in the x–z plane
    of a 2D bed. A net charge is allowed: the energy is physical up to a configuration-
    independent constant (the charged line's logarithm is subtracted), so differences are meaningful.

    positions (n, 3) [m] with x in [0, period); charges (n,) [C]; period L_x [m];
    accuracy: relative rms force error [1]; method ``"mmm1d"`` (Arnold–Holm, tuned) or
    ``"ewald1d"`` (exact reference). Returns forces (n, 3) [N] and energy [J].
    """
    pos = np.ascontiguousarray(positions, dtype=float)
    q = np.ascontiguousarray(charges, dtype=float)
    if pos.ndim != 2 or pos.shape[1] != 3:
        raise ValueError(f"positions must have shape (n, 3), got {pos.shape}")
    if q.shape != (pos.shape[0],):
        raise ValueError(f"charges must have shape ({pos.shape[0]},) to match positions, got {q.shape}")
    if not (np.isfinite(period) and period > 0):
        raise ValueError(f"period = {period} is not allowed: a finite length > 0 m")
    if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(q))):
        raise ValueError("positions and charges must be finite")
    bad = np.flatnonzero((pos[:, 0] < 0) | (pos[:, 0] >= period))
    if bad.size:
        raise ValueError(f"positions[{bad[0]}, 0] = {pos[bad[0], 0]!r} lies outside [0, L_x) = [0, {period!r})")
    if not (0.0 < accuracy < 1.0):
        raise ValueError(f"accuracy = {accuracy} is not allowed: a relative rms force error in (0, 1)")
    if pos.shape[0] < 2:
        return np.zeros_like(pos), 0.0
    forces, energy = _core.line_forces(pos, q, float(period), float(accuracy), method)
    return np.asarray(forces), float(energy)


def pair_energies(positions, charges, box) -> tuple[float, float]:
    """The paper's pair-sum energy (k_e/2) Σ_{i≠j} q_i q_j / r_ij [J] in two readings.

    Returns ``(E_MI, E_dir)``: E_MI takes the minimum image in x and y (periods ``box`` =
    (L_x, L_y) [m]), the quantity comparable to the paper's E/E_ini; E_dir takes no images.
    Zero charges are skipped. positions (n, 3) [m], charges (n,) [C]. O(N²).
    """
    pos = np.ascontiguousarray(positions, dtype=float)
    q = np.ascontiguousarray(charges, dtype=float)
    if pos.ndim != 2 or pos.shape[1] != 3 or q.shape != (pos.shape[0],):
        raise ValueError(f"positions must have shape (n, 3) and charges (n,), got {pos.shape} and {q.shape}")
    keep = q != 0.0
    return _core.pair_energies(np.ascontiguousarray(pos[keep]), np.ascontiguousarray(q[keep]), float(box[0]), float(box[1]))


def slab_forces(positions, charges, box, accuracy: float = 1e-4, method: Literal["p3m", "ewald2d"] = "p3m") -> tuple[np.ndarray, float]:
    """Coulomb forces and energy of point charges in a slab.

    Parameters
    ----------
    positions : (n, 3) [m]; x in [0, L_x), y in [0, L_y), z anything.
    charges : (n,) [C].
    box : (L_x, L_y) [m], the lateral periods.
    accuracy : target rms force error relative to the rms force [1] (P3M is tuned for it;
        the Ewald sum is converged well below it).
    method : ``"p3m"`` (fast, a-priori error control) or ``"ewald2d"`` (exact reference, O(N²)).

    Returns
    -------
    forces : (n, 3) [N]
    energy : E_2D [J]
    """
    pos = np.ascontiguousarray(positions, dtype=float)
    q = np.ascontiguousarray(charges, dtype=float)
    if pos.ndim != 2 or pos.shape[1] != 3:
        raise ValueError(f"positions must have shape (n, 3), got {pos.shape}")
    if q.shape != (pos.shape[0],):
        raise ValueError(f"charges must have shape ({pos.shape[0]},) to match positions, got {q.shape}")
    if len(box) != 2:
        raise ValueError(f"box must be (L_x, L_y) [m], got {box!r}")
    lx, ly = float(box[0]), float(box[1])
    if not (np.isfinite(lx) and np.isfinite(ly) and lx > 0 and ly > 0):
        raise ValueError(f"box = ({lx}, {ly}) is not allowed: both periods must be finite and > 0 m")
    if not np.all(np.isfinite(pos)):
        raise ValueError("positions must be finite")
    if not np.all(np.isfinite(q)):
        raise ValueError("charges must be finite")
    for axis, length in ((0, lx), (1, ly)):
        c = pos[:, axis]
        bad = np.flatnonzero((c < 0) | (c >= length))
        if bad.size:
            name = "xy"[axis]
            raise ValueError(f"positions[{bad[0]}, {axis}] = {c[bad[0]]!r} lies outside [0, L_{name}) = [0, {length!r})")
    if not (0.0 < accuracy < 1.0):
        raise ValueError(f"accuracy = {accuracy} is not allowed: a relative rms force error in (0, 1)")
    if method not in ("p3m", "ewald2d"):
        raise ValueError(f"method = {method!r} is not allowed: use 'p3m' or 'ewald2d'")
    if pos.shape[0] == 0:
        return np.zeros((0, 3)), 0.0
    forces, energy = _core.slab_forces(pos, q, lx, ly, float(accuracy), method)
    return np.asarray(forces), float(energy)
