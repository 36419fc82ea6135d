"""The formation control law, composed once from its components; any controller plugs in.

One control step maps what the sensors give (the plant state ``x`` and the world positions and
velocities of every body) and the step's references to the plant input:

1. *Sensors* (:func:`measure`): per quadrotor its CoM position and velocity, its ZYX Euler
   angles from its quaternion and its body rates.
2. *Guidance* (:mod:`slungload.control.guidance`, eq. 28-32): the leader's reference comes from
   the step's table row; each follower's from its formation error and eq. 32, its heading
   reference integrating the eq. 32 heading rate (kept in the law's memory).
3. *Controller*: per quadrotor commands ``(U1, U2, U3, U4)``. :class:`LQTController` is the
   paper's LQT (:mod:`slungload.control.lqt_command`); :class:`FormationLQRController` wraps the
   full-formation LQR. A new controller implements :class:`Controller` and nothing else changes.
4. *Rotors* (:mod:`slungload.control.mixer`): per-rotor saturation, then ``thrust = U1``,
   ``tx = d U2``, ``ty = d U3``, ``tz = U4``.

Every number the law needs is a named field of a :class:`~slungload.control.blocks.NamedBlock`:
``parameters`` (constant over a flight), ``table`` (one row per control step), ``memory`` (carried
from step to step) and ``log`` (recorded at every step). The law is written over an arithmetic
namespace (:mod:`slungload.control.ops`): the Python flight loop runs it on floats, the compiled
loop generates its C from the same code on CasADi scalars.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple, Protocol

import numpy as np

from slungload.control import environment, guidance, mixer
from slungload.control.blocks import NamedBlock
from slungload.control.environment import LawEnvironment
from slungload.control.lqt_command import gain_rows, lqt_command
from slungload.rotation import euler_zyx

LOG_QUAD = ("ref_vx", "ref_vy", "ref_vz", "ref_psi", "U1", "U2", "U3", "U4",
            "applied_U1", "applied_U2", "applied_U3", "applied_U4")
"""Per quadrotor, logged every step: its reference, its command before saturation and what the
rotors produce (after saturation and, with motor dynamics, the lag)."""
LOG_FOLLOWER = ("dx", "dy", "dz", "dpsi")
"""Per follower, logged every step: the formation error of eq. 29."""
LOG_LEADER = ("vx", "vy", "vz", "psi")
"""The leader's measured world velocity and heading, logged every step."""
LOG_LEADER_TRUE = ("true_vx", "true_vy", "true_vz", "true_psi")
"""The leader's true world velocity and heading (the plant state), logged every step."""
LOG_FOLLOWER_TRUE = ("true_dx", "true_dy", "true_dz", "true_dpsi")
"""Per follower, logged every step: the eq. 29 formation error of the true (plant) state."""


class QuadMeasurement(NamedTuple):
    """What the controllers see of one quadrotor: NED position, velocity, ZYX angles, rates."""

    x: Any
    y: Any
    z: Any
    vx: Any
    vy: Any
    vz: Any
    phi: Any
    theta: Any
    psi: Any
    p: Any
    q: Any
    r: Any


@dataclass(frozen=True)
class QuadSlots:
    """Where one quadrotor lives in the plant's vectors.

    Attributes
    ----------
    name : str
        Body name.
    quaternion, rate : int
        State slots of its ``qw`` and ``wx``.
    body : int
        Offset of its CoM in the flattened kinematics (``3 * body index``).
    thrust, tx, ty, tz : int
        Input slots.
    """

    name: str
    quaternion: int
    rate: int
    body: int
    thrust: int
    tx: int
    ty: int
    tz: int

    @classmethod
    def of(cls, layout: Any, name: str) -> QuadSlots:
        """Slots of quadrotor ``name`` in a model layout."""
        return cls(name, layout.state_index(f"{name}.qw"), layout.state_index(f"{name}.wx"),
                   3 * layout.bodies.index(name),
                   *(layout.input_index(f"{name}.{c}") for c in ("thrust", "tx", "ty", "tz")))


def measure(ops: Any, slots: QuadSlots, x: Sequence[Any], pos: Sequence[Any],
            vel: Sequence[Any]) -> QuadMeasurement:
    """One quadrotor's measurement from the plant state and kinematics."""
    i, w, b = slots.quaternion, slots.rate, slots.body
    phi, theta, psi = euler_zyx(ops, x[i], x[i + 1], x[i + 2], x[i + 3])
    return QuadMeasurement(pos[b], pos[b + 1], pos[b + 2], vel[b], vel[b + 1], vel[b + 2],
                           phi, theta, psi, x[w], x[w + 1], x[w + 2])


class Controller(Protocol):
    """A controller of the formation: references in, per-quadrotor commands out.

    Attributes
    ----------
    name : str
        Its name in flight files (``controller = "..."``).
    symbolic : bool
        True when :meth:`commands` uses only ``ops`` arithmetic, so it can be compiled.
    follows_references : bool
        False when it ignores the followers' guidance references (they are logged as NaN).
    """

    name: str
    symbolic: bool
    follows_references: bool

    def add_parameters(self, block: NamedBlock) -> dict[str, Any]:
        """Add its fields to the law's parameter block; return their values.

        Optional ``add_table(block)``, ``table_values(rows)``: per-step fields, also in ``p``.
        """

    def commands(self, ops: Any, t: Any, x: Sequence[Any], measured: list[QuadMeasurement],
                 references: list[tuple], p: dict[str, Any]) -> list[tuple]:
        """``(U1, U2, U3, U4)`` per quadrotor, ``U1`` the total thrust."""


class LQTController:
    """The paper's LQT per quadrotor (eq. 17-27), in each quadrotor's heading frame.

    Parameters
    ----------
    quads : sequence of str
        Quadrotor names, leader first.
    gains : sequence of ChannelGains
        Per quadrotor, from :func:`slungload.control.lqt.design_channels`.
    trims : sequence of float
        Per quadrotor trim thrust [N].
    """

    name = "lqt"
    symbolic = True
    follows_references = True

    def __init__(self, quads: Sequence[str], gains: Sequence[Any], trims: Sequence[float]):
        self.quads = tuple(quads)
        self.rows = [gain_rows(g) for g in gains]
        self.trims = [float(t) for t in trims]

    def add_parameters(self, block: NamedBlock) -> dict[str, Any]:
        """Gain rows and trim thrust of every quadrotor."""
        values = {}
        for q, (long, late), trim in zip(self.quads, self.rows, self.trims, strict=True):
            for key, value in ((f"{q}.lqt_long", long), (f"{q}.lqt_late", late),
                               (f"{q}.trim", trim)):
                block.add(key, np.shape(value))
                values[key] = value
        return values

    def commands(self, ops: Any, t: Any, x: Sequence[Any], measured: list[QuadMeasurement],
                 references: list[tuple], p: dict[str, Any]) -> list[tuple]:
        """Eq. 26 per quadrotor."""
        return [lqt_command(ops, p[f"{q}.lqt_long"], p[f"{q}.lqt_late"], p[f"{q}.trim"], m, r)
                for q, m, r in zip(self.quads, measured, references, strict=True)]


class FormationLQRController:
    """The full-formation LQR (:mod:`slungload.control.formation_lqr`) as a controller.

    It regulates the whole formation to its hover geometry turned to the leader's heading
    reference, and tracks the leader's velocity reference with the load. Its law is NumPy code
    with memory of its own (the reference position), so it runs in the Python loop only.
    """

    name = "lqr"
    symbolic = False
    follows_references = False

    def __init__(self, lqr: Any, slots: Sequence[QuadSlots], arms: Sequence[float]):
        self.lqr, self.slots, self.arms = lqr, tuple(slots), [float(a) for a in arms]

    def add_parameters(self, block: NamedBlock) -> dict[str, Any]:
        """None: the LQR keeps its gains itself."""
        return {}

    def commands(self, ops: Any, t: Any, x: Sequence[Any], measured: list[QuadMeasurement],
                 references: list[tuple], p: dict[str, Any]) -> list[tuple]:
        """The LQR's rotor inputs, as ``(U1, U2, U3, U4)`` per quadrotor."""
        vx, vy, vz, psi = references[0]
        u = self.lqr.control(t, np.array(x), {"vx": vx, "vy": vy, "vz": vz, "psi": psi})
        return [(u[s.thrust], u[s.tx] / d, u[s.ty] / d, u[s.tz])
                for s, d in zip(self.slots, self.arms, strict=True)]


@dataclass(frozen=True)
class QuadRotors:
    """Per quadrotor rotor data the law needs: lever arm, thrust limits, mixer, ``k_f``."""

    arm: float
    f_min: float
    f_max: float
    mixer: np.ndarray
    k_f: float


class FormationLaw:
    """Sensors, guidance, a controller and the rotors: one control step of the formation.

    Parameters
    ----------
    slots : sequence of QuadSlots
        Every quadrotor, leader first.
    rotors : sequence of QuadRotors
        Per quadrotor, same order.
    controller : Controller
        The controller.
    guidance_gain : numpy.ndarray
        ``Q^-1 R`` of eq. 31-32.
    control_period : float
        Seconds between steps (the followers' heading references integrate over it).
    leader_frame : bool
        Follower offsets are in the leader's heading frame (else in the world frame).
    n_inputs : int
        Size of the plant input vector.
    env : LawEnvironment, optional
        Wind, sensors and rotor dynamics (ideal by default).
    """

    def __init__(self, slots: Sequence[QuadSlots], rotors: Sequence[QuadRotors],
                 controller: Controller, guidance_gain: np.ndarray, control_period: float,
                 leader_frame: bool, n_inputs: int, env: LawEnvironment | None = None):
        self.slots, self.rotors = tuple(slots), tuple(rotors)
        self.controller = controller
        self.env = env = env or LawEnvironment()
        self.leader_frame = bool(leader_frame)
        self.n_inputs = int(n_inputs)
        self.followers = [s.name for s in self.slots[1:]]
        self.parameters, self.table = NamedBlock(), NamedBlock()
        self.memory, self.log = NamedBlock(), NamedBlock()
        values: dict[str, Any] = {"guidance.gain": np.asarray(guidance_gain, dtype=float),
                                  "control_period": float(control_period)}
        self.parameters.add("guidance.gain", (4, 4))
        self.parameters.add("control_period")
        for s, r in zip(self.slots, self.rotors, strict=True):
            for key, value in (("arm", r.arm), ("f_min", r.f_min), ("f_max", r.f_max),
                               ("mixer", r.mixer), ("mixer_inverse", np.linalg.inv(r.mixer)),
                               ("k_f", r.k_f)):
                self.parameters.add(f"{s.name}.{key}", np.shape(value))
                values[f"{s.name}.{key}"] = value
        if env.biased:
            self.parameters.add("sensors.bias", (12,))
            values["sensors.bias"] = env.bias
        if env.load_drag:
            self.parameters.add("load.drag", ())
            values["load.drag"] = env.load_drag
        if env.wind:
            for s, drag in zip(self.slots, env.quad_drag, strict=True):
                self.parameters.add(f"{s.name}.drag", (3,))
                values[f"{s.name}.drag"] = drag
        if env.motor_alpha is not None:
            self.parameters.add("motors.alpha", ())
            values["motors.alpha"] = env.motor_alpha
            if math.isfinite(env.motor_max_step):
                self.parameters.add("motors.max_step", ())
                values["motors.max_step"] = env.motor_max_step
        values.update(controller.add_parameters(self.parameters))
        self.parameter_values = self.parameters.pack(values)
        self.table.add("leader.reference", (4,))
        n_before = len(self.table.fields)  # a controller's own per-step fields, given in p
        getattr(controller, "add_table", lambda block: None)(self.table)
        self.controller_table = list(self.table.fields)[n_before:]
        for f in self.followers:
            self.table.add(f"{f}.offset", (3,))
            self.table.add(f"{f}.offset_rate", (3,))
            self.memory.add(f"{f}.psi_ref")
        if env.wind:
            self.table.add("wind", (3,))
        # Memory in the order step() produces it: headings, sensor delay lines, rotor speeds.
        for s in self.slots:
            if env.noise:
                self.table.add(f"{s.name}.noise", (12,))
            if env.latency_steps:
                self.memory.add(environment.sensed_field(s.name), (12,))  # DelayLine
        for s in self.slots:
            if env.motor_alpha is not None:
                self.memory.add(f"{s.name}.rpm", (4,))
        for c in LOG_LEADER:
            self.log.add(f"leader.{c}")
        for s in self.slots:
            for c in LOG_QUAD:
                self.log.add(f"{s.name}.{c}")
        for f in self.followers:
            for c in LOG_FOLLOWER:
                self.log.add(f"{f}.{c}")
        # The truth beside what the law saw: the same errors of the plant's own state.
        for c in LOG_LEADER_TRUE:
            self.log.add(f"leader.{c}")
        for f in self.followers:
            for c in LOG_FOLLOWER_TRUE:
                self.log.add(f"{f}.{c}")

    def structure(self) -> tuple:
        """Everything that shapes the code of :meth:`step`: equal structures, equal C.

        Numbers that are parameters (gains, limits, mixers, drag) are not part of it, so
        flights that differ only in those share one compiled kernel.
        """
        fields = tuple(tuple(b.fields.items()) for b in (self.parameters, self.table,
                                                          self.memory, self.log))
        return (self.slots, self.leader_frame, self.n_inputs, self.controller.name,
                self.env.structure(), fields)

    @property
    def symbolic(self) -> bool:
        """Whether the whole step can be generated as C (its controller is symbolic)."""
        return self.controller.symbolic

    def step(self, ops: Any, t: Any, x: Sequence[Any], pos: Sequence[Any], vel: Sequence[Any],
             row: Sequence[Any], memory: Sequence[Any], p: dict[str, Any]
             ) -> tuple[list[Any], list[Any], list[Any]]:
        """One control step.

        Parameters
        ----------
        ops : namespace
            Arithmetic of :mod:`slungload.control.ops`.
        t : scalar
            Time [s].
        x : sequence
            Plant state.
        pos, vel : sequence
            World CoM positions and velocities of every body, flattened ``(3 nb,)``.
        row : sequence
            This step's row of :attr:`table`.
        memory : sequence
            :attr:`memory` from the previous step.
        p : dict
            :attr:`parameters` unpacked (:meth:`NamedBlock.unpack`).

        Returns
        -------
        tuple
            The plant input (``n_inputs``), the next memory and this step's :attr:`log` row.

        """
        env = self.env
        tab = self.table.unpack(row)
        mem = self.memory.unpack(memory)
        bias = p["sensors.bias"] if env.biased else None
        measured, memory_next = [], []
        truth = [measure(ops, s, x, pos, vel) for s in self.slots]
        for s, true in zip(self.slots, truth, strict=True):
            m = environment.sensed(true, bias, tab[f"{s.name}.noise"] if env.noise else None)
            if env.latency_steps:  # the loop's DelayLine swaps in the measurement of d steps ago
                memory_next.extend(m)
                m = mem[environment.sensed_field(s.name)]
            measured.append(QuadMeasurement(*m))
        lead = measured[0]
        lead_rate, formation = self._formation(ops, measured, tab)
        references = [tuple(tab["leader.reference"])]
        errors, headings = [], []
        for f, (delta, rate) in zip(self.followers, formation, strict=True):
            ref = guidance.follower_reference(ops, p["guidance.gain"], lead[3:6], lead_rate,
                                              delta, rate)
            psi_ref = mem[f"{f}.psi_ref"]
            references.append((*ref[:3], psi_ref))
            headings.append(psi_ref + p["control_period"] * ref[3])
            errors.extend(delta)
        p = {**p, **{f: tab[f] for f in self.controller_table}} if self.controller_table else p
        commands = self.controller.commands(ops, t, x, measured, references, p)
        if not self.controller.follows_references:
            references[1:] = [(math.nan,) * 4] * len(self.followers)
        u: list[Any] = [0.0] * self.n_inputs
        log = [lead.vx, lead.vy, lead.vz, lead.psi]
        for s, U, ref in zip(self.slots, commands, references, strict=True):
            n = s.name
            if env.motor_alpha is None:
                applied = mixer.saturate(ops, U, p[f"{n}.mixer"], p[f"{n}.mixer_inverse"],
                                         p[f"{n}.f_min"], p[f"{n}.f_max"])
            else:
                applied, rpm = environment.lagged_rotors(ops, U, mem[f"{n}.rpm"], p, n,
                                                         p["motors.alpha"],
                                                         p.get("motors.max_step"))
                memory_next.extend(rpm)
            log.extend((*ref, *U, *applied))
            U1, U2, U3, U4 = applied
            arm = p[f"{n}.arm"]
            u[s.thrust], u[s.tx], u[s.ty], u[s.tz] = U1, arm * U2, arm * U3, U4
        if env.wind:
            load_drag = p["load.drag"] if env.load_drag else 0.0
            drags = [p[f"{s.name}.drag"] for s in self.slots]
            for slot, force in environment.wind_forces(ops, env, tab["wind"], vel, drags,
                                                       load_drag):
                u[slot] = u[slot] + force
        log.extend(errors)
        true_lead = truth[0]
        log.extend((true_lead.vx, true_lead.vy, true_lead.vz, true_lead.psi))
        for delta, _ in self._formation(ops, truth, tab)[1]:
            log.extend(delta)
        return u, headings + memory_next, log

    def _formation(self, ops: Any, quads: Sequence[QuadMeasurement], tab: dict[str, Any]
                   ) -> tuple[Any, list[tuple[tuple, tuple]]]:
        """:func:`guidance.formation_errors` of ``quads`` (measured, or the true state)."""
        offsets = [(tab[f"{f}.offset"], tab[f"{f}.offset_rate"]) for f in self.followers]
        return guidance.formation_errors(ops, quads, offsets, self.leader_frame)
