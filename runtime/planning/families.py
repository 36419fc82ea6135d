"""The path-constraint families of a plan, written once over CasADi symbols.

Every family is a list of values that must be ``>= 0``; :func:`path_function` compiles them into
one CasADi function of ``(x, f, p)`` (state, rotor thrusts, parameters).  The transcription
imposes them at every node; :mod:`slungload.planning.verify` evaluates the same function on a
fine grid of the re-simulated plan, and with ``margins=True`` in natural units (newtons,
metres, degrees) for the reports.  Rotor limits are bounds on the decision variables and are
checked separately.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from itertools import combinations
from typing import Any

import casadi as ca
import numpy as np

from slungload.model.core import Model
from slungload.planning.dynamics import ModelFunctions, compile_functions, rotor_map
from slungload.planning.task import PlanTask
from slungload.tension import cable_ends

FAMILIES = ("tension", "separation", "obstacles", "quad_tilt", "load_tilt", "ground")
UNITS = {"tension": "N", "separation": "m", "obstacles": "m", "quad_tilt": "deg",
         "load_tilt": "deg", "ground": "m", "rotors": "rpm"}


def dcm(q: Any) -> Any:
    """Rotation matrix (body to world) of a quaternion ``(w, x, y, z)``, CasADi or NumPy."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    return ca.vertcat(
        ca.horzcat(1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
        ca.horzcat(2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
        ca.horzcat(2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)))


def _cos_tilt(q: Any) -> Any:
    """``C[2, 2]``: the cosine of a body's tilt from level (z axis from world down)."""
    return 1 - 2 * (q[1] * q[1] + q[2] * q[2])


@dataclass(frozen=True)
class PathConstraints:
    """The compiled families and where each value sits in the function's output.

    Attributes
    ----------
    function : casadi.Function
        ``g(x, f, p) -> values``, every value ``>= 0`` when its constraint holds.
    margins : casadi.Function
        The same constraints as margins in natural units (``UNITS``).
    labels : list of (str, str)
        Family and a readable name of every value (``tension``, ``cable1 top``).
    symbolic : casadi.Function
        ``g(x, f, p, c)`` on ``SX``, the task's numbers ``c`` an input (for other generated
        code: the NMPC's stages).
    constants : numpy.ndarray
        The task's numbers ``c``.
    """

    function: Any
    margins: Any
    labels: list[tuple[str, str]]
    symbolic: Any = None
    constants: np.ndarray | None = None

    def rows(self, family: str) -> np.ndarray:
        """Indices of one family's values."""
        return np.array([i for i, (f, _) in enumerate(self.labels) if f == family], dtype=int)


def cable_points(model: Model, x: Any, pos: Any, p: Any, n: int) -> list[tuple[str, Any]]:
    """``n`` points along every cable body (top to bottom) from its centre and axis."""
    L = model.layout
    out = []
    for b in L.bodies:
        if L.kinds[b] != "cable":
            continue
        i = L.bodies.index(b)
        q = x[L.quaternion_slots[i]:L.quaternion_slots[i] + 4]
        axis = dcm(q)[:, 2]
        length = p[L.param_names.index(f"{b}.length")]
        for s in np.linspace(0.0, 1.0, n):
            out.append((f"{b} at {s:.2f}", pos[3 * i:3 * i + 3] + (s - 0.5) * length * axis))
    return out


def corner_margin(task: PlanTask) -> Any:
    """Extra obstacle clearance at the nodes, so that the path between them stays clear.

    Between two nodes a point moving round an obstacle of clearance radius ``R`` cuts inside
    the circle through them by the sagitta ``(v h)^2 / (8 R)``; ``v`` is taken as twice the
    mean speed of the straight move (a minimum-jerk profile peaks at 1.9 times it) and ``h`` as
    the longest interval the task allows.  The fine-grid check reports what remains.
    """
    distance = float(np.linalg.norm(np.subtract(task.goal, task.start)))
    longest = task.duration if task.duration is not None else task.duration_bounds[1]
    shortest = task.duration if task.duration is not None else task.duration_bounds[0]
    chord = 2.0 * distance / shortest * longest / task.nodes
    return lambda radius: chord ** 2 / (8.0 * radius)


def build(model: Model, fns: ModelFunctions, task: PlanTask,
          compiled: bool = True) -> PathConstraints:
    """Build the path constraints of ``task`` on ``model``.

    With ``compiled`` (and a C compiler), :attr:`PathConstraints.function` and its Jacobian
    run as generated C (:func:`_in_c`), else in CasADi's virtual machine; the two agree to
    rounding.
    """
    L = model.layout
    x, f, p = ca.SX.sym("x", L.nx), ca.SX.sym("f", 4 * len(L.quadrotors)), ca.SX.sym("p", L.np)
    u = ca.mtimes(ca.DM(rotor_map(model)), f)
    pos = fns.kinematics(x, p)[0]
    forces = fns.joint_forces(x, u, p)
    values: list[tuple[str, str, Any, Any]] = []  # family, label, smooth value, margin
    consts: list[tuple[Any, float]] = []  # the task's numbers in the smooth values

    def num(value: float) -> Any:
        """A symbol for a number of the task, so that the C does not depend on it."""
        sym = ca.SX.sym(f"c{len(consts)}")
        consts.append((sym, float(value)))
        return sym

    def body_pos(b: str) -> Any:
        i = L.bodies.index(b)
        return pos[3 * i:3 * i + 3]

    def quat(b: str) -> Any:
        k = L.quaternion_slots[L.bodies.index(b)]
        return x[k:k + 4]

    sliders = {s.joint: s for s in L.sliders}
    t_min = num(task.tension_min)
    for e in cable_ends(model):
        fj = forces[3 * e.joint:3 * e.joint + 3]
        if e.joint in sliders:  # an elastic joint: its spring's pull along the slider axis
            sl = sliders[e.joint]
            axis = ca.mtimes(dcm(quat(sl.cable)), ca.DM(sl.axis))
            tension = ca.dot(axis, fj) * (1.0 if sl.on_child else -1.0)
        else:
            tension = e.sign * ca.dot(dcm(quat(e.body))[:, 2], fj)
        values.append(("tension", f"{e.body} {e.end}", tension - t_min,
                       tension - task.tension_min))
    sep2 = num(task.separation_min ** 2)
    for a, b in combinations(L.quadrotors, 2):
        d = body_pos(a) - body_pos(b)
        values.append(("separation", f"{a}-{b}", ca.dot(d, d) - sep2,
                       ca.norm_2(d) - task.separation_min))
    points = [(q, body_pos(q), float(model.body_spec(q).get("arm", 0.0)) + task.clearance)
              for q in L.quadrotors]
    points.append((L.root, body_pos(L.root), task.clearance))
    points += [(n, pt, task.clearance) for n, pt in
               cable_points(model, x, pos, p, task.cable_points)]
    sag = corner_margin(task)
    for j, ob in enumerate(task.obstacles):
        c = ca.DM(ob.center)
        c_sym = ca.vertcat(*[num(v) for v in ob.center])
        for name, pt, r in points:
            d = pt[:2] - c if ob.shape == "cylinder" else pt - c
            d_sym = pt[:2] - c_sym if ob.shape == "cylinder" else pt - c_sym
            need = ob.radius + r + sag(ob.radius + r)
            values.append(("obstacles", f"obstacle[{j}] {name}",
                           ca.dot(d_sym, d_sym) - num(need ** 2), ca.norm_2(d) - (ob.radius + r)))
    cos_quad = num(math.cos(task.quad_tilt_max))
    for q in L.quadrotors:
        c = _cos_tilt(quat(q))
        values.append(("quad_tilt", q, c - cos_quad,
                       math.degrees(task.quad_tilt_max)
                       - ca.acos(ca.fmin(ca.fmax(c, -1), 1)) * 180 / math.pi))
    c = _cos_tilt(quat(L.root))
    values.append(("load_tilt", L.root, c - num(math.cos(task.load_tilt_max)),
                   math.degrees(task.load_tilt_max)
                   - ca.acos(ca.fmin(ca.fmax(c, -1), 1)) * 180 / math.pi))
    floor = num(task.ground - task.clearance)
    for name, pt, _ in points:
        values.append(("ground", name, floor - pt[2], task.ground - task.clearance - pt[2]))
    labels = [(fam, lab) for fam, lab, _, _ in values]
    g = ca.vertcat(*[v for _, _, v, _ in values])
    m = ca.vertcat(*[v for _, _, _, v in values])
    c_syms = ca.vertcat(*[s for s, _ in consts])
    c_vals = np.array([v for _, v in consts])
    function = _in_c(model.name, x, f, p, c_syms, g, c_vals) if compiled else None
    if function is None:
        g_fixed = ca.substitute(g, c_syms, ca.SX(ca.DM(c_vals)))
        function = ca.Function("plan_path", [x, f, p], [g_fixed], ["x", "f", "p"], ["g"])
    return PathConstraints(function,
                           ca.Function("plan_margins", [x, f, p], [m], ["x", "f", "p"],
                                       ["margin"]),
                           labels,
                           ca.Function("plan_path_c", [x, f, p, c_syms], [g],
                                       ["x", "f", "p", "c"], ["g"]),
                           c_vals)


def _in_c(name: str, x: Any, f: Any, p: Any, c: Any, g: Any, c_vals: np.ndarray) -> Any:
    """``g(x, f, p)`` and its Jacobian in ``x`` and ``f`` as generated C, with ``c = c_vals``.

    CasADi's AD of the path constraints in its virtual machine took a third of the constraint
    Jacobian's time (0.1 of 0.37 s per evaluation on two_quad).  Because the numbers of the
    task are inputs, the C depends only on the model and the task's structure (obstacle
    shapes, cable points): one compile serves every task of that structure.  The Jacobian in
    ``p`` is declared zero: the parameters are constants of a plan, nothing differentiates by
    them.  ``None`` without a C compiler.
    """
    base = f"plan_{name}_path"
    fn = ca.Function(base, [x, f, p, c], [g], ["x", "f", "p", "c"], ["g"])
    jac = ca.Function(f"{base}_jac", [x, f, p, c], [ca.jacobian(g, x), ca.jacobian(g, f)],
                      ["x", "f", "p", "c"], ["dx", "df"])
    lib = compile_functions([fn, jac], base, sparsity=(base,))
    if lib is None:
        return None
    xm, fm, pm = (ca.MX.sym(n, s.shape[0]) for n, s in (("x", x), ("f", f), ("p", p)))
    out = ca.MX.sym("out", g.shape[0])
    cm = ca.DM(c_vals)
    jx, jf = lib[jac.name()](xm, fm, pm, cm)
    custom = ca.Function("jac_plan_path", [xm, fm, pm, out],
                         [jx, jf, ca.MX(g.shape[0], p.shape[0])],
                         ["x", "f", "p", "out_g"], ["jac_g_x", "jac_g_f", "jac_g_p"])
    return ca.Function("plan_path", [xm, fm, pm], [lib[base](xm, fm, pm, cm)],
                       ["x", "f", "p"], ["g"],
                       {"custom_jacobian": custom, "jac_penalty": 0, "never_inline": True,
                        "enable_forward": False, "enable_reverse": False, "enable_fd": False})
