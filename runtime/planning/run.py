"""Plan a task end to end: trims, transcription, IPOPT, verification, and the output folder.

The folder holds ``plan.csv`` (the re-simulated fine grid, with trajectory.csv's columns),
``plan.json``, ``plan.npz`` (a :class:`~slungload.planning.reference.PlanReference`),
``flight.toml`` (flies the plan with the ``tvlqr`` controller), ``figures/`` and
``report.md``.  It is written to a staging folder and renamed into place, so a failed or
interrupted plan leaves ``--out`` as it was.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from slungload.derive.escape import md_text
from slungload.derive.validation import quoted
from slungload.feedback import stage
from slungload.files import json_text, staged_output, write_text
from slungload.model.core import Model
from slungload.output import write_csv
from slungload.planning import figures, ocp
from slungload.planning.feasibility import prove_infeasible
from slungload.planning.reference import PlanReference
from slungload.planning.result import PlanResult, columns, record, verdict
from slungload.planning.task import PlanTask
from slungload.planning.verify import verify

HOLD_S = 2.0
"""Seconds the shipped flight file holds the final hover after the plan (>= 1 s: the
residual swing 1 s after arrival is measured inside it)."""


def plan(model: Model, task: PlanTask, params: np.ndarray,
         progress: Any = None) -> PlanResult:
    """Solve ``task`` on ``model`` and verify the result (see the module docstring)."""
    stage(f"trimming and transcribing {task.name} on {model.name}")
    prob = ocp.build(model, task, params)
    proof = prove_infeasible(prob)
    if proof is not None:
        sol = ocp.Solution(ocp.initial_guess(prob), "infeasible", f"not solved: {proof.reason}",
                           0, 0.0, {}, proof.family, {proof.family: proof.violation})
    else:
        stage(f"solving: {prob.sizes['variables']} variables, {prob.sizes['constraints']} "
              "constraints (IPOPT)")
        sol = ocp.solve(prob, progress=progress)
    X, F, T = prob.unpack(sol.w)
    times = np.linspace(0.0, T, task.nodes + 1)
    ver = None
    if sol.status == "solved" and np.all(np.isfinite(sol.w)):
        stage("verifying: re-simulating every interval, constraints on 10 points per interval")
        ver = verify(model, prob.params, prob.path.margins, times, X, F)
    return PlanResult(prob, sol, ver, times, X, F)


def flight_file(task: PlanTask, model: Model) -> str:
    """A flight that flies the plan (``slungload simulate DIR/flight.toml``)."""
    lines = [f"# Flies the plan {task.name} written beside it by `slungload plan`.",
             f"name = {quoted(task.name + '-flight')}",
             f"description = {quoted('tracks plan.npz: planned inputs plus a time-varying LQR')}",
             'controller = "tvlqr"', "", "[plan]", 'file = "plan.npz"', f"hold = {HOLD_S}", ""]
    return "\n".join(lines)


def report(result: PlanResult, rec: dict[str, Any], pictures: list[str]) -> str:
    """report.md of a plan."""
    task = result.problem.task
    lines = [f"# Plan {md_text(task.name)}", "", md_text(task.description), "",
             f"**Outcome:** {verdict(rec)}.", "",
             "| quantity | value |", "|---|---|",
             f"| model | {md_text(rec['model'])} |",
             f"| start -> goal (load, NED m) | {list(task.start)} -> {list(task.goal)} |",
             f"| duration | {rec['duration_s']:.3f} s "
             f"({'minimum time' if task.free_time else 'fixed'}) |",
             f"| intervals x RK4 steps | {task.nodes} x {task.substeps} |",
             f"| IPOPT iterations, wall time | {rec['solver']['iterations']}, "
             f"{rec['solver']['wall_s']:.2f} s ({task.hessian} Hessian) |"]
    if "defect" in rec:
        d = rec["defect"]
        lines.append(f"| re-simulation defect (DOP853, 1e-10), max / median | "
                     f"{d['max']:.2e} / {d['median']:.2e} (tolerance {d['tolerance']:g}) |")
    if "peak_cable_tilt_deg" in rec:
        lines += [f"| peak cable tilt from vertical | {rec['peak_cable_tilt_deg']['value']:.1f}"
                  f" deg ({rec['peak_cable_tilt_deg']['cable']}) |",
                  f"| least cable tension (fine grid) | {rec['least_tension_N']:.3f} N "
                  f"(T_min {task.tension_min:g} N) |",
                  f"| peak rotor speed | {rec['rotors']['peak_rpm']:.0f} rpm "
                  f"(limit {rec['rotors']['max_rpm']:.0f}) |"]
    lines += ["", "## Objective terms", "", "| term | value |", "|---|---|"]
    lines += [f"| {k} | {v:.4g} |" for k, v in rec["objective"].items()]
    if "fine_grid" in rec:
        lines += ["", "## Least margin of every constraint family", "",
                  "On the re-simulated plan, 10 points per interval (negative: violated).", "",
                  "| family | least margin | where | t [s] |", "|---|---|---|---|"]
        for fam, m in rec["fine_grid"]["margins"].items():
            t = "" if m["t"] is None else f"{m['t']:.2f}"
            lines.append(f"| {fam} | {m['least']:.4g} {rec['units'].get(fam, '')} | "
                         f"{m['where']} | {t} |")
    lines += ["", "## Fly it", "", "`slungload simulate flight.toml --out flight` tracks the "
              "plan with its inputs as feedforward and a time-varying LQR.", ""]
    lines += [f"![{p}]({p})" for p in pictures]
    return "\n".join(lines) + "\n"


def write(result: PlanResult, out: str | Path, figures_on: bool = True) -> dict[str, Any]:
    """Write the output folder; return plan.json's record."""
    prob = result.problem
    model, task = prob.model, prob.task
    ver = result.verification
    cols = None if ver is None else columns(model, prob.params, ver.t, ver.x, ver.f)
    rec = record(result, cols)
    with staged_output(out) as folder:
        write_text(folder / "plan.json", json_text(rec))
        if cols is not None:
            write_csv(folder / "plan.csv", cols)
            _reference(result).save(folder / "plan.npz")
            write_text(folder / "flight.toml", flight_file(task, model))
        pictures: list[str] = []
        if figures_on and cols is not None:
            stage("figures")
            (folder / "figures").mkdir()
            lo, hi = prob.rotor_bounds
            k_f = float(model.body_spec(model.layout.quadrotors[0])["thrust_coefficient"])
            limits = (math.sqrt(lo.min() / k_f), math.sqrt(hi.max() / k_f))
            for name, draw in (("paths", lambda p: figures.paths(model, task, cols, p)),
                               ("tension", lambda p: figures.tensions(model, task, cols, p)),
                               ("rotors", lambda p: figures.rotors(model, cols, limits, p)),
                               ("swing", lambda p: figures.swing(model, cols, p))):
                draw(folder / "figures" / f"{name}.png")
                pictures.append(f"figures/{name}.png")
        write_text(folder / "report.md", report(result, rec, pictures))
    return rec


def _reference(result: PlanResult) -> PlanReference:
    return PlanReference(result.model.name, result.problem.params, result.times, result.X,
                         result.inputs())
