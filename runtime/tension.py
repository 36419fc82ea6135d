"""Cable tension along a run, and where the rigid-cable model stops standing in for a rope.

Every cable body is a rigid rod, and a rod can push; a rope cannot. The axial force at each
end of every cable body follows from the joint forces the model computes
(:meth:`~slungload.model.Model.joint_forces`: the world force on each joint's child body)
projected on the body's z axis, which runs down the cable from ``top`` to ``bottom``:

- the force ``f`` *on the cable* at a joint is the joint force when the cable is the child,
  minus it when the cable is the parent;
- tension at the bottom is ``f . z`` (the load pulls the cable down), at the top ``-f . z``
  (the quadrotor pulls it up). Positive tension: the rope pulls.

A cable split into links (:mod:`slungload.derive.segments`) is a *chain*; its tension is that
of every link end, and its tilt is that of the line from its top to its bottom.

The compression threshold :data:`COMPRESSION_N` is 1e-3 N: 1 % of the weight of the default
0.01 kg cable, the smallest force that matters physically here, and nine orders of magnitude
above the numerical noise of the joint forces (about 1e-12 N: one linear solve in double
precision on forces of order 1 N). Below ``-COMPRESSION_N`` the cable would be pushing.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from slungload.elastic import axial_forces
from slungload.model import Model
from slungload.rotation import quat_to_dcm
from slungload.state import attach_vectors, batch_kinematics

COMPRESSION_N = 1e-3
"""Tension below ``-COMPRESSION_N`` [N] counts as compression (module docstring)."""


def cable_chains(model: Model) -> dict[str, list[str]]:
    """Every cable of a model and its bodies, top first (a rigid cable is its own one body).

    Parameters
    ----------
    model : Model
        Any generated model; split cables are read from its spec's ``segments`` table.

    Returns
    -------
    dict
        Cable name to the names of its link bodies, in layout body order of the first link.
    """
    L = model.layout
    split = {c: list(links) for c, links in model.spec.get("segments", {}).items()}
    owner = {link: c for c, links in split.items() for link in links}
    chains: dict[str, list[str]] = {}
    for b in L.bodies:
        if L.kinds[b] == "cable":
            cable = owner.get(b, b)
            chains.setdefault(cable, split.get(cable, [b]))
    return chains


def _children(model: Model) -> list[str]:
    """The child body of every joint (the one farther from the root), joints in file order."""
    L = model.layout
    ends = [(a.split(".")[0], b.split(".")[0]) for a, b in L.joints]
    depth = {L.root: 0}
    while len(depth) < len(L.bodies):
        grown = False
        for a, b in ends:
            for u, v in ((a, b), (b, a)):
                if u in depth and v not in depth:
                    depth[v], grown = depth[u] + 1, True
        if not grown:  # pragma: no cover - a generated model is always a tree
            raise ValueError(f"{model.name}: the joints do not connect every body to the root")
    return [b if depth[b] > depth[a] else a for a, b in ends]


@dataclass(frozen=True)
class CableEnd:
    """One end of one cable body: which joint, and the sign that turns its force into tension."""

    body: str
    end: str
    joint: int
    sign: float


def cable_ends(model: Model) -> list[CableEnd]:
    """Both ends of every cable body, in layout body order (top, then bottom)."""
    L = model.layout
    child = _children(model)
    ends = []
    for b in L.bodies:
        if L.kinds[b] != "cable":
            continue
        for end, axial in (("top", -1.0), ("bottom", 1.0)):
            j = next(i for i, pair in enumerate(L.joints) if f"{b}.{end}" in pair)
            ends.append(CableEnd(b, end, j, axial * (1.0 if child[j] == b else -1.0)))
    return ends


def tensions(model: Model, states: np.ndarray, inputs: np.ndarray,
             params: np.ndarray) -> dict[str, np.ndarray]:
    """Tension at both ends of every cable body over a trajectory.

    Parameters
    ----------
    model : Model
        The plant.
    states, inputs : numpy.ndarray
        ``(n, nx)`` states and ``(n, nu)`` the inputs applied from each state on.
    params : numpy.ndarray
        Parameter vector.

    Returns
    -------
    dict
        ``"<body>.tension_top"`` and ``"<body>.tension_bottom"`` to ``(n,)`` arrays [N],
        positive when the cable pulls; at an elastic joint, the spring's pull along its
        slider axis.
    """
    L = model.layout
    states = np.atleast_2d(np.asarray(states, dtype=float))
    inputs = np.atleast_2d(np.asarray(inputs, dtype=float))
    forces = np.array([model.joint_forces(x, u, params) for x, u in zip(states, inputs,
                                                                         strict=True)])
    out = {}
    # An elastic joint carries the rope's tension in its spring, along the slider's axis: that
    # pull (the spring tension, >= 0) is the tension at both cable ends that meet there.  The
    # rest of its force is the lateral constraint between links, not tension.
    pulls = axial_forces(model, states, forces) if L.sliders else None
    sliders = {s.joint: i for i, s in enumerate(L.sliders)}
    for e in cable_ends(model):
        if e.joint in sliders:
            out[f"{e.body}.tension_{e.end}"] = pulls[:, sliders[e.joint]]
            continue
        q = L.quaternion_slots[L.bodies.index(e.body)]
        axis = quat_to_dcm(states[:, q:q + 4])[:, :, 2]  # body z (down the cable) in world
        out[f"{e.body}.tension_{e.end}"] = e.sign * np.einsum("ni,ni->n", forces[:, e.joint],
                                                              axis)
    return out


def trajectory_columns(model: Model, states: np.ndarray, inputs: np.ndarray,
                       params: np.ndarray) -> dict[str, np.ndarray]:
    """The ``trajectory.csv`` columns of this module for any run.

    ``<body>.tension_top`` and ``.tension_bottom`` of every cable body [N]; for a cable split
    into links also ``<cable>.tilt`` [rad] and ``<cable>.span`` (:func:`chain_geometry`). A rigid
    cable's tilt is its body's, which the caller writes.
    """
    cols = tensions(model, states, inputs, params)
    chains = chain_geometry(model, states, params)
    for cable, links in cable_chains(model).items():
        if links != [cable]:
            cols[f"{cable}.tilt"] = chains[cable]["tilt"]
            cols[f"{cable}.span"] = chains[cable]["span"]
    return cols


def chain_geometry(model: Model, states: np.ndarray,
                   params: np.ndarray) -> dict[str, dict[str, np.ndarray]]:
    """Tilt and span of every cable: the line from its top attach point to its bottom one.

    Returns
    -------
    dict
        Cable name to ``tilt`` (angle of that line from the world's down axis, rad) and
        ``span`` (its length over the cable's length: 1 when straight, less when folded;
        an elastic cable's stretch makes it more than 1).
    """
    L = model.layout
    states = np.atleast_2d(np.asarray(states, dtype=float))
    pos, _ = batch_kinematics(model, states, params)
    names = L.param_names

    def point(body: str, end: str) -> np.ndarray:
        k = L.bodies.index(body)
        q = L.quaternion_slots[k]
        r = attach_vectors(model, params, states, body, end)  # elastic: stretch included
        return pos[:, k] + np.einsum("tij,tj->ti", quat_to_dcm(states[:, q:q + 4]), r)

    out = {}
    for cable, links in cable_chains(model).items():
        line = point(links[-1], "bottom") - point(links[0], "top")
        length = sum(params[names.index(f"{b}.length")] for b in links)
        norm = np.linalg.norm(line, axis=1)
        out[cable] = {"tilt": np.arccos(np.clip(line[:, 2] / norm, -1.0, 1.0)),
                      "span": norm / length}
    return out


def cable_minimum(model: Model, columns: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Per cable, the smallest tension over all its link ends at every sample [N]."""
    return {c: np.min([columns[f"{b}.tension_{e}"] for b in links for e in ("top", "bottom")],
                      axis=0)
            for c, links in cable_chains(model).items()}


def intervals(times: np.ndarray, flags: np.ndarray) -> list[tuple[float, float]]:
    """Closed time intervals ``[first, last]`` of consecutive samples where ``flags`` holds."""
    flags = np.asarray(flags, dtype=bool)
    edges = np.flatnonzero(np.diff(np.concatenate(([0], flags.astype(int), [0]))))
    return [(float(times[a]), float(times[b - 1])) for a, b in zip(edges[::2], edges[1::2],
                                                                  strict=True)]


def tension_summary(model: Model, times: np.ndarray, columns: dict[str, np.ndarray],
                    threshold: float = COMPRESSION_N) -> dict[str, Any]:
    """``summary.json`` entries: minimum tension per cable and the compression intervals.

    Returns
    -------
    dict
        ``min_tension_N`` (per cable: ``value`` [N], ``t_s``, ``where``: the link end),
        ``compression`` (per cable in compression: its intervals ``[t0, t1]`` [s], the
        longest one's length ``longest_s`` and the least tension),
        ``compression_threshold_N`` and ``rigid_cable_valid`` (no compression).
    """
    least, compressed = {}, {}
    for cable, links in cable_chains(model).items():
        keys = [f"{b}.tension_{e}" for b in links for e in ("top", "bottom")]
        values = np.array([columns[k] for k in keys])
        i, k = np.unravel_index(np.argmin(values), values.shape)
        least[cable] = {"value": float(values[i, k]), "t_s": float(times[k]),
                        "where": keys[i].replace(".tension_", ".")}
        spans = intervals(times, values.min(axis=0) < -threshold)
        if spans:
            # A sustained push (a rod standing in for a rope) lasts; a snatch spike in a
            # chain of links is one or a few samples: the longest interval tells them apart.
            compressed[cable] = {"intervals_s": [list(s) for s in spans],
                                 "longest_s": max(b - a for a, b in spans),
                                 "min_tension_N": float(values[i, k])}
    return {"min_tension_N": least, "compression": compressed,
            "compression_threshold_N": threshold, "rigid_cable_valid": not compressed}


def compression_lines(summary: dict[str, Any]) -> list[str]:
    """One line per compressed cable, for the terminal and the report (empty when none)."""
    lines = []
    for cable, c in summary.get("compression", {}).items():
        spans = ", ".join(f"{a:.2f}-{b:.2f} s" for a, b in c["intervals_s"])
        lines.append(f"{cable} is in compression ({spans}; longest {c['longest_s']:.2f} s, "
                     f"down to {c['min_tension_N']:.3g} N, threshold "
                     f"-{summary['compression_threshold_N']:g} N): the rigid-cable model is "
                     "not valid there")
    return lines


def first_compression(times: np.ndarray, minimum: dict[str, np.ndarray],
                      threshold: float = COMPRESSION_N) -> int | None:
    """Index of the first sample where any cable is in compression, or None."""
    hit = np.zeros(len(times), dtype=bool)
    for values in minimum.values():
        hit |= values < -threshold
    return int(np.argmax(hit)) if hit.any() else None


def flight_inputs(model: Model, columns: dict[str, np.ndarray],
                  arms: Sequence[tuple[str, float]]) -> np.ndarray:
    """Applied model inputs at the output samples from a flight's ``U1 .. U4`` columns.

    Parameters
    ----------
    model : Model
        The plant.
    columns : dict
        With ``<q>.U1 .. .U4`` (after saturation) for every quadrotor.
    arms : sequence of (str, float)
        Quadrotor name and lever arm ``d``: ``tx = d U2``, ``ty = d U3`` (eq. 14).
    """
    L = model.layout
    n = len(columns["t"])
    u = np.zeros((n, L.nu))
    for q, d in arms:
        u[:, L.input_index(f"{q}.thrust")] = columns[f"{q}.U1"]
        u[:, L.input_index(f"{q}.tx")] = d * columns[f"{q}.U2"]
        u[:, L.input_index(f"{q}.ty")] = d * columns[f"{q}.U3"]
        u[:, L.input_index(f"{q}.tz")] = columns[f"{q}.U4"]
    return u
