"""Process settings for planning under a time limit: an explicit opt-in, never taken by ``plan()``.

Two settings of the whole process make a plan's time steadier, and both affect everything else the
process does, so busplan changes them only where the caller asks, for the duration of a ``with``
block (:func:`planning_session`):

- **BLAS on one thread.** The QPs' dense factorisations are small; with OpenBLAS's threads they only
  contend for the cores (docs/benchmarks.md has the figures).
- **The cyclic garbage collector held.** numba's compiled kernels keep tens of thousands of Python
  objects alive, so a full collection takes longer than a warm replan, and one falling inside a
  plan can break its time limit. A plan allocates little that only the collector can free, so
  collections run after the block. A control loop can also move its long-lived objects out of the
  collector's way once, after its first plan: ``gc.freeze()`` (docs/online.md).

``OnlinePlanner`` holds a session around each replan, ``busplan fuzz`` and ``busplan plan`` around
their plans. Sessions nest and may be held by several threads at once: the last one out gives the
collector back as it found it.
"""

from __future__ import annotations

import contextlib
import functools
import gc
import threading
from collections.abc import Iterator
from typing import Any

from threadpoolctl import ThreadpoolController


@functools.cache
def _blas_controller() -> ThreadpoolController:
    """The process's BLAS libraries, found once per process (scanning the loaded libraries on every
    session would cost as much as a warm replan's QP). numpy and scipy each bring their own
    OpenBLAS, and busplan imports scipy's linear algebra only when it first plans: both are loaded
    here first, so that the controller knows, and limits, every BLAS a plan calls."""
    import numpy  # noqa: F401
    import scipy.linalg
    import scipy.sparse.linalg  # noqa: F401

    return ThreadpoolController()


class _Hold:
    """The sessions open in the process: the first one in sets both settings, the last one out gives
    them back (the collector's state and BLAS's thread counts as they were before the first)."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.count = 0
        self.was_enabled = False
        self.limiter: Any = None

    def enter(self) -> None:
        with self.lock:
            if self.count == 0:
                self.was_enabled = gc.isenabled()
                gc.disable()
                self.limiter = _blas_controller().limit(limits=1, user_api="blas")
            self.count += 1

    def leave(self) -> None:
        with self.lock:
            self.count -= 1
            if self.count == 0:
                self.limiter.restore_original_limits()
                self.limiter = None
                if self.was_enabled:
                    gc.enable()


_HOLD = _Hold()


@contextlib.contextmanager
def planning_session() -> Iterator[None]:
    """For the block: BLAS limited to one thread and Python's cyclic garbage collector held off, both
    given back as they were when the last open session ends (module docstring)."""
    _HOLD.enter()
    try:
        yield
    finally:
        _HOLD.leave()
