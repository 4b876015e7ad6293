"""Finger assignments: which finger touches which contact (thumb plus m-1 fingers).

Fingers are indexed as in ``model.FINGERS``: 0 thumb, 1 ff, 2 mf, 3 rf, 4 lf. An assignment is a row
``[m]`` of finger indices, one per contact, in contact order; every row has the thumb exactly once.
"""

from __future__ import annotations

import itertools

import numpy as np

from patchtree_jax.errors import ParameterError

ASSIGNMENT_SETS = ("consecutive", "sensible", "all")


def finger_assignments(m: int, which: str = "sensible") -> np.ndarray:
    """All assignments ``[A, m]`` int of the thumb and m-1 of the four fingers to m contacts.

    Args:
        m: number of contacts, 2..5.
        which: finger subsets to try, each in every contact order and with the thumb on every contact:
            ``"consecutive"`` neighbouring fingers only (ff-mf, mf-rf, rf-lf for m=3),
            ``"sensible"`` subsets skipping at most one finger (adds ff-rf, mf-lf for m=3; excludes ff-lf),
            ``"all"`` every subset.
    """
    if not 2 <= m <= 5:
        raise ParameterError(f"the Shadow Hand has 5 fingers: m must be 2..5, got {m}")
    if which not in ASSIGNMENT_SETS:
        raise ParameterError(f"assignments must be one of {ASSIGNMENT_SETS}, got {which!r}")
    rows = []
    for subset in itertools.combinations((1, 2, 3, 4), m - 1):
        span = subset[-1] - subset[0] if subset else 0
        if which == "consecutive" and span > m - 2:
            continue
        if which == "sensible" and span > m - 1:
            continue
        for thumb_at in range(m):
            for order in itertools.permutations(subset):
                row = list(order)
                row.insert(thumb_at, 0)
                rows.append(row)
    return np.asarray(rows, dtype=np.int32)
