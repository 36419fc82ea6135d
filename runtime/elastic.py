"""Elastic cables at run time: stretches, spring tensions and stretched attach points.

An elastic cable's joints slide along the cable's axis against tension-only springs
(:class:`slungload.derive.topology.Slider`); each slider's stretch ``s`` and rate ``sdot`` are
the last state slots.  Geometry rebuilt from the parameters (attach points) must add the
stretch; positions from the generated kinematics already include it.
"""

from __future__ import annotations

import numpy as np

from slungload.derive.errors import UserError
from slungload.derive.topology import Layout, Slider
from slungload.model.core import Model
from slungload.rotation import quat_to_dcm


def stretch_slots(layout: Layout) -> tuple[list[int], list[int]]:
    """State slots of every slider's stretch and of its rate, slider order."""
    names = {n: i for i, n in enumerate(layout.state_names)}
    return ([names[f"{s.name}.s"] for s in layout.sliders],
            [names[f"{s.name}.sdot"] for s in layout.sliders])


def velocity_slots(layout: Layout) -> list[int]:
    """State slots whose derivatives are the accelerations: root velocity, rates, stretch rates.

    For a rigid formation these are the last ``nv`` slots.
    """
    ns = len(layout.sliders)
    start = 3 + 4 * len(layout.bodies)
    return list(range(start, start + 3 + 3 * len(layout.bodies))) + list(
        range(layout.nx - ns, layout.nx))


def slider_at(layout: Layout, body: str, point: str) -> int | None:
    """Index of the slider at ``body.point`` (in ``layout.sliders``), or None."""
    return next((i for i, s in enumerate(layout.sliders)
                 if s.cable == body and s.point == point), None)


def stretch_offset(layout: Layout, states: np.ndarray, body: str, point: str) -> np.ndarray:
    """Body-frame shift of an attach point by its slider's stretch, (3,) or (T, 3)."""
    states = np.asarray(states, dtype=float)
    i = slider_at(layout, body, point)
    if i is None:
        return np.zeros(states.shape[:-1] + (3,))
    s_slot = stretch_slots(layout)[0][i]
    return states[..., s_slot, None] * np.array(layout.sliders[i].axis, dtype=float)


def spring_constants(layout: Layout, params: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Stiffness [N/m] and damping [N s/m] of every slider's spring."""
    names = layout.param_names
    p = np.asarray(params, dtype=float)
    k = np.array([s.factor * p[names.index(f"{s.cable}.stiffness")] for s in layout.sliders])
    c = np.array([s.factor * p[names.index(f"{s.cable}.damping")] for s in layout.sliders])
    return k, c


def spring_tensions(layout: Layout, states: np.ndarray, params: np.ndarray) -> np.ndarray:
    """Tension of every spring, (ns,) or (T, ns): max(0, k s + c sdot) while s > 0, else 0."""
    states = np.asarray(states, dtype=float)
    s_slots, r_slots = stretch_slots(layout)
    k, c = spring_constants(layout, params)
    s, sdot = states[..., s_slots], states[..., r_slots]
    return np.where(s > 0, np.maximum(k * s + c * sdot, 0.0), 0.0)


def slack_joints(layout: Layout, state: np.ndarray, params: np.ndarray) -> list[str]:
    """Elastic joints whose spring is not strictly taut at ``state`` (``s <= 0`` or no pull).

    Each as ``joint[i] <a> - <b> (slider <cable>.<point>, s = ... mm)``; empty when
    every spring law ``step(s) ramp(k s + c sdot)`` is smooth there.
    """
    x = np.asarray(state, dtype=float)
    s_slots, r_slots = stretch_slots(layout)
    k, c = spring_constants(layout, params)
    out = []
    for i, sl in enumerate(layout.sliders):
        s, sdot = x[s_slots[i]], x[r_slots[i]]
        if not (s > 0 and k[i] * s + c[i] * sdot > 0):
            a, b = layout.joints[sl.joint]
            out.append(f"joint[{sl.joint}] {a} - {b} (slider {sl.name}, s = {1e3 * s:.4g} mm)")
    return out


def require_taut(layout: Layout, state: np.ndarray, params: np.ndarray, what: str) -> None:
    """Raise a :class:`UserError` if a spring is slack at ``state``: ``what`` needs it smooth.

    A spring at ``s <= 0`` (or pushing, ``k s + c sdot <= 0``) sits on the kink of
    ``max(0, .)``: no derivative exists there, so no linear model either.
    """
    slack = slack_joints(layout, state, params)
    if slack:
        raise UserError(f"{what} needs every elastic joint taut (s > 0 and a pull); slack at "
                        f"this trim: {'; '.join(slack)}; the spring law max(0, k s + c sdot) "
                        "has no derivative there", layout.name, slack[0].split(" ", 1)[0])


def axial_forces(model: Model, states: np.ndarray, forces: np.ndarray) -> np.ndarray:
    """Pull of every elastic joint along its slider axis from the joint forces, (T, ns).

    ``forces`` is (T, n_joints, 3), the force on each joint's child; the pull is ``E . f`` when
    the slider is on the child and ``-E . f`` when it is on the parent (E = C u, world).
    """
    L = model.layout
    states = np.atleast_2d(np.asarray(states, dtype=float))
    forces = np.asarray(forces, dtype=float).reshape(len(states), -1, 3)
    out = np.empty((len(states), len(L.sliders)))
    for i, sl in enumerate(L.sliders):
        out[:, i] = _pull(L, sl, states, forces[:, sl.joint])
    return out


def _pull(L: Layout, sl: Slider, states: np.ndarray, f: np.ndarray) -> np.ndarray:
    q = L.quaternion_slots[L.bodies.index(sl.cable)]
    E = quat_to_dcm(states[:, q:q + 4]) @ np.array(sl.axis, dtype=float)
    pull = np.einsum("ti,ti->t", E, f)
    return pull if sl.on_child else -pull
