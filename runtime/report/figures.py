"""Figures of a flight (like the paper's Figures 3-16), drawn with Agg.

Figures use matplotlib's object-oriented API on an Agg canvas (no pyplot, no global state, no
display needed). Three-dimensional views are drawn east-north-up (x = east, y = north,
z = altitude = -z_NED) so that they read like a map with height. The animation is
:mod:`slungload.report.animation`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.ticker import MaxNLocator

from slungload.derive.escape import figure_text
from slungload.files import atomic_write
from slungload.tension import cable_chains

if TYPE_CHECKING:
    from slungload.flight import Comparison, FlightResult

COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown",
          "tab:pink", "tab:olive")
LOAD_COLOR = "black"
STYLES = ("-", "--", ":", "-.")


def _figure(width: float, height: float, layout: str | None = "constrained") -> Figure:
    fig = Figure(figsize=(width, height), layout=layout)
    FigureCanvasAgg(fig)
    return fig


def _fixed(width: float, height: float, *, left: float = 0.95, right: float = 0.2,
           bottom: float = 0.55, top: float = 0.5, hspace: float = 0.12,
           wspace: float = 0.2) -> Figure:
    """A figure with fixed margins in inches (no layout engine).

    Solving a constrained layout measures every tick label, twice, on every save: about 40 %
    of the time of a figure here. The time-series figures have predictable labels, so their
    margins are fixed instead; call ``fig.subplots`` (or ``add_gridspec``) on it as usual.
    """
    fig = _figure(width, height, layout=None)
    fig.subplots_adjust(left=left / width, right=1 - right / width, bottom=bottom / height,
                        top=1 - top / height, hspace=hspace, wspace=wspace)
    return fig


def _atomic_save(path: Path, save: Callable[[str], None]) -> Path:
    """Write through a temporary file in the same folder, then rename (one writer for all)."""
    return atomic_write(path, save)


def _savefig(fig: Figure, path: Path, dpi: int = 110) -> Path:
    # zlib level 3: a fifth faster than the default 6, files about 10 % larger.
    return _atomic_save(path, lambda tmp: fig.savefig(tmp, dpi=dpi,
                                                      pil_kwargs={"compress_level": 3}))


def _enu(cols: dict[str, np.ndarray], body: str) -> np.ndarray:
    """``(n, 3)`` east, north, up positions of a body's centre of mass."""
    return np.column_stack([cols[f"{body}.y"], cols[f"{body}.x"], -cols[f"{body}.z"]])


# ---------------------------------------------------------------------------------------------
# Figures


def leader_velocity(result: FlightResult, path: Path) -> Path:
    """Leader velocities and heading against their references (paper Figures 3 and 9)."""
    cols, q = result.columns, result.leader
    t = cols["t"]
    fig = _fixed(8, 7)
    axes = fig.subplots(4, 1, sharex=True)
    for ax, k, label in zip(axes[:3], ("vx", "vy", "vz"),
                            ("v_x north [m/s]", "v_y east [m/s]", "v_z down [m/s]"), strict=True):
        ax.plot(t, cols[f"{q}.ref_{k}"], "k--", lw=1.2, label="reference")
        ax.plot(t, cols[f"{q}.{k}"], color=COLORS[0], lw=1.4, label=f"{q} (leader)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[3].plot(t, np.degrees(np.unwrap(cols[f"{q}.ref_psi"])), "k--", lw=1.2,
                 label="reference")
    axes[3].plot(t, np.degrees(np.unwrap(cols[f"{q}.psi"])), color=COLORS[0], lw=1.4,
                 label=f"{q} (leader)")
    axes[3].set_ylabel("heading psi [deg]")
    axes[3].set_xlabel("time [s]")
    axes[3].grid(alpha=0.3)
    axes[0].legend(loc="best", fontsize=8)
    fig.suptitle(f"{figure_text(result.scenario.name)}: leader velocity and heading tracking")
    return _savefig(fig, path)


def _roles(result: FlightResult) -> list[tuple[str, str]]:
    """``(name, legend label)`` of every quadrotor, leader first, then the load."""
    out = [(q.name, f"{q.name} ({'leader' if i == 0 else 'follower'})")
           for i, q in enumerate(result.quads)]
    root = result.model.layout.root
    return out + [(root, root if root == "load" else f"{root} (load)")]


def paths_3d(result: FlightResult, path: Path) -> Path:
    """Write :func:`paths_figure` to ``path`` (paper Figures 4 and 10)."""
    return _savefig(paths_figure(result), path)


def paths_figure(result: FlightResult) -> Figure:
    """Paths of the quadrotors and the load: 3-D, top and side views.

    Each view has its own scale per axis, so a climb of a few metres over a flight of tens of
    metres shows; the top view alone keeps east and north at one scale (the turn's true shape).
    Hollow circles mark the starts, filled ones the ends.
    """
    cols = result.columns
    fig = _fixed(13, 5.2, left=0.3, right=0.15, bottom=1.0, top=0.7, wspace=0.25)
    grid = fig.add_gridspec(1, 3, width_ratios=(1.3, 1, 1))
    ax3 = fig.add_subplot(grid[0], projection="3d")
    top = fig.add_subplot(grid[1])
    side = fig.add_subplot(grid[2])
    for i, (b, label) in enumerate(_roles(result)):
        last = i == len(result.quads)
        color = LOAD_COLOR if last else COLORS[i % len(COLORS)]
        style = {"color": color, "lw": 1.7 if last else 1.3, "ls": "-" if last else
                 STYLES[i % len(STYLES)]}
        p = _enu(cols, b)
        ax3.plot(*p.T, label=label, **style)
        top.plot(p[:, 0], p[:, 1], **style)
        side.plot(p[:, 1], p[:, 2], **style)
        for ax, (x, y) in ((top, (0, 1)), (side, (1, 2))):
            ax.plot(p[0, x], p[0, y], marker="o", ms=7, mfc="white", mec=color, ls="none")
            ax.plot(p[-1, x], p[-1, y], marker="o", ms=6, color=color, ls="none")
        ax3.plot(*p[0], marker="o", ms=6, mfc="white", mec=color, ls="none")
        ax3.plot(*p[-1], marker="o", ms=5, color=color, ls="none")
    ax3.set_xlabel("east [m]")
    ax3.set_ylabel("north [m]")
    ax3.set_zlabel("altitude [m]")
    ax3.set_title("3-D (scale per axis)")
    ax3.view_init(elev=22, azim=-25)
    ax3.set_box_aspect(None, zoom=0.95)
    for axis in (ax3.xaxis, ax3.yaxis, ax3.zaxis):
        axis.set_major_locator(MaxNLocator(5))
    top.set_aspect("equal", adjustable="datalim")
    top.set_xlabel("east [m]")
    top.set_ylabel("north [m]")
    top.set_title("top view (equal scales)")
    side.set_xlabel("north [m]")
    side.set_ylabel("altitude [m]")
    side.set_title("side view, from the west")
    for ax in (top, side):
        ax.grid(alpha=0.3)
    handles, labels = ax3.get_legend_handles_labels()
    handles += [Line2D([], [], marker="o", ms=7, mfc="white", mec="k", ls="none"),
                Line2D([], [], marker="o", ms=6, color="k", ls="none")]
    labels += ["start", "end"]
    fig.legend(handles, labels, loc="lower center", bbox_to_anchor=(0.5, 0.0),
               ncol=len(labels), fontsize=9)
    fig.suptitle(f"{figure_text(result.scenario.name)}: quadrotor and load paths")
    return fig


def formation_errors(result: FlightResult, path: Path) -> Path:
    """Write :func:`formation_figure` to ``path`` (paper Figures 5, 11 and 12)."""
    return _savefig(formation_figure(result), path)


def formation_figure(result: FlightResult) -> Figure:
    """Formation errors of every follower against time.

    Each follower has its colour (that of the animation and the paths) and its line style, so
    followers whose errors coincide (symmetric formations) still tell apart.
    """
    cols = result.columns
    t = cols["t"]
    fig = _fixed(8, 7.4, bottom=1.05)
    axes = fig.subplots(4, 1, sharex=True)
    labels = ("dx north [m]", "dy east [m]", "dz down [m]", "dpsi [deg]")
    for i, q in enumerate(result.followers):
        style = {"color": COLORS[(i + 1) % len(COLORS)], "ls": STYLES[i % len(STYLES)],
                 "lw": 2.6 if i == 0 else 1.4}  # the first one wide, underneath
        for ax, k in zip(axes, ("dx", "dy", "dz", "dpsi"), strict=True):
            v = cols[f"{q}.{k}"]
            ax.plot(t, np.degrees(v) if k == "dpsi" else v, label=q if k == "dx" else None,
                    **style)
    for ax, label in zip(axes, labels, strict=True):
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        ax.axhline(0.0, color="k", lw=0.6)
    axes[-1].set_xlabel("time [s]")
    if result.followers:
        fig.legend(loc="lower center", bbox_to_anchor=(0.5, 0.0), ncol=len(result.followers),
                   fontsize=9, title="follower (colour and line style)", title_fontsize=9)
    fig.suptitle(figure_text(result.scenario.name)
                 + ": formation error (leader + offset - follower, eq. 29)")
    return fig


def load_angles(result: FlightResult, path: Path) -> Path:
    """Swing, rock and heading of the load, and the cable tilts (paper Figures 6 and 13)."""
    cols, L = result.columns, result.model.layout
    t = cols["t"]
    fig = _fixed(8, 6.5)
    axes = fig.subplots(4, 1, sharex=True)
    for ax, k, label in zip(axes[:3], ("swing", "rock", "heading"),
                            ("swing theta [deg]", "rock phi [deg]", "heading psi [deg]"),
                            strict=True):
        v = cols[f"{L.root}.{k}"]
        ax.plot(t, np.degrees(np.unwrap(v) if k == "heading" else v), color=LOAD_COLOR, lw=1.3)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    cables = list(cable_chains(result.model))
    for i, b in enumerate(cables):
        axes[3].plot(t, np.degrees(cols[f"{b}.tilt"]), color=COLORS[i % len(COLORS)], lw=1.2,
                     ls=STYLES[i % len(STYLES)], label=b)
    axes[3].set_ylabel("cable tilt [deg]")
    axes[3].set_xlabel("time [s]")
    axes[3].grid(alpha=0.3)
    axes[3].legend(loc="best", fontsize=8, ncol=max(1, len(cables) // 2))
    fig.suptitle(figure_text(result.scenario.name)
                 + ": load attitude (ZYX Euler angles) and cable tilt")
    return _savefig(fig, path)


def commanded_differs(result: FlightResult, quad: str, tol_rpm: float = 1.0) -> bool:
    """Whether the commanded rotor speeds of ``quad`` leave the delivered ones anywhere.

    They differ where the rotors saturate (and, with motor dynamics, while the rotors lag).
    """
    cols = result.columns
    if f"{quad}.rpm_cmd1" not in cols:
        return False
    return any(np.abs(cols[f"{quad}.rpm_cmd{j}"] - cols[f"{quad}.rpm{j}"]).max() > tol_rpm
               for j in range(1, 5))


def rotor_speeds(result: FlightResult, quad: str, path: Path) -> Path:
    """Write :func:`rotor_figure` to ``path`` (paper Figures 7, 8 and 14-16)."""
    return _savefig(rotor_figure(result, quad), path)


def rotor_figure(result: FlightResult, quad: str) -> Figure:
    """Rotor speeds of one quadrotor, one panel per rotor, with the limits.

    Where the controller asks for more (or less) than the rotors can give, the commanded speed
    is drawn (wide, grey, underneath) beside the delivered one and the saturated steps are
    shaded.
    """
    cols, s = result.columns, result.scenario
    setup = next(q for q in result.quads if q.name == quad)
    t = cols["t"]
    both = commanded_differs(result, quad)
    fig = _fixed(9, 5.8, bottom=1.05, hspace=0.22, wspace=0.06)
    axes = fig.subplots(2, 2, sharex=True, sharey=True).ravel()
    sat = cols[f"{quad}.saturated"] > 0
    hover = math.sqrt(setup.trim / 4 / setup.k_f)
    for j, ax in enumerate(axes):
        ax.plot(t, cols[f"{quad}.rpm{j + 1}"], color=COLORS[j], lw=1.2, zorder=3,
                label="delivered (colour per rotor)" if j == 0 else None)
        if both:  # underneath: it shows only where it leaves the delivered speed
            ax.plot(t, cols[f"{quad}.rpm_cmd{j + 1}"], color="0.6", lw=2.8, zorder=2,
                    label="commanded (before saturation)" if j == 0 else None)
        ax.axhline(s.rotors.max_rpm, color="red", ls="--", lw=1.0,
                   label="rotor speed limit" if j == 0 else None)
        if s.rotors.min_rpm > 0:
            ax.axhline(s.rotors.min_rpm, color="red", ls="--", lw=1.0)
        ax.axhline(hover, color="gray", ls=":", lw=1.0, label="hover (trim)" if j == 0 else None)
        if sat.any():
            ax.fill_between(t, 0, 1, where=sat, transform=ax.get_xaxis_transform(),
                            color="red", alpha=0.12,
                            label="any rotor saturated" if j == 0 else None)
        ax.set_title(f"rotor {j + 1}", fontsize=10)
        ax.grid(alpha=0.3)
    for ax in axes[2:]:
        ax.set_xlabel("time [s]")
    for ax in axes[::2]:
        ax.set_ylabel("rotor speed [rpm]")
    role = "leader" if quad == result.leader else "follower"
    fig.legend(loc="lower center", bbox_to_anchor=(0.5, 0.0), ncol=3, fontsize=9)
    fig.suptitle(f"{figure_text(s.name)}: rotor speeds of {quad} ({role})")
    return fig


CONTROLLER_LABELS = {"lqt": "LQT + guidance", "lqr": "full-formation LQR"}


def comparison(comp: Comparison, path: Path) -> Path:
    """Cable tilt and formation errors against time, one colour per controller.

    Parameters
    ----------
    comp : Comparison
        From :func:`slungload.flight.fly_comparison` (every run in the leader frame).
    path : pathlib.Path
        PNG file to write.

    Returns
    -------
    pathlib.Path
        ``path``.

    """
    runs = list(comp.runs.items())
    first = runs[0][1]
    cables = list(cable_chains(first.model))
    followers = first.followers
    fig = _fixed(8, 8 if followers else 3.2, left=1.05, bottom=0.55 if followers else 0.6)
    axes = np.atleast_1d(fig.subplots(4 if followers else 1, 1, sharex=True))
    for i, (name, r) in enumerate(runs):
        cols, color = r.columns, COLORS[i % len(COLORS)]
        label = CONTROLLER_LABELS.get(name, name)
        tilt = np.max([cols[f"{b}.tilt"] for b in cables], axis=0)
        axes[0].plot(cols["t"], np.degrees(tilt), color=color, lw=1.3, label=label)
        for j, f in enumerate(followers):
            for ax, k in zip(axes[1:], ("dx", "dy", "dz"), strict=True):
                ax.plot(cols["t"], cols[f"{f}.{k}"], color=color, ls=STYLES[j % len(STYLES)],
                        lw=1.2, label=f"{label}, {f}" if k == "dx" else None)
    axes[0].set_ylabel("largest cable\ntilt [deg]")
    for ax, label in zip(axes[1:], ("dx north [m]", "dy east [m]", "dz down [m]"),
                         strict=False):
        ax.set_ylabel(label)
        ax.axhline(0.0, color="k", lw=0.6)
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[0].legend(loc="best", fontsize=8)
    if followers:
        axes[1].legend(loc="best", fontsize=7, ncol=max(1, len(followers)))
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(figure_text(first.scenario.name)
                 + ": controllers compared (offsets in the leader frame)")
    return _savefig(fig, path)


def figures(result: FlightResult, out_dir: Path) -> list[str]:
    """Draw every PNG figure into ``out_dir``; returns the file names in report order."""
    from slungload.report.cables import cable_tension  # it draws with this module's helpers

    out_dir = Path(out_dir)
    made = [
        leader_velocity(result, out_dir / "leader_velocity.png"),
        paths_3d(result, out_dir / "paths_3d.png"),
    ]
    if result.followers:
        made.append(formation_errors(result, out_dir / "formation_errors.png"))
    made.append(load_angles(result, out_dir / "load_angles.png"))
    made.append(cable_tension(result, out_dir / "cable_tension.png"))  # report/cables.py
    for q in result.quads:
        made.append(rotor_speeds(result, q.name, out_dir / f"rotor_speeds_{q.name}.png"))
    return [p.name for p in made]
