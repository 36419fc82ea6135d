"""Hover at a level state: vertical thrusts, and elastic joints stretched by their hover load.

One linear solve for the thrusts (the right-hand side is affine in the inputs), and for elastic
cables a few Gauss-Newton steps on the stretches.  :mod:`slungload.trim` re-exports these.
"""

from __future__ import annotations

import numpy as np

from slungload.elastic import spring_constants, stretch_slots, velocity_slots
from slungload.model.core import Model
from slungload.state import make_state


def level_state(model: Model, root_position: tuple[float, float, float] = (0.0, 0.0, -10.0)
                ) -> np.ndarray:
    """Every body level and at rest, cables vertical, the root at ``root_position``."""
    return make_state(model, root_position)


def hover_state(model: Model, params: np.ndarray,
                root_position: tuple[float, float, float] = (0.0, 0.0, -10.0),
                tol: float = 1e-10, max_iter: int = 8) -> np.ndarray:
    """:func:`level_state` with every elastic joint stretched to carry its hover tension.

    Else the flight starts with a drop.  Gauss-Newton on the stretches for zero accelerations
    (stretch accelerations included) with the thrusts of :func:`thrust_solution`; stretch
    columns are one-sided differences toward stretching (a spring at s = 0 is slack behind).
    The millimetre stretches barely move the geometry: two or three steps.  A rigid formation
    gets :func:`level_state`; ``ValueError`` if accelerations above ``tol`` remain.
    """
    x, L = level_state(model, root_position), model.layout
    if not L.sliders:
        return x
    s_slots, acc = stretch_slots(L)[0], velocity_slots(L)
    h = 1e-7 * float(np.max(1.0 / spring_constants(L, params)[0]))  # 1e-7 N of tension

    def residual(x: np.ndarray) -> np.ndarray:
        u = model.zero_input()
        u[[L.input_index(f"{q}.thrust") for q in L.quadrotors]] = thrust_solution(
            model, x, params)[0]
        return model.rhs(0.0, x, u, params)[acc]

    r = residual(x)
    for _ in range(max_iter):
        if np.abs(r).max() < tol:
            return x
        cols = [(residual(x + h * np.eye(L.nx)[i]) - r) / h for i in s_slots]
        x = x.copy()
        x[s_slots] = np.maximum(x[s_slots] + np.linalg.lstsq(np.column_stack(cols), -r,
                                                             rcond=None)[0], 0.0)
        r = residual(x)
    if np.abs(r).max() >= tol:
        raise ValueError(f"{L.name}: no level hover on the elastic cables (accelerations "
                         f"{np.abs(r).max():.3g} remain)")
    return x


def thrust_solution(model: Model, x: np.ndarray,
                    params: np.ndarray) -> tuple[np.ndarray, float]:
    """Least-squares quadrotor thrusts that zero every acceleration at state ``x``.

    The right-hand side is affine in the inputs, so one evaluation per thrust column gives the
    linear problem; for a statically indeterminate formation the smallest-norm thrusts.

    Returns
    -------
    thrusts : numpy.ndarray
        One thrust (N) per quadrotor, layout order.
    residual : float
        Largest acceleration left over; about 1e-12 when ``x`` can be an equilibrium.
    """
    L = model.layout
    u0 = model.zero_input()
    acc = velocity_slots(L)
    f0 = model.rhs(0.0, x, u0, params)[acc]
    cols = []
    for q in L.quadrotors:
        u = u0.copy()
        u[L.input_index(f"{q}.thrust")] = 1.0
        cols.append(model.rhs(0.0, x, u, params)[acc] - f0)
    B = np.column_stack(cols)
    thrusts, *_ = np.linalg.lstsq(B, -f0, rcond=None)
    return thrusts, float(np.abs(B @ thrusts + f0).max())


def hover_thrusts(model: Model, params: np.ndarray,
                  x: np.ndarray | None = None) -> dict[str, float]:
    """Thrust of each quadrotor that makes every acceleration zero at the level state.

    The right-hand side is affine in the inputs, so the thrusts solve a linear least-squares
    problem on the thrust columns; the residual says whether the formation can hover level
    with vertical thrust alone (it can when the load hangs below its attach points' centroid).

    Raises
    ------
    ValueError
        If the best thrusts leave an acceleration above 1e-9 (no level hover exists).
    """
    L = model.layout
    x = hover_state(model, params) if x is None else x
    thrust, residual = thrust_solution(model, x, params)
    if residual > 1e-9:
        raise ValueError(f"{L.name}: no level hover with vertical thrusts (accelerations "
                         f"{residual:.3g} remain)")
    return dict(zip(L.quadrotors, map(float, thrust), strict=True))
