"""The real-time NMPC (runtime/nmpc): its cost is the LQR's, its QP fails safely, its inputs
are checked, and its sensitivities are the model's."""

import numpy as np
import pytest

from slungload.control.formation_lqr import rotor_inputs
from slungload.control.ops import NUMPY
from slungload.control.tvlqr_law import minimal_error
from slungload.derive import validation as val
from slungload.derive.errors import UserError
from slungload.flight.setup import prepare
from slungload.flight.simulate import simulate
from slungload.model import load_model
from slungload.nmpc import qp as nmpc_qp
from slungload.nmpc.horizon import refreshed, subset_size
from slungload.nmpc.settings import parse
from slungload.nmpc.state_map import StateMap
from slungload.planning.dynamics import (
    Interval,
    ModelFunctions,
    compile_functions,
    frozen_step_function,
)
from slungload.scenarios import flight as fl
from slungload.scenarios.flight import SCENARIO_DIR
from slungload.trim import solve_trim

TWO = str(SCENARIO_DIR / "paper-two-quad-nmpc.toml")


def _scenario(path: str = TWO, duration: float | None = None, hover: bool = False,
              **nmpc: object) -> fl.FlightScenario:
    raw = val.read_toml(path)
    if hover:
        raw["leader"]["points"] = [[0.0, 0, 0, 0, 0], [30.0, 0, 0, 0, 0]]
    if duration is not None:
        raw["simulation"]["duration"] = duration
    raw.setdefault("nmpc", {}).update(nmpc)
    return fl.validate(raw, path)


@pytest.fixture(scope="module")
def hover_controller():
    return prepare(_scenario(hover=True), "c").law.controller


def test_first_step_is_the_hover_lqr_near_hover(hover_controller):
    # No constraint is near (tension about 1 N against 0.2 N), the stage cost is the LQR's Q, R
    # on the same interval and the terminal cost its Riccati solution: the unconstrained
    # horizon's first input is the infinite-horizon LQR's, u = u_hover - K z.  They differ by
    # the discretisation only: the NMPC steps RK4 (fourth order) where the LQR design takes
    # the exact matrix exponential of the linearisation, a difference of order (h w)^5 / 120 at
    # h = 0.1 s (measured: 1.7e-5 of |K z|, the same at every size of the offset, so it is not
    # nonlinearity).  1e-4 leaves six times that.
    c = hover_controller
    L = c.layout
    v0 = 3 + 4 * len(L.bodies)
    spins = {b: tuple(a) for b, a in c.spins.items()}
    rel = []
    for d in (0.02, 0.005):
        c.rti.X = c.rti.A = None  # a fresh horizon, its guess the hover
        x = c.trim.x.copy()
        x[0] += d
        x[1] -= d
        x[v0 + 2] += d
        u = c.B_rotor @ c.rotor_thrusts(0.0, x)
        z = np.array(minimal_error(NUMPY, L, list(x), list(c.trim.x), spins))
        du = c.K_hover @ z
        rel.append(np.abs(u - (c.u_hover - du)).max() / np.abs(du).max())
        assert c.rti.times.relaxed == c.rti.times.failures == 0
    assert max(rel) < 1e-4, rel
    # Linear in the offset: the difference is the discretisation's, not the horizon's.
    assert abs(rel[0] - rel[1]) < 0.1 * rel[0]


def test_frozen_sensitivities_are_exact_at_hover_and_first_order_elsewhere():
    m = load_model("two_quad", "c")
    p = m.default_params
    fns = ModelFunctions.of(m)
    interval = Interval(m, fns, 1, p)
    frozen = frozen_step_function(m, fns, 1)
    lib = compile_functions([frozen], "test_nmpc_frozen")
    step = lib[frozen.name()] if lib else frozen
    trim = solve_trim(m, params=p)
    f = np.linalg.lstsq(interval.B, trim.u, rcond=None)[0]
    h = 0.1
    xp, A, B = (np.asarray(v) for v in step(trim.x, f, p, h))
    Ax, Bf, _ = (np.asarray(v) for v in interval.jacobian(trim.x, f, h))
    # At an equilibrium every RK4 stage sees the same Jacobian: the same matrices to rounding.
    assert np.abs(A - Ax).max() < 1e-9 * np.abs(Ax).max()
    assert np.abs(B - Bf).max() < 1e-9 * np.abs(Bf).max()
    assert np.allclose(xp.ravel(), np.asarray(interval.step(trim.x, f, h)).ravel(), atol=1e-14)
    # Swinging: the frozen Jacobian differs from the exact one by O(h |dJ/dt| / |J|): a few
    # percent at 1 rad/s and h = 0.1 s (measured 5 %), never zero, far from O(1).
    x = trim.x.copy()
    L = m.layout
    w = 3 + 4 * len(L.bodies) + 3 + 3 * L.bodies.index("cable1")
    x[w] += 1.0  # cable1 swinging at 1 rad/s
    _, A, _ = (np.asarray(v) for v in step(x, f, p, h))
    Ax = np.asarray(interval.jacobian(x, f, h)[0])
    gap = np.abs(A - Ax).max() / np.abs(Ax).max()
    assert 1e-3 < gap < 0.2, gap


def test_failed_qps_fall_back_and_are_counted(monkeypatch):
    real = nmpc_qp.StageQP.solve
    calls = {"constrained": 0}

    def flaky(self, *args, constrained=True, **kwargs):
        out = real(self, *args, constrained=constrained, **kwargs)
        if constrained:
            calls["constrained"] += 1
        n = calls["constrained"]
        if n % 3 == 0 and (constrained or n == 3):
            # Every third step's QP "fails"; at the third also the relaxed one, with a NaN step.
            out.success, out.status = False, "injected failure"
            out.w = np.full_like(out.w, np.nan)
        return out

    monkeypatch.setattr(nmpc_qp.StageQP, "solve", flaky)
    result = simulate(_scenario(duration=0.3, qp_solver="hpipm"), loop="python")
    n = result.summary["nmpc"]
    assert n["steps"] == 31
    assert n["relaxed_steps"] == 9 and n["kept_steps"] == 1
    assert n["qp_failure_status"] == {"injected failure": 10}
    assert np.isfinite(result.states).all()
    assert result.summary["validity"]["status"] == "valid"


def test_both_qp_forms_give_the_same_step():
    # The condensed QP (DAQP) and the sparse one (HPIPM) are one QP: the same first input to
    # the solvers' tolerances (HPIPM's interior point stops at a relative 1e-8 or so).
    firsts = []
    for solver in ("daqp", "hpipm"):
        c = prepare(_scenario(qp_solver=solver), "c").law.controller
        x = c.trim.x.copy()
        x[0] += 0.05
        firsts.append(c.rotor_thrusts(1.0, x))  # t = 1 s: the north step enters the horizon
    assert np.abs(firsts[0] - firsts[1]).max() < 1e-5 * np.abs(firsts[0]).max()


def test_timing_in_the_summary_says_what_it_is():
    result = simulate(_scenario(duration=0.2), loop="python")
    n = result.summary["nmpc"]
    t = n["solve_time"]
    for part in ("total", "model_and_jacobians", "qp", "rest"):
        assert 0 < t[part]["median_ms"] <= t[part]["p99_ms"] <= t[part]["max_ms"]
    assert t["total"]["median_ms"] >= t["qp"]["median_ms"]
    assert 0 <= n["steps_over_control_period"] <= n["steps"] == 21
    assert "every control step" in t["what"]


def test_the_compiled_loop_is_refused_with_the_reason():
    with pytest.raises(UserError, match="compiled control loop"):
        simulate(_scenario(duration=0.05), loop="compiled")


@pytest.mark.parametrize("table, entry", [
    ({"nodes": 1}, "nmpc.nodes"), ({"nodes": 1.5}, "nmpc.nodes"),
    ({"horizon": -1.0}, "nmpc.horizon"), ({"horizon": 1e9}, "nmpc.horizon"),
    ({"tension_min": -0.1}, "nmpc.tension_min"), ({"qp_solver": "osqp"}, "nmpc.qp_solver"),
    ({"model": "no_such_model"}, "topology"), ({"q": {"spin": 1.0}}, "nmpc.q.spin"),
    ({"r": {"thrust": 0.0}}, "nmpc.r.thrust"), ({"typo": 1}, "nmpc.typo"),
    ({"parameters": {"load.mass": "heavy"}}, "nmpc.parameters.load.mass"),
])
def test_bad_nmpc_entries_are_named(table, entry):
    with pytest.raises(UserError) as err:
        parse(table, "f.toml")
    assert err.value.entry == entry or entry in str(err.value)


def test_offsets_that_are_not_the_hover_geometry_are_refused():
    raw = val.read_toml(TWO)
    raw["follower"][0]["offset"] = [0.0, 1.5, 0.0]
    with pytest.raises(UserError, match="hover geometry"):
        prepare(fl.validate(raw, TWO), "c")


def test_the_chain_maps_to_its_chord():
    plant = load_model("three_quad_k4", "c")
    model = load_model("three_quad", "c")
    p = plant.default_params
    trim = solve_trim(plant, params=p, root_position=(0.0, 0.0, -5.0))
    mapped = StateMap(plant, p, model, "t")(trim.x)
    hover = solve_trim(model, params=model.default_params, root_position=(0.0, 0.0, -5.0))
    # At hover every chain hangs straight: the rigid model's own hover state.
    assert np.allclose(mapped, hover.x, atol=1e-9)
    # The rigid model's quadrotors sit where the plant's do when the chains are straight.
    pos_p = plant.positions(trim.x, p)
    pos_m = model.positions(mapped, model.default_params)
    for q in model.layout.quadrotors:
        assert np.allclose(pos_m[model.layout.bodies.index(q)],
                           pos_p[plant.layout.bodies.index(q)], atol=1e-9)
    with pytest.raises(UserError, match="no cable of the plant|no body"):
        StateMap(load_model("two_quad", "c"), load_model("two_quad", "c").default_params,
                 model, "t")


@pytest.mark.parametrize("nodes, refresh", [(10, 1), (10, 2), (10, 3), (7, 4), (2, 2)])
def test_every_node_is_refreshed_within_refresh_steps(nodes, refresh):
    seen = [set(refreshed(nodes, refresh, step)) for step in range(refresh)]
    assert all(0 in s for s in seen)
    assert set().union(*seen) == set(range(nodes))
    assert all(len(refreshed(nodes, refresh, k)) == subset_size(nodes, refresh)
               for k in range(refresh))


def test_rotor_inputs_cover_every_quadrotor(hover_controller):
    c = hover_controller
    assert c.B_rotor.shape == (len(rotor_inputs(c.model)), 4 * len(c.layout.quadrotors))
