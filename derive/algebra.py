"""Small 3-vector and matrix algebra over any scalar type, and the two symbolic backends.

The derivation is written once against plain Python lists of scalars.  A scalar is a SymPy
expression, a CasADi ``SX`` element or a float: all three support ``+ - * /``.  A backend makes
symbols and decides what to do with an intermediate result (``let``): SymPy names it and records
the assignment, so the generated Python is a readable straight-line program without expression
swell; CasADi keeps the expression graph, which shares subexpressions by itself.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

Vec = list[Any]
Mat = list[list[Any]]


# --- vectors and matrices ---------------------------------------------------------------------

def add(a: Vec, b: Vec) -> Vec:
    """Elementwise a + b."""
    return [x + y for x, y in zip(a, b, strict=True)]


def sub(a: Vec, b: Vec) -> Vec:
    """Elementwise a - b."""
    return [x - y for x, y in zip(a, b, strict=True)]


def scale(s: Any, a: Vec) -> Vec:
    """Scalar times vector."""
    return [s * x for x in a]


def dot(a: Vec, b: Vec) -> Any:
    """Inner product."""
    total = 0
    for x, y in zip(a, b, strict=True):
        total = total + x * y
    return total


def cross(a: Vec, b: Vec) -> Vec:
    """Cross product a x b of 3-vectors."""
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def skew(a: Vec) -> Mat:
    """The matrix a^x with a^x b = a x b."""
    return [[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]]


def matvec(m: Mat, v: Vec) -> Vec:
    """Matrix times vector."""
    return [dot(row, v) for row in m]


def transpose(m: Mat) -> Mat:
    """Transpose."""
    return [list(col) for col in zip(*m, strict=True)]


def matmul(a: Mat, b: Mat) -> Mat:
    """Matrix product."""
    bt = transpose(b)
    return [[dot(row, col) for col in bt] for row in a]


def madd(a: Mat, b: Mat) -> Mat:
    """Elementwise sum of matrices."""
    return [add(r, s) for r, s in zip(a, b, strict=True)]


def msub(a: Mat, b: Mat) -> Mat:
    """Elementwise difference of matrices."""
    return [sub(r, s) for r, s in zip(a, b, strict=True)]


def mscale(s: Any, a: Mat) -> Mat:
    """Scalar times matrix."""
    return [scale(s, r) for r in a]


def eye(n: int) -> Mat:
    """Identity matrix with integer entries (exact in every backend)."""
    return [[1 if i == j else 0 for j in range(n)] for i in range(n)]


def quat_norm2(q: Vec) -> Any:
    """Squared norm of a quaternion."""
    return dot(q, q)


def quat_to_dcm(q: Vec, s: Any = None) -> Mat:
    """Body-to-world rotation matrix of the quaternion q = (w, x, y, z).

    Uses s = 2 / |q|^2 (computed if not given), so the matrix is a rotation for any nonzero q:
    a quaternion whose norm has drifted during integration still gives orthogonal frames and
    joints that meet.
    """
    w, x, y, z = q
    if s is None:
        s = 2 / quat_norm2(q)
    return [
        [1 - s * (y * y + z * z), s * (x * y - w * z), s * (x * z + w * y)],
        [s * (x * y + w * z), 1 - s * (x * x + z * z), s * (y * z - w * x)],
        [s * (x * z - w * y), s * (y * z + w * x), 1 - s * (x * x + y * y)],
    ]


def quat_rate(q: Vec, w_body: Vec) -> Vec:
    """q_dot = 1/2 q (x) (0, w) for a body-to-world quaternion and body-frame rate w."""
    qw, qx, qy, qz = q
    wx, wy, wz = w_body
    return [
        (-qx * wx - qy * wy - qz * wz) / 2,
        (qw * wx + qy * wz - qz * wy) / 2,
        (qw * wy - qx * wz + qz * wx) / 2,
        (qw * wz + qx * wy - qy * wx) / 2,
    ]


# --- backends ---------------------------------------------------------------------------------

def identifier(name: str) -> str:
    """A Python/C identifier from a dotted slot name: ``quad1.hook.x`` -> ``quad1__hook__x``.

    Generated names are collision-free by construction.  User names (formation, bodies, attach
    points) contain no ``__``, do not start or end with ``_`` (``spec.NAME_RE``), and slot
    words (``qw``, ``mass``, ``x``) are fixed identifiers, so joining the parts with ``__`` is
    one-to-one.  Three disjoint name spaces share a generated function:

    - inputs (slots of x, u, p): ``g`` or ``body__slot[__coordinate]``, starting with a letter;
    - intermediates: ``_`` + tag ``__`` parts (``_C__quad1__01``), made unique by
      :meth:`SympyBackend.let`; no tag is ``d``;
    - tangents of the forward-mode derivative: ``_d__`` + the name they differentiate.
    """
    return "__".join(name.split("."))


def _sympy_ops() -> tuple[Any, Any]:
    """SymPy functions ``Ramp(x) = max(x, 0)`` and ``Step(x) = 1 if x > 0 else 0``.

    Kept as opaque functions (not ``Max``/``Piecewise``) so the generated Python prints them
    as vectorised NumPy calls and the forward-mode derivative has one rule each
    (:mod:`derive.sympy_model`).
    """
    import sympy

    class Ramp(sympy.Function):
        nargs = 1

        @classmethod
        def eval(cls, x: Any) -> Any:
            if x.is_Number:
                return x if x > 0 else sympy.S.Zero
            return None

    class Step(sympy.Function):
        nargs = 1

        @classmethod
        def eval(cls, x: Any) -> Any:
            if x.is_Number:
                return sympy.S.One if x > 0 else sympy.S.Zero
            return None

    return Ramp, Step


class SympyBackend:
    """SymPy scalars; ``let`` names each intermediate and records it as an assignment."""

    name = "sympy"
    Ramp: Any = None
    Step: Any = None

    def __init__(self) -> None:
        import sympy

        self.sp = sympy
        self.assignments: list[tuple[Any, Any]] = []
        self._used: set[str] = set()
        if SympyBackend.Ramp is None:
            SympyBackend.Ramp, SympyBackend.Step = _sympy_ops()

    def ramp(self, x: Any) -> Any:
        """max(x, 0)."""
        return self.Ramp(self.sp.sympify(x))

    def step(self, x: Any) -> Any:
        """1 if x > 0 else 0."""
        return self.Step(self.sp.sympify(x))

    def symbols(self, names: Sequence[str]) -> list[Any]:
        """One real symbol per slot name."""
        return [self.sp.Symbol(identifier(n), real=True) for n in names]

    def let(self, name: str, expr: Any) -> Any:
        """Bind ``expr`` to a fresh symbol unless it is already a number or a symbol."""
        expr = self.sp.sympify(expr)
        if expr.is_Number or expr.is_Symbol:
            return expr
        base = "_" + identifier(name)  # the intermediates' name space, see identifier()
        unique, k = base, 1
        while unique in self._used:
            k += 1
            unique = f"{base}_{k}"
        self._used.add(unique)
        symbol = self.sp.Symbol(unique, real=True)
        self.assignments.append((symbol, expr))
        return symbol

    def let_vec(self, name: str, v: Vec) -> Vec:
        """Bind each entry of a vector."""
        return [self.let(f"{name}{i}", e) for i, e in enumerate(v)]

    def let_mat(self, name: str, m: Mat) -> Mat:
        """Bind each entry of a matrix."""
        return [[self.let(f"{name}{i}{j}", e) for j, e in enumerate(r)] for i, r in enumerate(m)]

    def subroutine(self, key: str, builder: Any, args: list[Any]) -> list[Any]:
        """Inline: the straight-line program names its intermediates instead."""
        return builder(args)


class CasadiBackend:
    """CasADi SX scalars; the expression graph already shares subexpressions."""

    name = "casadi"

    def __init__(self, prefix: str = "model", inline: bool = False) -> None:
        import casadi

        self.ca = casadi
        self.prefix = prefix
        self.inline = inline
        self._subs: dict[tuple[str, tuple[bool, ...]], Any] = {}

    def subroutine(self, key: str, builder: Any, args: list[Any]) -> list[Any]:
        """Call ``builder`` as a CasADi function emitted once per shape and never inlined.

        The shape is ``key`` plus which arguments are structural zeros (a cable's attach
        points lie on its axis), so zeros still fold away inside the subroutine.  Code for a
        star of N branches then stays the size of one branch plus the root: it fits the
        instruction cache, and the cost of a step grows linearly with N.
        """
        if self.inline:
            return builder(args)
        ca = self.ca
        mask = tuple(not _structural_zero(a) for a in args)
        f = self._subs.get((key, mask))
        if f is None:
            sym = ca.SX.sym("a", sum(mask))
            it = iter(range(sum(mask)))
            out = builder([sym[next(it)] if m else 0 for m in mask])
            f = ca.Function(f"{self.prefix}_{key}_{len(self._subs)}", [sym],
                            [ca.vertcat(*out)], {"never_inline": True, "cse": True})
            self._subs[(key, mask)] = f
        res = f(ca.vertcat(*[a for a, m in zip(args, mask, strict=True) if m]))
        return [res[i] for i in range(res.shape[0])]

    def ramp(self, x: Any) -> Any:
        """max(x, 0)."""
        return self.ca.fmax(x, 0)

    def step(self, x: Any) -> Any:
        """1 if x > 0 else 0 (its derivative is zero)."""
        return self.ca.if_else(x > 0, 1, 0)

    def symbols(self, names: Sequence[str]) -> list[Any]:
        """One SX symbol per slot name."""
        return [self.ca.SX.sym(identifier(n)) for n in names]

    def let(self, name: str, expr: Any) -> Any:
        """Identity: CasADi needs no names for intermediates."""
        return expr

    def let_vec(self, name: str, v: Vec) -> Vec:
        """Identity."""
        return v

    def let_mat(self, name: str, m: Mat) -> Mat:
        """Identity."""
        return m


class FloatBackend(CasadiBackend):
    """Plain floats: the derivation evaluated directly, for debugging and tests."""

    name = "float"

    def __init__(self) -> None:
        self.inline = True

    def ramp(self, x: Any) -> Any:
        """max(x, 0)."""
        return max(float(x), 0.0)

    def step(self, x: Any) -> Any:
        """1 if x > 0 else 0."""
        return 1.0 if float(x) > 0 else 0.0

    def symbols(self, names: Sequence[str]) -> list[Any]:
        """Floats have no symbols."""
        raise TypeError("the float backend evaluates given numbers; it makes no symbols")


def _structural_zero(e: Any) -> bool:
    """True for an exact 0 (a Python number or a CasADi constant zero)."""
    if isinstance(e, int | float):
        return e == 0
    return bool(e.is_zero())


def ldl_solve(be: Any, name: str, a: Mat, rhs: Sequence[Vec]) -> list[Vec]:
    """Solve the symmetric positive-definite system a X = rhs column by column (LDL^T).

    Written out in scalars, so CasADi and SymPy both get straight-line code with no pivoting
    and no square roots; each factor entry is bound with ``be.let``.
    """
    n = len(a)
    lower = [[0] * n for _ in range(n)]
    diag = [0] * n
    for j in range(n):
        d = a[j][j]
        for k in range(j):
            d = d - lower[j][k] * lower[j][k] * diag[k]
        diag[j] = be.let(f"{name}.D{j}", d)
        inv = be.let(f"{name}.Dinv{j}", 1 / diag[j])
        for i in range(j + 1, n):
            s = a[i][j]
            for k in range(j):
                s = s - lower[i][k] * lower[j][k] * diag[k]
            lower[i][j] = be.let(f"{name}.L{i}{j}", s * inv)
        lower[j][j] = inv  # keep 1/D for the solve below
    out = []
    for c, b in enumerate(rhs):
        y = list(b)
        for i in range(n):
            for k in range(i):
                y[i] = y[i] - lower[i][k] * y[k]
        x = [0] * n
        for i in reversed(range(n)):
            s = y[i] * lower[i][i]
            for k in range(i + 1, n):
                s = s - lower[k][i] * x[k]
            x[i] = be.let(f"{name}.x{c}.{i}", s)
        out.append(x)
    return out
