"""Widen a prepared walled bed by periodic tiling in x and y.

A bed of N grains in an L_x × L_y box becomes one of k_x k_y N grains in a k_x L_x × k_y L_y box:
every particle (free and wall grains alike) is copied at r + (c_x L_x, c_y L_y, 0) for
c_x < k_x, c_y < k_y. Because the bed is periodic in x and y, the copies fit together without
overlap at the seams and φ, the bed height and the wall speeds are unchanged. Contact history
(δ_max, ξ) is copied too, each contact joining the copy of its partner's nearest image, so the
tiled bed continues as k_x k_y exact copies until the sheared flow decorrelates them.

This is how ``chargedem bench --n`` makes beds of 10⁴–10⁵ grains in seconds, where preparing
one from a dilute insertion would take hours.
"""

from __future__ import annotations

import numpy as np

from chargedem import _core
from chargedem.simulation import Simulation


def tile(sim: Simulation, kx: int, ky: int) -> Simulation:
    """A new :class:`Simulation` of ``kx × ky`` copies of ``sim`` (``sim`` is not changed).

    Ids of copy c = c_x + k_x c_y are id + c · (max id + 1). Refused for a charged simulation
    (assign the charges of the tiled bed afterwards), for a Lees–Edwards box and for 2D beds,
    whose y is bounded.
    """
    for name, k in (("kx", kx), ("ky", ky)):
        if not isinstance(k, (int, np.integer)) or k < 1:
            raise ValueError(f"{name} = {k!r} is not allowed: a whole number >= 1 of copies")
    if sim.config.dimension != 3:
        raise ValueError(f"tiling needs a 3D bed periodic in x and y (this one has dimension = {sim.config.dimension})")
    snap = sim._system.snapshot()
    if "coulomb" in snap:
        raise ValueError("tiling a bed with a Coulomb term is not supported: tile the neutral bed, then assign charges")
    dom = snap["domain"]
    if dom.get("lz") is not None:
        raise ValueError("tiling needs a walled bed (this one is periodic in z)")
    lx, ly = float(dom["lx"]), float(dom["ly"])
    parts = snap["particles"]
    n = len(parts["id"])
    ids = np.asarray(parts["id"], dtype=np.int64)
    stride = int(ids.max()) + 1 if n else 1
    copies = kx * ky
    if stride * copies > np.iinfo(np.uint32).max:
        raise ValueError(f"{copies} copies of ids up to {stride - 1} overflow the 32-bit ids")
    cx = np.repeat(np.tile(np.arange(kx), ky), n)
    cy = np.repeat(np.repeat(np.arange(ky), kx), n)
    shift = np.stack([cx * lx, cy * ly, np.zeros(n * copies)], axis=1)
    copy_index = cx + kx * cy

    out_parts = {}
    for key, value in parts.items():
        a = np.asarray(value)
        out_parts[key] = np.concatenate([a] * copies) if a.shape[:1] == (n,) else a
    out_parts["position"] = np.concatenate([np.asarray(parts["position"])] * copies) + shift
    out_parts["id"] = (np.concatenate([ids] * copies) + stride * copy_index).astype(np.asarray(parts["id"]).dtype)

    # Reference positions of the last neighbor build move with their particle (same image).
    ref = np.asarray(snap["reference"])
    reference = np.concatenate([ref] * copies) + shift

    # Contacts: a's copy c joins the copy of b's nearest image to a.
    pairs = np.asarray(snap["contact_ids"], dtype=np.int64).reshape(-1, 2)
    pos = np.asarray(parts["position"])
    row = np.full(stride, -1, dtype=np.int64)
    row[ids] = np.arange(n)
    ia, ib = row[pairs[:, 0]], row[pairs[:, 1]]
    d = pos[ib] - pos[ia]
    sx = np.rint(d[:, 0] / lx).astype(np.int64)
    sy = np.rint(d[:, 1] / ly).astype(np.int64)
    m = len(pairs)
    ca_x = np.repeat(np.tile(np.arange(kx), ky), m)
    ca_y = np.repeat(np.repeat(np.arange(ky), kx), m)
    cb_x = (ca_x - np.tile(sx, copies)) % kx
    cb_y = (ca_y - np.tile(sy, copies)) % ky
    a_ids = np.tile(pairs[:, 0], copies) + stride * (ca_x + kx * ca_y)
    b_ids = np.tile(pairs[:, 1], copies) + stride * (cb_x + kx * cb_y)
    contact_ids = np.stack([a_ids, b_ids], axis=1).reshape(-1)

    tiled = {
        "particles": out_parts,
        "domain": {**dom, "lx": kx * lx, "ly": ky * ly},
        "time": snap["time"],
        "step": snap["step"],
        "reference": reference,
        "reference_offset": snap.get("reference_offset", 0.0),
        "contact_ids": contact_ids,
        "contact_delta_max": np.concatenate([np.asarray(snap["contact_delta_max"])] * copies),
        "contact_xi": np.concatenate([np.asarray(snap["contact_xi"]).reshape(-1, 3)] * copies),
    }
    cfg = sim.config.with_updates(**{
        "particles.n": sim.config.particles.n * copies,
        "domain.lx": kx * sim.config.domain.lx,
        "domain.ly": ky * sim.config.domain.ly,
        "domain.wall_nx": kx * sim.config.domain.wall_nx,
        "domain.wall_ny": ky * sim.config.domain.wall_ny,
    })
    params = cfg.core_params()
    params["gravity"] = list(sim._gravity)
    params["drag_time"] = sim._drag_time
    system = _core.System.restore(tiled, params)
    out = Simulation(cfg, _system=system)
    out._gravity = list(sim._gravity)
    out._drag_time = sim._drag_time
    out.phase = sim.phase
    return out


def tile_counts(factor: int) -> tuple[int, int]:
    """The most nearly square (k_x, k_y) with k_x k_y = factor, k_x ≤ k_y."""
    if factor < 1:
        raise ValueError(f"factor = {factor} is not allowed: >= 1")
    kx = int(np.floor(np.sqrt(factor)))
    while factor % kx:
        kx -= 1
    return kx, factor // kx


__all__ = ["tile", "tile_counts"]
