"""Calling CasADi functions on NumPy arrays without building ``DM`` objects.

A ``DM`` built from a NumPy array of 25,000 numbers, or turned back into one, goes element by
element through Python: measured 4 ms per QP matrix and 0.5 ms per output on two_quad, more
than the compiled stages themselves.  CasADi's function buffers (``Function.buffer``) read and
write NumPy memory directly; this wraps one with arrays allocated once.
"""

from __future__ import annotations

from typing import Any

import numpy as np


class Buffered:
    """``f`` called on NumPy arrays: inputs copied into fixed buffers, outputs dense arrays.

    Parameters
    ----------
    f : casadi.Function
        Any CasADi function (an external from the compile cache, a QP solver).
    """

    def __init__(self, f: Any):
        self.f = f
        self.buffer, self.trigger = f.buffer()
        self.args = [np.zeros(f.nnz_in(i)) for i in range(f.n_in())]
        self.res = [np.zeros(f.nnz_out(i)) for i in range(f.n_out())]
        for i, a in enumerate(self.args):
            self.buffer.set_arg(i, memoryview(a))
        for i, r in enumerate(self.res):
            self.buffer.set_res(i, memoryview(r))
        self.shapes = [f.size_out(i) for i in range(f.n_out())]
        self.where = []  # (rows, cols) of each output's nonzeros, None when dense
        for i in range(f.n_out()):
            sp = f.sparsity_out(i)
            self.where.append(None if sp.is_dense() else
                              (np.array(sp.row()), np.array(sp.get_col())))

    def __call__(self, *args: Any) -> list[np.ndarray]:
        """Evaluate; inputs are numbers or arrays (column-major for matrices, or nonzeros)."""
        for i, a in enumerate(args):
            value = np.asarray(a, dtype=float)
            target = self.args[i]
            if value.size == target.size:
                target[:] = value.ravel(order="F")
            else:  # a scalar for a vector input
                target[:] = value
        self.trigger()
        out = []
        for r, shape, where in zip(self.res, self.shapes, self.where, strict=True):
            if where is None:
                out.append(r.reshape(shape, order="F").copy())
            else:
                dense = np.zeros(shape)
                dense[where] = r
                out.append(dense)
        return out

    def stats(self) -> dict[str, Any]:
        """The statistics of the last call (a solver's status and iterations)."""
        return self.buffer.stats()
