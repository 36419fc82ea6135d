"""The flight file's ``[nmpc]`` table: horizon, model, constraints and weights, checked.

Every key, with its default:

.. code-block:: toml

    controller = "nmpc"

    [nmpc]
    model = "two_quad"        # the NMPC's own model (default: the flight's topology); another
                              # derived topology makes model error measurable, e.g. rigid
                              # cables (three_quad) controlling 4-link ones (three_quad_k4)
    horizon = 1.0             # s of prediction
    nodes = 10                # shooting intervals over the horizon (2..60)
    substeps = 1              # RK4 steps per interval (1..8)
    refresh = 2               # a node's sensitivities are recomputed every this many control
                              # steps, in turn (1..4; node 0's every step; runtime/nmpc/rti.py)
    tension_min = 0.2         # N: least tension at both ends of every cable body
    separation_min = 0.5      # m: least distance between any two quadrotors' centres
    qp_solver = "daqp"        # "daqp": the QP condensed onto the rotor thrusts, DAQP's dense
                              # active set; "hpipm": the sparse stage-wise QP, HPIPM's Riccati
                              # interior point (both in the CasADi wheel).  DAQP measured
                              # faster per step (README "Real-time NMPC": 17 against 30 ms on
                              # two_quad, same run)
    qp_iterations = 30        # iterations per control step (DAQP: 50 times this)
    parameters = {}           # the NMPC model's parameters that differ from its defaults;
                              # the flight's [parameters] and --set change the plant only
    q = { position = 400.0 }  # state weights by group (control.tvlqr.WEIGHT_GROUPS)
    r = { thrust = 0.25 }     # input weights by group (control.tvlqr.INPUT_GROUPS)

The defaults of ``q`` and ``r`` are the time-varying LQR's (:data:`slungload.control.tvlqr.
DEFAULT_Q`), so a hover NMPC and the hover LQR of the same interval share one cost.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from slungload.control.tvlqr import INPUT_GROUPS, WEIGHT_GROUPS
from slungload.derive import validation as val
from slungload.derive.errors import UserError
from slungload.scenarios.flight_tables import _group_weights, _topology

KEYS = {"model", "horizon", "nodes", "substeps", "refresh", "tension_min", "separation_min",
        "qp_solver", "qp_iterations", "parameters", "q", "r"}
QP_SOLVERS = ("daqp", "hpipm")
MAX_NODES = 60
MAX_SUBSTEPS = 8
MAX_HORIZON = 10.0  # s: far beyond what the formation's swing needs


@dataclass(frozen=True)
class NMPCSettings:
    """A checked ``[nmpc]`` table (module docstring: every field and its default)."""

    model: str | None = None
    horizon: float = 1.0
    nodes: int = 10
    substeps: int = 1
    refresh: int = 2
    tension_min: float = 0.2
    separation_min: float = 0.5
    qp_solver: str = "daqp"
    qp_iterations: int = 30
    parameters: dict[str, float] = field(default_factory=dict)
    q: dict[str, float] = field(default_factory=dict)
    r: dict[str, float] = field(default_factory=dict)

    @property
    def interval(self) -> float:
        """Length of one shooting interval [s]."""
        return self.horizon / self.nodes


def _count(value: Any, lo: int, hi: int, source: str, entry: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise UserError(f"expected a whole number in {lo}..{hi}, got {val.shown(value)}",
                        source, entry)
    return value


def parse(raw: Any, source: str) -> NMPCSettings:
    """Check the ``[nmpc]`` table ``raw`` (``None``: every default)."""
    if raw is None:
        return NMPCSettings()
    table: Mapping[str, Any] = val.table(raw, source, "nmpc", KEYS)
    out: dict[str, Any] = {}
    if "model" in table:
        out["model"] = _topology(table["model"], source)
    if "horizon" in table:
        out["horizon"] = val.number(table["horizon"], source, "nmpc.horizon", positive=True,
                                    maximum=MAX_HORIZON)
    for key, hi in (("nodes", MAX_NODES), ("substeps", MAX_SUBSTEPS), ("refresh", 4),
                    ("qp_iterations", 500)):
        if key in table:
            out[key] = _count(table[key], 2 if key == "nodes" else 1, hi, source,
                              f"nmpc.{key}")
    for key in ("tension_min", "separation_min"):
        if key in table:
            out[key] = val.number(table[key], source, f"nmpc.{key}", nonnegative=True,
                                  maximum=1e4)
    if "qp_solver" in table:
        out["qp_solver"] = val.choice(table["qp_solver"], QP_SOLVERS, source, "nmpc.qp_solver",
                                      "QP solver")
    if "parameters" in table:
        params = val.table(table["parameters"], source, "nmpc.parameters")
        out["parameters"] = {str(k): val.number(v, source, val.entry_of("nmpc.parameters", k))
                             for k, v in params.items()}
    if "q" in table:
        out["q"] = _group_weights(table["q"], WEIGHT_GROUPS, source, "nmpc.q", positive=False)
    if "r" in table:
        out["r"] = _group_weights(table["r"], INPUT_GROUPS, source, "nmpc.r", positive=True)
    return NMPCSettings(**out)
