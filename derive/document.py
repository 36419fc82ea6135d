"""The equations of a topology as SymPy block expressions, for the Markdown document.

Each block (an inertia J_b, a rotation C_b, a cross-product matrix [r]^x) is a non-commutative
SymPy symbol, so the document shows the structure of eq. 1-9 for this tree rather than the
expanded scalars.  The numeric counterpart of every block is :func:`derive.newton_euler.kkt_blocks`.
"""

from __future__ import annotations

from typing import Any

import sympy as sp

from slungload.derive.topology import Layout


def _nc(name: str) -> Any:
    return sp.Symbol(name, commutative=False)


def _tex(name: str) -> str:
    return name.replace("_", r"\_")


class _Blocks:
    """Block symbols of one layout."""

    def __init__(self, layout: Layout):
        self.layout = layout

    def J(self, b: str) -> Any:  # noqa: D102
        return _nc(rf"J_{{\mathrm{{{_tex(b)}}}}}")

    def C(self, b: str) -> Any:  # noqa: D102 - body to world
        return _nc(rf"C_{{\mathrm{{{_tex(b)}}}}}")

    def Ct(self, b: str) -> Any:  # noqa: D102 - world to body
        return _nc(rf"C_{{\mathrm{{{_tex(b)}}}}}^{{T}}")

    def w(self, b: str) -> Any:  # noqa: D102
        return _nc(rf"\omega_{{\mathrm{{{_tex(b)}}}}}")

    def wx(self, b: str) -> Any:  # noqa: D102
        return _nc(rf"\omega_{{\mathrm{{{_tex(b)}}}}}^{{\times}}")

    def wxx(self, b: str) -> Any:  # noqa: D102
        return _nc(rf"\omega_{{\mathrm{{{_tex(b)}}}}}^{{\times\times}}")

    def r(self, b: str, pt: str) -> Any:  # noqa: D102
        return _nc(rf"r_{{\mathrm{{{_tex(b)}}}}}^{{\mathrm{{{_tex(pt)}}}}}")

    def rx(self, b: str, pt: str) -> Any:  # noqa: D102
        return _nc(rf"\left[r_{{\mathrm{{{_tex(b)}}}}}^{{\mathrm{{{_tex(pt)}}}}}\right]^{{\times}}")

    def T(self, b: str) -> Any:  # noqa: D102
        return _nc(rf"T_{{\mathrm{{{_tex(b)}}}}}")

    def F(self, b: str) -> Any:  # noqa: D102
        return _nc(rf"F_{{\mathrm{{{_tex(b)}}}}}")

    def m(self, b: str) -> Any:  # noqa: D102
        return sp.Symbol(rf"m_{{\mathrm{{{_tex(b)}}}}}")

    def f(self, k: int) -> Any:  # noqa: D102
        return _nc(rf"f_{{{k + 1}}}")

    def dw(self, b: str) -> Any:  # noqa: D102
        return _nc(rf"\dot\omega_{{\mathrm{{{_tex(b)}}}}}")

    def a(self, b: str) -> Any:  # noqa: D102
        return _nc(rf"\dot v_{{\mathrm{{{_tex(b)}}}}}")


def document_view(layout: Layout) -> dict[str, Any]:
    """Everything ``equations.md.jinja`` prints: per-body equations, constraints, eq. 5 blocks."""
    s = _Blocks(layout)
    eye = _nc("I")
    edges = list(layout.edges)
    per_body = []
    for b in layout.bodies:
        euler = s.T(b) - s.wx(b) * s.J(b) * s.w(b)
        newton = s.F(b)
        for k, e in enumerate(edges):
            for body, pt, sign in ((e.child, e.child_point, 1), (e.parent, e.parent_point, -1)):
                if body == b:
                    euler += sign * s.rx(body, pt) * s.Ct(body) * s.f(k)
                    newton += sign * s.f(k)
        per_body.append({
            "name": b, "kind": layout.kinds[b],
            "euler": sp.latex(s.J(b) * s.dw(b)) + " = " + sp.latex(euler),
            "newton": sp.latex(s.m(b) * s.a(b)) + " = " + sp.latex(newton),
        })
    constraints = []
    for k, e in enumerate(edges):
        lhs = (s.a(e.child) + s.C(e.child) * (-s.rx(e.child, e.child_point)) * s.dw(e.child)
               + s.C(e.child) * s.wxx(e.child) * s.r(e.child, e.child_point))
        rhs = (s.a(e.parent) + s.C(e.parent) * (-s.rx(e.parent, e.parent_point)) * s.dw(e.parent)
               + s.C(e.parent) * s.wxx(e.parent) * s.r(e.parent, e.parent_point))
        constraints.append({
            "index": k + 1, "parent": e.parent, "parent_point": e.parent_point,
            "child": e.child, "child_point": e.child_point,
            "tex": sp.latex(lhs) + " = " + sp.latex(rhs)})

    others = [b for b in layout.bodies if b != layout.root]
    nb, ne = len(layout.bodies), len(edges)
    A = sp.zeros(nb + 1, nb + 1)
    R = sp.zeros(nb + 1, ne)
    M = sp.zeros(len(others), len(others))
    U = sp.zeros(len(others), ne)
    tau = sp.zeros(nb + 1, 1)
    nu = sp.zeros(len(others), 1)
    G = sp.zeros(ne, 1)
    for i, b in enumerate(layout.bodies):
        A[i, i] = s.J(b)
        tau[i] = s.T(b) - s.wx(b) * s.J(b) * s.w(b)
    A[nb, nb] = s.m(layout.root) * eye
    tau[nb] = s.F(layout.root)
    for i, b in enumerate(others):
        M[i, i] = s.m(b) * eye
        nu[i] = s.F(b)
    row = {b: i for i, b in enumerate(layout.bodies)}
    trow = {b: i for i, b in enumerate(others)}
    for k, e in enumerate(edges):
        for body, pt, sign in ((e.child, e.child_point, 1), (e.parent, e.parent_point, -1)):
            R[row[body], k] = -sign * s.rx(body, pt) * s.Ct(body)
            if body == layout.root:
                R[nb, k] = -sign * eye
            else:
                U[trow[body], k] = -sign * eye
        G[k] = (s.C(e.child) * s.wxx(e.child) * s.r(e.child, e.child_point)
                - s.C(e.parent) * s.wxx(e.parent) * s.r(e.parent, e.parent_point))
    xdot = sp.Matrix([s.dw(b) for b in layout.bodies] + [s.a(layout.root)])
    ydot = sp.Matrix([s.a(b) for b in others])
    fvec = sp.Matrix([s.f(k) for k in range(ne)])
    blocks = {k: sp.latex(v) for k, v in
              {"A": A, "R": R, "M": M, "U": U, "tau": tau, "nu": nu, "G": G,
               "xdot": xdot, "ydot": ydot, "f": fvec}.items()}
    sliders = [{"joint": next(k + 1 for k, e in enumerate(edges) if e.joint == sl.joint),
                "cable": sl.cable, "point": sl.point, "side": "child" if sl.on_child else
                "parent", "sign": "+" if sl.on_child else "-", "factor": f"{sl.factor:g}"}
               for sl in layout.sliders]
    return {"per_body": per_body, "constraints": constraints, "blocks": blocks,
            "sliders": sliders}
