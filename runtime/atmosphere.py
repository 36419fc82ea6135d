"""The MIL-F-8785C low-altitude atmosphere: the log-profile mean wind and Dryden turbulence.

The models, their sources and the passing speed ``V`` are described in
:mod:`slungload.disturbances`, which combines them with gusts into a flight's wind.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg

FT = 0.3048
"""Metres per foot."""
Z0_CATEGORY_C = 0.15 * FT
"""Surface roughness length ``z0`` of the log profile for flight phase category C [m]."""
MIN_PASSING_SPEED = 1.0
"""Least passing speed ``V`` of the turbulence [m/s] (module docstring)."""
KNOT = 1852.0 / 3600.0
"""Metres per second in a knot."""
SEVERITY_W20 = {"light": 15 * KNOT, "moderate": 30 * KNOT, "severe": 45 * KNOT}
"""W20 [m/s] of MIL-F-8785C's named low-altitude turbulence severities."""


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
    passing_speed_mps : float, optional
        The passing speed ``V`` [m/s] (module docstring). Unset, it is the speed of the mean
        wind that W20 implies at ``altitude`` (:class:`MeanWind`): a formation at rest in
        that wind. A flight sets it from the mean wind and the leader's profile
        (:meth:`Wind.flown`).
    """

    wind_speed_6m: float
    altitude: float = 10.0
    seed: int = 0
    passing_speed_mps: float | None = None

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
        """``V`` of the spectra [m/s]: ``passing_speed_mps``, at least ``MIN_PASSING_SPEED``."""
        if self.passing_speed_mps is None:
            return max(MeanWind(self.wind_speed_6m, self.altitude).speed, MIN_PASSING_SPEED)
        return max(self.passing_speed_mps, MIN_PASSING_SPEED)

    @property
    def time_scales(self) -> tuple[float, float, float]:
        """Correlation times ``L / V`` of u, v, w [s]."""
        V = self.passing_speed()
        return tuple(L / V for L in self.scales)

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
            Lq = covariance_factor(P - Ad @ P @ Ad.T)
            # A stationary start x0, then the linear recursion evaluated with lfilter (no Python
            # per sample): y_i = C Ad^i x0 (the impulse response of (Ad, x0, C) one step on)
            # plus each noise channel through C (zI - Ad)^-1.
            x0 = covariance_factor(P) @ rng.standard_normal(m)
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


def covariance_factor(M: np.ndarray) -> np.ndarray:
    """A factor ``F`` with ``F @ F.T == M`` of a covariance that may be semi-definite.

    Cholesky where it succeeds (so the seeded samples of every flight that flew before stay
    bit for bit the same). A long correlation time over a short step (Dryden at 300 m with a
    1 ms control period: ``P - Ad P Ad^T`` is ~1e-9 of ``P``) leaves a matrix that rounding
    makes indefinite; then the symmetric eigendecomposition with the negative eigenvalues,
    rounding noise, clipped to zero.

    Parameters
    ----------
    M : numpy.ndarray
        A symmetric positive semi-definite matrix (up to rounding).

    Returns
    -------
    numpy.ndarray
        ``F`` of the same shape: lower triangular from Cholesky, else ``V sqrt(max(w, 0))``.
    """
    try:
        return np.linalg.cholesky(M)
    except np.linalg.LinAlgError:
        w, V = np.linalg.eigh(0.5 * (M + M.T))
        return V * np.sqrt(np.clip(w, 0.0, None))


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
class MeanWind:
    """The mean wind of the low-altitude logarithmic profile (module docstring).

    ``u(h) = W20 ln(h / z0) / ln(20 ft / z0)`` (MIL-F-8785C's wind-shear model, also in
    MIL-HDBK-1797) with ``z0 = 0.15 ft`` for flight phase category C; horizontal, uniform over
    the formation, evaluated at ``altitude``. At 10 m it is 1.10 W20.

    Parameters
    ----------
    wind_speed_6m : float
        W20, the wind speed at 20 ft = 6 m [m/s].
    altitude : float
        Height above ground where the profile is evaluated [m].
    from_deg : float
        Where the wind blows from, degrees clockwise from north (270: from the west, blowing
        east).
    """

    wind_speed_6m: float
    altitude: float = 10.0
    from_deg: float = 0.0

    @property
    def speed(self) -> float:
        """``u(altitude)`` [m/s]."""
        z0 = Z0_CATEGORY_C
        return self.wind_speed_6m * math.log(self.altitude / z0) / math.log(20 * FT / z0)

    @property
    def vector(self) -> tuple[float, float, float]:
        """The wind [m/s, NED]: it blows towards ``from_deg + 180``."""
        a = math.radians(self.from_deg)
        return (-self.speed * math.cos(a) + 0.0, -self.speed * math.sin(a) + 0.0, 0.0)
