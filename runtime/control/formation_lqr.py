r"""A full-formation LQR: one gain on every quadrotor, cable and the load, from the linearization.

Design
------
The model is linearized at hover (heading 0) in minimal coordinates (:mod:`slungload.linearize`),
with the rotor inputs (thrust and body torques of every quadrotor) as inputs.  That pair is not
controllable: a cable's spin about its own axis feels no force or torque (both ends and its
centre of mass are on the axis and its inertia is axisymmetric), and a load hung from points on
one line through its centre (star1: one point above it; two_quad: two points on its y axis)
cannot be turned about that line.  :func:`controllable_subspace` finds the controllable subspace
with an orthogonal staircase (block Krylov with re-orthogonalization and a rank tolerance), and
the LQR is designed on the system restricted to it (``V^T A V``, ``V^T B``, ``V^T Q V``): a
minimal realization of the rotor-to-state map, stabilizable by construction.  The gain on the
full minimal state is ``K = K_r V^T``: it ignores the uncontrollable spins.

Tracking
--------
``leader_ref`` gives a world (NED) velocity ``(vx, vy, vz)`` and heading ``psi`` for the
formation.  The controller integrates the reference position of the root (the load) from the
reference velocity (held between calls), and regulates the error to the hover trim rotated to
``psi`` and moved to that position.  By the symmetry of the model about the vertical (gravity
along z, isotropic horizontal drag), the heading-0 gain applies at any heading once world
position and velocity errors are rotated into the heading frame; attitude errors and rates are
body-frame and need no rotation.  A moving reference needs a steady tilt against drag: the
linearized steady state for the reference velocity, ``A z_ss + B du_ss = 0`` with the velocity
part of ``z_ss`` equal to the reference (minimum-norm solution), is fed forward:
``u = u_trim + du_ss - K (z - z_ss)``.  It is exact to first order in the speed.

The attitude error of a body whose spin is uncontrollable is taken without that spin
(swing-twist decomposition about the spin axis): such a body may spin freely at any angle
without disturbing the controller.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

from slungload.derive.errors import UserError
from slungload.linearize import Linearization, linearize, minimal_size
from slungload.model.core import Model
from slungload.rotation import quat_conj, quat_log, quat_mul, quat_rotate, yaw_quat
from slungload.trim import Trim, hover

RANK_TOL = 1e-9
"""Relative tolerance of the controllability staircase (singular values below this times the
norm of ``[A, B]`` count as zero)."""


def rotor_inputs(model: Model) -> np.ndarray:
    """Slots of every quadrotor's thrust, tx, ty, tz in the model input vector."""
    L = model.layout
    return np.array([L.input_index(f"{q}.{c}") for q in L.quadrotors
                     for c in ("thrust", "tx", "ty", "tz")], dtype=int)


def controllable_subspace(A: np.ndarray, B: np.ndarray,
                          tol: float = RANK_TOL) -> tuple[np.ndarray, np.ndarray]:
    """Orthonormal bases of the controllable subspace of ``(A, B)`` and of its complement.

    The staircase algorithm: start from the range of ``B``, add the part of ``A`` times the
    last block that is new (orthogonalized twice), keep directions whose singular value
    exceeds ``tol`` times ``||[A, B]||``, stop when nothing new appears.  Unlike the rank of the
    Kalman matrix ``[B, AB, A^2 B, ...]``, whose columns grow like powers of ``||A||`` and
    whose condition number is astronomical for 50 states, every step here is orthogonal.

    Returns
    -------
    V : numpy.ndarray
        (n, r) orthonormal basis of the controllable subspace.
    U : numpy.ndarray
        (n, n - r) orthonormal basis of its orthogonal complement.
    """
    n = A.shape[0]
    scale = np.linalg.norm(np.hstack([A, B]), 2)

    def new_directions(W: np.ndarray, V: np.ndarray) -> np.ndarray:
        for _ in range(2):
            W = W - V @ (V.T @ W)
        if W.size == 0:
            return W
        Uw, s, _ = np.linalg.svd(W, full_matrices=False)
        return Uw[:, s > tol * scale]

    V = new_directions(B, np.zeros((n, 0)))
    block = V
    while block.shape[1] and V.shape[1] < n:
        block = new_directions(A @ block, V)
        V = np.hstack([V, block])
    full = np.linalg.svd(V, full_matrices=True)[0] if V.shape[1] else np.eye(n)
    return V, full[:, V.shape[1]:]


def uncontrollable_modes(A: np.ndarray, B: np.ndarray,
                         tol: float = 1e-8) -> list[tuple[complex, int]]:
    """PBH test: eigenvalues ``lam`` where ``[A - lam I, B]`` loses rank, with the rank loss.

    The rank loss is the number of singular values of ``[A - lam I, B]`` below ``tol`` times
    ``||[A, B]||``; repeated eigenvalues are tested once.
    """
    n = A.shape[0]
    scale = np.linalg.norm(np.hstack([A, B]), 2)
    out: list[tuple[complex, int]] = []
    for lam in np.linalg.eigvals(A):
        if any(abs(lam - seen) <= 1e-6 * (1 + abs(lam)) for seen, _ in out):
            continue
        s = np.linalg.svd(np.hstack([A - lam * np.eye(n), B]), compute_uv=False)
        loss = int(np.sum(s < tol * scale))
        if loss:
            out.append((complex(lam), loss))
    return out


def spin_axes(model: Model, U: np.ndarray, tol: float = 1e-6) -> dict[str, np.ndarray]:
    """Bodies whose rotation about a body axis is uncontrollable, with that unit axis.

    A body ``b`` spins uncontrollably about ``n`` when the attitude direction ``n`` of ``b``
    lies in the uncontrollable subspace ``span(U)``.
    """
    L = model.layout
    out: dict[str, np.ndarray] = {}
    for k, b in enumerate(L.bodies):
        block = U[3 + 3 * k:6 + 3 * k]
        if block.size == 0:
            continue
        left, s, _ = np.linalg.svd(block, full_matrices=False)
        if s[0] > 1 - tol:
            axis = left[:, 0]
            out[b] = axis / np.linalg.norm(axis)
    return out


def _despin(q_err: np.ndarray, axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Swing-twist split ``q_err = swing (x) twist`` about ``axis``; returns (swing, twist)."""
    proj = float(np.dot(q_err[1:], axis))
    twist = np.concatenate([[q_err[0]], proj * axis])
    norm = np.linalg.norm(twist)
    twist = np.array([1.0, 0.0, 0.0, 0.0]) if norm < 1e-12 else twist / norm
    return quat_mul(q_err, quat_conj(twist)), twist


def _rz(psi: float) -> np.ndarray:
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def default_weights(model: Model) -> tuple[np.ndarray, np.ndarray]:
    """Bryson-rule weights: 1 m, 0.2 rad, 1 m/s, 2 rad/s on the state; 2 N, 0.1 N m inputs.

    Elastic joints: 1 cm of stretch and 1 m/s of stretch rate.
    """
    nb, ns = len(model.layout.bodies), len(model.layout.sliders)
    q = np.concatenate([np.full(3, 1.0), np.full(3 * nb, 1 / 0.2**2), np.full(3, 1.0),
                        np.full(3 * nb, 1 / 2.0**2), np.full(ns, 1 / 0.01**2), np.ones(ns)])
    r = np.tile([1 / 2.0**2, 1 / 0.1**2, 1 / 0.1**2, 1 / 0.1**2], len(model.layout.quadrotors))
    return np.diag(q), np.diag(r)


@dataclass
class FormationLQR:
    """Full-formation LQR with formation velocity and heading tracking (module docstring).

    Build it with :func:`design`.  :meth:`control` holds state between calls (the reference
    position and the time of the last call); :meth:`reset` starts over.

    Attributes
    ----------
    model : Model
        The plant model.
    trim : Trim
        Hover trim (heading 0) the design is linearized at.
    lin : Linearization
        Its linearization (all model inputs).
    K : numpy.ndarray
        Gain (n_rotor, nz) on the minimal state error.
    V : numpy.ndarray
        Basis of the controllable subspace the LQR was designed on.
    spins : dict
        Bodies with an uncontrollable spin and its body axis (attitude errors ignore it).
    position : numpy.ndarray or None
        Current reference position of the root [m, world NED]; ``None`` until the first call
        (then the root's position at that call) unless given.
    """

    model: Model
    trim: Trim
    lin: Linearization
    K: np.ndarray
    V: np.ndarray
    K_reduced: np.ndarray
    spins: dict[str, np.ndarray]
    rotor: np.ndarray
    ss_state: np.ndarray
    ss_input: np.ndarray
    position: np.ndarray | None = None
    _t: float | None = field(default=None, repr=False)
    _v: np.ndarray = field(default_factory=lambda: np.zeros(3), repr=False)
    _p0: np.ndarray | None = field(default=None, repr=False)

    def reset(self, position: np.ndarray | None = None) -> None:
        """Forget the reference; the next call starts it at ``position`` (or the state's)."""
        self._p0 = None if position is None else np.asarray(position, dtype=float).copy()
        self.position = None if position is None else self._p0.copy()
        self._t = None
        self._v = np.zeros(3)

    @property
    def closed_loop_eigenvalues(self) -> np.ndarray:
        """Eigenvalues of the LQR loop on the controllable subspace (all stable)."""
        A = self.V.T @ self.lin.A @ self.V
        B = self.V.T @ self.lin.B[:, self.rotor]
        return np.linalg.eigvals(A - B @ self.K_reduced)

    def error(self, x: np.ndarray, position: np.ndarray, psi: float) -> np.ndarray:
        """Minimal-coordinate deviation of ``x`` from the hover trim at ``position``, ``psi``.

        World vectors are rotated into the heading frame; attitude errors are body-frame
        rotation vectors with uncontrollable spins removed; rates are despun likewise.
        """
        L = self.model.layout
        nb = len(L.bodies)
        xt = self.trim.x
        Rt = _rz(psi).T
        z = np.zeros(minimal_size(self.model))
        z[0:3] = Rt @ (x[0:3] - position)
        ns = len(L.sliders)
        if ns:  # stretches and their rates: plain differences (slot order is the same)
            z[len(z) - 2 * ns:] = x[L.nx - 2 * ns:] - xt[L.nx - 2 * ns:]
        v0 = 3 + 4 * nb
        z[3 + 3 * nb:6 + 3 * nb] = Rt @ x[v0:v0 + 3]
        yaw = yaw_quat(psi)
        for k, (b, i) in enumerate(zip(L.bodies, L.quaternion_slots, strict=True)):
            q = x[i:i + 4] / np.linalg.norm(x[i:i + 4])
            q_err = quat_mul(quat_conj(quat_mul(yaw, xt[i:i + 4])), q)
            w = np.asarray(x[v0 + 3 + 3 * k:v0 + 6 + 3 * k], dtype=float)
            if b in self.spins:
                axis = self.spins[b]
                q_err, twist = _despin(q_err, axis)
                w = quat_rotate(twist, w)
                w = w - np.dot(w, axis) * axis
            z[3 + 3 * k:6 + 3 * k] = quat_log(q_err)
            z[6 + 3 * nb + 3 * k:9 + 3 * nb + 3 * k] = w
        return z

    def control(self, t: float, x: np.ndarray, leader_ref: Mapping[str, float]) -> np.ndarray:
        """Full model input at time ``t`` for state ``x`` and the formation reference.

        Parameters
        ----------
        t : float
            Time [s]; the reference position advances by the previous reference velocity
            times the time since the last call.
        x : numpy.ndarray
            Full model state.
        leader_ref : mapping
            ``vx``, ``vy``, ``vz`` (world NED velocity reference [m/s]) and ``psi`` (heading
            [rad]); missing keys are 0.

        Returns
        -------
        numpy.ndarray
            Full input vector: trim thrusts plus feedback on the rotor inputs, external
            forces zero.
        """
        unknown = set(leader_ref) - {"vx", "vy", "vz", "psi"}
        if unknown:
            raise UserError(f"unknown leader reference keys {sorted(unknown)}; use vx, vy, vz, "
                            "psi")
        v_ref = np.array([float(leader_ref.get(k, 0.0)) for k in ("vx", "vy", "vz")])
        psi = float(leader_ref.get("psi", 0.0))
        x = np.asarray(x, dtype=float)
        if self._t is None:
            self.position = (x[0:3].copy() if self._p0 is None else self._p0.copy())
        else:
            self.position = self.position + self._v * (t - self._t)
        self._t, self._v = float(t), v_ref
        v_h = _rz(psi).T @ v_ref
        z = self.error(x, self.position, psi)
        z_ss = self.ss_state @ v_h
        u = self.trim.u.copy()
        u[self.rotor] += self.ss_input @ v_h - self.K @ (z - z_ss)
        return u


def design(model: Model, params: np.ndarray | None = None, *, Q: np.ndarray | None = None,
           R: np.ndarray | None = None, position: np.ndarray | None = None) -> FormationLQR:
    """Design the full-formation LQR at hover.

    Parameters
    ----------
    model : Model
        The plant model.
    params : numpy.ndarray, optional
        Parameters (model defaults if omitted).
    Q : numpy.ndarray, optional
        State weight (nz, nz) on the minimal state; :func:`default_weights` if omitted.
    R : numpy.ndarray, optional
        Input weight (n_rotor, n_rotor) on thrust, tx, ty, tz of every quadrotor in order.
    position : numpy.ndarray, optional
        Initial reference position of the root; by default the root's position at the first
        :meth:`FormationLQR.control` call.

    Returns
    -------
    FormationLQR
        The controller.
    """
    trim = hover(model, params)
    lin = linearize(model, trim)
    rotor = rotor_inputs(model)
    A, B = lin.A, lin.B[:, rotor]
    Q0, R0 = default_weights(model)
    Q = Q0 if Q is None else np.asarray(Q, dtype=float)
    R = R0 if R is None else np.asarray(R, dtype=float)
    n, m = B.shape
    if Q.shape != (n, n) or R.shape != (m, m):
        raise UserError(f"LQR weights must be Q {n}x{n} and R {m}x{m}, got {Q.shape} and "
                        f"{R.shape}", model.layout.name)
    if not (np.allclose(Q, Q.T) and np.linalg.eigvalsh(Q).min() >= -1e-12
            and np.allclose(R, R.T) and np.linalg.eigvalsh(R).min() > 0):
        raise UserError("LQR weights: Q must be symmetric positive semi-definite and R "
                        "symmetric positive definite", model.layout.name)
    V, U = controllable_subspace(A, B)
    Ar, Br, Qr = V.T @ A @ V, V.T @ B, V.T @ Q @ V
    P = scipy.linalg.solve_continuous_are(Ar, Br, Qr, R)
    Kr = np.linalg.solve(R, Br.T @ P)
    K = Kr @ V.T
    # Linear steady state per unit heading-frame velocity: acceleration rows of A z + B du = 0
    # with the velocity part of z given, position and rates zero; minimum-norm in the attitude
    # errors and inputs.
    # Elastic joints: stretches are shape unknowns like the attitudes, stretch accelerations
    # equations.
    nb, ns = len(model.layout.bodies), len(model.layout.sliders)
    att = np.r_[3:3 + 3 * nb, n - 2 * ns:n - ns]
    vel = np.arange(3 + 3 * nb, 6 + 3 * nb)
    acc = np.r_[3 + 3 * nb:6 + 6 * nb, n - ns:n]
    M = np.hstack([A[np.ix_(acc, att)], B[acc]])
    sol = np.linalg.lstsq(M, -A[np.ix_(acc, vel)], rcond=None)[0]
    ss_state = np.zeros((n, 3))
    ss_state[att] = sol[:len(att)]
    ss_state[vel] = np.eye(3)
    ss_input = sol[len(att):]
    ctrl = FormationLQR(model, trim, lin, K, V, Kr, spin_axes(model, U), rotor, ss_state,
                        ss_input)
    ctrl.reset(position)
    return ctrl
