"""Linear quadratic tracking (LQT) velocity and heading controller (paper eq. 18-27).

With the typo fixes of docs/paper-notes.md the infinite-horizon LQT is

    P A + A^T P - P E P + C^T Q C = 0,   E = B R^-1 B^T,   W = C^T Q,
    u = K x + K_z z,   K = -R^-1 B^T P,   K_z = R^-1 B^T [P E - A^T]^-1 W,

where ``z`` is the desired output. The Riccati equation is solved with :func:`control.care`.

Sign conventions (checked against Table 2, which these gains reproduce to its printed digits):
``U1`` is the thrust magnitude *deviation from trim* ``U1 - m g``, positive upwards (along body
``-z``), so in the NED model ``B_long[vz, U1] = -1/m``; more thrust makes ``vz`` (down) smaller.
The paper's ``K1[0, 1] = +49.9001`` and ``Kz1[0, 1] = -49.9999`` follow from exactly this
convention: a too-large ``vz`` (sinking faster than commanded) raises the thrust. ``U2``, ``U3``,
``U4`` are the roll, pitch and yaw inputs of eq. 14 (moments ``U2 d, U3 d, U4``). The state is
taken at hover with ``psi = 0``: for another heading the velocities and the velocity reference must
be expressed in the heading-rotated frame, and the heading error ``z_psi - psi`` wrapped to
``(-pi, pi]`` by the caller.
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np

from slungload.control.quadrotor import LATE_STATES, LONG_STATES, QuadrotorParams, hover_models

# Output selections of docs/paper-notes.md: (vx, vz) of x_long and (vy, psi) of x_late.
LONG_OUTPUTS = ("vx", "vz")
LATE_OUTPUTS = ("vy", "psi")


@dataclass(frozen=True)
class LQTGains:
    """Gains of one LQT channel and the model they were designed for.

    Attributes
    ----------
    K : numpy.ndarray
        State feedback, ``n_u x n_x``.
    Kz : numpy.ndarray
        Reference feed-forward, ``n_u x n_y``.
    A, B, C : numpy.ndarray
        The linear model ``xdot = A x + B u``, ``y = C x`` used in the design.

    """

    K: np.ndarray
    Kz: np.ndarray
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray

    @property
    def closed_loop(self) -> np.ndarray:
        """Closed-loop state matrix ``A + B K``."""
        return self.A + self.B @ self.K

    def dc_gain(self) -> np.ndarray:
        """Steady-state map from a constant reference ``z`` to the output ``y = C x``.

        Returns
        -------
        numpy.ndarray
            ``-C (A + B K)^-1 B K_z``; the identity would be perfect tracking.

        """
        return -self.C @ np.linalg.solve(self.closed_loop, self.B @ self.Kz)


@dataclass(frozen=True)
class ChannelGains:
    """LQT gains of both channels: ``long`` is K1, Kz1 and ``late`` is K2, Kz2 of Table 2."""

    long: LQTGains
    late: LQTGains


def _selector(outputs: tuple[str, ...], states: tuple[str, ...]) -> np.ndarray:
    C = np.zeros((len(outputs), len(states)))
    for i, name in enumerate(outputs):
        C[i, states.index(name)] = 1.0
    return C


def _spd(M: np.ndarray, name: str) -> np.ndarray:
    M = np.atleast_2d(np.asarray(M, dtype=float))
    if M.shape[0] != M.shape[1] or not np.allclose(M, M.T):
        raise ValueError(f"{name} must be a symmetric square matrix, got {M.tolist()}")
    if np.any(np.linalg.eigvalsh(M) <= 0):
        raise ValueError(f"{name} must be positive definite, got {M.tolist()}")
    return M


def lqt_design(
    A: np.ndarray, B: np.ndarray, C: np.ndarray, Q: np.ndarray, R: np.ndarray
) -> LQTGains:
    """Design the infinite-horizon LQT gains of eq. 21-27 for one linear model.

    Parameters
    ----------
    A, B, C : numpy.ndarray
        Model ``xdot = A x + B u``, ``y = C x``; ``(A, B)`` stabilizable, ``(A, C)`` detectable.
    Q : numpy.ndarray
        Output-error weight (``n_y x n_y``), symmetric positive definite.
    R : numpy.ndarray
        Input weight (``n_u x n_u``), symmetric positive definite.

    Returns
    -------
    LQTGains
        ``K`` and ``Kz`` such that ``u = K x + Kz z``.

    Raises
    ------
    ValueError
        When the closed loop ``A + B K`` is not stable by a margin (a degenerate plant).

    """
    A, B, C = (np.atleast_2d(np.asarray(M, dtype=float)) for M in (A, B, C))
    Q, R = _spd(Q, "Q"), _spd(R, "R")
    P, _, _ = control.care(A, B, C.T @ Q @ C, R)
    Rinv_Bt = np.linalg.solve(R, B.T)
    E = B @ Rinv_Bt
    W = C.T @ Q
    K = -Rinv_Bt @ P
    closed = A + B @ K
    slowest = float(np.linalg.eigvals(closed).real.max())
    # The Riccati solution makes A + B K Hurwitz; an eigenvalue within 1e-9 of the closed
    # loop's scale of the imaginary axis is marginal in double precision (a degenerate plant,
    # such as a 1 ug quadrotor, gets -7e-7 against a scale of 1e5), and its Kz is meaningless.
    if not slowest < -1e-9 * max(1.0, float(np.linalg.norm(closed, 2))):
        raise ValueError(f"the closed loop is not stable (slowest eigenvalue {slowest:.3g} 1/s)")
    # [P E - A^T] = -(A + B K)^T is invertible because the closed loop is Hurwitz.
    Kz = Rinv_Bt @ np.linalg.solve(P @ E - A.T, W)
    return LQTGains(K=K, Kz=Kz, A=A, B=B, C=C)


def design_channels(
    params: QuadrotorParams | None = None,
    Q_long: np.ndarray | None = None,
    Q_late: np.ndarray | None = None,
    R_long: np.ndarray | None = None,
    R_late: np.ndarray | None = None,
) -> ChannelGains:
    """Design the longitudinal (vx, vz) and lateral (vy, heading) LQT controllers.

    Parameters
    ----------
    params : QuadrotorParams, optional
        Quadrotor parameters (Table 1 and ``d = 0.23`` by default).
    Q_long : numpy.ndarray, optional
        Weight on the ``(vx, vz)`` tracking error; default ``diag(1, 2500)`` (docs/paper-notes.md).
    Q_late : numpy.ndarray, optional
        Weight on the ``(vy, psi)`` tracking error; default ``diag(1, 1)``.
    R_long, R_late : numpy.ndarray, optional
        Input weights on ``(U1, U3)`` and ``(U2, U4)``; default the identity.

    Returns
    -------
    ChannelGains
        ``long`` (Table 2's K1, Kz1) and ``late`` (K2, Kz2).

    """
    lin = hover_models(params)
    weights = {"long": (np.diag([1.0, 2500.0]) if Q_long is None else Q_long, R_long),
               "late": (np.eye(2) if Q_late is None else Q_late, R_late)}
    channels = {"long": (LONG_OUTPUTS, LONG_STATES), "late": (LATE_OUTPUTS, LATE_STATES)}
    gains = {
        k: lqt_design(getattr(lin, f"A_{k}"), getattr(lin, f"B_{k}"), _selector(*channels[k]),
                      Q, np.eye(2) if R is None else R)
        for k, (Q, R) in weights.items()}
    return ChannelGains(**gains)
