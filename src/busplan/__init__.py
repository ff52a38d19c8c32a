"""busplan: path planning for autonomous city buses in tight urban streets.

The method of Oliveira et al., "Path Planning for Autonomous Bus Driving in Urban Environments"
(ITSC 2019): a space-based kinematic bicycle model in the road-aligned frame, the arc-circle
approximation of the distorted body, obstacle / sweepable / drivable labelling, and SQP with OSQP,
with every returned path checked again in the Cartesian frame.

    >>> import busplan
    >>> scenario = busplan.load_scenario("examples/tight_passage.toml")
    >>> plan = busplan.plan(scenario)
    >>> plan.status, plan.verdict.min_clearance
"""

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
