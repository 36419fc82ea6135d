"""Flight scenarios: the paper's two cases, an aggressive one, the guidance, bad files."""

import dataclasses
import math

import numpy as np
import pytest
from conftest import model

from slungload.control.guidance import lyapunov_function
from slungload.derive.errors import UserError
from slungload.flight import simulate
from slungload.scenarios.flight import (
    builtin_flight_scenarios,
    is_flight_scenario,
    load_scenario,
    validate,
)

# The paper's section V.A bounds on the follower's formation error (m): x, y, z.
PAPER_BOUNDS = {"x": 0.5, "y": 0.05, "z": 0.02}


def fly(name_or_raw):
    s = load_scenario(name_or_raw) if isinstance(name_or_raw, str) else validate(
        name_or_raw, "test")
    return simulate(s, model=model(s.topology))


@pytest.fixture(scope="module")
def two_quad():
    return fly("paper-two-quad")


@pytest.fixture(scope="module")
def three_quad():
    return fly("paper-three-quad")


def test_builtins_are_flight_scenarios(tmp_path):
    names = builtin_flight_scenarios()
    assert {"paper-two-quad", "paper-three-quad", "aggressive-two-quad"} <= set(names)
    assert all(is_flight_scenario(n) for n in names)
    assert is_flight_scenario("runtime/scenarios/paper-three-quad.toml")
    # An open-loop file (input schedules, no [leader]) and missing names are not flights.
    open_loop = tmp_path / "swing.toml"
    open_loop.write_text('topology = "two_quad"\n[[input]]\nt = 0.0\n')
    assert not is_flight_scenario(str(open_loop))
    assert not is_flight_scenario("no-such-flight")
    assert not is_flight_scenario(str(tmp_path / "missing.toml"))


def test_paper_two_quad_within_paper_bounds(two_quad):
    S = two_quad.summary
    err = S["formation_error_m"]["quad2"]["max_abs"]
    for axis, bound in PAPER_BOUNDS.items():
        assert err[axis] < bound, (axis, err[axis])
    assert not S["saturated"] and S["saturated_s"] == 0.0
    # The profile does excite the load (section V.A: it swings and yaws, most at the start):
    # a cable tilt of a few degrees at least, else the scenario would be too tame to judge.
    assert max(S["cable_tilt_peak_deg"].values()) > 5.0
    # Minimal coordinates: joints cannot drift apart (round-off only).
    assert S["max_joint_residual_m"] < 1e-9


def test_paper_three_quad_holds_formation(three_quad):
    # Our bound for section V.B (the paper gives none in numbers): the two-quadrotor case's
    # bounds for each follower, the along-track error recovered to below 5 cm within 3 s of
    # the t = 1 s jerk (t = 4-9 s), and no saturation.
    S, cols = three_quad.summary, three_quad.columns
    t = cols["t"]
    calm = (t >= 4.0) & (t <= 9.0)
    for f in ("quad2", "quad3"):
        err = S["formation_error_m"][f]["max_abs"]
        for axis, bound in PAPER_BOUNDS.items():
            assert err[axis] < bound, (f, axis, err[axis])
        assert np.abs(cols[f"{f}.dx"][calm]).max() < 0.05
    assert not S["saturated"]
    # Section V.B: rock and heading of the load stay small in the three-quadrotor star.
    assert S["load_peak_deg"]["rock"] < 5.0 and S["load_peak_deg"]["heading"] < 5.0


def test_aggressive_profile_is_reported_saturated():
    r = fly("aggressive-two-quad")
    S, s = r.summary, r.scenario
    assert S["saturated"] and S["saturated_s"] > 0.1
    lead = S["rotors"]["quad1"]
    # Clipped rotors run at the limit; the commands asked for more than it.
    assert max(lead["peak_rpm"]) == pytest.approx(s.rotors.max_rpm, rel=1e-12)
    assert max(lead["peak_command_rpm"]) > 1.2 * s.rotors.max_rpm
    assert sum(lead["saturated_s"]) > 0.1
    # The per-step saturation column agrees with the summary (at the output rate).
    assert r.columns["quad1.saturated"].max() >= 1
    # The formation survives and settles once the commands are feasible again.
    final = S["formation_error_m"]["quad2"]["final"]
    assert abs(final["x"]) < 0.1 and abs(final["y"]) < 0.1 and abs(final["z"]) < 0.02


def test_guidance_makes_v_decrease_with_a_steady_leader():
    # The leader hovers; the follower is asked for an offset 17 deg around from where it is
    # (same 1 m distance, so the cables can hang vertically there): an initial error of
    # about 0.3 m in x and y. V of eq. 28 must decrease along the closed loop.
    offset = [0.3, math.sqrt(1 - 0.09), 0.0]
    raw = {"topology": "two_quad",
           "simulation": {"duration": 8.0, "output_rate": 100.0},
           "leader": {"points": [[0, 0, 0, 0, 0]]},
           "follower": [{"quadrotor": "quad2", "offset": offset}]}
    r = fly(raw)
    e = np.column_stack([r.columns[f"quad2.{k}"] for k in ("dx", "dy", "dz", "dpsi")])
    V = lyapunov_function(e, r.scenario.guidance)
    V0 = V[0]
    assert V0 > 0.04
    # Strictly decreasing at every control step until V is down to 1 % of V0 ...
    k1 = int(np.argmax(V < 1e-2 * V0))
    assert k1 > 0 and np.all(np.diff(V[:k1 + 1]) < 0)
    # ... at about the designed rate (Q^-1 R = I: V ~ exp(-2 t); the LQT's lag slows the
    # start a little), and then it stays down (load swing leaves bumps of < 1.5 % V0).
    assert V[r.times.searchsorted(1.0)] < 0.3 * V0
    assert V[k1:].max() < 1.5e-2 * V0
    assert V[-1] < 1e-3 * V0


def test_leader_profile_steps_ramps_and_holds():
    s = load_scenario("paper-two-quad")
    prof = s.leader
    # Before the step at t = 1 s the leader hovers, from t = 1 s on it flies 1 m/s north.
    np.testing.assert_allclose(prof.sample(0.999), [0, 0, 0, 0], atol=1e-15)
    np.testing.assert_allclose(prof.sample(1.0)[0], 1.0, atol=1e-15)
    # Halfway up the climb ramp (t = 2-2.5 s, 0 -> -0.5 m/s).
    np.testing.assert_allclose(prof.sample(2.25)[2], -0.25, atol=1e-12)
    # Heading ramp 0 -> 45 deg over 12-16 s: rate pi/16 rad/s.
    np.testing.assert_allclose(prof.heading_rate(14.0), math.radians(45) / 4, rtol=1e-12)
    # After the last knot the last row holds.
    np.testing.assert_allclose(prof.sample(100.0), prof.values[-1], atol=0)


BASE = 'topology = "two_quad"\n[leader]\npoints = [[0.0, 0.0, 0.0, 0.0, 0.0]]\n'

BAD = [
    # (file text, entry named in the error, words of the message)
    ("colour = 1\n" + BASE, "colour", "unknown key"),
    (BASE + "[simulation]\ndurration = 3.0\n", "simulation.durration", "unknown key"),
    (BASE + '[simulation]\nduration = "long"\n', "simulation.duration", "expected a number"),
    (BASE + "[simulation]\nduration = -3.0\n", "simulation.duration", "must be positive"),
    (BASE + "[simulation]\nplant_dt = 0.003\n", "simulation.plant_dt", "whole multiple"),
    (BASE + "[simulation]\noutput_rate = 30.0\n", "simulation.output_rate", "must divide"),
    (BASE.replace("two_quad", "five_quad"), "topology", "unknown topology"),
    ("[leader]\npoints = [[0.0, 0.0, 0.0, 0.0, 0.0]]\n", "topology", "missing"),
    ('controller = "pid"\n' + BASE, "controller", "unknown controller"),
    ('topology = "two_quad"\n[leader]\npoints = [[0.0, 1.0, 2.0]]\n', "leader.points[0]",
     "list of 5 numbers"),
    ('topology = "two_quad"\n[leader]\npoints = [[2.0, 0, 0, 0, 0], [1.0, 0, 0, 0, 0]]\n',
     "leader.points[1]", "must not decrease"),
    ('topology = "two_quad"\n[leader]\npoints = 3\n', "leader.points", "rows"),
    (BASE + "[guidance]\nQ = [1.0, -1.0, 1.0, 1.0]\n", "guidance.Q", "positive definite"),
    (BASE + "[guidance]\nR = [[1.0, 2.0], [2.0, 1.0]]\n", "guidance.R", "4x4"),
    (BASE + '[guidance]\noffset_frame = "body"\n', "guidance.offset_frame", "unknown offset"),
    (BASE + '[[follower]]\nquadrotor = "quad7"\n', "follower[0].quadrotor", "no quadrotor"),
    (BASE + '[[follower]]\nquadrotor = "quad1"\n', "follower[0].quadrotor", "is the leader"),
    (BASE + '[[follower]]\nquadrotor = "quad2"\noffset = [0.0, 1.0]\n', "follower[0].offset",
     "list of 3 numbers"),
    (BASE + '[[follower]]\nquadrotor = "quad2"\nrate_start = 2.0\nrate_stop = 1.0\n',
     "follower[0].rate_stop", "before rate_start"),
    (BASE + '[[follower]]\nquadrotor = "quad2"\ncolour = 1\n', "follower[0].colour",
     "unknown key"),
    (BASE + '[parameters]\n"load.colour" = 1.0\n', "parameters.load.colour",
     "unknown parameter"),
    (BASE + "[rotors]\nmin_rpm = 3000.0\nmax_rpm = 2000.0\n", "rotors.max_rpm", "must exceed"),
    (BASE + "[lqt]\nq_long = [1.0, 0.0]\n", "lqt.q_long", "positive definite"),
    (BASE + "[initial]\nload_position = [0.0, 0.0]\n", "initial.load_position",
     "list of 3 numbers"),
    ('compare = "lqr"\n' + BASE, "compare", "list of controller names"),
    ('compare = ["pid"]\n' + BASE, "compare[0]", "unknown controller"),
    ("compare = [1]\n" + BASE, "compare[0]", "expected a string"),
    ('compare = ["lqt"]\n' + BASE, "compare[0]", "own controller"),
    ('controller = "lqr"\ncompare = ["lqt", "lqt"]\n' + BASE, "compare[1]", "listed twice"),
]


@pytest.mark.parametrize(("text", "entry", "words"), BAD,
                         ids=[f"{i}-{b[1]}" for i, b in enumerate(BAD)])
def test_bad_scenario_files_get_one_clear_error(tmp_path, text, entry, words):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(UserError) as info:
        load_scenario(str(path))
    err = info.value
    assert err.source == str(path)
    assert err.entry == entry
    assert words in err.message
    # The one-line form names the file, then the entry, then the problem.
    assert str(err).startswith(f"{path}: {entry}: ")


@pytest.mark.parametrize(("text", "words"), [
    ("topology = [", "not valid TOML"),
    ('topology = "two_quad"\n[[input]]\nt = 0.0\n', "not a flight scenario"),
])
def test_unreadable_or_open_loop_file(tmp_path, text, words):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(UserError, match=words) as info:
        load_scenario(str(path))
    assert info.value.source == str(path)


def test_missing_files_and_names():
    with pytest.raises(UserError, match="file not found"):
        load_scenario("nowhere/flight.toml")
    with pytest.raises(UserError, match="no such flight scenario.*paper-two-quad"):
        load_scenario("paper-four-quad")


def test_summary_leader_profile_is_labelled():
    """summary.json's leader profile names its columns and holds the scenario's knots."""
    s = load_scenario("paper-two-quad")
    profile = simulate(dataclasses.replace(s, duration=0.1)).summary["leader_profile"]
    assert profile["columns"] == ["t_s", "vx_mps", "vy_mps", "vz_mps", "psi_deg"]
    assert len(profile["rows"]) == len(s.leader.times)
    assert all(len(r) == len(profile["columns"]) for r in profile["rows"])
    np.testing.assert_allclose([r[0] for r in profile["rows"]], s.leader.times)
    np.testing.assert_allclose([r[4] for r in profile["rows"]], np.degrees(s.leader.values[:, 3]))
