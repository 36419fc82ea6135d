"""Formation specs: loading, validation and the canonical form that generated code comes from.

A formation is a tree of rigid bodies (quadrotors, cables, one load) joined by spherical joints
between named attach points.  It is read from a TOML file (or built in, ``star:N``), checked
entry by entry, completed with the paper's Table 1 defaults and frozen.  Its canonical JSON and
hash are written beside the generated code, so every generated file can say what it came from.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
from collections.abc import Mapping
from dataclasses import dataclass, replace
from importlib import resources
from pathlib import Path
from typing import Any

from slungload.derive.errors import UserError
from slungload.derive.table1 import DEFAULTS, STAR_ATTACH_RADIUS, G
from slungload.derive.validation import BOM
from slungload.derive.validation import input_file as _input_file
from slungload.derive.validation import number as _number
from slungload.derive.validation import parse_toml as _parse_toml
from slungload.derive.validation import shown as _short
from slungload.derive.values import NAME_MAX, NAME_RE  # noqa: F401 - part of this module's API
from slungload.derive.values import description as _description
from slungload.derive.values import inertia as _inertia
from slungload.derive.values import name as _name
from slungload.derive.values import string_keys as _keys
from slungload.derive.values import vector as _vector

KINDS = ("quadrotor", "cable", "load")

ALLOWED = {
    "quadrotor": {"name", "kind", "mass", "inertia", "drag", "attach", "arm", "torque_ratio",
                  "thrust_coefficient"},
    "cable": {"name", "kind", "mass", "length", "inertia", "segments", "stiffness", "damping"},
    "load": {"name", "kind", "mass", "inertia", "attach", "radius"},
}
# ``segments`` (top level) is how the canonical spec of an expanded formation records which
# link bodies make each cable (:mod:`slungload.derive.segments`); it reads back as it was.
TOP_KEYS = {"name", "description", "g", "body", "joint", "segments"}
BODY_MAX = 64
MAX_SIZE = 1e6
"""Largest mass [kg], length, attach coordinate, radius, arm [m], drag, torque ratio and
thrust coefficient a spec may have: far beyond any formation, and small enough that the trim
and the rotor limits (thrust ~ mass * g, rpm ~ sqrt(thrust)) stay finite."""
MAX_SPRING = 1e12
"""Largest cable stiffness [N/m] and damping [N s/m]."""
MAX_G = 1e3
"""Largest gravity [m/s^2] (100 g)."""
STAR_MAX = 8


@dataclass(frozen=True)
class Body:
    """One rigid body of a formation, completed with defaults.

    Attributes
    ----------
    name, kind : str
        Unique identifier and one of ``quadrotor``, ``cable``, ``load``.
    mass : float
        Mass in kg.
    inertia : tuple of tuple of float
        Inertia about the centre of mass in the body frame, 3x3 symmetric, kg m^2.
    attach : tuple of (str, (x, y, z))
        Named attach points in the body frame, metres from the centre of mass.  A cable's are
        ``top`` (0, 0, -L/2) and ``bottom`` (0, 0, L/2): its z axis runs down the cable.
    extra : tuple of (str, value)
        Kind-specific values: ``length`` and, for an elastic cable, ``stiffness`` and
        ``damping`` (cable), ``drag``, ``arm``, ``torque_ratio``, ``thrust_coefficient``
        (quadrotor), ``radius`` (load: of its drag sphere, m).
    """

    name: str
    kind: str
    mass: float
    inertia: tuple[tuple[float, float, float], ...]
    attach: tuple[tuple[str, tuple[float, float, float]], ...]
    extra: tuple[tuple[str, Any], ...]

    def attach_point(self, point: str) -> tuple[float, float, float]:
        """Return the body-frame position of the attach point ``point``."""
        return dict(self.attach)[point]

    def get(self, key: str) -> Any:
        """Return a kind-specific value (``length``, ``drag``, ``arm``, ...)."""
        return dict(self.extra)[key]

    @property
    def elastic(self) -> bool:
        """True for a cable with an axial stiffness (tension-only elastic joints)."""
        return self.kind == "cable" and "stiffness" in dict(self.extra)


@dataclass(frozen=True)
class Joint:
    """A spherical joint between ``a_body.a_point`` and ``b_body.b_point`` (attach points)."""

    a_body: str
    a_point: str
    b_body: str
    b_point: str


@dataclass(frozen=True)
class Formation:
    """A validated, frozen formation spec.

    Attributes
    ----------
    name : str
        Topology name, also the prefix of generated symbols (``two_quad_rhs``).
    source : str
        Where it came from (file path or built-in name), for error messages.
    description : str
        One line for humans.
    g : float
        Default gravitational acceleration, m/s^2.
    bodies, joints : tuple
        Bodies in file order and joints in file order.
    segments : tuple of (str, tuple of str)
        Cables split into links (:mod:`slungload.derive.segments`): each cable's name and its
        link bodies, top first; empty when every cable is one rigid rod.
    """

    name: str
    source: str
    description: str
    g: float
    bodies: tuple[Body, ...]
    joints: tuple[Joint, ...]
    segments: tuple[tuple[str, tuple[str, ...]], ...] = ()

    def body(self, name: str) -> Body:
        """Return the body called ``name``."""
        for body in self.bodies:
            if body.name == name:
                return body
        raise KeyError(name)

    @property
    def quadrotors(self) -> tuple[str, ...]:
        """Names of the quadrotors, in file order."""
        return tuple(b.name for b in self.bodies if b.kind == "quadrotor")

    def canonical(self) -> dict[str, Any]:
        """Return the canonical, JSON-ready form (all defaults filled in, no source path)."""
        return {
            "name": self.name,
            "description": self.description,
            "g": self.g,
            "body": [
                {"name": b.name, "kind": b.kind, "mass": b.mass,
                 "inertia": [list(row) for row in b.inertia],
                 **({} if b.kind == "cable" else {"attach": {k: list(v) for k, v in b.attach}}),
                 **{k: (list(v) if isinstance(v, tuple) else v) for k, v in b.extra}}
                for b in self.bodies
            ],
            "joint": [{"between": [f"{j.a_body}.{j.a_point}", f"{j.b_body}.{j.b_point}"]}
                      for j in self.joints],
            # Only when a cable is split: a formation of rigid rods keeps its bytes.
            **({"segments": {c: list(links) for c, links in self.segments}}
               if self.segments else {}),
        }

    def canonical_json(self) -> str:
        """Canonical JSON text: sorted keys, fixed separators, so its hash is stable."""
        return json.dumps(self.canonical(), sort_keys=True, indent=1)

    def spec_hash(self) -> str:
        """SHA-256 of :meth:`canonical_json`, first 16 hex digits."""
        return hashlib.sha256(self.canonical_json().encode()).hexdigest()[:16]

    def topology_key(self) -> dict[str, Any]:
        """The part of the spec that shapes the generated code (names, kinds, joints).

        Numeric values are symbolic parameters of the generated model, so changing a mass does
        not need a regeneration; changing this does.
        """
        return {
            "body": [{"name": b.name, "kind": b.kind, "attach": [k for k, _ in b.attach],
                      # Only for elastic cables: a rigid formation keeps its key and bytes.
                      **({"elastic": True} if b.elastic else {})}
                     for b in self.bodies],
            "joint": self.canonical()["joint"],
        }


# ---------------------------------------------------------------------------------------------
# Loading


def shipped_names() -> list[str]:
    """Names of the formation files shipped with the package, sorted."""
    folder = resources.files("slungload.derive.formations")
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def load_formation(name_or_path: str | Path, segments: int | None = None) -> Formation:
    """Load a formation by shipped name (``two_quad``), built-in star (``star:5``) or file path.

    Parameters
    ----------
    name_or_path : str or pathlib.Path
        Also ``<name>_k<K>`` for a shipped name or star with every cable split into K links
        (``three_quad_k4``, ``star1_k8``).
    segments : int, optional
        Split every cable into this many links (:mod:`slungload.derive.segments`), overriding
        the file's ``segments`` keys; K > 1 names the formation ``<name>_k<K>``.

    Raises
    ------
    UserError
        Naming the file, the entry and the problem when the spec is invalid.
    """
    text = str(name_or_path)
    suffixed = re.fullmatch(r"(\w+)_k(\d+)", text)
    if segments is None and suffixed and not os.path.exists(text) \
            and text not in shipped_names():
        return load_formation(suffixed[1], int(suffixed[2]))
    if segments is not None:
        base = _load(text, segments)
        if segments == 1:
            return base
        name = f"{base.name}_k{segments}"
        return replace(base, name=name,
                       source=base.source if base.source.endswith(".toml") else name)
    return _load(text, None)


def _load(text: str, segments: int | None) -> Formation:
    if re.fullmatch(r"star\d+", text):  # the generated name of star:N
        text = f"star:{text[4:]}"
    if text.startswith("star:"):
        count = text[5:]
        if not count.isdigit() or not 1 <= int(count) <= STAR_MAX:
            raise UserError(f"a star has 1 to {STAR_MAX} quadrotors, got {count!r}", text)
        return validate(star_spec(int(count)), text, segments)
    path = Path(text)
    if not path.suffix and not os.path.exists(path):
        if text not in shipped_names():
            raise UserError(
                f"no such formation; shipped ones are {', '.join(shipped_names())} "
                f"and star:1 to star:{STAR_MAX}, or give a path to a .toml file", text)
        path = Path(str(resources.files("slungload.derive.formations").joinpath(f"{text}.toml")))
        source = text
    else:
        source = str(path)
    _input_file(path, source)
    try:
        text = path.read_bytes().decode("utf-8").removeprefix(BOM)
    except UnicodeDecodeError as exc:
        raise UserError(f"not a UTF-8 text file (byte {exc.start} cannot be decoded); a "
                        "formation file is TOML text", source) from None
    except OSError as exc:
        raise UserError(f"cannot read the file: {exc.strerror}", source) from None
    return validate(_parse_toml(text, source), source, segments)


def star_spec(count: int) -> dict[str, Any]:
    """Raw spec of a star of ``count`` quadrotors, each on its own cable to one load.

    The attach points are spread evenly on a horizontal circle of ``STAR_ATTACH_RADIUS``
    (0.5 m) about the load's centre of mass, starting straight ahead (+x); a single quadrotor
    (``star:1``) hangs its load from a point that far above the centre instead.
    """
    radius = STAR_ATTACH_RADIUS
    if count == 1:
        points = {"a1": [0.0, 0.0, -radius]}
    else:
        points = {}
        for k in range(count):
            angle = 2.0 * math.pi * k / count
            # Round so that sin(pi) prints as 0, not 6e-17: the spec hash stays readable.
            points[f"a{k + 1}"] = [round(radius * math.cos(angle), 12) + 0.0,
                                   round(radius * math.sin(angle), 12) + 0.0, 0.0]
    bodies: list[dict[str, Any]] = [{"name": "load", "kind": "load", "attach": points}]
    joints = []
    for k in range(1, count + 1):
        bodies += [{"name": f"quad{k}", "kind": "quadrotor"},
                   {"name": f"cable{k}", "kind": "cable"}]
        joints += [{"between": [f"quad{k}.hook", f"cable{k}.top"]},
                   {"between": [f"cable{k}.bottom", f"load.a{k}"]}]
    return {"name": f"star{count}",
            "description": f"Star of {count} quadrotor(s) carrying a slung load",
            "body": bodies, "joint": joints}


# ---------------------------------------------------------------------------------------------
# Validation


def _body(raw: Any, index: int, source: str) -> Body:
    entry = f"body[{index}]"
    if not isinstance(raw, dict):
        raise UserError("expected a table with name, kind, ...", source, entry)
    _keys(raw, source, entry)
    if "name" not in raw:
        raise UserError("missing key 'name'", source, entry)
    name = _name(raw["name"], source, f"{entry}.name")
    entry = f"body[{index}] ({name})"
    kind = raw.get("kind")
    if not isinstance(kind, str) or kind not in KINDS:
        raise UserError(f"'kind' must be one of {', '.join(KINDS)}, got {_short(kind)}", source,
                        entry)
    unknown = sorted(set(raw) - ALLOWED[kind])
    if unknown:
        raise UserError(f"unknown key(s) {', '.join(unknown)} for a {kind}; allowed: "
                        f"{', '.join(sorted(ALLOWED[kind]))}", source, entry)
    values = {**DEFAULTS[kind], **raw}
    mass = _number(values["mass"], source, f"{entry}.mass", maximum=MAX_SIZE)
    if mass <= 0:
        raise UserError(f"mass must be positive, got {mass}", source, f"{entry}.mass")
    inertia = _inertia(values["inertia"], source, f"{entry}.inertia")
    extra: dict[str, Any] = {}
    if kind == "cable":
        length = _number(values["length"], source, f"{entry}.length", maximum=MAX_SIZE)
        if length <= 0:
            raise UserError(f"cable length must be positive, got {length}", source,
                            f"{entry}.length")
        extra["length"] = length
        attach = {"top": (0.0, 0.0, -length / 2), "bottom": (0.0, 0.0, length / 2)}
        extra.update(_elastic(values, source, entry))
    else:
        points = values.get("attach")
        if points is None:
            raise UserError("missing key 'attach' (named attach points)", source, entry)
        if not isinstance(points, dict) or not points:
            raise UserError("'attach' must be a table of name = [x, y, z]", source,
                            f"{entry}.attach")
        _keys(points, source, f"{entry}.attach")
        attach = {_name(k, source, f"{entry}.attach"): _sized(v, source, f"{entry}.attach.{k}")
                  for k, v in points.items()}
    if kind == "quadrotor":
        drag = _sized(values["drag"], source, f"{entry}.drag")
        if min(drag) < 0:
            raise UserError(f"drag coefficients must be >= 0, got {drag}", source,
                            f"{entry}.drag")
        extra["drag"] = drag
        for key in ("arm", "torque_ratio", "thrust_coefficient"):
            extra[key] = _number(values[key], source, f"{entry}.{key}", maximum=MAX_SIZE)
            if extra[key] <= 0:
                raise UserError(f"{key} must be positive, got {extra[key]}", source,
                                f"{entry}.{key}")
    if kind == "load":
        extra["radius"] = _number(values["radius"], source, f"{entry}.radius",
                                  maximum=MAX_SIZE)
        if extra["radius"] <= 0:
            raise UserError(f"radius (of the load's drag sphere) must be positive, got "
                            f"{extra['radius']}", source, f"{entry}.radius")
    return Body(name, kind, mass, inertia, tuple(sorted(attach.items())),
                tuple(sorted(extra.items())))


def _elastic(values: Mapping[str, Any], source: str, entry: str) -> dict[str, float]:
    """A cable's optional axial ``stiffness`` (N/m, > 0) and ``damping`` (N s/m, >= 0).

    A cable with a stiffness is elastic: every joint at it slides along its axis against a
    tension-only spring-damper (:mod:`slungload.derive.newton_euler`).  Damping needs a
    stiffness; a cable without either stays a rigid rod and keeps its generated bytes.
    """
    if "stiffness" not in values:
        if "damping" in values:
            raise UserError("damping needs a stiffness: add stiffness = k (N/m) to make the "
                            "cable elastic", source, f"{entry}.damping")
        return {}
    out = {"stiffness": _number(values["stiffness"], source, f"{entry}.stiffness",
                               positive=True, maximum=MAX_SPRING)}
    out["damping"] = _number(values.get("damping", 0.0), source, f"{entry}.damping",
                            nonnegative=True, maximum=MAX_SPRING)
    return out


def _sized(value: Any, source: str, entry: str) -> tuple[float, float, float]:
    """Three numbers, each within +-MAX_SIZE."""
    out = _vector(value, source, entry)
    for i, x in enumerate(out):
        if abs(x) > MAX_SIZE:
            raise UserError(f"must be within +-{MAX_SIZE:g}, got {x:g}", source,
                            f"{entry}[{i}]")
    return out


def _endpoint(value: Any, bodies: Mapping[str, Body], source: str, entry: str) -> tuple[str, str]:
    if not isinstance(value, str) or value.count(".") != 1:
        raise UserError(f"expected 'body.point', got {_short(value)}", source, entry)
    body, point = value.split(".")
    if body not in bodies:
        raise UserError(f"unknown body {body!r}; bodies are {', '.join(bodies)}", source, entry)
    names = [k for k, _ in bodies[body].attach]
    if point not in names:
        raise UserError(f"{body} has no attach point {point!r}; it has {', '.join(names)}",
                        source, entry)
    return body, point


def validate(raw: Mapping[str, Any], source: str, segments: int | None = None) -> Formation:
    """Check a raw spec (parsed TOML) and return the frozen :class:`Formation`.

    ``segments`` splits every cable into that many links, instead of the bodies' own
    ``segments`` keys (:mod:`slungload.derive.segments`).

    Raises
    ------
    UserError
        At the first problem, naming ``source``, the entry and what is wrong.
    """
    if not isinstance(raw, Mapping):
        raise UserError(f"expected a table, got {type(raw).__name__}", source)
    _keys(raw, source, None)
    unknown = sorted(set(raw) - TOP_KEYS)
    if unknown:
        raise UserError(f"unknown top-level key(s) {', '.join(unknown)}; allowed: "
                        f"{', '.join(sorted(TOP_KEYS))}", source)
    for key in ("name", "body", "joint"):
        if key not in raw:
            raise UserError(f"missing key {key!r}", source)
    name = _name(raw["name"], source, "name")
    description = _description(raw.get("description", ""), source)
    # One rule for every entry point (formation files, [params], [parameters], --set, sweeps):
    # NED, so g > 0 pulls down and a negative g would fly upward.
    g = _number(raw.get("g", G), source, "g", maximum=MAX_G)
    if g < 0:
        raise UserError(f"gravity must not be negative (NED: g > 0 pulls down), got {g:g}",
                        source, "g")
    if not isinstance(raw["body"], list) or not raw["body"]:
        raise UserError("expected a list of [[body]] tables", source, "body")
    if len(raw["body"]) > BODY_MAX:
        raise UserError(f"at most {BODY_MAX} bodies, got {len(raw['body'])}", source, "body")
    if not isinstance(raw["joint"], list):
        raise UserError("expected a list of [[joint]] tables", source, "joint")

    bodies: dict[str, Body] = {}
    for index, item in enumerate(raw["body"]):
        body = _body(item, index, source)
        if body.name in bodies:
            raise UserError(f"duplicate body name {body.name!r}", source, f"body[{index}].name")
        bodies[body.name] = body

    joints = []
    for index, item in enumerate(raw["joint"]):
        entry = f"joint[{index}]"
        if not isinstance(item, dict) or list(item) != ["between"]:
            raise UserError("a joint is a table with exactly one key, "
                            "between = ['body.point', 'body.point']", source, entry)
        ends = item["between"]
        if not isinstance(ends, list) or len(ends) != 2:
            raise UserError("'between' must list two attach points", source, entry)
        (a_body, a_point), (b_body, b_point) = (
            _endpoint(e, bodies, source, f"{entry}.between[{i}]") for i, e in enumerate(ends))
        if a_body == b_body:
            raise UserError(f"joint from body {a_body!r} to itself", source, entry)
        joints.append(Joint(a_body, a_point, b_body, b_point))

    _check_graph(list(bodies.values()), joints, source)
    formation = Formation(name, source, description, g, tuple(bodies.values()), tuple(joints),
                          _chains(raw.get("segments", {}), bodies, source))
    if segments is None:
        counts = {item["name"]: item["segments"] for item in raw["body"] if "segments" in item}
    else:
        counts = {b.name: segments for b in formation.bodies if b.kind == "cable"}
    if not counts:
        return formation
    from slungload.derive.segments import expand  # it builds on this module's types

    return expand(formation, counts)


def _chains(value: Any, bodies: Mapping[str, Body],
            source: str) -> tuple[tuple[str, tuple[str, ...]], ...]:
    """The top-level ``segments`` table: cable name to the cable bodies that are its links."""
    if not isinstance(value, Mapping):
        raise UserError("expected a table of cable = [link bodies]", source, "segments")
    out = []
    seen: dict[str, str] = {}
    for cable, links in value.items():
        entry = f"segments.{cable}"
        if not isinstance(links, list) or len(links) < 2:
            raise UserError("expected a list of at least two link bodies", source, entry)
        if cable in bodies:
            raise UserError(f"{cable!r} is a body; a chain is named after the cable it "
                            "replaces", source, entry)
        for i, link in enumerate(links):
            if not isinstance(link, str) or link not in bodies or bodies[link].kind != "cable":
                raise UserError(f"{_short(link)} is not a cable body", source, f"{entry}[{i}]")
            if link in seen:
                raise UserError(f"{link!r} is already a link of {seen[link]!r}: a cable body "
                                "is a link of one chain, once", source, f"{entry}[{i}]")
            seen[link] = str(cable)
        out.append((str(cable), tuple(links)))
    return tuple(out)


def _check_graph(bodies: list[Body], joints: list[Joint], source: str) -> None:
    """Require one load and a tree: connected, no closed loop, every quadrotor reaches the load."""
    loads = [b.name for b in bodies if b.kind == "load"]
    if len(loads) != 1:
        raise UserError(f"a formation has exactly one load, found {len(loads)}"
                        + (f" ({', '.join(loads)})" if loads else ""), source, "body")
    parent = {b.name: b.name for b in bodies}

    def find(n: str) -> str:
        while parent[n] != n:
            n = parent[n]
        return n

    for index, joint in enumerate(joints):
        ra, rb = find(joint.a_body), find(joint.b_body)
        if ra == rb:
            raise UserError(
                f"joint {joint.a_body}.{joint.a_point} - {joint.b_body}.{joint.b_point} closes "
                "a loop; closed kinematic loops are not supported (the joint graph must be a "
                "tree)", source, f"joint[{index}]")
        parent[ra] = rb
    load_root = find(loads[0])
    for body in bodies:
        if body.kind == "quadrotor" and find(body.name) != load_root:
            raise UserError(f"quadrotor {body.name!r} has no path to the load", source,
                            f"body ({body.name})")
    for body in bodies:
        if find(body.name) != load_root:
            raise UserError(f"body {body.name!r} is not connected to the rest of the formation "
                            "(the joint graph is disconnected)", source, f"body ({body.name})")
