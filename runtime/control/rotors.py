"""Rotor model and plus-configuration mixer (paper eq. 16, docs/paper-notes.md).

``U1 = f1 + f2 + f3 + f4``, ``U2 = f4 - f2``, ``U3 = f1 - f3``, ``U4 = t1 + t3 - t2 - t4`` with
rotor drag torques ``t_i = k_t f_i`` and thrusts ``f_i = k_f rpm_i^2``. Here ``U1`` is the *total*
thrust (not the LQT's deviation from trim). The body moments are ``(d U2, d U3, U4)`` (eq. 14).
Rotor 1 is in front, 2 on the right, 3 behind, 4 on the left (forward-right-down body frame), so
that positive ``U2`` rolls right-wing-down and positive ``U3`` pitches nose-up.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from slungload.derive.table1 import DEFAULTS, G

if TYPE_CHECKING:
    from slungload.model.core import Model

K_F = DEFAULTS["quadrotor"]["thrust_coefficient"]
"""Thrust coefficient ``k_f`` of Table 1 [N/rpm^2]."""
K_T = DEFAULTS["quadrotor"]["torque_ratio"]
"""Torque-to-thrust ratio ``k_t`` [m]: Table 1's 0.016 m "distance" (docs/paper-notes.md)."""
THRUST_TO_WEIGHT = 2.0
"""Default top speed: four rotors lift this many times what the quadrotor carries at hover."""


def mixer_matrix(k_t: float = K_T) -> np.ndarray:
    """Return ``M`` with ``U = M f`` (eq. 16).

    Parameters
    ----------
    k_t : float
        Rotor torque-to-thrust ratio [m].

    Returns
    -------
    numpy.ndarray
        4x4 matrix; rows ``U1..U4``, columns ``f1..f4``.

    """
    return np.array(
        [
            [1.0, 1.0, 1.0, 1.0],
            [0.0, -1.0, 0.0, 1.0],
            [1.0, 0.0, -1.0, 0.0],
            [k_t, -k_t, k_t, -k_t],
        ]
    )


def forces_to_inputs(f: np.ndarray, k_t: float = K_T) -> np.ndarray:
    """Mixer: rotor thrusts ``f1..f4`` [N] to ``U1..U4`` (last axis of length 4)."""
    return np.asarray(f, dtype=float) @ mixer_matrix(k_t).T


def inputs_to_forces(U: np.ndarray, k_t: float = K_T) -> np.ndarray:
    """Inverse mixer: ``U1..U4`` to rotor thrusts ``f1..f4`` [N] (last axis of length 4).

    The result may have negative thrusts; :func:`slungload.control.mixer.saturate` clips them
    to what rotors can do.
    """
    return np.linalg.solve(mixer_matrix(k_t), np.asarray(U, dtype=float).T).T


def forces_to_rpm(f: np.ndarray, k_f: float = K_F) -> np.ndarray:
    """Rotor speeds [rpm] producing thrusts ``f`` [N]; negative thrusts give 0 rpm."""
    return np.sqrt(np.clip(np.asarray(f, dtype=float), 0.0, None) / k_f)


def rpm_to_forces(rpm: np.ndarray, k_f: float = K_F) -> np.ndarray:
    """Rotor thrusts ``f = k_f rpm^2`` [N]."""
    return k_f * np.asarray(rpm, dtype=float) ** 2


def physical_to_inputs(thrust: float, torques: np.ndarray, d: float) -> np.ndarray:
    """Convert thrust [N] and body torques ``(tx, ty, tz)`` [N m] to ``U1..U4``.

    Parameters
    ----------
    thrust : float
        Total thrust along body ``-z``.
    torques : numpy.ndarray
        Body torques; ``tx = d U2``, ``ty = d U3``, ``tz = U4``.
    d : float
        Lever arm of ``U2`` and ``U3`` [m].

    Returns
    -------
    numpy.ndarray
        ``(U1, U2, U3, U4)``.

    """
    tx, ty, tz = np.asarray(torques, dtype=float)
    return np.array([thrust, tx / d, ty / d, tz])


def inputs_to_physical(U: np.ndarray, d: float) -> tuple[float, np.ndarray]:
    """Convert ``U1..U4`` to thrust [N] and body torques ``(d U2, d U3, U4)`` [N m]."""
    U1, U2, U3, U4 = np.asarray(U, dtype=float)
    return float(U1), np.array([d * U2, d * U3, U4])


def _max_rpm(hover_thrust: float, k_f: float = K_F) -> float:
    """Speed at which four rotors give THRUST_TO_WEIGHT times ``hover_thrust`` [rpm]."""
    return float(np.sqrt(THRUST_TO_WEIGHT * hover_thrust / 4 / k_f))


def _paper_hover_thrust() -> float:
    # The paper's two-quad formation: each quadrotor carries itself, one cable, half the load.
    q, c, lo = DEFAULTS["quadrotor"], DEFAULTS["cable"], DEFAULTS["load"]
    return (q["mass"] + c["mass"] + lo["mass"] / 2) * G


@dataclass(frozen=True)
class RotorLimits:
    """Rotor speed limits for the saturation check (the paper only says "no saturation").

    Parameters
    ----------
    min_rpm : float
        Lowest speed; 0 by default (no idle speed is given in the paper).
    max_rpm : float
        Highest speed; by default the speed at which the four rotors together give twice what
        one quadrotor of the paper's two-quad formation carries at hover (itself, a cable and
        half the load: 0.76 kg), about 3297 rpm.  :meth:`for_model` sizes it for any model.
    k_f : float
        Thrust coefficient [N/rpm^2].

    """

    min_rpm: float = 0.0
    max_rpm: float = _max_rpm(_paper_hover_thrust())
    k_f: float = K_F

    @classmethod
    def for_model(cls, model: Model, params: np.ndarray | None = None,
                  min_rpm: float = 0.0) -> dict[str, RotorLimits]:
        """Default limits of every quadrotor of a model, from its own hover thrust.

        Each quadrotor's top speed makes its four rotors give twice its thrust when the whole
        formation hovers level (its weight plus the share of cables and load it carries), with
        the thrust coefficient of its spec.

        Parameters
        ----------
        model : Model
            The generated model.
        params : numpy.ndarray, optional
            Parameter vector; the model's defaults if omitted.
        min_rpm : float
            Lowest speed of every rotor.

        Returns
        -------
        dict of str to RotorLimits
            Quadrotor name to its limits, layout order.
        """
        from slungload.trim import hover_state, thrust_solution

        p = model.default_params if params is None else np.asarray(params, dtype=float)
        # Least squares even where no exact level hover exists: this only sizes the rotors.
        thrusts, _ = thrust_solution(model, hover_state(model, p), p)
        out = {}
        for q, thrust in zip(model.layout.quadrotors, thrusts, strict=True):
            k_f = float(model.body_spec(q).get("thrust_coefficient", K_F))
            out[q] = cls(min_rpm=min_rpm, max_rpm=_max_rpm(abs(float(thrust)), k_f), k_f=k_f)
        return out

    def __post_init__(self) -> None:
        if not (0.0 <= self.min_rpm < self.max_rpm and np.isfinite(self.max_rpm)):
            raise ValueError(f"need 0 <= min_rpm < max_rpm, got {self.min_rpm}, {self.max_rpm}")

    @property
    def min_force(self) -> float:
        """Thrust of one rotor at ``min_rpm`` [N]."""
        return float(rpm_to_forces(self.min_rpm, self.k_f))

    @property
    def max_force(self) -> float:
        """Thrust of one rotor at ``max_rpm`` [N]."""
        return float(rpm_to_forces(self.max_rpm, self.k_f))
