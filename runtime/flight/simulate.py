"""Fly a scenario: prepare it, run the compiled or the Python loop, measure the result."""

from __future__ import annotations

import gc
import time

import numpy as np

from slungload.derive.errors import UserError
from slungload.feedback import Progress
from slungload.flight import kernel, metrics
from slungload.flight.loop import FlightDivergedError
from slungload.flight.loop import fly as fly_python
from slungload.flight.peaks import PeakTracker
from slungload.flight.result import FlightLog, FlightResult
from slungload.flight.setup import FlightSetup, prepare
from slungload.model import Model
from slungload.scenarios.flight import FlightScenario

LOOPS = ("auto", "compiled", "python")


def simulate(scenario: FlightScenario, backend: str = "c", progress: bool = False,
             model: Model | None = None, *, loop: str = "auto") -> FlightResult:
    """Fly a scenario and compute its trajectory columns and summary.

    Parameters
    ----------
    scenario : FlightScenario
        From :func:`slungload.scenarios.flight.load_scenario`.
    backend : {"c", "numpy", "casadi"}
        Model backend; ``c`` is by far the fastest.
    progress : bool
        Show a progress line on a terminal.
    model : Model, optional
        An already loaded model of ``scenario.topology`` (saves loading it again).
    loop : {"auto", "compiled", "python"}
        ``auto`` runs the compiled loop (:mod:`slungload.flight.kernel`) when the plant is the C
        backend and the controller symbolic, else the Python loop; ``python`` forces the
        reference loop; ``compiled`` insists on the compiled one.

    Returns
    -------
    FlightResult
        Output samples, ``trajectory.csv`` columns and ``summary.json`` content.

    Raises
    ------
    FlightDivergedError
        When the state stops being finite (the formation tumbled, or a plant step too large
        for the elastic cables); its ``result`` is the flight up to the last finite output
        sample, with ``summary["diverged"]`` saying when and in which states.

    """
    if loop not in LOOPS:
        raise ValueError(f"loop must be one of {', '.join(LOOPS)}, got {loop!r}")
    t_setup = time.perf_counter()
    setup = prepare(scenario, backend, model)
    s, m = setup.scenario, setup.model
    compiled = None if loop == "python" else kernel.compiled_kernel(setup.law, m)
    if loop == "compiled" and compiled is None:
        raise UserError("the compiled control loop needs the C backend, a controller written "
                        "over ops (the LQT) and a C compiler")
    setup_time = time.perf_counter() - t_setup

    meter = Progress(s.duration) if progress else None
    # The loop allocates only short-lived objects (freed by reference counting); a cyclic
    # garbage collection pass over the whole heap (SymPy, matplotlib) in the middle of it
    # costs as much as the flight, so the collector waits until the loop is done.
    gc_was_enabled = gc.isenabled()
    gc.disable()
    failure = None
    t_loop = time.perf_counter()
    try:
        if compiled is not None:
            rows, states, peaks = kernel.fly(setup, compiled, meter)
        else:
            rows, states, peaks = fly_python(setup, meter)
    except FlightDivergedError as exc:
        failure, rows, states, peaks = exc, exc.log, exc.states, exc.peaks
    finally:
        wall = time.perf_counter() - t_loop
        if gc_was_enabled:
            gc.enable()
        if meter is not None:
            meter.close()

    result = _result(setup, rows, states, peaks, wall=wall, setup_time=setup_time,
                     loop="python" if compiled is None else "compiled")
    if failure is not None:
        result.summary["diverged"] = {
            "t_s": failure.t, "plant_step": failure.step, "states": failure.where,
            "kept_until_s": float(result.times[-1]),
            "note": "the state stopped being finite; the outputs are the flight up to the last "
                    "finite output sample"}
        failure.result = result
        raise failure
    return result


def _result(setup: FlightSetup, rows: np.ndarray, states: np.ndarray, peaks: PeakTracker, *,
            wall: float, setup_time: float, loop: str) -> FlightResult:
    """Columns and summary of the flown (or partly flown) output samples ``states``."""
    s, m, law = setup.scenario, setup.model, setup.law
    log = FlightLog.from_rows(law.log, rows, [q.name for q in setup.quads], law.followers)
    times = np.arange(len(states)) * s.output_every / s.control_rate
    result = FlightResult(s, m, setup.params, setup.quads, setup.offsets, times, states, {})
    result.columns = metrics.columns(result, log)
    result.summary = metrics.summary(result, log, wall=wall, setup=setup_time,
                                     trim_residual=setup.trim_residual, backend=m.backend)
    result.summary["loop"] = loop
    report = getattr(law.controller, "summary", None)
    if callable(report):  # a controller's own account (the NMPC's solve times)
        result.summary[law.controller.name] = report()
    if s.plan is not None:
        from slungload.flight.plan_tracking import tracking_summary

        result.summary["plan_tracking"] = tracking_summary(result)
    result.summary["hover_share"] = {
        "unique": setup.share_free == 0, "free_directions": setup.share_free,
        "chosen": "the only one" if setup.share_free == 0 else
        "least-norm thrusts (the smallest sum of squared thrusts that hovers level)",
        "trim_thrust_N": {q.name: q.trim for q in setup.quads}}
    if "cables" in result.summary:
        result.summary["cables"]["sampled"] = (
            f"min_tension_N and compression: at the output samples ({s.output_rate:g} Hz)")
        result.summary["cables"]["every_plant_step"] = peaks.summary(m, s.plant_dt)
        if "stopped_at_s" in result.summary["cables"]:
            result.summary["cables"]["every_plant_step"]["note"] = (
                "over the whole flight, also after stopped_at_s, where the samples end")
    return result
