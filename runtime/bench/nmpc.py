"""The ``nmpc`` part of ``slungload bench``: the real-time NMPC's time per control step.

Every case flies the first :data:`SECONDS` of a shipped NMPC flight in the Python loop (the
NMPC's only loop) and reads the controller's own timing (:mod:`slungload.nmpc.rti`): every
control step's wall time, split into the compiled stages (model, sensitivities, constraint
and cost Jacobians), the QP solve and the rest (shift, references, condensing or assembly,
Python).  The cases: two_quad (paper-two-quad-nmpc), three_quad (harsh-step-three-quad-nmpc,
whose north step makes the horizon work) and the same step with 4-link cables flown by the
rigid-cable NMPC (a K = 4 plant, a K = 1 model), each with both QP forms (HPIPM sparse, DAQP
condensed).

Rows give the median over the steps with the minimum and maximum, and the 99th percentile in
the note; the targets of issue 17 are checked on the default solver.  The load average at
each case is in its note: the machine is shared, and other work slows every number.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from slungload.bench.core import Stats, Table, format_seconds, load_average
from slungload.derive import validation as val
from slungload.flight.loop import fly
from slungload.flight.setup import prepare
from slungload.scenarios import flight as fl
from slungload.scenarios.flight import SCENARIO_DIR

SECTION = "nmpc"
SECONDS = 1.5
"""Flown per case: the hover, then the north step at 1 s (the horizon sees it from 0 s)."""
CASES = (("two_quad", "paper-two-quad-nmpc", {}),
         ("three_quad", "harsh-step-three-quad-nmpc", {}),
         # The 4-link plant under the rigid-cable NMPC (nmpc.state_map).  The NMPC on the
         # 118-state K = 4 model itself was not measured: gcc -O2 on its stages ran 25 min
         # and 3 GB without finishing (load 4).
         ("three_quad_k4 plant, three_quad NMPC", "harsh-step-three-quad-k4",
          {"model": "three_quad"}))
QUICK = CASES[:2]
SOLVERS = ("hpipm", "daqp")
TARGETS = {"two_quad": (5.0e-3, 10.0e-3), "three_quad": (15.0e-3, None)}
"""Issue 17's targets: median per step [s] and 99th percentile [s] (None: no target)."""


def scenario(base: str, settings: dict[str, Any], solver: str,
             seconds: float = SECONDS) -> Any:
    """A shipped flight cut to ``seconds``, flown by the NMPC with ``solver``."""
    path = str(SCENARIO_DIR / f"{base}.toml")
    raw = val.read_toml(path)
    raw["simulation"]["duration"] = seconds
    raw["controller"] = "nmpc"
    raw.pop("compare", None)
    raw.setdefault("nmpc", {}).update({**settings, "qp_solver": solver})
    return fl.validate(raw, path)


def _p99(v: np.ndarray) -> str:
    return format_seconds(float(np.percentile(v, 99)))


def nmpc_rows(table: Table, cases: tuple = CASES, say: Any = None) -> dict[str, Any]:
    """Add the rows of every case and solver; return the results by (topology, solver)."""
    out: dict[Any, Any] = {}
    for name, base, settings in cases:
        for solver in SOLVERS:
            if say is not None:
                say(f"NMPC: {name} ({base}), {solver}, {SECONDS:g} s flown")
            setup = prepare(scenario(base, settings, solver), "c")
            fly(setup)
            controller = setup.law.controller
            ctl, t = controller.summary(), controller.rti.times
            out[name, solver] = (ctl, t)
            total, model_t, qp = (np.asarray(v) for v in (t.total, t.model, t.qp))
            rest = total - model_t - qp
            label = f"{name} {solver}"
            table.add(SECTION, f"{label} per step", Stats(tuple(total)),
                      f"p99 {_p99(total)}; {ctl['steps']} steps, "
                      f"{ctl['steps_over_control_period']} over the "
                      f"{ctl['control_period_ms']:g} ms period; relaxed "
                      f"{ctl['relaxed_steps']}, kept {ctl['kept_steps']}; "
                      f"load {load_average()}")
            table.add(SECTION, f"{label} model + Jacobians (compiled)", Stats(tuple(model_t)),
                      f"p99 {_p99(model_t)}; {ctl['nodes']} nodes of "
                      f"{ctl['horizon_s'] / ctl['nodes']:g} s")
            table.add(SECTION, f"{label} QP solve", Stats(tuple(qp)),
                      f"p99 {_p99(qp)}; iterations median {ctl['qp_iterations']['median']:g}, "
                      f"max {ctl['qp_iterations']['max']}")
            table.add(SECTION, f"{label} rest (Python, condensing or assembly)",
                      Stats(tuple(rest)), f"p99 {_p99(rest)}")
    return out


def nmpc_targets(table: Table, results: dict[Any, Any], ran: bool,
                 solver: str = "daqp") -> None:
    """Issue 17's targets as met / not met, on ``solver``."""
    for name, (median_limit, p99_limit) in TARGETS.items():
        case = (f"{name}: NMPC step median < {median_limit * 1e3:g} ms"
                + (f", p99 < {p99_limit * 1e3:g} ms" if p99_limit else ""))
        r = results.get((name, solver))
        if r is None:
            table.add("targets", case, note="not measured in this run" if not ran else "failed")
            continue
        total = np.asarray(r[1].total)
        med, p99 = float(np.median(total)), float(np.percentile(total, 99))
        ok = med < median_limit and (p99_limit is None or p99 < p99_limit)
        table.add("targets", case, note=("met: " if ok else "NOT met: ")
                  + f"median {format_seconds(med)}, p99 {format_seconds(p99)} ({solver}); "
                  f"load {load_average()}")
