"""The NMPC's stage and terminal functions, built once over CasADi and compiled to C.

A *stage* is one shooting interval at its linearisation point ``(x, f)``: the exact RK4 step
``x+`` and its sensitivities ``A, B`` (:func:`~slungload.planning.dynamics.
frozen_step_function`), the path constraints ``g >= 0`` with their Jacobians (the planner's
families, :mod:`slungload.planning.families`), and the Gauss-Newton cost block ``H = 2 J^T J``,
``q = 2 J^T r`` of the residual

    r = [Lq z(x; x_ref), Lr (u(f) - u_ref)]

with ``z`` the minimal-coordinate error of the time-varying LQR
(:func:`slungload.control.tvlqr_law.minimal_error`) and ``u(f)`` the thrust and body torques of
every quadrotor.  The terminal function gives the same for ``Lp z(x_N; x_ref)``.  Weights,
constraint numbers and parameters are inputs, so one compiled library serves every flight of a
model, node count and RK4 substep count.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from slungload.control.formation_lqr import rotor_inputs
from slungload.control.ops import casadi_ops
from slungload.control.tvlqr_law import minimal_error
from slungload.model.core import Model
from slungload.planning import families as fam
from slungload.planning.dynamics import (
    ModelFunctions,
    compile_functions,
    frozen_step_function,
    rotor_map,
    step_function,
)
from slungload.planning.task import PlanTask

CONSTRAINED = ("tension", "separation")
"""The path families an NMPC flight constrains (rotor limits are bounds on the inputs)."""


@dataclass(frozen=True)
class Horizon:
    """The compiled functions of one NMPC model and grid.

    Attributes
    ----------
    stages : casadi.Function
        ``(X, F, Xref, Uref, p, h, c, Lq, Lr) -> (Xplus, g, Gx, Gf, H, q)`` over ``N``
        stages side by side (``X`` is ``nx x N``, ``Gx`` is ``ng x (nx N)``, ...).
    terminal : casadi.Function
        ``(x, xref, Lp) -> (H, q)`` of the terminal cost.
    sensitivities : dict
        Node count to ``(X, F, p, h) -> (A, B)`` over that many nodes (the frozen-Jacobian
        RK4 sensitivities of :func:`~slungload.planning.dynamics.frozen_step_function`).
    labels : list of (str, str)
        Family and name of every constraint row of ``g``.
    constants : numpy.ndarray
        The constraint numbers ``c`` (tension_min, separation_min squared, ...).
    nx, nf : int
        State and rotor-thrust sizes.
    compiled : bool
        Whether the functions run as generated C (else CasADi's virtual machine).
    """

    stages: Any
    terminal: Any
    sensitivities: dict[int, Any]
    labels: list[tuple[str, str]]
    constants: np.ndarray
    nx: int
    nf: int
    compiled: bool


def path_task(model: Model, tension_min: float, separation_min: float) -> PlanTask:
    """A plan task carrying only the constraint numbers the NMPC uses."""
    return PlanTask(name="nmpc", description="", topology=model.name, source="nmpc",
                    start=(0.0, 0.0, 0.0), start_heading=0.0, goal=(0.0, 0.0, 0.0),
                    goal_heading=0.0, duration=1.0, duration_bounds=None,
                    tension_min=tension_min, separation_min=separation_min, cable_points=2)


def _error(model: Model, x: Any, xref: Any, spins: dict[str, np.ndarray]) -> Any:
    """Minimal coordinates of ``x`` about ``xref`` as one SX column."""
    ops = casadi_ops()
    n = model.layout.nx
    z = minimal_error(ops, model.layout, [x[i] for i in range(n)],
                      [xref[i] for i in range(n)],
                      {b: tuple(float(a) for a in axis) for b, axis in spins.items()})
    return ca.vertcat(*z)


def subset_size(nodes: int, refresh: int) -> int:
    """Nodes whose sensitivities one step recomputes: the first, and every ``refresh``-th."""
    return 1 + -(-(nodes - 1) // refresh)


def refreshed(nodes: int, refresh: int, step: int) -> np.ndarray:
    """Which nodes step ``step`` recomputes, padded with node 0 to a fixed count.

    Node 0 (the new measurement) and the nodes ``k >= 1`` with ``k = step (mod refresh)``.
    """
    rest = [k for k in range(1, nodes) if k % refresh == step % refresh]
    out = [0, *rest]
    return np.array(out + [0] * (subset_size(nodes, refresh) - len(out)), dtype=int)


def build(model: Model, nodes: int, substeps: int, spins: dict[str, np.ndarray],
          tension_min: float, separation_min: float, refresh: int = 1) -> Horizon:
    """Build and compile the stage and terminal functions of ``model`` over ``nodes`` stages.

    The sensitivities are also mapped over :func:`subset_size` nodes, for the steps that
    recompute only every ``refresh``-th node's (:mod:`slungload.nmpc.rti`).
    """
    L = model.layout
    fns = ModelFunctions.of(model)
    B = rotor_map(model)
    rows = rotor_inputs(model)
    nx, nf = L.nx, B.shape[1]
    path = fam.build(model, fns, path_task(model, tension_min, separation_min),
                     compiled=False)
    keep = [i for i, (family, _) in enumerate(path.labels) if family in CONSTRAINED]
    labels = [path.labels[i] for i in keep]
    # SX pieces: the constraint rows and their Jacobians, the residuals and theirs.
    xs, fs, ps = ca.SX.sym("x", nx), ca.SX.sym("f", nf), ca.SX.sym("p", L.np)
    cs = ca.SX.sym("c", path.constants.shape[0])
    g = path.symbolic(xs, fs, ps, cs)[keep]
    xr, ur = ca.SX.sym("xref", nx), ca.SX.sym("uref", len(rows))
    z = _error(model, xs, xr, spins)
    nz = z.shape[0]
    Lq, Lr = ca.SX.sym("Lq", nz, nz), ca.SX.sym("Lr", len(rows))
    r = ca.vertcat(ca.mtimes(Lq, z), Lr * (ca.mtimes(ca.DM(B[rows]), fs) - ur))
    w = ca.vertcat(xs, fs)
    Jr = ca.jacobian(r, w)
    local = ca.Function("nmpc_local", [xs, fs, xr, ur, ps, cs, Lq, Lr],
                        [g, ca.jacobian(g, xs), ca.jacobian(g, fs),
                         2 * ca.mtimes(Jr.T, Jr), 2 * ca.mtimes(Jr.T, r)])
    Lp = ca.SX.sym("Lp", nz, nz)
    rN = ca.mtimes(Lp, z)
    JN = ca.jacobian(rN, xs)
    terminal = ca.Function(f"nmpc_{model.name}_terminal", [xs, xr, Lp],
                           [2 * ca.mtimes(JN.T, JN), 2 * ca.mtimes(JN.T, rN)],
                           ["x", "xref", "Lp"], ["H", "q"])
    # In MX: the exact step (generated model functions) beside the local SX blocks, at every
    # node; the sensitivities, three quarters of the cost, over a subset of the nodes.
    frozen = frozen_step_function(model, fns, substeps)
    exact = step_function(model, fns, substeps)
    x, f = ca.MX.sym("x", nx), ca.MX.sym("f", nf)
    xrm, urm = ca.MX.sym("xref", nx), ca.MX.sym("uref", len(rows))
    p, h = ca.MX.sym("p", L.np), ca.MX.sym("h")
    c = ca.MX.sym("c", cs.shape[0])
    Lqm, Lrm = ca.MX.sym("Lq", nz, nz), ca.MX.sym("Lr", len(rows))
    gk, Gx, Gf, H, q = local(x, f, xrm, urm, p, c, Lqm, Lrm)
    stage = ca.Function("nmpc_stage", [x, f, xrm, urm, p, h, c, Lqm, Lrm],
                        [exact(x, f, p, h), gk, Gx, Gf, H, q])
    _, A, Bf = frozen(x, f, p, h)
    sens = ca.Function("nmpc_sensitivities", [x, f, p, h], [A, Bf])
    name = f"nmpc_{model.name}_n{nodes}_rk{substeps}"
    # Serial over the nodes.  OpenMP over two threads was measured 2 to 5 times *slower* on
    # this shared 2-core machine (load 5: a parallel loop waits for its descheduled thread).
    mapped = stage.map(f"{name}_map", "serial", nodes, [4, 5, 6, 7, 8], [])
    args = mapped.mx_in()
    stages = ca.Function(f"{name}_stages", args, mapped.call(args),
                         ["X", "F", "Xref", "Uref", "p", "h", "c", "Lq", "Lr"],
                         ["Xplus", "g", "Gx", "Gf", "H", "q"])
    functions = [stages, terminal]
    for n in sorted({nodes, subset_size(nodes, refresh)}):
        mapped = sens.map(f"{name}_sens{n}_map", "serial", n, [2, 3], [])
        args = mapped.mx_in()
        functions.append(ca.Function(f"{name}_sensitivities{n}", args, mapped.call(args),
                                     ["X", "F", "p", "h"], ["A", "B"]))
    lib = compile_functions(functions, name)
    if lib is not None:
        functions = [lib[fn.name()] for fn in functions]
    sensitivities = {int(fn.name().rsplit("sensitivities", 1)[1]): fn for fn in functions[2:]}
    return Horizon(functions[0], functions[1], sensitivities, labels, path.constants, nx, nf,
                   lib is not None)
