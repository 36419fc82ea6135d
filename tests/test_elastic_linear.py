"""Trim, linearization and the full-formation LQR on elastic cables (three_quad_k4_elastic)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import model

from slungload import linearize as lz
from slungload import trim
from slungload.cli import main
from slungload.control import formation_lqr as fl
from slungload.derive.errors import UserError
from slungload.elastic import spring_constants, stretch_slots
from slungload.rotation import quat_exp, quat_mul

ELASTIC = "three_quad_k4_elastic"
RIGID = "three_quad_k4"


def _param(m, name: str) -> float:
    return float(m.default_params[m.layout.param_names.index(name)])


def _stiff(m, cable_k: float) -> np.ndarray:
    """Parameters with every cable's total stiffness set to ``cable_k`` [N/m]."""
    p = m.default_params.copy()
    for i, n in enumerate(m.layout.param_names):
        if n.endswith(".stiffness"):
            p[i] *= cable_k / 200.0  # the shipped cables are 200 N/m
    return p


def _minimal_rhs(m, x0, z, u, p):
    """Exact dz/dt: attitude errors through the inverse right Jacobian, the rest as in x."""
    L = m.layout
    nb = len(L.bodies)
    x = lz.from_minimal(m, x0, z)
    xdot = m.rhs(0.0, x, u, p)
    out = np.empty_like(z)
    v0 = 3 + 4 * nb
    out[0:3] = x[v0:v0 + 3]
    for k in range(nb):
        d = z[3 + 3 * k:6 + 3 * k]
        a = np.linalg.norm(d)
        S = np.array([[0, -d[2], d[1]], [d[2], 0, -d[0]], [-d[1], d[0], 0]])
        Jinv = np.eye(3) + S / 2 + ((1 / a**2 - (1 + np.cos(a)) / (2 * a * np.sin(a))) * S @ S
                                    if a > 1e-8 else S @ S / 12)
        out[3 + 3 * k:6 + 3 * k] = Jinv @ x[v0 + 3 + 3 * k:v0 + 6 + 3 * k]
    out[3 + 3 * nb:] = xdot[v0:]
    return out


# --- trim --------------------------------------------------------------------------------------

@pytest.mark.parametrize("speed", [0.0, 2.0])
def test_trim_solves_the_stretches(speed):
    """Hover and level:2 reach 1e-10; every spring is taut, rates zero; hover equals hover_state;
    the three load joints together pull the load's weight (k s summed = m_load g)."""
    m = model(ELASTIC)
    L, p = m.layout, m.default_params
    tr = trim.solve_trim(m, (speed, 0.0, 0.0), tol=1e-10)
    assert tr.residual <= 1e-10
    s_slots, r_slots = stretch_slots(L)
    assert np.all(tr.x[s_slots] > 0) and not np.any(tr.x[r_slots])
    np.testing.assert_allclose(tr.x[s_slots], trim.hover_state(m, p)[s_slots], rtol=1e-9)
    k = spring_constants(L, p)[0]
    load = [i for i, s in enumerate(L.sliders) if L.joints[s.joint][1].startswith("load.")]
    assert len(load) == 3
    weight = _param(m, "load.mass") * _param(m, "g")
    np.testing.assert_allclose(np.sum(k[load] * tr.x[s_slots][load]), weight, rtol=1e-9)


def test_slack_spring_has_no_linearization():
    """A trim with a spring at s <= 0 sits on the kink of max(0, k s): refused, joint named."""
    m = model(ELASTIC)
    tr = trim.solve_trim(m)
    x = tr.x.copy()
    slot = m.layout.state_index("cable2_4.bottom.s")
    x[slot] = -1e-4
    bad = trim.Trim(tr.model, x, tr.u, tr.params, tr.velocity, tr.heading, tr.residual, 0)
    with pytest.raises(UserError, match=r"slack.*cable2_4\.bottom - load\.a2") as err:
        lz.linearize(m, bad)
    assert err.value.entry == "joint[4]" and "\n" not in str(err.value)
    x[slot] = 0.0  # exactly at the kink: still refused
    with pytest.raises(UserError, match="cable2_4.bottom"):
        lz.linearize(m, trim.Trim(tr.model, x, tr.u, tr.params, tr.velocity, 0.0, 0.0, 0))


# --- linearization -----------------------------------------------------------------------------

def test_elastic_linearization_is_the_minimal_dynamics():
    """A and B against central differences of the exact dz/dt at level:2 (quadrotors tilted).

    h = 1e-6 on every coordinate (stretches are 0.65-0.75 mm, so no spring goes slack); the
    spring law is piecewise linear, so the error is rounding: eps x ~1e3 m/s^2 (spring forces
    on 2.5 g links) / h ~ 1e-7, measured 4.5e-8 with entries up to 8e5 (k / m of a link).
    """
    m = model(ELASTIC)
    tr = trim.solve_trim(m, (2.0, 0.0, 0.0))
    lin = lz.linearize(m, tr)
    L = m.layout
    nz = 6 + 6 * len(L.bodies) + 2 * len(L.sliders)
    assert lin.A.shape == (nz, nz) and lin.state_names == lz.minimal_state_names(m)
    assert lin.state_names[-1] == L.state_names[-1] == "cable3_1.top.sdot"
    h = 1e-6
    A = np.column_stack([(_minimal_rhs(m, tr.x, h * e, tr.u, tr.params)
                          - _minimal_rhs(m, tr.x, -h * e, tr.u, tr.params)) / (2 * h)
                         for e in np.eye(nz)])
    B = np.column_stack([(_minimal_rhs(m, tr.x, np.zeros(nz), tr.u + h * e, tr.params)
                          - _minimal_rhs(m, tr.x, np.zeros(nz), tr.u - h * e, tr.params)) / (2 * h)
                         for e in np.eye(L.nu)])
    assert np.abs(lin.A).max() > 1e5  # the stiff link modes are in
    assert np.abs(lin.A - A).max() <= 1e-6
    assert np.abs(lin.B - B).max() <= 1e-6 * max(1.0, np.abs(lin.B).max())


def test_kinematic_outputs_see_the_stretches():
    """C rows of positions and velocities against differences of the kinematics; a stretch
    moves every body above it, so the quadrotor's height has stretch columns."""
    m = model(ELASTIC)
    tr = trim.solve_trim(m)
    names = ["quad1.z", "quad1.vz", "cable1_2.x", "load.theta"]
    lin = lz.linearize(m, tr, outputs=names)
    body = {n: m.layout.bodies.index(n.split(".")[0]) for n in names}
    h = 1e-6

    def y(z):
        x = lz.from_minimal(m, tr.x, z)
        pos, vel = m.kinematics(x, tr.params)[:2]
        return np.array([pos[body["quad1.z"], 2], vel[body["quad1.vz"], 2],
                         pos[body["cable1_2.x"], 0]])

    nz = lin.A.shape[0]
    C = np.column_stack([(y(h * e) - y(-h * e)) / (2 * h) for e in np.eye(nz)])
    np.testing.assert_allclose(lin.C[:3], C, atol=1e-8)
    s_cols = [lin.state_names.index(f"cable1_{j}.bottom.s") for j in range(1, 5)]
    assert np.allclose(lin.C[0, s_cols], -1.0)  # each stretch lifts quad1 by its own length


def test_bounce_mode_of_the_load_on_its_springs():
    """The load bouncing on its three cables.  Expected, independently: the vertical 1-D chain
    of one cable (a third of the load, four 2.5 g links, the quadrotor; five springs of
    5 x 200 N/m and 5 x 0.2 N s/m in series); roughly sqrt(k_total / m_red) with
    k_total = 600 N/m and m_red the load against the three free quadrotors (57.5 rad/s)."""
    m = model(ELASTIC)
    lin = lz.linearize(m, trim.solve_trim(m))
    w, V = np.linalg.eig(lin.A)
    iz = lin.state_names.index("load.vz")
    share = np.abs(V[iz]) / np.linalg.norm(V, axis=0)
    found = w[np.argmax(np.where(np.abs(w.imag) > 1.0, share, 0.0))]
    m_load, m_quad = _param(m, "load.mass"), _param(m, "quad1.mass")
    masses = np.array([m_load / 3, *[_param(m, f"cable1_{j}.mass") for j in range(1, 5)],
                       m_quad])
    k, c = spring_constants(m.layout, m.default_params)
    assert np.allclose(k, 1000.0) and np.allclose(c, 1.0)
    n = len(masses)
    lap = np.diag(np.r_[1.0, 2 * np.ones(n - 2), 1.0]) - np.eye(n, k=1) - np.eye(n, k=-1)
    chain = np.block([[np.zeros((n, n)), np.eye(n)],
                      [-1000.0 * lap / masses[:, None], -1.0 * lap / masses[:, None]]])
    ev = np.linalg.eigvals(chain)
    expected = min(ev[ev.imag > 1.0], key=abs)
    assert abs(found - expected) <= 1e-3 * abs(expected)  # measured 4e-6
    rough = np.sqrt(600.0 * (1 / m_load + 1 / (3 * m_quad)))
    assert abs(abs(found) - rough) <= 0.03 * rough  # the links' mass: measured 1.7 % low


def test_stiff_cables_approach_the_rigid_chain():
    """k = 1e6 N/m: every eigenvalue of the rigid three_quad_k4 below 200 rad/s has an elastic
    one within 1 % (measured 4e-7), the unstable hover modes included; the rest are spring
    modes far above."""
    el, rigid = model(ELASTIC), model(RIGID)
    tr = trim.solve_trim(el, params=_stiff(el, 1e6))
    assert tr.residual <= 1e-10
    we = np.linalg.eigvals(lz.linearize(el, tr).A)
    wr = np.linalg.eigvals(lz.linearize(rigid, trim.solve_trim(rigid)).A)
    slow_r, slow_e = wr[np.abs(wr) < 200], we[np.abs(we) < 200]
    assert len(slow_r) == len(slow_e) == len(wr)
    for lam in slow_r:
        assert np.min(np.abs(slow_e - lam)) <= 0.01 * max(abs(lam), 1.0)
    ur, ue = np.sort(wr.real[wr.real > 0.1]), np.sort(we.real[we.real > 0.1])
    assert len(ur) == len(ue) > 0 and np.allclose(ue, ur, rtol=0.01)
    assert np.abs(we).max() > 1e4  # the springs' own modes


def test_mode_summary_on_elastic_cables():
    """Balanced tolerances: the bounce is a stable, controllable mode, and only the twelve
    links' free spins are uncontrollable (with ||A|| = 1.5e6 as the scale, the bounce came out
    marginal and the spring modes uncontrollable). The stretches count as configuration."""
    m = model(ELASTIC)
    lin = lz.linearize(m, trim.solve_trim(m))
    modes = lin.modes()
    bounce = min((mo for mo in modes if abs(abs(mo.eigenvalue) - 56.5) < 1.0),
                 key=lambda mo: abs(mo.eigenvalue.imag - 56.485))
    assert bounce.kind == "stable" and bounce.uncontrollable == 0
    hidden = [mo for mo in modes if mo.uncontrollable]
    assert sum(mo.uncontrollable for mo in hidden) == 12
    assert all(name.endswith(".wz") for mo in hidden for name in mo.uncontrollable_states)
    assert any(name.endswith(".s") for mo in modes for name in mo.states)
    assert not any(name.endswith(".sdot") for mo in modes for name in mo.states)


def test_cli_linearizes_the_elastic_model(tmp_path, capsys):
    out = tmp_path / "x.npz"
    assert main(["linearize", ELASTIC, "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "A 132x132" in text and "unstable" in text and "wrote" in text
    back = lz.load(out)
    assert "cable1_1.top.s" in back.state_names and back.A.shape == (132, 132)


# --- the full-formation LQR --------------------------------------------------------------------

def test_formation_lqr_holds_hover_on_elastic_cables():
    """Stable on the controllable subspace (only the cable spins are not); from the trim the
    nonlinear model stays put; from 0.37 m off it comes back (RK4 at 0.5 ms: the stiffest
    spring modes are at |lam| ~ 1200/s)."""
    m = model(ELASTIC)
    p = m.default_params
    c = fl.design(m, position=np.zeros(3))
    assert c.closed_loop_eigenvalues.real.max() < -0.1
    assert c.lin.A.shape[0] - c.V.shape[1] == 2 * len(c.spins) == 24
    ref = {"vx": 0.0, "vy": 0.0, "vz": 0.0, "psi": 0.0}

    def fly(x, seconds, dt=0.01):
        for k in range(round(seconds / dt)):
            x = m.rk4(x, c.control(k * dt, x, ref), p, dt / 20, 20)
        return x

    assert np.abs(c.error(fly(c.trim.x.copy(), 1.0), np.zeros(3), 0.0)).max() < 1e-9
    c.reset(np.zeros(3))
    x = c.trim.x.copy()
    x[0:3] += [0.3, -0.2, 0.1]
    for i in m.layout.quaternion_slots[:4]:  # load and quadrotors tilted a little
        x[i:i + 4] = quat_mul(x[i:i + 4], quat_exp(np.array([0.02, -0.01, 0.0])))
    e0 = np.abs(c.error(x, np.zeros(3), 0.0)).max()
    x = fly(x, 4.0)
    assert np.all(np.isfinite(x))
    assert np.abs(c.error(x, np.zeros(3), 0.0)).max() < 0.2 * e0
    assert np.all(x[stretch_slots(m.layout)[0]] > 0)  # the springs stayed taut
