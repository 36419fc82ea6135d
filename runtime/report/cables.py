"""The cable figure of a flight: each cable's tilt above its least tension."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from slungload.derive.escape import figure_text
from slungload.report.figures import COLORS, STYLES, _figure, _savefig
from slungload.tension import COMPRESSION_N, cable_minimum

if TYPE_CHECKING:
    from slungload.flight import FlightResult


def cable_tension(result: FlightResult, path: Path) -> Path:
    """Each cable's tilt above its least tension, with compression shaded.

    The tilt is that of the line from the cable's top to its bottom; the tension is the
    smallest over the cable's link ends (:mod:`slungload.tension`). Where it falls below
    ``-COMPRESSION_N`` the cable would push: the rigid-cable model is not valid there.
    """
    cols, m = result.columns, result.model
    t = cols["t"]
    least = cable_minimum(m, cols)
    fig = _figure(8, 5.5)
    axes = fig.subplots(2, 1, sharex=True)
    pushing = np.zeros(len(t), dtype=bool)
    for i, cable in enumerate(least):
        style = {"color": COLORS[i % len(COLORS)], "ls": STYLES[i % len(STYLES)], "lw": 1.2}
        axes[0].plot(t, np.degrees(cols[f"{cable}.tilt"]), label=cable, **style)
        axes[1].plot(t, least[cable], **style)
        pushing |= least[cable] < -COMPRESSION_N
    axes[1].axhline(0.0, color="k", lw=0.6)
    if pushing.any():
        for ax in axes:
            ax.fill_between(t, 0, 1, where=pushing, transform=ax.get_xaxis_transform(),
                            color="red", alpha=0.12)
        axes[1].plot([], [], color="red", alpha=0.3, lw=6, label="compression: not a rope")
        axes[1].legend(loc="best", fontsize=8)
    axes[0].set_ylabel("cable tilt [deg]\n(top to bottom)")
    axes[1].set_ylabel("least tension [N]")
    axes[1].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[0].legend(loc="best", fontsize=8, ncol=max(1, len(least) // 2))
    fig.suptitle(f"{figure_text(result.scenario.name)}: cable tilt and tension")
    return _savefig(fig, path)
