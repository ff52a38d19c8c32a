"""The planner's compiled kernels: numba functions that are compiled once and cached on disk.

A kernel is an ordinary Python function decorated with :func:`kernel`, which records it and its
argument types and leaves it as it is. numba itself is imported, and the kernels of a module turned
into numba dispatchers (``numba.njit(cache=True, nogil=True)``), only when one of them is first
called: importing busplan, reading a scenario or printing ``busplan --help`` does not pay numba's
start-up (its import and the first load of a cached kernel take a few tenths of a second together).

The recorded signatures let :func:`compile_all` compile (the first time after an install) or load
(later) every kernel directly, without running a plan; :func:`kernels_cached` tells whether that
would compile anything. A dispatcher still compiles a new specialisation if it is ever called with
other argument types, as a plain ``numba.njit`` function does.

Kernels call each other by their module-level names; when a module's kernels are turned into
dispatchers, every kernel name in that module's namespace is rebound to its dispatcher (numba
resolves those names when it compiles the caller), and so are the names under which other busplan
modules imported them. A reference held anywhere else (a test's, a local variable's) keeps the
recording object, which forwards each call to the dispatcher.
"""

from __future__ import annotations

import importlib
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, TypeVar, cast

F = TypeVar("F", bound=Callable[..., Any])

#: The modules that define kernels, imported by :func:`compile_all`.
KERNEL_MODULES = (
    "busplan.core.buckets",
    "busplan.core.geometry",
    "busplan.core.model",
    "busplan.core.articulation",
    "busplan.planning.corridor_cuts",
    "busplan.planning.corridors",
    "busplan.judge.geometry",
    "busplan.judge.articulated",
    "busplan.qp.dual_steps",
    "busplan.planning.rows",
    "busplan.planning.redundancy",
    "busplan.planning.sqp",
)

#: A one-line notice printed to stderr before kernels are compiled (not loaded) in this process.
COMPILE_NOTICE = "busplan: compiling the planner's kernels once (15–20 s); later runs load them from disk"

_LOCK = threading.RLock()


class Kernel:
    """A function to be compiled with numba, and the argument types it is compiled for.

    py_func: the Python function.
    signatures: the argument types of each compiled version, as comma-separated names of
    :data:`ARGUMENT_TYPES` (e.g. ``"F2, f8, f8, ENDS, F1"``), compiled by :func:`compile_all`;
    calls with other types compile their own specialisation on first use.
    """

    def __init__(self, py_func: Callable[..., Any], signatures: tuple[str, ...]) -> None:
        self.py_func = py_func
        self.signatures = signatures
        self.__name__ = py_func.__name__
        self.__qualname__ = py_func.__qualname__
        self.__module__ = py_func.__module__
        self.__doc__ = py_func.__doc__
        self.__wrapped__ = py_func
        self._dispatcher: Any = None

    @property
    def dispatcher(self) -> Any:
        """The numba dispatcher (created with the rest of its module's kernels on first use)."""
        if self._dispatcher is None:
            _bind_module(self.__module__)
        return self._dispatcher

    def __call__(self, *args: Any) -> Any:
        return self.dispatcher(*args)

    def __repr__(self) -> str:
        return f"<busplan kernel {self.__module__}.{self.__qualname__}>"


#: The names kernel signatures are written in, and the numba types they stand for (C-contiguous
#: arrays unless said otherwise; evaluated when numba is imported).
ARGUMENT_TYPES = {
    "f8": "float64",
    "i8": "int64",
    "b1": "boolean",
    "ENDS": "UniTuple(float64, 8)",  # a reference path's straight extensions as plain numbers
    "F1": "float64[::1]",
    "F2": "float64[:, ::1]",
    "F3": "float64[:, :, ::1]",
    "F2F": "float64[::1, :]",  # Fortran order
    "A2": "float64[:, :]",  # any layout
    "R1": "Array(float64, 1, 'C', readonly=True)",
    "RA2": "Array(float64, 2, 'A', readonly=True)",
    "I1": "int64[::1]",
    "J1": "int32[::1]",
    "U1": "uint8[::1]",
    "B1": "boolean[::1]",
    "B2": "boolean[:, ::1]",
}


def argument_types(signature: str) -> tuple[Any, ...]:
    """The numba types of a signature written in :data:`ARGUMENT_TYPES` names."""
    from numba.core import types

    names = [name.strip() for name in signature.split(",") if name.strip()]
    unknown = [name for name in names if name not in ARGUMENT_TYPES]
    if unknown:
        raise ValueError(f"unknown kernel argument type(s) {unknown} in {signature!r}")
    return tuple(eval(ARGUMENT_TYPES[name], {}, vars(types)) for name in names)


#: Every kernel, in definition order.
_KERNELS: list[Kernel] = []


def kernel(*signatures: str) -> Callable[[F], F]:
    """Record a function as a compiled kernel with the given numba signatures (see :class:`Kernel`).

    The decorated name keeps the function's own type for type checkers."""

    def record(func: F) -> F:
        k = Kernel(func, signatures)
        _KERNELS.append(k)
        return cast(F, k)

    return record


def _bind_module(module_name: str) -> None:
    """Turn every kernel defined in ``module_name`` into a numba dispatcher and rebind the module's
    kernel names (its own and imported ones) to their dispatchers."""
    with _LOCK:
        module = sys.modules[module_name]
        from numba import njit

        for k in _KERNELS:
            if k.__module__ == module_name and k._dispatcher is None:
                k._dispatcher = njit(cache=True, nogil=True)(k.py_func)
        namespace = vars(module)
        for name, value in list(namespace.items()):
            if isinstance(value, Kernel):
                if value._dispatcher is None:
                    _bind_module(value.__module__)
                namespace[name] = value._dispatcher
        # Python modules that imported this module's kernels by name (e.g. the active-set solver
        # calling its compiled steps) call the dispatchers directly from now on, not through the
        # recording object
        for other_name, other in list(sys.modules.items()):
            if other_name.startswith("busplan.") and other is not None:
                space = vars(other)
                for name, value in list(space.items()):
                    if isinstance(value, Kernel) and value.__module__ == module_name:
                        space[name] = value._dispatcher


def all_kernels() -> list[Kernel]:
    """Every kernel of busplan, with their modules imported."""
    for name in KERNEL_MODULES:
        importlib.import_module(name)
    return list(_KERNELS)


def kernels_cached() -> bool:
    """Whether every kernel's signatures are in numba's on-disk cache, valid for today's sources (so
    :func:`compile_all` would only load them). False when that cannot be told."""
    try:
        for k in all_kernels():
            cache = k.dispatcher._cache
            index = cache._cache_file._load_index()  # {} when missing or stale
            keys = {key[0] for key in index}
            if any(argument_types(sig) not in keys for sig in k.signatures):
                return False
    except Exception:
        return False
    return True


@dataclass(frozen=True)
class CompileReport:
    """What :func:`compile_all` did.

    versions: kernel versions (a kernel and one signature) compiled or loaded.
    compiled: whether anything had to be compiled (False: all were loaded from the cache).
    seconds: wall time taken [s].
    cache_dir: where numba keeps the compiled kernels ("" when it cannot be told).
    """

    versions: int
    compiled: bool
    seconds: float
    cache_dir: str


def compile_all(notify: Callable[[str], None] | None = None) -> CompileReport:
    """Compile (the first time after an install or a change of the sources) or load from the on-disk
    cache every kernel for its recorded signatures. :func:`ensure_compiled` has nothing left to check
    afterwards (the first plan of the process does not look at the cache again).

    notify: called with :data:`COMPILE_NOTICE` before anything is compiled.
    """
    global _active, _checked
    with _LOCK:
        t0 = time.perf_counter()
        compiled = not kernels_cached()
        if compiled and notify is not None:
            notify(COMPILE_NOTICE)
        count = 0
        kernels = all_kernels()
        for k in kernels:
            for sig in k.signatures:
                # a tuple of types, as numba's own dispatch passes it, so both find one cache entry
                k.dispatcher.compile(argument_types(sig))
                count += 1
        _active = _checked = True
        try:
            cache_dir = str(kernels[0].dispatcher._cache._cache_path)
        except (AttributeError, IndexError):
            cache_dir = ""
        return CompileReport(count, compiled, time.perf_counter() - t0, cache_dir)


_checked = False
_active = False


def active() -> bool:
    """Whether this process has started planning (:func:`ensure_compiled` or :func:`compile_all` ran).
    Code with a numpy and a compiled form that give the same numbers takes the compiled one then;
    before, reading and checking scenarios needs no compiled kernel (nor numba's start-up)."""
    return _active


def ensure_compiled(notify: Callable[[str], None] | None = None) -> None:
    """Once per process: if some kernel is not in the on-disk cache yet, call ``notify`` with
    :data:`COMPILE_NOTICE` and compile them all now; otherwise leave each kernel to load on its
    first call. Later calls return at once."""
    global _checked, _active
    if _checked:
        return
    with _LOCK:
        if not _checked:
            if not kernels_cached():
                compile_all(notify)
            _checked = _active = True


def notify_stderr(message: str) -> None:
    """Print ``message`` as one line on stderr (the default notice of :func:`ensure_compiled`)."""
    print(message, file=sys.stderr, flush=True)
