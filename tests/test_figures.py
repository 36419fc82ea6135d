"""Figures, the animation and the report lines they feed, on short flights.

Each property is one a reader relies on: the GIF is large enough to read and has enough frames,
every body is named in the legends, a pushing cable is drawn in its own colour, a saturated
run shows what was asked next to what was delivered, followers can be told apart and the
report's definitions describe the formation flown.
"""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest
from conftest import model
from matplotlib import colormaps
from matplotlib.colors import Normalize, to_rgba

from slungload.flight import simulate
from slungload.report import figures
from slungload.report.animation import (
    COMPRESSION_COLOR,
    TENSION_CMAP,
    Scene,
    animate,
    frame_delay_ms,
    frame_indices,
    tension_colors,
)
from slungload.report.definitions import definitions
from slungload.report.markdown import render
from slungload.scenarios.flight import SCENARIO_DIR, load_scenario

pytestmark = pytest.mark.needs_cc


def short(name: str, duration: float, tmp_path_factory) -> object:
    """A built-in flight cut to ``duration`` seconds (a user's copy of the file)."""
    text = (SCENARIO_DIR / f"{name}.toml").read_text()
    text, n = re.subn(r"(?m)^duration = [0-9.]+", f"duration = {duration}", text)
    assert n == 1
    path = tmp_path_factory.mktemp("flights") / f"{name}.toml"
    path.write_text(text)
    s = load_scenario(str(path))
    return simulate(s, model=model(s.topology, "c"), progress=False)


@pytest.fixture(scope="module")
def two(tmp_path_factory):
    return short("paper-two-quad", 3.0, tmp_path_factory)


@pytest.fixture(scope="module")
def three(tmp_path_factory):
    return short("paper-three-quad", 3.0, tmp_path_factory)


@pytest.fixture(scope="module")
def aggressive(tmp_path_factory):
    # Its first step, at t = 1 s, saturates the leader's rotors.
    return short("aggressive-two-quad", 2.0, tmp_path_factory)


def legend_texts(fig) -> list[str]:
    return [t.get_text() for lg in fig.legends for t in lg.get_texts()]


def test_gif_is_wide_with_many_frames_and_written_atomically(two, tmp_path):
    from PIL import Image

    path = animate(two, tmp_path / "flight.gif")
    t = two.columns["t"]
    expected = len(frame_indices(len(t), float(t[-1] - t[0]), 20, 200))
    with Image.open(path) as gif:
        assert gif.width >= 640
        # Pillow merges identical frames (the hover before the first step) into longer ones,
        # so the playing time, not the count, is what every frame adds up to.
        assert gif.n_frames > 30
        played = 0
        for n in range(gif.n_frames):
            gif.seek(n)
            played += gif.info["duration"]
        gif.seek(gif.n_frames // 2)
        middle = np.asarray(gif.convert("RGB"))
    assert expected > 50 and played == expected * frame_delay_ms(20)  # 3 s at 20 frames/s
    assert len(np.unique(middle.reshape(-1, 3), axis=0)) > 8  # a drawing, not a blank frame
    assert [p.name for p in tmp_path.iterdir()] == ["flight.gif"]  # no temporary file left


def test_frames_spread_over_the_whole_flight_at_a_rate_gif_can_store():
    idx = frame_indices(1501, 30.0, 20, 200)
    assert idx[0] == 0 and idx[-1] == 1500 and len(idx) == 200
    assert np.all(np.diff(idx) > 0)
    assert len(frame_indices(11, 30.0, 20, 200)) == 11  # never more frames than samples
    for fps in (7, 15, 20, 33):
        delay = frame_delay_ms(fps)
        assert delay % 10 == 0 and abs(delay - 1000 / fps) <= 5
    assert frame_delay_ms(100) == 20  # the shortest delay viewers honour


@pytest.mark.parametrize("flight", ["two", "three"])
def test_animation_legend_names_every_quadrotor_and_the_load(flight, request):
    r = request.getfixturevalue(flight)
    scene = Scene(r, max_frames=4)
    texts = " ".join(legend_texts(scene.fig))
    for q in r.quads:
        assert q.name in texts
    assert r.model.layout.root in texts
    assert "compression" in texts


def test_compression_colour_is_off_the_tension_colormap():
    norm = Normalize(0.0, 2.0)
    rgba = tension_colors(np.array([-0.5, -2e-3, -1e-4, 0.0, 1.0, 5.0]), norm)
    red = np.array(to_rgba(COMPRESSION_COLOR))
    assert np.allclose(rgba[0], red) and np.allclose(rgba[1], red)
    # Noise-level negatives (above -COMPRESSION_N) and every pull stay on the colormap.
    assert not np.any(np.all(np.isclose(rgba[2:], red), axis=1))
    cmap = colormaps[TENSION_CMAP](np.linspace(0, 1, 256))
    assert np.linalg.norm(cmap[:, :3] - red[:3], axis=1).min() > 0.3  # never mistaken


def test_a_pushing_cable_is_drawn_in_the_compression_colour_and_dashed(two):
    k = len(two.columns["t"]) // 2
    cols = dict(two.columns)
    cols["cable1.tension_bottom"] = cols["cable1.tension_bottom"].copy()
    cols["cable1.tension_bottom"][k] = -0.2
    scene = Scene(dataclasses.replace(two, columns=cols), max_frames=4)
    scene.draw(k)
    red = np.array(to_rgba(COMPRESSION_COLOR))
    i1, i2 = scene.bodies.index("cable1"), scene.bodies.index("cable2")
    for lines in scene.cables:  # the top and the side view
        colors, styles = lines.get_colors(), lines.get_linestyles()
        assert np.allclose(colors[i1], red) and not np.allclose(colors[i2], red)
        assert styles[i1][1] is not None and styles[i2][1] is None  # dashed / solid


def test_paths_figure_has_views_with_a_visible_climb_and_a_complete_legend(two):
    fig = figures.paths_figure(two)
    texts = legend_texts(fig)
    for q in two.quads:
        assert any(t.startswith(q.name) for t in texts)
    assert any(t.startswith(two.model.layout.root) for t in texts)
    assert "start" in texts and "end" in texts
    side = next(ax for ax in fig.axes if ax.get_ylabel() == "altitude [m]"
                and ax.name == "rectilinear")
    up = np.concatenate([-two.columns[f"{b}.z"] for b in ["load", *[q.name for q in two.quads]]])
    lo, hi = side.get_ylim()
    # The side view is scaled to the altitudes flown, not to a box as large as the path.
    assert hi - lo < 1.5 * (up.max() - up.min())


def _outside_every_axes(fig) -> bool:
    fig.canvas.draw()
    boxes = [ax.get_window_extent() for ax in fig.axes]
    return all(not lg.get_window_extent().overlaps(b) for lg in fig.legends for b in boxes)


def test_saturated_run_shows_commanded_beside_delivered_rotor_speed(aggressive):
    cols, limit = aggressive.columns, aggressive.scenario.rotors.max_rpm
    assert max(cols[f"quad1.rpm_cmd{j}"].max() for j in range(1, 5)) > 1.2 * limit
    assert max(cols[f"quad1.rpm{j}"].max() for j in range(1, 5)) <= limit * (1 + 1e-9)
    fig = figures.rotor_figure(aggressive, "quad1")
    assert len(fig.axes) == 4  # one panel per rotor
    commanded = [ln for ax in fig.axes for ln in ax.get_lines()
                 if ln.get_color() == "0.6"]
    assert len(commanded) == 4
    assert any("commanded" in t for t in legend_texts(fig))
    assert _outside_every_axes(fig)


def test_unsaturated_run_draws_only_the_delivered_speed(two):
    assert not figures.commanded_differs(two, "quad1")
    fig = figures.rotor_figure(two, "quad1")
    assert not any("commanded" in t for t in legend_texts(fig))
    assert _outside_every_axes(fig)


def test_report_gives_commanded_and_delivered_peak_rotor_speed(aggressive):
    text = render(aggressive, [], None)
    line = next(ln for ln in text.splitlines() if ln.startswith("| peak rotor speed"))
    m = re.search(r"commanded (\d+) rpm, delivered (\d+) rpm \(limit (\d+)\)", line)
    assert m, line
    commanded, delivered, limit = map(int, m.groups())
    assert commanded > delivered and delivered <= limit
    assert "quad1 peak rotor speeds, commanded" in text


def test_followers_are_told_apart(three):
    fig = figures.formation_figure(three)
    first = fig.axes[0]
    styles = {(ln.get_color(), ln.get_linestyle()) for ln in first.get_lines()
              if ln.get_label() in three.followers}
    assert len(styles) == len(three.followers) == 2
    assert sorted(legend_texts(fig)) == sorted(three.followers)


def test_definitions_describe_the_formation_flown(two, three):
    d3 = definitions(three)
    for q, c, p in (("quad1", "cable1", "a1"), ("quad2", "cable2", "a2"),
                    ("quad3", "cable3", "a3")):
        assert f"`{q}`" in d3 and f"`{c}`" in d3 and f"`load.{p}`" in d3
    assert "not on one line" in d3 and "two-quadrotor" not in d3
    d2 = definitions(two)
    assert "quad3" not in d2 and "lies on the line through its attach points" in d2
    assert "## Definitions" in render(three, [], None)
