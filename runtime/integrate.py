"""Integrators: fixed-step RK4 and adaptive (scipy's DOP853), with quaternion renormalisation.

Inputs are held piecewise constant between breakpoints, but every state-dependent force (drag,
thrust along a rotating axis) is evaluated by the model at every Runge-Kutta stage.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from scipy.integrate import DOP853

from slungload.derive.errors import UserError
from slungload.model.core import Model

InputFn = Callable[[float], np.ndarray]


class NonFiniteStateError(UserError):
    """The state stopped being finite: the formation tumbled or the step is too large."""


class StepLimitError(UserError):
    """A run would take too many steps (a tiny fixed step, or a diverging adaptive run)."""


# Bounds on work. RK4 costs a few microseconds per step in C, so 1e7 steps is under a minute.
MAX_FIXED_STEPS = 10_000_000
# DOP853 at the default 1e-11 tolerances takes steps of ~1e-4..1e-2 s on real formations;
# steps below a nanosecond, or an average below 1e-5 s, only come from diverging runs.
MIN_ADAPTIVE_STEP = 1e-9
MIN_AVERAGE_STEP = 1e-5
MAX_ADAPTIVE_STEPS = 2_000_000
MAX_ADAPTIVE_STEP = 1e-2
"""The largest steps DOP853 takes on real formations [s]: with :data:`MAX_ADAPTIVE_STEPS`, the
longest span an adaptive run can cover (:data:`MAX_ADAPTIVE_SPAN`), checked before it starts."""
MAX_ADAPTIVE_SPAN = MAX_ADAPTIVE_STEPS * MAX_ADAPTIVE_STEP


def adaptive_step_limit(span: float) -> int:
    """Most adaptive steps allowed over ``span`` seconds (an average step of 1e-5 s, capped)."""
    return int(min(10_000 + span / MIN_AVERAGE_STEP, MAX_ADAPTIVE_STEPS))


def normalise_quaternions(model: Model, x: np.ndarray) -> np.ndarray:
    """Return ``x`` with every body quaternion scaled to unit norm."""
    x = np.array(x, dtype=float)
    for i in model.layout.quaternion_slots:
        x[i:i + 4] /= np.linalg.norm(x[i:i + 4])
    return x


def check_finite(model: Model, t: float, x: np.ndarray) -> None:
    """Raise :class:`NonFiniteStateError` naming the first bad slots."""
    bad = ~np.isfinite(x)
    if bad.any():
        names = [model.layout.state_names[i] for i in np.flatnonzero(bad)[:5]]
        raise NonFiniteStateError(f"state is not finite at t = {t:.6g} s ({', '.join(names)}); the "
                             "formation diverged: reduce the step or check inputs and parameters")


def rk4_step(model: Model, t: float, x: np.ndarray, u: np.ndarray, params: np.ndarray,
             dt: float) -> np.ndarray:
    """One classical RK4 step with constant ``u``; quaternions renormalised afterwards."""
    f = model.rhs
    k1 = f(t, x, u, params)
    k2 = f(t + dt / 2, x + dt / 2 * k1, u, params)
    k3 = f(t + dt / 2, x + dt / 2 * k2, u, params)
    k4 = f(t + dt, x + dt * k3, u, params)
    return normalise_quaternions(model, x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4))


def fixed_step_count(times: Sequence[float], dt: float) -> int:
    """RK4 steps :func:`integrate_fixed` takes to reach every output time at step ``dt``."""
    gaps = np.diff(np.asarray(times, dtype=float))
    return int(np.sum(np.ceil(gaps / dt - 1e-9)))


def integrate_fixed(model: Model, x0: np.ndarray, inputs: InputFn, params: np.ndarray,
                    times: Sequence[float], dt: float,
                    progress: Callable[[float], None] | None = None,
                    max_steps: int = MAX_FIXED_STEPS) -> np.ndarray:
    """RK4 at step ``dt`` (input sampled at the start of each step); states at ``times``.

    Raises
    ------
    StepLimitError
        Before any work, when reaching ``times[-1]`` takes more than ``max_steps`` steps.

    """
    times = np.asarray(times, dtype=float)
    steps = fixed_step_count(times, dt)
    if steps > max_steps:
        raise StepLimitError(f"step = {dt:g} s needs {steps:.3g} RK4 steps for "
                             f"{times[-1] - times[0]:g} s, more than the limit {max_steps:.3g}; "
                             "choose a larger step")
    out = np.empty((len(times), len(x0)))
    x, t = normalise_quaternions(model, x0), float(times[0])
    out[0] = x
    for k in range(1, len(times)):
        while t < times[k] - 1e-12:
            h = min(dt, times[k] - t)
            x = model.rk4(x, inputs(t), params, h)
            t += h
        check_finite(model, t, x)
        out[k] = x
        if progress is not None:
            progress(t)
    return out


def integrate_adaptive(model: Model, x0: np.ndarray, inputs: InputFn, params: np.ndarray,
                       times: Sequence[float], breakpoints: Sequence[float] = (),
                       rtol: float = 1e-11, atol: float = 1e-11,
                       progress: Callable[[float], None] | None = None,
                       min_step: float = MIN_ADAPTIVE_STEP,
                       max_steps: int | None = None) -> np.ndarray:
    """DOP853 between input breakpoints (so no step straddles a jump); states at ``times``.

    The states between steps come from the method's dense output (as ``solve_ivp`` with
    ``t_eval`` does). ``progress`` hears the simulated time after every accepted step.

    Raises
    ------
    StepLimitError
        When a step falls below ``min_step`` s, or the steps exceed ``max_steps`` (default:
        :func:`adaptive_step_limit` of the span): a diverging or stiff formation, which would
        otherwise run for hours.
    NonFiniteStateError
        When the state stops being finite or the method fails.

    """
    # Diverging runs overflow inside scipy's error norms; the errors below say what happened.
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        return _adaptive(model, x0, inputs, params, times, breakpoints, rtol, atol, progress,
                         min_step, max_steps)


def _adaptive(model: Model, x0: np.ndarray, inputs: InputFn, params: np.ndarray,
              times: Sequence[float], breakpoints: Sequence[float], rtol: float, atol: float,
              progress: Callable[[float], None] | None, min_step: float,
              max_steps: int | None) -> np.ndarray:
    times = np.asarray(times, dtype=float)
    limit = adaptive_step_limit(times[-1] - times[0]) if max_steps is None else max_steps
    edges = sorted({float(times[0]), float(times[-1]),
                    *(b for b in breakpoints if times[0] < b < times[-1])})
    out = np.empty((len(times), len(x0)))
    x = normalise_quaternions(model, x0)
    out[0] = x
    steps = evals = 0
    # DOP853 takes 12 evaluations per step; a rejected step costs 12 more. A NaN step size
    # (from a NaN derivative) makes scipy retry forever, so the evaluations are bounded too.
    max_evals = 13 * limit + 1000

    def fun(t: float, y: np.ndarray, u: np.ndarray) -> np.ndarray:
        nonlocal evals
        evals += 1
        if evals > max_evals or not np.isfinite(t):
            raise StepLimitError(f"the adaptive integrator made no progress after t = "
                                 f"{solver_t:.6g} s ({evals} evaluations): the formation is "
                                 "diverging or stiff; check inputs and parameters")
        return model.rhs(t, y, u, params)

    for t0, t1 in zip(edges[:-1], edges[1:], strict=True):
        u = inputs(t0)
        solver_t = t0
        if not np.isfinite(model.rhs(t0, x, u, params)).all():
            raise NonFiniteStateError(f"the state derivative is not finite at t = {t0:.6g} s: "
                                      "check inputs and parameters")
        todo = list(np.flatnonzero((times > t0) & (times <= t1)))
        solver = DOP853(lambda t, y, u=u: fun(t, y, u), t0, x, t1, rtol=rtol, atol=atol)
        while solver.status == "running":
            t_old = solver.t
            solver.step()
            steps += 1
            if solver.status == "failed":
                raise NonFiniteStateError(f"integration failed at t = {t_old:.6g} s: the "
                                          "formation diverged (check inputs and parameters)")
            check_finite(model, solver.t, solver.y)
            if solver.status == "running" and solver.step_size < min_step:
                raise StepLimitError(f"the adaptive step fell to {solver.step_size:.3g} s at "
                                     f"t = {solver.t:.6g} s (minimum {min_step:g} s): the "
                                     "formation is diverging or stiff; check inputs and "
                                     "parameters")
            if steps > limit:
                raise StepLimitError(f"{steps} adaptive steps by t = {solver.t:.6g} s, more than "
                                     f"the limit {limit} for this duration: the formation is "
                                     "diverging or stiff; check inputs and parameters")
            done = [k for k in todo if times[k] <= solver.t]
            if done:
                dense = solver.dense_output()
                for k in done:  # the state at t1 is the step's own end point
                    y = solver.y if times[k] == solver.t else dense(times[k])
                    out[k] = normalise_quaternions(model, y)
                todo = todo[len(done):]
            solver_t = solver.t
            if progress is not None:
                progress(solver.t)
        x = normalise_quaternions(model, solver.y)
    return out
