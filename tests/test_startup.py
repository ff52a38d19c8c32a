"""Start-up: what each entry point imports, the compiled kernels' registry and cache, and the one
line said before compiling. Processes are real (``subprocess``); no timing is asserted (the start-up
times are measured by ``benchmarks/bench_cli.py``)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import busplan
from busplan.core.cubic_spline import CubicSpline
from busplan.core.kernels import ARGUMENT_TYPES, COMPILE_NOTICE, all_kernels, argument_types, kernels_cached

ROOT = Path(__file__).resolve().parent.parent
BUSPLAN = str(Path(sys.executable).parent / "busplan")
HEAVY = ("numpy", "scipy", "numba", "shapely", "matplotlib", "pydantic", "osqp")


def _loaded_after(code: str) -> set[str]:
    """The top-level modules of HEAVY imported by a fresh interpreter running ``code``."""
    probe = code + "\nimport json, sys\nprint(json.dumps(sorted(set(m.split('.')[0] for m in sys.modules))))"
    out = subprocess.run([sys.executable, "-c", probe], cwd=ROOT, capture_output=True, text=True, check=True)
    return set(json.loads(out.stdout.splitlines()[-1])) & set(HEAVY)


def _cli_code(*argv: str) -> str:
    """Python code that runs the busplan command line with ``argv`` in this interpreter."""
    return (
        f"import sys; sys.argv = ['busplan', *{list(argv)!r}]\nfrom busplan.cli.app import app\n"
        "try:\n    app()\nexcept SystemExit:\n    pass"
    )


def test_import_busplan_loads_no_numerical_library() -> None:
    """`import busplan` loads none of numpy, scipy, numba, shapely, matplotlib, pydantic, osqp."""
    assert _loaded_after("import busplan") == set()


def test_public_names_import_on_first_use_and_are_the_real_objects() -> None:
    """Every name in busplan.__all__ resolves, and to the object of its defining module; the
    functions named like submodules (plan, verify) stay functions after those modules load."""
    import importlib

    planner = importlib.import_module("busplan.planning.planner")
    verify = importlib.import_module("busplan.judge.verify")
    for name in busplan.__all__:
        assert getattr(busplan, name) is not None, name
    assert busplan.plan is planner.plan
    assert busplan.verify is verify.verify
    assert callable(busplan.plan) and callable(busplan.verify)
    with pytest.raises(AttributeError, match="no attribute 'nonexistent'"):
        _ = busplan.nonexistent  # type: ignore[attr-defined]


def test_help_loads_no_numerical_library() -> None:
    """`busplan --help` parses the command line without numpy or the planner."""
    assert _loaded_after(_cli_code("--help")) == set()


def test_check_loads_neither_numba_nor_scipy() -> None:
    """`busplan check` reads and validates a scenario without the compiled kernels or scipy."""
    loaded = _loaded_after(_cli_code("check", "examples/u_road.toml"))
    assert "numba" not in loaded and "scipy" not in loaded
    assert {"numpy", "shapely", "pydantic"} <= loaded


def test_cli_exit_status_and_output_survive_the_fast_exit(tmp_path: Path) -> None:
    """main() ends the process without the interpreter's teardown: the exit statuses (0, 2) and the
    output written before it are intact."""
    ok = subprocess.run([BUSPLAN, "check", "examples/u_road.toml"], cwd=ROOT, capture_output=True, text=True)
    assert ok.returncode == 0 and ok.stdout.rstrip().endswith("ok: the scenario is valid")
    bad = subprocess.run([BUSPLAN, "check", str(tmp_path / "none.toml")], capture_output=True, text=True)
    assert bad.returncode == 2 and "no such file" in bad.stderr and "Traceback" not in bad.stderr


def test_every_kernel_signature_names_known_types() -> None:
    """Each recorded kernel signature is written in ARGUMENT_TYPES names and parses to numba types."""
    kernels = all_kernels()
    assert len(kernels) > 30
    for k in kernels:
        for sig in k.signatures:
            assert all(name.strip() in ARGUMENT_TYPES for name in sig.split(",")), (k, sig)
            assert len(argument_types(sig)) == sig.count(",") + 1
    with pytest.raises(ValueError, match="unknown kernel argument type"):
        argument_types("F1, float128")


def test_kernels_are_cached_after_warm_up() -> None:
    """After warm_up() the on-disk cache holds every kernel signature (so a new process only loads)."""
    busplan.warm_up()
    assert kernels_cached()


def test_a_process_without_cached_kernels_says_so_once_then_plans(tmp_path: Path) -> None:
    """With an empty numba cache, `busplan plan` prints the one-line notice on stderr before
    compiling, then plans as usual; a second process finds the kernels cached and says nothing."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    probe = [sys.executable, "-c", "from busplan.core.kernels import kernels_cached; print(kernels_cached())"]
    assert (
        subprocess.run(probe, env=env, capture_output=True, text=True, check=True).stdout.strip() == "False"
    )
    cmd = [BUSPLAN, "plan", "examples/straight_stopped_vehicle.toml"]
    first = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True)
    assert first.returncode == 0, first.stderr
    assert first.stderr.splitlines()[0] == COMPILE_NOTICE
    assert first.stderr.count(COMPILE_NOTICE) == 1
    second = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True)
    assert second.returncode == 0 and COMPILE_NOTICE not in second.stderr
    assert first.stdout.splitlines()[0] == second.stdout.splitlines()[0]


@pytest.mark.parametrize("bc", ["natural", "not-a-knot", "clamped"])
def test_cubic_spline_matches_scipy_values_and_derivatives(bc: str) -> None:
    """busplan's cubic spline equals scipy.interpolate.CubicSpline with the same end conditions
    (values and derivatives 1–3, inside and outside the knots) to rounding."""
    from scipy.interpolate import CubicSpline as Reference

    rng = np.random.default_rng(7)
    for n in (4, 5, 9, 60):
        t = np.cumsum(rng.uniform(0.05, 4.0, n))
        y = rng.normal(size=(n, 2))
        if bc == "clamped":
            ends = (rng.normal(size=2), rng.normal(size=2))
            ref = Reference(t, y, bc_type=((1, ends[0]), (1, ends[1])))
            ours = CubicSpline.interpolate(t, y, "clamped", ends)
        else:
            ref = Reference(t, y, bc_type=bc)
            ours = CubicSpline.interpolate(t, y, bc)
        x = np.linspace(t[0] - 2.0, t[-1] + 2.0, 777)
        for nu in range(4):
            scale = max(1.0, float(np.abs(ref(x, nu)).max()))
            np.testing.assert_allclose(ours(x, nu), ref(x, nu), rtol=0, atol=1e-12 * scale)


def test_cubic_spline_rejects_bad_knots() -> None:
    """Too few knots, knots out of order and unknown end conditions are refused with a message."""
    with pytest.raises(ValueError, match="at least 4 knots"):
        CubicSpline.interpolate([0.0, 1.0, 2.0], np.zeros((3, 2)))
    with pytest.raises(ValueError, match="strictly increasing"):
        CubicSpline.interpolate([0.0, 1.0, 1.0, 2.0], np.zeros((4, 2)), "natural")
    with pytest.raises(ValueError, match="unknown end condition"):
        CubicSpline.interpolate([0.0, 1.0], np.zeros((2, 2)), "periodic")


def test_kernels_imported_by_other_modules_are_called_directly_once_bound() -> None:
    """After warm-up, a kernel that another busplan module imported by name (the active-set solver's
    compiled steps) is the numba dispatcher itself there, not the recording object that forwards."""
    from numba.core.registry import CPUDispatcher

    from busplan.qp import active_set, dual_steps

    busplan.warm_up()
    assert isinstance(active_set.row_l1, CPUDispatcher)
    assert active_set.row_l1 is dual_steps.row_l1
    assert active_set.dual_steps is dual_steps.dual_steps


def test_the_first_plan_after_warm_up_does_not_look_at_the_cache_again() -> None:
    """warm_up() loads every kernel, so the first plan of the process does not check numba's on-disk
    cache again (that check took ~50 ms of the first plan, and of its time limit)."""
    code = (
        "import busplan, busplan.core.kernels as k\n"
        "busplan.warm_up()\n"
        "def checked_again(): raise AssertionError('the kernel cache was checked again')\n"
        "k.kernels_cached = checked_again\n"
        "sc = busplan.load_scenario('examples/straight_stopped_vehicle.toml')\n"
        "print(busplan.plan(sc).status.value)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "solved"
