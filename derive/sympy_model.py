"""The model on SymPy: each function as a straight-line program of named assignments.

Running the derivation with :class:`derive.algebra.SympyBackend` records every intermediate
(rotation matrices, positions, condensed branch matrices, ...) under a readable name.  The
program is pruned to what the outputs need and printed as Python by the template; nothing is
expanded or inverted symbolically, so the code grows linearly with the number of bodies.
"""

from __future__ import annotations

import keyword
from collections import Counter
from dataclasses import dataclass
from typing import Any

import sympy as sp

from slungload.derive import algebra as al
from slungload.derive import newton_euler as ne
from slungload.derive.functions import FUNCTIONS
from slungload.derive.topology import Layout


@dataclass(frozen=True)
class Program:
    """A function as inputs used, assignments and outputs.

    Attributes
    ----------
    name : str
        Function name (``rhs``, ``mass_matrix``, ...).
    args : tuple of str
        Argument names (``x``, ``u``, ``p``).
    inputs : tuple of (str, str, int)
        (local name, argument, slot) for every slot the program reads.
    assignments : tuple of (sympy.Symbol, sympy.Expr)
        In evaluation order.
    outputs : tuple of tuple of sympy.Expr
        One flat tuple per output.
    """

    name: str
    args: tuple[str, ...]
    inputs: tuple[tuple[str, str, int], ...]
    assignments: tuple[tuple[Any, Any], ...]
    outputs: tuple[tuple[Any, ...], ...]

    def op_count(self) -> int:
        """Arithmetic operations, counted by SymPy, over assignments and outputs."""
        exprs = [e for _, e in self.assignments] + [e for o in self.outputs for e in o]
        return sum(count_ops(e) for e in exprs)


def build_program(layout: Layout, fname: str) -> Program:
    """Run the derivation on SymPy for one function and prune unused assignments."""
    arg_names, _, builder = FUNCTIONS[fname]
    be = al.SympyBackend()
    system = ne.build_system(be, layout)
    outputs = [[sp.sympify(e) for e in o] for o in builder(system)]
    needed: set[Any] = set()
    for o in outputs:
        for e in o:
            needed |= e.free_symbols
    kept = []
    for symbol, expr in reversed(be.assignments):
        if symbol in needed:
            kept.append((symbol, expr))
            needed |= expr.free_symbols
    kept.reverse()
    slots = {"x": (system.x, layout.state_names), "u": (system.u, layout.input_names),
             "p": (system.p, layout.param_names)}
    inputs = []
    for arg in arg_names:
        symbols, _ = slots[arg]
        inputs += [(str(sym), arg, i) for i, sym in enumerate(symbols) if sym in needed]
    unused = needed - {s for s, _ in kept} - {s for a in arg_names for s in slots[a][0]}
    if unused:
        names = sorted(map(str, unused))
        raise RuntimeError(f"{fname} reads symbols outside its arguments: {names}")
    return _checked(Program(fname, arg_names, tuple(inputs), tuple(kept),
                            tuple(tuple(o) for o in outputs)))


def build_jvp_program(layout: Layout) -> Program:
    """Forward-mode derivative of ``rhs``: (d xdot/d x) dx + (d xdot/d u) du.

    Each assignment s = e(v...) gets a tangent d_s = sum over v of (de/dv) d_v, differentiated
    by SymPy one small expression at a time, so the program stays a few times the size of
    ``rhs`` (a dense symbolic Jacobian would be nx times).
    """
    base = build_program(layout, "rhs")
    tangent: dict[Any, Any] = {}
    inputs = list(base.inputs)
    for local, arg, slot in base.inputs:
        if arg in ("x", "u"):
            d = sp.Symbol(f"_d__{local}", real=True)
            tangent[sp.Symbol(local, real=True)] = d
            inputs.append((str(d), f"d{arg}", slot))

    def derivative(expr: Any) -> Any:
        return _forward(expr, tangent, {})

    assignments = []
    for symbol, expr in base.assignments:
        assignments.append((symbol, expr))
        d = derivative(expr)
        if d != 0:
            tangent[symbol] = sp.Symbol(f"_d__{symbol}", real=True)
            assignments.append((tangent[symbol], d))
    outputs = (tuple(derivative(e) for e in base.outputs[0]),)
    needed: set[Any] = set()
    for e in outputs[0]:
        needed |= e.free_symbols
    kept = []
    for symbol, expr in reversed(assignments):
        if symbol in needed:
            kept.append((symbol, expr))
            needed |= expr.free_symbols
    kept.reverse()
    inputs = [i for i in inputs if sp.Symbol(i[0], real=True) in needed]
    return _checked(Program("rhs_jvp", ("x", "u", "p", "dx", "du"), tuple(inputs), tuple(kept),
                            outputs))


# Names the generated module uses inside every function besides the program's own.
RESERVED = frozenset({"x", "u", "p", "dx", "du", "np", "_check", "_stack"})


def _checked(program: Program) -> Program:
    """Fail loudly if two locals of a program share a name (a bug in the naming scheme).

    ``algebra.identifier`` makes names distinct by construction; this guards the construction.
    """
    names = [local for local, _, _ in program.inputs] + [str(s) for s, _ in program.assignments]
    clashes = sorted({n for n, k in Counter(names).items() if k > 1} | (set(names) & RESERVED))
    bad = [n for n in names if not n.isidentifier() or keyword.iskeyword(n)]
    if clashes or bad:
        raise RuntimeError(f"{program.name}: generated names collide {clashes} or are not "
                           f"identifiers {bad}")
    return program


def _forward(expr: Any, tangent: dict[Any, Any], memo: dict[Any, Any]) -> Any:
    """Forward-mode derivative of ``expr`` in one pass over its tree (sum, product, power).

    ``tangent`` maps symbols to their tangents; symbols not in it are constants.  One pass is
    several times faster than a ``sympy.diff`` per free symbol on these sums of products.
    """
    if expr in memo:
        return memo[expr]
    if expr.is_Symbol:
        out = tangent.get(expr, sp.S.Zero)
    elif expr.is_Number:
        out = sp.S.Zero
    elif expr.is_Add:
        out = sp.Add(*[_forward(a, tangent, memo) for a in expr.args])
    elif expr.is_Mul:
        args = expr.args
        terms = []
        for i, a in enumerate(args):
            da = _forward(a, tangent, memo)
            if da != 0:
                terms.append(sp.Mul(*args[:i], *args[i + 1:], da))
        out = sp.Add(*terms)
    elif type(expr) is al.SympyBackend.Ramp:
        d = _forward(expr.args[0], tangent, memo)
        out = sp.S.Zero if d == 0 else al.SympyBackend.Step(expr.args[0]) * d
    elif type(expr) is al.SympyBackend.Step:
        out = sp.S.Zero
    elif expr.is_Pow and expr.exp.is_Number:
        db = _forward(expr.base, tangent, memo)
        out = sp.S.Zero if db == 0 else expr.exp * expr.base ** (expr.exp - 1) * db
    else:
        raise NotImplementedError(f"no forward rule for {type(expr).__name__}")
    memo[expr] = out
    return out


def pycode(expr: Any) -> str:
    """Print one expression as plain Python arithmetic that broadcasts over NumPy arrays.

    A small printer for the only node types the derivation makes (sums, products, integer
    powers, symbols, rationals): SymPy's general printer spends most of its time re-sorting
    terms.  Terms are printed in SymPy's own argument order, which does not depend on hashing.
    """
    if expr.is_Symbol:
        return expr.name
    if expr.is_Integer:
        return str(int(expr))
    if expr.is_Rational:
        return f"({expr.p}/{expr.q})"
    if expr.is_Float:
        return repr(float(expr))
    if expr.is_Add:
        out = ""
        for k, term in enumerate(expr.args):
            text = pycode(term)
            if text.startswith("-"):
                out += (" - " if k else "-") + text[1:]
            else:
                out += (" + " if k else "") + text
        return out
    if expr.is_Mul:
        num, den, sign = [], [], ""
        for a in expr.args:
            if a.is_Number and a.is_negative:
                sign = "-" if not sign else ""
                a = -a
                if a == 1:
                    continue
            if a.is_Pow and a.exp.is_Integer and a.exp < 0:
                den.append(_factor(a.base ** (-a.exp)))
            else:
                num.append(_factor(a))
        text = "*".join(num) if num else "1"
        if den:
            text += "/" + (den[0] if len(den) == 1 else "(" + "*".join(den) + ")")
        return sign + text
    if type(expr) is al.SympyBackend.Ramp:
        return f"np.maximum({pycode(expr.args[0])}, 0.0)"
    if type(expr) is al.SympyBackend.Step:
        return f"np.heaviside({pycode(expr.args[0])}, 0.0)"
    if expr.is_Pow and expr.exp.is_Integer:
        base = _factor(expr.base)
        n = int(expr.exp)
        if n == 2:
            return f"({base}*{base})"
        if n == -1:
            return f"(1/{base})"
        return f"({base}**{n})"
    raise NotImplementedError(f"cannot print {type(expr).__name__}")


def _factor(expr: Any) -> str:
    """A factor of a product: sums and negative numbers in parentheses."""
    text = pycode(expr)
    return f"({text})" if expr.is_Add or text.startswith("-") else text


def count_ops(expr: Any) -> int:
    """Arithmetic operations of an expression as :func:`pycode` prints it (+, -, *, /, neg)."""
    if expr.is_Atom:
        return 0
    inner = sum(count_ops(a) for a in expr.args)
    if type(expr) in (al.SympyBackend.Ramp, al.SympyBackend.Step):
        return inner + 1
    if expr.is_Pow:
        return inner + (1 if expr.exp in (2, -1) else 2)
    return inner + len(expr.args) - 1
