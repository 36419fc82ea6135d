"""One control interval of the plan: RK4 on the generated model, and its exact Jacobian.

The decision inputs are the rotor thrusts ``f1..f4`` of every quadrotor; :func:`rotor_map`
turns them into the model's input vector (thrust and body torques, eq. 14 and 16; external
forces zero).  An interval integrates ``substeps`` RK4 steps with the rotor thrusts held, then
renormalises every quaternion, so node states stay on the unit sphere.

The Jacobian is assembled from the model's forward derivative ``rhs_jvp``: every stage's
full ``df/dx`` and ``df/df_rotor`` come from one mapped call over the unit directions, and the
RK4 chain rule is a few dense products.  The interval and its Jacobian are generated as C by
CasADi and compiled into the compile cache (:func:`compile_functions`): 20 times faster than
CasADi's virtual machine.  CasADi's own AD of the nested model functions builds derivative
graphs hundreds of times larger (measured: a 463,000-instruction Jacobian for one two_quad
interval, 200 MB of C with its Hessian), which is why the planner does not use it here.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from slungload.control.rotors import mixer_matrix
from slungload.model import cbuild
from slungload.model.core import Model, casadi_functions


def rotor_map(model: Model) -> np.ndarray:
    """The matrix ``B`` with ``u = B f``: rotor thrusts (4 per quadrotor) to the model input."""
    L = model.layout
    B = np.zeros((L.nu, 4 * len(L.quadrotors)))
    for i, q in enumerate(L.quadrotors):
        spec = model.body_spec(q)
        M = mixer_matrix(float(spec["torque_ratio"]))
        d = float(spec["arm"])
        for row, (slot, scale) in enumerate((("thrust", 1.0), ("tx", d), ("ty", d),
                                             ("tz", 1.0))):
            B[L.input_index(f"{q}.{slot}"), 4 * i:4 * i + 4] = scale * M[row]
    return B


@dataclass(frozen=True)
class ModelFunctions:
    """The model's serialized CasADi functions (``rhs``, ``rhs_jvp``, ``joint_forces``, ...)."""

    rhs: Any
    jvp: Any
    joint_forces: Any
    kinematics: Any

    @classmethod
    def of(cls, model: Model) -> ModelFunctions:
        """The functions ``slungload derive`` serialized beside the model's C (hash-checked)."""
        serial = casadi_functions(model)
        return cls(serial["rhs"], serial["rhs_jvp"], serial["joint_forces"],
                   serial["kinematics"])


def compile_functions(functions: list[Any], name: str,
                      sparsity: tuple[str, ...] = ()) -> dict[str, Any] | None:
    """Generate C for CasADi ``functions``, compile it into the compile cache, load externals.

    The library is cached by the hash of its source (:func:`slungload.model.cbuild.build`), so
    a topology and a number of RK4 steps compile once.  ``None`` without a C compiler (the
    functions then run in CasADi's virtual machine, about 20 times slower).  The functions
    named in ``sparsity`` also carry their Jacobian's sparsity into the C, so that CasADi's
    AD through the loaded function keeps the structural zeros.
    """
    if cbuild.compiler() is None:
        return None
    with tempfile.TemporaryDirectory() as tmp:
        source = Path(tmp) / f"{name}.c"
        cg = ca.CodeGenerator(source.name, {"with_header": False})
        for f in functions:
            cg.add(f, f.name() in sparsity)
        cg.generate(tmp + "/")
        try:
            lib = cbuild.build([source], name)
        except (FileNotFoundError, cbuild.CacheUnavailableError):
            return None
    return {f.name(): ca.external(f.name(), str(lib)) for f in functions}


class Interval:
    """RK4 over one control interval, with rotor thrusts held, and its Jacobian.

    Parameters
    ----------
    model : Model
        The generated model.
    functions : ModelFunctions
        Its CasADi functions.
    substeps : int
        RK4 steps per interval.
    params : numpy.ndarray
        The parameter vector, fixed into the functions (nothing differentiates by it).
    """

    def __init__(self, model: Model, functions: ModelFunctions, substeps: int,
                 params: np.ndarray):
        self.model = model
        self.params = ca.DM(np.asarray(params, dtype=float))
        self.fn = functions
        self.substeps = int(substeps)
        self.B = rotor_map(model)
        L = model.layout
        self.nx, self.nf = L.nx, self.B.shape[1]
        sym = [step_function(model, functions, self.substeps),
               jacobian_function(model, functions, self.substeps)]
        compiled = compile_functions(sym, f"plan_{model.name}_rk{self.substeps}")
        self.compiled = compiled is not None
        self._raw_step, self._raw_jac = (sym if compiled is None else
                                         [compiled[f.name()] for f in sym])

    @cached_property
    def jacobian(self) -> Any:
        """``jac(x, f, h) -> (dx+/dx, dx+/df, dx+/dh)`` at the bound parameters."""
        x, f, h = ca.MX.sym("x", self.nx), ca.MX.sym("f", self.nf), ca.MX.sym("h")
        return ca.Function("plan_jac", [x, f, h], self._raw_jac(x, f, self.params, h),
                           ["x", "f", "h"], ["dx", "df", "dh"])

    @cached_property
    def step(self) -> Any:
        """``step(x, f, h) -> x+``: the state after the interval of length ``h``.

        Its derivatives are :attr:`jacobian` (CasADi's ``custom_jacobian``), so any AD of
        an expression holding it goes through the generated forward derivative.
        """
        x, f, h = ca.MX.sym("x", self.nx), ca.MX.sym("f", self.nf), ca.MX.sym("h")
        out = ca.MX.sym("out", self.nx)
        jx, jf, jh = self.jacobian(x, f, h)
        custom = ca.Function("jac_plan_step", [x, f, h, out], [jx, jf, jh],
                             ["x", "f", "h", "out_xplus"],
                             ["jac_xplus_x", "jac_xplus_f", "jac_xplus_h"])
        return ca.Function("plan_step", [x, f, h], [self._raw_step(x, f, self.params, h)],
                           ["x", "f", "h"], ["xplus"],
                           {"custom_jacobian": custom, "jac_penalty": 0, "never_inline": True,
                            "enable_forward": False, "enable_reverse": False,
                            "enable_fd": False})



def _normalise(model: Model, x: Any) -> tuple[Any, Any]:
    """Quaternions renormalised, and the Jacobian of that map (block-diagonal)."""
    parts, blocks = [], []
    k, nx = 0, model.layout.nx
    slots = set(model.layout.quaternion_slots)
    while k < nx:
        if k in slots:
            q = x[k:k + 4]
            n = ca.norm_2(q)
            parts.append(q / n)
            blocks.append((ca.MX.eye(4) - ca.mtimes(q, q.T) / n ** 2) / n)
            k += 4
        else:
            parts.append(x[k])
            blocks.append(ca.MX.eye(1))
            k += 1
    return ca.vertcat(*parts), ca.diagcat(*blocks)


def _symbols(model: Model) -> tuple[Any, ...]:
    """``x, f, p, h`` symbols of an interval and the model input ``u = B f``."""
    L = model.layout
    B = rotor_map(model)
    x, f = ca.MX.sym("x", L.nx), ca.MX.sym("f", B.shape[1])
    p, h = ca.MX.sym("p", L.np), ca.MX.sym("h")
    return x, f, p, h, ca.mtimes(ca.DM(B), f), B


def _rk4(fns: ModelFunctions, x: Any, u: Any, p: Any, h: Any, substeps: int) -> Any:
    """``substeps`` RK4 steps over ``h`` with ``u`` held (quaternions not yet renormalised)."""
    xs = x
    for _ in range(substeps):
        dt = h / substeps
        k1 = fns.rhs(xs, u, p)
        k2 = fns.rhs(xs + dt / 2 * k1, u, p)
        k3 = fns.rhs(xs + dt / 2 * k2, u, p)
        k4 = fns.rhs(xs + dt * k3, u, p)
        xs = xs + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return xs


def step_function(model: Model, fns: ModelFunctions, substeps: int) -> Any:
    """``step(x, f, p, h) -> x+`` on the serialized model functions (for C)."""
    x, f, p, h, u, _ = _symbols(model)
    xs = _rk4(fns, x, u, p, h, substeps)
    return ca.Function(f"plan_{model.name}_step", [x, f, p, h], [_normalise(model, xs)[0]],
                       ["x", "f", "p", "h"], ["xplus"])


def _stage_jacobian(model: Model, fns: ModelFunctions, u: Any, p: Any, B: np.ndarray
                    ) -> Any:
    """``stage(xs) -> (rhs, df/dx, df/df_rotor)``: one mapped ``jvp`` over the unit directions."""
    nx, nf = model.layout.nx, B.shape[1]
    nd = nx + nf
    seeds_x = ca.DM(np.eye(nx, nd))
    seeds_u = ca.DM(B @ np.eye(nf, nd, nx))
    jmap = fns.jvp.map(nd)

    def stage(xs: Any) -> tuple[Any, Any, Any]:
        J = jmap(ca.repmat(xs, 1, nd), ca.repmat(u, 1, nd), ca.repmat(p, 1, nd),
                 seeds_x, seeds_u)
        return fns.rhs(xs, u, p), J[:, :nx], J[:, nx:]

    return stage


def jacobian_function(model: Model, fns: ModelFunctions, substeps: int) -> Any:
    """``jac(x, f, p, h) -> (dx+/dx, dx+/df, dx+/dh)`` by the RK4 chain rule.

    Every stage's ``[df/dx, df/du B]`` is one call of ``jvp`` mapped over the ``nx + nf``
    unit directions (generated C); the chain rule then multiplies dense blocks.
    """
    x, f, p, h, u, B = _symbols(model)
    nx, nf = model.layout.nx, B.shape[1]
    stage = _stage_jacobian(model, fns, u, p, B)
    xs = x
    S = ca.horzcat(ca.MX.eye(nx), ca.MX(nx, nf))  # d xs / d(x0, f)
    Sh = ca.MX(nx, 1)  # d xs / d h
    n = substeps
    for _ in range(n):
        dt = h / n
        k1, A1, G1 = stage(xs)
        d1 = ca.mtimes(A1, S) + ca.horzcat(ca.MX(nx, nx), G1)
        d1h = ca.mtimes(A1, Sh)
        x2 = xs + dt / 2 * k1
        k2, A2, G2 = stage(x2)
        d2 = ca.mtimes(A2, S + dt / 2 * d1) + ca.horzcat(ca.MX(nx, nx), G2)
        d2h = ca.mtimes(A2, Sh + k1 / (2 * n) + dt / 2 * d1h)
        x3 = xs + dt / 2 * k2
        k3, A3, G3 = stage(x3)
        d3 = ca.mtimes(A3, S + dt / 2 * d2) + ca.horzcat(ca.MX(nx, nx), G3)
        d3h = ca.mtimes(A3, Sh + k2 / (2 * n) + dt / 2 * d2h)
        x4 = xs + dt * k3
        k4, A4, G4 = stage(x4)
        d4 = ca.mtimes(A4, S + dt * d3) + ca.horzcat(ca.MX(nx, nx), G4)
        d4h = ca.mtimes(A4, Sh + k3 / n + dt * d3h)
        incr = (k1 + 2 * k2 + 2 * k3 + k4) / 6
        S = S + dt * (d1 + 2 * d2 + 2 * d3 + d4) / 6
        Sh = Sh + incr / n + dt * (d1h + 2 * d2h + 2 * d3h + d4h) / 6
        xs = xs + dt * incr
    _, N = _normalise(model, xs)
    S, Sh = ca.mtimes(N, S), ca.mtimes(N, Sh)
    return ca.Function(f"plan_{model.name}_step_jac", [x, f, p, h],
                       [S[:, :nx], S[:, nx:], Sh], ["x", "f", "p", "h"], ["dx", "df", "dh"])


def frozen_step_function(model: Model, fns: ModelFunctions, substeps: int) -> Any:
    """``step(x, f, p, h) -> (x+, A, B)``: the exact step, and RK4 of its linearisation.

    The dynamics are linearised once, at ``(x, f)``.
    With ``J = df/dx`` and ``G = df/df_rotor`` at the interval's start, one RK4 step of
    ``dz' = J dz + G df`` is ``M = I + dt J + (dt J)^2 / 2 + (dt J)^3 / 6 + (dt J)^4 / 24``
    and ``N = dt (I + dt J / 2 + (dt J)^2 / 6 + (dt J)^3 / 24) G``; ``substeps`` of them
    compose.  One stage Jacobian instead of four per RK4 step (:func:`jacobian_function`): a
    quarter of the cost, for sensitivities that are exact at an equilibrium (where every
    stage sees the same Jacobian) and first-order accurate along a moving trajectory.  The
    step itself (:func:`step_function`) stays exact, so a converged solution is still a
    trajectory of the model; the real-time iteration takes one step per period anyway.
    """
    x, f, p, h, u, B = _symbols(model)
    nx = model.layout.nx
    _, J, G = _stage_jacobian(model, fns, u, p, B)(x)
    dt = h / substeps
    I = ca.MX.eye(nx)
    Jd = dt * J
    J2 = ca.mtimes(Jd, Jd)
    J3 = ca.mtimes(J2, Jd)
    M = I + Jd + J2 / 2 + J3 / 6 + ca.mtimes(J3, Jd) / 24
    Nf = dt * ca.mtimes(I + Jd / 2 + J2 / 6 + J3 / 24, G)
    A, Bf = M, Nf
    for _ in range(substeps - 1):
        A, Bf = ca.mtimes(M, A), ca.mtimes(M, Bf) + Nf
    xplus, Nq = _normalise(model, _rk4(fns, x, u, p, h, substeps))
    return ca.Function(f"nmpc_{model.name}_frozen_step", [x, f, p, h],
                       [xplus, ca.mtimes(Nq, A), ca.mtimes(Nq, Bf)], ["x", "f", "p", "h"],
                       ["xplus", "dx", "df"])
