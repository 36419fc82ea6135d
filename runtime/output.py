"""Trajectory tables and summaries, written atomically (see :mod:`slungload.files`).

Every column of ``trajectory.csv`` is in SI units, as the model computes it: metres, seconds,
newtons and **radians** (angles are never converted to degrees in the CSV; ``summary.json``
says ``_deg`` in a key where it reports degrees). :data:`COLUMN_FAMILIES` lists every column
the runs write, and :func:`column_unit` gives the unit of any column name;
``docs/csv-columns.md`` is :func:`columns_markdown` (a test keeps them equal).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from slungload import files
from slungload.model.core import Model
from slungload.state import batch_kinematics, joint_residuals


def with_positive_qw(model: Model, states: np.ndarray) -> np.ndarray:
    """States with every quaternion's sign chosen so that ``qw >= 0`` (the same rotations).

    The one sign convention of every output: ``trajectory.csv`` and ``summary.json`` alike.
    """
    out = np.array(states, dtype=float)
    flat = out.reshape(-1, out.shape[-1])
    for i in model.layout.quaternion_slots:
        flat[:, i:i + 4] *= np.where(flat[:, i:i + 1] < 0, -1.0, 1.0)
    return out


def body_columns(model: Model, times: np.ndarray, states: np.ndarray,
                 params: np.ndarray) -> dict[str, np.ndarray]:
    """The standard columns: ``t``, then per body position, quaternion, world velocity, rate.

    An elastic formation adds every joint's stretch ``<cable>.<point>.s`` [m] and stretch rate
    ``<cable>.<point>.sdot`` [m/s].

    Quaternions are body to world with ``qw >= 0``.
    """
    cols: dict[str, np.ndarray] = {"t": np.asarray(times, dtype=float)}
    L = model.layout
    states = np.asarray(states, dtype=float)
    pos, vel = batch_kinematics(model, states, params)
    signed = with_positive_qw(model, states)
    quat = np.stack([signed[:, i:i + 4] for i in L.quaternion_slots], axis=1)
    start = 3 + 4 * len(L.bodies) + 3  # the rates; elastic stretches follow them
    omega = states[:, start:start + 3 * len(L.bodies)].reshape(len(states), -1, 3)
    for i, b in enumerate(L.bodies):
        for j, c in enumerate("xyz"):
            cols[f"{b}.{c}"] = pos[:, i, j]
        for j, c in enumerate("wxyz"):
            cols[f"{b}.q{c}"] = quat[:, i, j]
        for j, c in enumerate("xyz"):
            cols[f"{b}.v{c}"] = vel[:, i, j]
        for j, c in enumerate("xyz"):
            cols[f"{b}.w{c}"] = omega[:, i, j]
    for name in L.state_names[L.nx - 2 * len(L.sliders):]:  # elastic joints: s, then sdot
        cols[name] = states[:, L.state_index(name)]
    return cols


def max_joint_residual(model: Model, states: np.ndarray, params: np.ndarray) -> float:
    """Largest distance between connected attach points over a trajectory (m)."""
    return float(joint_residuals(model, np.atleast_2d(states), params).max())


def write_csv(path: Path, columns: Mapping[str, Iterable[float]]) -> None:
    """Write columns (equal lengths) with a header row, full double precision."""
    names = list(columns)
    data = np.column_stack([np.asarray(columns[n], dtype=float) for n in names])

    def write(tmp: str) -> None:
        with open(tmp, "w", newline="", encoding="utf-8") as fh:
            fh.write(",".join(names) + "\n")
            np.savetxt(fh, data, fmt="%.17g", delimiter=",")  # 17 digits: round-trips a double

    files.atomic_write(path, write)


ECHOED = ("environment", "overrides")
"""Summary entries that repeat the inputs (an ideal motor's rate limit is infinite)."""
NOT_APPLICABLE = (".ref_vx", ".ref_vy", ".ref_vz", ".ref_psi")
"""Columns that are NaN in every row by design: a follower's references under a controller
that gives none (``lqr``, ``tvlqr``: ``Controller.follows_references`` in
:mod:`slungload.control.law`)."""


def non_finite(columns: Mapping[str, Iterable[float]], summary: Mapping[str, Any],
               limit: int = 20) -> list[str]:
    """Where a run's outputs hold NaN or an infinity, at most ``limit`` places.

    Columns of ``trajectory.csv``, then ``summary.json`` entries (dotted; ``null`` there).

    ``summary.json`` writes such a value as ``null``, so a run that lists any here must say
    so (``slungload simulate`` fails with them); the entries in :data:`ECHOED` are skipped,
    and so are the :data:`NOT_APPLICABLE` columns when they are NaN throughout.

    Parameters
    ----------
    columns : mapping
        The ``trajectory.csv`` columns by name.
    summary : mapping
        The ``summary.json`` content.
    limit : int
        Most places returned.

    Returns
    -------
    list of str
        Column names, then ``summary.json <dotted entry>``; empty when all is finite.
    """
    out = []
    for name, values in columns.items():
        v = np.asarray(values, dtype=float)
        if not (np.isfinite(v).all() or (name.endswith(NOT_APPLICABLE) and np.isnan(v).all())):
            out.append(name)

    def walk(value: Any, where: str) -> None:
        if isinstance(value, Mapping):
            for k, v in value.items():
                if not (where == "" and k in ECHOED):
                    walk(v, f"{where}.{k}" if where else str(k))
        elif isinstance(value, list | tuple):
            for i, v in enumerate(value):
                walk(v, f"{where}[{i}]")
        elif (isinstance(value, float | np.floating | np.ndarray)
              and not np.isfinite(value).all()):
            out.append(f"summary.json {where}")

    walk(summary, "")
    return out[:limit]


def write_json(path: Path, data: Any) -> None:
    """Write strict JSON (NumPy values converted, NaN and infinities as null), atomically."""
    files.write_text(path, files.json_text(data))


# --- column units ----------------------------------------------------------------------------

@dataclass(frozen=True)
class ColumnFamily:
    """Columns of ``trajectory.csv`` that share an owner, a unit, a meaning and a frame.

    Attributes
    ----------
    owner : str
        What the column prefix names: ``""`` (no prefix: ``t``), ``body`` (every body),
        ``cable`` (every cable body, and every cable split into links), ``chain`` (a cable
        split into links), ``quad`` (every quadrotor), ``follower`` (every follower
        quadrotor) or ``load``.
    suffixes : tuple of str
        Column names after ``<owner>.`` (the whole name when ``owner`` is empty).
    unit : str
        SI unit in ASCII (``m/s``, ``rad``, ``N m``, ``m^2``); ``1`` for a pure number.
    meaning : str
        What the value is.
    frame : str
        The frame its components are in, or ``-`` for a scalar that needs none.
    runs : str
        ``all`` (open-loop scenarios and flights) or ``flight`` (closed-loop flights only).
    """

    owner: str
    suffixes: tuple[str, ...]
    unit: str
    meaning: str
    frame: str
    runs: str = "all"

    @property
    def pattern(self) -> str:
        """The family's names in Markdown, e.g. ``<body>.x`` ``.y`` ``.z``."""
        if not self.owner:
            return " ".join(f"`{s}`" for s in self.suffixes)
        head, *rest = self.suffixes
        return " ".join([f"`<{self.owner}>.{head}`", *(f"`.{s}`" for s in rest)])


COLUMN_FAMILIES: tuple[ColumnFamily, ...] = (
    ColumnFamily("", ("t",), "s", "time since the start of the run", "-"),
    ColumnFamily("body", ("x", "y", "z"), "m", "position of the centre of mass", "world NED"),
    ColumnFamily("body", ("qw", "qx", "qy", "qz"), "1",
                 "attitude quaternion, Hamilton, unit norm, qw >= 0", "body to world"),
    ColumnFamily("body", ("vx", "vy", "vz"), "m/s", "velocity of the centre of mass",
                 "world NED"),
    ColumnFamily("body", ("wx", "wy", "wz"), "rad/s", "angular velocity", "body"),
    ColumnFamily("cable", ("tension_top", "tension_bottom"), "N",
                 "axial force at the cable body's top / bottom joint, positive when it pulls "
                 "(at an elastic joint: its spring's pull, >= 0)", "along the cable"),
    ColumnFamily("cable", ("top.s", "bottom.s"), "m",
                 "stretch of an elastic cable's spring at that end's joint (> 0 pulls, <= 0 "
                 "slack); only for cables with a stiffness", "along the cable"),
    ColumnFamily("cable", ("top.sdot", "bottom.sdot"), "m/s",
                 "rate of that stretch", "along the cable"),
    ColumnFamily("cable", ("tilt",), "rad",
                 "angle from the vertical (world down) of the cable body's axis; for a cable "
                 "split into links, of the line from its top to its bottom", "world NED",
                 "flight (a split cable's: all)"),
    ColumnFamily("chain", ("span",), "1",
                 "distance from the chain's top to its bottom over the cable's length "
                 "(1 straight, less when folded)", "-"),
    ColumnFamily("quad", ("ref_vx", "ref_vy", "ref_vz"), "m/s",
                 "velocity reference (the leader's profile, a follower's eq. 32 guidance)",
                 "world NED", "flight"),
    ColumnFamily("quad", ("ref_psi",), "rad", "heading (yaw) reference", "world NED",
                 "flight"),
    ColumnFamily("quad", ("U1",), "N", "total thrust as applied (after saturation)", "body -z",
                 "flight"),
    ColumnFamily("quad", ("U2", "U3"), "N",
                 "roll / pitch command as applied; the torques are arm d times it (eq. 14)",
                 "body", "flight"),
    ColumnFamily("quad", ("U4",), "N m", "yaw torque as applied", "body", "flight"),
    ColumnFamily("quad", ("rpm1", "rpm2", "rpm3", "rpm4"), "rpm",
                 "rotor speed as applied (revolutions per minute, f = k_f rpm^2)", "-",
                 "flight"),
    ColumnFamily("quad", ("rpm_cmd1", "rpm_cmd2", "rpm_cmd3", "rpm_cmd4"), "rpm",
                 "rotor speed the controller asked for, before saturation (beyond the limit "
                 "where it saturates; 0 where it asks for a negative thrust)", "-", "flight"),
    ColumnFamily("quad", ("saturated",), "1", "number of rotors clipped at their limit (0-4)",
                 "-", "flight"),
    ColumnFamily("quad", ("phi", "theta", "psi"), "rad",
                 "ZYX Euler angles: roll, pitch, yaw", "body relative to world NED", "flight"),
    ColumnFamily("follower", ("dx", "dy", "dz"), "m",
                 "formation error (eq. 29) of the true state: leader position + offset - "
                 "follower position", "world NED", "flight"),
    ColumnFamily("follower", ("dpsi",), "rad",
                 "heading error (eq. 29) of the true state: psi_L - psi_F wrapped to (-pi, pi]",
                 "world NED", "flight"),
    ColumnFamily("follower", ("V",), "m^2",
                 "Lyapunov function Delta^T Q Delta / 2 (eq. 28) of the true errors; Q is a "
                 "pure number, so the heading term counts rad^2 as m^2", "-", "flight"),
    ColumnFamily("follower", ("V_rate", "V_rate_design"), "m^2/s",
                 "rate of V along the flight (central differences) / designed -Delta^T R Delta "
                 "(eq. 30), of the true errors", "-", "flight"),
    ColumnFamily("follower", ("dx_measured", "dy_measured", "dz_measured"), "m",
                 "formation error as the control law measured it (sensor noise, bias and "
                 "latency included; equal to .dx .dy .dz with ideal sensors)", "world NED",
                 "flight"),
    ColumnFamily("follower", ("dpsi_measured",), "rad",
                 "heading error as the control law measured it", "world NED", "flight"),
    ColumnFamily("follower", ("V_measured",), "m^2",
                 "Lyapunov function of the measured errors", "-", "flight"),
    ColumnFamily("follower", ("V_rate_measured",), "m^2/s",
                 "rate of V_measured along the flight (central differences)", "-", "flight"),
    ColumnFamily("load", ("swing", "rock", "heading"), "rad",
                 "the load's ZYX Euler angles: pitch, roll, yaw", "load relative to world NED",
                 "flight"),
)
"""Every column family ``trajectory.csv`` has, in the order the runs write them."""

_BY_NAME = {(bool(f.owner), s): f for f in COLUMN_FAMILIES for s in f.suffixes}


def column_family(name: str) -> ColumnFamily:
    """The :class:`ColumnFamily` of a ``trajectory.csv`` column name.

    Parameters
    ----------
    name : str
        A header entry, ``t`` or ``<owner>.<suffix>`` (``quad1.vx``, ``cable2.tension_top``).

    Raises
    ------
    KeyError
        When no family has that name (a column this table does not document).
    """
    owner, dot, suffix = name.partition(".")
    family = _BY_NAME.get((True, suffix) if dot and owner else (False, name))
    if family is None:
        raise KeyError(f"trajectory.csv has no column family for {name!r}")
    return family


def column_unit(name: str) -> str:
    """Unit of a ``trajectory.csv`` column (``m``, ``m/s``, ``rad``, ``N``, ``1`` ...).

    Examples
    --------
    >>> column_unit("quad1.psi"), column_unit("cable1.tension_top"), column_unit("t")
    ('rad', 'N', 's')
    """
    return column_family(name).unit


def column_units(names: Iterable[str]) -> dict[str, str]:
    """Column name to unit for every name, in order (for a header row)."""
    return {n: column_unit(n) for n in names}


def columns_markdown() -> str:
    """The Markdown table of :data:`COLUMN_FAMILIES` (pattern, unit, meaning, frame, runs)."""
    rows = ["| columns | unit | meaning | frame | written by |", "|---|---|---|---|---|"]
    rows += [f"| {f.pattern} | {f.unit} | {f.meaning} | {f.frame} | {f.runs} |"
             for f in COLUMN_FAMILIES]
    return "\n".join(rows) + "\n"
