"""Write a flight's outputs, and ``slungload simulate`` of a flight scenario."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

from slungload.feedback import stage
from slungload.flight.comparison import fly_comparison
from slungload.flight.loop import FlightDivergedError
from slungload.flight.result import FlightResult
from slungload.flight.simulate import simulate
from slungload.output import non_finite, write_csv, write_json
from slungload.report import markdown as report
from slungload.scenarios.flight import FlightScenario, load_scenario
from slungload.tension import compression_lines


def write_outputs(result: FlightResult, out_dir: Path, *, figures: bool = True,
                  animation: bool = True) -> list[str]:
    """Write ``trajectory.csv``, ``summary.json``, figures, ``flight.gif`` and ``report.md``.

    Returns
    -------
    list of str
        Names of the files written, relative to ``out_dir``.

    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    result.summary.pop("non_finite", None)
    bad = non_finite(result.columns, result.summary)
    if bad:  # summary.json says so; slungload simulate fails on it
        result.summary["non_finite"] = bad
    write_csv(out_dir / "trajectory.csv", result.columns)
    write_json(out_dir / "summary.json", result.summary)
    written = ["trajectory.csv", "summary.json"]
    pictures: list[str] = []
    gif = None
    if figures or animation:
        from slungload.report import figures as plots  # matplotlib: only when drawing

        if figures:
            stage("drawing the figures")
            pictures = plots.figures(result, out_dir)
            if result.comparison is not None:
                pictures.append(plots.comparison(result.comparison,
                                                 out_dir / "comparison.png").name)
        if animation:
            from slungload.report.animation import animate

            stage("animating flight.gif")
            gif = animate(result, out_dir / "flight.gif").name
    report.write_report(result, out_dir / "report.md", pictures, gif)
    return written + pictures + ([gif] if gif else []) + ["report.md"]


def run_flight(scenario: str | FlightScenario, out_dir: Path, *, backend: str = "c",
               figures: bool = True, animation: bool = True, progress: bool = True,
               compare: bool = True, overrides: dict[str, Any] | None = None) -> dict:
    """Fly a closed-loop scenario and write its outputs (``slungload simulate``).

    Parameters
    ----------
    scenario : str or FlightScenario
        Built-in scenario name (``paper-two-quad``, ``paper-three-quad``,
        ``aggressive-two-quad``), a scenario TOML file, or a loaded (e.g. overridden) scenario.
    out_dir : pathlib.Path
        Folder for ``trajectory.csv``, ``summary.json``, the PNG figures, ``flight.gif`` and
        ``report.md``; created if missing.
    backend : {"c", "numpy", "casadi"}
        Model backend.
    figures, animation : bool
        Whether to draw the PNG figures and the GIF (the report links what exists).
    progress : bool
        Show a progress line on a terminal.
    compare : bool
        Fly the scenario's controller comparison (its ``compare`` list, see
        :func:`fly_comparison`); False skips it (the main run's outputs are the same).
    overrides : dict, optional
        Parameter overrides already merged into ``scenario``, recorded in ``summary.json``
        (:meth:`slungload.overrides.Overrides.record`).

    Returns
    -------
    dict
        The summary (as written to ``summary.json``).

    """
    if isinstance(scenario, str):
        scenario = load_scenario(scenario)
    changed = f" with {', '.join(overrides)} overridden" if overrides else ""
    stage(f"flying {scenario.name} ({scenario.duration:g} s simulated, {scenario.topology}, "
          f"{scenario.controller.upper()}){changed}")
    try:
        result = simulate(scenario, backend=backend, progress=progress)
    except FlightDivergedError as exc:
        # Keep what was flown: the trajectory up to the divergence, and a summary that says
        # where and when (summary.json "diverged"); then fail as before.
        if isinstance(exc.result, FlightResult):
            if overrides:
                exc.result.summary["overrides"] = overrides
            write_outputs(exc.result, Path(out_dir), figures=False, animation=False)
            print(f"slungload: the flight up to t = {exc.result.times[-1]:.3f} s is in "
                  f"{out_dir}", file=sys.stderr)
        raise
    warn_compression(result.summary)
    share = result.summary["hover_share"]
    if not share["unique"]:
        print(f"slungload: note: the hover share of the weight is not unique "
              f"({share['free_directions']} free direction(s)); flying the {share['chosen']}",
              file=sys.stderr)
    if compare and scenario.compare:
        stage(f"flying the controller comparison ({', '.join(scenario.compare).upper()})")
        fly_comparison(result, progress=progress)
    if overrides:
        result.summary["overrides"] = overrides
    write_outputs(result, Path(out_dir), figures=figures, animation=animation)
    return result.summary


def warn_compression(summary: dict) -> None:
    """Say on stderr which cables went into compression, when, and that the model fails there."""
    cables = summary.get("cables", {})
    for line in compression_lines(cables):
        print(f"slungload: warning: {line}", file=sys.stderr)
    if "stopped_at_s" in cables:
        print(f"slungload: stopped at t = {cables['stopped_at_s']:.2f} s (stop_on_compression)",
              file=sys.stderr)
