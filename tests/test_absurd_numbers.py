"""Issue 22, section 3 and the numeric cases of section 6: no number is silently absurd.

Each absurd value either flies sanely or is refused with one line naming the file and the
entry; a run whose outputs hold NaN or infinities says so and does not exit 0.
"""

import copy
import dataclasses
import json
import math
import sys
import tomllib
import warnings
from pathlib import Path

import numpy as np
import pytest

from slungload import cli, derive, feedback
from slungload.atmosphere import Turbulence, covariance_factor
from slungload.derive.errors import UserError
from slungload.derive.spec import load_formation, validate
from slungload.disturbances import Aero, Sensors
from slungload.flight import simulate, write_outputs
from slungload.output import non_finite
from slungload.scenarios import flight, open_loop
from slungload.scenarios.flight import SCENARIO_DIR

SRC = "absurd.toml"
PAPER = tomllib.loads((SCENARIO_DIR / "paper-two-quad.toml").read_text())
FORMATION = tomllib.loads((Path(derive.__file__).parent / "formations"
                           / "two_quad.toml").read_text())


def short_flight(**tables):
    """The paper's two-quadrotor flight, 0.2 s long, without the comparison, plus ``tables``."""
    raw = copy.deepcopy(PAPER)
    raw.pop("compare")
    raw["simulation"]["duration"] = 0.2
    for key, value in tables.items():
        if isinstance(value, dict) and isinstance(raw.get(key), dict):
            raw[key].update(value)
        else:
            raw[key] = value
    return raw


def refused(raw, entry, *words):
    with pytest.raises(UserError) as info:
        flight.validate(raw, SRC)
    exc = info.value
    assert exc.source == SRC and exc.entry == entry, str(exc)
    assert "\n" not in str(exc)
    for w in words:
        assert w in exc.message, exc.message
    return exc


@pytest.mark.parametrize("weights, entry", [
    ({"Q": [1e308, 1.0, 1.0, 1.0]}, "guidance.Q"),  # overflowed to NaN eigenvalues: passed
    ({"R": [1.0, 1.0, 1.0, 1e308]}, "guidance.R"),
    ({"Q": [[1.0, 1e308, 0, 0], [1e308, 1.0, 0, 0], [0, 0, 1.0, 0], [0, 0, 0, 1.0]]},
     "guidance.Q"),
    ({"Q": [1e9, 1.0, 1.0, 1.0]}, "guidance.Q"),
])
def test_guidance_weights_past_the_range_are_refused(weights, entry):
    refused(short_flight(guidance=weights), entry, "1e+08")


def test_lqt_weights_past_the_range_are_refused():
    refused(short_flight(lqt={"q_long": [1e308, 1.0]}), "lqt.q_long", "1e+08")


@pytest.mark.parametrize("table, entry", [
    ({"bias": {"position": [1e300, 0.0, 0.0]}}, "sensors.bias.position[0]"),
    ({"bias": {"attitude": [0.0, -1e7, 0.0]}}, "sensors.bias.attitude[1]"),
    ({"sigma": {"position": [1e300, 0.0, 0.0]}}, "sensors.sigma.position[0]"),
    ({"sigma": {"rate": [0.0, 0.0, 2e6]}}, "sensors.sigma.rate[2]"),
])
def test_sensor_bias_and_sigma_are_bounded_like_positions(table, entry):
    refused(short_flight(sensors=table), entry, "1e+06")


@pytest.mark.parametrize("wind, entry", [
    ({"steady": [1e300, 0.0, 0.0]}, "wind.steady[0]"),
    ({"gust": [{"start": 1.0, "duration": 1.0, "amplitude": [0, 1e300, 0]}]},
     "wind.gust[0].amplitude[1]"),
    ({"gust": [{"start": 1e300, "duration": 1.0, "amplitude": [0, 1, 0]}]},
     "wind.gust[0].start"),
    ({"mean": {"wind_speed_6m": 1.0, "from_deg": -1e300}}, "wind.mean.from_deg"),
])
def test_wind_values_are_bounded(wind, entry):
    refused(short_flight(wind=wind), entry)


@pytest.mark.parametrize("key", ["rate_start", "rate_stop"])
def test_follower_rate_times_are_bounded(key):
    follower = {**PAPER["follower"][0], "rate_start": 0.0, "rate_stop": 0.2, key: 1e300}
    refused(short_flight(follower=[follower]), f"follower[0].{key}", "at most 1e+06")


@pytest.mark.parametrize("simulation, entry", [
    ({"output_rate": 5e-324}, "simulation.output_rate"),  # OverflowError before
    ({"control_rate": 1e-200}, "simulation.control_rate"),
    ({"control_rate": 1e300}, "simulation.control_rate"),
    ({"plant_dt": 5e-324}, "simulation.plant_dt"),
])
def test_rates_and_steps_whose_ratios_overflow_are_refused(simulation, entry):
    refused(short_flight(simulation=simulation), entry)


def test_negative_gravity_is_one_rule_at_every_entry_point(tmp_path, capsys):
    """Formation file, open-loop [params], flight [parameters], --set: the same refusal."""
    bad = {**FORMATION, "g": -9.81}
    with pytest.raises(UserError, match="gravity must not be negative") as info:
        validate(bad, "f.toml")
    assert info.value.entry == "g"
    text = (SCENARIO_DIR / "open-loop-swing.toml").read_text().replace(
        "duration = 3.0", "duration = 0.05") + "\n[params]\ng = -9.81\n"
    (tmp_path / "ol.toml").write_text(text)
    assert cli.main(["--quiet", "simulate", str(tmp_path / "ol.toml"),
                     "--out", str(tmp_path / "o1")]) == 2  # flew upward, exit 0, before
    err = capsys.readouterr().err
    assert "params.\"g\": gravity must not be negative" in err and err.count("\n") == 1
    assert not (tmp_path / "o1").exists()
    assert cli.main(["--quiet", "simulate", str(SCENARIO_DIR / "open-loop-swing.toml"),
                     "--set", "g=-9.81", "--out", str(tmp_path / "o2")]) == 2
    assert "gravity must not be negative" in capsys.readouterr().err
    raw = short_flight(parameters={"g": -9.81})
    with pytest.raises(UserError, match="gravity must not be negative") as info:
        flight.validate(raw, SRC)
    assert info.value.entry == 'parameters."g"'


def test_zero_gravity_flight_is_one_clear_line():
    """The docs allow g >= 0; a flight (trim, rotor limits, LQT) needs g > 0 and says so."""
    scenario = flight.validate(short_flight(parameters={"g": 0.0}), SRC)
    with pytest.raises(UserError, match="hovers against gravity") as info:
        simulate(scenario)
    assert info.value.entry == "parameters.g"
    # The same without [rotors] max_rpm: it was "need 0 <= min_rpm < max_rpm".
    raw = short_flight(parameters={"g": 0.0})
    raw["rotors"] = {"min_rpm": 0.0}
    with pytest.raises(UserError, match="hovers against gravity"):
        simulate(flight.validate(raw, SRC))


def test_zero_gravity_still_flies_open_loop(tmp_path):
    text = (SCENARIO_DIR / "open-loop-swing.toml").read_text().replace(
        "duration = 3.0", "duration = 0.05").replace('thrust = "hover"', "thrust = 0.0")
    path = tmp_path / "float.toml"
    path.write_text(text + "\n[params]\ng = 0.0\n")
    summary = open_loop.run_scenario(open_loop.load_scenario(path), tmp_path, progress=False)
    assert "non_finite" not in summary and summary["duration"] == 0.05


def test_huge_masses_are_refused_by_the_shared_check(tmp_path, capsys):
    raw = short_flight(parameters={"load.mass": 1e300})
    with pytest.raises(UserError, match="at most 1e\\+06"):
        flight.validate(raw, SRC)
    assert cli.main(["--quiet", "simulate", str(SCENARIO_DIR / "open-loop-swing.toml"),
                     "--set", "load.mass=1e300", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "--set: load.mass=1e+300: must be at most 1e+06" in err


def test_min_rpm_above_the_models_top_speed_is_one_line():
    # Light quadrotors: the rotors sized from the model top out near 1300 rpm, below
    # min_rpm (a ValueError "need 0 <= min_rpm < max_rpm" before).
    raw = short_flight(rotors={"min_rpm": 2000.0},
                       parameters={"quad1.mass": 0.1, "quad2.mass": 0.1, "load.mass": 0.01})
    del raw["rotors"]["max_rpm"]
    with pytest.raises(UserError, match="is not below the top speed") as info:
        simulate(flight.validate(raw, SRC))
    assert info.value.entry == "rotors.min_rpm"


@pytest.mark.parametrize("radius", [0.0, -0.5, math.inf, math.nan])
def test_drag_sphere_needs_a_positive_radius(radius):
    # 0 divided by zero and -0.5 read as "lighter than air" before.
    with pytest.raises(UserError, match="positive radius"):
        Aero(load_drag_coefficient=0.47).load_shape(0.2, radius, "m", "body[2] (load).radius")
    assert Aero().load_shape(0.2, 0.05, "m", "e") is None  # the default sphere is fine


@pytest.mark.parametrize("segments, entry, words", [
    ({"c": [[1], [2]]}, "segments.c[0]", "is not a cable body"),  # TypeError before
    ({"c": ["cable1", "cable1"]}, "segments.c[1]", "already a link of 'c'"),
    ({"c": ["cable1", "cable2"], "d": ["cable2", "cable1"]}, "segments.d[0]",
     "already a link of 'c'"),
    ({"cable1": ["cable1", "cable2"]}, "segments.cable1", "is a body"),
])
def test_segments_table_names_each_cable_body_once(segments, entry, words):
    with pytest.raises(UserError) as info:
        validate({**FORMATION, "segments": segments}, "f.toml")
    assert info.value.entry == entry and words in info.value.message


def test_shipped_segment_chains_still_load():
    assert dict(load_formation("three_quad_k4").segments)["cable1"] == tuple(
        f"cable1_{k}" for k in range(1, 5))


def test_dryden_at_300_m_with_a_1_ms_period_samples_its_covariance():
    """Cholesky failed here (P - Ad P Ad^T is indefinite by rounding); the factor holds."""
    tb = Turbulence(5.0, 300.0, seed=3, passing_speed_mps=1.0)
    n, dt = 40_000, 1e-3
    uvw = tb.sample(n, dt)  # LinAlgError before
    assert np.isfinite(uvw).all()
    # Stationary from the start: the variance of the first sample over many seeds is sigma^2.
    first = np.array([Turbulence(5.0, 300.0, seed=s, passing_speed_mps=1.0).sample(2, dt)[0]
                      for s in range(400)])
    sigma = np.array(tb.intensities)
    assert np.allclose(first.std(axis=0), sigma, rtol=0.15)
    # The step-to-step change has the model's variance 2 (sigma^2 - R(dt)) to sampling error.
    for k, tau in enumerate(tb.time_scales):
        d = np.diff(uvw[:, k])
        assert np.all(np.abs(d) < 10 * sigma[k] * math.sqrt(dt / tau) + 1e-9)


def test_covariance_factor_of_a_semidefinite_matrix():
    v = np.array([1.0, 1.0 + 1e-12])
    M = np.outer(v, v) - 1e-17 * np.eye(2)  # indefinite by rounding
    with pytest.raises(np.linalg.LinAlgError):
        np.linalg.cholesky(M)
    F = covariance_factor(M)
    assert np.allclose(F @ F.T, M, atol=1e-15)
    good = np.array([[2.0, 0.5], [0.5, 1.0]])
    assert np.array_equal(covariance_factor(good), np.linalg.cholesky(good))  # same bits


@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # the NaN flight's own arithmetic
def test_non_finite_outputs_are_listed_and_fail_the_command(tmp_path, capsys, monkeypatch):
    """Sensor noise past the bound (the file refuses it) gave NaN columns and exit 0."""
    scenario = flight.validate(short_flight(), SRC)
    env = dataclasses.replace(scenario.environment,
                              sensors=Sensors(sigma={"position": (1e300, 0.0, 0.0)}))
    try:
        result = simulate(dataclasses.replace(scenario, environment=env))
    except flight.UserError:  # pragma: no cover - a diverged flight says so itself
        pytest.fail("expected a flight with NaN in its outputs")
    bad = non_finite(result.columns, result.summary)
    assert bad, "the Lyapunov columns hold NaN"
    write_outputs(result, tmp_path / "f", figures=False, animation=False)
    written = json.loads((tmp_path / "f" / "summary.json").read_text())
    assert written["non_finite"] == bad

    def fake_run_flight(*_args, **_kwargs):
        return written

    monkeypatch.setattr("slungload.flight.run_flight", fake_run_flight)
    code = cli.main(["--quiet", "simulate", "paper-two-quad", "--no-figures",
                     "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 1 and "NaN or infinite" in err and bad[0] in err


def test_finite_outputs_have_no_non_finite_entry():
    result = simulate(flight.validate(short_flight(), SRC))
    assert non_finite(result.columns, result.summary) == []
    assert non_finite({"a": [1.0, math.inf]}, {"x": {"y": [1.0, math.nan]},
                                               "environment": {"rate": math.inf}}) == [
        "a", "summary.json x.y[1]"]
    # A follower's references under a controller that gives none are NaN throughout, by
    # design; NaN in only some rows is a failure.
    assert non_finite({"quad2.ref_vx": [math.nan] * 3}, {}) == []
    assert non_finite({"quad2.ref_vx": [0.0, math.nan, 0.0]}, {}) == ["quad2.ref_vx"]


def test_runtime_warnings_are_one_line_without_library_paths(capsys, monkeypatch):
    def noisy(_args):
        with warnings.catch_warnings():
            warnings.simplefilter("always")
            np.multiply(np.float64(1e308), 10.0)
        return 0

    monkeypatch.setattr("slungload.commands.gains.run", noisy)
    assert cli.main(["gains"]) == 0
    err = capsys.readouterr().err
    assert "site-packages" not in err and "overflow encountered" in err
    assert err.startswith("slungload: warning: ") and err.count("\n") == 1
    feedback.warning_line("divide by zero", RuntimeWarning,
                          "/x/lib/python3.11/site-packages/scipy/linalg/_x.py", 3,
                          file=sys.stdout)
    out = capsys.readouterr().out
    assert out.startswith("slungload: warning: scipy: divide by zero") and "/x/" not in out
