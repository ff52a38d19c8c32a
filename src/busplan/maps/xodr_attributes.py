"""Typed readers of OpenDRIVE attributes (docs/maps.md).

Every attribute busplan reads from an OpenDRIVE element goes through one of these readers. Each
returns the attribute's value or raises :class:`RecordError`. The error's message names where the
element is (``where``: its path below its road or junction, such as ``planView/geometry[0]``; the
loader puts the file and the road in front), the attribute, the text found and what was expected:
``planView/geometry[0]: attribute 'length' must be > 0, got '-60'``.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from typing import Any

from busplan.maps.errors import MapError

_INTEGER = re.compile(r"\s*[+-]?\d+\s*")


class RecordError(MapError):
    """An OpenDRIVE element that cannot be read. The message names the element's path, the
    attribute or record, and the problem."""


#: Largest magnitude of a number attribute (coordinates [m], headings [rad], polynomial
#: coefficients): 10⁹, beyond any map's local frame, so that sums and powers of them stay finite.
MAX_MAGNITUDE = 1e9
#: Largest magnitude of an integer attribute (ids, lane ids): what an OpenDRIVE writer produces fits
#: in 64 bits; a lane id is also a count of lanes from the centre, which some loops run through.
MAX_INTEGER = 2**63 - 1


def at(where: str, message: str) -> str:
    """``message`` with ``where`` and ``": "`` in front of it, or ``message`` alone when ``where``
    is empty (an attribute of the road element itself)."""
    return f"{where}: {message}" if where else message


def _raw(element: Any, key: str, where: str, required: bool) -> str | None:
    """The attribute's text. If it is absent: :class:`RecordError` when ``required``, else None."""
    raw = element.get(key)
    if raw is None and required:
        raise RecordError(at(where, f"attribute {key!r} is missing"))
    return None if raw is None else str(raw)


def number(
    element: Any,
    key: str,
    where: str = "",
    *,
    default: float | None = None,
    positive: bool = False,
    minimum: float | None = None,
    maximum: float | None = None,
) -> float:
    """``element``'s attribute ``key`` as a finite float, or ``default`` if it is absent and a
    default is given. The value is > 0 if ``positive`` is set and lies within [``minimum``,
    ``maximum``] for each bound that is given. Anything else raises :class:`RecordError` naming
    ``where``, the attribute, the text found and the requirement. A default is returned unchecked."""
    raw = _raw(element, key, where, default is None)
    if raw is None:
        assert default is not None
        return default
    try:
        value = float(raw)
    except ValueError:
        raise RecordError(at(where, f"attribute {key!r} must be a number, got {raw!r}")) from None
    if not math.isfinite(value):
        raise RecordError(at(where, f"attribute {key!r} must be finite, got {raw!r}"))
    if abs(value) > MAX_MAGNITUDE:
        too_large = f"attribute {key!r} must be at most {MAX_MAGNITUDE:g} in size, got {raw!r}"
        raise RecordError(at(where, too_large))
    rule = _broken_bound(value, positive, minimum, maximum)
    if rule:
        raise RecordError(at(where, f"attribute {key!r} must be {rule}, got {raw!r}"))
    return value


def _broken_bound(value: float, positive: bool, minimum: float | None, maximum: float | None) -> str:
    """The first bound ``value`` breaks, as text ("> 0", "≥ 0", "≤ 1e+07"), or "" if it keeps them."""
    if positive and value <= 0.0:
        return "> 0"
    if minimum is not None and value < minimum:
        return f"≥ {minimum:g}"
    if maximum is not None and value > maximum:
        return f"≤ {maximum:g}"
    return ""


def integer(element: Any, key: str, where: str = "", *, default: int | None = None) -> int:
    """``element``'s attribute ``key`` as an integer (optional sign, decimal digits), or ``default``
    if it is absent and a default is given; otherwise :class:`RecordError` naming ``where``, the
    attribute and the text found."""
    raw = _raw(element, key, where, default is None)
    if raw is None:
        assert default is not None
        return default
    if not _INTEGER.fullmatch(raw):
        raise RecordError(at(where, f"attribute {key!r} must be an integer, got {raw!r}"))
    value = int(raw)
    if abs(value) > MAX_INTEGER:
        too_large = f"attribute {key!r} must be at most {MAX_INTEGER:,} in size, got {raw!r}"
        raise RecordError(at(where, too_large))
    return value


def text(
    element: Any, key: str, where: str = "", *, default: str | None = None, choices: Sequence[str] = ()
) -> str:
    """``element``'s attribute ``key`` as text, or ``default`` if it is absent and a default is
    given. When ``choices`` are given the value must be one of them. Anything else raises
    :class:`RecordError` naming ``where``, the attribute, the text found and the choices."""
    raw = _raw(element, key, where, default is None)
    if raw is None:
        assert default is not None
        return default
    return _choose(raw, key, where, choices)


def optional_text(element: Any, key: str, where: str = "", *, choices: Sequence[str] = ()) -> str | None:
    """Like :func:`text`, but None when the attribute is absent."""
    raw = _raw(element, key, where, False)
    return None if raw is None else _choose(raw, key, where, choices)


def _choose(raw: str, key: str, where: str, choices: Sequence[str]) -> str:
    """``raw`` if ``choices`` is empty or contains it, else :class:`RecordError`."""
    if choices and raw not in choices:
        raise RecordError(at(where, f"attribute {key!r} must be one of {', '.join(choices)}, got {raw!r}"))
    return raw
