"""The real-time iteration's QP in the stage-wise layout HPIPM solves, and its solver.

Variables, stage by stage: ``[dx_0, df_0, dx_1, df_1, ..., dx_N]``: the state and rotor-thrust
steps from the linearisation point.  Constraints, in the order CasADi's HPIPM interface
requires, ``[gap_0, lincon_0, gap_1, lincon_1, ...]``:

- ``gap_k``: ``A_k dx_k + B_k df_k - dx_{k+1} = x_{k+1} - step(x_k, f_k)`` (multiple shooting);
- ``lincon_k``: ``g_k + Gx_k dx_k + Gf_k df_k >= 0`` (the path constraints).

Bounds fix ``dx_0 = 0`` (the first node *is* the measured state) and keep ``f + df`` within the
rotor limits.  The cost is ``1/2 w^T H w + q^T w`` from the stages' Gauss-Newton blocks.  The
sparse matrices are assembled by one precomputed permutation of the stages' dense blocks into
their compressed-column nonzeros: no per-step Python loop over stages.
:mod:`slungload.nmpc.condensed` solves the same QP condensed onto ``df``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

INFINITY = 1e4
"""What HPIPM gets for an infinite bound (see :class:`StageQP`)."""


@dataclass
class QPResult:
    """One QP solve: the step, whether HPIPM succeeded, its iterations and time."""

    w: np.ndarray
    success: bool
    status: str
    iterations: int
    wall_s: float


class _Pattern:
    """Triplets of named dense (or diagonal) blocks, compressed to CSC with a permutation."""

    def __init__(self, shape: tuple[int, int]):
        self.shape = shape
        self.rows: list[np.ndarray] = []
        self.cols: list[np.ndarray] = []
        self.tags: list[tuple[str, int]] = []  # block kind, entries
        self.sizes: dict[str, int] = {}

    def add(self, kind: str, row: int, col: int, nrow: int, ncol: int, diagonal: bool = False,
            stage: int = 0) -> None:
        """A block at ``(row, col)``; ``kind``'s values come stage after stage, column-major."""
        if diagonal:
            r = c = np.arange(nrow)
        else:
            c, r = np.meshgrid(np.arange(ncol), np.arange(nrow), indexing="ij")
            r, c = r.ravel(), c.ravel()  # column-major within the block
        self.rows.append(row + r)
        self.cols.append(col + c)
        self.sizes[kind] = self.sizes.get(kind, 0) + r.size
        self.tags.append((kind, r.size))

    def compress(self) -> tuple[Any, dict[str, np.ndarray]]:
        """The CasADi sparsity and, per kind, where its values go in the nonzeros."""
        rows, cols = np.concatenate(self.rows), np.concatenate(self.cols)
        order = np.lexsort((rows, cols))
        position = np.empty_like(order)
        position[order] = np.arange(order.size)
        colind = np.searchsorted(cols[order], np.arange(self.shape[1] + 1))
        sp = ca.Sparsity(self.shape[0], self.shape[1], colind.tolist(), rows[order].tolist())
        where: dict[str, list[np.ndarray]] = {}
        start = 0
        for kind, n in self.tags:
            where.setdefault(kind, []).append(position[start:start + n])
            start += n
        return sp, {k: np.concatenate(v) for k, v in where.items()}


class StageQP:
    """The structured QP of ``N`` stages and its HPIPM solver (module docstring).

    Parameters
    ----------
    N, nx, nf, ng : int
        Stages, states, rotor thrusts and constraint rows per stage.
    iterations : int
        HPIPM's iteration limit.
    """

    def __init__(self, N: int, nx: int, nf: int, ng: int, iterations: int):
        self.N, self.nx, self.nf, self.ng = N, nx, nf, ng
        nu = nf
        self.n_stage = nx + nu
        self.nw = N * self.n_stage + nx
        self.nc = N * (nx + ng)
        H = _Pattern((self.nw, self.nw))
        A = _Pattern((self.nc, self.nw))
        nxf = nx + nf
        for k in range(N):
            c0, r0 = k * self.n_stage, k * (nx + ng)
            H.add("stage", c0, c0, nxf, nxf, stage=k)
            A.add("A", r0, c0, nx, nx, stage=k)
            A.add("B", r0, c0 + nx, nx, nf, stage=k)
            A.add("next", r0, c0 + self.n_stage, nx, nx, diagonal=True, stage=k)
            A.add("Gx", r0 + nx, c0, ng, nx, stage=k)
            A.add("Gf", r0 + nx, c0 + nx, ng, nf, stage=k)
        H.add("terminal", N * self.n_stage, N * self.n_stage, nx, nx)
        self.H_sp, self.H_at = H.compress()
        self.A_sp, self.A_at = A.compress()
        self.H_nz = np.zeros(self.H_sp.nnz())
        self.A_nz = np.zeros(self.A_sp.nnz())
        self.A_nz[self.A_at["next"]] = -1.0
        self.g = np.zeros(self.nw)
        self.lba = np.zeros(self.nc)
        self.uba = np.zeros(self.nc)
        lin = np.concatenate([np.arange(k * (nx + ng) + nx, (k + 1) * (nx + ng))
                              for k in range(N)]) if ng else np.zeros(0, dtype=int)
        self.uba[lin] = np.inf
        self.lincon = lin
        self.gap = np.setdiff1d(np.arange(self.nc), lin)
        idx = np.arange(self.nw)
        stage_pos = idx[:N * self.n_stage] % self.n_stage
        self.x_idx = np.concatenate([idx[:N * self.n_stage][stage_pos < nx],
                                     idx[N * self.n_stage:]])
        self.f_idx = idx[:N * self.n_stage][stage_pos >= nx]
        # CasADi hands HPIPM every infinite bound as +-"inf" (default 1e8), and the interior
        # point then fails to converge (measured: 300 iterations, status 1, on the first step
        # of paper-two-quad-nmpc; 6 iterations with 1e4).  1e4 (N, m, rad, per second) is far
        # beyond any bound a formation step can reach.
        opts = {"N": N, "nx": [nx] * (N + 1), "nu": [nu] * N + [0], "ng": [ng] * N + [0],
                "error_on_fail": False, "print_problem": False, "inf": INFINITY,
                "hpipm": {"iter_max": int(iterations), "mode": "balance", "warm_start": 0}}
        self.solver = ca.conic("nmpc_qp", "hpipm", {"h": self.H_sp, "a": self.A_sp}, opts)
        # Called the ordinary way: through a function buffer (slungload.nmpc.calls) HPIPM
        # returns its first solution again at every later call (measured on a 3-variable
        # OCP; DAQP and qrqp do not), so its matrices go in as DM (about 4 ms per 25,000
        # nonzeros on this machine, in "rest").

    def solve(self, parts: dict[str, np.ndarray], defects: np.ndarray, g: np.ndarray,
              lbf: np.ndarray, ubf: np.ndarray, constrained: bool = True) -> QPResult:
        """Solve for the step.

        Parameters
        ----------
        parts : dict
            Per stage, stacked on the first axis: ``H`` ``(N, nx + nf, nx + nf)``, ``q``
            ``(N, nx + nf)``, ``A``, ``B``, ``Gx``, ``Gf``; and ``H_terminal``, ``q_terminal``.
        defects : numpy.ndarray
            ``(N, nx)``: ``step(x_k, f_k) - x_{k+1}``.
        g : numpy.ndarray
            ``(N, ng)`` constraint values at the linearisation point.
        lbf, ubf : numpy.ndarray
            ``(N, nf)`` bounds on ``df``.
        constrained : bool
            False: the path constraints are dropped (the fallback of an infeasible horizon).
        """
        def column_major(M: np.ndarray) -> np.ndarray:
            return np.transpose(M, (0, 2, 1)).ravel()

        self.H_nz[self.H_at["stage"]] = column_major(parts["H"])
        self.H_nz[self.H_at["terminal"]] = parts["H_terminal"].ravel("F")
        for kind in ("A", "B", "Gx", "Gf"):
            self.A_nz[self.A_at[kind]] = column_major(parts[kind])
        N, nx, nf = self.N, self.nx, self.nf
        grad = self.g
        grad[self.x_idx[:N * nx].reshape(N, nx)] = parts["q"][:, :nx]
        grad[self.f_idx.reshape(N, nf)] = parts["q"][:, nx:]
        grad[self.x_idx[N * nx:]] = parts["q_terminal"]
        gap = -np.asarray(defects).ravel()
        self.lba[self.gap] = gap
        self.uba[self.gap] = gap
        self.lba[self.lincon] = -np.asarray(g).ravel() if constrained else -np.inf
        lbx = np.full(self.nw, -np.inf)
        ubx = np.full(self.nw, np.inf)
        lbx[self.x_idx[:nx]] = ubx[self.x_idx[:nx]] = 0.0
        lbx[self.f_idx] = np.asarray(lbf).ravel()
        ubx[self.f_idx] = np.asarray(ubf).ravel()
        t0 = time.perf_counter()
        out = self.solver(h=ca.DM(self.H_sp, self.H_nz), g=grad,
                          a=ca.DM(self.A_sp, self.A_nz), lba=self.lba, uba=self.uba,
                          lbx=lbx, ubx=ubx)
        wall = time.perf_counter() - t0
        stats = self.solver.stats()
        w = np.asarray(out["x"]).ravel()
        ok = bool(stats.get("success", False)) and bool(np.all(np.isfinite(w)))
        return QPResult(w, ok, str(stats.get("return_status", "unknown")),
                        int(stats.get("iter_count", -1)), wall)

    def split(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``dX (N+1, nx)`` and ``dF (N, nf)`` of a solution."""
        return (w[self.x_idx].reshape(self.N + 1, self.nx),
                w[self.f_idx].reshape(self.N, self.nf))
