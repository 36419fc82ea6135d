"""The real-time iteration: one Gauss-Newton QP step per control period, warm-started.

Every period: shift the previous solution by the period (linear interpolation between nodes,
quaternions renormalised), put the measured state at the first node, evaluate the compiled
stages there (:mod:`slungload.nmpc.horizon`), solve the QP (:mod:`slungload.nmpc.condensed`
or :mod:`slungload.nmpc.qp`) and take its full step.  Two fallbacks, each counted per flight:

- *relaxed*: the QP with the path constraints has no solution (the horizon cannot keep every
  tension and separation) or its solver fails; the same QP without them is solved and flown;
- *kept*: that fails too (or gives a non-finite step); the shifted previous solution is kept
  as it is and its first input flown.

Sensitivities: the node points move by a tenth of an interval per period, so a node's
``A, B`` from ``refresh - 1`` periods ago differ from fresh ones by ``refresh - 1`` tenths of
what the frozen Jacobian already neglects over a whole interval (:func:`~slungload.planning.
dynamics.frozen_step_function`).  Each step recomputes node 0's (the new measurement) and
every ``refresh``-th node's in turn, and keeps the rest; the first step computes all.

Times per step are kept in three parts: the compiled model and Jacobian evaluation, the QP
solve (HPIPM through CasADi's ``conic``) and the rest (shift, references, assembly, Python).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from slungload.nmpc.calls import Buffered
from slungload.nmpc.condensed import CondensedQP
from slungload.nmpc.horizon import Horizon, refreshed
from slungload.nmpc.qp import StageQP


@dataclass
class StepTimes:
    """Wall times of every control step [s], by part, and the outcome counters."""

    model: list[float] = field(default_factory=list)
    qp: list[float] = field(default_factory=list)
    total: list[float] = field(default_factory=list)
    qp_iterations: list[int] = field(default_factory=list)
    relaxed: int = 0  # steps flown without the path constraints (the QP with them failed)
    failures: int = 0  # steps that kept the previous solution (both QPs failed)
    failure_status: dict[str, int] = field(default_factory=dict)


class RealTimeIteration:
    """The NMPC's iteration state: the current horizon guess and how each step went.

    Parameters
    ----------
    horizon : Horizon
        The compiled stage functions.
    qp : CondensedQP or StageQP
        The QP and its solver.
    params : numpy.ndarray
        The NMPC model's parameters.
    interval : float
        Shooting interval [s].
    rotor_bounds : tuple of numpy.ndarray
        Least and largest thrust of every rotor [N].
    weights : tuple of numpy.ndarray
        ``Lq`` (nz x nz), ``Lr`` (4 per quadrotor) and ``Lp`` (nz x nz): residual scalings.
    quaternion_slots : sequence of int
        Where the model state holds quaternions.
    refresh : int
        Steps between two recomputations of a node's sensitivities (1: every step).
    """

    def __init__(self, horizon: Horizon, qp: CondensedQP | StageQP, params: np.ndarray,
                 interval: float,
                 rotor_bounds: tuple[np.ndarray, np.ndarray],
                 weights: tuple[np.ndarray, np.ndarray, np.ndarray],
                 quaternion_slots: tuple[int, ...], refresh: int = 1):
        self.hz, self.qp = horizon, qp
        self.params = np.asarray(params, dtype=float)
        self.h = float(interval)
        self.lo, self.hi = (np.asarray(b, dtype=float) for b in rotor_bounds)
        self.Lq, self.Lr, self.Lp = weights
        self.quats = tuple(quaternion_slots)
        self.X: np.ndarray | None = None
        self.F: np.ndarray | None = None
        self.times = StepTimes()
        self.refresh = int(refresh)
        self.A: np.ndarray | None = None  # (N, nx, nx), (N, nx, nf): the kept sensitivities
        self.B: np.ndarray | None = None
        self.count = 0
        self._stages, self._terminal = Buffered(horizon.stages), Buffered(horizon.terminal)
        self._sensitivities = {n: Buffered(f) for n, f in horizon.sensitivities.items()}

    def start(self, X: np.ndarray, F: np.ndarray) -> None:
        """Set the first guess: node states ``(N+1, nx)`` and thrusts ``(N, nf)``."""
        self.X, self.F = np.array(X, dtype=float), np.array(F, dtype=float)

    def _normalise(self, X: np.ndarray) -> np.ndarray:
        for i in self.quats:
            X[:, i:i + 4] /= np.linalg.norm(X[:, i:i + 4], axis=1, keepdims=True)
        return X

    def shift(self, fraction: float) -> None:
        """Move the guess ``fraction`` of an interval later (the last node extrapolated)."""
        X, F = self.X, self.F
        Xn = np.vstack([X[1:], 2 * X[-1] - X[-2]])
        Fn = np.vstack([F[1:], F[-1:]])
        self.X = self._normalise((1 - fraction) * X + fraction * Xn)
        self.F = (1 - fraction) * F + fraction * Fn

    def step(self, x: np.ndarray, Xref: np.ndarray, Uref: np.ndarray) -> np.ndarray:
        """One iteration from the measured state ``x``; returns the rotor thrusts to fly."""
        t0 = time.perf_counter()
        hz, qp = self.hz, self.qp
        self.X[0] = x
        X, F = self.X, self.F
        N, nx, nf = len(F), hz.nx, hz.nf
        t1 = time.perf_counter()
        xplus, g, Gx, Gf, H, q = self._stages(X[:-1].T, F.T, Xref[:-1].T, Uref.T, self.params,
                                              self.h, hz.constants, self.Lq, self.Lr)
        Ht, qt = self._terminal(X[-1], Xref[-1], self.Lp)

        def stacked(M: np.ndarray, cols: int) -> np.ndarray:
            return M.reshape(M.shape[0], -1, cols).transpose(1, 0, 2)

        if self.A is None or self.refresh == 1:
            A, B = self._sensitivities[N](X[:-1].T, F.T, self.params, self.h)
            self.A, self.B = stacked(A, nx), stacked(B, nf)
        else:
            nodes = refreshed(N, self.refresh, self.count)
            A, B = self._sensitivities[len(nodes)](X[nodes].T, F[nodes].T, self.params, self.h)
            self.A[nodes] = stacked(A, nx)
            self.B[nodes] = stacked(B, nf)
        self.count += 1
        t_model = time.perf_counter() - t1
        parts = {"A": self.A, "B": self.B, "Gx": stacked(Gx, nx),
                 "Gf": stacked(Gf, nf), "H": stacked(H, nx + nf), "q": q.T,
                 "H_terminal": Ht, "q_terminal": qt.ravel()}
        defects = xplus.T - X[1:]
        lbf, ubf = self.lo - F, self.hi - F
        res = qp.solve(parts, defects, g.T, lbf, ubf)
        times = self.times
        wall_qp = res.wall_s
        if not res.success:
            status = res.status
            res = qp.solve(parts, defects, g.T, lbf, ubf, constrained=False)
            wall_qp += res.wall_s
            if res.success:
                times.relaxed += 1
            else:
                times.failures += 1
            times.failure_status[status] = times.failure_status.get(status, 0) + 1
        if res.success:
            dX, dF = qp.split(res.w)
            self.X = self._normalise(X + dX)
            self.F = np.clip(F + dF, self.lo, self.hi)
        times.model.append(t_model)
        times.qp.append(wall_qp)
        times.qp_iterations.append(res.iterations)
        times.total.append(time.perf_counter() - t0)
        return self.F[0].copy()
