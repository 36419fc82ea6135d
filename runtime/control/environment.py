"""Wind forces, imperfect sensors and rotor lag, written once over ``ops`` for the law.

The seeded time series (wind, sensor noise) come from :mod:`slungload.disturbances` as rows of
the law's table; these functions turn them into forces and measurements at each control step.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from slungload.control import mixer


@dataclass(frozen=True)
class LawEnvironment:
    """What the law needs to apply an :class:`~slungload.disturbances.Environment`.

    Attributes
    ----------
    wind : bool
        A wind column is in the table; quadrotors feel ``K w`` and the load its sphere drag.
    quad_drag : tuple
        Per quadrotor its drag coefficients ``(kx, ky, kz)`` [N/(m/s)].
    quad_force_slots : tuple
        Per quadrotor the input slots of its external world force ``fx, fy, fz``.
    load_drag : float
        ``1/2 rho C_d pi r^2`` of the load [kg/m]; 0 turns the sphere drag off.
    load_body : int
        Offset of the load's CoM in the flattened kinematics.
    load_force_slots : tuple
        Input slots of the load's external force.
    noise : bool
        A noise column (12 per quadrotor) is in the table.
    bias : numpy.ndarray
        12 measurement biases (position, velocity, attitude, rate), the same per quadrotor.
    latency_steps : int
        Measurement delay in control periods.
    motor_alpha : float or None
        ``1 - exp(-h / tau)`` of the rotor lag; None: ideal rotors.
    motor_max_step : float
        Largest rotor speed change in one control period [rpm].
    """

    wind: bool = False
    quad_drag: tuple = ()
    quad_force_slots: tuple = ()
    load_drag: float = 0.0
    load_body: int = 0
    load_force_slots: tuple = ()
    noise: bool = False
    bias: np.ndarray = field(default_factory=lambda: np.zeros(12))
    latency_steps: int = 0
    motor_alpha: float | None = None
    motor_max_step: float = math.inf

    @property
    def biased(self) -> bool:
        """Some measurement has a bias."""
        return bool(np.any(self.bias))

    def structure(self) -> tuple:
        """What shapes the law's code (values that are parameters of the law excluded)."""
        return (self.wind, self.quad_force_slots, bool(self.load_drag), self.load_body,
                self.load_force_slots, self.noise, self.biased, self.latency_steps,
                self.motor_alpha is not None, math.isfinite(self.motor_max_step))


def wind_forces(ops: Any, env: LawEnvironment, wind: Sequence[Any], vel: Sequence[Any],
                quad_drag: Sequence[Sequence[Any]], load_drag: Any) -> list[tuple[int, Any]]:
    """External forces from the air-relative velocity, as ``(input slot, value)`` pairs.

    A quadrotor's model drag is ``-K v``; in wind ``w`` it is ``-K (v - w)``, so it gets ``K w``
    on top (``quad_drag``: per quadrotor ``(kx, ky, kz)``). The load gets
    ``c |w - v| (w - v)`` with ``c = load_drag``.
    """
    out = []
    for drag, slots in zip(quad_drag, env.quad_force_slots, strict=True):
        out.extend((slot, k * w) for slot, k, w in zip(slots, drag, wind, strict=True))
    if env.load_drag:
        b = env.load_body
        rel = [wind[i] - vel[b + i] for i in range(3)]
        speed = ops.sqrt(rel[0] * rel[0] + rel[1] * rel[1] + rel[2] * rel[2])
        out.extend((slot, load_drag * speed * r) for slot, r in zip(env.load_force_slots, rel,
                                                                   strict=True))
    return out


def sensed(true: Sequence[Any], bias: Sequence[Any] | None,
           noise: Sequence[Any] | None) -> list[Any]:
    """A quadrotor's 12 measured values: truth, plus bias, plus this step's noise."""
    out = list(true)
    if bias is not None:
        out = [v + b for v, b in zip(out, bias, strict=True)]
    if noise is not None:
        out = [v + n for v, n in zip(out, noise, strict=True)]
    return out


def sensed_field(quad: str) -> str:
    """The law's memory field of ``quad``'s delayed measurement (12 values).

    The law reads there the measurement of ``latency_steps`` control steps ago and writes this
    step's; the flight loop moves them through a :class:`DelayLine` in between, so the law (and
    its generated C) holds one measurement per quadrotor whatever the latency.
    """
    return f"{quad}.sensed"


@dataclass
class DelayLine:
    """The sensors' delay line as a ring buffer, run by the flight loop around the law.

    Attributes
    ----------
    slots : numpy.ndarray
        Memory slots of every :func:`sensed_field`, quadrotor by quadrotor (int32).
    ring : numpy.ndarray
        ``(latency_steps, len(slots))``: the last ``latency_steps`` measurements; row
        ``k % latency_steps`` is read before step ``k`` and holds step ``k - 1``'s after it.
        ``loop.c`` runs the same ring in C (``tests/test_closed_loop.py`` checks they agree).
    """

    slots: np.ndarray
    ring: np.ndarray

    @classmethod
    def of(cls, fields: dict[str, tuple[int, tuple[int, ...]]], quads: Sequence[str],
           latency: int, first: Sequence[Sequence[float]]) -> DelayLine:
        """The line of a law's memory ``fields``, filled with each quadrotor's ``first``."""
        slots = [fields[sensed_field(q)][0] + j for q in quads for j in range(12)] if latency \
            else []
        row = np.concatenate([np.asarray(v, float) for v in first]) if latency else []
        return cls(np.array(slots, dtype=np.int32), np.tile(row, (latency, 1)).reshape(
            latency, len(slots)))

    def advance(self, k: int, memory: list[float]) -> None:
        """Before step ``k``: keep step ``k - 1``'s measurement, give the law step ``k - d``'s."""
        d = len(self.ring)
        if not d:
            return
        if k > 0:
            self.ring[(k - 1) % d] = [memory[i] for i in self.slots]
        for i, v in zip(self.slots, self.ring[k % d].tolist(), strict=True):
            memory[i] = v


def lagged_rotors(ops: Any, U: Sequence[Any], rpm: Sequence[Any], p: dict[str, Any],
                  quad: str, alpha: Any, max_step: Any | None) -> tuple[tuple, list[Any]]:
    """Rotor speeds one control period later and the ``U`` they produce.

    The commanded thrusts (inverse mixer) are clipped to the rotor limits as with ideal rotors;
    each rotor's speed then moves ``alpha`` of the way to its commanded speed, by at most
    ``max_step`` [rpm] (None: no limit), and the thrusts ``k_f rpm^2`` are mixed back.
    """
    k_f = p[f"{quad}.k_f"]
    f = mixer.rotor_thrusts(p[f"{quad}.mixer_inverse"], U)
    f_min, f_max = p[f"{quad}.f_min"], p[f"{quad}.f_max"]
    new = []
    for fi, r in zip(f, rpm, strict=True):
        target = ops.sqrt(ops.clip(fi, f_min, f_max) / k_f)
        step = alpha * (target - r)
        if max_step is not None:
            step = ops.clip(step, -max_step, max_step)
        new.append(r + step)
    return mixer.apply(p[f"{quad}.mixer"], [k_f * r * r for r in new]), new
