"""Work is bounded before it starts, and absurd nesting is one line, for every file kind.

Each case ran for minutes, or ended in a traceback, before it was refused up front.
"""

import re
import time

import numpy as np
import pytest
from conftest import model

from slungload import cli, integrate
from slungload.flight import kernel, simulate
from slungload.flight.setup import prepare
from slungload.scenarios.flight import validate
from slungload.scenarios.open_loop import parse_scenario

DEEP = 5000  # tomllib recurses once per level: RecursionError far below this


def _run(argv, capsys):
    code = cli.main(argv)
    return code, capsys.readouterr().err


@pytest.mark.parametrize("kind", ["formation", "open-loop", "flight", "sweep", "sweep-base",
                                  "task", "params"])
@pytest.mark.parametrize("brackets", ["[]", "{}"])
def test_thousands_of_nested_brackets_are_one_line_in_every_file_kind(kind, brackets, tmp_path,
                                                                      capsys):
    opening, closing = brackets
    value = (opening + ("x = " if opening == "{" else "")) * DEEP + "1" + closing * DEEP
    deep = tmp_path / "deep.toml"
    deep.write_text(f"name = \"deep\"\nvalue = {value}\n")
    out = tmp_path / "out"
    if kind == "sweep-base":
        sweep = tmp_path / "s.sweep.toml"
        sweep.write_text('base = "deep.toml"\n[[axis]]\nname = "x"\nvalues = [1]\n')
    argv = {
        "formation": ["derive", str(deep), "--models", str(tmp_path / "models")],
        "open-loop": ["simulate", str(deep), "--out", str(out)],
        "flight": ["simulate", str(deep), "--out", str(out)],
        "sweep": ["sweep", str(deep), "--out", str(out)],
        "sweep-base": ["sweep", str(tmp_path / "s.sweep.toml"), "--out", str(out)],
        "task": ["plan", str(deep), "--out", str(out)],
        "params": ["simulate", "paper-two-quad", "--out", str(out), "--params", str(deep)],
    }[kind]
    code, err = _run(argv, capsys)
    assert code == 2, err
    assert err.count("\n") == 1 and "Traceback" not in err and "Recursion" not in err
    assert "deep.toml" in err and "nested too deeply" in err
    assert not out.exists()


def test_an_open_loop_run_beyond_the_step_limit_is_refused_before_it_starts(tmp_path, capsys):
    scenario = tmp_path / "long.toml"
    scenario.write_text('topology = "star1"\nduration = 1e9\noutput_rate = 1e-9\n'
                        '[[input]]\nt = 0.0\nquad1 = { thrust = "hover" }\n')
    started = time.perf_counter()
    code, err = _run(["simulate", str(scenario), "--out", str(tmp_path / "out")], capsys)
    assert code == 2 and err.count("\n") == 1, err  # it used to run 305 s before failing
    assert f"{scenario}: duration: 1e+09 s needs more than the limit" in err
    assert f"{integrate.MAX_ADAPTIVE_STEPS:.3g} adaptive steps" in err
    assert time.perf_counter() - started < 30
    # The longest run the limit allows is still accepted.
    raw = {"topology": "star1", "duration": integrate.MAX_ADAPTIVE_SPAN, "output_rate": 1e-3}
    assert parse_scenario(raw, "ok.toml").duration == integrate.MAX_ADAPTIVE_SPAN


@pytest.mark.slow
def test_derive_says_each_stage_and_the_size_to_expect_before_sympy(tmp_path, capsys):
    code, err = _run(["derive", "star:1", "--out", str(tmp_path)], capsys)
    assert code == 0, err
    lines = [line for line in err.splitlines() if line.startswith("slungload: star1: ")]
    assert [line.split(";")[-1].strip() for line in lines] == [
        "building the CasADi graph", "deriving with SymPy (the slow stage)",
        "rendering Python, C and the document"][:len(lines)] and len(lines) == 3
    assert "spec of 3 bodies" in lines[0]
    estimate = re.search(r"expect model.py of about ([\d.]+) MB, ([\d.]+) MB in all", lines[1])
    folder = tmp_path / "star1"
    model_py = (folder / "model.py").stat().st_size / 1e6
    total = sum(p.stat().st_size for p in folder.iterdir()) / 1e6
    # Within 20 %: enough to tell a 36 MB model from a 3 MB one before minutes of SymPy.
    assert abs(float(estimate[1]) / model_py - 1) < 0.2, (estimate[0], model_py)
    assert abs(float(estimate[2]) / total - 1) < 0.2, (estimate[0], total)


def _flight(latency, duration=0.3):
    raw = {"topology": "two_quad", "simulation": {"duration": duration},
           "leader": {"points": [[0, 0, 0, 0, 0], [0.3, 0.5, 0, 0, 10]]},
           "follower": [{"quadrotor": "quad2", "offset": [0.0, 1.0, 0.0]}],
           "sensors": {"latency_steps": latency, "seed": 3,
                       "sigma": {"position": [0.01] * 3}}}
    return validate(raw, f"latency{latency}.toml")


@pytest.mark.needs_cc
def test_the_compiled_delay_line_is_a_ring_buffer_of_fixed_code():
    # latency_steps = 1000 (the documented maximum) generated an unrolled 1.7 MB delay line
    # that the compiler did not finish in 15 minutes; now every latency shares one kernel.
    m = model("two_quad")
    sources = {d: kernel.kernel_source(prepare(_flight(d), model=m).law, m) for d in (1, 1000)}
    assert sources[1] == sources[1000] and len(sources[1000]) < 300_000
    setup = prepare(_flight(1000), model=m)
    assert setup.delay.ring.shape == (1000, 24) and setup.law.memory.size < 100


@pytest.mark.needs_cc
@pytest.mark.parametrize("latency", [1, 7, 1000])
def test_compiled_and_python_loops_agree_on_every_latency(latency):
    m = model("two_quad")
    s = _flight(latency)  # 30 control steps: latency 7 wraps the ring four times
    compiled, python = (simulate(s, model=m, loop=lp) for lp in ("compiled", "python"))
    assert compiled.summary["loop"] == "compiled" and python.summary["loop"] == "python"
    np.testing.assert_allclose(compiled.states, python.states, rtol=0, atol=1e-12)
    assert compiled.columns.keys() == python.columns.keys()
    for name, column in compiled.columns.items():  # the measured errors: what the law saw
        np.testing.assert_allclose(column, python.columns[name], rtol=0, atol=1e-12,
                                   err_msg=name)
