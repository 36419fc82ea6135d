r"""Trim of a whole formation: steady hover and steady flight at a given world velocity.

A trim is a state and an input at which every acceleration vanishes: the root's linear
acceleration and every body's angular acceleration (the velocity part of ``xdot``).  All body
rates are zero and the root velocity is the requested world velocity ``v``; with zero rates
every body moves with ``v``, so the formation translates rigidly.  Quadrotors feel their linear
drag ``-K v`` (eq. 13); cables and load have none.

Unknowns and equations
----------------------
The unknowns are an attitude increment ``dth_b`` for every body, a rotation vector applied on
the right of the current quaternion, ``q_b <- q_b (x) exp(dth_b / 2)`` (minimal local
coordinates: a unit quaternion is never left), and every quadrotor's thrust and body torques.
The external-force inputs are zero.  The equations are the ``3 + 3 nb`` accelerations.

Several directions cost nothing and are fixed at stated values: the spin of every cable about
its own axis, every quadrotor's yaw (the hook is on the body z axis), and the yaw of the
formation as a whole.  One extra equation per body fixes its ZYX yaw angle at ``heading``
(default 0): for a cable that fixes its spin, leaving its direction free (every downward
direction has exactly one ZYX attitude with that yaw).  Other freedoms (internal tension
between quadrotors pulling against each other, a quadrotor's tilt held by its own torque) are
resolved by the Newton iteration itself: each step is the minimum-norm least-squares step
(``numpy.linalg.lstsq``) in scaled unknowns (radians; thrust in units of the mean hover
thrust; torques in units of 1 % of it times a metre) from the level guess, so the trim found
is the one nearest to everything level with equal thrusts.  For the shipped formations at hover
that guess is already exact (level bodies, vertical cables, zero torques).

The iteration is Gauss-Newton with the model's automatic-differentiation Jacobians
(``Model.jacobians``) chained through the quaternion map, with step halving when a step does
not reduce the residual, and (if the direct solve fails) continuation in the velocity.

Elastic cables add every slider's stretch ``s`` to the unknowns (in units of the stretch that
carries the mean hover thrust) and its acceleration to the equations; the stretch rates are
zero.  The guess is :func:`hover_state`'s stretches, where every spring is taut, so the spring
law is smooth along the iteration.  A trim may leave a spring slack (a cable that carries
nothing); :func:`slungload.elastic.require_taut` tells the linearization, which needs it taut.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from slungload.control.ops import NUMPY
from slungload.derive.errors import UserError
from slungload.elastic import spring_constants, stretch_slots, velocity_slots
from slungload.hover import hover_state, hover_thrusts, level_state, thrust_solution
from slungload.model.core import Model
from slungload.rotation import (
    quat_exp,
    quat_mul,
    quat_right_jacobian,
    quat_yaw,
    quat_yaw_gradient,
    wrap_angle,
    yaw_quat,
)

__all__ = ["DEFAULT_TOL", "Trim", "hover", "hover_state", "hover_thrusts", "level_flight",
           "level_state", "parse_trim", "solve_trim", "thrust_solution"]

DEFAULT_TOL = 1e-9
"""Largest acceleration accepted at a trim (m/s^2 and rad/s^2)."""


# --- the trim --------------------------------------------------------------------------------

@dataclass(frozen=True)
class Trim:
    """A steady state of the formation.

    Attributes
    ----------
    model : str
        Generated model name.
    x, u : numpy.ndarray
        Full state (quaternions, unit norm) and full input (external forces zero).
    params : numpy.ndarray
        The parameter vector the trim was solved for.
    velocity : numpy.ndarray
        World (NED) velocity of every body [m/s].
    heading : float
        The ZYX yaw every body was fixed at [rad].
    residual : float
        Largest acceleration left at the trim (m/s^2, rad/s^2).
    iterations : int
        Newton iterations used.
    """

    model: str
    x: np.ndarray
    u: np.ndarray
    params: np.ndarray
    velocity: np.ndarray
    heading: float
    residual: float
    iterations: int

    @property
    def kind(self) -> str:
        """``hover`` (zero velocity) or ``level``."""
        return "hover" if not np.any(self.velocity) else "level"


def hover(model: Model, params: np.ndarray | None = None, **kwargs) -> Trim:
    """Steady hover of the whole formation; see :func:`solve_trim` for the keywords."""
    return solve_trim(model, (0.0, 0.0, 0.0), params, **kwargs)


def level_flight(model: Model, velocity: Sequence[float] | float,
                 params: np.ndarray | None = None, **kwargs) -> Trim:
    """Steady flight at a world velocity (a number means north speed); see :func:`solve_trim`."""
    if np.ndim(velocity) == 0:
        velocity = (float(velocity), 0.0, 0.0)
    return solve_trim(model, velocity, params, **kwargs)


def _slots(model: Model):
    L = model.layout
    vel = np.array(velocity_slots(L), dtype=int)
    rotor = np.array([L.input_index(f"{q}.{c}") for q in L.quadrotors
                      for c in ("thrust", "tx", "ty", "tz")], dtype=int)
    return vel, rotor


def _scales(model: Model, params: np.ndarray) -> np.ndarray:
    """Unknown scales: radians, mean hover thrust [N], 1 % of it times 1 m [N m]."""
    L = model.layout
    pn = {n: i for i, n in enumerate(L.param_names)}
    weight = params[pn["g"]] * sum(params[pn[f"{b}.mass"]] for b in L.bodies)
    share = abs(weight) / len(L.quadrotors) or 1.0
    per_quad = [share, 0.01 * share, 0.01 * share, 0.01 * share]
    stretch = share / spring_constants(L, params)[0] if L.sliders else np.zeros(0)
    return np.concatenate([np.ones(3 * len(L.bodies)), np.tile(per_quad, len(L.quadrotors)),
                           stretch])


def _residual_and_jacobian(model: Model, x: np.ndarray, u: np.ndarray, p: np.ndarray,
                           heading: float, want_jacobian: bool = True):
    L = model.layout
    vel, rotor = _slots(model)
    acc = model.rhs(0.0, x, u, p)[vel]
    quats = [x[i:i + 4] for i in L.quaternion_slots]
    yaw = np.array([float(wrap_angle(NUMPY, quat_yaw(q) - heading)) for q in quats])
    r = np.concatenate([acc, yaw])
    if not want_jacobian:
        return r, None
    jx, ju = model.jacobians(x, u, p)
    nb = len(L.bodies)
    s_slots = stretch_slots(L)[0]
    J = np.zeros((len(r), 3 * nb + len(rotor) + len(s_slots)))
    for k, (i, q) in enumerate(zip(L.quaternion_slots, quats, strict=True)):
        dq = 0.5 * quat_right_jacobian(q)
        J[:len(vel), 3 * k:3 * k + 3] = jx[np.ix_(vel, range(i, i + 4))] @ dq
        J[len(vel) + k, 3 * k:3 * k + 3] = quat_yaw_gradient(q) @ dq
    J[:len(vel), 3 * nb:3 * nb + len(rotor)] = ju[np.ix_(vel, rotor)]
    J[:len(vel), 3 * nb + len(rotor):] = jx[np.ix_(vel, s_slots)]
    return r, J


def _initial_guess(model: Model, p: np.ndarray, velocity: np.ndarray,
                   root_position: np.ndarray, heading: float) -> tuple[np.ndarray, np.ndarray]:
    L = model.layout
    nb = len(L.bodies)
    x = np.zeros(L.nx)
    x[:3] = root_position
    for i in L.quaternion_slots:
        x[i:i + 4] = yaw_quat(heading)
    x[3 + 4 * nb:6 + 4 * nb] = velocity
    u = np.zeros(L.nu)
    pn = {n: i for i, n in enumerate(L.param_names)}
    weight = p[pn["g"]] * sum(p[pn[f"{b}.mass"]] for b in L.bodies)
    for q in L.quadrotors:
        u[L.input_index(f"{q}.thrust")] = weight / len(L.quadrotors)
    if L.sliders:
        s_slots = stretch_slots(L)[0]
        try:
            x[s_slots] = hover_state(model, p)[s_slots]
        except ValueError:  # no level hover: every spring carrying a quadrotor's share
            x[s_slots] = (weight / len(L.quadrotors)) / spring_constants(L, p)[0]
    return x, u


def _newton(model: Model, x: np.ndarray, u: np.ndarray, p: np.ndarray, heading: float,
            tol: float, max_iter: int):
    """Gauss-Newton with minimum-norm steps; returns (x, u, residual, iterations, converged)."""
    L = model.layout
    nb = len(L.bodies)
    _, rotor = _slots(model)
    s_slots = stretch_slots(L)[0]
    n_rot = 3 * nb + len(rotor)
    scale = _scales(model, p)
    r, J = _residual_and_jacobian(model, x, u, p, heading)
    norm = float(np.linalg.norm(r))
    for it in range(max_iter + 1):
        if np.max(np.abs(r)) <= tol:
            return x, u, float(np.max(np.abs(r))), it, True
        if it == max_iter or not np.all(np.isfinite(J)):
            break
        step = np.linalg.lstsq(J * scale, -r, rcond=None)[0] * scale
        lam = 1.0
        for _ in range(30):
            xt, ut = x.copy(), u.copy()
            for k, i in enumerate(L.quaternion_slots):
                qn = quat_mul(x[i:i + 4], quat_exp(lam * step[3 * k:3 * k + 3]))
                xt[i:i + 4] = qn / np.linalg.norm(qn)
            ut[rotor] = u[rotor] + lam * step[3 * nb:n_rot]
            xt[s_slots] = x[s_slots] + lam * step[n_rot:]
            rt, _ = _residual_and_jacobian(model, xt, ut, p, heading, want_jacobian=False)
            nt = float(np.linalg.norm(rt))
            if np.isfinite(nt) and nt < norm:
                break
            lam /= 2
        else:
            break  # no descent along the Newton direction
        x, u, norm = xt, ut, nt
        r, J = _residual_and_jacobian(model, x, u, p, heading)
    return x, u, float(np.max(np.abs(r))), it, False


def solve_trim(model: Model, velocity: Sequence[float] = (0.0, 0.0, 0.0),
               params: np.ndarray | None = None, *,
               root_position: Sequence[float] = (0.0, 0.0, 0.0), heading: float = 0.0,
               tol: float = DEFAULT_TOL, max_iter: int = 50,
               max_thrust: float | str | None = "rotors") -> Trim:
    """Solve for the steady flight of the whole formation at a world velocity.

    Parameters
    ----------
    model : Model
        The generated model (any backend; the Jacobians are automatic differentiation).
    velocity : sequence of 3 floats
        World (NED) velocity of the formation [m/s]; zero for hover.
    params : numpy.ndarray, optional
        Parameter vector; the model's defaults if omitted.
    root_position : sequence of 3 floats
        World position of the root (load) centre of mass in the returned state [m].
    heading : float
        ZYX yaw every body is fixed at [rad] (the free yaw directions, module docstring).
    tol : float
        Largest acceleration accepted (m/s^2, rad/s^2).
    max_iter : int
        Newton iterations allowed (per continuation stage).
    max_thrust : float, "rotors" or None
        Largest thrust per quadrotor accepted [N]; ``"rotors"`` (default): four rotors at the
        top speed of :meth:`~slungload.control.rotors.RotorLimits.for_model`, twice what the
        quadrotor carries at hover; ``None`` accepts any.

    Returns
    -------
    Trim
        The steady state and input.

    Raises
    ------
    UserError
        If the iteration does not reach ``tol`` (no trim, or no convergence: the message gives
        the residual), or the trim needs a thrust above ``max_thrust``, a negative thrust or a
        quadrotor tilted beyond 90 degrees.
    """
    L = model.layout
    name = L.name
    p = model.default_params.copy() if params is None else np.asarray(params, dtype=float)
    v = np.asarray(velocity, dtype=float)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise UserError(f"trim velocity must be three finite numbers, got {velocity!r}", name)
    if not L.quadrotors:
        raise UserError("a formation without quadrotors has no trim", name)
    if not (math.isfinite(heading) and tol > 0 and max_iter >= 1):
        raise UserError(f"bad trim settings: heading {heading}, tol {tol}, max_iter {max_iter}",
                        name)
    x, u = _initial_guess(model, p, v, np.asarray(root_position, dtype=float), heading)
    x, u, res, its, ok = _newton(model, x, u, p, heading, tol, max_iter)
    total = its
    if not ok and np.any(v):
        # Continuation: reach the velocity in stages, each stage starting from the last trim.
        x, u = _initial_guess(model, p, 0 * v, np.asarray(root_position, dtype=float), heading)
        total = 0
        for frac in np.linspace(0.1, 1.0, 10):
            x[3 + 4 * len(L.bodies):6 + 4 * len(L.bodies)] = frac * v
            x, u, res, its, ok = _newton(model, x, u, p, heading, tol, max_iter)
            total += its
            if not ok:
                break
    what = "hover" if not np.any(v) else f"flight at velocity {v.tolist()} m/s"
    if not ok:
        raise UserError(f"no trim found for {what}: residual (largest acceleration or yaw "
                        f"error) {res:.3e} > tolerance {tol:.3g} after {total} Newton "
                        "iterations; the formation cannot hold this steady state", name)
    if isinstance(max_thrust, str) and max_thrust != "rotors":
        raise UserError(f"max_thrust must be a number, 'rotors' or None, got {max_thrust!r}",
                        name)
    limit = {q: max_thrust for q in L.quadrotors}
    if max_thrust == "rotors":
        from slungload.control.rotors import RotorLimits

        limit = {q: 4.0 * r.max_force for q, r in RotorLimits.for_model(model, p).items()}
    for q in L.quadrotors:
        thrust = u[L.input_index(f"{q}.thrust")]
        qi = L.state_index(f"{q}.qw")
        qq = x[qi:qi + 4]
        cos_tilt = qq[0] ** 2 - qq[1] ** 2 - qq[2] ** 2 + qq[3] ** 2  # C[2, 2]
        if thrust <= 0 or cos_tilt <= 0:
            raise UserError(f"trim for {what} needs {q} to push downwards (thrust {thrust:.4g} "
                            f"N, tilt {math.degrees(math.acos(np.clip(cos_tilt, -1, 1))):.1f} "
                            "deg): no physical trim", name)
        if limit[q] is not None and thrust > limit[q]:
            raise UserError(f"trim for {what} needs {thrust:.4g} N of thrust on {q}, more than "
                            f"the {limit[q]:.4g} N its rotors can give (tilt "
                            f"{math.degrees(math.acos(cos_tilt)):.1f} deg)", name)
    return Trim(name, x, u, p.copy(), v.copy(), float(heading), res, total)


def parse_trim(text: str) -> tuple[float, float, float]:
    """Velocity of a trim given as text: ``hover``, ``level:VX`` or ``level:VX,VY,VZ`` [m/s].

    Raises
    ------
    UserError
        For anything else.
    """
    t = text.strip().lower()
    if t == "hover":
        return (0.0, 0.0, 0.0)
    if t.startswith("level:"):
        parts = t[6:].split(",")
        if len(parts) in (1, 3):
            try:
                values = [float(s) for s in parts]
            except ValueError:
                values = []
            if values and all(math.isfinite(v) for v in values):
                return (values[0], 0.0, 0.0) if len(values) == 1 else tuple(values)
    raise UserError(f"--trim: expected 'hover', 'level:VX' or 'level:VX,VY,VZ' (m/s, world "
                    f"NED), got {text!r}")
