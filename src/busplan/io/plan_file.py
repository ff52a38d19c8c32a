"""Reading plan files (format busplan-plan/1, docs/plan-format.md) back, with clear errors.

:func:`read_plan` reads a file and :func:`check_plan` checks a parsed plan (a dict); both return a
:class:`PlanFile`, the typed and checked content that ``busplan verify`` and ``busplan report`` read.
Every refusal is an :class:`InputFileError` whose message names the file, the field with its index
(``path.x[3]``, ``iterates[2].y[0]``, ``verdict.safe``) and the problem.

What is checked (the keys those commands read; other keys, known or not, are left as they are: the
format does not declare its keys strict):

- ``format`` is ``"busplan-plan/1"``; ``status`` one of the documented statuses;
- ``path`` an object of the documented arrays (``s``, ``x``, ``y``, ``heading``, ``curvature``,
  ``lateral_offset``, ``heading_error``; an articulated bus's ``articulation_angle``, ``rear_x``,
  ``rear_y``, ``rear_heading`` where given), all of one length, of finite numbers of magnitude at
  most :data:`MAX_MAGNITUDE`; empty only for an ``infeasible`` or ``not_converged`` plan, else at
  least 2 poses, not all at one position, at most :data:`MAX_PATH_LENGTH` long;
- ``message``, ``scenario``, ``command`` strings where given; ``verdict`` null or an object with a
  boolean ``safe`` and numbers (or null) for its figures; ``iterates`` a list of ``{"x", "y"}``
  objects like the path's arrays; ``stop.index`` a pose of the path;
- no object of the file repeats a key (JSON would silently keep the last one).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from busplan.core.errors import InputFileError
from busplan.core.geometry import MAX_LENGTH
from busplan.io.files import read_json
from busplan.planning.plan import PLAN_FORMAT, PlanStatus

FloatArray = NDArray[np.float64]

#: Largest magnitude of a number in ``path`` and ``iterates`` (coordinates and stations [m],
#: angles [rad], curvatures [1/m]).
MAX_MAGNITUDE = 1e7
#: Longest path a plan file may hold [m] (the sum of the distances between consecutive poses).
MAX_PATH_LENGTH = MAX_LENGTH  # the longest reference path

#: The arrays every plan's ``path`` holds, in the order of docs/plan-format.md.
PATH_KEYS = ("s", "x", "y", "heading", "curvature", "lateral_offset", "heading_error")
#: The arrays an articulated bus's plan adds.
ARTICULATED_KEYS = ("articulation_angle", "rear_x", "rear_y", "rear_heading")
#: The verdict's figures (number or null); ``safe`` is the boolean beside them.
VERDICT_FIGURES = (
    "penetration",
    "min_clearance",
    "wheel_exit",
    "max_overhang_exit",
    "swept_area_outside_drivable",
    "max_articulation",
)
#: Statuses whose plan may have no path (empty arrays).
_PATHLESS = (PlanStatus.INFEASIBLE, PlanStatus.NOT_CONVERGED)


@dataclass(frozen=True)
class PlanPath:
    """The checked ``path`` of a plan file: one entry per pose, all arrays of one length (0 when the
    plan has no path). The four articulated arrays are None for a rigid bus's plan."""

    s: FloatArray
    x: FloatArray
    y: FloatArray
    heading: FloatArray
    curvature: FloatArray
    lateral_offset: FloatArray
    heading_error: FloatArray
    articulation_angle: FloatArray | None = None
    rear_x: FloatArray | None = None
    rear_y: FloatArray | None = None
    rear_heading: FloatArray | None = None

    def __len__(self) -> int:
        return len(self.x)


@dataclass(frozen=True)
class PlanVerdict:
    """The checked ``verdict``: ``safe`` and the judge's figures (None where the file has null)."""

    safe: bool
    penetration: float | None = None
    min_clearance: float | None = None
    wheel_exit: float | None = None
    max_overhang_exit: float | None = None
    swept_area_outside_drivable: float | None = None
    max_articulation: float | None = None


@dataclass(frozen=True)
class PlanIterate:
    """One checked entry of ``iterates``: the positions [m] of an SQP iterate."""

    x: FloatArray
    y: FloatArray


@dataclass(frozen=True)
class PlanFile:
    """A plan file's content after :func:`check_plan`: what ``busplan verify`` and ``busplan report``
    read. ``source`` is the file (as given) that errors name."""

    source: str
    status: PlanStatus
    path: PlanPath
    message: str = ""
    scenario: str | None = None
    verdict: PlanVerdict | None = None
    iterates: tuple[PlanIterate, ...] = ()
    stop_index: int | None = None
    command: str | None = None


def read_plan(path: str | os.PathLike[str]) -> PlanFile:
    """The checked content of plan file ``path`` (module docstring); :class:`InputFileError` naming
    the file, the field and the problem otherwise (also for an unreadable file or invalid JSON)."""
    data = read_json(path, constants=True, object_pairs_hook=_object_pairs)  # NaN: check_plan names it
    duplicate = _duplicate_key(data)
    if duplicate is not None:
        where, key = duplicate
        raise InputFileError(
            f"{path}: {where + ': ' if where else ''}duplicate key {key!r} (JSON keeps only the last one)"
        )
    return check_plan(data, str(path))


def check_plan(data: object, source: str) -> PlanFile:
    """Check ``data`` (a parsed plan file, format busplan-plan/1) and return it typed; errors start
    with ``source``, the file's name. Duplicate keys are not seen here: :func:`read_plan` looks for
    them in the file's text."""
    if not isinstance(data, Mapping):
        raise InputFileError(f"{source}: a plan file holds a JSON object, got {_describe(data)}")
    fmt = data.get("format", _MISSING)
    if fmt != PLAN_FORMAT:
        raise _wrong(source, "format", repr(PLAN_FORMAT), fmt)
    path = _path(data.get("path", _MISSING), source)
    status = _status(data.get("status", _MISSING), source)
    _check_path_shape(path, status, source)
    verdict = _verdict(data.get("verdict"), source)
    return PlanFile(
        source=source,
        status=status,
        path=path,
        message=_optional_string(data, "message", source) or "",
        scenario=_optional_string(data, "scenario", source),
        verdict=verdict,
        iterates=_iterates(data.get("iterates", _MISSING), source),
        stop_index=_stop_index(data.get("stop"), len(path), source),
        command=_optional_string(data, "command", source),
    )


def as_plan(plan: PlanFile | Mapping[str, Any], source: str = "the plan file") -> PlanFile:
    """``plan`` itself when already checked, else :func:`check_plan` of it (errors name ``source``)."""
    return plan if isinstance(plan, PlanFile) else check_plan(plan, source)


def read_plan_poses(path: str | os.PathLike[str]) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The rear-axle poses (x, y [m], heading [rad]) of a plan file.

    Raises :class:`InputFileError` naming the file and field for anything :func:`read_plan` refuses,
    and for a plan without a path.
    """
    x, y, heading, _ = read_plan_path(path)
    return x, y, heading


def read_plan_path(
    path: str | os.PathLike[str],
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray | None]:
    """:func:`read_plan_poses` and the articulation angles [rad] of an articulated bus's plan
    (``path.articulation_angle``, None when the file has none), checked like the poses."""
    plan = read_plan(path)
    p = plan.path
    if len(p) == 0:
        raise InputFileError(
            f"{path}: path: empty (the plan has no path; its status is {plan.status.value!r})"
        )
    return p.x, p.y, p.heading, p.articulation_angle


def read_plan_stop(path: str | os.PathLike[str]) -> int | None:
    """The index of the stop pose in a plan file (``stop.index``), None when the file has no stop
    block; :class:`InputFileError` naming the field when it is not a pose index of the path."""
    return read_plan(path).stop_index


# ---------------------------------------------------------------------------------------- parts
class _Missing:
    """The value of a key the file does not have (JSON's null is None)."""


_MISSING = _Missing()


def _describe(v: object) -> str:
    """``v`` as the error messages show it, in JSON's words."""
    if isinstance(v, _Missing):
        return "nothing"
    if v is None:
        return "null"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return f"a string {json.dumps(v[:40] + ('…' if len(v) > 40 else ''), ensure_ascii=False)}"
    if isinstance(v, int):
        return str(v) if abs(v) < 10**20 else "an integer of more than 20 digits"
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, Mapping):
        return "an object"
    if isinstance(v, list):
        return "a list"
    return type(v).__name__


def _fail(source: str, where: str, problem: str) -> InputFileError:
    return InputFileError(f"{source}: {where}: {problem}")


def _wrong(source: str, where: str, expected: str, v: object) -> InputFileError:
    """``where: missing (expected …)`` or ``where: expected …, got …``."""
    if isinstance(v, _Missing):
        return _fail(source, where, f"missing (expected {expected})")
    return _fail(source, where, f"expected {expected}, got {_describe(v)}")


def _g(v: float) -> str:
    """1e7 as "1e7" (not "1e+07")."""
    return f"{v:g}".replace("e+0", "e").replace("e+", "e")


def _finite(v: object, where: str, source: str, bound: float | None = None) -> float:
    """``v`` as a finite float of magnitude at most ``bound``, else an error naming ``where``."""
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise _wrong(source, where, "a number", v)
    try:
        f = float(v)
    except OverflowError:  # an integer beyond any float
        f = math.inf
    if isinstance(v, int) and not math.isfinite(f):
        limit = f"at most {_g(bound)} in magnitude" if bound is not None else "beyond any float"
        raise _fail(source, where, f"{_describe(v)} is out of range ({limit})")
    if not math.isfinite(f):
        raise _fail(source, where, f"not a finite number ({f!r})")
    if bound is not None and abs(f) > bound:
        raise _fail(source, where, f"{_describe(v)} is out of range (at most {_g(bound)} in magnitude)")
    return f


def _numbers(v: object, where: str, source: str) -> FloatArray:
    """``v`` as an array of bounded finite floats (a JSON list of numbers), else an error naming
    ``where`` and, for a bad entry, its index."""
    if not isinstance(v, list):
        raise _wrong(source, where, "a list of numbers", v)
    return np.array(
        [_finite(e, f"{where}[{i}]", source, MAX_MAGNITUDE) for i, e in enumerate(v)], dtype=float
    )


def _path(p: object, source: str) -> PlanPath:
    """The arrays of ``path``: types and values, then their lengths, then the missing ones."""
    if not isinstance(p, Mapping):
        raise _wrong(source, "path", "an object of arrays", p)
    arrays = {k: _numbers(p[k], f"path.{k}", source) for k in (*PATH_KEYS, *ARTICULATED_KEYS) if k in p}
    lengths = {k: len(a) for k, a in arrays.items()}
    if len(set(lengths.values())) > 1:
        listed = ", ".join(f"{k} {n}" for k, n in lengths.items())
        raise _fail(source, "path", f"arrays of different lengths ({listed}); one entry per pose")
    for k in PATH_KEYS:
        if k not in arrays:
            raise _fail(source, f"path.{k}", "missing")
    return PlanPath(**arrays)


def _status(v: object, source: str) -> PlanStatus:
    known = ", ".join(repr(s.value) for s in PlanStatus)
    if isinstance(v, str) and v in {s.value for s in PlanStatus}:
        return PlanStatus(v)
    raise _wrong(source, "status", f"one of {known}", v)


def _check_path_shape(p: PlanPath, status: PlanStatus, source: str) -> None:
    """The rules between poses: a path (unless the status allows none) of ≥ 2 poses that moves,
    not absurdly long. The stations are not required to increase: a searched path's are its poses'
    projections onto the reference, which may step back where the path swings wide."""
    n = len(p)
    if n == 0:
        if status not in _PATHLESS:
            raise _fail(
                source,
                "path",
                f"empty, but a {status.value!r} plan has a path (only an infeasible or not_converged "
                "plan may have none)",
            )
        return
    if n < 2:
        raise _fail(source, "path", "a single pose; a path has at least 2")
    if np.all(p.x == p.x[0]) and np.all(p.y == p.y[0]):
        raise _fail(
            source, "path", f"all {n} poses are at one position ({p.x[0]:g}, {p.y[0]:g}); a path moves"
        )
    length = float(np.sum(np.hypot(np.diff(p.x), np.diff(p.y))))
    if length > MAX_PATH_LENGTH:
        raise _fail(
            source,
            "path",
            f"{length / 1000:.1f} km long, summed between its poses (at most {MAX_PATH_LENGTH / 1000:g} km)",
        )


def _verdict(v: object, source: str) -> PlanVerdict | None:
    if v is None:
        return None
    if not isinstance(v, Mapping):
        raise _fail(source, "verdict", f"expected an object or null, got {_describe(v)}")
    safe = v.get("safe", _MISSING)
    if not isinstance(safe, bool):
        raise _wrong(source, "verdict.safe", "true or false", safe)
    figures = {
        k: None if v.get(k) is None else _finite(v[k], f"verdict.{k}", source) for k in VERDICT_FIGURES
    }
    return PlanVerdict(safe=safe, **figures)


def _iterates(v: object, source: str) -> tuple[PlanIterate, ...]:
    if isinstance(v, _Missing):
        return ()
    if not isinstance(v, list):
        raise _fail(source, "iterates", f'expected a list of {{"x": [...], "y": [...]}}, got {_describe(v)}')
    out = []
    for k, it in enumerate(v):
        if not isinstance(it, Mapping):
            raise _fail(source, f"iterates[{k}]", f'expected {{"x": [...], "y": [...]}}, got {_describe(it)}')
        x = _numbers(it.get("x", _MISSING), f"iterates[{k}].x", source)
        y = _numbers(it.get("y", _MISSING), f"iterates[{k}].y", source)
        if len(x) != len(y):
            raise _fail(source, f"iterates[{k}]", f"x and y of different lengths ({len(x)}, {len(y)})")
        out.append(PlanIterate(x, y))
    return tuple(out)


def _stop_index(stop: object, n: int, source: str) -> int | None:
    if stop is None:
        return None
    if not isinstance(stop, Mapping):
        raise _fail(source, "stop", f"expected an object with the stop pose's index, got {_describe(stop)}")
    index = stop.get("index", _MISSING)
    if not isinstance(index, int) or isinstance(index, bool) or index < 0:
        raise _wrong(source, "stop.index", "the index of a pose, an integer ≥ 0", index)
    if index >= n:
        poses = f"the path has {n} poses, 0 to {n - 1}" if n else "the path has no poses"
        raise _fail(source, "stop.index", f"{_describe(index)} is not a pose of the path ({poses})")
    return index


def _optional_string(data: Mapping[str, Any], key: str, source: str) -> str | None:
    v = data.get(key)
    if v is None or isinstance(v, str):
        return v
    raise _fail(source, key, f"expected a string, got {_describe(v)}")


class _Object(dict[str, Any]):
    """A JSON object that remembers the keys its text repeats."""

    duplicates: tuple[str, ...] = ()


def _object_pairs(pairs: list[tuple[str, Any]]) -> _Object:
    obj = _Object(pairs)
    if len(obj) < len(pairs):
        seen: set[str] = set()
        repeated = []
        for k, _ in pairs:
            if k in seen:
                repeated.append(k)
            seen.add(k)
        obj.duplicates = tuple(repeated)
    return obj


def _duplicate_key(root: object) -> tuple[str, str] | None:
    """The first repeated key of a document parsed with :func:`_object_pairs`: (where, as ``path``
    or ``iterates[2]``, empty at the top; the key), else None. Only objects and lists are visited
    (the numbers of a path's arrays are not)."""
    stack: list[tuple[str, Any]] = [("", root)]
    while stack:
        where, node = stack.pop()
        if isinstance(node, _Object):
            if node.duplicates:
                return where, node.duplicates[0]
            stack.extend(
                (f"{where}.{k}" if where else k, v)
                for k, v in reversed(node.items())
                if isinstance(v, dict | list)
            )
        elif isinstance(node, list):
            stack.extend(
                (f"{where}[{i}]", v) for i, v in reversed(list(enumerate(node))) if isinstance(v, dict | list)
            )
    return None
