"""Planner settings: one frozen dataclass, every field documented with its unit and default."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Any

from busplan.core.errors import SettingsError


@dataclass(frozen=True)
class PlannerSettings:
    """Settings of :func:`busplan.plan`.

    step: arc-length step Δs between stations [m] (default 0.5).
    edge_points: K, points along each side edge of the body, corners included (default 11, one every
        1.2 m on a 12 m bus; between points the planner adds the exact sagitta of the straight edge in
        the road-aligned frame, so nothing is lost by a coarser K).
    wheelbase_points: M, points along each side of the wheelbase part (default 5).
    face_points: interior points on each of the front and rear faces, 0 to switch off (default 1).
    w_center: weight of J_center = Σ e_y² Δs [1/m³] (default 1).
    w_smooth: weight of J_smooth = Σ (u_i − u_{i−1})²/Δs [m] (default 200).
    w_overhang: weight of J_overhang = Σ σ² Δs [1/m³] (default 20).
    tol_lateral: SQP stops when max |e_y − ē_y| ≤ tol_lateral [m] (default 0.01) ...
    tol_heading: ... and max |e_ψ − ē_ψ| ≤ tol_heading [rad] (default 0.001); where the changes
        shrink slowly (ratio 0.5 < ρ < 0.95 per iteration) the estimated distance still to go,
        d·ρ/(1 − ρ), must be within these instead of the last change d. The SQP also requires an
        undamped step and a trust region that does not bind (max |e_y − ē_y| < half its radius).
    max_iterations: SQP iteration limit (default 20).
    time_limit: wall-clock limit of one plan [s], or None (default None). When it is reached the
        plan returns ``not_converged`` with its last iterate, unverified (also when the SQP converged
        but the Cartesian judge could not finish in time: a plan is never solved without the judge).
        It is checked during corridor construction (between stages and every ~25 m of stations),
        before every QP, inside the active-set QP solver, and between the judge's stages; the
        labelled-space unions before the corridors are not interruptible. For real-time use
        build the corridors once (``build_corridors``) and pass them to every plan.
    wheelbase_constraint: keep the wheelbase points inside the drivable corridor (default True).
    overhang_cost: penalise the corners outside the drivable corridor (default True).
    sweepable_is_obstacle: count sweepable space as obstacle: the binary labelling (default False).
    body_model: how the body is represented (busplan.planning.distortion.BODY_MODELS): "projection"
        (default: the gradient of the exact projection of each point,
        busplan.planning.distortion.ExactProjection), "exact" (the exact partials of the fixed-ŝ
        offset in closed form, busplan.planning.distortion.ExactLine), "arc-circle" (the paper's
        approximation of the fixed-ŝ partials; its reproduction uses it), "finite-difference" (the
        fixed-ŝ partials numerically), "lima2017", "rigid-frenet", "circles", "half-width"; the last
        four use the body corridor only (no wheelbase or overhang rows). The first four use the
        exact constant term. "projection" converges to the optimum of the exact point constraints,
        faster than linearly; the three fixed-ŝ models converge linearly, to a nearby point where
        the bus is turned against the road ("exact" needs fewer SQP iterations than "arc-circle"
        where the curvature changes along the bus). "lima2017" uses straight part edges through
        the exact corners, and "rigid-frenet", "circles" and "half-width" rigid offsets that ignore
        the distortion of the road-aligned frame, so their converged paths can differ on curves.
        The articulated bus takes "projection" or "exact".
    qp_solver: "active-set" (default: an exact dual active-set method, busplan.qp.active_set, which
        gives its own checked Farkas certificate for an infeasible QP; OSQP only where that method
        neither solves a QP, proves it infeasible nor reaches the time limit) or "osqp" (OSQP alone:
        one workspace per plan updated in place).
    clearance_margin: distance kept from obstacle space by every body point [m] (default 0.01).
    wheel_margin: distance kept inside the drivable corridor by the wheelbase points [m] (default 0.005).
    corridor_spacing: station spacing of the corridor grid [m] (default 0.1).
    lateral_range: how far the corridors look to each side of the reference [m] (default 12).
    osqp_eps: OSQP absolute and relative tolerance (default 1e-5).
    osqp_max_iter: OSQP iteration limit per QP (default 10000); the active-set method takes at most
        min(osqp_max_iter, 4000) steps per attempt.
    judge_spacing: pose spacing of the Cartesian judge [m] (default 0.1).
    judge_report: the judge also measures the verdict's report figures, max_overhang_exit and
        swept_area_outside_drivable (default True); off, they are None (null in plan files) and the
        judge skips their construction, with the same safety verdict (busplan.OnlinePlanner's
        replans: OnlineSettings.judge_report).
    global_step: when the SQP along the reference finds no safe path (infeasible, unsafe, or not
        converged within its iterations), plan along a guide line found by dynamic programming over
        lateral offsets (busplan.planning.guide), then, if that fails too, run the bounded path
        search (busplan.planning.search); only full plans (from the start to the end of the
        reference, no held curvature) take it (default True).
    guide_spacing: station spacing Δ of the guide's lattice [m] (default 3).
    guide_offset_step: offset spacing δ of the guide's lattice [m] (default 0.1).
    guide_reach: the guide's lattice spans ±guide_reach around the reference [m] (default 6).
    search_budget: a cap on the wall time of the bounded path search [s] (default 10; 0 switches the
        search off). Its rounds (beams of 150 to 2,400 states) bound it; the cap,
        and the time limit, stop it earlier only on a slow machine or a long road (its times are in
        docs/reliability.md).
    """

    step: float = 0.5
    edge_points: int = 11
    wheelbase_points: int = 5
    face_points: int = 1
    w_center: float = 1.0
    w_smooth: float = 200.0
    w_overhang: float = 20.0
    tol_lateral: float = 0.01
    tol_heading: float = 0.001
    max_iterations: int = 20
    time_limit: float | None = None
    wheelbase_constraint: bool = True
    overhang_cost: bool = True
    sweepable_is_obstacle: bool = False
    body_model: str = "projection"
    qp_solver: str = "active-set"
    clearance_margin: float = 0.01
    wheel_margin: float = 0.005
    corridor_spacing: float = 0.1
    lateral_range: float = 12.0
    osqp_eps: float = 1e-5
    osqp_max_iter: int = 10000
    judge_spacing: float = 0.1
    judge_report: bool = True
    global_step: bool = True
    guide_spacing: float = 3.0
    guide_offset_step: float = 0.1
    guide_reach: float = 6.0
    search_budget: float = 10.0

    def __post_init__(self) -> None:
        """Check every field (the first invalid one raises :class:`SettingsError`): numbers, counts
        and limits, switches, then the choices of QP solver and body model."""
        _check_numbers(self)
        _check_counts_and_limits(self)
        _check_ranges(self)
        _check_switches(self)
        _check_choices(self)

    def with_overrides(self, overrides: dict[str, Any], *, source: str = "planner") -> PlannerSettings:
        """A copy with fields replaced; string values (from ``--set key=value``) are parsed by the
        field's type. Unknown names are errors naming ``source``."""
        known = {f.name: f for f in fields(self)}
        values: dict[str, Any] = {}
        for key, raw in overrides.items():
            if key not in known:
                raise SettingsError(
                    f"{source}: unknown planner setting {key!r}; known settings: {', '.join(sorted(known))}"
                )
            values[key] = _parse(key, raw, getattr(self, key), source) if isinstance(raw, str) else raw
            current, new = getattr(self, key), values[key]
            if isinstance(current, float) and isinstance(new, int) and not isinstance(new, bool):
                values[key] = float(new)
        try:
            return replace(self, **values)
        except SettingsError as exc:
            raise SettingsError(f"{source}: {exc}") from None


# ---------------------------------------------------------------------- checks of the fields
#: Most body points of one kind per side or face (the rows grow with them; 11 is the default).
MAX_POINTS = 200
#: Most planning stations, corridor stations and judged poses along one plan: with them, arrays of
#: a few GB (a 2 km plan at the defaults holds 4,000 stations, 20,000 corridor stations and poses).
MAX_STATIONS, MAX_CORRIDOR_STATIONS, MAX_POSES = 100_000, 2_000_000, 2_000_000


#: The range [lo, hi] of each numeric setting (unit): far wider than any use, and narrow enough that
#: the planner's arrays and arithmetic stay finite (1e308 smoothing weights broke OSQP, 1e-320
#: spacings overflowed the guide's grid, a 1 mm guide offset step asked for 2.7 GiB).
RANGES: dict[str, tuple[float, float, str]] = {
    "step": (1e-3, 10.0, "m"),
    "tol_lateral": (1e-9, 10.0, "m"),
    "tol_heading": (1e-9, math.pi, "rad"),
    "corridor_spacing": (1e-3, 10.0, "m"),
    "lateral_range": (1e-3, 1000.0, "m"),
    "osqp_eps": (1e-15, 1.0, ""),
    "judge_spacing": (1e-3, 10.0, "m"),
    "guide_spacing": (0.1, 100.0, "m"),
    "guide_offset_step": (0.01, 10.0, "m"),
    "guide_reach": (1e-3, 1000.0, "m"),
    "w_center": (0.0, 1e9, ""),
    "w_smooth": (0.0, 1e9, ""),
    "w_overhang": (0.0, 1e9, ""),
    "clearance_margin": (0.0, 10.0, "m"),
    "wheel_margin": (0.0, 10.0, "m"),
    "search_budget": (0.0, 86_400.0, "s"),
    "time_limit": (0.0, 86_400.0, "s"),
    "max_iterations": (1, 100_000, ""),
    "osqp_max_iter": (1, 100_000_000, ""),
}


def _check_ranges(settings: PlannerSettings) -> None:
    """Every numeric setting lies in its :data:`RANGES` (after the type checks above)."""
    for name, (lo, hi, unit) in RANGES.items():
        v = getattr(settings, name)
        if v is not None and not lo <= v <= hi:
            raise SettingsError(
                f"planner setting {name} must be from {lo:g} to {hi:g}{' ' + unit if unit else ''}, got {v!r}"
            )


def check_sizes(settings: PlannerSettings, length: float) -> None:
    """Raise :class:`SettingsError` when a spacing of ``settings`` cuts a road of ``length`` [m] into
    more pieces than a plan may hold: step into :data:`MAX_STATIONS` stations, corridor_spacing into
    :data:`MAX_CORRIDOR_STATIONS`, judge_spacing into :data:`MAX_POSES` poses."""
    for name, most in (
        ("step", MAX_STATIONS),
        ("corridor_spacing", MAX_CORRIDOR_STATIONS),
        ("judge_spacing", MAX_POSES),
    ):
        v = getattr(settings, name)
        if length / v > most:
            raise SettingsError(
                f"planner setting {name} = {v:g} m cuts the {length:.1f} m reference into "
                f"{length / v:.3g} pieces, more than the {most:,} a plan may hold; choose a larger {name}"
            )


def _positive(settings: PlannerSettings, name: str) -> None:
    """Field ``name`` is a finite number > 0 (not a bool)."""
    v = getattr(settings, name)
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v <= 0:
        raise SettingsError(f"planner setting {name} must be a positive number, got {v!r}")


def _non_negative(settings: PlannerSettings, name: str) -> None:
    """Field ``name`` is a finite number ≥ 0 (not a bool)."""
    v = getattr(settings, name)
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v < 0:
        raise SettingsError(f"planner setting {name} must be a number ≥ 0, got {v!r}")


def _check_numbers(settings: PlannerSettings) -> None:
    """The step, tolerances and spacings [m, rad] and OSQP's eps are positive; the weights and the
    margins [m] are ≥ 0."""
    for name in ("step", "tol_lateral", "tol_heading", "corridor_spacing", "lateral_range"):
        _positive(settings, name)
    for name in ("osqp_eps", "judge_spacing", "guide_spacing", "guide_offset_step", "guide_reach"):
        _positive(settings, name)
    for name in ("w_center", "w_smooth", "w_overhang", "clearance_margin", "wheel_margin", "search_budget"):
        _non_negative(settings, name)


def _check_counts_and_limits(settings: PlannerSettings) -> None:
    """Point counts are integers ≥ 2 (edge and wheelbase points) or ≥ 0 (face points), at most
    :data:`MAX_POINTS`; iteration limits are integers ≥ 1; time_limit, if set, is positive [s]."""
    for name, least in (("edge_points", 2), ("wheelbase_points", 2), ("face_points", 0)):
        v = getattr(settings, name)
        if isinstance(v, bool) or not isinstance(v, int) or not least <= v <= MAX_POINTS:
            raise SettingsError(
                f"planner setting {name} must be an integer from {least} to {MAX_POINTS}, got {v!r}"
            )
    for name in ("max_iterations", "osqp_max_iter"):
        v = getattr(settings, name)
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise SettingsError(f"planner setting {name} must be an integer ≥ 1, got {v!r}")
    if settings.time_limit is not None:
        _positive(settings, "time_limit")


def _check_switches(settings: PlannerSettings) -> None:
    """The on/off settings are bools."""
    for name in (
        "wheelbase_constraint",
        "overhang_cost",
        "sweepable_is_obstacle",
        "judge_report",
        "global_step",
    ):
        if not isinstance(getattr(settings, name), bool):
            raise SettingsError(
                f"planner setting {name} must be true or false, got {getattr(settings, name)!r}"
            )


def _check_choices(settings: PlannerSettings) -> None:
    """qp_solver is "active-set" or "osqp"; body_model is one of
    :data:`busplan.planning.distortion.BODY_MODELS`."""
    from busplan.planning.distortion import BODY_MODELS

    if settings.qp_solver not in ("active-set", "osqp"):
        raise SettingsError(
            f"planner setting qp_solver must be 'active-set' or 'osqp', got {settings.qp_solver!r}"
        )

    if settings.body_model not in BODY_MODELS:
        raise SettingsError(
            f"planner setting body_model must be one of {', '.join(BODY_MODELS)}, got {settings.body_model!r}"
        )


def _parse(key: str, raw: str, current: Any, source: str) -> Any:
    text = raw.strip()
    if key == "time_limit" and text.lower() in ("none", "null", ""):
        return None
    try:
        if isinstance(current, bool):
            if text.lower() in ("true", "1", "yes", "on"):
                return True
            if text.lower() in ("false", "0", "no", "off"):
                return False
            raise ValueError(text)
        if isinstance(current, int):
            return int(text)
        if isinstance(current, float) or current is None:
            return float(text)
    except ValueError:
        kind = type(current).__name__ if current is not None else "float"
        raise SettingsError(f"{source}: planner setting {key} expects a {kind}, got {raw!r}") from None
    return text
