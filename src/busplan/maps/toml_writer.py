"""A small TOML writer for scenario documents (docs/scenario-format.md).

It writes the subset of TOML a scenario uses: strings, booleans, integers, finite floats, arrays of
those (nested, e.g. ``[[x, y], ...]`` point lists), tables, arrays of tables, and inline tables inside
arrays of tables. Floats are written with at most ``digits`` decimals (default 3: millimetres), and
point lists a few pairs per line, so that an imported scenario reads like a hand-written one.
``tomllib.loads(dumps(doc)) == doc`` holds up to that rounding.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from typing import Any

_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")
_ESCAPES = {'"': '\\"', "\\": "\\\\", "\b": "\\b", "\t": "\\t", "\n": "\\n", "\f": "\\f", "\r": "\\r"}


def toml_string(text: str) -> str:
    """A TOML basic string: quotes, backslashes and control characters escaped."""
    out = []
    for ch in text:
        if ch in _ESCAPES:
            out.append(_ESCAPES[ch])
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _key(key: str) -> str:
    return key if _BARE_KEY.match(key) else toml_string(key)


def _float(value: float, digits: int) -> str:
    if not math.isfinite(value):
        raise ValueError(f"TOML scenario files cannot hold {value!r}")
    text = f"{round(value, digits):.{digits}f}".rstrip("0")
    text = text + "0" if text.endswith(".") else text
    return "0.0" if text in ("-0.0", "-0") else text


def _value(value: Any, digits: int) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return _float(value, digits)
    if isinstance(value, str):
        return toml_string(value)
    if isinstance(value, Mapping):
        return "{ " + ", ".join(f"{_key(k)} = {_value(v, digits)}" for k, v in value.items()) + " }"
    if isinstance(value, Sequence):
        return "[" + ", ".join(_value(v, digits) for v in value) + "]"
    raise TypeError(f"cannot write a {type(value).__name__} to TOML")


def _is_points(value: Any) -> bool:
    return (
        isinstance(value, Sequence)
        and not isinstance(value, str)
        and len(value) > 4
        and all(isinstance(p, Sequence) and not isinstance(p, str) for p in value)
    )


def _assign(key: str, value: Any, digits: int, per_line: int) -> str:
    if _is_points(value):
        items = [_value(p, digits) for p in value]
        rows = [", ".join(items[i : i + per_line]) for i in range(0, len(items), per_line)]
        return f"{_key(key)} = [\n" + "".join(f"    {row},\n" for row in rows) + "]"
    return f"{_key(key)} = {_value(value, digits)}"


def _is_table_array(value: Any) -> bool:
    return (
        isinstance(value, Sequence)
        and not isinstance(value, str)
        and bool(value)
        and all(isinstance(v, Mapping) for v in value)
    )


def dumps(doc: Mapping[str, Any], *, digits: int = 3, per_line: int = 4, header: str = "") -> str:
    """The TOML text of ``doc``: top-level values first, then tables, then arrays of tables.

    header: comment lines put at the top (each prefixed with ``# ``). Nested tables inside arrays of
    tables are written inline; tables inside tables are not supported (a scenario has none).
    """
    lines = [f"# {line}".rstrip() for line in header.splitlines()]
    scalars = {k: v for k, v in doc.items() if not isinstance(v, Mapping) and not _is_table_array(v)}
    tables = {k: v for k, v in doc.items() if isinstance(v, Mapping)}
    arrays = {k: v for k, v in doc.items() if _is_table_array(v)}
    lines += [_assign(k, v, digits, per_line) for k, v in scalars.items()]
    for name, table in tables.items():
        if any(isinstance(v, Mapping) for v in table.values()):
            raise TypeError(f"table [{name}] holds a table; this writer supports one level")
        lines += ["", f"[{_key(name)}]"]
        lines += [_assign(k, v, digits, per_line) for k, v in table.items()]
    for name, items in arrays.items():
        for item in items:
            lines += ["", f"[[{_key(name)}]]"]
            lines += [_assign(k, v, digits, per_line) for k, v in item.items()]
    return "\n".join(lines).lstrip("\n") + "\n"
