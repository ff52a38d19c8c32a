"""Counting sort of items by an integer bucket key, compiled: the judge's midpoint grid buckets
boundary segments by cell with it, the QP's patterns sort their entries by column with it."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from busplan.core.kernels import kernel

IntArray = NDArray[np.intp]


@kernel("I1, i8")
def bucket_order(key: IntArray, n_buckets: int) -> tuple[IntArray, IntArray]:
    """(start, order) of the items by their keys 0 ≤ key < ``n_buckets``: bucket b holds the items
    order[start[b]:start[b + 1]], in their given order (a stable sort, O(items + buckets))."""
    m = key.shape[0]
    start = np.zeros(n_buckets + 1, dtype=np.intp)
    for k in range(m):
        start[key[k] + 1] += 1
    for b in range(n_buckets):
        start[b + 1] += start[b]
    fill = start[:-1].copy()
    order = np.empty(m, dtype=np.intp)
    for k in range(m):
        order[fill[key[k]]] = k
        fill[key[k]] += 1
    return start, order
