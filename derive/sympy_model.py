"""The model on SymPy: each function as a straight-line program of named assignments.

Running the derivation with :class:`derive.algebra.SympyBackend` records every intermediate
(rotation matrices, positions, condensed branch matrices, ...) under a readable name.  The
program is pruned to what the outputs need and printed as Python by the template; nothing is
expanded or inverted symbolically, so the code grows linearly with the number of bodies.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import sympy as sp
from sympy.printing.pycode import PythonCodePrinter

from derive import algebra as al
from derive import newton_euler as ne
from derive.functions import FUNCTIONS
from derive.topology import Layout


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
        return int(sum(sp.count_ops(e) for e in exprs))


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
    return Program(fname, arg_names, tuple(inputs), tuple(kept),
                   tuple(tuple(o) for o in outputs))


class _Printer(PythonCodePrinter):
    """Plain Python arithmetic that broadcasts over NumPy arrays (no math-module calls)."""

    def _print_Pow(self, expr: Any, rational: bool = False) -> str:
        base, exp = expr.args
        if exp == 2:
            b = self.parenthesize(base, 100)
            return f"{b}*{b}"
        if exp == -1:
            return f"1/{self.parenthesize(base, 100)}"
        return super()._print_Pow(expr, rational=rational)


_PRINTER = _Printer({"fully_qualified_modules": False, "standard": "python3"})


def pycode(expr: Any) -> str:
    """Print one expression as Python source."""
    return _PRINTER.doprint(expr)
