"""The ``[wind]``, ``[aero]``, ``[sensors]`` and ``[motors]`` tables of a flight file.

Every table is optional and off by default (the paper's flights are ideal)::

    [wind]
    steady = [2.0, 0.0, 0.0]          # m/s, NED; added to the mean wind below
    [wind.mean]                       # the MIL-F-8785C low-altitude log profile from W20:
    wind_speed_6m = 5.0               # u(h) = W20 ln(h/z0) / ln(20 ft/z0), z0 = 0.15 ft
    altitude = 10.0                   # m above ground where it is taken (default: the
                                      # turbulence's, else 10; 1 to 300)
    from_deg = 270.0                  # where it blows from, deg clockwise from north
                                      # (270: from the west, blowing east; default 0)
    [wind.turbulence]                 # Dryden, MIL-F-8785C low altitude
    wind_speed_6m = 5.0               # m/s at 6 m: sets the intensities (default: the mean
                                      # wind's; if both are given they must agree)
    altitude = 10.0                   # m above ground (1 to 300; default: the mean wind's)
    seed = 1
    # passing_speed = 4.0             # m/s, V of the spectra; default: the flight's mean
                                      # air-relative speed (slungload.disturbances)
    [[wind.gust]]                     # 1-cosine gusts
    start = 12.0                      # s
    duration = 2.0                    # s
    amplitude = [0.0, 3.0, 0.0]       # m/s, NED, reached at start + duration / 2

    [aero]
    air_density = 1.225               # kg/m^3
    load_drag_coefficient = 0.47      # sphere drag of the load (0: off)

    [sensors]                         # what the controllers see
    seed = 2
    latency_steps = 1                 # whole control periods
    sigma = { position = [0.02, 0.02, 0.02], velocity = [0.05, 0.05, 0.05] }
    bias = { attitude = [0.0, 0.0, 0.01] }   # channels: position, velocity, attitude, rate
                                      # (sigma and bias within +-1e6, as positions; steady
                                      # wind and gust amplitudes within +-1e3 m/s)

    [motors]
    time_constant = 0.03              # s, first-order rotor speed lag
    rate_limit = 20000.0              # rpm/s

See :mod:`slungload.disturbances` for the models.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from slungload.derive import validation as v
from slungload.derive.errors import UserError
from slungload.disturbances import (
    Aero,
    Environment,
    Gust,
    MeanWind,
    Motors,
    Sensors,
    Turbulence,
    Wind,
)

TABLES = ("wind", "aero", "sensors", "motors")
MAX_CHANNEL = 1e6
"""Largest sensor bias or sigma (m, m/s, rad, rad/s), the bound of the positions: beyond it
the formation's millimetres vanish in the sum (a bias cancels to exactly 0.0, a sigma of
1e300 squares to infinity in the Lyapunov columns)."""
MAX_WIND = 1e3
"""Largest steady wind or gust component [m/s] (the leader's speed bound)."""
MAX_TIME = 1e6
"""Latest gust start and longest gust [s] (the bound of the leader's times)."""
MAX_LATENCY_STEPS = 1000
SEED_MAX = 2 ** 63 - 1


def _at_least(value: Any, low: float, source: str, entry: str, **bounds: Any) -> float:
    """A number of the kit (with its bounds) that is also ``>= low``."""
    out = v.number(value, source, entry, **bounds)
    if out < low:
        raise UserError(f"must be at least {low:g}, got {out:g}", source, entry)
    return out


def _integer(value: Any, source: str, entry: str, high: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= high:
        raise UserError(f"expected a whole number from 0 to {high}, got {value!r}", source,
                        entry)
    return int(value)


MAX_W20 = 50.0
"""Largest W20 accepted [m/s] (97 kt, twice MIL-F-8785C's severe)."""


def _altitude(value: Any, source: str, entry: str) -> float:
    """A height above ground for the low-altitude models: 1 to 300 m (under 1000 ft)."""
    return _at_least(value, 1.0, source, entry, maximum=300.0)


def _mean(raw: Any, source: str, altitude: Any) -> MeanWind:
    e = "wind.mean"
    t = v.table(raw, source, e, {"wind_speed_6m", "altitude", "from_deg"})
    w20 = v.require(t, "wind_speed_6m", source, e, "W20, the wind speed at 6 m, m/s")
    return MeanWind(
        v.number(w20, source, f"{e}.wind_speed_6m", nonnegative=True, maximum=MAX_W20),
        _altitude(t.get("altitude", altitude), source, f"{e}.altitude"),
        _at_least(t.get("from_deg", 0.0), -360.0, source, f"{e}.from_deg", maximum=360.0))


def _turbulence(raw: Any, source: str, mean: MeanWind | None) -> Turbulence:
    e = "wind.turbulence"
    tt = v.table(raw, source, e, {"wind_speed_6m", "altitude", "seed", "passing_speed"})
    for key, what in (("wind_speed_6m", "W20"), ("altitude", "altitude")):
        if mean is not None and key in tt:
            mine = v.number(tt[key], source, f"{e}.{key}")
            if mine != getattr(mean, key):
                raise UserError(f"{mine:g} differs from wind.mean.{key} = "
                                f"{getattr(mean, key):g}: the turbulence and the mean wind "
                                f"share one {what}; leave this out to take the mean wind's",
                                source, f"{e}.{key}")
    if mean is None:
        w20 = v.require(tt, "wind_speed_6m", source, e, "the mean wind at 6 m, m/s")
    else:
        w20 = mean.wind_speed_6m
    speed = None
    if "passing_speed" in tt:
        speed = v.number(tt["passing_speed"], source, f"{e}.passing_speed", positive=True,
                         maximum=200.0)
    return Turbulence(
        v.number(w20, source, f"{e}.wind_speed_6m", nonnegative=True, maximum=MAX_W20),
        _altitude(tt.get("altitude", mean.altitude if mean else 10.0), source,
                  f"{e}.altitude"),
        _integer(tt.get("seed", 0), source, f"{e}.seed", SEED_MAX), speed)


def _wind(raw: Any, source: str) -> Wind:
    t = v.table(raw, source, "wind", {"steady", "mean", "turbulence", "gust"})
    steady = _bounded(t.get("steady", [0.0, 0.0, 0.0]), MAX_WIND, source, "wind.steady")
    mean = None
    if "mean" in t:
        given: Any = 10.0
        tt = t.get("turbulence")
        if isinstance(tt, Mapping) and "altitude" in tt:  # the turbulence's, checked as such
            given = _altitude(tt["altitude"], source, "wind.turbulence.altitude")
        mean = _mean(t["mean"], source, given)
    turbulence = _turbulence(t["turbulence"], source, mean) if "turbulence" in t else None
    raw_gusts = t.get("gust", [])
    if not isinstance(raw_gusts, list):
        raise UserError("expected an array of tables [[wind.gust]]", source, "wind.gust")
    gusts = []
    for i, g in enumerate(raw_gusts):
        e = f"wind.gust[{i}]"
        g = v.table(g, source, e, {"start", "duration", "amplitude"})
        gusts.append(Gust(
            v.number(v.require(g, "start", source, e, "s"), source, f"{e}.start",
                     nonnegative=True, maximum=MAX_TIME),
            v.number(v.require(g, "duration", source, e, "s"), source, f"{e}.duration",
                     positive=True, maximum=MAX_TIME),
            _bounded(v.require(g, "amplitude", source, e, "m/s, NED"), MAX_WIND, source,
                     f"{e}.amplitude")))
    return Wind(steady, turbulence, tuple(gusts), mean)


def _bounded(value: Any, limit: float, source: str, entry: str) -> tuple[float, ...]:
    """Three numbers, each within ``+-limit``."""
    vec = v.vector(value, 3, source, entry)
    for i, x in enumerate(vec):
        if abs(x) > limit:
            raise UserError(f"must be within +-{limit:g}, got {x:g}", source,
                            v.entry_of(entry, i))
    return vec


def _channels(raw: Any, source: str, entry: str, nonnegative: bool) -> dict[str, tuple]:
    t = v.table(raw, source, entry, Sensors.CHANNELS)
    out = {}
    for key, value in t.items():
        vec = _bounded(value, MAX_CHANNEL, source, f"{entry}.{key}")
        for i, x in enumerate(vec):
            if nonnegative and x < 0:
                raise UserError(f"must not be negative, got {x:g}", source,
                                v.entry_of(f"{entry}.{key}", i))
        out[key] = vec
    return out


def parse_environment(raw: Mapping[str, Any], source: str) -> Environment:
    """The environment of a flight file (its optional tables; see the module docstring)."""
    wind = _wind(raw["wind"], source) if "wind" in raw else Wind()
    a = v.table(raw.get("aero", {}), source, "aero", {"air_density", "load_drag_coefficient"})
    aero = Aero(v.number(a.get("air_density", 1.225), source, "aero.air_density",
                         positive=True, maximum=10.0),
                v.number(a.get("load_drag_coefficient", 0.0), source,
                         "aero.load_drag_coefficient", nonnegative=True, maximum=10.0))
    s = v.table(raw.get("sensors", {}), source, "sensors",
                {"seed", "latency_steps", "sigma", "bias"})
    sensors = Sensors(_channels(s.get("sigma", {}), source, "sensors.sigma", True),
                      _channels(s.get("bias", {}), source, "sensors.bias", False),
                      _integer(s.get("latency_steps", 0), source, "sensors.latency_steps",
                               MAX_LATENCY_STEPS),
                      _integer(s.get("seed", 0), source, "sensors.seed", SEED_MAX))
    m = v.table(raw.get("motors", {}), source, "motors", {"time_constant", "rate_limit"})
    motors = Motors(
        v.number(m.get("time_constant", 0.0), source, "motors.time_constant",
                 nonnegative=True, maximum=10.0),
        v.number(m["rate_limit"], source, "motors.rate_limit", positive=True)
        if "rate_limit" in m else math.inf)
    return Environment(wind, aero, sensors, motors)


def flown(env: Environment, leader: Any, duration: float, control_rate: float) -> Environment:
    """``env`` with its turbulence passing at the flight's mean air-relative speed.

    The speed is that of the leader's reference velocity through the steady plus mean wind,
    averaged over the control grid of the flight (:meth:`slungload.disturbances.Wind.flown`);
    a ``passing_speed`` in the file is kept.
    """
    if env.wind.turbulence is None:
        return env
    t = np.arange(round(duration * control_rate) + 1) / control_rate
    return dataclasses.replace(env, wind=env.wind.flown(leader.sample(t)[:, :3]))
