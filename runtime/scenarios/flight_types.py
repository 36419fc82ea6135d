"""The validated flight scenario and its parts: leader profile, followers, LQT weights.

:mod:`slungload.scenarios.flight` reads files into these (and re-exports them).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from slungload.control.guidance import GuidanceWeights
from slungload.control.rotors import RotorLimits
from slungload.disturbances import Environment

# ---------------------------------------------------------------------------------------------
# The leader's reference


@dataclass(frozen=True)
class LeaderProfile:
    """Piecewise-linear leader reference: world velocity ``(vx, vy, vz)`` and heading ``psi``.

    Parameters
    ----------
    times : numpy.ndarray
        Knot times [s], non-decreasing; two equal times make a step (the later row applies
        from that time on).
    values : numpy.ndarray
        ``(n, 4)`` knot values ``vx, vy, vz`` [m/s, NED] and ``psi`` [rad].

    """

    times: np.ndarray
    values: np.ndarray

    def sample(self, t: np.ndarray | float) -> np.ndarray:
        """Reference at time(s) ``t``: shape ``(..., 4)``, columns ``vx, vy, vz, psi``.

        Before the first knot the first row holds, after the last knot the last row holds.
        """
        t = np.asarray(t, dtype=float)
        times, values = self.times, self.values
        # The last knot with time <= t (side="right" picks the later of two equal times).
        i = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 1)
        j = np.minimum(i + 1, len(times) - 1)
        span = times[j] - times[i]
        w = np.where(span > 0, (t - times[i]) / np.where(span > 0, span, 1.0), 0.0)
        w = np.clip(w, 0.0, 1.0)[..., None]
        return values[i] * (1.0 - w) + values[j] * w

    def heading_rate(self, t: np.ndarray | float) -> np.ndarray:
        """Slope of the heading reference [rad/s] at ``t`` (0 outside ramps, 0 at steps)."""
        t = np.asarray(t, dtype=float)
        times, psi = self.times, self.values[:, 3]
        i = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 1)
        j = np.minimum(i + 1, len(times) - 1)
        span = times[j] - times[i]
        return np.where(span > 0, (psi[j] - psi[i]) / np.where(span > 0, span, 1.0), 0.0)

    def rows(self) -> list[list[float]]:
        """Knots as ``[t, vx, vy, vz, psi_deg]`` rows (the scenario file's form)."""
        return [[float(t), *map(float, v[:3]), float(np.degrees(v[3]))]
                for t, v in zip(self.times, self.values, strict=True)]


# ---------------------------------------------------------------------------------------------
# Scenario


@dataclass(frozen=True)
class FollowerSpec:
    """Desired place of one follower relative to the leader (paper eq. 29, NED world frame).

    Attributes
    ----------
    quadrotor : str
        Body name of the follower.
    offset : tuple of float or None
        ``(a, b, c)`` [m] at ``t = 0``; None: as in the initial hover geometry.
    offset_rate : tuple of float
        ``(a_dot, b_dot, c_dot)`` [m/s] between ``rate_start`` and ``rate_stop``.
    rate_start, rate_stop : float
        Window [s] in which the offset changes.

    """

    quadrotor: str
    offset: tuple[float, float, float] | None = None
    offset_rate: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rate_start: float = 0.0
    rate_stop: float = math.inf

    def offset_at(self, t: float, initial: np.ndarray) -> np.ndarray:
        """Offset ``(a, b, c)`` at time ``t``, starting from ``initial`` at ``t = 0``."""
        elapsed = min(max(t - self.rate_start, 0.0), self.rate_stop - self.rate_start)
        return np.asarray(initial, float) + elapsed * np.asarray(self.offset_rate, float)

    def rate_at(self, t: float) -> np.ndarray:
        """Offset rate ``(a_dot, b_dot, c_dot)`` at time ``t``."""
        active = self.rate_start <= t < self.rate_stop
        return np.asarray(self.offset_rate, float) * (1.0 if active else 0.0)


@dataclass(frozen=True)
class LQTWeights:
    """Weights of the LQT design (:func:`slungload.control.lqt.design_channels`), as matrices."""

    q_long: np.ndarray = field(default_factory=lambda: np.diag([1.0, 2500.0]))
    q_late: np.ndarray = field(default_factory=lambda: np.eye(2))
    r_long: np.ndarray = field(default_factory=lambda: np.eye(2))
    r_late: np.ndarray = field(default_factory=lambda: np.eye(2))


@dataclass(frozen=True)
class PlanSpec:
    """The ``[plan]`` table of a flight that flies a plan (``controller = "tvlqr"``).

    Attributes
    ----------
    file : str
        The plan file as resolved (relative paths are from the flight file's folder).
    reference : PlanReference
        The loaded, validated plan.
    q, r : dict
        Group weights over :data:`slungload.control.tvlqr.DEFAULT_Q` and ``DEFAULT_R``.
    hold : float
        Seconds flown after the plan ends, regulating its final hover.

    """

    file: str
    reference: Any
    q: dict[str, float] = field(default_factory=dict)
    r: dict[str, float] = field(default_factory=dict)
    hold: float = 2.0


@dataclass(frozen=True)
class FlightScenario:
    """A validated closed-loop scenario (see the module docstring for the file format).

    Attributes
    ----------
    name, description, source : str
        Identification; ``source`` is the file path or built-in name (for messages).
    topology : str
        Generated model name.
    controller : str
        ``"lqt"``, ``"lqr"``, ``"tvlqr"`` or a registered one.
    paper : str or None
        Paper section whose results the report compares with (``"V.A"``, ``"V.B"``).
    duration, control_rate, plant_dt, output_rate : float
        Simulated time [s], controller rate [Hz], plant RK4 step [s], output rate [Hz].
    load_position : tuple of float
        Initial NED position of the load [m].
    parameters : dict
        Model parameter overrides by name.
    leader : LeaderProfile
        The leader's reference.
    guidance : GuidanceWeights
        ``Q`` and ``R`` of eq. 28-32.
    offset_frame : str
        ``"world"`` (offsets fixed in NED, the paper) or ``"leader"`` (offsets rotate with the
        leader's measured heading).
    followers : tuple of FollowerSpec
        Explicit follower settings (followers not listed use the defaults).
    rotors : RotorLimits
        Rotor speed limits.
    lqt : LQTWeights
        LQT weights.
    compare : tuple of str
        Other controllers to fly the scenario with for the controller comparison (empty: no
        comparison); never contains ``controller``.
    environment : Environment
        Wind, aerodynamics, sensors and motors (:mod:`slungload.scenarios.environment`); ideal
        unless the file has those tables.
    stop_on_compression : bool
        End the run at the first cable compression (:mod:`slungload.tension`).
    rotors_from_model : bool
        The file sets no ``max_rpm``: the flight sizes the rotors from its model
        (:meth:`~slungload.control.rotors.RotorLimits.for_model`), twice the thrust of the most
        loaded quadrotor at level hover.
    plan : PlanSpec or None
        The plan a ``tvlqr`` flight tracks; it sets the initial state and the duration.
    nmpc : NMPCSettings or None
        The ``[nmpc]`` table (:mod:`slungload.nmpc.settings`); set when the flight or a
        comparison flies ``nmpc``.

    """

    name: str
    description: str
    source: str
    topology: str
    controller: str
    paper: str | None
    duration: float
    control_rate: float
    plant_dt: float
    output_rate: float
    load_position: tuple[float, float, float]
    parameters: dict[str, float]
    leader: LeaderProfile
    guidance: GuidanceWeights
    offset_frame: str
    followers: tuple[FollowerSpec, ...]
    rotors: RotorLimits
    lqt: LQTWeights
    compare: tuple[str, ...] = ()
    environment: Environment = field(default_factory=Environment)
    stop_on_compression: bool = False
    rotors_from_model: bool = False
    plan: PlanSpec | None = None
    nmpc: Any = None

    @property
    def substeps(self) -> int:
        """Plant steps per control period."""
        return int(round(1.0 / (self.control_rate * self.plant_dt)))

    @property
    def output_every(self) -> int:
        """Control periods per output row."""
        return int(round(self.control_rate / self.output_rate))

    @property
    def control_steps(self) -> int:
        """Number of control periods in the flight."""
        return int(round(self.duration * self.control_rate))

    def follower(self, quadrotor: str) -> FollowerSpec:
        """Settings of ``quadrotor`` as a follower (defaults if the file does not list it)."""
        for f in self.followers:
            if f.quadrotor == quadrotor:
                return f
        return FollowerSpec(quadrotor)
