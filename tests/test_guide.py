"""The user guide's scripts run and do what their pages say; every CSV column has a documented unit.

The guide scripts (docs/guide/examples) run in subprocesses, as a user runs them, with a
temporary models folder (SLUNGLOAD_MODELS) and output folders; the formation is derived once
per module. The compile cache is the usual one, so a warm cache keeps this module at seconds.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from slungload.output import COLUMN_FAMILIES, column_family, column_unit, columns_markdown

ROOT = Path(__file__).resolve().parent.parent
GUIDE = ROOT / "docs" / "guide"
EXAMPLES = GUIDE / "examples"
CSV_DOC = ROOT / "docs" / "csv-columns.md"

pytestmark = pytest.mark.needs_cc  # the scripts fly the C backend's compiled loop


def _header(path: Path) -> list[str]:
    return path.read_text().split("\n", 1)[0].split(",")


def _data(path: Path) -> dict[str, np.ndarray]:
    header = _header(path)
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return {n: data[:, i] for i, n in enumerate(header)}


# --- units of trajectory.csv -----------------------------------------------------------------

OPEN_LOOP = """
topology = "{topology}"
duration = 0.2
output_rate = 50.0
integrator = "rk4"

[initial]
position = [0.0, 0.0, -10.0]
attitude = {{ {cable} = {{ euler_deg = [10.0, 0.0, 0.0] }} }}

[[input]]
t = 0.0
{quad} = {{ thrust = "hover", torque = [0.0, 0.0, 0.0] }}
"""

FLIGHT = """
topology = "{topology}"
[simulation]
duration = 2.0
[leader]
points = [[0, 0, 0, 0, 0], [0.5, 0, 0, 0, 0], [0.5, 1, 0, 0, 20], [2, 1, 0, 0, 20]]
"""

RUNS = [("open", "two_quad", "cable1", "quad1"), ("open", "three_quad_k4", "cable1_1", "quad1"),
        ("open", "three_quad_k4_elastic", "cable1_1", "quad1"),
        ("flight", "two_quad", "", ""), ("flight", "three_quad_k4", "", "")]


@pytest.fixture(scope="module")
def written_csvs(tmp_path_factory) -> dict[tuple[str, str], Path]:
    """trajectory.csv of short open-loop and closed-loop runs, rigid and 4-link cables."""
    from slungload.flight.outputs import run_flight
    from slungload.scenarios.open_loop import load_scenario, run_scenario

    out = {}
    for kind, topology, cable, quad in RUNS:
        folder = tmp_path_factory.mktemp(f"{kind}-{topology}")
        path = folder / "scenario.toml"
        if kind == "open":
            path.write_text(OPEN_LOOP.format(topology=topology, cable=cable, quad=quad))
            run_scenario(load_scenario(path), folder / "out", progress=False)
        else:
            path.write_text(FLIGHT.format(topology=topology))
            run_flight(str(path), folder / "out", figures=False, animation=False,
                       progress=False, compare=False)
        out[kind, topology] = folder / "out" / "trajectory.csv"
    return out


def test_the_docs_table_is_the_code_table():
    assert columns_markdown() in CSV_DOC.read_text(), (
        "docs/csv-columns.md is stale: paste slungload.output.columns_markdown() into it")


@pytest.mark.parametrize("run", [r[:2] for r in RUNS], ids=lambda r: "-".join(r))
def test_every_column_written_has_a_unit_and_a_docs_row(written_csvs, run):
    doc_rows = {}
    for line in CSV_DOC.read_text().splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if line.startswith("| `"):
            doc_rows[cells[0]] = cells[1]
    header = _header(written_csvs[run])
    assert header[0] == "t" and len(header) == len(set(header))
    for name in header:
        family = column_family(name)  # KeyError: a column no family documents
        assert doc_rows.get(family.pattern) == column_unit(name), name
        if run[0] == "open":
            assert family.runs != "flight", f"{name}: documented as flight-only"


def test_every_documented_family_is_written_by_some_run(written_csvs):
    # A family no run writes any more would be a stale row of the docs table.
    seen = {column_family(n) for p in written_csvs.values() for n in _header(p)}
    assert [f.pattern for f in COLUMN_FAMILIES if f not in seen] == []


def test_units_are_what_the_numbers_are(written_csvs):
    # The units say SI and radians: check them against the physics of a flight.
    c = _data(written_csvs["flight", "two_quad"])
    dt = np.diff(c["t"])
    assert np.allclose(dt, 0.02)  # s: output_rate 50 Hz
    for axis in "xyz":  # m and m/s: the position's derivative is the velocity
        rate = np.gradient(c[f"load.{axis}"], c["t"])
        assert np.abs(rate[1:-1] - c[f"load.v{axis}"][1:-1]).max() < 0.02
    # rad: the leader turns to 20 degrees; in degrees the column would read 20.
    assert c["quad1.psi"][-1] == pytest.approx(np.radians(20.0), abs=0.02)
    assert c["quad1.ref_psi"][-1] == pytest.approx(np.radians(20.0), abs=1e-12)
    quat = np.column_stack([c[f"load.q{k}"] for k in "wxyz"])
    assert np.allclose(np.linalg.norm(quat, axis=1), 1.0, atol=1e-12)
    # rpm and N: with k_f = 3.43e-7 N/rpm^2 the four rotor forces add up to the thrust U1.
    thrust = 3.43e-7 * sum(c[f"quad1.rpm{i}"] ** 2 for i in range(1, 5))
    assert np.allclose(thrust, c["quad1.U1"], rtol=1e-9)
    # N: at the first sample each cable holds about its share of the load's weight.
    assert 0.8 < c["cable1.tension_bottom"][0] < 1.2  # 0.2 kg load: 0.98 N per cable


def test_unknown_columns_are_not_given_a_unit():
    for name in ("load.altitude", "speed", ".x", "quad1."):
        with pytest.raises(KeyError):
            column_unit(name)


# --- the guide's pages and scripts -----------------------------------------------------------

def _run(script: str, *args: str | Path, env: dict[str, str]) -> subprocess.CompletedProcess:
    proc = subprocess.run([sys.executable, str(EXAMPLES / script), *map(str, args)], cwd=ROOT,
                          capture_output=True, text=True, env=env, timeout=300)
    assert proc.returncode == 0, f"{script} failed:\n{proc.stdout}\n{proc.stderr}"
    return proc


@pytest.fixture(scope="module")
def guide(tmp_path_factory) -> dict:
    """Steps 1 and 2 once: a temporary models folder with short_pair derived into it."""
    base = tmp_path_factory.mktemp("guide")
    env = {**os.environ, "SLUNGLOAD_MODELS": str(base / "models"), "PYTHONHASHSEED": "0"}
    env.pop("SLUNGLOAD_QUIET", None)
    _run("check_formation.py", base / "formation", env=env)
    _run("derive_formation.py", base / "derive", env=env)
    return {"base": base, "env": env}


@pytest.fixture(scope="module")
def flight(guide) -> Path:
    """Step 3 once (without figures: drawing is the report's business, not the guide's)."""
    out = guide["base"] / "fly"
    _run("fly.py", out, "--no-figures", env=guide["env"])
    return out


def test_pages_show_the_scripts_they_run():
    sys.path.insert(0, str(GUIDE))
    try:
        import sync
    finally:
        sys.path.remove(str(GUIDE))
    assert sync.stale_pages() == [], "run: python docs/guide/sync.py"
    included = set()
    for page in GUIDE.glob("*.md"):
        included |= set(re.findall(r"<!-- include: examples/([\w.-]+) -->", page.read_text()))
    assert included == {p.name for p in EXAMPLES.iterdir() if p.suffix in (".py", ".toml")}
    index = (GUIDE / "index.md").read_text()
    for page in GUIDE.glob("0*.md"):
        assert f"({page.name})" in index, f"index.md does not link {page.name}"


def test_step1_checks_the_file_and_shows_one_error_line(guide):
    facts = json.loads((guide["base"] / "formation" / "formation.json").read_text())
    assert facts["name"] == "short_pair" and facts["quadrotors"] == ["lead", "wing"]
    assert "\n" not in facts["error"] and "rope_a" in facts["error"]
    assert "length" in facts["error"] and "Traceback" not in facts["error"]


def test_step2_derives_into_the_models_folder_and_hovers(guide):
    facts = json.loads((guide["base"] / "derive" / "derive.json").read_text())
    models = guide["base"] / "models"
    assert Path(facts["models_dir"]) == models
    assert {"model.py", "model.lock.json", "equations.md"} <= set(facts["files"])
    lock = json.loads((models / "short_pair" / "model.lock.json").read_text())
    assert lock["spec"]["name"] == "short_pair"
    assert facts["nx"] == 41 and facts["bodies"] == ["lead", "rope_a", "load", "rope_b", "wing"]
    # Each quadrotor carries itself, its cable and half the load: (0.65 + 0.005 + 0.1) g.
    assert facts["hover_thrust_N"] == pytest.approx([0.755 * 9.81] * 2, rel=1e-12)
    assert facts["hover_max_rate"] < 1e-10


def test_step3_flies_the_new_topology_within_the_papers_bounds(flight):
    summary = json.loads((flight / "summary.json").read_text())
    assert summary["topology"] == "short_pair" and summary["controller"] == "lqt"
    error = summary["formation_error_m"]["wing"]["max_abs"]
    assert error["x"] < 0.5 and error["y"] < 0.05 and error["z"] < 0.02  # the paper's bounds
    assert summary["cables"]["rigid_cable_valid"] and summary["saturated_s"] == 0.0
    assert summary["max_joint_residual_m"] < 1e-9
    c = _data(flight / "trajectory.csv")
    assert c["t"][-1] == pytest.approx(10.0)
    assert abs(c["lead.vx"][-1]) < 0.05 and abs(c["lead.vz"][-1]) < 0.05  # it ends in a hover
    assert (-c["load.z"][-1]) - (-c["load.z"][0]) == pytest.approx(1.25, abs=0.05)  # the climb


def test_step4_lqr_stabilises_the_hover(guide):
    out = guide["base"] / "lqr"
    proc = _run("lqr.py", out, env=guide["env"])
    assert "max Re(eig) -" in proc.stdout
    d = np.load(out / "lqr.npz")
    A, B, K, V = d["A"], d["B"], d["K"], d["V"]
    assert np.linalg.eigvals(A).real.max() > 0.1  # unstable without feedback
    closed = np.linalg.eigvals(V.T @ (A - B @ K) @ V)
    assert closed.real.max() < -0.1
    # What is left out is each cable's spin, which no rotor input reaches.
    facts = json.loads((out / "lqr.json").read_text())
    assert facts["uncontrollable"] == ["rope_a.thz", "rope_a.wz", "rope_b.thz", "rope_b.wz"]
    full = np.linalg.eigvals(A - B @ K)
    assert np.sum(full.real > -1e-9) == A.shape[0] - V.shape[1]


def test_step5_mat_file_reads_back(guide):
    import scipy.io

    out = guide["base"] / "matlab"
    _run("export_matlab.py", out, env=guide["env"])
    facts = json.loads((out / "matlab.json").read_text())
    mat = scipy.io.loadmat(out / facts["file"])
    assert facts["A"] == [36, 36] and facts["B"] == [36, 23] and facts["D"] == [36, 23]
    # The same matrices as the Python API's, from the temporary models folder.
    code = textwrap.dedent("""
        import sys, numpy as np
        from slungload.model import load_model
        from slungload.trim import hover
        from slungload.linearize import linearize
        m = load_model("short_pair")
        np.save(sys.argv[1], linearize(m, hover(m)).A)
    """)
    ref = out / "A.npy"
    subprocess.run([sys.executable, "-c", code, str(ref)], env=guide["env"], check=True)
    assert np.allclose(mat["A"], np.load(ref), rtol=1e-9, atol=1e-9)
    assert facts["states"][:3] == ["load.x", "load.y", "load.z"]
    assert facts["inputs"][0] == "lead.thrust"


def test_step6_reads_the_csv_with_units(guide, flight):
    pytest.importorskip("pandas", reason="pandas is in the test extra: pip install -e '.[test]'")
    out = guide["base"] / "csv"
    proc = _run("read_csv.py", flight, out, env=guide["env"])
    assert "[rad  ]" in proc.stdout
    rows = (out / "units.csv").read_text().splitlines()
    header = _header(flight / "trajectory.csv")
    assert len(rows) == len(header) + 1
    for row, name in zip(rows[1:], header, strict=True):
        assert row.split(",")[:2] == [name, column_unit(name)]
    facts = json.loads((out / "csv.json").read_text())
    c = _data(flight / "trajectory.csv")
    assert facts["peak_swing_deg"] == pytest.approx(np.degrees(np.abs(c["load.swing"]).max()))


def test_step7_registered_controller_flies_compiled_and_matches_the_python_loop(guide):
    out = guide["base"] / "controller"
    proc = _run("my_controller.py", out, env=guide["env"])
    assert proc.stdout.startswith("cascade (compiled loop)")
    summary = json.loads((out / "summary.json").read_text())
    assert summary["controller"] == "cascade" and summary["loop"] == "compiled"
    error = summary["formation_error_m"]["wing"]["max_abs"]
    assert max(error["x"], error["y"], error["z"]) < 1.0  # it keeps the formation
    assert summary["leader_velocity_rms_error_mps"]["norm"] < 0.5
    c = _data(out / "trajectory.csv")
    assert abs(c["lead.vx"][-1]) < 0.1 and abs(c["lead.vz"][-1]) < 0.1  # back to a hover
    # The same law in the Python loop (floats, not generated C) flies the same flight.
    code = textwrap.dedent(f"""
        import dataclasses, sys, numpy as np
        sys.path.insert(0, {str(EXAMPLES)!r})
        import my_controller as mc
        from slungload.flight.simulate import simulate
        from slungload.scenarios.flight import load_scenario
        mc.register_controller("cascade", mc.cascade_factory)
        s = dataclasses.replace(load_scenario(str(mc.FLIGHT)), controller="cascade")
        python, compiled = simulate(s, loop="python"), simulate(s, loop="compiled")
        print(np.abs(python.states - compiled.states).max())
    """)
    gap = subprocess.run([sys.executable, "-c", code], env=guide["env"], check=True,
                         capture_output=True, text=True).stdout
    assert float(gap) < 1e-9
