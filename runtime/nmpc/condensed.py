"""The real-time iteration's QP condensed onto the rotor thrusts, for a dense solver.

The state steps follow from the thrust steps through the linearised dynamics,
``dx_{k+1} = A_k dx_k + B_k df_k + d_k`` from ``dx_0 = 0``, so ``dx = Gam df + e``: the QP in
``df`` alone (``N nf`` unknowns: 80 for two_quad, 120 for three_quad) has the Hessian
``T^T H T`` of the stages' Gauss-Newton blocks, one dense matrix product per term on NumPy's
BLAS, and the path constraints ``g + Gx dx + Gf df >= 0`` become dense rows in ``df``.  An
active-set solver (DAQP, shipped in the CasADi wheel) then solves it warm from few active
constraints.  :mod:`slungload.nmpc.qp` keeps the sparse stage-wise form for HPIPM; ``[nmpc]
qp_solver`` chooses, and ``slungload bench --parts nmpc`` times both (README).
"""

from __future__ import annotations

import time
from typing import Any

import casadi as ca
import numpy as np

from slungload.nmpc.calls import Buffered
from slungload.nmpc.qp import QPResult


class CondensedQP:
    """Condense and solve the step of ``N`` stages with DAQP.

    ``nx`` states, ``nf`` thrusts and ``ng`` constraint rows per stage; the same interface as
    :class:`~slungload.nmpc.qp.StageQP`.
    """

    def __init__(self, N: int, nx: int, nf: int, ng: int, iterations: int):
        self.N, self.nx, self.nf, self.ng = N, nx, nf, ng
        self.nv = N * nf
        self.solver = ca.conic("nmpc_dense_qp", "daqp",
                               {"h": ca.Sparsity.dense(self.nv, self.nv),
                                "a": ca.Sparsity.dense(N * ng, self.nv)},
                               {"error_on_fail": False, "daqp": {"iter_limit": 50 * iterations}})
        self.call = Buffered(self.solver)
        self.last: tuple[np.ndarray, np.ndarray] | None = None

    def solve(self, parts: dict[str, np.ndarray], defects: np.ndarray, g: np.ndarray,
              lbf: np.ndarray, ubf: np.ndarray, constrained: bool = True) -> QPResult:
        """Condense the stages' blocks (``parts``: stacked per stage) and solve for ``df``."""
        N, nx, nf, nv = self.N, self.nx, self.nf, self.nv
        A, B, H, q = parts["A"], parts["B"], parts["H"], parts["q"]
        Gam = np.zeros((N + 1, nx, nv))
        e = np.zeros((N + 1, nx))
        for k in range(N):
            c = k * nf
            Gam[k + 1, :, :c] = A[k] @ Gam[k, :, :c]
            Gam[k + 1, :, c:c + nf] = B[k]
            e[k + 1] = A[k] @ e[k] + defects[k]
        Hxx, Hxf, Hff = H[:, :nx, :nx], H[:, :nx, nx:], H[:, nx:, nx:]
        G = Gam[:N]
        W = Hxx @ G
        Hc = G.reshape(N * nx, nv).T @ W.reshape(N * nx, nv)
        Hc += Gam[N].T @ parts["H_terminal"] @ Gam[N]
        cross = np.transpose(G, (0, 2, 1)) @ Hxf  # (N, nv, nf)
        y = np.einsum("kab,kb->ka", Hxx, e[:N]) + q[:, :nx]
        gc = G.reshape(N * nx, nv).T @ y.ravel()
        gc += Gam[N].T @ (parts["H_terminal"] @ e[N] + parts["q_terminal"])
        gf = np.einsum("kab,ka->kb", Hxf, e[:N]) + q[:, nx:]
        for k in range(N):
            s = slice(k * nf, (k + 1) * nf)
            Hc[:, s] += cross[k]
            Hc[s, :] += cross[k].T
            Hc[s, s] += Hff[k]
        gc += gf.ravel()
        C = parts["Gx"] @ G  # (N, ng, nv)
        for k in range(N):
            C[k, :, k * nf:(k + 1) * nf] += parts["Gf"][k]
        lower = -g - np.einsum("kgx,kx->kg", parts["Gx"], e[:N])
        if not constrained:
            lower = np.full_like(lower, -np.inf)
        t0 = time.perf_counter()
        v = self.call(0.5 * (Hc + Hc.T), gc, C.reshape(-1, nv), lower.ravel(), np.inf,
                      np.ravel(lbf), np.ravel(ubf))[0].ravel()
        wall = time.perf_counter() - t0
        stats = self.call.stats()
        ok = bool(stats.get("success", False)) and bool(np.all(np.isfinite(v)))
        dX = (Gam @ v) + e if ok else np.zeros((N + 1, nx))
        self.last = (dX, v.reshape(N, nf))
        return QPResult(v, ok, str(stats.get("return_status", "unknown")),
                        int(stats.get("iter_count", -1)), wall)

    def split(self, w: Any) -> tuple[np.ndarray, np.ndarray]:
        """``dX (N+1, nx)`` and ``dF (N, nf)`` of the last solve."""
        return self.last
