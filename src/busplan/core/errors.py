"""The exception hierarchy of busplan.

Every error a user can cause is a :class:`BusplanError`. Each subclass also inherits the builtin
exception it refines (``ValueError``, ``OSError``), so callers that only know the builtins still catch
it. Messages carry the evidence: which file, which field, which value, and what was expected.

Planning *outcomes* (infeasible, not converged, unsafe) are not exceptions: they are statuses of a
:class:`busplan.Plan`.
"""

from __future__ import annotations


class BusplanError(Exception):
    """Root of every error busplan raises on purpose."""


class GeometryError(BusplanError, ValueError):
    """A reference path cannot be built or evaluated (too few points, NaN, a cusp, a zig-zag)."""


class VehicleError(BusplanError, ValueError):
    """Bus dimensions or limits are invalid, or a preset name is unknown."""


class SettingsError(BusplanError, ValueError):
    """A planner setting is out of range or unknown."""


class ScenarioError(BusplanError, ValueError):
    """A scenario file is invalid. The message names the file, the field path and the problem."""

    def __init__(self, message: str, *, file: str | None = None, field: str | None = None) -> None:
        self.file = file
        self.field = field
        parts = []
        if file:
            parts.append(str(file))
        if field:
            parts.append(field)
        prefix = ": ".join(parts)
        super().__init__(f"{prefix}: {message}" if prefix else message)
        self.reason = message


class InputFileError(BusplanError, OSError):
    """An input or output path is missing, unreadable, a directory, or not writable."""


class TimeLimitError(BusplanError, TimeoutError):
    """A computation given a deadline (``time.perf_counter()`` value) passed it before finishing.

    Raised inside busplan by work that checks a deadline (corridor construction); the planner turns
    it into a ``not_converged`` plan, so it does not reach a caller of :func:`busplan.plan`."""
