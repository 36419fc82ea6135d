"""Checks of a flight file's tables (``[leader]``, ``[[follower]]``, ``[rotors]``, ...).

Each function reads one table with :mod:`slungload.derive.validation` and returns its part of
:class:`~slungload.scenarios.flight_types.FlightScenario`; the bounds below keep every value
where the numerics still mean something.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from slungload.control.guidance import GuidanceWeights
from slungload.control.registry import controller_names
from slungload.control.rotors import RotorLimits
from slungload.derive import validation as val
from slungload.derive.errors import UserError
from slungload.scenarios.flight_types import FollowerSpec, LeaderProfile, LQTWeights, PlanSpec

_FOLLOWER = {"quadrotor", "offset", "offset_rate", "rate_start", "rate_stop"}
MAX_RPM = 1e6  # far above any rotor; beyond it k_f * rpm^2 overflows the saturation check
MIN_WEIGHT, MAX_WEIGHT = 1e-8, 1e8  # LQ weights: the Riccati solvers fail outside this range
MAX_POSITION = 1e6  # m (and s, deg): doubles cannot resolve the formation's mm beyond it
MAX_SPEED = 1e3  # m/s: leader and offset speeds, far above any quadrotor


def _table(raw: Mapping[str, Any], name: str, allowed: set[str], source: str,
           required: bool = False) -> Mapping[str, Any]:
    if name not in raw:
        if required:
            raise UserError("missing table", source, f"[{name}]")
        return {}
    return val.table(raw[name], source, name, allowed)


def _positive(value: Any, source: str, entry: str, maximum: float | None = None) -> float:
    return val.number(value, source, entry, positive=True, maximum=maximum)


RATES = (1e-6, 1e6)  # Hz, control and output rates: beyond, their ratios overflow
PLANT_DT = (1e-9, 1e3)  # s


def _rate(value: Any, source: str, entry: str, low: float = RATES[0],
          high: float = RATES[1]) -> float:
    """A positive number in ``[low, high]`` (a rate or a step: their ratios must stay finite)."""
    out = _positive(value, source, entry, maximum=high)
    if out < low:
        raise UserError(f"must be at least {low:g}, got {out:g}", source, entry)
    return out


def _bounded(value: Any, n: int, limit: float, source: str, entry: str,
             first: int = 0) -> tuple[float, ...]:
    """``n`` numbers, each within ``+-limit`` (entries numbered from ``first``)."""
    out = val.vector(value, n, source, entry)
    for i, x in enumerate(out):
        if abs(x) > limit:
            raise UserError(f"must be within +-{limit:g}, got {x:g}", source,
                            f"{entry}[{i + first}]" if n > 1 or first else entry)
    return out


def _nonnegative(value: Any, source: str, entry: str) -> float:
    return val.number(value, source, entry, nonnegative=True)


def _weight(value: Any, n: int, source: str, entry: str) -> np.ndarray:
    """``n`` numbers (a diagonal) or an ``n x n`` symmetric positive definite matrix."""
    M = np.array(val.matrix_or_diagonal(value, n, source, entry))
    # Every entry within the range first: beyond it M + M.T overflows and the eigenvalues
    # below are NaN, which no comparison refuses.
    big = float(np.abs(M).max())
    if big > MAX_WEIGHT:
        raise UserError(f"eigenvalues must lie in [{MIN_WEIGHT:g}, {MAX_WEIGHT:g}] (beyond, the "
                        f"Riccati equations lose all precision), and so must every entry; got "
                        f"{big:g}", source, entry)
    if not np.allclose(M, M.T) or not np.all(np.linalg.eigvalsh(0.5 * (M + M.T)) > 0):
        raise UserError(f"must be symmetric positive definite, got {M.tolist()}", source, entry)
    eig = np.linalg.eigvalsh(0.5 * (M + M.T))
    if not (eig.min() >= MIN_WEIGHT and eig.max() <= MAX_WEIGHT):  # NaN-safe: NaN fails
        raise UserError(f"eigenvalues must lie in [{MIN_WEIGHT:g}, {MAX_WEIGHT:g}] (beyond, the "
                        f"Riccati equations lose all precision), got {eig.min():.3g} to "
                        f"{eig.max():.3g}", source, entry)
    return M


def _topology(value: Any, source: str) -> str:
    from slungload.locations import model_roots
    from slungload.model.core import model_name

    if value is None:
        raise UserError("missing; name a generated model such as two_quad or three_quad",
                        source, "topology")
    value = val.string(value, source, "topology")
    name = model_name(value) if value.startswith("star:") else value
    if not any((root / name / "model.py").is_file() for root in model_roots()):
        known = sorted({p.parent.name for r in model_roots() for p in r.glob("*/model.py")})
        raise UserError(f"unknown topology {value!r}; generated models are {', '.join(known)}",
                        source, "topology")
    return name


def _leader(table: Mapping[str, Any], source: str) -> LeaderProfile:
    entry = "leader.points"
    points = table.get("points")
    if not isinstance(points, list) or not points:
        raise UserError("expected a list of rows [t, vx, vy, vz, psi_deg]", source, entry)
    rows = []
    for i, row in enumerate(points):
        row = val.vector(row, 5, source, f"{entry}[{i}]")
        _bounded(list(row[1:4]), 3, MAX_SPEED, source, f"{entry}[{i}]", first=1)
        _bounded([row[0], row[4]], 2, MAX_POSITION, source, f"{entry}[{i}]", first=0)
        rows.append(row)
    arr = np.array(rows)
    if arr[0, 0] < 0:
        raise UserError(f"times must not be negative, got t = {arr[0, 0]:g}", source,
                        f"{entry}[0]")
    for i in range(1, len(arr)):
        if arr[i, 0] < arr[i - 1, 0]:
            raise UserError(f"times must not decrease: t = {arr[i, 0]:g} after "
                            f"{arr[i - 1, 0]:g}", source, f"{entry}[{i}]")
        if i >= 2 and arr[i, 0] == arr[i - 1, 0] == arr[i - 2, 0]:
            raise UserError("at most two rows may share a time (a step)", source,
                            f"{entry}[{i}]")
    values = arr[:, 1:].copy()
    values[:, 3] = np.radians(values[:, 3])
    return LeaderProfile(times=arr[:, 0].copy(), values=values)


def _guidance(table: Mapping[str, Any], source: str) -> GuidanceWeights:
    Q = _weight(table.get("Q", [1.0] * 4), 4, source, "guidance.Q")
    R = _weight(table.get("R", [1.0] * 4), 4, source, "guidance.R")
    return GuidanceWeights(Q=Q, R=R)


def _followers(value: Any, source: str, duration: float) -> tuple[FollowerSpec, ...]:
    if isinstance(value, Mapping):
        value = [value]
    if not isinstance(value, list):
        raise UserError("expected [[follower]] tables", source, "follower")
    out, seen = [], set()
    for i, item in enumerate(value):
        entry = f"follower[{i}]"
        if not isinstance(item, Mapping):
            raise UserError("expected a table", source, entry)
        val.keys(item, _FOLLOWER, source, entry)
        if "quadrotor" not in item:
            raise UserError("missing key quadrotor (the follower's body name)", source, entry)
        quad = val.string(item["quadrotor"], source, f"{entry}.quadrotor")
        if quad in seen:
            raise UserError(f"{quad} is listed twice", source, f"{entry}.quadrotor")
        seen.add(quad)
        offset = item.get("offset")
        if offset is not None:
            offset = _bounded(offset, 3, MAX_POSITION, source, f"{entry}.offset")
        rate = _bounded(item.get("offset_rate", [0.0, 0.0, 0.0]), 3, MAX_SPEED, source,
                        f"{entry}.offset_rate")
        start = _nonnegative(item.get("rate_start", 0.0), source, f"{entry}.rate_start")
        stop = _nonnegative(item.get("rate_stop", duration), source, f"{entry}.rate_stop")
        for value, key in ((start, "rate_start"), (stop, "rate_stop")):
            if key in item and value > MAX_POSITION:  # s: the bound of the leader's times
                raise UserError(f"must be at most {MAX_POSITION:g} s, got {value:g}", source,
                                f"{entry}.{key}")
        if stop < start:
            raise UserError(f"rate_stop = {stop:g} s is before rate_start = {start:g} s",
                            source, f"{entry}.rate_stop")
        out.append(FollowerSpec(quad, offset, rate, start, stop))
    return tuple(out)


def _rotors(table: Mapping[str, Any], source: str) -> RotorLimits:
    default = RotorLimits()
    lo = _nonnegative(table.get("min_rpm", default.min_rpm), source, "rotors.min_rpm")
    hi = _positive(table.get("max_rpm", default.max_rpm), source, "rotors.max_rpm",
                   maximum=MAX_RPM)
    if hi <= lo:
        raise UserError(f"max_rpm = {hi:g} must exceed min_rpm = {lo:g}", source,
                        "rotors.max_rpm")
    return RotorLimits(min_rpm=lo, max_rpm=hi)


def _compare(value: Any, controller: str, source: str) -> tuple[str, ...]:
    """The ``compare`` list: other controllers, each known and listed once."""
    if not isinstance(value, list):
        raise UserError(f"expected a list of controller names such as [\"lqr\"], got {value!r}",
                        source, "compare")
    out: list[str] = []
    for i, item in enumerate(value):
        entry = f"compare[{i}]"
        name = val.string(item, source, entry)
        if name not in controller_names():
            raise UserError(f"unknown controller {name!r}; choose from "
                            f"{', '.join(c for c in controller_names() if c != controller)}",
                            source, entry)
        if name == controller:
            raise UserError(f"{name!r} is this scenario's own controller (always in the "
                            "comparison); list the other controllers", source, entry)
        if name in out:
            raise UserError(f"{name!r} is listed twice", source, entry)
        out.append(name)
    return tuple(out)


def _lqt(table: Mapping[str, Any], source: str) -> LQTWeights:
    d = LQTWeights()
    return LQTWeights(**{
        key: _weight(table[key], 2, source, f"lqt.{key}") if key in table else getattr(d, key)
        for key in ("q_long", "q_late", "r_long", "r_late")})


_PLAN = {"file", "q", "r", "hold"}
MAX_HOLD = 3600.0  # s of hover after a plan: far beyond any settling


def _group_weights(value: Any, groups: tuple[str, ...], source: str, entry: str,
                   positive: bool) -> dict[str, float]:
    """A table of weights by group name (``{ position = 400.0 }``), each in the LQ range."""
    table = val.table(value, source, entry, set(groups))
    out = {}
    for key, w in table.items():
        where = f"{entry}.{key}"
        w = val.number(w, source, where, nonnegative=True)
        if (positive or w > 0) and not MIN_WEIGHT <= w <= MAX_WEIGHT:
            raise UserError(f"must lie in [{MIN_WEIGHT:g}, {MAX_WEIGHT:g}]"
                            + ("" if positive else " or be 0") + f", got {w:g}", source, where)
        out[key] = w
    return out


def _plan(table: Mapping[str, Any], source: str, folder: Path) -> PlanSpec:
    """The ``[plan]`` table: the plan file (from the flight file's folder), weights, hold."""
    from slungload.control.tvlqr import INPUT_GROUPS, WEIGHT_GROUPS
    from slungload.planning.reference import PlanReference

    name = val.string(val.require(table, "file", source, "plan", "the plan's .npz file"),
                      source, "plan.file")
    path = Path(name) if Path(name).is_absolute() else folder / name
    if not os.path.lexists(path):
        raise UserError(f"plan file not found: {path}", source, "plan.file")
    val.input_file(path, source, f"plan.file {path}", "the plan's .npz file")
    reference = PlanReference.load(path, str(path))
    q = _group_weights(table.get("q", {}), WEIGHT_GROUPS, source, "plan.q", positive=False)
    r = _group_weights(table.get("r", {}), INPUT_GROUPS, source, "plan.r", positive=True)
    hold = val.number(table.get("hold", 2.0), source, "plan.hold", nonnegative=True,
                      maximum=MAX_HOLD)
    return PlanSpec(str(path), reference, q, r, hold)


def plan_leader(plan: PlanSpec) -> LeaderProfile:
    """The leader's velocity and heading along the plan's nodes (what it logs as reference)."""
    from slungload.model.core import load_model
    from slungload.rotation import quat_yaw
    from slungload.state import batch_kinematics

    ref = plan.reference
    model = load_model(ref.model, "numpy")
    L = model.layout
    leader = L.quadrotors[0]
    k, i = L.bodies.index(leader), L.state_index(f"{leader}.qw")
    vel = batch_kinematics(model, ref.x, ref.params)[1][:, k]
    psi = np.unwrap([quat_yaw(x[i:i + 4]) for x in ref.x])
    return LeaderProfile(times=ref.t.copy(), values=np.column_stack([vel, psi]))
