"""Reports are documents, not a way in (issue 22, section 4).

A flight's or sweep's name, description and axis names reach ``report.md`` as text through one
escape (:func:`slungload.derive.escape.md_text`, :func:`~slungload.derive.escape.md_code`):
no heading, HTML, link or table cell comes out of them. In figure titles and labels they pass
:func:`~slungload.derive.escape.figure_text`, so ``$\\nosuchcommand$`` is not mathtext. Both
are checked on real outputs: a short flight with every figure and the animation, and a
two-run sweep with its figures.
"""

import dataclasses
import json
import re

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from slungload import cli
from slungload.derive import escape
from slungload.flight import simulate, write_outputs
from slungload.report import markdown
from slungload.scenarios.flight import load_scenario
from slungload.sweep import driver, executors
from slungload.sweep.spec import load_sweep

MATH = "$\\nosuchcommand$"
NAME = (f"{MATH} # <img src=x onerror=alert(1)> [click](javascript:alert(1)) | a | b "
        "*bold* `code` <script>alert(2)</script>")
DESCRIPTION = "first line\n# injected heading\n| x | y |\n<!-- open\n[a]: javascript:alert(3)"
PAYLOADS = ("<img", "<script", "<!--", "](javascript:", "]: javascript:")


def unescaped_pipes(line: str) -> int:
    return len(re.findall(r"(?<!\\)(?:\\\\)*\|", line))


def check_document(text: str, headings: set[str]) -> None:
    """No payload survives as markup; every heading is ours; every table keeps its columns."""
    prose = re.sub(r"(`+)(?!`).*?(?<!`)\1(?!`)", "", text)  # code spans show text as it is
    for payload in PAYLOADS:  # as markup: not after an odd number of backslashes
        assert not re.search(r"(?<!\\)(?:\\\\)*" + re.escape(payload), prose), payload
    lines = text.split("\n")
    for line in lines:
        if line.startswith("#"):
            assert line.split(" ", 1)[0] in {"#", "##", "###"} and "injected" not in line
            assert any(line.startswith(h) for h in headings), line
    columns = None
    for line in lines:  # each table: every row has as many cells as its header
        if line.startswith("|"):
            columns = columns or unescaped_pipes(line)
            assert unescaped_pipes(line) == columns, line
        else:
            columns = None


def readable(text: str) -> str:
    """What a Markdown viewer shows for escaped text: the backslashes before markup go."""
    return re.sub(r"\\([\\`*_{}\[\]<>#+\-.!|$~&])", r"\1", text)


@pytest.fixture(scope="module")
def flight():
    base = load_scenario("paper-two-quad")
    scenario = dataclasses.replace(base, name=NAME, description=DESCRIPTION, duration=0.3,
                                   compare=())
    return simulate(scenario, backend="numpy")


def test_a_hostile_flight_name_draws_every_figure_and_the_animation(flight, tmp_path):
    written = write_outputs(flight, tmp_path)
    pngs = [n for n in written if n.endswith(".png")]
    assert pngs and "flight.gif" in written and "report.md" in written
    for name in [*pngs, "flight.gif"]:
        assert (tmp_path / name).stat().st_size > 1000, name


def test_a_hostile_flight_name_and_description_stay_text_in_the_report(flight):
    text = markdown.render(flight, ["paths_3d.png"], "flight.gif")
    check_document(text, {"# Flight report: ", "## ", "### "})
    heading = text.split("\n", 1)[0]
    assert readable(heading) == f"# Flight report: {NAME}"
    assert "first line\\\\n\\# injected heading" in text  # one paragraph, its breaks shown


def test_a_hostile_sweep_names_its_axes_and_draws_its_figures(tmp_path):
    axis = f"{MATH} | <img src=x onerror=alert(1)>"
    (tmp_path / "h.sweep.toml").write_text(
        f'name = {json.dumps(NAME)}\ndescription = {json.dumps(DESCRIPTION)}\n'
        'base = "paper-two-quad"\nsamples = 1\nseed = 3\n'
        '[set]\nsimulation = { duration = 0.3 }\ncompare = []\n'
        f'[[axis]]\nname = {json.dumps(axis)}\nparameter = "load.mass"\n'
        'grid = [0.2, 0.3]\n'
        '[[axis]]\nname = "speed | `x`"\nshortcut = "leader_speed"\ngrid = [0.5]\n')
    spec = load_sweep(tmp_path / "h.sweep.toml")
    out = tmp_path / "out"
    outcome = driver.run_sweep(spec, out, executor=executors.InProcess(), progress=False)
    assert outcome["runs"] == 2 and outcome["failed"] == 0
    for figure in ("histograms.png", "trends.png", "failures.png"):
        assert (out / "figures" / figure).stat().st_size > 1000
    text = (out / "report.md").read_text()
    check_document(text, {"# Sweep ", "## "})
    assert readable(text.split("\n", 1)[0]) == f"# Sweep {NAME}"
    assert f"| {escape.md_text(axis)} | parameter `load.mass` |" in text


@settings(max_examples=200, deadline=None)
@given(st.text())
def test_a_code_span_holds_any_text_on_one_line(text):
    span = escape.md_code(text)
    fence = re.match("`+", span)[0]
    inner = span[len(fence):-len(fence)]
    assert span.endswith(fence) and "\n" not in span and "\r" not in span
    assert all(len(run) < len(fence) for run in re.findall("`+", inner))
    assert not (inner.startswith("`") or inner.endswith("`"))
    cell = escape.md_code(text, cell=True)
    assert unescaped_pipes(cell) == 0


@settings(max_examples=200, deadline=None)
@given(st.text())
def test_figure_text_never_starts_mathtext(text):
    shown = escape.figure_text(text)
    assert shown.count("$") == shown.count("\\$")  # matplotlib: no unescaped dollar, no math


def test_a_hostile_plan_name_and_description_stay_text_in_the_report(tmp_path):
    # An obstacle on the goal: proved infeasible before any solve, and the report is written.
    task = tmp_path / "blocked.toml"
    task.write_text(f"name = {json.dumps(NAME)}\ndescription = {json.dumps(DESCRIPTION)}\n"
                    'topology = "two_quad"\n[start]\nload_position = [0, 0, -3]\n'
                    '[goal]\nload_position = [4, 0, -3]\n[time]\nduration = 5.0\nnodes = 20\n'
                    '[[obstacle]]\nshape = "sphere"\ncenter = [4, 0, -3]\nradius = 0.5\n')
    out = tmp_path / "out"
    assert cli.main(["--quiet", "plan", str(task), "--out", str(out), "--no-figures"]) == 1
    text = (out / "report.md").read_text()
    check_document(text, {"# Plan ", "## "})
    assert readable(text.split("\n", 1)[0]) == f"# Plan {NAME}"
