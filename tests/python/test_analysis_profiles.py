"""Height histograms, velocity profile, granular temperature and <r_d> vs direct loops."""

import numpy as np
import pytest

from chargedem.analysis.profiles import (
    granular_temperature,
    height_histograms,
    nearest_neighbour_distance,
    nearest_neighbour_distances,
    slice_index,
    velocity_profile,
)


def loop_slice(zv, z_lo, z_hi, n):
    h = (z_hi - z_lo) / n
    if zv < z_lo or zv > z_hi:
        return -1
    for k in range(n):
        lo, hi = z_lo + k * h, z_lo + (k + 1) * h
        if lo <= zv < hi or (k == n - 1 and zv <= z_hi):
            return k
    raise AssertionError("unreachable")


def test_height_histograms_match_direct_counting():
    rng = np.random.default_rng(10)
    n_frames, n = 4, 300
    z = rng.uniform(-0.1e-3, 9.6e-3, size=(n_frames, n))  # some grains outside [0, 9.5 mm]
    z[0, 0] = 9.5e-3  # exactly on the top plane: top slice
    z[0, 1] = 0.0
    labels = rng.integers(1, 3, n)
    z_lo, z_hi, ns = 0.0, 9.5e-3, 10
    h = height_histograms(z, labels, z_lo, z_hi, ns)
    want = np.zeros((2, ns))
    outside = 0
    for f in range(n_frames):
        for i in range(n):
            k = loop_slice(z[f, i], z_lo, z_hi, ns)
            if k < 0:
                outside += 1
            else:
                want[labels[i] - 1, k] += 1
    want /= n_frames
    np.testing.assert_allclose(h.weak, want[0])
    np.testing.assert_allclose(h.strong, want[1])
    assert h.strong_label == 2 and h.weak_label == 1
    assert h.n_outside == outside and h.n_frames == n_frames
    np.testing.assert_allclose(h.ratio, want[1] / want[0])
    np.testing.assert_allclose(h.strong_fraction, want[1] / want.sum(axis=0))
    np.testing.assert_allclose(h.edges, np.linspace(z_lo, z_hi, ns + 1))
    assert h.counts.sum() * n_frames + outside == n_frames * n


def test_height_histogram_ratio_is_nan_safe():
    z = np.array([0.05, 0.15, 0.16, 0.95])
    labels = np.array([2, 2, 1, 2])
    h = height_histograms(z, labels, 0.0, 1.0, 10)
    # slice 0: only strong -> ratio NaN, fraction 1; empty slices: NaN and NaN.
    assert np.isnan(h.ratio[0]) and h.strong_fraction[0] == 1.0
    assert h.ratio[1] == 1.0
    assert np.isnan(h.ratio[5]) and np.isnan(h.strong_fraction[5])
    d = h.to_dict()
    assert d["strong"][9] == 1.0 and isinstance(d["ratio"], list)


def test_height_histogram_label_selection():
    z = np.linspace(0, 1, 9)
    with pytest.raises(ValueError, match="exactly two species"):
        height_histograms(z, [1, 2, 3] * 3, 0.0, 1.0)
    h = height_histograms(z, [1, 2, 3] * 3, 0.0, 1.0, 3, strong_label=3, weak_label=1)
    np.testing.assert_array_equal(h.strong, [1, 1, 1])
    # Larger |label| is strong by default, including negative charges.
    h = height_histograms(z, [-2, -1, -1] * 3, 0.0, 1.0, 3)
    assert h.strong_label == -2
    # A float strong label absent from integer data is kept exactly (no truncation to 2).
    h = height_histograms(z, [1, 2, 2] * 3, 0.0, 1.0, 3, strong_label=2.5, weak_label=1)
    assert h.strong_label == 2.5 and h.strong.sum() == 0 and h.weak.sum() == 3
    with pytest.raises(ValueError, match="z_hi must be greater"):
        height_histograms(z, [1, 2] * 4 + [1], 1.0, 1.0)
    with pytest.raises(ValueError, match="labels must have shape"):
        height_histograms(z, [1, 2], 0.0, 1.0)


def test_slice_index_matches_loop():
    rng = np.random.default_rng(11)
    z = rng.uniform(-1, 11, 500)
    z[:5] = [0.0, 10.0, 5.0, 2.0 + 1e-15, 10.0 - 1e-15]
    idx = slice_index(z, 0.0, 10.0, 7)
    assert idx.tolist() == [loop_slice(v, 0.0, 10.0, 7) for v in z]


def test_velocity_profile_matches_direct_mean():
    rng = np.random.default_rng(12)
    z = rng.uniform(0, 1e-2, size=(3, 400))
    vx = 5e-3 * (z / 1e-2 - 0.5) + rng.normal(0, 1e-4, size=z.shape)
    p = velocity_profile(z, vx, 0.0, 1e-2, 8)
    for k in range(8):
        sel = (z >= k * 1.25e-3) & (z < (k + 1) * 1.25e-3)
        assert p.counts[k] == sel.sum()
        assert p.u_x[k] == pytest.approx(vx[sel].mean(), rel=1e-12)
    # A linear profile: slice means are close to the value at the slice centre.
    np.testing.assert_allclose(p.u_x, 5e-3 * (p.centres / 1e-2 - 0.5), atol=5e-5)
    empty = velocity_profile([0.1], [1.0], 0.0, 1.0, 4)
    assert empty.u_x[0] == 1.0 and np.all(np.isnan(empty.u_x[1:]))


def test_granular_temperature():
    rng = np.random.default_rng(13)
    vz = rng.normal(0, 1e-3, size=(5, 100))
    m = 1.2566e-6
    t = granular_temperature(vz, m)
    want = [sum(0.5 * m * v**2 for v in frame) for frame in vz]
    np.testing.assert_allclose(t, want, rtol=1e-12)
    masses = rng.uniform(1e-6, 2e-6, 100)
    assert granular_temperature(vz[0], masses) == pytest.approx(np.sum(0.5 * masses * vz[0] ** 2))
    with pytest.raises(ValueError, match="mass must be > 0"):
        granular_temperature(vz[0], 0.0)
    with pytest.raises(ValueError, match="mass must be a scalar or have shape"):
        granular_temperature(vz[0], masses[:3])


@pytest.mark.parametrize("dim", [2, 3])
def test_nearest_neighbour_distance_matches_loop(dim):
    rng = np.random.default_rng(14 + dim)
    box = np.array([5.0, 4.0, np.inf]) if dim == 3 else np.array([5.0, np.inf])
    n = 120
    pos = rng.uniform(-2, 8, size=(n, dim))
    periodic = (True, True, False) if dim == 3 else (True, False)
    want = np.empty(n)
    for i in range(n):
        best = np.inf
        for j in range(n):
            if i == j:
                continue
            d = pos[i] - pos[j]
            for ax, p in enumerate(periodic):
                if p:
                    d[ax] -= box[ax] * np.round(d[ax] / box[ax])
            best = min(best, np.sqrt(d @ d))
        want[i] = best
    np.testing.assert_allclose(nearest_neighbour_distances(pos, box), want, rtol=1e-12)
    assert nearest_neighbour_distance(pos, box) == pytest.approx(want.mean(), rel=1e-12)


def test_nearest_neighbour_simple_lattice():
    # Square lattice of spacing 1 in a periodic 4x4 box, single layer: r_d = 1 exactly,
    # including across the periodic boundary (x = 0 and x = 3 are neighbours).
    g = np.arange(4.0)
    x, y = np.meshgrid(g, g)
    pos = np.column_stack([x.ravel(), y.ravel(), np.zeros(16)])
    assert nearest_neighbour_distance(pos, [4.0, 4.0, np.inf]) == pytest.approx(1.0)
    with pytest.raises(ValueError, match="at least 2"):
        nearest_neighbour_distance(pos[:1], [4.0, 4.0, np.inf])
