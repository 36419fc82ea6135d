"""Closed-loop flight scenarios: loading, validation, built-in scenarios, the leader profile.

A flight scenario is a TOML file (the built-in ones live in ``runtime/scenarios/``; copy one to
start your own). It says which generated formation flies, how the leader moves and how the
followers keep their places. Every key, with its default:

.. code-block:: toml

    name = "my-flight"            # default: the file name without .toml
    description = "..."           # one line for humans
    topology = "two_quad"         # a generated model: two_quad, three_quad, star1..star8, star:N
    controller = "lqt"            # "lqt": per-quadrotor LQT + Lyapunov guidance (the paper);
                                  # "lqr": slungload.control.formation_lqr (a full-formation LQR)
                                  # "tvlqr": fly a [plan] (slungload.control.tvlqr); the default
                                  # when the file has a [plan]
                                  # "nmpc": the real-time NMPC (slungload.nmpc), set by an
                                  # optional [nmpc] table (slungload.nmpc.settings)
    paper = "V.A"                 # optional: compare with the paper's section V.A or V.B results
    compare = ["lqr"]             # optional: after the main flight, fly the same scenario with
                                  # these other controllers too, every one (the main
                                  # controller included) with offset_frame = "leader", and
                                  # compare them in report.md and summary.json ("comparison")

    [simulation]
    duration = 30.0               # s, > 0
    control_rate = 100.0          # Hz: controllers run at this rate, zero-order hold between
    plant_dt = 0.005              # s: RK4 step of the plant; the control period must be a
                                  # whole multiple of it
    output_rate = 50.0            # Hz: rows of trajectory.csv; must divide control_rate
    stop_on_compression = false   # true: end the run (outputs and metrics) at the first
                                  # sample where a cable pushes (slungload.tension)
                                  # (plant steps, control periods and rows are bounded:
                                  # MAX_PLANT_STEPS, MAX_CONTROL_STEPS, MAX_ROWS; rates lie
                                  # in [1e-6, 1e6] Hz, plant_dt in [1e-9, 1e3] s)

    [initial]
    load_position = [0.0, 0.0, -10.0]   # NED m; level hover, cables vertical, at rest

    [parameters]                  # overrides of model parameters by name ("load.mass" = 0.3),
                                  # checked like a formation file (params.checked_params)

    [leader]                      # the first quadrotor of the topology is the leader
    # Piecewise-linear reference, one row per knot: [t s, vx m/s, vy m/s, vz m/s, psi deg]
    # (NED world frame: vz < 0 climbs). Two rows with the same t make a step; the reference
    # holds the first row before it and the last row after it.
    points = [[0, 0, 0, 0, 0], [1, 0, 0, 0, 0], [1, 1, 0, 0, 0], [30, 1, 0, 0, 0]]

    [guidance]                    # eq. 28-32 weights on (dx, dy, dz, dpsi): 4 numbers (diagonal)
    Q = [1.0, 1.0, 1.0, 1.0]      # or a symmetric positive definite 4x4 matrix
    R = [1.0, 1.0, 1.0, 1.0]
    offset_frame = "world"        # "world": offsets fixed in NED (the paper); "leader": offsets
                                  # in the leader's heading frame, so the formation turns with
                                  # the leader (use it with controller = "lqr", which turns the
                                  # whole formation with the heading reference)

    [[follower]]                  # optional, one table per follower quadrotor
    quadrotor = "quad2"
    offset = [0.0, 1.0, 0.0]      # (a, b, c): desired position minus the leader's, NED world
                                  # frame; default: as in the initial hover geometry
    offset_rate = [0.0, 0.0, 0.0] # (a_dot, b_dot, c_dot) m/s, applied from rate_start to
    rate_start = 0.0              # rate_stop (s); outside that window the offset is constant
    rate_stop = 30.0              # default: the duration

    [rotors]                      # rotor speed limits for every quadrotor (saturation)
    min_rpm = 0.0
    max_rpm = 3297.0              # default: from the model, RotorLimits.for_model; <= 1e6

    [lqt]                         # LQT weights (control.lqt.design_channels); 2 numbers each
                                  # (or 2x2); eigenvalues in [1e-8, 1e8], as for [guidance]
    q_long = [1.0, 2500.0]        # on (vx, vz) tracking errors
    q_late = [1.0, 1.0]           # on (vy, psi)
    r_long = [1.0, 1.0]           # on (U1, U3)
    r_late = [1.0, 1.0]           # on (U2, U4)

A flight that flies a plan (``slungload plan`` writes it, or
:class:`~slungload.planning.reference.PlanReference` ``.save``) has a ``[plan]`` table instead
of ``[leader]``:

.. code-block:: toml

    controller = "tvlqr"          # plan feedforward + time-varying LQR (the default with [plan])
    topology = "two_quad"         # optional: the plan's model; if given it must be the same

    [plan]
    file = "plan.npz"             # relative to this file's folder (or absolute)
    hold = 2.0                    # s flown after the plan ends, holding its final hover (>= 0;
                                  # >= 1 s measures the residual swing 1 s after arrival)
    q = { position = 400.0 }      # optional state weights by group, 0 or in [1e-8, 1e8]:
                                  # position (load), attitude (every body), velocity (load),
                                  # rate (every body), stretch, stretch_rate (elastic joints);
                                  # defaults slungload.control.tvlqr.DEFAULT_Q
    r = { thrust = 0.25 }         # optional input weights: thrust, torque (DEFAULT_R)

The plan sets the initial state (its first node), the duration (its length plus ``hold``) and
the leader's logged reference (its velocity and heading at the nodes), so ``[initial]`` and
``simulation.duration`` are refused and ``[leader]`` is optional. The plant flies the plan's
parameters, changed by ``[parameters]`` and ``--set``; the controller is designed on the plan's
own (a mismatch is flown that way). ``[simulation]`` rates, ``[rotors]``, ``[wind]``,
``[aero]``, ``[sensors]`` and ``[motors]`` work as in any flight.

A file is a *flight* scenario when it has a ``[leader]``, ``[guidance]`` or ``[plan]`` table;
open-loop scenario files have ``[[input]]`` schedules instead (see :func:`is_flight_scenario`).
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from slungload.control.registry import controller_names
from slungload.derive import validation as val
from slungload.derive.errors import UserError
from slungload.nmpc import settings as nmpc_settings
from slungload.scenarios.environment import TABLES, flown, parse_environment
from slungload.scenarios.flight_tables import (
    _PLAN,
    MAX_POSITION,
    MAX_RPM,
    MAX_SPEED,
    MAX_WEIGHT,
    MIN_WEIGHT,
    PLANT_DT,
    _bounded,
    _compare,
    _followers,
    _guidance,
    _leader,
    _lqt,
    _plan,
    _positive,
    _rate,
    _rotors,
    _table,
    _topology,
    plan_leader,
)
from slungload.scenarios.flight_types import (
    FlightScenario,
    FollowerSpec,
    LeaderProfile,
    LQTWeights,
)

__all__ = ["MAX_CONTROL_STEPS", "MAX_PLANT_STEPS", "MAX_POSITION", "MAX_ROWS",
           "MAX_RPM", "MAX_SPEED", "MAX_WEIGHT", "MIN_WEIGHT", "SCENARIO_DIR", "FlightScenario",
           "FollowerSpec", "LQTWeights", "LeaderProfile", "builtin_flight_scenarios",
           "is_flight_scenario", "load_scenario", "validate"]

SCENARIO_DIR = Path(__file__).resolve().parent

_TOP = {*TABLES, "name", "description", "topology", "controller", "paper", "compare", "simulation",
        "initial", "parameters", "leader", "guidance", "follower", "rotors", "lqt", "plan",
        "nmpc"}
_SIMULATION = {"duration", "control_rate", "plant_dt", "output_rate", "stop_on_compression"}
_INITIAL = {"load_position"}
_LEADER = {"points"}
_GUIDANCE = {"Q", "R", "offset_frame"}
OFFSET_FRAMES = ("world", "leader")
_ROTORS = {"min_rpm", "max_rpm"}
_LQT = {"q_long", "q_late", "r_long", "r_late"}
PAPER_CASES = ("V.A", "V.B")
# Bounds on a flight's work and values (see the messages that cite them).
MAX_PLANT_STEPS = 20_000_000  # RK4 steps of the plant: about a minute of C
MAX_CONTROL_STEPS = 2_000_000  # controller updates
MAX_ROWS = 1_000_000  # rows of trajectory.csv (about 1 GB)


# ---------------------------------------------------------------------------------------------
# Finding scenarios


def builtin_flight_scenarios() -> list[str]:
    """Names of the built-in flight scenarios (files in ``runtime/scenarios``), sorted."""
    names = []
    for path in sorted(SCENARIO_DIR.glob("*.toml")):
        if _is_flight_table(_read_quiet(path)):
            names.append(path.stem)
    return names


def _read_quiet(path: Path) -> dict[str, Any] | None:
    try:
        return val.read_toml(path)
    except UserError:
        return None


def _is_flight_table(raw: Mapping[str, Any] | None) -> bool:
    # Key presence, not type: a malformed [leader] should get this module's precise message.
    return isinstance(raw, Mapping) and any(k in raw for k in ("leader", "guidance", "plan"))


def _resolve(name_or_path: str) -> tuple[Path | None, str]:
    """The file behind a built-in name or a path, and the source label for messages."""
    text = str(name_or_path)
    path = Path(text)
    if path.suffix == ".toml" or os.path.lexists(text) or "/" in text:
        return path, text
    builtin = SCENARIO_DIR / f"{text}.toml"
    return (builtin if os.path.isfile(builtin) else None), text


def is_flight_scenario(name_or_path: str) -> bool:
    """Whether ``name_or_path`` names a closed-loop scenario.

    Parameters
    ----------
    name_or_path : str
        A built-in name (``paper-two-quad``) or a TOML file path.

    Returns
    -------
    bool
        True for a built-in flight scenario and for a TOML file with a ``[leader]`` or
        ``[guidance]`` table. A file that cannot be read or parsed is not one (the caller's
        loader reports the problem); call :func:`load_scenario` to get the error.

    """
    path, _ = _resolve(name_or_path)
    if path is None or not os.path.isfile(path):
        return False
    return _is_flight_table(_read_quiet(path))


# ---------------------------------------------------------------------------------------------
# Loading and validation


def load_scenario(name_or_path: str | Path) -> FlightScenario:
    """Load and validate a flight scenario by built-in name or file path.

    Parameters
    ----------
    name_or_path : str or pathlib.Path
        ``paper-two-quad``, ``paper-three-quad``, ``aggressive-two-quad`` or a TOML file.

    Returns
    -------
    FlightScenario
        The validated scenario, checked against the topology's generated model (quadrotor and
        parameter names).

    Raises
    ------
    UserError
        Naming the file, the entry and the problem.

    """
    path, source = _resolve(str(name_or_path))
    if path is None:
        raise UserError("no such flight scenario; built-in ones are "
                        f"{', '.join(builtin_flight_scenarios())}, or give a .toml file", source)
    return validate(val.read_toml(path, source), source, default_name=path.stem,
                    folder=path.parent)


def validate(raw: Mapping[str, Any], source: str, default_name: str = "scenario",
             folder: Path | None = None) -> FlightScenario:
    """Validate a parsed scenario table (see :func:`load_scenario`).

    ``folder`` is where a ``[plan]`` file is looked for (default: ``source``'s folder).
    """
    if not _is_flight_table(raw):
        raise UserError("not a flight scenario: it needs a [leader] table (open-loop scenarios "
                        "with [[input]] schedules are run by `slungload simulate` directly)",
                        source)
    val.keys(raw, _TOP, source, "")
    name = val.string(raw.get("name", default_name), source, "name")
    description = val.string(raw.get("description", ""), source, "description")
    plan = None
    if "plan" in raw:
        sim = raw.get("simulation", {})
        for entry, present in (("initial", "initial" in raw), ("simulation.duration",
                               isinstance(sim, Mapping) and "duration" in sim)):
            if present:
                raise UserError("set by the plan (its first node, its length plus plan.hold); "
                                "remove it", source, entry)
        plan = _plan(_table(raw, "plan", _PLAN, source),
                     source, Path(source).parent if folder is None else folder)
    topology = (_topology(raw.get("topology"), source) if plan is None or "topology" in raw
                else plan.reference.model)
    if plan is not None and topology != plan.reference.model:
        raise UserError(f"the plan is for {plan.reference.model}, not {topology}", source,
                        "topology")
    controller = val.string(raw.get("controller", "lqt" if plan is None else "tvlqr"), source,
                            "controller")
    if controller == "tvlqr" and plan is None:
        raise UserError("'tvlqr' flies a plan: add a [plan] table with file = \"plan.npz\"",
                        source, "controller")
    if controller not in controller_names():
        raise UserError(f"unknown controller {controller!r}; choose one of "
                        f"{', '.join(controller_names())} (register your own with "
                        "slungload.control.registry.register_controller)", source, "controller")
    paper = raw.get("paper")
    if paper is not None:
        paper = val.string(paper, source, "paper")
        if paper not in PAPER_CASES:
            raise UserError(f"unknown paper case {paper!r}; choose one of "
                            f"{', '.join(PAPER_CASES)}", source, "paper")
    compare = _compare(raw.get("compare", []), controller, source)

    sim = _table(raw, "simulation", _SIMULATION, source)
    duration = (_positive(sim.get("duration", 30.0), source, "simulation.duration")
                if plan is None else plan.reference.duration + plan.hold)
    control_rate = _rate(sim.get("control_rate", 100.0), source, "simulation.control_rate")
    plant_dt = _rate(sim.get("plant_dt", 0.005), source, "simulation.plant_dt", *PLANT_DT)
    output_rate = _rate(sim.get("output_rate", min(50.0, control_rate)), source,
                        "simulation.output_rate")
    substeps = 1.0 / (control_rate * plant_dt)
    if substeps < 1 - 1e-9 or abs(substeps - round(substeps)) > 1e-6 * substeps:
        raise UserError(f"the control period 1/{control_rate:g} s must be a whole multiple of "
                        f"plant_dt = {plant_dt:g} s", source, "simulation.plant_dt")
    ratio = control_rate / output_rate
    if ratio < 1 - 1e-9 or abs(ratio - round(ratio)) > 1e-6 * ratio:
        raise UserError(f"output_rate = {output_rate:g} Hz must divide control_rate = "
                        f"{control_rate:g} Hz", source, "simulation.output_rate")
    if duration * control_rate < 1:
        raise UserError(f"duration {duration:g} s is shorter than one control period",
                        source, "simulation.duration")
    stop = sim.get("stop_on_compression", False)
    if not isinstance(stop, bool):
        raise UserError(f"expected true or false, got {stop!r}", source,
                        "simulation.stop_on_compression")
    for count, limit, what, entry in (
            (duration * control_rate * round(substeps), MAX_PLANT_STEPS, "plant steps",
             "simulation.plant_dt"),
            (duration * control_rate, MAX_CONTROL_STEPS, "control periods",
             "simulation.control_rate"),
            (duration * output_rate, MAX_ROWS, "output rows", "simulation.output_rate")):
        if count > limit:
            raise UserError(f"{duration:g} s makes {count:.3g} {what}, more than the limit "
                            f"{limit:.3g}; shorten the flight or use a coarser rate", source,
                            entry)

    initial = _table(raw, "initial", _INITIAL, source)
    load_position = _bounded(initial.get("load_position", [0.0, 0.0, -10.0]), 3, MAX_POSITION,
                             source, "initial.load_position")

    params = val.table(raw.get("parameters", {}), source, "parameters")
    parameters = {str(k): val.number(v, source, val.entry_of("parameters", k))
                  for k, v in params.items()}

    if plan is not None and "leader" not in raw:
        leader = plan_leader(plan)
    else:
        leader = _leader(_table(raw, "leader", _LEADER, source, required=True), source)
    if plan is not None:
        load_position = tuple(map(float, plan.reference.x[0][:3]))
        parameters = {**_plan_parameters(plan), **parameters}
    gtable = _table(raw, "guidance", _GUIDANCE, source)
    guidance = _guidance(gtable, source)
    offset_frame = val.string(gtable.get("offset_frame", "world"), source, "guidance.offset_frame")
    if offset_frame not in OFFSET_FRAMES:
        raise UserError(f"unknown offset frame {offset_frame!r}; choose one of "
                        f"{', '.join(OFFSET_FRAMES)}", source, "guidance.offset_frame")
    followers = _followers(raw.get("follower", []), source, duration)
    rotor_table = _table(raw, "rotors", _ROTORS, source)
    rotors = _rotors(rotor_table, source)
    lqt = _lqt(_table(raw, "lqt", _LQT, source), source)
    nmpc = (nmpc_settings.parse(raw.get("nmpc"), source)
            if "nmpc" in raw or "nmpc" in (controller, *compare) else None)

    scenario = FlightScenario(
        name=name, description=description, source=source, topology=topology,
        controller=controller, paper=paper, duration=duration, control_rate=control_rate,
        plant_dt=plant_dt, output_rate=output_rate, load_position=load_position,
        parameters=parameters, leader=leader, guidance=guidance, offset_frame=offset_frame,
        followers=followers, rotors=rotors, lqt=lqt, compare=compare,
        environment=flown(parse_environment(raw, source), leader, duration, control_rate),
        stop_on_compression=stop, rotors_from_model="max_rpm" not in rotor_table, plan=plan,
        nmpc=nmpc)
    _check_against_model(scenario)
    return scenario


def _plan_parameters(plan: Any) -> dict[str, float]:
    """The plan's parameters that differ from its model's defaults, by name."""
    from slungload.model.core import load_model

    model = load_model(plan.reference.model, "numpy")
    return {n: float(v) for n, v, d in zip(model.layout.param_names, plan.reference.params,
                                           model.default_params, strict=True) if v != d}


def _check_against_model(s: FlightScenario) -> None:
    """Quadrotor and parameter names must exist in the topology's generated model."""
    from slungload.model.core import load_model

    model = load_model(s.topology, "numpy")
    layout = model.layout
    quads = layout.quadrotors
    if not quads:
        raise UserError(f"topology {s.topology} has no quadrotor to fly", s.source, "topology")
    for i, f in enumerate(s.followers):
        entry = f"follower[{i}].quadrotor"
        if f.quadrotor == quads[0]:
            raise UserError(f"{f.quadrotor} is the leader (the first quadrotor), not a "
                            "follower", s.source, entry)
        if f.quadrotor not in quads:
            raise UserError(f"no quadrotor {f.quadrotor!r} in {s.topology}; its quadrotors "
                            f"are {', '.join(quads)}", s.source, entry)
    for key in s.parameters:
        if key not in layout.param_names:
            raise UserError(f"unknown parameter of {s.topology}; parameters are "
                            f"{', '.join(layout.param_names)}", s.source,
                            val.entry_of("parameters", key))
    from slungload.params import checked_params

    checked_params(model, s.parameters, s.source, "parameters")
