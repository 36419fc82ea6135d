"""Build state vectors from physical terms, and read physical terms back out of them."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from slungload.derive.errors import UserError
from slungload.elastic import stretch_offset
from slungload.model.core import Model
from slungload.rotation import euler_to_quat


def make_state(model: Model, root_position: Sequence[float] = (0.0, 0.0, 0.0),
               root_velocity: Sequence[float] = (0.0, 0.0, 0.0),
               attitudes: Mapping[str, Sequence[float]] | None = None,
               rates: Mapping[str, Sequence[float]] | None = None) -> np.ndarray:
    """State vector from the root's position and velocity and each body's attitude and rate.

    Parameters
    ----------
    model : Model
        The generated model.
    root_position, root_velocity : sequence of 3 floats
        World position and velocity of the root body's centre of mass (m, m/s, NED).
    attitudes : mapping, optional
        Body name to a quaternion (w, x, y, z), body to world, or to ZYX Euler angles
        (phi, theta, psi) in radians.  Bodies not named are level.
    rates : mapping, optional
        Body name to its angular velocity in its own frame (rad/s).  Bodies not named: zero.
    """
    L = model.layout
    x = np.zeros(L.nx)
    idx = {n: i for i, n in enumerate(L.state_names)}
    for k, c in enumerate("xyz"):
        x[idx[f"{L.root}.{c}"]] = root_position[k]
        x[idx[f"{L.root}.v{c}"]] = root_velocity[k]
    for body in L.bodies:
        x[idx[f"{body}.qw"]] = 1.0
    for body, att in (attitudes or {}).items():
        _known(model, body)
        att = np.asarray(att, dtype=float)
        if att.shape == (3,):
            att = euler_to_quat(*att)
        if att.shape != (4,) or not np.isfinite(att).all() or np.linalg.norm(att) == 0:
            raise UserError(f"attitude of {body} must be a quaternion (w, x, y, z) or Euler "
                            f"angles (phi, theta, psi), got {att.tolist()}")
        att = att / np.linalg.norm(att)
        for k, c in enumerate("wxyz"):
            x[idx[f"{body}.q{c}"]] = att[k]
    for body, w in (rates or {}).items():
        _known(model, body)
        for k, c in enumerate("xyz"):
            x[idx[f"{body}.w{c}"]] = w[k]
    return x


def _known(model: Model, body: str) -> None:
    if body not in model.layout.bodies:
        raise UserError(f"unknown body {body!r}; bodies are {', '.join(model.layout.bodies)}")


def quaternions(model: Model, x: np.ndarray) -> np.ndarray:
    """Every body's quaternion (nb, 4), file order."""
    return np.array([x[i:i + 4] for i in model.layout.quaternion_slots])


def rates(model: Model, x: np.ndarray) -> np.ndarray:
    """Every body's body-frame angular velocity (nb, 3), file order."""
    nb = len(model.layout.bodies)
    start = 3 + 4 * nb + 3
    return np.asarray(x[start:start + 3 * nb]).reshape(-1, 3)


def batch_kinematics(model: Model, states: np.ndarray,
                     params: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World CoM positions and velocities along a trajectory (T, nx), each (T, nb, 3).

    Uses the generated NumPy module, which evaluates the whole trajectory as one batch.
    """
    pos, vel = model._py.kinematics(np.asarray(states, dtype=float).T,
                                    np.asarray(params, dtype=float)[:, None])
    return np.moveaxis(pos, -1, 0), np.moveaxis(vel, -1, 0)


def joint_residuals(model: Model, x: np.ndarray, params: np.ndarray) -> np.ndarray:
    """Distance between the two attach points of every joint (m), from positions and attitudes.

    Computed from the world positions and quaternions alone, independently of how the model
    placed the bodies, so it checks that connected attach points coincide.  ``x`` is one state
    (result: one value per joint) or a trajectory (T, nx) (result: (T, n_joints)).
    """
    from slungload.rotation import quat_to_dcm

    L = model.layout
    states = np.atleast_2d(np.asarray(x, dtype=float))
    pos, _ = batch_kinematics(model, states, params)
    out = []
    for a, b in L.joints:
        ends = []
        for end in (a, b):
            body, point = end.split(".")
            k = L.bodies.index(body)
            C = quat_to_dcm(states[:, L.quaternion_slots[k]:L.quaternion_slots[k] + 4])
            r = attach_vector(model, params, body, point) + stretch_offset(L, states, body,
                                                                          point)
            ends.append(pos[:, k] + np.einsum("tij,tj->ti", C, r))
        out.append(np.linalg.norm(ends[0] - ends[1], axis=-1))
    res = np.stack(out, axis=-1)
    return res[0] if np.ndim(x) == 1 else res


def attach_vector(model: Model, params: np.ndarray, body: str, point: str) -> np.ndarray:
    """Body-frame position of an attach point from the parameter vector.

    An elastic cable's attach point also slides by its stretch: add
    :func:`slungload.elastic.stretch_offset` (or use :func:`attach_vectors`).
    """
    names = model.layout.param_names
    if model.layout.kinds[body] == "cable":
        half = params[names.index(f"{body}.length")] / 2
        return np.array([0.0, 0.0, -half if point == "top" else half])
    return np.array([params[names.index(f"{body}.{point}.{c}")] for c in "xyz"])


def attach_vectors(model: Model, params: np.ndarray, states: np.ndarray, body: str,
                   point: str) -> np.ndarray:
    """Body-frame attach point along a trajectory (T, 3), stretch of elastic joints included."""
    states = np.atleast_2d(np.asarray(states, dtype=float))
    return attach_vector(model, params, body, point) + stretch_offset(model.layout, states,
                                                                      body, point)
