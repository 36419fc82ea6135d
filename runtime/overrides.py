"""Parameter overrides from the command line: ``--set KEY=VALUE`` and ``--params FILE.toml``.

The keys are the generated model's parameter names (``model.layout.param_names``), the same
names a scenario's ``[parameters]`` / ``[params]`` table and a sweep's ``parameter`` use:

- ``g`` [m/s^2];
- per body ``<body>.mass`` [kg] and ``<body>.Ixx``, ``.Iyy``, ``.Izz``, ``.Ixy``, ``.Ixz``,
  ``.Iyz`` [kg m^2] (the inertia about its centre of mass, body frame);
- per cable ``<cable>.length`` [m];
- per quadrotor the drag coefficients ``<quad>.kx``, ``.ky``, ``.kz`` [N/(m/s)];
- every named attach point ``<body>.<point>.x``, ``.y``, ``.z`` [m] (``quad1.hook.z``,
  ``load.a1.y``); a cable's ends follow its length.

A parameters file is a TOML table of the same keys: quoted (``"load.mass" = 0.3``) or as TOML's
dotted keys (``load.mass = 0.3``, or a ``[load]`` table with ``mass = 0.3``), which are the same
table.  ``--set`` wins over the file, and both over the scenario file's own table.

The values are checked the way a formation file is (:func:`slungload.params.checked_params`):
finite numbers, positive masses and cable lengths, inertias a rigid body can have, drag >= 0;
and ``g >= 0``.  Each mistake is one error naming the flag, the key and the problem.  Numbers
only: the generated model takes its parameters at run time, so nothing is derived again.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from slungload.derive import validation as val
from slungload.derive.errors import UserError
from slungload.model.core import Model

SET = "--set"
PARAMS = "--params"
_TAG = "overrides"


@dataclass(frozen=True)
class Overrides:
    """Parameter values by key, and where each came from.

    Attributes
    ----------
    values : dict
        Parameter name to value, in the order given.
    origin : dict
        Parameter name to the flag that set it: ``--set`` or ``--params FILE``.
    """

    values: dict[str, float] = field(default_factory=dict)
    origin: dict[str, str] = field(default_factory=dict)

    def __bool__(self) -> bool:
        return bool(self.values)

    def record(self) -> dict[str, dict[str, Any]]:
        """For ``summary.json``: ``{key: {"value": v, "from": "--set"}}``."""
        return {k: {"value": v, "from": self.origin[k]} for k, v in self.values.items()}


def parse_set(items: Sequence[str] | None) -> dict[str, float]:
    """``--set KEY=VALUE`` arguments as a mapping (a repeated key: the last one).

    Raises
    ------
    UserError
        For an argument without ``=``, an empty key, or a value that is not a finite number.
    """
    out: dict[str, float] = {}
    for item in items or ():
        key, eq, text = item.partition("=")
        key = key.strip()
        if not eq or not key:
            raise UserError(f"expected KEY=VALUE (e.g. load.mass=0.3), got {val.shown(item)}",
                            SET)
        try:
            value = float(text)
        except ValueError:
            raise UserError(f"{val.shown(text.strip())} is not a number", SET, key) from None
        if not math.isfinite(value):
            raise UserError(f"expected a finite number, got {text.strip()}", SET, key)
        out[key] = value
    return out


def _flatten(table: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in table.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(_flatten(v, f"{key}."))
        else:
            out[key] = v
    return out


def read_params(path: str | Path) -> dict[str, float]:
    """The table of a ``--params`` TOML file, nested tables joined into dotted keys."""
    source = f"{PARAMS} {path}"
    raw = val.read_toml(path, source)
    return {k: val.number(v, source, val.entry_of("", k)) for k, v in _flatten(raw).items()}


def from_args(set_items: Sequence[str] | None, params_file: str | Path | None) -> Overrides:
    """The overrides of ``--params FILE`` then ``--set`` (which wins)."""
    values: dict[str, float] = {}
    origin: dict[str, str] = {}
    if params_file is not None:
        for k, v in read_params(params_file).items():
            values[k], origin[k] = v, f"{PARAMS} {params_file}"
    for k, v in parse_set(set_items).items():
        values.pop(k, None)  # keep the order of the last assignment
        values[k], origin[k] = v, SET
    return Overrides(values, origin)


def key_listing(model: Model) -> str:
    """The valid keys, compactly: ``g; quad1.{mass, Ixx, ..., hook.x, ...}; cable1.{...}``."""
    groups: dict[str, list[str]] = {}
    for name in model.layout.param_names:
        body, dot, slot = name.partition(".")
        groups.setdefault(body if dot else "", []).append(slot if dot else name)
    parts = [", ".join(groups.pop("", []))] if "" in groups else []
    parts += [f"{body}.{{{', '.join(slots)}}}" for body, slots in groups.items()]
    return "; ".join(parts)


def _where(ov: Overrides, key: str) -> tuple[str, str]:
    """(source, entry) of an error about ``key``: the flag, then the key and its value."""
    origin = ov.origin.get(key, SET)
    if origin == SET:
        return SET, f"{key}={ov.values[key]:g}"
    return origin, val.entry_of("", key)


def check(model: Model, ov: Overrides, base: Mapping[str, float] | None = None,
          base_source: str | None = None, base_entry: str = "parameters") -> np.ndarray:
    """The parameter vector of ``model`` with ``base`` (a scenario's table) then ``ov`` applied.

    Parameters
    ----------
    model : Model
        The generated model (any backend).
    ov : Overrides
        From :func:`from_args`.
    base : mapping, optional
        The scenario file's own overrides, applied first.
    base_source, base_entry : str, optional
        The scenario file and its table, for errors about ``base``'s values.

    Returns
    -------
    numpy.ndarray
        In ``model.layout.param_names`` order.

    Raises
    ------
    UserError
        For an unknown key (the message lists the valid keys and the nearest match), a
        negative ``g``, or values no formation file could have.
    """
    from slungload.params import checked_params

    names = model.layout.param_names
    for key in ov.values:
        if key not in names:
            near = difflib.get_close_matches(key, names, n=1)
            hint = f" (did you mean {near[0]}?)" if near else ""
            source, _ = _where(ov, key)
            raise UserError(f"unknown parameter {val.shown(key)} of {model.name}{hint}; keys "
                            f"are {key_listing(model)}", source)
    if ov.values.get("g", 0.0) < 0:
        raise UserError("gravity must not be negative (NED: g > 0 pulls down)", *_where(ov, "g"))
    merged = {**(base or {}), **ov.values}
    entries = {f"{_TAG}.{val.quoted(k)}": k for k in merged}
    try:
        return checked_params(model, merged, "", _TAG)
    except UserError as exc:
        key = entries.get(exc.entry or "")
        if key in ov.values:
            raise UserError(exc.message, *_where(ov, key)) from None
        where = val.entry_of(base_entry, key) if key else base_entry
        raise UserError(exc.message, base_source, where) from None
