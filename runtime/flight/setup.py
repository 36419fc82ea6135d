"""Everything a flight needs before its first step: plant, trim, gains, the law and its tables.

The trim thrust of each quadrotor (its weight plus its share of the cable and load weight) comes
from the model itself: the right-hand side is affine in the inputs, so the thrusts that make every
acceleration vanish at the level hover configuration solve a linear least-squares problem on the
thrust columns of the input map (:func:`slungload.trim.thrust_solution`). This works for any
topology.
"""

from __future__ import annotations

import importlib
import sys
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from slungload.control.environment import DelayLine, LawEnvironment, sensed_field
from slungload.control.law import (
    Controller,
    FormationLaw,
    FormationLQRController,
    LQTController,
    QuadRotors,
    QuadSlots,
    measure,
)
from slungload.control.lqt import ChannelGains, design_channels
from slungload.control.ops import FLOAT
from slungload.control.quadrotor import QuadrotorParams
from slungload.control.registry import CONTROLLERS as _REGISTRY
from slungload.control.registry import register_controller
from slungload.control.rotors import RotorLimits, mixer_matrix
from slungload.derive.errors import UserError
from slungload.disturbances import Aero
from slungload.flight.result import QuadSetup
from slungload.hover import hover_share
from slungload.model import Model, load_model
from slungload.nmpc import controller as nmpc_controller
from slungload.nmpc.settings import NMPCSettings
from slungload.params import checked_params
from slungload.rotation import quat_to_euler
from slungload.scenarios.flight import FlightScenario
from slungload.stable_step import check_plant_step
from slungload.trim import thrust_solution


def quad_params(model: Model, params: np.ndarray, quad: str) -> QuadrotorParams:
    """Single-quadrotor parameters of ``quad`` for the LQT design (eq. 17).

    Mass, principal inertia and drag come from the parameter vector (so overrides apply), the
    lever arm ``d`` from the formation spec's ``arm``.
    """
    value = dict(zip(model.layout.param_names, map(float, params), strict=True))
    try:
        return QuadrotorParams(
            m=value[f"{quad}.mass"], Ix=value[f"{quad}.Ixx"], Iy=value[f"{quad}.Iyy"],
            Iz=value[f"{quad}.Izz"], kx=value[f"{quad}.kx"], ky=value[f"{quad}.ky"],
            kz=value[f"{quad}.kz"], d=float(model.body_spec(quad)["arm"]), g=value["g"])
    except ValueError as exc:
        raise UserError(f"{exc} (LQT design of {quad})") from None


@dataclass
class FlightSetup:
    """A scenario made ready to fly.

    Attributes
    ----------
    scenario : FlightScenario
        What is flown.
    model : Model
        The plant.
    params : numpy.ndarray
        Plant parameters.
    x0 : numpy.ndarray
        Initial state: the level hover configuration.
    quads : list of QuadSetup
        Leader first.
    offsets : dict
        Follower to its initial offset ``(a, b, c)`` [m].
    law : FormationLaw
        The control law.
    table : numpy.ndarray
        ``(control_steps + 1, law.table.size)``: the law's time-varying inputs per step.
    memory : numpy.ndarray
        The law's initial memory.
    trim_residual : float
        Residual of the trim thrust solve.
    share_free : int
        Directions along which the hover share of the weight is not unique
        (:func:`slungload.hover.hover_share`); 0 when it is.
    delay : DelayLine
        The sensors' delay line before the first step (each flight runs a copy of it).
    """

    scenario: FlightScenario
    model: Model
    params: np.ndarray
    x0: np.ndarray
    quads: list[QuadSetup]
    offsets: dict[str, np.ndarray]
    law: FormationLaw
    table: np.ndarray
    memory: np.ndarray
    trim_residual: float
    share_free: int = 0
    delay: DelayLine | None = None

    def delay_line(self) -> DelayLine:
        """A fresh copy of :attr:`delay` for one flight (the loop writes into its ring)."""
        d = self.delay or DelayLine(np.zeros(0, np.int32), np.zeros((0, 0)))
        return DelayLine(d.slots.copy(), d.ring.copy())


def _lqt(setup: dict[str, Any]) -> Controller:
    quads = setup["quads"]
    try:
        return LQTController([q.name for q in quads], [q.gains for q in quads],
                             [q.trim for q in quads])
    except ValueError as exc:  # a design the law cannot fly (see lqt_command.gain_rows)
        raise UserError(f"{exc}; the LQT design of these quadrotor parameters and weights "
                        "is not one the heading law can use", setup["scenario"].source,
                        "parameters") from None


def _lqr(setup: dict[str, Any]) -> Controller:
    s = setup["scenario"]
    try:
        formation_lqr = importlib.import_module("slungload.control.formation_lqr")
    except ModuleNotFoundError as exc:
        if exc.name != "slungload.control.formation_lqr":
            raise
        raise UserError("controller 'lqr' is not available in this installation "
                        "(slungload/control/formation_lqr.py is missing); use "
                        "controller = \"lqt\"", s.source, "controller") from None
    lqr = formation_lqr.design(setup["model"], setup["params"])
    return FormationLQRController(lqr, setup["slots"], [q.arm for q in setup["quads"]])


def _tvlqr(setup: dict[str, Any]) -> Controller:
    from slungload.control import tvlqr
    from slungload.control.tvlqr_law import TVLQRController

    s, model = setup["scenario"], setup["model"]
    if s.plan is None:
        raise UserError("'tvlqr' flies a plan: add a [plan] table", s.source, "controller")
    Q, R = tvlqr.weight_matrices(model, s.plan.q, s.plan.r)
    design = tvlqr.design(model, s.plan.reference, 1.0 / s.control_rate, s.control_steps,
                          Q, R)
    return TVLQRController(design, model.layout, setup["slots"])


def _nmpc(setup: dict[str, Any]) -> Controller:
    s, plant = setup["scenario"], setup["model"]
    settings = s.nmpc or NMPCSettings()
    name = settings.model or s.topology
    model = plant if name == plant.name else load_model(name, plant.backend)
    params = checked_params(model, settings.parameters, s.source, "nmpc.parameters")
    return nmpc_controller.from_setup(setup, settings, model, params)


register_controller("lqt", _lqt)
register_controller("lqr", _lqr)
register_controller("tvlqr", _tvlqr)
register_controller("nmpc", _nmpc)
CONTROLLERS = _REGISTRY
"""The registry itself (:mod:`slungload.control.registry`); add to it with
:func:`~slungload.control.registry.register_controller`."""


def prepare(scenario: FlightScenario, backend: str = "c",
            model: Model | None = None) -> FlightSetup:
    """Load the plant, solve the trim, design the gains and build the law of ``scenario``.

    Parameters
    ----------
    scenario : FlightScenario
        From :func:`slungload.scenarios.flight.load_scenario`.
    backend : {"c", "numpy", "casadi"}
        Model backend (when ``model`` is not given).
    model : Model, optional
        An already loaded model of ``scenario.topology``.

    Returns
    -------
    FlightSetup
        Ready for :func:`slungload.flight.loop.fly` or the compiled kernel.

    """
    s = scenario
    m = model if model is not None else load_model(s.topology, backend)
    L = m.layout
    p = m.param_vector(s.parameters)
    # Elastic cables: RK4 must resolve their stiffest spring mode, else the flight blows up.
    check_plant_step(m, p, s.plant_dt, s.source)
    if not p[L.param_names.index("g")] > 0:
        # The docs allow g >= 0 (an open-loop formation may float); a flight may not.
        raise UserError("g = 0: a flight hovers against gravity (the trim, the rotor limits "
                        "and the LQT design all linearise about it); give g > 0, or fly g = 0 "
                        "open loop", s.source, "parameters.g")
    if s.rotors_from_model:
        # One limit for every rotor: twice the hover thrust of the most loaded quadrotor.
        sized = RotorLimits.for_model(m, p)
        top = max(r.max_rpm for r in sized.values())
        if not top > s.rotors.min_rpm:
            raise UserError(f"min_rpm = {s.rotors.min_rpm:g} is not below the top speed of "
                            f"this formation's rotors ({top:g} rpm, twice its hover thrust); "
                            "lower it or give rotors.max_rpm", s.source, "rotors.min_rpm")
        s = replace(s, rotors=RotorLimits(min_rpm=s.rotors.min_rpm, k_f=s.rotors.k_f,
                                          max_rpm=top))
    # Elastic cables: already carrying the weight, in the least-norm share when it is not unique.
    if s.plan is None:
        x0, share_free = hover_share(m, p, s.load_position)
    else:  # a plan starts from its own first node
        x0, share_free = np.array(s.plan.reference.x[0], dtype=float), 0
    thrusts, trim_residual = thrust_solution(m, x0, p)
    designs: dict[QuadrotorParams, ChannelGains] = {}
    quads = []
    for q, trim in zip(L.quadrotors, thrusts, strict=True):
        qp = quad_params(m, p, q)
        if qp not in designs:
            try:
                designs[qp] = design_channels(qp, s.lqt.q_long, s.lqt.q_late, s.lqt.r_long,
                                              s.lqt.r_late)
            except (ValueError, np.linalg.LinAlgError) as exc:
                raise UserError(f"the LQT design of {q} failed ({exc}); check its mass, "
                                "inertia and drag and the [lqt] weights", s.source,
                                "parameters") from None
        spec = m.body_spec(q)
        k_f = float(spec.get("thrust_coefficient", s.rotors.k_f))
        quads.append(QuadSetup(
            name=q, gains=designs[qp], trim=float(trim), arm=qp.d,
            k_t=float(spec["torque_ratio"]), k_f=k_f,
            f_min=k_f * s.rotors.min_rpm ** 2, f_max=k_f * s.rotors.max_rpm ** 2))
    pos0 = m.positions(x0, p)
    body = {b: i for i, b in enumerate(L.bodies)}
    leader = quads[0].name
    offsets = {}
    for q in quads[1:]:
        given = s.follower(q.name).offset
        geometric = pos0[body[q.name]] - pos0[body[leader]]
        offsets[q.name] = np.array(given if given is not None else geometric, dtype=float)
    slots = [QuadSlots.of(L, q.name) for q in quads]
    if s.controller not in CONTROLLERS:
        raise UserError(f"unknown controller {s.controller!r}; registered: "
                        f"{', '.join(CONTROLLERS)}", s.source, "controller")
    controller = CONTROLLERS[s.controller]({"scenario": s, "model": m, "params": p,
                                            "quads": quads, "slots": slots})
    rotors = [QuadRotors(q.arm, q.f_min, q.f_max, mixer_matrix(q.k_t), q.k_f) for q in quads]
    env = law_environment(s, m, p)
    law = FormationLaw(slots, rotors, controller, s.guidance.gain, 1.0 / s.control_rate,
                       s.offset_frame == "leader", L.nu, env)
    table = _table(s, law, offsets)
    memory, delay = _initial_memory(law, m, p, x0, quads)
    return FlightSetup(s, m, p, x0, quads, offsets, law, table, memory, float(trim_residual),
                       share_free, delay)


def law_environment(s: FlightScenario, model: Model, params: np.ndarray) -> LawEnvironment:
    """What the law needs of the scenario's wind, aerodynamics, sensors and motors."""
    e, L = s.environment, model.layout
    value = dict(zip(L.param_names, map(float, params), strict=True))
    quads = L.quadrotors
    drag = 0.0
    if e.aero.load_drag_coefficient:
        radius = float(model.body_spec(L.root)["radius"])
        _check_load_shape(e.aero, model, value[f"{L.root}.mass"], radius)
        drag = 0.5 * e.aero.air_density * e.aero.load_drag_coefficient * np.pi * radius ** 2
    h = 1.0 / s.control_rate
    m = e.motors
    return LawEnvironment(
        wind=not e.wind.calm or bool(drag),
        quad_drag=tuple(tuple(value[f"{q}.k{c}"] for c in "xyz") for q in quads),
        quad_force_slots=tuple(tuple(L.input_index(f"{q}.f{c}") for c in "xyz") for q in quads),
        load_drag=drag, load_body=3 * L.bodies.index(L.root),
        load_force_slots=tuple(L.input_index(f"{L.root}.f{c}") for c in "xyz"),
        noise=any(any(v) for v in e.sensors.sigma.values()),
        bias=e.sensors.vector(e.sensors.bias), latency_steps=e.sensors.latency_steps,
        motor_alpha=None if m.ideal else (1.0 - np.exp(-h / m.time_constant)
                                          if m.time_constant > 0 else 1.0),
        motor_max_step=m.rate_limit * h)


def _check_load_shape(aero: Aero, model: Model, mass: float, radius: float) -> None:
    """Refuse a load's drag sphere lighter than air; warn (once) when it is barely denser."""
    root = model.layout.root
    index = next(i for i, b in enumerate(model.spec["body"]) if b["name"] == root)
    warning = aero.load_shape(mass, radius, model.name, f"body[{index}] ({root}).radius")
    if warning and (model.name, mass, radius) not in _WARNED_SHAPES:
        _WARNED_SHAPES.add((model.name, mass, radius))
        print(f"slungload: warning: {model.name}: body[{index}] ({root}).radius: {warning}",
              file=sys.stderr)


_WARNED_SHAPES: set[tuple[str, float, float]] = set()


def _initial_memory(law: FormationLaw, model: Model, params: np.ndarray, x0: np.ndarray,
                    quads: list[QuadSetup]) -> tuple[np.ndarray, DelayLine]:
    """The law's memory before the first step, and the sensors' delay line.

    Follower heading references start at each follower's own heading; the delay line holds
    the initial measurement (bias included); rotors spin at their trim speed.
    """
    values, first = {}, []
    pos, vel = (a.ravel().tolist() for a in model.kinematics(x0, params))
    bias = law.env.bias
    for sl, q in zip(law.slots, quads, strict=True):
        now = np.array(measure(FLOAT, sl, x0.tolist(), pos, vel)) + bias
        values[f"{q.name}.psi_ref"] = quat_to_euler(x0[sl.quaternion:sl.quaternion + 4])[2]
        values[sensed_field(q.name)] = now
        values[f"{q.name}.rpm"] = np.full(4, np.sqrt(q.trim / 4 / q.k_f))
        first.append(now)
    delay = DelayLine.of(law.memory.fields, [sl.name for sl in law.slots],
                         law.env.latency_steps, first)
    return law.memory.pack({k: v for k, v in values.items() if k in law.memory.fields}), delay


def _table(s: FlightScenario, law: FormationLaw, offsets: dict[str, np.ndarray]) -> np.ndarray:
    """The law's table: the leader's reference and each follower's offset and rate per step."""
    h = 1.0 / s.control_rate
    tgrid = np.arange(s.control_steps + 1) * h
    table = np.zeros((len(tgrid), law.table.size))

    def put(name: str, values: np.ndarray) -> None:
        offset, shape = law.table.fields[name]
        table[:, offset:offset + int(np.prod(shape))] = values

    if law.controller_table:
        for name, values in law.controller.table_values(len(tgrid)).items():
            put(name, values)

    put("leader.reference", s.leader.sample(tgrid))
    env = s.environment
    if "wind" in law.table.fields:
        put("wind", env.wind.sample(tgrid))
    if law.env.noise:
        noise = env.sensors.noise(len(tgrid), len(law.slots))
        for i, sl in enumerate(law.slots):
            put(f"{sl.name}.noise", noise[:, i, :])
    for f in law.followers:
        spec = s.follower(f)
        start, stop = spec.rate_start, min(spec.rate_stop, s.duration + h)
        rate = np.asarray(spec.offset_rate, float)
        elapsed = np.clip(tgrid - start, 0.0, max(stop - start, 0.0))
        put(f"{f}.offset", offsets[f][None, :] + elapsed[:, None] * rate[None, :])
        active = ((tgrid >= start) & (tgrid < stop)).astype(float)
        put(f"{f}.offset_rate", active[:, None] * rate[None, :])
    return table
