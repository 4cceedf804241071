"""Segregation parameter: neighbour search vs brute force, limits and baselines."""

import importlib

import numpy as np
import pytest

# importlib, not 'from chargedem.analysis import segregation': the package re-exports
# the function segregation(), which shadows the submodule attribute.
seg = importlib.import_module("chargedem.analysis.segregation")


def brute_force_counts(pos, labels, box, r_cut, periodic):
    """O(N^2) loop over pairs with the minimum image on periodic axes."""
    n = len(pos)
    n_like = np.zeros(n, dtype=int)
    n_unlike = np.zeros(n, dtype=int)
    for i in range(n):
        for j in range(i + 1, n):
            d = pos[i] - pos[j]
            for ax, p in enumerate(periodic):
                if p:
                    d[ax] -= box[ax] * np.round(d[ax] / box[ax])
            if np.sqrt(d @ d) < r_cut:
                if labels[i] == labels[j]:
                    n_like[i] += 1
                    n_like[j] += 1
                else:
                    n_unlike[i] += 1
                    n_unlike[j] += 1
    return n_like, n_unlike


def random_config(rng, n, box, dim=3, spill=True):
    """Uniform points; with ``spill`` many lie outside [0, L) on periodic axes."""
    lo = -0.7 if spill else 0.0
    hi = 1.8 if spill else 1.0
    pos = rng.uniform(lo, hi, size=(n, dim)) * np.asarray(box)
    return pos


@pytest.mark.parametrize("r_cut", [0.6, 1.5, 2.9, 5.0])
def test_counts_match_brute_force_3d(r_cut):
    rng = np.random.default_rng(1)
    box = np.array([10.0, 12.0, 8.0])
    pos = random_config(rng, 150, box)
    pos[:, 2] = rng.uniform(-3.0, 5.0, 150)  # z not periodic: arbitrary offset
    labels = rng.integers(1, 3, 150)
    periodic = (True, True, False)
    got = seg.neighbour_counts(pos, labels, box, r_cut)
    want = brute_force_counts(pos, labels, box, r_cut, periodic)
    np.testing.assert_array_equal(got[0], want[0])
    np.testing.assert_array_equal(got[1], want[1])
    # The raw S must then agree with S computed from the brute-force counts.
    tot = want[0] + want[1]
    m = tot > 0
    s_bf = np.mean(((want[0] - want[1])[m] / tot[m]) ** 2)
    assert seg.segregation(pos, labels, box, r_cut) == pytest.approx(s_bf, rel=1e-12)


@pytest.mark.parametrize("periodic", [(True, True, True), (False, False, False), (True, False, True)])
def test_counts_match_brute_force_other_periodicity(periodic):
    rng = np.random.default_rng(2)
    box = np.array([6.0, 7.0, 5.0])
    pos = random_config(rng, 120, box)
    labels = rng.integers(0, 2, 120)
    got = seg.neighbour_counts(pos, labels, box, 2.2, periodic=periodic)
    want = brute_force_counts(pos, labels, box, 2.2, periodic)
    np.testing.assert_array_equal(got[0], want[0])
    np.testing.assert_array_equal(got[1], want[1])


@pytest.mark.parametrize("r_cut", [0.8, 2.0])
def test_counts_match_brute_force_2d(r_cut):
    rng = np.random.default_rng(3)
    box = np.array([9.0, np.inf])
    pos = rng.uniform(-5.0, 15.0, size=(140, 2))
    pos[:, 1] = rng.uniform(0.0, 6.0, 140)
    labels = rng.integers(1, 3, 140)
    got = seg.neighbour_counts(pos, labels, box, r_cut)  # default 2D: x periodic only
    want = brute_force_counts(pos, labels, box, r_cut, (True, False))
    np.testing.assert_array_equal(got[0], want[0])
    np.testing.assert_array_equal(got[1], want[1])


def test_pairs_strict_cutoff_and_minimum_image():
    box = np.array([10.0, 10.0, np.inf])
    # Pair across the x boundary at distance exactly 1.0, and one at 0.999.
    pos = np.array([[0.2, 5.0, 0.0], [9.2, 5.0, 0.0], [5.0, 5.0, 0.0], [5.0, 5.999, 0.0]])
    pairs, dist = seg.neighbour_pairs(pos, box, 1.0)
    assert pairs.tolist() == [[2, 3]]
    np.testing.assert_allclose(dist, [0.999])
    pairs, dist = seg.neighbour_pairs(pos, box, 1.0 + 1e-9)
    assert pairs.tolist() == [[0, 1], [2, 3]]
    np.testing.assert_allclose(dist, [1.0, 0.999])


def test_nonperiodic_z_does_not_wrap():
    # Two grains at the bottom and top of a column: neighbours only if z wrapped.
    box = np.array([10.0, 10.0, 3.0])
    pos = np.array([[1.0, 1.0, 0.0], [1.0, 1.0, 2.9]])
    n_like, n_unlike = seg.neighbour_counts(pos, [1, 1], box, 1.0)
    assert n_like.tolist() == [0, 0] and n_unlike.tolist() == [0, 0]
    n_like, _ = seg.neighbour_counts(pos, [1, 1], box, 1.0, periodic=(True, True, True))
    assert n_like.tolist() == [1, 1]


def test_perfect_split_gives_one_and_thick_split_near_one():
    rng = np.random.default_rng(4)
    box = np.array([8.0, 8.0, np.inf])
    pos = rng.uniform(0, 1, size=(600, 3)) * [8.0, 8.0, 20.0]
    # A gap wider than r_cut between the halves: every neighbour is alike.
    pos[:, 2] += np.where(pos[:, 2] > 10.0, 2.0, 0.0)
    labels = np.where(pos[:, 2] > 10.0, 2, 1)
    assert seg.segregation(pos, labels, box, 1.5) == 1.0
    assert seg.segregation_unsquared(pos, labels, box, 1.5) == 1.0
    # No gap: only the grains near the interface see unlike neighbours.
    pos[:, 2] -= np.where(pos[:, 2] > 12.0, 2.0, 0.0)
    s = seg.segregation(pos, labels, box, 1.5)
    assert 0.8 < s < 1.0


def test_random_labels_match_binomial_expectation():
    rng = np.random.default_rng(5)
    box = np.array([10.0, 10.0, np.inf])
    pos = rng.uniform(0, 1, size=(500, 3)) * [10.0, 10.0, 10.0]
    r_cut = 1.7
    pairs, _ = seg.neighbour_pairs(pos, box, r_cut)
    n_tot = np.bincount(pairs.ravel(), minlength=500)
    mean_inv_n = np.mean(1.0 / n_tot[n_tot > 0])
    draws = np.array(
        [seg.segregation(pos, rng.integers(1, 3, 500), box, r_cut) for _ in range(150)]
    )
    stderr = draws.std(ddof=1) / np.sqrt(draws.size)
    assert abs(draws.mean() - mean_inv_n) < 4 * stderr
    assert seg.expected_segregation_random(n_tot) == pytest.approx(mean_inv_n, rel=1e-12)
    # The mixture is far from segregated: S well below 1 and close to <1/n>.
    assert draws.mean() < 0.5


def test_shuffled_matches_hypergeometric_expectation():
    rng = np.random.default_rng(6)
    box = np.array([9.0, 9.0, np.inf])
    pos = rng.uniform(0, 1, size=(300, 3)) * [9.0, 9.0, 6.0]
    labels = np.array([1] * 120 + [2] * 180)
    r_cut = 1.6
    mean, std = seg.segregation_shuffled(pos, labels, box, r_cut, n_shuffles=300, rng=7)
    n_like, n_unlike = seg.neighbour_counts(pos, labels, box, r_cut)
    exact = seg.expected_segregation_shuffled(n_like + n_unlike, labels)
    assert abs(mean - exact) < 4 * std / np.sqrt(300)
    # Fixed species counts differ from independent labels with p = 0.4.
    indep = seg.expected_segregation_random(n_like + n_unlike, p=0.4)
    assert exact < indep


def test_segregation_analysis_consistent():
    rng = np.random.default_rng(8)
    box = np.array([8.0, 8.0, np.inf])
    pos = rng.uniform(0, 1, size=(400, 3)) * [8.0, 8.0, 12.0]
    labels = np.where(pos[:, 2] + rng.normal(0, 3.0, 400) > 6.0, 2, 1)
    res = seg.segregation_analysis(pos, labels, box, 1.5, n_shuffles=40, rng=9)
    assert res.s_raw == pytest.approx(seg.segregation(pos, labels, box, 1.5))
    assert res.s_unsq == pytest.approx(seg.segregation_unsquared(pos, labels, box, 1.5))
    mean, std = seg.segregation_shuffled(pos, labels, box, 1.5, n_shuffles=40, rng=9)
    assert res.s_shuf == pytest.approx(mean) and res.s_shuf_std == pytest.approx(std)
    assert res.delta_s == pytest.approx(res.s_raw - res.s_shuf)
    assert res.delta_s > 5 * res.s_shuf_std  # a partially segregated state
    d = res.to_dict()
    assert set(d) >= {"s_raw", "s_shuf", "s_shuf_std", "delta_s", "s_unsq"}
    assert d["n_particles"] == 400


def test_isolated_particles_are_skipped():
    box = np.array([100.0, 100.0, np.inf])
    pos = np.array([[0, 0, 0], [0.5, 0, 0], [1.2, 0, 0], [50, 50, 0]], dtype=float)
    labels = [1, 1, 2, 2]
    # i=0: 1 like; i=1: 1 like, 1 unlike; i=2: 1 unlike; i=3 isolated (skipped).
    assert seg.segregation(pos, labels, box, 1.0) == pytest.approx((1 + 0 + 1) / 3)
    assert seg.segregation_unsquared(pos, labels, box, 1.0) == pytest.approx((1 + 0 - 1) / 3)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(r_cut=6.0), "exceeds half the periodic box"),
        (dict(r_cut=-1.0), "r_cut must be finite and > 0"),
        (dict(labels=[1, 2]), r"labels must have shape \(3,\)"),
        (dict(labels=[1.0, np.nan, 2.0]), "must not contain NaN"),
        (dict(box=[10.0, 10.0]), r"box must have shape \(3,\)"),
        (dict(box=[10.0, 0.0, 1.0]), r"box\[1\] must be finite and > 0"),
        (dict(periodic=(True, False)), "one flag per axis"),
    ],
)
def test_validation_errors(kwargs, match):
    args = dict(positions=np.zeros((3, 3)), labels=[1, 2, 1], box=[10.0, 10.0, np.inf], r_cut=1.0)
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        seg.neighbour_counts(**args)


def test_no_neighbours_raises():
    with pytest.raises(ValueError, match="all n_i = 0"):
        seg.segregation(np.array([[0, 0, 0], [5, 5, 0]], float), [1, 2], [20, 20, np.inf], 1.0)


def test_shuffled_baseline_is_hypergeometric_not_binomial():
    # Small N makes the fixed-count (hypergeometric) correction ~1/N large enough to resolve.
    rng = np.random.default_rng(12)
    box = np.array([4.0, 4.0, np.inf])
    pos = rng.uniform(0, 1, size=(40, 3)) * [4.0, 4.0, 3.0]
    labels = np.array([1] * 20 + [2] * 20)
    r_cut = 1.5
    mean, std = seg.segregation_shuffled(pos, labels, box, r_cut, n_shuffles=3000, rng=13)
    se = std / np.sqrt(3000)
    n_like, n_unlike = seg.neighbour_counts(pos, labels, box, r_cut)
    hyper = seg.expected_segregation_shuffled(n_like + n_unlike, labels)
    binom = seg.expected_segregation_random(n_like + n_unlike, p=0.5)
    assert abs(mean - hyper) < 4 * se
    assert abs(mean - binom) > 8 * se


@pytest.mark.parametrize("n, k", [(8, 4), (9, 3), (10, 5)])
def test_shuffle_expectation_matches_exact_enumeration(n, k):
    # Averaging S over every distinct assignment of k "2" labels is the exact shuffle mean.
    import itertools

    rng = np.random.default_rng(100 + n)
    box = np.array([3.0, 3.0, np.inf])
    pos = rng.uniform(0, 1, size=(n, 3)) * [3.0, 3.0, 1.0]
    values = []
    for strong in itertools.combinations(range(n), k):
        lab = np.ones(n, dtype=int)
        lab[list(strong)] = 2
        values.append(seg.segregation(pos, lab, box, 1.4))
    lab = np.array([2] * k + [1] * (n - k))
    n_like, n_unlike = seg.neighbour_counts(pos, lab, box, 1.4)
    assert seg.expected_segregation_shuffled(n_like + n_unlike, lab) == pytest.approx(
        np.mean(values), rel=1e-12
    )


@pytest.mark.parametrize("offset", [0.0, 0.37e-3, -1.9e-3, 7.3e-3])
def test_sheared_neighbour_pairs_equal_brute_force(offset):
    """Lees–Edwards: pairs across the sheared z boundary (image r + (Δ, 0, L_z)) by brute force."""
    rng = np.random.default_rng(3)
    box = np.array([5e-3, 4e-3, 6e-3])
    pos = rng.random((300, 3)) * box
    r_cut = 1.2e-3
    pairs, dist = seg.neighbour_pairs(pos, box, r_cut, (True, True, True), shear_offset=offset)
    d = pos[:, None, :] - pos[None, :, :]
    nz = np.round(d[..., 2] / box[2])
    d[..., 0] -= nz * offset
    d[..., 2] -= nz * box[2]
    d[..., 0] -= box[0] * np.round(d[..., 0] / box[0])
    d[..., 1] -= box[1] * np.round(d[..., 1] / box[1])
    r = np.sqrt((d**2).sum(-1))
    i, j = np.nonzero(np.triu(r < r_cut, 1))
    assert len(pairs) == len(i) and len(pairs) > 100
    np.testing.assert_array_equal(pairs, np.stack([i, j], axis=1))
    np.testing.assert_allclose(dist, r[i, j], rtol=1e-12)
    # Some pairs do cross the boundary, so the test means something.
    assert np.any(np.abs(pos[pairs[:, 0], 2] - pos[pairs[:, 1], 2]) > box[2] / 2)


def test_sheared_neighbour_pairs_refuse_positions_outside_the_cell():
    with pytest.raises(ValueError, match=r"\[0, L_z"):
        seg.neighbour_pairs(np.array([[0.1, 0.1, 1.5], [0.2, 0.2, 0.2]]), (1.0, 1.0, 1.0), 0.3, (True, True, True), shear_offset=0.1)


@pytest.mark.parametrize("species", [2, 3])
def test_shuffles_at_once_give_the_bits_of_one_shuffle_at_a_time(species):
    """The shuffled baseline counts the like neighbours of every permutation in one sparse
    product; the oracle is the permutations drawn and counted one at a time."""
    rng = np.random.default_rng(21)
    n, box = 600, (0.01, 0.01, 0.006)
    pos = rng.random((n, 3)) * box
    pos[:3, 2] = [0.05, 0.06, 0.07]  # alone, far above the open z axis
    labels = rng.integers(0, species, n) + 1
    pairs, _ = seg.neighbour_pairs(pos, box, 1.4e-3)
    gen = np.random.default_rng(4)
    expected = [seg.segregation_from_counts(*seg._counts_from_pairs(pairs, gen.permutation(labels), n)) for _ in range(25)]
    got = seg._shuffled_values(pairs, labels, 25, np.random.default_rng(4))
    assert np.array_equal(got, np.array(expected))
    # Some grains without a neighbour (skipped, as in S), and the public mean and spread.
    assert np.any(np.bincount(pairs.ravel(), minlength=n) == 0)
    mean, std = seg.segregation_shuffled(pos, labels, box, 1.4e-3, n_shuffles=25, rng=4)
    assert mean == float(np.mean(expected)) and std == float(np.std(expected, ddof=1))
