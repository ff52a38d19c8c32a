"""Reading plan files (format busplan-plan/1, docs/plan-format.md) back, with clear errors."""

from __future__ import annotations

import math
import os

import numpy as np
from numpy.typing import NDArray

from busplan.core.errors import InputFileError
from busplan.io.files import read_json
from busplan.planning.plan import PLAN_FORMAT

FloatArray = NDArray[np.float64]


def read_plan_poses(path: str | os.PathLike[str]) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The rear-axle poses (x, y [m], heading [rad]) of a plan file.

    Raises :class:`InputFileError` naming the file and field for a wrong format tag, missing or
    non-numeric fields, arrays of different lengths, an empty path, or non-finite numbers.
    """
    data = read_json(path)
    if not isinstance(data, dict):
        raise InputFileError(f"{path}: a plan file holds a JSON object, got {type(data).__name__}")
    fmt = data.get("format")
    if fmt != PLAN_FORMAT:
        raise InputFileError(f"{path}: format: expected {PLAN_FORMAT!r}, got {fmt!r}")
    p = data.get("path")
    if not isinstance(p, dict):
        raise InputFileError(f"{path}: path: missing or not an object")
    out = []
    for key in ("x", "y", "heading"):
        v = p.get(key)
        if not isinstance(v, list) or not all(
            isinstance(e, int | float) and not isinstance(e, bool) for e in v
        ):
            raise InputFileError(f"{path}: path.{key}: expected a list of numbers")
        bad = [i for i, e in enumerate(v) if not math.isfinite(e)]
        if bad:
            raise InputFileError(f"{path}: path.{key}[{bad[0]}]: not a finite number")
        out.append(np.asarray(v, dtype=float))
    if not (len(out[0]) == len(out[1]) == len(out[2])):
        raise InputFileError(
            f"{path}: path: x, y and heading have different lengths ({len(out[0])}, {len(out[1])}, "
            f"{len(out[2])})"
        )
    if len(out[0]) == 0:
        raise InputFileError(
            f"{path}: path: empty (the plan has no path; its status is {data.get('status')!r})"
        )
    return out[0], out[1], out[2]
