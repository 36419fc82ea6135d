"""Controllers by name: what a flight file's ``controller`` and ``compare`` entries may say.

The built-in names (:data:`BUILTIN`) are known before their factories are imported, so a flight
file is checked without loading the flight machinery; :mod:`slungload.flight.setup` registers
their factories. User code adds its own with :func:`register_controller`, and from then on a
flight file may name it like a built-in.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from typing import Any

BUILTIN = ("lqt", "lqr", "tvlqr", "nmpc")
"""The paper's per-quadrotor LQT, the full-formation LQR, the time-varying LQR along a plan and
the real-time NMPC (:mod:`slungload.nmpc`)."""

CONTROLLERS: dict[str, Callable[[dict[str, Any]], Any]] = {}
"""Controller name to its factory, ``factory(setup) -> Controller`` (see flight.setup)."""

_NAME = re.compile(r"[a-z][a-z0-9_]{0,31}")


def register_controller(name: str, factory: Callable[[dict[str, Any]], Any]) -> None:
    """Make ``name`` a controller that flight files and :func:`~slungload.flight.simulate` know.

    Parameters
    ----------
    name : str
        1 to 32 lower-case letters, digits and underscores, starting with a letter (it appears
        in files, summaries and the compiled loop's cache key).
    factory : callable
        Gets the setup so far (``scenario``, ``model``, ``params``, ``quads``, ``slots``) and
        returns a :class:`~slungload.control.law.Controller`.

    Raises
    ------
    ValueError
        For a malformed name, or a built-in's name with another factory.
    """
    if not isinstance(name, str) or not _NAME.fullmatch(name):
        raise ValueError(f"controller name {name!r}: 1 to 32 lower-case letters, digits and "
                         "underscores, starting with a letter")
    if name in BUILTIN and CONTROLLERS.get(name, factory) is not factory:
        raise ValueError(f"{name!r} is a built-in controller; choose another name")
    CONTROLLERS[name] = factory


def controller_names() -> tuple[str, ...]:
    """Every name a flight file may use: the built-ins, then the registered ones."""
    return BUILTIN + tuple(n for n in CONTROLLERS if n not in BUILTIN)
