"""busplan: path planning for autonomous city buses in tight urban streets.

The method of Oliveira et al., "Path Planning for Autonomous Bus Driving in Urban Environments"
(ITSC 2019): a space-based kinematic bicycle model in the road-aligned frame, the arc-circle
approximation of the distorted body, obstacle / sweepable / drivable labelling, and SQP (dual active-set QPs),
with every returned path checked again in the Cartesian frame.

    >>> import busplan
    >>> scenario = busplan.load_scenario("examples/tight_passage.toml")
    >>> plan = busplan.plan(scenario)
    >>> plan.status, plan.verdict.min_clearance
"""

import sys
import types
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the names below, for type checkers; at run time each is imported on first use
    from busplan.errors import (
        BusplanError,
        GeometryError,
        InputFileError,
        ScenarioError,
        SettingsError,
        VehicleError,
    )
    from busplan.geometry import ReferencePath
    from busplan.online import OnlinePlanner, OnlineSettings
    from busplan.plan import Plan, PlanStatus
    from busplan.planner import plan, warm_up
    from busplan.scenario import Label, Region, Scenario, StartState, load_scenario
    from busplan.settings import PlannerSettings
    from busplan.vehicle import PRESETS, Bus
    from busplan.verify import Verdict, verify

#: Where each public name lives. ``import busplan`` loads none of these modules (numpy, scipy and
#: the compiled kernels cost ~1 s to import); ``busplan.plan`` and the others import theirs when
#: first read (PEP 562), so the command line starts at once and a program pays only for what it uses.
_PUBLIC = {
    **dict.fromkeys(
        ("BusplanError", "GeometryError", "InputFileError", "ScenarioError", "SettingsError", "VehicleError"),
        "busplan.errors",
    ),
    "ReferencePath": "busplan.geometry",
    "OnlinePlanner": "busplan.online",
    "OnlineSettings": "busplan.online",
    "Plan": "busplan.plan",
    "PlanStatus": "busplan.plan",
    "plan": "busplan.planner",
    "warm_up": "busplan.planner",
    **dict.fromkeys(("Label", "Region", "Scenario", "StartState", "load_scenario"), "busplan.scenario"),
    "PlannerSettings": "busplan.settings",
    "PRESETS": "busplan.vehicle",
    "Bus": "busplan.vehicle",
    "Verdict": "busplan.verify",
    "verify": "busplan.verify",
}


def __getattr__(name: str) -> Any:
    """The public name ``name``, imported from its module on first use and then kept here."""
    module = _PUBLIC.get(name)
    if module is None:
        raise AttributeError(f"module 'busplan' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted([*globals(), *_PUBLIC])


class _Package(types.ModuleType):
    """The ``busplan`` package object. Two public functions share their names with submodules
    (``busplan.plan``: the function, not ``plan.py``; ``busplan.verify``: the function, not
    ``verify.py``); importing such a submodule must not rebind the package attribute to the module,
    which the import system would otherwise do."""

    def __setattr__(self, name: str, value: Any) -> None:
        if name in _PUBLIC and isinstance(value, types.ModuleType):
            return
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package


__all__ = [
    "PRESETS",
    "Bus",
    "BusplanError",
    "GeometryError",
    "InputFileError",
    "Label",
    "OnlinePlanner",
    "OnlineSettings",
    "Plan",
    "PlanStatus",
    "PlannerSettings",
    "ReferencePath",
    "Region",
    "Scenario",
    "ScenarioError",
    "SettingsError",
    "StartState",
    "VehicleError",
    "Verdict",
    "load_scenario",
    "plan",
    "verify",
    "warm_up",
]
__version__ = "0.1.0"
