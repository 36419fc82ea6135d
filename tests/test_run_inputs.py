"""Careless or hostile run inputs: one clean error line, bounded time, never a wrong result.

Each case of issue 9's runtime half is run through the command line in this process
(``slungload.cli.main``), with an alarm so that a regression to a hang fails instead of
stalling the suite. Runs are tiny (0.05 s simulated) so the table stays fast.
"""

import json
import signal
import textwrap
from contextlib import contextmanager
from importlib import resources

import numpy as np
import pytest

from slungload import cli, integrate
from slungload.derive.errors import UserError
from slungload.model.core import load_model
from slungload.params import checked_params
from slungload.state import make_state
from slungload.trim import hover_thrusts

# Every case must finish well inside this; the hangs it guards against ran for minutes.
CASE_SECONDS = 60

BASE = textwrap.dedent("""\
    topology = "two_quad"
    duration = 0.05
    output_rate = 100.0
    backend = "c"
    """)
FLIGHT = textwrap.dedent("""\
    topology = "two_quad"
    [simulation]
    duration = 0.2
    [leader]
    points = [[0.0, 0.0, 0.0, 0.0, 0.0]]
    """)
HOVER = '[[input]]\nt = 0.0\nquad1 = { thrust = "hover" }\nquad2 = { thrust = "hover" }\n'


@contextmanager
def deadline(seconds=CASE_SECONDS):
    def fail(*_):
        raise AssertionError(f"no answer within {seconds} s (a hang)")

    old = signal.signal(signal.SIGALRM, fail)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def run_cli(argv, capsys):
    with deadline():
        code = cli.main(argv)
    return code, capsys.readouterr()


# (id, file text (bytes for binary), entry named, words of the message)
CASES = [
    ("binary-file", b"\xff\xfe\x00\x01topology", None, "not a UTF-8 text file"),
    ("params-not-table", BASE + "params = 3\n", "params", "expected a table"),
    ("attitude-not-table", BASE + "[initial]\nattitude = 3\n", "initial.attitude",
     "expected a table"),
    ("rate-not-table", BASE + "[initial]\nrate = [1, 2]\n", "initial.rate", "expected a table"),
    ("negative-mass", BASE + '[params]\n"quad1.mass" = -1.0\n', 'params."quad1.mass"',
     "mass must be positive"),
    ("zero-load-mass", BASE + '[params]\n"load.mass" = 0.0\n', 'params."load.mass"',
     "mass must be positive"),
    ("zero-cable-length", BASE + '[params]\n"cable1.length" = 0.0\n', 'params."cable1.length"',
     "cable length must be positive"),
    ("negative-inertia", BASE + '[params]\n"quad1.Ixx" = -0.01\n', 'params."quad1.Ixx"',
     "not positive definite"),
    ("zero-cable-inertia-hover", BASE + '[params]\n"cable1.Izz" = 0.0\n' + HOVER,
     'params."cable1.Izz"', "not positive definite"),
    ("triangle-inequality", BASE + '[params]\n"quad1.Izz" = 1.0\n', 'params."quad1.Izz"',
     "triangle inequality"),
    # Bounded by the shared parameter check (issue 22), before it diverged in the integrator.
    ("mass-1e308", BASE + '[params]\n"quad1.mass" = 1e308\n', 'params."quad1.mass"',
     "must be at most 1e+06"),
    ("rate-does-not-divide", BASE.replace("0.05", "1.0").replace("100.0", "1.6"),
     "output_rate", "not a whole number of output intervals"),
    ("rate-below-duration", BASE.replace("0.05", "1.0").replace("100.0", "0.4"),
     "output_rate", "not a whole number of output intervals"),
    ("duration-1e6", BASE.replace("0.05", "1e6"), "output_rate", "more than the limit"),
    ("duration-1e9", BASE.replace("0.05", "1e9"), "output_rate", "more than the limit"),
    ("rk4-tiny-step", BASE + 'integrator = "rk4"\nstep = 1e-12\n', "step", "RK4 steps"),
    ("load-force-1e30", BASE + "[[input]]\nt = 0.0\nload = { force = [1e30, 0, 0] }\n",
     "integrator", "adaptive step fell"),
    ("rate-1e6", BASE + "[initial]\nrate = { quad1 = [1e6, 0, 0] }\n", "integrator",
     "diverging or stiff"),
    ("thrust-1e12", BASE + "[[input]]\nt = 0.0\nquad1 = { thrust = 1e12 }\n", "integrator",
     "diverging or stiff"),
    ("thrust-1e200-first-step", BASE + "[[input]]\nt = 0.0\nquad1 = { thrust = 1e200 }\n",
     "integrator", "diverged"),
    ("position-1e308", BASE + "[initial]\nposition = [0, 0, 1e308]\n", "initial.position[2]",
     "must be within"),
    ("unknown-attitude-body", BASE + "[initial]\nattitude = { nobody = { euler = [0, 0, 0] } }\n",
     "initial.attitude.nobody", "unknown body"),
    ("unknown-rate-body", BASE + '[initial]\nrate = { "x y" = [0, 0, 0] }\n',
     'initial.rate."x y"', "unknown body"),
    ("flight-max-rpm-1e300", FLIGHT + "[rotors]\nmax_rpm = 1e300\n", "rotors.max_rpm",
     "at most"),
    ("flight-plant-dt-1e-9", FLIGHT.replace("duration = 0.2", "duration = 0.2\nplant_dt = 1e-9"),
     "simulation.plant_dt", "plant steps"),
    ("flight-lqt-1e300", FLIGHT + "[lqt]\nr_long = [1e300, 1e300]\n", "lqt.r_long",
     "eigenvalues must lie"),
    ("flight-zero-cable-inertia", FLIGHT + '[parameters]\n"cable1.Izz" = 0.0\n',
     'parameters."cable1.Izz"', "not positive definite"),
    ("flight-load-position-1e300", FLIGHT + "[initial]\nload_position = [0, 0, 1e300]\n",
     "initial.load_position[2]", "must be within"),
    ("flight-leader-speed-1e300", FLIGHT.replace("[[0.0, 0.0,", "[[0.0, 1e300,"),
     "leader.points[0][1]", "must be within"),
    ("flight-offset-1e300", FLIGHT + '[[follower]]\nquadrotor = "quad2"\noffset = [0, 1e300, 0]\n',
     "follower[0].offset[1]", "must be within"),
    ("flight-params-not-table", "parameters = 1\n" + FLIGHT,
     "parameters", "expected a table"),
]


@pytest.mark.parametrize(("text", "entry", "words"), [c[1:] for c in CASES],
                         ids=[c[0] for c in CASES])
def test_bad_run_inputs_get_one_clean_line(tmp_path, capsys, text, entry, words):
    path = tmp_path / "case.toml"
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text)
    out = tmp_path / "out"
    code, cap = run_cli(["simulate", str(path), "--out", str(out), "--no-figures"], capsys)
    lines = [line for line in cap.err.splitlines() if line.startswith("slungload: error:")]
    assert code == 2, cap.err
    assert len(lines) == 1 and "Traceback" not in cap.err, cap.err
    where = f"{path}: {entry}: " if entry else f"{path}: "
    assert lines[0].startswith(f"slungload: error: {where}") and words in lines[0], lines[0]
    assert not out.exists()  # nothing written, no staging folder left beside it
    assert [p.name for p in tmp_path.iterdir()] == ["case.toml"]


@pytest.mark.parametrize("option", ["--mass=1e308", "--r-late=1e300,1e300", "--ix=1e-300"])
def test_failed_gains_designs_are_one_line(capsys, option):
    code, cap = run_cli(["gains", option], capsys)
    assert code == 2 and "Traceback" not in cap.err
    assert cap.err.startswith("slungload: error: the LQT design failed")
    assert cap.err.count("\n") == 1


def test_duration_is_honoured_exactly(tmp_path, capsys):
    path = tmp_path / "s.toml"
    path.write_text(BASE.replace("0.05", "0.3").replace("100.0", "10.0"))
    code, cap = run_cli(["simulate", str(path), "--out", str(tmp_path / "o")], capsys)
    assert code == 0, cap.err
    t = np.loadtxt(tmp_path / "o" / "trajectory.csv", delimiter=",", skiprows=1)[:, 0]
    assert len(t) == 4 and t[-1] == 0.3  # 3 intervals of 0.1 s, ending where asked


def test_overrides_apply_and_are_validated_like_formation_files():
    model = load_model("two_quad", "numpy")
    p = checked_params(model, {"quad1.mass": 0.7, "quad1.Ixy": 1e-4, "load.a1.y": -0.4}, "f")
    assert p.tolist() == model.param_vector({"quad1.mass": 0.7, "quad1.Ixy": 1e-4,
                                             "load.a1.y": -0.4}).tolist()
    with pytest.raises(UserError) as info:
        checked_params(model, {"quad1.kx": -1.0}, "f.toml", "parameters")
    assert info.value.entry == 'parameters."quad1.kx"' and "drag" in info.value.message
    with pytest.raises(UserError, match="unknown parameter"):
        checked_params(model, {"quad9.mass": 1.0}, "f.toml")


def test_adaptive_progress_moves_with_simulated_time():
    model = load_model("star1", "c")
    x0 = make_state(model, (0.0, 0.0, -10.0), (0.0, 0.0, 0.0), {}, {})
    u = np.zeros(model.layout.nu)
    u[model.layout.input_index("quad1.thrust")] = hover_thrusts(model, model.default_params)[
        "quad1"]
    u[model.layout.input_index("quad1.tz")] = 0.05  # a spin: the step stays small
    seen = []
    integrate.integrate_adaptive(model, x0, lambda t: u, model.default_params,
                                 np.linspace(0.0, 0.5, 3), progress=seen.append)
    # One call per accepted step, not per input breakpoint (there are none here).
    assert len(seen) > 3 and np.all(np.diff(seen) > 0) and seen[-1] == 0.5


def test_step_limits_are_enforced_before_or_during_the_run():
    model = load_model("star1", "numpy")
    x0 = np.zeros(model.layout.nx)
    x0[list(model.layout.quaternion_slots)] = 1.0
    with pytest.raises(integrate.StepLimitError, match="RK4 steps"):
        integrate.integrate_fixed(model, x0, lambda t: np.zeros(model.layout.nu),
                                  model.default_params, [0.0, 1.0], 1e-3, max_steps=999)
    with pytest.raises(integrate.StepLimitError, match="adaptive steps"):
        integrate.integrate_adaptive(model, x0, lambda t: np.zeros(model.layout.nu),
                                     model.default_params, [0.0, 10.0], max_steps=3)


@pytest.mark.slow  # derives a model (about two seconds)
def test_topology_file_is_matched_by_spec_hash(tmp_path, capsys, monkeypatch):
    """A copy of two_quad.toml runs the shipped model; one with another mass never does."""
    monkeypatch.setenv("SLUNGLOAD_CACHE", str(tmp_path / "cache"))
    text = (resources.files("slungload.derive.formations") / "two_quad.toml").read_text()
    same, heavy = tmp_path / "same.toml", tmp_path / "heavy.toml"
    same.write_text(text)
    heavy.write_text(text.replace('kind = "quadrotor"', 'kind = "quadrotor"\nmass = 5.0', 1))
    thrust = "[[input]]\nt = 0.0\nquad1 = { thrust = 5.0 }\nquad2 = { thrust = 5.0 }\n"
    finals = {}
    for label, topo in (("shipped", "two_quad"), ("same", same.name), ("heavy", heavy.name)):
        scen = tmp_path / f"{label}.scenario.toml"
        scen.write_text(BASE.replace('"two_quad"', f'"{topo}"').replace('"c"', '"numpy"')
                        + thrust)
        code, cap = run_cli(["simulate", str(scen), "--out", str(tmp_path / label)], capsys)
        assert code == 0, cap.err
        assert ("deriving" in cap.err) == (label == "heavy")
        summary = json.loads((tmp_path / label / "summary.json").read_text())
        finals[label] = np.array(list(summary["final_state"].values()))
    assert np.array_equal(finals["same"], finals["shipped"])
    # 5 N on a 5 kg quadrotor instead of a 0.65 kg one: the states must differ.
    assert np.abs(finals["heavy"] - finals["shipped"]).max() > 1e-3
    # The derived model is reused by hash: a second run derives nothing.
    code, cap = run_cli(["simulate", str(tmp_path / "heavy.scenario.toml"), "--out",
                         str(tmp_path / "heavy")], capsys)
    assert code == 0 and "deriving" not in cap.err
