"""``flight.gif``: the flight seen from above and from the side, cables coloured by tension.

Three panels side by side: a top view (east right, north up) and a side view (north right,
altitude up), each a fixed-size window that follows the formation (axes in metres from the
formation's centre, under a grid fixed to the ground that scrolls as the formation flies), so
the swing stays visible however far it flies; and the whole flight from above, with the window
on it. Every quadrotor is its arms with a dot per rotor, in its own colour; the load is its
ring and centre, with a faint trail of its last three seconds. Each cable (each link of a
split cable) is coloured by its least end tension on a colormap with a colorbar (zero to the
flight's 99.5th percentile, so one snatch does not darken the rest); a cable in compression
(tension below ``-COMPRESSION_N``, a rod pushing, which no rope can do) is drawn in
:data:`COMPRESSION_COLOR` and dashed.

Speed: everything that does not move (axes, ticks, labels, colorbar, legend, the overview's
paths) is drawn once, with the layout solved once; per frame the background is restored and
only the moving artists, created once and given new data, are drawn on it (blitting on the
Agg canvas). Frames go from the canvas buffer to Pillow (no PNG round trip), quantized to one
palette; lines are drawn without antialiasing, so a frame has few colours and the GIF
compresses well.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from matplotlib import colormaps
from matplotlib.cm import ScalarMappable
from matplotlib.collections import LineCollection
from matplotlib.colors import Normalize, to_rgba
from matplotlib.lines import Line2D

from slungload.derive.escape import figure_text
from slungload.files import atomic_write
from slungload.report.figures import COLORS, LOAD_COLOR, _figure
from slungload.report.geometry import (
    arm_points,
    frame_geometry,
    grid_segments,
    grid_step,
    view_window,
)
from slungload.tension import COMPRESSION_N

if TYPE_CHECKING:
    from slungload.flight import FlightResult

__all__ = ["COMPRESSION_COLOR", "TENSION_CMAP", "Scene", "animate", "frame_delay_ms",
           "frame_indices", "tension_colors"]

TENSION_CMAP = "viridis"
"""Colormap of cable tension, from zero (dark) to the flight's largest tension (yellow)."""
COMPRESSION_COLOR = "red"
"""Colour of a cable in compression; not on :data:`TENSION_CMAP`."""
TRAIL_S = 3.0
VIEWS = (("top view", (0, 1), "east [m]", "north [m]"),
         ("side view", (1, 2), "north [m]", "altitude [m]"))
"""Per panel: title, the two ENU coordinates shown (0 east, 1 north, 2 up) and axis labels."""


def frame_indices(n_samples: int, duration: float, fps: int, max_frames: int) -> np.ndarray:
    """Output samples shown as frames: evenly spread, at most one per sample.

    Parameters
    ----------
    n_samples : int
        Output samples of the flight.
    duration : float
        Simulated seconds.
    fps, max_frames : int
        Playback rate and frame budget: ``min(max_frames, duration * fps + 1)`` frames.

    Returns
    -------
    numpy.ndarray
        Increasing sample indices, first and last included.

    """
    n = int(max(2, min(max_frames, math.ceil(duration * fps) + 1, n_samples)))
    return np.unique(np.round(np.linspace(0, n_samples - 1, n)).astype(int))


def tension_colors(tension: np.ndarray, norm: Normalize, cmap: str = TENSION_CMAP
                   ) -> np.ndarray:
    """RGBA colour per tension: the colormap, or :data:`COMPRESSION_COLOR` when pushing.

    Parameters
    ----------
    tension : numpy.ndarray
        Tensions [N], any shape.
    norm : matplotlib.colors.Normalize
        Maps tension to the colormap's [0, 1].
    cmap : str
        Colormap name.

    Returns
    -------
    numpy.ndarray
        ``tension.shape + (4,)`` RGBA values in [0, 1].

    """
    tension = np.asarray(tension, float)
    rgba = colormaps[cmap](norm(tension))
    rgba[tension < -COMPRESSION_N] = to_rgba(COMPRESSION_COLOR)
    return rgba


def frame_delay_ms(fps: float) -> int:
    """Delay of one GIF frame [ms] for ``fps``: GIF stores hundredths of a second (>= 2).

    ``1000 / fps`` is rounded to a multiple of 10 ms, so the GIF plays at the rate it says
    (15 fps would silently play at 16.7); the title's speed-up uses the rounded rate.
    """
    return int(max(2, round(100 / fps)) * 10)


def animate(result: FlightResult, path: Path, *, fps: int = 20, max_frames: int = 200,
            dpi: int = 80, width: float = 11.0, height: float = 4.4) -> Path:
    """Write the flight as an animated GIF (module docstring).

    Frames are spread evenly over the flight, so a long flight plays faster than real time
    (the title says how much).

    Parameters
    ----------
    result : FlightResult
        The flight.
    path : pathlib.Path
        Output ``.gif`` file, written atomically.
    fps, max_frames, dpi : int
        Playback rate, frame budget and resolution (``width * dpi`` pixels wide).
    width, height : float
        Figure size [inch].

    Returns
    -------
    pathlib.Path
        ``path``.

    """
    import matplotlib

    with matplotlib.rc_context({"lines.antialiased": False, "patch.antialiased": False,
                                "text.antialiased": True}):
        return _animate(result, Path(path), fps, max_frames, dpi, width, height)


def _palette(frame, norm: Normalize):
    """One palette for every frame: the first frame's colours, the colormap and compression.

    Quantizing every frame to a fixed palette costs a fifth of an adaptive palette per frame,
    and the cable colours not yet on screen in the first frame are in it too.
    """
    from PIL import Image

    levels = np.linspace(norm.vmin, norm.vmax, 48)
    strip = np.vstack([tension_colors(levels, norm), [to_rgba(COMPRESSION_COLOR)]])
    strip = (np.repeat(strip[None, :, :3], 8, axis=0) * 255).astype(np.uint8)
    sheet = np.asarray(frame)
    rows = np.zeros((strip.shape[0], sheet.shape[1], 3), np.uint8) + 255
    rows[:, :strip.shape[1]] = strip
    both = Image.fromarray(np.vstack([sheet, rows]))
    return both.quantize(colors=160, method=Image.Quantize.FASTOCTREE, dither=Image.Dither.NONE)


def _overview(ax, result: FlightResult, geo: dict[str, np.ndarray]):
    """The whole flight from above, drawn once; returns the window square and the load dot."""
    for n, q in enumerate(result.quads):
        p = geo[q.name].mean(axis=1)
        ax.plot(p[:, 0], p[:, 1], color=COLORS[n % len(COLORS)], lw=1.0, alpha=0.7)
    p = geo["load_centre"]
    ax.plot(p[:, 0], p[:, 1], color=LOAD_COLOR, lw=1.2)
    ax.plot(p[0, 0], p[0, 1], color=LOAD_COLOR, marker="o", mfc="white", ms=6, ls="none")
    ax.set_title("whole flight, top view (o: start)", fontsize=10)
    ax.set_xlabel("east [m]", fontsize=10)
    ax.set_ylabel("north [m]", fontsize=10)
    ax.tick_params(labelsize=9)
    ax.set_aspect("equal", adjustable="datalim")
    ax.margins(0.15)
    ax.grid(alpha=0.3)
    window = ax.plot([], [], color="tab:red", lw=1.0, animated=True)[0]
    here = ax.plot([], [], color=LOAD_COLOR, marker="s", ms=5, ls="none", animated=True)[0]
    return window, here


class Scene:
    """The animation's figure, built once, and the frames it can draw.

    Parameters
    ----------
    result : FlightResult
        The flight.
    fps, max_frames, dpi : int
        Playback rate, frame budget and resolution.
    width, height : float
        Figure size [inch].

    Attributes
    ----------
    fig : matplotlib.figure.Figure
        On an Agg canvas; :meth:`draw` leaves frame ``k`` in its buffer.
    frames : numpy.ndarray
        Output samples shown, in order (:func:`frame_indices`).
    cables : list of matplotlib.collections.LineCollection
        The cable segments of each view, one per cable body, coloured by tension.
    norm : matplotlib.colors.Normalize
        The tension scale of the colorbar.

    """

    def __init__(self, result: FlightResult, fps: int = 20, max_frames: int = 200,
                 dpi: int = 80, width: float = 11.0, height: float = 4.4):
        cols, L = result.columns, result.model.layout
        self.result, self.t = result, cols["t"]
        duration = float(self.t[-1] - self.t[0])
        self.frames = frame_indices(len(self.t), duration, fps, max_frames)
        self.delay_ms = frame_delay_ms(fps)
        self.speed = duration / max(len(self.frames) * self.delay_ms / 1000, 1e-9)
        self.geo = geo = frame_geometry(result)
        self.centre, self.half = view_window(geo)
        self.step = grid_step(self.half)
        self.trail_n = max(1, int(round(TRAIL_S * result.scenario.output_rate)))
        self.bodies = [b for b in L.bodies if L.kinds[b] == "cable"]
        self.tension = (np.stack([np.minimum(cols[f"{b}.tension_top"],
                                             cols[f"{b}.tension_bottom"])
                                  for b in self.bodies], axis=1)
                        if self.bodies else np.zeros((len(self.t), 0)))
        # The colour scale ends at the 99.5th percentile: a short spike does not darken the rest.
        top = float(np.percentile(self.tension, 99.5)) if self.tension.size else 1.0
        self.norm = Normalize(vmin=0.0, vmax=max(top, 1e-6))
        self.fig = fig = _figure(width, height)
        fig.set_dpi(dpi)
        self.axes = fig.subplots(1, 3)
        self.panels = [self._panel(ax, view) for ax, view in zip(self.axes, VIEWS, strict=False)]
        self.cables = [p[5] for p in self.panels]
        self.window, self.here = _overview(self.axes[2], result, geo)
        bar = fig.colorbar(ScalarMappable(norm=self.norm, cmap=TENSION_CMAP),
                           ax=list(self.axes), fraction=0.035, pad=0.02, extend="max")
        bar.set_label("cable tension [N] (least end)", fontsize=9)
        bar.ax.tick_params(labelsize=8)
        fig.legend(handles=self._handles(), loc="outside lower center", ncol=6, fontsize=9,
                   frameon=False)
        fig.suptitle(f"{figure_text(result.scenario.name)} (playing {self.speed:.1f}x real time)",
                     fontsize=11)
        self.clock = fig.text(0.01, 0.985, "", fontsize=11, va="top", animated=True)
        self.square = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1], [-1, -1]]) * self.half
        fig.canvas.draw()  # the static part: axes, ticks, labels, colorbar, legend, overview
        fig.set_layout_engine("none")  # the layout is solved once, not per frame
        self.background = fig.canvas.copy_from_bbox(fig.bbox)

    def _panel(self, ax, view) -> tuple:
        title, (i, j), xlabel, ylabel = view
        ax.set_title(f"{title} (grid {self.step:g} m, fixed to the ground)", fontsize=10)
        ax.set_xlabel(f"{xlabel.split()[0]} from the formation centre [m]", fontsize=10)
        ax.set_ylabel(f"{ylabel.split()[0]} from the formation centre [m]", fontsize=10)
        ax.tick_params(labelsize=9)
        ax.set_xlim(-self.half, self.half)
        ax.set_ylim(-self.half, self.half)
        ax.set_aspect("equal", adjustable="box")
        grid = LineCollection([], colors="0.85", linewidths=0.8, animated=True)
        ax.add_collection(grid)
        arms = [ax.plot([], [], color=COLORS[n % len(COLORS)], lw=2.2, marker="o", ms=4,
                        animated=True)[0] for n, _ in enumerate(self.result.quads)]
        lines = LineCollection([], linewidths=2.4, animated=True)
        ax.add_collection(lines)
        trail = ax.plot([], [], color="0.6", lw=1.0, animated=True)[0]
        ring = ax.plot([], [], color=LOAD_COLOR, lw=1.8, animated=True)[0]
        dot = ax.plot([], [], color=LOAD_COLOR, marker="s", ms=5, ls="none", animated=True)[0]
        return ax, i, j, grid, arms, lines, trail, ring, dot

    def _handles(self) -> list[Line2D]:
        root = self.result.model.layout.root
        handles = [Line2D([], [], color=COLORS[n % len(COLORS)], lw=2.2, marker="o", ms=4,
                          label=f"{q.name} ({'leader' if n == 0 else 'follower'})")
                   for n, q in enumerate(self.result.quads)]
        return handles + [
            Line2D([], [], color=LOAD_COLOR, lw=1.8, marker="s", ms=5, label=root),
            Line2D([], [], color="0.6", lw=1.0, label=f"{root}, last {TRAIL_S:g} s"),
            Line2D([], [], color=colormaps[TENSION_CMAP](0.6), lw=2.4,
                   label="cable (colour: tension)"),
            Line2D([], [], color=COMPRESSION_COLOR, lw=2.4, ls="--",
                   label="cable in compression")]

    def draw(self, k: int) -> None:
        """Draw output sample ``k`` on the static background (the canvas buffer holds it)."""
        geo, c, half, step = self.geo, self.centre[k], self.half, self.step
        root = self.result.model.layout.root
        self.fig.canvas.restore_region(self.background)
        colors = tension_colors(self.tension[k], self.norm)
        styles = ["--" if p else "-" for p in self.tension[k] < -COMPRESSION_N]
        past = geo["load_centre"][max(0, k - self.trail_n):k + 1] - c
        for ax, i, j, grid, arms, lines, trail, ring, dot in self.panels:
            grid.set_segments(grid_segments(c[i], c[j], half, step, True)
                              + grid_segments(c[j], c[i], half, step, False))
            for q, arm in zip(self.result.quads, arms, strict=True):
                arm.set_data(*arm_points(geo[q.name][k] - c, i, j))
            lines.set_segments([(geo[b][k] - c)[:, [i, j]] for b in self.bodies])
            lines.set_color(colors)
            lines.set_linestyle(styles)
            trail.set_data(past[:, i], past[:, j])
            load = geo[root][k] - c
            ring.set_data(load[:, i], load[:, j])
            dot.set_data([geo["load_centre"][k, i] - c[i]], [geo["load_centre"][k, j] - c[j]])
            for artist in (grid, trail, lines, *arms, ring, dot):
                ax.draw_artist(artist)
        self.window.set_data(self.square[:, 0] + c[0], self.square[:, 1] + c[1])
        self.here.set_data([geo["load_centre"][k, 0]], [geo["load_centre"][k, 1]])
        self.axes[2].draw_artist(self.window)
        self.axes[2].draw_artist(self.here)
        self.clock.set_text(f"t = {self.t[k]:4.1f} s")
        self.fig.draw_artist(self.clock)

    def image(self):
        """The canvas as a Pillow RGB image."""
        from PIL import Image

        return Image.fromarray(np.asarray(self.fig.canvas.buffer_rgba())[..., :3])


def _animate(result: FlightResult, path: Path, fps: int, max_frames: int, dpi: int,
             width: float, height: float) -> Path:
    from PIL import Image

    scene = Scene(result, fps, max_frames, dpi, width, height)
    palette = None
    images = []
    for k in scene.frames:
        scene.draw(int(k))
        frame = scene.image()
        if palette is None:
            palette = _palette(frame, scene.norm)
        images.append(frame.quantize(palette=palette, dither=Image.Dither.NONE))

    def save(tmp: str) -> None:
        images[0].save(tmp, format="GIF", save_all=True, append_images=images[1:],
                       duration=scene.delay_ms, loop=0)

    return atomic_write(path, save)
