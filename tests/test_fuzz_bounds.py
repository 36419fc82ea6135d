"""Fuzzing the numeric bounds of every section of a flight file and of a sweep grid (issue 22).

A full flight file (every optional table filled in) has each numeric entry replaced in turn
by an extreme value: 0, negative, 1e-300, 1e300, inf, nan, huge integers. Validation either
accepts a scenario whose every number is finite, or refuses with ONE line naming the file and
an entry of the section that was changed; never another exception. A handful of accepted
files are flown for 0.1 s through the command line: exit 0 only with finite outputs.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import math
import re
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, example, given, settings
from hypothesis import strategies as st

from slungload import cli
from slungload.derive.errors import UserError
from slungload.scenarios import flight
from slungload.scenarios.flight import SCENARIO_DIR
from slungload.sweep import run, table
from slungload.sweep.samples import plan
from slungload.sweep.spec import load_sweep

pytestmark = pytest.mark.slow  # a minute: 400 validations, a dozen flights, 60 sweep files

SRC = "bounds.toml"
FULL = tomllib.loads((SCENARIO_DIR / "paper-two-quad.toml").read_text())
FULL.pop("compare")
FULL["simulation"]["duration"] = 0.1
FULL["leader"]["points"] = FULL["leader"]["points"][:4]
FULL["follower"][0].update(rate_start=0.0, rate_stop=0.1)
FULL.update(
    parameters={"load.mass": 0.2, "cable1.length": 1.0, "quad1.Izz": 1.3e-2, "quad2.kx": 0.1,
                "load.a1.y": -0.5, "g": 9.81},
    wind={"steady": [1.0, 0.0, 0.0],
          "mean": {"wind_speed_6m": 2.0, "altitude": 10.0, "from_deg": 270.0},
          "turbulence": {"seed": 1, "passing_speed": 3.0},
          "gust": [{"start": 0.02, "duration": 0.05, "amplitude": [0.0, 1.0, 0.0]}]},
    aero={"air_density": 1.225, "load_drag_coefficient": 0.47},
    sensors={"seed": 2, "latency_steps": 1, "sigma": {"position": [0.01, 0.01, 0.01]},
             "bias": {"attitude": [0.0, 0.0, 0.01], "rate": [0.001, 0.0, 0.0]}},
    motors={"time_constant": 0.03, "rate_limit": 20000.0})


def numeric_paths(value: Any, path: tuple = ()) -> list[tuple]:
    """Every path to a number (not a boolean) in a parsed table."""
    if isinstance(value, dict):
        return [p for k, v in value.items() for p in numeric_paths(v, (*path, k))]
    if isinstance(value, list):
        return [p for i, v in enumerate(value) for p in numeric_paths(v, (*path, i))]
    return [path] if isinstance(value, int | float) and not isinstance(value, bool) else []


PATHS = numeric_paths(FULL)
EXTREMES = [0, 0.0, -0.0, -1, -1.0, 1e-300, -1e-300, 5e-324, 1e300, -1e300, 1e308, -1e308,
            math.inf, -math.inf, math.nan, 2 ** 63, -(2 ** 63), 2 ** 80, 10 ** 400]
extreme = st.one_of(st.sampled_from(EXTREMES), st.floats(), st.integers())
FUZZ = settings(max_examples=1000, deadline=None, database=None,
                suppress_health_check=[HealthCheck.too_slow])


def put(raw: dict, path: tuple, value: Any) -> None:
    target = raw
    for key in path[:-1]:
        target = target[key]
    target[path[-1]] = value


def section(entry: str) -> str:
    """The top-level table an entry is in: ``wind`` of ``wind.gust[0].start``."""
    return re.split(r"[.\[]", entry, maxsplit=1)[0]


LARGEST = 1e12
"""No accepted value is larger (the bounds: 1e6 for sizes, 1e8 for weights, 1e12 springs)."""


def absurd_numbers(value: Any, where: str = "") -> list[str]:
    """Where a validated scenario holds a float that is not finite or beyond ``LARGEST``."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return [w for f in dataclasses.fields(value)
                for w in absurd_numbers(getattr(value, f.name), f"{where}.{f.name}")]
    if isinstance(value, dict):
        return [w for k, v in value.items() for w in absurd_numbers(v, f"{where}.{k}")]
    if isinstance(value, list | tuple):
        return [w for i, v in enumerate(value) for w in absurd_numbers(v, f"{where}[{i}]")]
    if isinstance(value, np.ndarray) and value.dtype.kind == "f":
        return [] if (np.abs(value) <= LARGEST).all() else [where]  # NaN fails too
    if isinstance(value, float) and not abs(value) <= LARGEST:
        return [where]
    return []


def toml_value(value: Any) -> str:
    """``value`` as TOML (inline tables: enough for the flight format)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{json.dumps(str(k))} = {toml_value(v)}"
                                for k, v in value.items()) + " }"
    if isinstance(value, list):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, float):
        return {math.inf: "inf", -math.inf: "-inf"}.get(value, "nan" if value != value
                                                        else repr(value))
    if isinstance(value, int):
        return str(value)
    return json.dumps(value)


def toml_text(raw: dict) -> str:
    return "".join(f"{json.dumps(k)} = {toml_value(v)}\n" for k, v in raw.items())


def test_the_full_file_is_valid_and_round_trips_as_toml():
    assert len(PATHS) > 60  # every section's numbers are fuzzed
    assert {p[0] for p in PATHS} >= {"simulation", "initial", "leader", "guidance", "follower",
                                     "rotors", "lqt", "parameters", "wind", "aero", "sensors",
                                     "motors"}
    assert tomllib.loads(toml_text(FULL)) == FULL
    flight.validate(FULL, SRC)


@FUZZ
@given(st.lists(st.tuples(st.sampled_from(PATHS), extreme), min_size=1, max_size=3))
def test_every_numeric_entry_is_bounded_or_refused_in_one_line(changes):
    raw = copy.deepcopy(FULL)
    for path, value in changes:
        put(raw, path, value)
    try:
        scenario = flight.validate(raw, SRC)
    except UserError as exc:
        text = str(exc)
        assert "\n" not in text and exc.source == SRC and exc.entry, text
        assert section(exc.entry) in {p[0] for p, _ in changes}, (text, changes)
        return
    # An ideal motor's rate limit is infinite (the default); everything else is bounded.
    ideal = dataclasses.replace(scenario.environment, motors=None)
    assert absurd_numbers(dataclasses.replace(scenario, environment=ideal)) == [], changes
    assert np.isfinite(scenario.guidance.gain).all()


@settings(max_examples=20, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(path=st.sampled_from(PATHS), value=extreme)
# The cases issue 22 found (NaN columns and null in summary.json with exit 0), always tried.
@example(path=("sensors", "sigma", "position", 0), value=1e300)
@example(path=("sensors", "bias", "attitude", 2), value=1e300)
@example(path=("guidance", "Q", 0), value=1e308)
@example(path=("parameters", "load.mass"), value=1e300)
def test_accepted_extremes_fly_and_exit_0_only_with_finite_outputs(tmp_path_factory, path,
                                                                   value):
    raw = copy.deepcopy(FULL)
    put(raw, path, value)
    try:
        scenario = flight.validate(raw, SRC)
    except UserError:
        assume(False)
    assume(scenario.duration <= 1.0 and scenario.control_rate * scenario.duration < 2e3)
    folder = tmp_path_factory.mktemp("fly")
    (folder / "f.toml").write_text(toml_text(raw))
    code = cli.main(["--quiet", "simulate", str(folder / "f.toml"), "--no-figures",
                     "--out", str(folder / "out")])
    assert code in (0, 1, 2)
    if code == 0:
        summary = json.loads((folder / "out" / "summary.json").read_text())
        assert "non_finite" not in summary
        data = np.loadtxt(folder / "out" / "trajectory.csv", delimiter=",", skiprows=1)
        assert np.isfinite(data).all()


GRID = """\
base = "paper-two-quad"
[set]
simulation = {{ duration = 0.1 }}
[[axis]]
{target}
grid = [{values}]
"""


@settings(max_examples=150, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(target=st.sampled_from(['parameter = "load.mass"', 'parameter = "g"',
                               'path = "simulation.output_rate"', 'path = "rotors.max_rpm"',
                               'path = "sensors.sigma.position"', 'shortcut = "leader_speed"',
                               'path = "guidance.Q"']),
       values=st.lists(extreme, min_size=1, max_size=3))
def test_a_sweep_grid_of_extremes_is_refused_in_one_line_or_checked(tmp_path_factory, target,
                                                                    values):
    folder = tmp_path_factory.mktemp("grid")
    text = ", ".join(toml_value([v, v, v] if "position" in target else v) for v in values)
    path = Path(folder / "g.sweep.toml")
    path.write_text(GRID.format(target=target, values=text))
    try:
        spec = load_sweep(path)
    except UserError as exc:
        assert "\n" not in str(exc) and exc.source == str(path)
        assert exc.entry and exc.entry.startswith(("axis[0]", "set")), str(exc)
        return
    assert all(not isinstance(v, float) or math.isfinite(v) for v in spec.axes[0].args)
    store = table.PartStore(folder)
    for sample in plan(spec):  # every run's scenario is checked or refused, its row recorded
        try:
            run.sample_scenario(spec, sample)
        except UserError as exc:
            assert "\n" not in str(exc)
        store.write(run.failed_row(spec, sample, "not flown"))
    assert len(store.rows()) == len(plan(spec))
