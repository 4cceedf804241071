"""1D chain model: exact constants from physics.md §8 and independent float checks."""

import json
import math
from fractions import Fraction

import pytest

from chargedem.analysis.chain import (
    alternating_energy,
    alternating_sequence,
    chain_energy,
    chain_json,
    enumerate_chain,
    ground_states,
    mirror,
)


@pytest.fixture(scope="module")
def orderings():
    return enumerate_chain()


def float_energy(seq, qs=2.0, qw=1.0):
    q = [qs if c == "2" else qw for c in seq]
    return sum(q[i] * q[j] / (j - i) for i in range(len(q)) for j in range(i + 1, len(q)))


def test_count_sort_and_float_agreement(orderings):
    assert len(orderings) == math.comb(10, 5) == 252
    assert len({o.sequence for o in orderings}) == 252
    assert all(o.sequence.count("2") == 5 and len(o.sequence) == 10 for o in orderings)
    keys = [(o.energy_exact, o.sequence) for o in orderings]
    assert keys == sorted(keys)
    for o in orderings:
        assert o.energy == pytest.approx(float_energy(o.sequence), rel=1e-13)
        assert o.energy == float(o.energy_exact)


def test_ground_states_exact(orderings):
    gs = ground_states(orderings=orderings)
    assert gs.energy_exact == Fraction(25381, 630)
    assert gs.degeneracy == 4
    assert set(gs.sequences) == {"2121121122", "2211211212", "2211121122", "2211211122"}
    # Two distinct ground states up to mirroring (the paper's "two configurations").
    assert gs.distinct == ("2121121122", "2211121122")
    assert [o.sequence for o in orderings[:4]] == sorted(gs.sequences)
    assert orderings[4].energy_exact > gs.energy_exact
    assert ground_states() == gs


def test_alternating_reference_exact(orderings):
    alt = alternating_energy()
    assert alt.sequence == "2121212121"
    assert alt.energy_exact == Fraction(21061, 504)
    assert alt.energy == pytest.approx(41.7877, abs=5e-5)
    gs = ground_states(orderings=orderings)
    assert gs.energy_exact - alt.energy_exact == Fraction(-3781, 2520)
    assert float((gs.energy_exact - alt.energy_exact) / alt.energy_exact) == pytest.approx(-0.0359, abs=5e-5)
    # Ranks 57–58 (1-based) together with its mirror.
    ranks = [k + 1 for k, o in enumerate(orderings) if o.energy_exact == alt.energy_exact]
    assert ranks == [57, 58]
    assert {orderings[56].sequence, orderings[57].sequence} == {"2121212121", "1212121212"}


def test_excited_levels_and_named_orderings(orderings):
    by_seq = {o.sequence: o.energy_exact for o in orderings}
    e_alt = Fraction(21061, 504)
    assert {o.sequence for o in orderings[4:6]} == {"2121112122", "2212111212"}
    assert orderings[4].energy_exact == orderings[5].energy_exact == Fraction(10165, 252)
    seven_to_ten = {o.sequence for o in orderings[6:10]}
    assert {"2121211122", "2211112122"} <= seven_to_ten
    assert {mirror(s) for s in seven_to_ten} == seven_to_ten  # closed under mirroring
    assert len({o.energy_exact for o in orderings[6:10]}) == 1
    assert float(orderings[6].energy_exact) == pytest.approx(40.3706, abs=5e-5)
    assert float(by_seq["2222211111"] - e_alt) == pytest.approx(3.21, abs=0.005)
    assert float(by_seq["2221111122"] - e_alt) == pytest.approx(-1.00, abs=0.005)
    top = orderings[-1]
    assert {o.sequence for o in orderings[-2:]} == {"1122222111", "1112222211"}
    assert float(top.energy_exact - e_alt) == pytest.approx(5.31, abs=0.005)


def test_mirror_symmetry(orderings):
    by_seq = {o.sequence: o.energy_exact for o in orderings}
    for seq, e in by_seq.items():
        assert by_seq[mirror(seq)] == e


def test_small_chains_by_hand():
    # 3 sites, one +2q: 211 -> 2 + 1 + 1 = 4; 121 -> 2 + 2 + 1/2 = 9/2.
    res = enumerate_chain(3, 1)
    assert [(o.sequence, o.energy_exact) for o in res] == [
        ("112", Fraction(4)), ("211", Fraction(4)), ("121", Fraction(9, 2))
    ]
    assert enumerate_chain(2, 1)[0].energy_exact == 2
    assert chain_energy("1") == 0
    # Charges scale the energy quadratically and fractional charges stay exact.
    for o in enumerate_chain(6, 3)[:5]:
        assert chain_energy(o.sequence, Fraction(3), Fraction(3, 2)) == Fraction(9, 4) * o.energy_exact
    assert chain_energy("2121", 0.5, 0.25) == Fraction(1, 16) * chain_energy("2121")


def test_alternating_sequences_and_errors():
    assert alternating_sequence(5, 3) == "21212"
    assert alternating_sequence(5, 2) == "12121"
    with pytest.raises(ValueError, match=r"\|strong - weak\| <= 1"):
        alternating_sequence(10, 3)
    with pytest.raises(ValueError, match="strong must be an integer in"):
        enumerate_chain(4, 5)
    with pytest.raises(ValueError, match="must differ"):
        enumerate_chain(4, 2, 1, 1)
    with pytest.raises(ValueError, match="exceeds MAX_ORDERINGS"):
        enumerate_chain(40, 20)
    with pytest.raises(ValueError, match="string of '2' and '1'"):
        chain_energy("2131")


def test_chain_json(orderings):
    d = chain_json()
    text = json.dumps(d)  # serialisable
    back = json.loads(text)
    assert len(back["orderings"]) == 252
    energies = [o["energy"] for o in back["orderings"]]
    assert energies == sorted(energies)
    assert back["orderings"][0]["energy_exact"] == "25381/630"
    assert back["alternating_energy"] == pytest.approx(21061 / 504)
    assert back["alternating_energy_exact"] == "21061/504"
    assert back["ground_state"]["distinct_up_to_mirror"] == ["2121121122", "2211121122"]
    assert [o["sequence"] for o in back["orderings"]] == [o.sequence for o in orderings]
    assert chain_json(4, 1)["alternating_energy"] is None
