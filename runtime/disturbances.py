"""Wind, gusts and sensor noise: seeded time series generated before a flight.

Everything random is drawn here, ahead of the flight, from a seed, and enters the control law as
rows of its table (:mod:`slungload.control.law`), so the Python and the compiled loop see the
same numbers and a flight is reproducible bit for bit.

Wind (world NED, m/s, uniform over the formation) is the sum of

- a steady vector;
- Dryden turbulence in the low-altitude form of MIL-F-8785C: for an altitude h < 1000 ft above
  ground, ``L_w = h``, ``L_u = L_v = h / (0.177 + 0.000823 h)^1.2`` and ``sigma_w = 0.1 W20``,
  ``sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4`` (h in feet, W20 the wind speed at
  20 ft = 6 m), with the spectra

  ``Phi_u(w) = sigma_u^2 (2 L_u / (pi V)) / (1 + (L_u w / V)^2)`` and
  ``Phi_v,w(w) = sigma^2 (L / (pi V)) (1 + 3 (L w / V)^2) / (1 + (L w / V)^2)^2``

  (one-sided, rad/s). ``V`` is the speed at which the frozen turbulence field passes the
  formation: for a hovering or slow formation that is the mean wind, so ``V`` is the mean wind
  speed at 6 m, at least 1 m/s. The u component lies along the mean wind (north when there is
  none), v across it, w down. The shaping filters are discretised exactly (matrix exponential and
  the exact noise covariance), so the sampled sequence has the model's autocovariance at the
  sample times;
- discrete gusts, each ``A (1 - cos(2 pi (t - t0) / T)) / 2`` for ``t0 <= t <= t0 + T``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

FT = 0.3048
"""Metres per foot."""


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
class Turbulence:
    """Dryden turbulence (MIL-F-8785C, low altitude): see the module docstring.

    Parameters
    ----------
    wind_speed_6m : float
        W20, the mean wind speed at 6 m (20 ft) [m/s]; sets the intensities.
    altitude : float
        Height above ground [m], 1 to 300 m (the low-altitude model is for h < 1000 ft).
    seed : int
        Seed of the white noise.
    """

    wind_speed_6m: float
    altitude: float = 10.0
    seed: int = 0

    @property
    def scales(self) -> tuple[float, float, float]:
        """Length scales ``(L_u, L_v, L_w)`` [m]."""
        h = self.altitude / FT
        L = h / (0.177 + 0.000823 * h) ** 1.2
        return L * FT, L * FT, h * FT

    @property
    def intensities(self) -> tuple[float, float, float]:
        """RMS ``(sigma_u, sigma_v, sigma_w)`` [m/s]."""
        h = self.altitude / FT
        sw = 0.1 * self.wind_speed_6m
        su = sw / (0.177 + 0.000823 * h) ** 0.4
        return su, su, sw

    def passing_speed(self) -> float:
        """``V`` of the spectra [m/s]: the mean wind at 6 m, at least 1 m/s."""
        return max(self.wind_speed_6m, 1.0)

    def spectrum(self, omega: np.ndarray) -> np.ndarray:
        """One-sided model spectra ``Phi_u, Phi_v, Phi_w`` at ``omega`` [rad/s], ``(3, n)``."""
        V = self.passing_speed()
        w = np.asarray(omega, float)
        out = []
        for k, (L, s) in enumerate(zip(self.scales, self.intensities, strict=True)):
            x = (L * w / V) ** 2
            if k == 0:
                out.append(s * s * (2 * L / (np.pi * V)) / (1 + x))
            else:
                out.append(s * s * (L / (np.pi * V)) * (1 + 3 * x) / (1 + x) ** 2)
        return np.array(out)

    def sample(self, n: int, dt: float) -> np.ndarray:
        """``n`` samples ``(u, v, w)`` every ``dt`` seconds, stationary from the start, (n, 3)."""
        from scipy import signal  # here, not at import: ~0.8 s, and only turbulence needs it

        rng = np.random.default_rng(self.seed)
        V = self.passing_speed()
        out = np.empty((n, 3))
        for k, (L, s) in enumerate(zip(self.scales, self.intensities, strict=True)):
            tau = L / V
            A, C = _shaping_filter(tau, first_order=(k == 0))
            # Exact discretisation of x' = A x + B n (unit white noise, B = e_last):
            # x_{k+1} = Ad x_k + e_k with e_k ~ N(0, Qd), Qd = P - Ad P Ad^T, P stationary.
            m = len(A)
            B = np.zeros((m, 1))
            B[-1, 0] = 1.0
            Ad = _transition(tau, dt, first_order=(k == 0))
            P = scipy.linalg.solve_continuous_lyapunov(A, -B @ B.T)
            Lq = np.linalg.cholesky(P - Ad @ P @ Ad.T)
            # A stationary start x0, then the linear recursion evaluated with lfilter (no Python
            # per sample): y_i = C Ad^i x0 (the impulse response of (Ad, x0, C) one step on)
            # plus each noise channel through C (zI - Ad)^-1.
            x0 = np.linalg.cholesky(P) @ rng.standard_normal(m)
            e = rng.standard_normal((n, m)) @ Lq.T
            impulse = np.zeros(n + 1)
            impulse[0] = 1.0
            b, a = signal.ss2tf(Ad, x0[:, None], C[None, :], np.zeros((1, 1)))
            y = signal.lfilter(b[0], a, impulse)[1:]
            for j in range(m):
                b, a = signal.ss2tf(Ad, np.eye(m)[:, [j]], C[None, :], np.zeros((1, 1)))
                y += signal.lfilter(b[0], a, e[:, j])
            out[:, k] = y * (s / math.sqrt(float(C @ P @ C)))  # output variance sigma^2
        return out


def _transition(tau: float, dt: float, first_order: bool) -> np.ndarray:
    """``expm(A dt)`` of :func:`_shaping_filter` in closed form (a simple or a double pole).

    With the double pole ``l = -1/tau``, ``expm(A t) = e^(l t) (I + (A - l I) t)``.
    """
    r = math.exp(-dt / tau)
    if first_order:
        return np.array([[r]])
    return r * np.array([[1.0 + dt / tau, dt], [-dt / tau ** 2, 1.0 - dt / tau]])


def _shaping_filter(tau: float, first_order: bool) -> tuple[np.ndarray, np.ndarray]:
    """State-space ``(A, C)`` of the Dryden shaping filters, up to gain, time constant ``tau``.

    u: ``1 / (1 + tau s)``; v and w: ``(1 + sqrt(3) tau s) / (1 + tau s)^2``.
    """
    if first_order:
        return np.array([[-1.0 / tau]]), np.array([1.0])
    # Controllable canonical form of (1 + sqrt3 tau s) / (tau^2 s^2 + 2 tau s + 1).
    A = np.array([[0.0, 1.0], [-1.0 / tau ** 2, -2.0 / tau]])
    C = np.array([1.0, math.sqrt(3.0) * tau]) / tau ** 2
    return A, C


@dataclass(frozen=True)
class Wind:
    """Steady wind, turbulence and gusts (module docstring); all off by default."""

    steady: tuple[float, float, float] = (0.0, 0.0, 0.0)
    turbulence: Turbulence | None = None
    gusts: tuple[Gust, ...] = ()

    @property
    def calm(self) -> bool:
        """No wind at all."""
        return not any(self.steady) and self.turbulence is None and not self.gusts

    def sample(self, times: np.ndarray) -> np.ndarray:
        """Wind at ``times`` (evenly spaced) [m/s, NED], shape ``(n, 3)``."""
        t = np.asarray(times, float)
        w = np.tile(np.asarray(self.steady, float), (len(t), 1))
        if self.turbulence is not None and len(t):
            dt = float(t[1] - t[0]) if len(t) > 1 else 1.0
            uvw = self.turbulence.sample(len(t), dt)
            heading = math.atan2(self.steady[1], self.steady[0]) if any(self.steady[:2]) else 0.0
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
    ``1/2 rho C_d pi r^2 |w - v| (w - v)`` with its radius from the formation file (at 1 m/s a
    0.5 m sphere with ``C_d = 0.47`` feels 0.23 N); ``load_drag_coefficient = 0`` turns it off.
    It depends on the load's velocity and is held over each control period, like the commands.
    """

    air_density: float = 1.225
    load_drag_coefficient: float = 0.0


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
