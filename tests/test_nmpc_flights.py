"""NMPC flights: the harsh step with every cable pulling, a rigid-cable model flying a 4-link
plant, and model error through parameters the NMPC does not know."""

import numpy as np
import pytest

from slungload.derive import validation as val
from slungload.derive.errors import UserError
from slungload.flight.setup import prepare
from slungload.flight.simulate import simulate
from slungload.scenarios import flight as fl
from slungload.scenarios.flight import SCENARIO_DIR

pytestmark = pytest.mark.slow


def _cut(name: str, seconds: float, **changes: object) -> fl.FlightScenario:
    path = str(SCENARIO_DIR / f"{name}.toml")
    raw = val.read_toml(path)
    raw["simulation"]["duration"] = seconds
    for key, value in changes.items():
        if isinstance(value, dict):
            raw.setdefault(key, {}).update(value)
        else:
            raw[key] = value
    return fl.validate(raw, path)


def _least_tension(result) -> float:
    cables = result.summary["cables"]["every_plant_step"]["cables"]
    return min(c["min_tension_N"]["value"] for c in cables.values())


def test_the_harsh_step_keeps_every_cable_pulling_where_the_lqt_pushes():
    # 5 s: the 1.72 m/s north step at 1 s and the climb from 2 s.  The LQT's leader cable goes
    # into compression on this step (its flight file's comment); the NMPC holds every cable's
    # tension >= 0.2 N at its nodes, on its own model.  At every plant step (1 ms) the tension
    # may dip below T_min between the nodes (0.1 s apart) and through the NMPC's inexact
    # linearisation: 0.02 N (10 % of T_min) allows that.
    lqt = simulate(_cut("harsh-step-three-quad", 5.0))
    assert lqt.summary["cables"]["compression"], "the LQT flight should compress a cable"
    nmpc = simulate(_cut("harsh-step-three-quad-nmpc", 5.0), loop="python")
    assert not nmpc.summary["cables"]["compression"]
    assert _least_tension(nmpc) >= 0.2 - 0.02
    assert nmpc.summary["validity"]["status"] == "valid"
    assert nmpc.summary["load_peak_deg"]["swing"] < 30.0  # upright: the LQT's load flips
    n = nmpc.summary["nmpc"]
    assert n["kept_steps"] == 0 and n["steps"] == 501


def test_a_rigid_cable_model_flies_the_four_link_plant():
    result = simulate(_cut("harsh-step-three-quad-k4", 2.0, controller="nmpc",
                           nmpc={"model": "three_quad"}), loop="python")
    n = result.summary["nmpc"]
    assert n["model"] == "three_quad" and n["kept_steps"] == 0
    assert result.summary["validity"]["status"] == "valid"
    assert _least_tension(result) > 0.1


def test_the_nmpc_knows_only_its_own_parameters():
    # [parameters] and --set change the plant: the difference is model error the flight shows.
    s = _cut("paper-two-quad-nmpc", 0.5, parameters={"load.mass": 0.3})
    setup = prepare(s, "c")
    c = setup.law.controller
    names = list(c.model.layout.param_names)
    assert setup.params[names.index("load.mass")] == 0.3
    assert c.rti.params[names.index("load.mass")] == c.model.default_params[
        names.index("load.mass")]
    s = _cut("paper-two-quad-nmpc", 0.5, nmpc={"parameters": {"load.mass": 0.3}})
    assert prepare(s, "c").law.controller.rti.params[names.index("load.mass")] == 0.3
    assert np.isfinite(c.K_hover).all()


def test_a_terminal_lqr_without_solution_names_the_nodes():
    # three_quad_k4's hover has no discrete LQR over 0.1 s intervals (its short links swing
    # fast); the message says to use shorter ones, and 0.05 s works (the bench flies it).
    raw = _cut("harsh-step-three-quad-k4", 0.1, controller="nmpc",
               nmpc={"model": "three_quad_k4", "nodes": 10})
    with pytest.raises(UserError, match="more nodes") as err:
        prepare(raw, "c")
    assert err.value.entry == "nmpc.nodes"
