"""Where things are in each frame of ``flight.gif``: east-north-up points and the view window.

Pure geometry of :mod:`slungload.report.animation`: every quadrotor's arm ends, every cable
body's ends and the load's ring at every output sample, the window that follows the formation,
and the ground-fixed grid scrolled through it.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from slungload.rotation import quat_to_dcm
from slungload.state import attach_vector

if TYPE_CHECKING:
    from slungload.flight import FlightResult

__all__ = ["arm_points", "frame_geometry", "grid_segments", "grid_step", "view_window"]


def _quat(cols: dict[str, np.ndarray], body: str) -> np.ndarray:
    return np.column_stack([cols[f"{body}.q{c}"] for c in "wxyz"])


def frame_geometry(result: FlightResult) -> dict[str, np.ndarray]:
    """World east-north-up points to draw at every output sample.

    Returns
    -------
    dict
        Per quadrotor ``(n, 4, 3)`` arm ends (front, back, right, left); per cable body
        ``(n, 2, 3)`` top and bottom; the load ``(n, 25, 3)`` ring and ``load_centre``
        ``(n, 3)``.

    """
    cols, L = result.columns, result.model.layout
    spec = {b["name"]: b for b in result.model.spec["body"]}
    enu = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])  # NED -> ENU

    def place(body: str, local: np.ndarray) -> np.ndarray:
        R = quat_to_dcm(_quat(cols, body))
        c = np.column_stack([cols[f"{body}.{k}"] for k in "xyz"])
        return (c[:, None, :] + np.einsum("nij,kj->nki", R, local)) @ enu.T

    geo: dict[str, np.ndarray] = {}
    for q in result.quads:
        d = q.arm
        geo[q.name] = place(q.name, np.array([[d, 0, 0], [-d, 0, 0], [0, d, 0], [0, -d, 0]]))
    for b in L.bodies:
        if L.kinds[b] == "cable":
            geo[b] = place(b, np.array([attach_vector(result.model, result.params, b, end)
                                        for end in ("top", "bottom")]))
    root = L.root
    radius = float(spec.get(root, {}).get("radius", 0.5))
    a = np.linspace(0, 2 * np.pi, 25)
    geo[root] = place(root, np.column_stack([radius * np.cos(a), radius * np.sin(a),
                                             np.zeros_like(a)]))
    geo["load_centre"] = np.column_stack([cols[f"{root}.{k}"] for k in "xyz"]) @ enu.T
    return geo


def view_window(geo: dict[str, np.ndarray], margin: float = 0.35
                ) -> tuple[np.ndarray, float]:
    """Centre ``(n, 3)`` of the window per sample and its half-size [m], the same throughout.

    The centre is the mean of everything drawn; the half-size covers the largest distance of
    any drawn point from it, on any axis, over the whole flight, plus ``margin``.
    """
    pts = np.concatenate([g if g.ndim == 3 else g[:, None, :] for g in geo.values()], axis=1)
    centre = pts.mean(axis=1)
    half = float(np.abs(pts - centre[:, None, :]).max()) + margin
    return centre, half


def arm_points(ends: np.ndarray, i: int, j: int) -> tuple[np.ndarray, np.ndarray]:
    """Two arms as one polyline with a gap: front-back, then right-left."""
    x, y = ends[:, i], ends[:, j]
    gap = np.array([np.nan])
    return (np.concatenate([x[:2], gap, x[2:]]), np.concatenate([y[:2], gap, y[2:]]))


def grid_segments(centre: float, other: float, half: float, step: float,
                   vertical: bool) -> list[np.ndarray]:
    """World-fixed grid lines (every ``step`` metres) in window coordinates."""
    first = math.ceil((centre - half) / step) * step
    ticks = np.arange(first, centre + half + 1e-9, step) - centre
    ends = np.array([-half, half])
    if vertical:
        return [np.column_stack([[x, x], ends]) for x in ticks]
    return [np.column_stack([ends, [y, y]]) for y in ticks]


def grid_step(half: float) -> float:
    """A round grid spacing giving about four to ten lines across the window."""
    for step in (0.25, 0.5, 1.0, 2.0, 5.0, 10.0):
        if 2 * half / step <= 10:
            return step
    return 20.0
