"""One run of a sweep: its scenario from the sample, its flight, its row of the results table.

Everything that does not depend on the sample is kept per process: the loaded models (and so
their compiled libraries) live in :data:`_MODELS` for the life of a worker. A run never raises:
a diverged flight, an invalid sample or any other error becomes a row with ``status =
"failed"`` and the reason, so nothing is lost. A flight that finished also gets its physical
``validity`` (``valid``, ``compression`` or ``lost``: :mod:`slungload.flight.validity`); a
failed run and an open-loop run have none (null).
"""

from __future__ import annotations

import math
import os
import re
import socket
import tempfile
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from slungload.derive.errors import UserError
from slungload.sweep.columns import FLIGHT_METRICS, OPEN_LOOP_METRICS
from slungload.sweep.samples import Sample
from slungload.sweep.spec import SweepSpec

_MODELS: dict[tuple[str, str], Any] = {}


def metric_names(spec: SweepSpec) -> tuple[str, ...]:
    """The metric columns of ``spec``'s rows."""
    return FLIGHT_METRICS if spec.base_kind == "flight" else OPEN_LOOP_METRICS


def model(topology: str, backend: str = "c") -> Any:
    """The process's loaded model of ``topology`` (loaded, or compiled, on first use)."""
    from slungload.model import load_model

    key = (topology, backend)
    if key not in _MODELS:
        _MODELS[key] = load_model(topology, backend)
    return _MODELS[key]


def build_scenario(spec: SweepSpec, raw: dict[str, Any]) -> Any:
    """The validated scenario of a table (a FlightScenario, or an open-loop Scenario)."""
    if spec.base_kind == "flight":
        from slungload.scenarios.flight import validate

        return validate(raw, spec.base_source, default_name=spec.name)
    from slungload.scenarios.open_loop import parse_scenario

    return parse_scenario(raw, spec.base_source)


def sample_scenario(spec: SweepSpec, sample: Sample) -> Any:
    """The scenario of one run (raises UserError for a sample the format rejects)."""
    from slungload.sweep.paths import PathError

    try:
        raw = spec.scenario_raw(sample.values, sample.seed)
    except (PathError, TypeError, ValueError, ArithmeticError) as exc:
        raise UserError(f"cannot apply the sample: {exc}", spec.base_source) from None
    return build_scenario(spec, raw)


def fly(spec: SweepSpec, sample: Sample) -> dict[str, Any]:
    """Fly one sample and return its row (see :func:`slungload.sweep.table.columns`)."""
    started, cpu = time.perf_counter(), time.process_time()
    row: dict[str, Any] = {"run_id": sample.run_id, "index": sample.index, "seed": sample.seed,
                           **sample.values}
    metrics = dict.fromkeys(metric_names(spec), math.nan)
    metrics["diverged"] = False
    status, reason, valid = "ok", "", None
    try:
        scenario = sample_scenario(spec, sample)
        if spec.base_kind == "flight":
            flown = _fly_flight(scenario)
            valid = flown.pop("validity")
            metrics.update(flown)
        else:
            metrics.update(_fly_open_loop(scenario))
    except Exception as exc:  # noqa: BLE001 - every failure is a row, never a lost run
        from slungload.integrate import NonFiniteStateError

        status, reason = "failed", _reason(exc)
        if isinstance(exc, NonFiniteStateError):
            metrics["diverged"] = True
            found = re.search(r"t = ([-+0-9.eE]+) s", str(exc))
            metrics["diverged_at_s"] = float(found.group(1)) if found else math.nan
    row.update(metrics)
    # CPU time beside wall time: on a shared machine their ratio shows the contention.
    row.update(status=status, validity=valid, reason=reason,
               wall_s=time.perf_counter() - started, cpu_s=time.process_time() - cpu,
               worker=f"{socket.gethostname()}:{os.getpid()}")
    return row


def failed_row(spec: SweepSpec, sample: Sample, reason: str) -> dict[str, Any]:
    """The row of a run that could not be flown (its worker kept dying, say)."""
    row: dict[str, Any] = {"run_id": sample.run_id, "index": sample.index, "seed": sample.seed,
                           **sample.values}
    row.update(dict.fromkeys(metric_names(spec), math.nan), diverged=False)
    row.update(status="failed", validity=None, reason=reason, wall_s=0.0, cpu_s=0.0, worker="")
    return row


def _reason(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0] if text else ''}"[:500]


def _fly_flight(scenario: Any) -> dict[str, Any]:
    from slungload.flight import simulate

    result = simulate(scenario, model=model(scenario.topology))
    return {**flight_metrics(result.summary), "validity": result.summary["validity"]["status"]}


def flight_metrics(summary: Mapping[str, Any]) -> dict[str, Any]:
    """The metric columns of a flight's ``summary.json`` content."""
    fe = summary["formation_error_m"].values()
    peak = summary["load_peak_deg"]
    tilts = list(summary["cable_tilt_peak_deg"].values())
    tension = _minimum_tension(summary)
    out = {f"formation_error_{ax}": max((f["max_abs"][key] for f in fe), default=math.nan)
           for ax, key in (("x_m", "x"), ("y_m", "y"), ("z_m", "z"), ("psi_deg", "psi_deg"))}
    out.update(peak_swing_deg=peak["swing"], peak_rock_deg=peak["rock"],
               peak_cable_tilt_deg=max(tilts, default=math.nan),
               min_cable_tension_N=math.nan if tension is None else tension,
               saturated_s=summary["saturated_s"],
               leader_velocity_rms_mps=summary["leader_velocity_rms_error_mps"]["norm"],
               max_joint_residual_m=summary["max_joint_residual_m"])
    return {k: float(v) for k, v in out.items()}


def _minimum_tension(summary: Mapping[str, Any]) -> float | None:
    """The least cable tension of a run [N] (``summary["cables"]``, :mod:`slungload.tension`)."""
    least = summary.get("cables", {}).get("min_tension_N", {})
    values = [float(c["value"]) for c in least.values()]
    return min(values) if values else None


def _fly_open_loop(scenario: Any) -> dict[str, Any]:
    from slungload.scenarios.open_loop import run_scenario

    with tempfile.TemporaryDirectory(prefix="slungload-sweep-") as tmp:
        summary = run_scenario(scenario, Path(tmp), progress=False)
    return {"max_joint_residual_m": float(summary["max_joint_residual_m"]),
            "energy_relative_drift": float(summary["energy"]["relative_drift"])}


def replay(spec: SweepSpec, sample: Sample, out_dir: Path) -> list[str]:
    """Fly one run again with full outputs (figures, animation, report) into ``out_dir``."""
    scenario = sample_scenario(spec, sample)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    if spec.base_kind == "flight":
        from slungload.flight import simulate, write_outputs

        return write_outputs(simulate(scenario, progress=True), out_dir)
    from slungload.scenarios.open_loop import run_scenario

    run_scenario(scenario, out_dir)
    return ["trajectory.csv", "summary.json"]
