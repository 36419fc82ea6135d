"""Parameter overrides from scenario files, checked by the rules formation files obey.

A scenario may override any model parameter by name (``"quad1.mass" = 0.7``). The result must
still describe real bodies, so the overrides are applied to the model's own formation spec and
that spec goes through :func:`slungload.derive.spec.validate`, the very check a formation file
gets: positive masses, symmetric positive definite inertias obeying the triangle inequality,
positive cable lengths, non-negative drag, finite values.
"""

from __future__ import annotations

import copy
import re
from collections.abc import Mapping
from typing import Any

import numpy as np

from slungload.derive import validation
from slungload.derive.errors import UserError
from slungload.model.core import Model

_INERTIA = {"Ixx": (0, 0), "Iyy": (1, 1), "Izz": (2, 2), "Ixy": (0, 1), "Ixz": (0, 2),
            "Iyz": (1, 2)}
_DRAG = {"kx": 0, "ky": 1, "kz": 2}
_XYZ = {"x": 0, "y": 1, "z": 2}
# What spec.validate names in its entries ("body[2] (cable1).inertia") -> our slot prefixes.
_GROUP = {"mass": ("mass",), "inertia": tuple(_INERTIA), "length": ("length",),
          "drag": tuple(_DRAG), "stiffness": ("stiffness",), "damping": ("damping",)}


def _set(spec: dict[str, Any], key: str, value: float) -> None:
    """Write parameter ``key`` into the canonical spec (the inverse of ``default_params``)."""
    if key == "g":
        spec["g"] = value
        return
    body_name, slot = key.split(".", 1)
    body = next(b for b in spec["body"] if b["name"] == body_name)
    if slot in ("mass", "length", "stiffness", "damping"):
        body[slot] = value
    elif slot in _INERTIA:
        i, j = _INERTIA[slot]
        body["inertia"][i][j] = body["inertia"][j][i] = value
    elif slot in _DRAG:
        body["drag"][_DRAG[slot]] = value
    else:  # an attach point coordinate: "<point>.<x|y|z>"
        point, axis = slot.rsplit(".", 1)
        body["attach"][point][_XYZ[axis]] = value


def _culprit(spec_entry: str | None, keys: list[str]) -> str | None:
    """The override that a formation-check message (``body[i] (name).field``) is about."""
    match = re.match(r"body\[\d+\] \((\w+)\)(?:\.(\w+))?", spec_entry or "")
    if match is None:
        return "g" if "g" in keys else None
    body, field = match.groups()
    for key in keys:
        if not key.startswith(f"{body}."):
            continue
        slot = key[len(body) + 1:]
        if field is None or slot in _GROUP.get(field, ()) or slot.startswith(f"{field}."):
            return key
        if field == "attach" and "." in slot:
            return key
    return next((k for k in keys if k.startswith(f"{body}.")), None)


def checked_params(model: Model, overrides: Mapping[str, Any], source: str,
                   entry: str = "params") -> np.ndarray:
    """The model's parameter vector with ``overrides`` applied and the result validated.

    Parameters
    ----------
    model : Model
        The loaded model (its default parameters and formation spec are the starting point).
    overrides : mapping
        Parameter name to value, as read from the file (values are checked to be numbers).
    source : str
        The scenario file, for messages.
    entry : str
        The table the overrides come from (``params`` in open-loop files, ``parameters`` in
        flights); messages name ``<entry>."<parameter>"``.

    Returns
    -------
    numpy.ndarray
        The full parameter vector, in ``model.layout.param_names`` order.

    Raises
    ------
    UserError
        For an unknown parameter name, a value that is not a finite number, or values that no
        formation file could have (the same rules and messages as a formation file).

    """
    names = model.layout.param_names
    params = np.array(model.default_params, dtype=float)
    spec = copy.deepcopy(model.spec)
    keys = list(overrides)
    for key in keys:
        where = f"{entry}.{validation.quoted(key)}"
        if key not in names:
            raise UserError(f"unknown parameter of {model.name}; parameters are "
                            f"{', '.join(names)}", source, where)
        value = validation.number(overrides[key], source, where)
        params[names.index(key)] = value
        _set(spec, key, value)
    if keys:
        from slungload.derive.spec import validate

        try:
            validate(spec, source)
        except UserError as exc:
            key = _culprit(exc.entry, keys)
            where = f"{entry}.{validation.quoted(key)}" if key else entry
            raise UserError(exc.message, source, where) from None
    return params
