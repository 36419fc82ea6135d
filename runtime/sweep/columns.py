"""The columns of a sweep's results table, and what a swept value may be.

:mod:`slungload.sweep.spec` refuses an axis named like any column here (its values would be
overwritten by the metric), a value that no table or scenario can hold, and a plan too large
to build; :mod:`slungload.sweep.run` fills the metric columns.
"""

from __future__ import annotations

import datetime
import math
from collections.abc import Mapping
from typing import Any

from slungload.derive.errors import UserError
from slungload.derive.validation import shown

FLIGHT_METRICS = (
    "formation_error_x_m", "formation_error_y_m", "formation_error_z_m",
    "formation_error_psi_deg", "peak_swing_deg", "peak_rock_deg", "peak_cable_tilt_deg",
    "min_cable_tension_N", "saturated_s", "leader_velocity_rms_mps", "max_joint_residual_m",
    "diverged", "diverged_at_s",
)
"""Metric columns of a flight row; formation errors are the largest over followers and steps."""
OPEN_LOOP_METRICS = ("max_joint_residual_m", "energy_relative_drift", "diverged",
                     "diverged_at_s")
"""Metric columns of an open-loop row."""
RESERVED = {"run_id", "status", "validity", "reason", "wall_s", "cpu_s", "worker", "index",
            "seed", *FLIGHT_METRICS, *OPEN_LOOP_METRICS}
"""Columns of the results table that an axis name may not take (every metric's name too)."""
MAX_RUNS = 100_000
"""Most runs a sweep may plan (grid points times samples): a plan is built, and every run
gets a part file, before the first flight; 100,000 short flights are days of one machine."""
MAX_DEPTH = 32
"""Deepest nesting of lists and tables in one swept value."""


def plain(value: Any, source: str, entry: str, depth: int = 0) -> None:
    """Refuse a swept value that is not a finite number, string, boolean, or a list or table.

    TOML dates and times and ``inf`` or ``nan``: no results table holds them as values, and a
    non-finite one cannot be written to a part file.

    Raises
    ------
    UserError
        Naming ``entry`` and the value.
    """
    if depth > MAX_DEPTH:
        raise UserError(f"nested deeper than {MAX_DEPTH} levels", source, entry)
    if isinstance(value, datetime.date | datetime.time):
        raise UserError(f"TOML dates and times cannot be swept, got {shown(value)}; give "
                        "numbers or strings", source, entry)
    if isinstance(value, float) and not math.isfinite(value):
        raise UserError(f"expected a finite number, got {value!r}", source, entry)
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) >= 2 ** 63:
        raise UserError(f"integers must fit in 64 bits (TOML's own limit), got {shown(value)}",
                        source, entry)
    if isinstance(value, list):
        for i, item in enumerate(value):
            plain(item, source, f"{entry}[{i}]", depth + 1)
    elif isinstance(value, Mapping):
        for key, item in value.items():
            plain(item, source, f"{entry}.{key}", depth + 1)
    elif not isinstance(value, str | int | float):
        raise UserError(f"cannot sweep {shown(value)}", source, entry)


def distribution(dist: str, value: Any, source: str, entry: str) -> tuple[Any, ...]:
    """The values of a ``grid`` or ``choice``, or the two numbers of a distribution."""
    if dist in ("grid", "choice"):
        if not isinstance(value, list) or not value:
            raise UserError("expected a non-empty list of values", source, entry)
        if len(value) > MAX_RUNS:
            raise UserError(f"more than {MAX_RUNS:,} values", source, entry)
        plain(value, source, entry)
        return tuple(value)
    if not isinstance(value, list) or len(value) != 2:
        raise UserError(f"expected two numbers, got {value!r}", source, entry)
    a, b = (finite(v, source, entry) for v in value)
    if dist == "uniform" and not (a < b and math.isfinite(b - a)):
        raise UserError(f"expected [low, high] with low < high (and a finite width), got "
                        f"{shown(value)}", source, entry)
    if dist == "normal" and b <= 0:
        raise UserError(f"expected [mean, std] with std > 0, got {value!r}", source, entry)
    if dist == "lognormal" and (a <= 0 or not 0 < b <= 100):
        raise UserError(f"expected [median, std of log] both > 0 (std of log <= 100), got "
                        f"{shown(value)}", source, entry)
    return (a, b)


def text(value: Any, source: str, entry: str) -> str:
    """A non-empty string."""
    if not isinstance(value, str) or not value:
        raise UserError(f"expected a non-empty string, got {shown(value)}", source, entry)
    return value


def finite(value: Any, source: str, entry: str) -> float:
    """A finite number (not a boolean)."""
    try:
        out = math.nan if isinstance(value, bool) else float(value)
    except (TypeError, ValueError, OverflowError):  # not a number, or an int past the doubles
        out = math.nan
    if not isinstance(value, int | float) or not math.isfinite(out):
        raise UserError(f"expected a finite number, got {shown(value)}", source, entry)
    return out


def count(value: Any, source: str, entry: str, low: int) -> int:
    """A whole number ``>= low`` (not a boolean)."""
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise UserError(f"expected a whole number >= {low}, got {shown(value)}", source, entry)
    return value
