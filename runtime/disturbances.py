"""Wind, gusts and sensor noise: seeded time series generated before a flight.

Everything random is drawn here, ahead of the flight, from a seed, and enters the control law as
rows of its table (:mod:`slungload.control.law`), so the Python and the compiled loop see the
same numbers and a flight is reproducible bit for bit.

Wind (world NED, m/s, uniform over the formation) is the sum of

- a steady vector;
- a mean wind from the low-altitude logarithmic profile of MIL-F-8785C (its wind-shear
  model, restated in MIL-HDBK-1797), ``u(h) = W20 ln(h / z0) / ln(20 ft / z0)`` for
  3 ft < h < 1000 ft, with ``z0 = 0.15 ft`` for flight phase category C (terminal phases:
  take-off, approach, landing; 2.0 ft for the others), from the wind speed W20 at
  20 ft = 6 m (:class:`MeanWind`);
- Dryden turbulence in the low-altitude form of MIL-F-8785C: for an altitude h < 1000 ft above
  ground, ``L_w = h``, ``L_u = L_v = h / (0.177 + 0.000823 h)^1.2`` and ``sigma_w = 0.1 W20``,
  ``sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4`` (h in feet, W20 the wind speed at
  20 ft = 6 m), with the spectra

  ``Phi_u(w) = sigma_u^2 (2 L_u / (pi V)) / (1 + (L_u w / V)^2)`` and
  ``Phi_v,w(w) = sigma^2 (L / (pi V)) (1 + 3 (L w / V)^2) / (1 + (L w / V)^2)^2``

  (one-sided, rad/s). ``V`` is the passing speed: the speed at which the frozen turbulence
  field moves past the formation, its airspeed. In a flight it is the time average of the
  air-relative speed of the leader's reference, ``|v_ref(t) - w_mean|`` with ``w_mean`` the
  steady plus the mean wind (:meth:`Wind.flown`); a file may also give it, and a
  :class:`Turbulence` on its own passes at the mean wind its W20 implies. It is at least
  :data:`~slungload.atmosphere.MIN_PASSING_SPEED` (1 m/s): Taylor's frozen field needs a
  vehicle that moves through the air, and ``L / V`` must stay finite in hover in still air.
  The length scales are fixed by the altitude, so ``V`` sets the time scales ``L / V``: a
  faster passage makes the same field faster and its spectrum wider, at the same
  intensities. The u component lies along the mean wind (north when there is none), v across
  it, w down. The shaping filters are discretised exactly (matrix exponential and the exact
  noise covariance), so the sampled sequence has the model's autocovariance at the sample
  times;
- discrete gusts, each ``A (1 - cos(2 pi (t - t0) / T)) / 2`` for ``t0 <= t <= t0 + T``.

Turbulence severity in MIL-F-8785C's low-altitude model is named by W20: 15 kt (7.7 m/s) is
light, 30 kt (15.4 m/s) moderate and 45 kt (23.1 m/s) severe.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from slungload.atmosphere import MIN_PASSING_SPEED, MeanWind, Turbulence
from slungload.derive.errors import UserError

__all__ = ["DENSE_LOAD", "Aero", "Environment", "Gust", "MeanWind", "Motors", "Sensors",
           "Turbulence", "Wind"]

DENSE_LOAD = 10.0
"""A load's drag sphere at least this many times as dense as the air needs no buoyancy and no
added mass (they are under 10 % of its weight and 5 % of its mass): :meth:`Aero.load_shape`."""


@dataclass(frozen=True)
class Gust:
    """A discrete 1-cosine gust: ``amplitude`` [m/s, NED] reached at ``start + duration / 2``."""

    start: float
    duration: float
    amplitude: tuple[float, float, float]

    def sample(self, t: np.ndarray) -> np.ndarray:
        """The gust's wind at times ``t``, shape ``(n, 3)``."""
        phase = np.clip((np.asarray(t, float) - self.start) / self.duration, 0.0, 1.0)
        return 0.5 * (1.0 - np.cos(2.0 * np.pi * phase))[:, None] * np.asarray(self.amplitude)

@dataclass(frozen=True)
class Wind:
    """Steady and mean wind, turbulence and gusts (module docstring); all off by default."""

    steady: tuple[float, float, float] = (0.0, 0.0, 0.0)
    turbulence: Turbulence | None = None
    gusts: tuple[Gust, ...] = ()
    mean: MeanWind | None = None

    @property
    def calm(self) -> bool:
        """No wind at all."""
        return (not any(self.steady) and self.turbulence is None and not self.gusts
                and (self.mean is None or self.mean.speed == 0.0))

    @property
    def average(self) -> np.ndarray:
        """The steady plus the mean wind [m/s, NED]: what the turbulence is about."""
        w = np.asarray(self.steady, float)
        return w + np.asarray(self.mean.vector) if self.mean is not None else w

    def flown(self, velocity: np.ndarray) -> Wind:
        """The wind with the turbulence's passing speed of a flight at ``velocity``.

        Parameters
        ----------
        velocity : numpy.ndarray
            ``(n, 3)`` world velocities [m/s, NED] on an even time grid over the flight (the
            leader's reference).

        Returns
        -------
        Wind
            The same wind; its turbulence (unless it has a ``passing_speed_mps``) passes at
            the time average of ``|velocity - average|``, at least ``MIN_PASSING_SPEED``.
        """
        tb = self.turbulence
        if tb is None or tb.passing_speed_mps is not None:
            return self
        air = np.linalg.norm(np.asarray(velocity, float) - self.average, axis=1)
        speed = max(float(air.mean()), MIN_PASSING_SPEED)
        tb = dataclasses.replace(tb, passing_speed_mps=speed)
        return dataclasses.replace(self, turbulence=tb)

    def sample(self, times: np.ndarray) -> np.ndarray:
        """Wind at ``times`` (evenly spaced) [m/s, NED], shape ``(n, 3)``."""
        t = np.asarray(times, float)
        mean = self.average
        w = np.tile(mean, (len(t), 1))
        if self.turbulence is not None and len(t):
            dt = float(t[1] - t[0]) if len(t) > 1 else 1.0
            uvw = self.turbulence.sample(len(t), dt)
            heading = math.atan2(mean[1], mean[0]) if mean[0] or mean[1] else 0.0
            c, s = math.cos(heading), math.sin(heading)
            w[:, 0] += c * uvw[:, 0] - s * uvw[:, 1]
            w[:, 1] += s * uvw[:, 0] + c * uvw[:, 1]
            w[:, 2] += uvw[:, 2]
        for g in self.gusts:
            w += g.sample(t)
        return w


@dataclass(frozen=True)
class Aero:
    """Aerodynamic forces from the air-relative velocity.

    The quadrotors' linear drag is the model's (``-K (v - w)``: the model applies ``-K v``, the
    law adds ``K w``). The load gets quadratic sphere drag
    ``1/2 rho C_d pi r^2 |w - v| (w - v)`` with its radius from the formation file (at 1 m/s
    the default 0.05 m sphere with ``C_d = 0.47`` feels 2.3 mN); ``load_drag_coefficient = 0``
    turns it off. It depends on the load's velocity and is held over each control period, like
    the commands.

    Buoyancy and added mass are not modelled. They are ``rho / rho_load`` of the load's weight
    and ``rho / (2 rho_load)`` of its mass for a sphere of density ``rho_load``, so a drag
    sphere lighter than :data:`DENSE_LOAD` times the air is flown with a warning, and one
    lighter than the air is refused (:meth:`load_shape`).
    """

    air_density: float = 1.225
    load_drag_coefficient: float = 0.0

    def load_shape(self, mass: float, radius: float, source: str, entry: str) -> str | None:
        """Check a load's drag sphere against its mass: a warning, or ``None`` when dense.

        Raises
        ------
        UserError
            When the sphere is lighter than the air (it would float), or its radius is not a
            positive number (a model whose spec bypassed the formation check).
        """
        if not 0.0 < radius < math.inf:
            raise UserError(f"the load's drag sphere needs a positive radius, got {radius!r} "
                            "(drag uses radius^2)", source, entry)
        density = mass / (4.0 / 3.0 * math.pi * radius ** 3)
        ratio = density / self.air_density
        if ratio >= DENSE_LOAD:
            return None
        what = (f"a {radius:g} m drag sphere holding {mass:g} kg has a density of "
                f"{density:.3g} kg/m^3, {ratio:.3g} times the air's {self.air_density:g}")
        if ratio < 1.0:
            raise UserError(f"{what}: lighter than air, it would float; buoyancy and added "
                            "mass are not modelled, so this shape is refused (give the load "
                            "a radius that fits its mass, or aero.load_drag_coefficient = 0)",
                            source, entry)
        return (f"{what}: its buoyancy ({100 / ratio:.0f} % of its weight) and added mass "
                f"({50 / ratio:.0f} % of its mass) are not modelled")


@dataclass(frozen=True)
class Sensors:
    """What the controllers see: truth plus bias plus white noise, some control periods late.

    Each channel (``position`` [m], ``velocity`` [m/s], ``attitude`` [rad, ZYX angles], ``rate``
    [rad/s]) has a standard deviation and a constant bias per axis, the same for every
    quadrotor; noise is drawn per quadrotor and step from ``seed``. ``latency_steps`` delays
    every measurement by whole control periods.
    """

    sigma: dict[str, tuple[float, float, float]] = field(default_factory=dict)
    bias: dict[str, tuple[float, float, float]] = field(default_factory=dict)
    latency_steps: int = 0
    seed: int = 0

    CHANNELS = ("position", "velocity", "attitude", "rate")

    @property
    def ideal(self) -> bool:
        """Perfect, immediate measurements."""
        return (not any(any(v) for v in self.sigma.values())
                and not any(any(v) for v in self.bias.values()) and self.latency_steps == 0)

    def vector(self, table: dict[str, tuple[float, float, float]]) -> np.ndarray:
        """One channel table as 12 numbers in measurement order (position, velocity, ...)."""
        out = np.zeros(12)
        for name, v in table.items():
            k = 3 * self.CHANNELS.index(name)
            out[k:k + 3] = v
        return out

    def noise(self, n: int, n_quads: int) -> np.ndarray:
        """White noise ``(n, n_quads, 12)`` in measurement order."""
        rng = np.random.default_rng(self.seed)
        return rng.standard_normal((n, n_quads, 12)) * self.vector(self.sigma)


@dataclass(frozen=True)
class Motors:
    """Rotor speed dynamics: a first-order lag (time constant [s]) and a rate limit [rpm/s].

    The lag is applied at the control rate with its exact discretisation,
    ``rpm += (1 - exp(-h / tau)) (rpm_cmd - rpm)``, the rate limit as a clip of each step's change.
    ``time_constant = 0`` and an infinite rate limit are ideal rotors.
    """

    time_constant: float = 0.0
    rate_limit: float = math.inf

    @property
    def ideal(self) -> bool:
        """Rotors that reach any commanded speed at once."""
        return self.time_constant == 0.0 and math.isinf(self.rate_limit)


@dataclass(frozen=True)
class Environment:
    """Everything that makes a flight less than ideal; the default is the ideal flight."""

    wind: Wind = field(default_factory=Wind)
    aero: Aero = field(default_factory=Aero)
    sensors: Sensors = field(default_factory=Sensors)
    motors: Motors = field(default_factory=Motors)

    @property
    def ideal(self) -> bool:
        """Still air, perfect sensors, ideal rotors."""
        return (self.wind.calm and self.aero.load_drag_coefficient == 0.0 and self.sensors.ideal
                and self.motors.ideal)
