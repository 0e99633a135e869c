"""A plain reference of the sphere-world planners: the formulas translated one by one to numpy.

Each formula is one function on numpy arrays, with no caching, no coal and no Pinocchio; the
CLF-CBF step builds and solves a fresh OSQP problem every time. The benchmark runs it beside
armplan and checks that both give the same paths.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import osqp
import scipy.sparse as sp
from numpy.typing import NDArray

Array = NDArray[np.float64]


def sphere_distance(x: Array, center: Array, radius: float) -> float:
    """Signed distance to a filled (r > 0) or hollow (r < 0) sphere."""
    norm = float(np.linalg.norm(x - center))
    return norm - radius if radius > 0 else -radius - norm


def sphere_distance_gradient(x: Array, center: Array, radius: float) -> Array:
    """Gradient of the signed distance (zero at the center)."""
    offset = x - center
    norm = float(np.linalg.norm(offset))
    if norm == 0.0:
        return np.zeros_like(x)
    return offset / norm if radius > 0 else -offset / norm


def attractive(x: Array, goal: Array, p: int) -> float:
    """``||x - x_goal||^p``."""
    return float(np.linalg.norm(x - goal) ** p)


def attractive_gradient(x: Array, goal: Array, p: int) -> Array:
    """``p ||x - x_goal||^(p-2) (x - x_goal)``, zero at the goal."""
    norm = float(np.linalg.norm(x - goal))
    if norm == 0.0:
        return np.zeros_like(x)
    return p * norm ** (p - 2) * (x - goal)


def repulsive(x: Array, sphere: dict[str, Any]) -> float:
    """``½ (1/d - 1/d_influence)²`` inside the influence region, NaN in collision."""
    d = sphere_distance(x, sphere["center"], sphere["radius"])
    if d <= 0:
        return float("nan")
    if d >= sphere["influence"]:
        return 0.0
    return float(0.5 * (1.0 / d - 1.0 / sphere["influence"]) ** 2)


def repulsive_gradient(x: Array, sphere: dict[str, Any]) -> Array:
    """``-(1/d - 1/d_influence) (1/d²) ∇d``."""
    d = sphere_distance(x, sphere["center"], sphere["radius"])
    if d <= 0:
        return np.full_like(x, np.nan)
    if d >= sphere["influence"]:
        return np.zeros_like(x)
    grad_d = sphere_distance_gradient(x, sphere["center"], sphere["radius"])
    gradient: Array = -(1.0 / d - 1.0 / sphere["influence"]) * (1.0 / d**2) * grad_d
    return gradient


def total(x: Array, world: list[dict[str, Any]], goal: Array, alpha: float, p: int) -> float:
    """``U_attr + α Σ U_rep``."""
    return attractive(x, goal, p) + alpha * sum(repulsive(x, s) for s in world)


def total_gradient(
    x: Array, world: list[dict[str, Any]], goal: Array, alpha: float, p: int
) -> Array:
    """``∇U_attr + α Σ ∇U_rep``."""
    grad = attractive_gradient(x, goal, p)
    for s in world:
        grad = grad + alpha * repulsive_gradient(x, s)
    return grad


def two_link_position(theta: Array) -> Array:
    """``R(θ1+θ2)·(5, 0) + R(θ1)·(5, 0)``."""
    t1, t12 = theta[0], theta[0] + theta[1]
    return np.array([5 * np.cos(t12) + 5 * np.cos(t1), 5 * np.sin(t12) + 5 * np.sin(t1)])


def two_link_jacobian(theta: Array) -> Array:
    """The two-link arm's analytic Jacobian."""
    t1, t12 = theta[0], theta[0] + theta[1]
    return np.array(
        [
            [-5 * np.sin(t12) - 5 * np.sin(t1), -5 * np.sin(t12)],
            [5 * np.cos(t12) + 5 * np.cos(t1), 5 * np.cos(t12)],
        ]
    )


def gradient_plan(
    start: Array,
    world: list[dict[str, Any]],
    goal: Array,
    alpha: float,
    p: int,
    epsilon: float,
    nb_steps: int,
    tol: float,
    arm: bool,
) -> Array:
    """The gradient planner's loop; returns the path of configurations."""
    x = np.array(start, dtype=float)
    path = [x]
    for _ in range(nb_steps - 1):
        if arm:
            grad = two_link_jacobian(x).T @ total_gradient(
                two_link_position(x), world, goal, alpha, p
            )
        else:
            grad = total_gradient(x, world, goal, alpha, p)
        control = -grad
        if np.linalg.norm(control) < tol:
            break
        x = x + epsilon * control
        path.append(x)
    return np.array(path)


def clfcbf_control(
    x: Array, world: list[dict[str, Any]], goal: Array, m: float, c_v: float, c_h: float
) -> Array:
    """One CLF-CBF step for the point robot, with a fresh OSQP problem."""
    u_attr = attractive(x, goal, 2)
    g = attractive_gradient(x, goal, 2)
    rows = [np.concatenate([g, [-1.0]])]
    lower = [-np.inf]
    upper = [-c_v * u_attr]
    for s in world:
        rows.append(np.concatenate([sphere_distance_gradient(x, s["center"], s["radius"]), [0.0]]))
        lower.append(-c_h * sphere_distance(x, s["center"], s["radius"]))
        upper.append(np.inf)
    P = sp.csc_matrix(np.diag([2.0] * x.size + [2.0 * m]))
    solver = osqp.OSQP()
    solver.setup(
        P,
        np.zeros(x.size + 1),
        sp.csc_matrix(np.array(rows)),
        np.array(lower),
        np.array(upper),
        verbose=False,
        eps_abs=1e-9,
        eps_rel=1e-9,
        polishing=True,
    )
    res = solver.solve()
    return np.asarray(res.x[: x.size])


def clfcbf_plan(
    start: Array,
    world: list[dict[str, Any]],
    goal: Array,
    m: float,
    epsilon: float,
    nb_steps: int,
    tol: float,
) -> Array:
    """The CLF-CBF loop for the point robot; returns the path."""
    x = np.array(start, dtype=float)
    path = [x]
    for _ in range(nb_steps - 1):
        u = clfcbf_control(x, world, goal, m, 1.0, 1.0)
        if np.linalg.norm(u) < tol:
            break
        x = x + epsilon * u
        path.append(x)
    return np.array(path)
