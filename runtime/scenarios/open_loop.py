"""Open-loop scenarios: a formation, an initial state in physical terms, an input schedule.

A scenario file (TOML)::

    topology = "two_quad"          # shipped name, star:N, or a formation file (see below)
    duration = 3.0                 # s
    output_rate = 100.0            # rows per second in trajectory.csv; duration * output_rate
                                   # must be a whole number (at most MAX_ROWS)
    integrator = "adaptive"        # or "rk4" (then: step = 1e-3)
    backend = "c"                  # numpy | casadi | c
    stop_on_compression = false    # true: end the run (outputs and summary) at the first
                                   # sample where a cable pushes (slungload.tension)

    [params]                       # overrides by parameter name, checked like a formation
    "quad1.mass" = 0.7             # file (slungload.params.checked_params)

    [initial]
    position = [0.0, 0.0, -10.0]   # root (load) centre of mass, world NED, m
    velocity = [0.0, 0.0, 0.0]     # root velocity, m/s
    attitude = { cable1 = { euler_deg = [10, 0, 0] }, quad2 = { quaternion = [1, 0, 0, 0] } }
    rate = { quad1 = [0.0, 0.0, 0.5] }   # body-frame angular velocity, rad/s

    [[input]]                      # from t on (piecewise constant; unnamed values carry over)
    t = 0.0
    quad1 = { thrust = "hover", torque = [0, 0, 0] }   # N (or "hover"), N m
    quad2 = { rotors = [1.9, 1.9, 1.9, 1.9] }          # the four rotor forces, N
    load = { force = [0.5, 0, 0] }                     # external world force at the CoM, N

A formation file as ``topology`` (relative to the scenario file, else to the working folder) is
matched by its spec hash: the shipped model when its lock records that hash, otherwise a model
derived from the file into the cache (:func:`derived_models_dir`). Runs are bounded: RK4 steps
(``integrate.MAX_FIXED_STEPS``), adaptive steps (up front: a duration beyond
``integrate.MAX_ADAPTIVE_SPAN``) and step size, rows; ``summary.json`` is strict JSON, with
``null`` for a value that is not finite.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from slungload import integrate, output, tension
from slungload.control.rotors import forces_to_inputs, inputs_to_physical
from slungload.derive import validation as val
from slungload.derive.errors import UserError
from slungload.elastic import stretch_slots
from slungload.feedback import Progress
from slungload.model.core import BACKENDS, Model, load_model
from slungload.model.integrity import intact
from slungload.params import checked_params
from slungload.stable_step import check_plant_step
from slungload.state import make_state
from slungload.trim import hover_state, hover_thrusts

TOP = {"topology", "duration", "output_rate", "integrator", "step", "backend", "params",
       "initial", "input", "description", "stop_on_compression"}
INITIAL = {"position", "velocity", "attitude", "rate"}
INPUT = {"thrust", "torque", "rotors", "force"}
ATTITUDE = {"euler_deg", "euler", "quaternion"}
MAX_ROWS = 1_000_000
"""Most rows of trajectory.csv (about 1 GB of CSV and memory): longer runs need a lower rate."""
MAX_POSITION = 1e6
"""Largest initial position coordinate, m: beyond it doubles cannot resolve the 1e-12 m joints."""


@dataclass
class Scenario:
    """A validated open-loop scenario."""

    source: str
    topology: str
    duration: float
    output_rate: float
    integrator: str
    step: float
    backend: str
    params: dict[str, float]
    position: tuple[float, float, float]
    velocity: tuple[float, float, float]
    attitudes: dict[str, np.ndarray]
    rates: dict[str, tuple[float, float, float]]
    schedule: list[tuple[float, dict[str, Any]]] = field(default_factory=list)
    stop_on_compression: bool = False
    overrides: dict[str, Any] = field(default_factory=dict)
    """Command-line parameter overrides (already merged into ``params``), for summary.json."""

    @property
    def rows(self) -> int:
        """Output intervals in the run (trajectory.csv has one more row)."""
        return int(round(self.duration * self.output_rate))


def load_scenario(path: str | Path) -> Scenario:
    """Read and check an open-loop scenario file."""
    src = str(path)
    if not os.path.lexists(path):
        from slungload.scenarios.flight import builtin_flight_scenarios

        raise UserError("no such scenario file; built-in flights are "
                        f"{', '.join(builtin_flight_scenarios())}", src)
    return parse_scenario(val.read_toml(path, src), src)


def parse_scenario(raw: dict[str, Any], src: str) -> Scenario:
    """Check a parsed scenario table (see the module docstring for the format)."""
    val.table(raw, src, "", TOP)
    topology = val.string(val.require(raw, "topology", src, "", "a formation name or file"), src,
                        "topology")
    duration = val.number(raw.get("duration", 3.0), src, "duration", positive=True)
    rate = val.number(raw.get("output_rate", 100.0), src, "output_rate", positive=True)
    intervals = duration * rate
    if intervals > MAX_ROWS:
        raise UserError(f"{duration:g} s at {rate:g} rows/s is {intervals:.3g} rows, more than "
                        f"the limit {MAX_ROWS}; lower output_rate", src, "output_rate")
    # Honour the duration exactly or refuse: a rounded count would change the run's length.
    if round(intervals) < 1 or abs(intervals - round(intervals)) > 1e-9 * max(intervals, 1):
        raise UserError(f"duration {duration:g} s is not a whole number of output intervals "
                        f"(1/{rate:g} s); change duration or output_rate", src, "output_rate")
    integrator = val.choice(raw.get("integrator", "adaptive"), ("adaptive", "rk4"), src,
                          "integrator", "integrator")
    step = val.number(raw.get("step", 1e-3), src, "step", positive=True)
    if integrator == "rk4" and duration / step > integrate.MAX_FIXED_STEPS:
        raise UserError(f"step = {step:g} s needs {duration / step:.3g} RK4 steps, more than "
                        f"the limit {integrate.MAX_FIXED_STEPS:.3g}; choose a larger step", src,
                        "step")
    if integrator == "adaptive" and duration > integrate.MAX_ADAPTIVE_SPAN:
        # The step limit, up front (as a flight's plant steps): not after minutes of steps.
        raise UserError(f"{duration:g} s needs more than the limit of "
                        f"{integrate.MAX_ADAPTIVE_STEPS:.3g} adaptive steps (at most "
                        f"{integrate.MAX_ADAPTIVE_STEP:g} s each: "
                        f"{integrate.MAX_ADAPTIVE_SPAN:g} s); shorten the run", src, "duration")
    backend = val.choice(raw.get("backend", "c"), BACKENDS, src, "backend", "backend")
    params = {k: val.number(x, src, f"params.{val.quoted(k)}")
              for k, x in val.table(raw.get("params", {}), src, "params").items()}
    init = val.table(raw.get("initial", {}), src, "initial", INITIAL)
    attitudes = {body: _attitude(spec, src, val.entry_of("initial.attitude", body))
                 for body, spec in
                 val.table(init.get("attitude", {}), src, "initial.attitude").items()}
    rates = {b: val.vector(x, 3, src, val.entry_of("initial.rate", b))
             for b, x in val.table(init.get("rate", {}), src, "initial.rate").items()}
    position = val.vector(init.get("position", [0.0, 0.0, -10.0]), 3, src, "initial.position")
    for i, c in enumerate(position):
        if abs(c) > MAX_POSITION:
            raise UserError(f"must be within +-{MAX_POSITION:g} m, got {c:g}", src,
                            f"initial.position[{i}]")
    velocity = val.vector(init.get("velocity", [0.0, 0.0, 0.0]), 3, src, "initial.velocity")
    stop = raw.get("stop_on_compression", False)
    if not isinstance(stop, bool):
        raise UserError(f"expected true or false, got {val.shown(stop)}", src,
                        "stop_on_compression")
    return Scenario(src, topology, duration, rate, integrator, step, backend, params,
                    position, velocity, attitudes, rates, _schedule(raw.get("input", []), src),
                    stop)


def _attitude(spec: Any, src: str, entry: str) -> np.ndarray:
    spec = val.table(spec, src, entry, ATTITUDE)
    if len(spec) != 1:
        raise UserError("give exactly one of euler_deg, euler, quaternion", src, entry)
    (kind, value), = spec.items()
    if kind == "quaternion":
        q = np.array(val.vector(value, 4, src, f"{entry}.quaternion"))
        if not np.abs(q).max() > 0:
            raise UserError("a quaternion cannot be zero", src, entry)
        return q / np.abs(q).max()  # scaled so that normalising it cannot overflow
    angles = np.array(val.vector(value, 3, src, f"{entry}.{kind}"))
    return np.radians(angles) if kind == "euler_deg" else angles


def _schedule(inputs: Any, src: str) -> list[tuple[float, dict[str, Any]]]:
    if not isinstance(inputs, list):
        raise UserError("expected a list of [[input]] tables", src, "input")
    schedule = []
    last = -math.inf
    for k, item in enumerate(inputs):
        entry = f"input[{k}]"
        item = val.table(item, src, entry)
        t = val.number(val.require(item, "t", src, entry, "the start time, s"), src, f"{entry}.t")
        if t < last:
            raise UserError(f"input times must not decrease ({t} after {last})", src, entry)
        last = t
        bodies = {}
        for body, spec in item.items():
            if body == "t":
                continue
            be = val.entry_of(entry, body)
            spec = val.table(spec, src, be, INPUT)
            if "rotors" in spec and ({"thrust", "torque"} & set(spec)):
                raise UserError("give rotors or thrust/torque, not both", src, be)
            out: dict[str, Any] = {}
            if "thrust" in spec:
                out["thrust"] = ("hover" if spec["thrust"] == "hover"
                                 else val.number(spec["thrust"], src, f"{be}.thrust"))
            for key, n in (("torque", 3), ("rotors", 4), ("force", 3)):
                if key in spec:
                    out[key] = val.vector(spec[key], n, src, f"{be}.{key}")
            bodies[body] = out
        schedule.append((t, bodies))
    return schedule


def _input_vectors(model: Model, scenario: Scenario,
                   params: np.ndarray) -> list[tuple[float, np.ndarray]]:
    """The schedule as (start time, full input vector) pairs, checked against the model."""
    L = model.layout
    src = scenario.source
    hover = None
    u = np.zeros(L.nu)
    out = []
    for k, (t, bodies) in enumerate(scenario.schedule):
        for body, spec in bodies.items():
            entry = val.entry_of(f"input[{k}]", body)
            if body not in L.bodies:
                raise UserError(f"unknown body; bodies are {', '.join(L.bodies)}", src, entry)
            quad = L.kinds[body] == "quadrotor"
            if not quad and ({"thrust", "torque", "rotors"} & set(spec)):
                raise UserError(f"{body} is a {L.kinds[body]}: only 'force' applies", src, entry)
            if spec.get("thrust") == "hover":
                if hover is None:
                    hover = hover_thrusts(model, params)
                spec = {**spec, "thrust": hover[body]}
            if "rotors" in spec:
                arm = _quad_value(model, body, "arm")
                ratio = _quad_value(model, body, "torque_ratio")
                thrust, torque = inputs_to_physical(forces_to_inputs(np.array(spec["rotors"]),
                                                                     ratio), arm)
                spec = {**spec, "thrust": float(thrust), "torque": tuple(torque)}
            if "thrust" in spec:
                u[L.input_index(f"{body}.thrust")] = spec["thrust"]
            if "torque" in spec:
                for c, v in zip("xyz", spec["torque"], strict=True):
                    u[L.input_index(f"{body}.t{c}")] = v
            if "force" in spec:
                for c, v in zip("xyz", spec["force"], strict=True):
                    u[L.input_index(f"{body}.f{c}")] = v
        out.append((t, u.copy()))
    return out


def _quad_value(model: Model, body: str, key: str) -> float:
    return model.body_spec(body)[key]


def derived_models_dir() -> Path:
    """Where models derived from scenarios' formation files are kept, one folder per spec hash.

    They are reproducible from the file, so they live in the compile cache
    (:func:`slungload.model.cbuild.cache_dir`).
    """
    from slungload.model.cbuild import cache_dir

    return cache_dir() / "derived"


def _lock_hash(folder: Path) -> str | None:
    try:
        return json.loads((folder / "model.lock.json").read_text(encoding="utf-8"))["spec_hash"]
    except (OSError, ValueError, KeyError, TypeError):
        return None


def resolve_topology(topology: str, source: str) -> tuple[str, Path]:
    """The generated model (name, models root) that a scenario's ``topology`` means.

    A name or ``star:N`` is looked up as ``load_model`` does. A formation file (``*.toml``,
    relative to the scenario file, else to the working directory) is validated and matched BY
    ITS SPEC HASH: the first model of :func:`slungload.locations.model_roots` whose lock records
    that hash, else a model derived from the file into :func:`derived_models_dir` (once; later
    runs reuse it). So a file that differs from a shipped or user model in any value never runs
    that model.
    """
    from slungload.locations import find_model, model_roots
    from slungload.model.core import model_name

    if not topology.endswith(".toml"):
        name = model_name(topology)
        return name, find_model(name)
    path = Path(topology)
    if not path.is_absolute() and (Path(source).parent / path).is_file():
        path = Path(source).parent / path
    from slungload.derive.spec import load_formation

    formation = load_formation(path)
    want = formation.spec_hash()
    for root in model_roots():
        if _lock_hash(root / formation.name) == want:
            return formation.name, root
    root = derived_models_dir() / want
    # The compile cache is rebuilt, never trusted: a derived model with any file changed is
    # derived again.
    if _lock_hash(root / formation.name) != want or not intact(root / formation.name):
        from slungload.derive import regen

        print(f"slungload: deriving {path} (spec {want}) into {root}", file=sys.stderr)
        try:
            # force: the folder is keyed by hash, so a shipped name cannot be replaced here.
            regen.derive_targets([str(path)], root, echo=False, force=True)
        except OSError as exc:
            raise UserError(f"cannot write the derived model to {root} ({exc.strerror or exc}); "
                            "set SLUNGLOAD_CACHE to a writable folder", source,
                            "topology") from None
    return formation.name, root


def run_scenario(scenario: Scenario, out_dir: Path, progress: bool = True) -> dict[str, Any]:
    """Simulate and write ``trajectory.csv`` and ``summary.json``; return the summary."""
    name, root = resolve_topology(scenario.topology, scenario.source)
    model = load_model(name, scenario.backend, root)
    params = checked_params(model, scenario.params, scenario.source, "params")
    for table, bodies in (("initial.attitude", scenario.attitudes),
                          ("initial.rate", scenario.rates)):
        for body in bodies:
            if body not in model.layout.bodies:
                raise UserError(f"unknown body; bodies are {', '.join(model.layout.bodies)}",
                                scenario.source, val.entry_of(table, body))
    x0 = make_state(model, scenario.position, scenario.velocity, scenario.attitudes,
                    scenario.rates)
    if scenario.integrator == "rk4":  # elastic cables: RK4 must resolve their spring modes
        check_plant_step(model, params, scenario.step, scenario.source, "step")
    if model.layout.sliders:
        # Elastic cables start stretched by their level-hover tension (not slack), whatever
        # the initial attitudes: a start from rest then does not begin with a free fall.
        s_slots, _ = stretch_slots(model.layout)
        x0[s_slots] = hover_state(model, params)[s_slots]
    schedule = _input_vectors(model, scenario, params)
    zero = np.zeros(model.layout.nu)

    def inputs(t: float) -> np.ndarray:
        current = zero
        for start, u in schedule:
            if start <= t + 1e-12:
                current = u
        return current

    n = scenario.rows
    times = np.linspace(0.0, scenario.duration, n + 1)
    bar = Progress(times[-1], "simulating") if progress else None
    wall = time.perf_counter()
    try:
        if scenario.integrator == "rk4":
            states = integrate.integrate_fixed(model, x0, inputs, params, times, scenario.step,
                                               bar)
        else:
            states = integrate.integrate_adaptive(model, x0, inputs, params, times,
                                                  [t for t, _ in schedule], progress=bar)
    except UserError as exc:  # name the scenario: the integrator does not know it
        raise type(exc)(exc.message, exc.source or scenario.source,
                        exc.entry or ("step" if scenario.integrator == "rk4"
                                     else "integrator")) from None
    finally:
        if bar is not None:
            bar.close()
    wall = time.perf_counter() - wall
    cols = output.body_columns(model, times, states, params)
    cols.update(tension.trajectory_columns(model, states, [inputs(t) for t in times], params))
    stop = None
    if scenario.stop_on_compression:
        stop = tension.first_compression(times, tension.cable_minimum(model, cols))
    if stop is not None:  # the run ends at the first push: outputs and summary up to it
        times, states = times[:stop + 1], states[:stop + 1]
        cols = {k: v[:stop + 1] for k, v in cols.items()}
    cables = tension.tension_summary(model, times, cols)
    if stop is not None:
        cables["stopped_at_s"] = float(times[-1])
        print(f"slungload: stopped at t = {times[-1]:.2f} s (stop_on_compression)",
              file=sys.stderr)
    for line in tension.compression_lines(cables):
        print(f"slungload: warning: {line}", file=sys.stderr)
    out_dir = Path(out_dir)
    output.write_csv(out_dir / "trajectory.csv", cols)
    energy = [model.energy(x, params) for x in (states[0], states[-1])]
    driven = any(np.any(u != 0) for _, u in schedule)
    drag = any(params[i] != 0 for i, nm in enumerate(model.layout.param_names)
               if nm.rsplit(".", 1)[-1] in ("kx", "ky", "kz"))
    summary = {
        "scenario": scenario.source, "topology": model.name, "backend": model.backend,
        "integrator": scenario.integrator, "duration": float(times[-1]),
        "final_state": dict(zip(model.layout.state_names,
                                map(float, output.with_positive_qw(model, states[-1])),
                                strict=True)),
        "max_joint_residual_m": output.max_joint_residual(model, states, params),
        "energy": {"initial": energy[0], "final": energy[-1],
                   # Only a free formation (no inputs, no drag) conserves its energy.
                   "conserved": not driven and not drag,
                   "relative_drift": abs(energy[-1] - energy[0]) / max(abs(energy[0]), 1e-12)},
        "cables": cables,
        "wall_time_s": wall,
    }
    if scenario.overrides:
        summary["overrides"] = scenario.overrides
    bad = output.non_finite(cols, summary)
    if bad:  # summary.json says so; slungload simulate fails on it
        summary["non_finite"] = bad
    output.write_json(out_dir / "summary.json", summary)
    return summary
