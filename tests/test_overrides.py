"""Parameter overrides on the command line (``--set``, ``--params``) and simulate's help.

The linearization side (hover thrust scaled by the mass ratio, error messages of linearize) is
in tests/test_linearize.py section 8; here: parsing and precedence, the key listing, that a
flight's override reaches both the plant and the LQT design, that simulate flies with it and
records it, and the built-in scenarios in ``simulate --help``.
"""

import csv
import json
import tomllib

import numpy as np
import pytest
from conftest import model

from slungload import overrides as ov
from slungload.cli import main
from slungload.commands.simulate import overridden_flight
from slungload.control.lqt import design_channels
from slungload.derive.errors import UserError
from slungload.flight.setup import prepare, quad_params
from slungload.scenarios import flight

HOVER = """\
topology = "two_quad"
[simulation]
duration = 2.0
[leader]
points = [[0, 0, 0, 0, 0]]
"""


def test_set_and_params_precedence(tmp_path):
    f = tmp_path / "p.toml"
    f.write_text('"load.mass" = 0.25\nquad1.kx = 0.2\n[cable1]\nlength = 1.1\n')
    o = ov.from_args(["quad1.kx=0.3", "load.a1.y=-0.4", "quad1.kx=0.35"], f)
    assert o.values == {"load.mass": 0.25, "cable1.length": 1.1, "quad1.kx": 0.35,
                        "load.a1.y": -0.4}
    assert o.origin["load.mass"] == f"--params {f}" and o.origin["quad1.kx"] == "--set"
    assert o.record()["quad1.kx"] == {"value": 0.35, "from": "--set"}
    assert not ov.from_args([], None)


def test_key_listing_covers_every_parameter():
    m = model("three_quad")
    listing = ov.key_listing(m)
    expanded = set()
    for part in listing.split("; "):
        body, _, slots = part.partition(".{")
        expanded |= {f"{body}.{s}" for s in slots.rstrip("}").split(", ")} if slots else {body}
    assert expanded == set(m.layout.param_names)


def test_check_reports_the_scenario_file_for_its_own_values():
    """A value from the scenario file is blamed on the file, one from --set on the flag."""
    m = model("two_quad")
    with pytest.raises(UserError) as exc:
        ov.check(m, ov.from_args(["load.mass=0.3"], None), {"cable1.mass": -1.0},
                 "my.toml", "parameters")
    assert (exc.value.source, exc.value.entry) == ("my.toml", "parameters.cable1.mass")
    with pytest.raises(UserError) as exc:
        ov.check(m, ov.from_args(["load.Ixx=-1"], None), {"cable1.mass": 0.02}, "my.toml")
    assert exc.value.source == "--set" and exc.value.entry == "load.Ixx=-1"
    p = ov.check(m, ov.from_args(["load.mass=0.3"], None), {"load.mass": 0.1}, "my.toml")
    assert p[m.layout.param_names.index("load.mass")] == 0.3  # the command line wins


def test_flight_override_reaches_plant_and_controller(tmp_path):
    """The plant's parameters, the trim thrusts (each quadrotor lifts half the load more) and
    the LQT design of the quadrotor whose mass changed all follow the override."""
    f = tmp_path / "hover.toml"
    f.write_text(HOVER)
    s = flight.load_scenario(f)
    base = prepare(s, "numpy")
    new = prepare(overridden_flight(s, ov.from_args(["load.mass=0.5", "quad1.mass=0.8"],
                                                    None)), "numpy")
    names = base.model.layout.param_names
    value = dict(zip(names, new.params, strict=True))
    assert (value["load.mass"], value["quad1.mass"]) == (0.5, 0.8)
    g = value["g"]
    trims = {q.name: q.trim for q in new.quads}
    old = {q.name: q.trim for q in base.quads}
    # The two_quad chain is symmetric: the extra 0.3 kg of load splits evenly.
    assert trims["quad2"] - old["quad2"] == pytest.approx(0.15 * g, rel=1e-12)
    assert trims["quad1"] - old["quad1"] == pytest.approx((0.15 + 0.15) * g, rel=1e-12)
    lead = new.quads[0]
    expected = design_channels(quad_params(new.model, new.params, "quad1"), s.lqt.q_long,
                               s.lqt.q_late, s.lqt.r_long, s.lqt.r_late)
    np.testing.assert_array_equal(lead.gains.long.K, expected.long.K)
    assert not np.allclose(lead.gains.long.K, base.quads[0].gains.long.K)


def test_simulate_with_set_flies_holds_and_records(tmp_path, capsys):
    """A hover flight at a heavier load stays exactly still (plant and trim agree: any
    mismatch would show as drift) and summary.json records the override."""
    f = tmp_path / "hover.toml"
    f.write_text(HOVER)
    out = tmp_path / "out"
    assert main(["-q", "simulate", str(f), "--out", str(out), "--backend", "numpy",
                 "--no-figures", "--set", "load.mass=0.5"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["overrides"] == {"load.mass": {"value": 0.5, "from": "--set"}}
    with open(out / "trajectory.csv") as fh:
        z = [float(row["load.z"]) for row in csv.DictReader(fh)]
    assert max(abs(v - z[0]) for v in z) < 1e-9
    capsys.readouterr()


@pytest.mark.parametrize("argv,expected", [
    (["--set", "load.mas=1"], "--set: unknown parameter 'load.mas' of two_quad"),
    (["--set", "load.mass=-1"], "--set: load.mass=-1: mass must be positive"),
    (["--set", "load.mass=x"], "--set: load.mass: 'x' is not a number"),
])
def test_simulate_override_errors(argv, expected, tmp_path, capsys):
    f = tmp_path / "hover.toml"
    f.write_text(HOVER)
    out = tmp_path / "out"
    assert main(["simulate", str(f), "--out", str(out), "--backend", "numpy", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert expected in err and "\n" not in err and "Traceback" not in err
    assert not out.exists()


def test_open_loop_by_name_with_params_file(tmp_path, capsys):
    """A shipped open-loop scenario runs by its name; the file's overrides are recorded."""
    p = tmp_path / "p.toml"
    p.write_text("load.mass = 0.25\n")
    out = tmp_path / "out"
    assert main(["-q", "simulate", "open-loop-swing", "--out", str(out), "--backend", "numpy",
                 "--params", str(p)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["overrides"] == {"load.mass": {"value": 0.25, "from": f"--params {p}"}}
    capsys.readouterr()


def test_simulate_help_lists_the_shipped_scenarios(capsys):
    """Every shipped flight and open-loop file, by name with its description; not sweeps."""
    with pytest.raises(SystemExit):
        main(["simulate", "--help"])
    text = capsys.readouterr().out
    files = sorted(flight.SCENARIO_DIR.glob("*.toml"))
    listed = {ln.split()[0]: ln for ln in text.splitlines() if ln.startswith("  ") and
              ln.split() and not ln.split()[0].startswith("-")}
    for path in files:
        if path.name.endswith(".sweep.toml"):
            assert path.stem not in listed
            continue
        description = tomllib.loads(path.read_text()).get("description", "")
        assert path.stem in listed and description in listed[path.stem]
    flights = text.split("built-in flights")[1].split("built-in open-loop")[0]
    assert all(name in flights for name in flight.builtin_flight_scenarios())
    assert "--set KEY=VALUE" in text and "--params FILE.toml" in text


@pytest.mark.parametrize("name", ["two_quad", "three_quad_k4", "three_quad_k4_elastic"])
def test_every_parameter_can_be_overridden(name):
    """Each parameter name, set to its own default, passes the checks and changes nothing.

    (An elastic cable's stiffness and damping once raised a ValueError traceback here.)
    """
    from slungload.model.core import load_model
    from slungload.params import checked_params

    m = load_model(name, "numpy")
    for key, value in zip(m.layout.param_names, m.default_params, strict=True):
        p = checked_params(m, {key: float(value)}, "cli", "parameters")
        np.testing.assert_array_equal(p, m.default_params)
