"""The spatial road-aligned bicycle model against independent truths: finite differences of the
nonlinear model, dense integration, circles in closed form and Cartesian bicycle integration."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from busplan.core import model
from busplan.core.geometry import ReferencePath


def circle_path(radius: float, angle: float, left: bool = True, n: int = 400) -> ReferencePath:
    th = np.linspace(0.0, angle, n)
    sign = 1.0 if left else -1.0
    return ReferencePath.from_points(np.c_[radius * np.sin(th), sign * radius * (1 - np.cos(th))])


def wavy_path() -> ReferencePath:
    x = np.linspace(0.0, 120.0, 241)
    return ReferencePath.from_points(np.c_[x, 6.0 * np.sin(x / 15.0)])


def test_jacobians_match_finite_differences_of_the_nonlinear_model() -> None:
    rng = np.random.default_rng(7)
    z = np.c_[rng.uniform(-1.5, 1.5, 50), rng.uniform(-0.4, 0.4, 50)]
    u = rng.uniform(-0.15, 0.15, 50)
    k = rng.uniform(-0.1, 0.1, 50)
    Ac, Bc = model.jacobians(z, u, k)
    h = 1e-6
    for j in range(2):
        dz = np.zeros(2)
        dz[j] = h
        fd = (model.derivative(z + dz, u, k) - model.derivative(z - dz, u, k)) / (2 * h)
        np.testing.assert_allclose(Ac[:, :, j], fd, rtol=1e-6, atol=1e-8)
    fd_u = (model.derivative(z, u + h, k) - model.derivative(z, u - h, k)) / (2 * h)
    np.testing.assert_allclose(Bc, fd_u, rtol=1e-6, atol=1e-8)


def test_euler_linearisation_matches_dense_integration_for_small_steps() -> None:
    """For Δs → 0 the Euler step A z̄ + B ū + G approaches the exact flow: error O(Δs²)."""
    k = 0.05
    z = np.array([0.4, 0.1])
    u = 0.08
    errors = []
    for step in (0.02, 0.01):
        A, B, G = model.linearize(z[None], np.array([u]), np.array([k]), step)
        euler = A[0] @ z + B[0] * u + G[0]
        exact = solve_ivp(lambda _s, zz: model.derivative(zz, u, k), (0, step), z, rtol=1e-12, atol=1e-14).y[
            :, -1
        ]
        errors.append(np.abs(euler - exact).max())
    assert errors[0] < 1e-4
    assert errors[1] < errors[0] / 3.5  # second order


def test_exact_discretisation_matches_dense_integration_and_its_jacobian() -> None:
    """The arc step map equals dense integration of the road-aligned ODE; A, B match finite
    differences; the affine form is exact at the linearisation point."""
    path = wavy_path()
    n = 40
    grid = model.StationGrid.build(path, 10.0, 0.5, n)
    rng = np.random.default_rng(3)
    z = np.c_[rng.uniform(-1.0, 1.0, n), rng.uniform(-0.2, 0.2, n)]
    u = rng.uniform(-0.1, 0.1, n)
    A, B, G, F = model.discretize(grid, z, u)
    for i in (0, 17, 39):
        s0 = grid.stations[i]
        sol = solve_ivp(
            lambda s, zz, i=i: model.derivative(zz, u[i], path.curvature(s)),
            (s0, s0 + 0.5),
            z[i],
            rtol=1e-12,
            atol=1e-13,
        )
        np.testing.assert_allclose(F[i], sol.y[:, -1], atol=1e-7)
    np.testing.assert_allclose(np.einsum("nij,nj->ni", A, z) + B * u[:, None] + G, F, atol=1e-12)
    h = 1e-6
    for j in range(2):
        dz = np.zeros(2)
        dz[j] = h
        Fp = model.discretize(grid, z + dz, u)[3]
        Fm = model.discretize(grid, z - dz, u)[3]
        np.testing.assert_allclose(A[:, :, j], (Fp - Fm) / (2 * h), atol=1e-6)
    Fp = model.discretize(grid, z, u + h)[3]
    Fm = model.discretize(grid, z, u - h)[3]
    np.testing.assert_allclose(B, (Fp - Fm) / (2 * h), atol=1e-6)
    # the continuous-time Jacobians integrate to the same A over the short step (first order)
    Ac, _ = model.jacobians(z, u, path.curvature(grid.stations[:-1]))
    np.testing.assert_allclose(A, np.eye(2) + 0.5 * Ac, atol=0.03)


@pytest.mark.parametrize("left", [True, False])
@pytest.mark.parametrize("radius", [8.0, 25.0])
def test_constant_curvature_on_a_circular_road_reproduces_the_circle(radius: float, left: bool) -> None:
    """Rear axle on the lane centre with u = κ_r: e_y and e_ψ stay 0 and the poses lie on the circle."""
    path = circle_path(radius, np.pi, left)
    n = int((path.length - 1.0) / 0.5)
    grid = model.StationGrid.build(path, 0.0, 0.5, n)
    sign = 1.0 if left else -1.0
    ro = model.rollout(grid, [0.0, 0.0], np.full(n, sign / radius))
    centre = np.array([0.0, sign * radius])
    r = np.hypot(ro.x - centre[0], ro.y - centre[1])
    np.testing.assert_allclose(r, radius, atol=2e-4)  # the spline fit of the circle, not the model
    assert np.abs(ro.e_y).max() < 2e-4
    # an offset start on the circle: a rear axle at e_y = 1 with u = 1/(R − 1) stays at e_y = 1
    ro2 = model.rollout(grid, [sign * 1.0, 0.0], np.full(n, sign / (radius - 1.0)))
    np.testing.assert_allclose(ro2.e_y, sign * 1.0, atol=5e-4)


def test_rollout_agrees_with_cartesian_bicycle_integration() -> None:
    """x' = cos θ, y' = sin θ, θ' = u over the vehicle's own path length (u piecewise constant,
    switching at the rollout's station crossings), integrated densely with solve_ivp: the rollout
    must agree to 1e-6 m per 100 m, and each rolled-out pose must lie on its station's normal."""
    path = wavy_path()
    n = int(100.0 / 0.5)
    grid = model.StationGrid.build(path, 0.0, 0.5, n)
    i = np.arange(n)
    u = path.curvature(grid.stations[:-1]) + 0.01 * np.sin(i / 9.0)
    ro = model.rollout(grid, [0.3, 0.02], u)

    def bicycle(sig: float, q: np.ndarray) -> list[float]:
        k = int(np.clip(np.searchsorted(ro.distance, sig, side="right") - 1, 0, n - 1))
        return [np.cos(q[2]), np.sin(q[2]), u[k]]

    sol = solve_ivp(
        bicycle,
        (0.0, ro.distance[-1]),
        [ro.x[0], ro.y[0], ro.heading[0]],
        t_eval=ro.distance,
        rtol=1e-12,
        atol=1e-12,
        max_step=0.05,
    )
    worst = float(np.hypot(sol.y[0] - ro.x, sol.y[1] - ro.y).max())
    s_back, _ = path.to_road(np.c_[ro.x, ro.y], grid.stations)
    np.testing.assert_allclose(s_back, grid.stations, atol=1e-9)
    assert worst < 1e-6
    # the poses from the grid's stored γ, t, ψ are the path's own conversion of the road states
    x, y, th = model.pose_from_road(path, grid.stations, ro.e_y, ro.e_psi)
    np.testing.assert_allclose(np.c_[ro.x, ro.y, ro.heading], np.c_[x, y, th], rtol=0, atol=1e-12)


def test_pose_conversions_are_inverse() -> None:
    path = wavy_path()
    s = np.linspace(5, 100, 30)
    ey = np.linspace(-2, 2, 30)
    ep = np.linspace(-0.3, 0.3, 30)
    x, y, th = model.pose_from_road(path, s, ey, ep)
    s2, ey2, ep2 = model.road_from_pose(path, x, y, th, s_hint=s)
    np.testing.assert_allclose(s2, s, atol=1e-9)
    np.testing.assert_allclose(ey2, ey, atol=1e-9)
    np.testing.assert_allclose(ep2, ep, atol=1e-12)
    pts = model.body_to_cartesian(x, y, th, np.array([0.0, 6.0]), np.array([0.0, 1.0]))
    np.testing.assert_allclose(pts[:, 0, 0], x)
    np.testing.assert_allclose(np.hypot(pts[:, 1, 0] - x, pts[:, 1, 1] - y), np.hypot(6.0, 1.0))


def test_rollout_that_leaves_the_frame_raises_model_error() -> None:
    path = circle_path(10.0, np.pi / 2)
    grid = model.StationGrid.build(path, 0.0, 0.5, 20)
    with pytest.raises(model.ModelError):
        model.rollout(grid, [0.0, 0.0], np.full(20, -0.18))  # hard right in a left curve: e_psi → −π/2
    with pytest.raises(model.ModelError):
        model.rollout(grid, [9.9, 0.0], np.zeros(20))  # at the centre of curvature: 1 − κ e_y ≈ 0
