r"""The paper's one-dimensional chain model (Fig. 4a; physics.md §8).

``sites`` point charges sit on a line with equal spacing a; ``strong`` of them
carry the strong charge (+2q) and the rest the weak charge (+q). Every one of
the C(sites, strong) orderings is enumerated and its energy

.. math::

    E = \sum_{i<j} \frac{q_i q_j}{|i - j|}
      = \frac{k_e}{2} \sum_{i \ne j} \frac{q_i q_j}{r_{ij}}
      \quad\text{in units of } k_e q^2 / a

is computed exactly with :class:`fractions.Fraction` (charges given in units
of q, so the energy is a rational number) and as a float. For 10 sites with
5 strong charges (the paper's chain) there are 252 orderings; the alternating
start 2121212121 has E = 21061/504 ≈ 41.788, and the ground state
E = 25381/630 ≈ 40.287 is four-fold degenerate (two mirror pairs, i.e. the
"two configurations" of the paper's figure). Neither ground state is fully
de-mixed: +2q sit at both ends with one more near the middle.

Sequences are strings with ``'2'`` for a strong and ``'1'`` for a weak site,
whatever the charge values; the energies use the actual values.
"""

from __future__ import annotations

import itertools
import math
import numbers
from fractions import Fraction
from typing import NamedTuple

__all__ = [
    "ChainOrdering",
    "GroundStates",
    "STRONG",
    "WEAK",
    "MAX_ORDERINGS",
    "chain_energy",
    "enumerate_chain",
    "ground_states",
    "alternating_sequence",
    "alternating_energy",
    "mirror",
    "chain_json",
]

#: Sequence symbol of a strongly (+2q) charged site.
STRONG = "2"
#: Sequence symbol of a weakly (+q) charged site.
WEAK = "1"
#: Refuse enumerations larger than this (exact Fraction arithmetic is slow).
MAX_ORDERINGS = 1_000_000


class ChainOrdering(NamedTuple):
    """One ordering of the chain.

    Attributes
    ----------
    sequence : str
        ``'2'`` (strong) / ``'1'`` (weak) per site, left to right.
    energy : float
        E in units of k_e q² / a.
    energy_exact : fractions.Fraction
        The same energy, exact.
    """

    sequence: str
    energy: float
    energy_exact: Fraction


class GroundStates(NamedTuple):
    """Lowest-energy orderings of a chain.

    Attributes
    ----------
    energy : float
        Ground-state energy [k_e q² / a].
    energy_exact : fractions.Fraction
        The same, exact.
    sequences : tuple of str
        All degenerate ground-state sequences, sorted.
    degeneracy : int
        ``len(sequences)``.
    distinct : tuple of str
        One representative (the lexicographically smaller) per mirror pair.
    """

    energy: float
    energy_exact: Fraction
    sequences: tuple
    degeneracy: int
    distinct: tuple


def _as_charge(name, value):
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name} must be a real number (in units of q), got {value!r}")
    if isinstance(value, float) and not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value!r}")
    # Fraction(float) is exact (the binary value), so float charges stay exact too.
    return Fraction(value)


def _check_chain(sites, strong, strong_charge, weak_charge):
    if isinstance(sites, bool) or not isinstance(sites, numbers.Integral) or sites < 1:
        raise ValueError(f"sites must be an integer >= 1, got {sites!r}")
    if isinstance(strong, bool) or not isinstance(strong, numbers.Integral) or not 0 <= strong <= sites:
        raise ValueError(f"strong must be an integer in [0, sites={sites}], got {strong!r}")
    qs = _as_charge("strong_charge", strong_charge)
    qw = _as_charge("weak_charge", weak_charge)
    if qs == qw:
        raise ValueError(f"strong_charge and weak_charge must differ, both are {strong_charge!r}")
    count = math.comb(int(sites), int(strong))
    if count > MAX_ORDERINGS:
        raise ValueError(
            f"C({sites}, {strong}) = {count} orderings exceeds MAX_ORDERINGS = {MAX_ORDERINGS}"
        )
    return int(sites), int(strong), qs, qw


def chain_energy(sequence, strong_charge=2, weak_charge=1):
    """Exact energy of one ordering, E = Σ_{i<j} q_i q_j / |i − j|.

    Parameters
    ----------
    sequence : str
        ``'2'``/``'1'`` per site (strong/weak).
    strong_charge, weak_charge : int, Fraction or float
        Charges in units of q (default +2 and +1).

    Returns
    -------
    fractions.Fraction
        E in units of k_e q² / a.
    """
    if not isinstance(sequence, str) or not sequence or set(sequence) - {STRONG, WEAK}:
        raise ValueError(f"sequence must be a non-empty string of '2' and '1', got {sequence!r}")
    qs = _as_charge("strong_charge", strong_charge)
    qw = _as_charge("weak_charge", weak_charge)
    q = [qs if c == STRONG else qw for c in sequence]
    n = len(q)
    # Group by separation d so each 1/d is applied once to an exact sum of products.
    return sum(
        (Fraction(1, d) * sum(q[i] * q[i + d] for i in range(n - d)) for d in range(1, n)),
        Fraction(0),
    )


def mirror(sequence):
    """The chain read right to left (same energy by symmetry)."""
    return sequence[::-1]


def enumerate_chain(sites=10, strong=5, strong_charge=2, weak_charge=1):
    """All orderings of the chain with their energies, lowest first.

    Parameters
    ----------
    sites : int
        Chain length n (>= 1).
    strong : int
        Number k of strongly charged sites, 0 <= k <= n.
    strong_charge, weak_charge : int, Fraction or float
        Charges in units of q (paper: +2 and +1).

    Returns
    -------
    list of ChainOrdering, length C(n, k)
        Sorted by exact energy, ties by sequence string.
    """
    sites, strong, qs, qw = _check_chain(sites, strong, strong_charge, weak_charge)
    out = []
    for strong_sites in itertools.combinations(range(sites), strong):
        chars = [WEAK] * sites
        for i in strong_sites:
            chars[i] = STRONG
        seq = "".join(chars)
        e = chain_energy(seq, qs, qw)
        out.append(ChainOrdering(seq, float(e), e))
    out.sort(key=lambda o: (o.energy_exact, o.sequence))
    return out


def ground_states(sites=10, strong=5, strong_charge=2, weak_charge=1, orderings=None):
    """Ground-state energy, degenerate sequences and their mirror classes.

    Parameters
    ----------
    sites, strong, strong_charge, weak_charge
        As for :func:`enumerate_chain`.
    orderings : list of ChainOrdering, optional
        A previous :func:`enumerate_chain` result to reuse (the other arguments are then ignored).

    Returns
    -------
    GroundStates
    """
    if orderings is None:
        orderings = enumerate_chain(sites, strong, strong_charge, weak_charge)
    if not orderings:
        raise ValueError("orderings is empty")
    e0 = min(o.energy_exact for o in orderings)
    seqs = tuple(sorted(o.sequence for o in orderings if o.energy_exact == e0))
    distinct = tuple(sorted({min(s, mirror(s)) for s in seqs}))
    return GroundStates(float(e0), e0, seqs, len(seqs), distinct)


def alternating_sequence(sites=10, strong=5):
    """The fully mixed reference ordering, e.g. ``'2121212121'``.

    Starts with the majority species (strong when the counts are equal) and
    alternates; this needs |strong − weak| <= 1.
    """
    if isinstance(sites, bool) or not isinstance(sites, numbers.Integral) or sites < 1:
        raise ValueError(f"sites must be an integer >= 1, got {sites!r}")
    weak = sites - strong
    if isinstance(strong, bool) or not isinstance(strong, numbers.Integral) or abs(strong - weak) > 1 or weak < 0:
        raise ValueError(
            f"an alternating chain needs |strong - weak| <= 1; got strong={strong!r}, weak={weak!r}"
        )
    first, second = (STRONG, WEAK) if strong >= weak else (WEAK, STRONG)
    return "".join(first if i % 2 == 0 else second for i in range(sites))


def alternating_energy(sites=10, strong=5, strong_charge=2, weak_charge=1):
    """The alternating (mixed) start of the paper's Fig. 4a and its energy.

    Parameters
    ----------
    sites, strong : int
        Chain length and number of strong sites (|strong − weak| <= 1).
    strong_charge, weak_charge : int, Fraction or float
        Charges in units of q.

    Returns
    -------
    ChainOrdering
        ``(sequence, energy, energy_exact)``; for the paper's chain
        ``('2121212121', 41.7877..., Fraction(21061, 504))``.
    """
    seq = alternating_sequence(sites, strong)
    e = chain_energy(seq, strong_charge, weak_charge)
    return ChainOrdering(seq, float(e), e)


def chain_json(sites=10, strong=5, strong_charge=2, weak_charge=1):
    """JSON-serialisable summary for a ``chargedem chain --json`` command.

    Returns
    -------
    dict
        ``{"orderings": [{"sequence", "energy", "energy_exact"}, ...]`` (lowest
        energy first), ``"alternating_energy"`` (float, or ``None`` when no
        alternating ordering exists), ``"alternating_sequence"``,
        ``"alternating_energy_exact"``, ``"ground_state"`` (energy, exact
        energy, sequences, distinct up to mirroring), the inputs, and
        ``"units": "k_e q^2 / a"``}. Exact values are strings ``"p/q"``.
    """
    orderings = enumerate_chain(sites, strong, strong_charge, weak_charge)
    gs = ground_states(orderings=orderings)
    try:
        alt = alternating_energy(sites, strong, strong_charge, weak_charge)
    except ValueError:
        alt = None
    return {
        "sites": int(sites),
        "strong": int(strong),
        "strong_charge": str(Fraction(strong_charge)),
        "weak_charge": str(Fraction(weak_charge)),
        "units": "k_e q^2 / a",
        "orderings": [
            {"sequence": o.sequence, "energy": o.energy, "energy_exact": str(o.energy_exact)}
            for o in orderings
        ],
        "alternating_sequence": None if alt is None else alt.sequence,
        "alternating_energy": None if alt is None else alt.energy,
        "alternating_energy_exact": None if alt is None else str(alt.energy_exact),
        "ground_state": {
            "energy": gs.energy,
            "energy_exact": str(gs.energy_exact),
            "sequences": list(gs.sequences),
            "distinct_up_to_mirror": list(gs.distinct),
        },
    }
