"""``slungload simulate``: an open-loop scenario, or a closed-loop formation flight."""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path
from typing import Any

from slungload.commands.linearize import add_override_arguments

_BUILTINS = "\x00builtins\x00"
"""Stands in the epilog for the list of shipped scenarios, read only when --help is shown."""


def builtin_listing() -> str:
    """The shipped flights and open-loop scenarios, one per line, with their descriptions."""
    from slungload.derive import validation as val
    from slungload.scenarios.flight import SCENARIO_DIR

    flights, open_loop = [], []
    for path in sorted(SCENARIO_DIR.glob("*.toml")):
        if path.name.endswith(".sweep.toml"):
            continue  # sweeps run with `slungload sweep`
        try:
            raw = val.read_toml(path)
        except Exception:  # a broken shipped file must not break --help
            continue
        line = f"  {path.stem:<28} {str(raw.get('description', '')).strip()}".rstrip()
        flight = any(k in raw for k in ("leader", "guidance", "plan"))
        (flights if flight else open_loop).append(line)
    return "\n".join(["built-in flights (closed loop, LQT + Lyapunov guidance):", *flights, "",
                      "built-in open-loop scenarios:", *open_loop, "",
                      "Each is a file in " + str(SCENARIO_DIR) + "; copy one to make your own."])


class _HelpFormatter(argparse.RawDescriptionHelpFormatter):
    def add_text(self, text: str | None) -> None:
        super().add_text(builtin_listing() if text == _BUILTINS else text)


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register the ``simulate`` sub-command."""
    p = sub.add_parser("simulate", help="simulate a scenario and write its outputs",
                       description="Simulate a scenario (a built-in name such as paper-two-quad, "
                       "or a TOML file) and write trajectory.csv, summary.json and, for "
                       "formation flights, figures, an animation and report.md.",
                       epilog=_BUILTINS, formatter_class=_HelpFormatter)
    p.add_argument("scenario", help="scenario file or built-in name (listed below)")
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--backend", choices=("numpy", "casadi", "c"), default=None,
                   help="override the scenario's backend")
    p.add_argument("--no-figures", action="store_true",
                   help="flights: skip the PNG figures and the GIF (most of a flight's time)")
    p.add_argument("--stop-on-compression", action="store_true",
                   help="end the run at the first sample where a cable pushes (the rigid-cable "
                   "model stops being a rope there); the scenario's own setting otherwise")
    add_override_arguments(p)
    p.set_defaults(run=run)


def _open_loop_path(name: str) -> str:
    """A shipped open-loop scenario given by name (``open-loop-swing``), else ``name``."""
    from slungload.scenarios.flight import SCENARIO_DIR

    builtin = SCENARIO_DIR / f"{name}.toml"
    if not os.path.lexists(name) and "/" not in name and os.path.isfile(builtin):
        return str(builtin)
    return name


def overridden_flight(scenario: Any, overrides: Any) -> Any:
    """``scenario`` (a FlightScenario) with ``overrides`` merged into its parameters, checked.

    The plant, the trim thrusts and the LQT design all read ``scenario.parameters``
    (:func:`slungload.flight.setup.prepare`), so the controller is designed at the new values.
    """
    from dataclasses import replace

    from slungload.model.core import load_model
    from slungload.overrides import check

    check(load_model(scenario.topology, "numpy"), overrides, scenario.parameters,
          scenario.source, "parameters")
    return replace(scenario, parameters={**scenario.parameters, **overrides.values})


def run(args: argparse.Namespace) -> int:
    """Run the scenario into a staging folder that replaces ``--out`` only when complete."""
    from slungload.feedback import stage
    from slungload.files import json_text, staged_output
    from slungload.model.core import load_model
    from slungload.overrides import check, from_args

    start = time.perf_counter()
    overrides = from_args(args.set, args.params)

    try:
        from slungload.scenarios import flight
    except ImportError:
        flight = None
    if flight is not None and flight.is_flight_scenario(args.scenario):
        from dataclasses import replace

        from slungload.flight import run_flight

        # Validate the file (and the overrides) before touching --out.
        scenario = flight.load_scenario(args.scenario)
        if overrides:
            scenario = overridden_flight(scenario, overrides)
        if args.stop_on_compression:
            scenario = replace(scenario, stop_on_compression=True)
        with staged_output(args.out) as folder:
            summary = run_flight(scenario, folder, backend=args.backend or "c",
                                 figures=not args.no_figures, animation=not args.no_figures,
                                 overrides=overrides.record() if overrides else None)
    else:
        from slungload.scenarios.open_loop import load_scenario, resolve_topology, run_scenario

        scenario = load_scenario(_open_loop_path(args.scenario))
        if args.backend:
            scenario.backend = args.backend
        if args.stop_on_compression:
            scenario.stop_on_compression = True
        if overrides:
            name, root = resolve_topology(scenario.topology, scenario.source)
            check(load_model(name, "numpy", root), overrides, scenario.params,
                  scenario.source, "params")
            scenario.params = {**scenario.params, **overrides.values}
            scenario.overrides = overrides.record()
        with staged_output(args.out) as folder:
            summary = run_scenario(scenario, folder)
    keys = [k for k in ("max_joint_residual_m", "wall_time_s", "real_time_factor") if k in summary]
    head = {k: summary[k] for k in keys}
    if "validity" in summary:
        head["validity"] = summary["validity"]["status"]
    print(json_text(head), end="")
    if "validity" in summary:  # a flight: its validity and its true and measured errors, in
        from slungload.report.markdown import summary_rows  # words on stderr (stdout is JSON)

        for name, value in summary_rows(summary):
            stage(f"{name}: {value}")
    print(f"wrote {args.out}/")
    if summary.get("non_finite"):  # never exit 0 with NaN or inf in the outputs unsaid
        print(f"slungload: error: {args.out}: the outputs hold NaN or infinite values (null in "
              f"summary.json), in {', '.join(summary['non_finite'][:5])}; the run is not "
              "usable (summary.json non_finite lists them)", file=sys.stderr)
        return 1
    report = Path(args.out) / "report.md"
    stage(f"done in {time.perf_counter() - start:.1f} s"
          + (f"; open {report}" if report.is_file() else f"; results in {args.out}/"))
    return 0
