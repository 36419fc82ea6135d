"""Cables of K links (derive/segments.py): the split, K = 1 unchanged, errors, convergence."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from conftest import model, params_without, random_state
from scipy.optimize import brentq
from scipy.special import j0, j1, y0, y1
from test_conservation import _free_motion
from test_small_oscillation import our_minimal_jacobian, pendulum_params

from slungload import integrate
from slungload.derive import regen
from slungload.derive.errors import UserError
from slungload.derive.segments import split_inertia
from slungload.derive.spec import load_formation
from slungload.model.core import load_model
from slungload.state import joint_residuals, make_state
from slungload.trim import level_state

ROOT = Path(__file__).resolve().parent.parent


def test_one_segment_is_the_rigid_cable_bit_for_bit():
    for name in ("two_quad", "three_quad", "star:3"):
        plain = load_formation(name)
        assert load_formation(name, segments=1) == plain
        assert load_formation(name, segments=1).canonical_json() == plain.canonical_json()


def test_segments_key_one_in_a_file_changes_nothing(tmp_path):
    text = (ROOT / "derive" / "formations" / "two_quad.toml").read_text()
    path = tmp_path / "two_quad.toml"
    path.write_text(text.replace('name = "cable1"\nkind = "cable"',
                                 'name = "cable1"\nkind = "cable"\nsegments = 1'))
    assert "segments = 1" in path.read_text()
    assert load_formation(path).canonical_json() == load_formation("two_quad").canonical_json()


def test_split_conserves_mass_length_and_a_cylinders_inertia():
    """A straight chain of K pieces of a uniform cylinder is that cylinder (parallel axes)."""
    m, L, r, K = 0.01, 1.0, 0.004, 4
    inertia = np.diag([m * (3 * r * r + L * L) / 12] * 2 + [m * r * r / 2])
    f = load_formation("three_quad", segments=K)
    links = [b for b in f.bodies if b.name.startswith("cable1_")]
    assert [b.name for b in links] == ["cable1_1", "cable1_2", "cable1_3", "cable1_4"]
    assert sum(b.mass for b in links) == pytest.approx(0.01, rel=1e-15)
    assert sum(b.get("length") for b in links) == pytest.approx(1.0, rel=1e-15)
    piece = split_inertia(inertia, K)
    total = np.zeros((3, 3))
    for k in range(K):
        z = (k + 0.5) * L / K - L / 2
        d = np.array([0.0, 0.0, z])
        total += piece + m / K * (d @ d * np.eye(3) - np.outer(d, d))
    # Rounding only: the sums are exact in exact arithmetic.
    np.testing.assert_allclose(total, inertia, rtol=1e-12, atol=1e-18)
    # The thin default cable: its axial moment is split with the mass (same cross-section).
    assert links[0].inertia[2][2] == pytest.approx(1e-7 / K, rel=1e-9)


def test_expanded_formation_is_a_chain_per_cable():
    f = load_formation("three_quad_k4")
    assert f.name == "three_quad_k4" and f.source == "three_quad_k4"
    assert len(f.bodies) == 3 + 3 * 4 + 1 and len(f.joints) == 3 * (4 + 1)
    assert dict(f.segments)["cable2"] == ("cable2_1", "cable2_2", "cable2_3", "cable2_4")
    ends = {(j.a_body, j.a_point, j.b_body, j.b_point) for j in f.joints}
    assert ("quad1", "hook", "cable1_1", "top") in ends
    assert ("cable1_4", "bottom", "load", "a1") in ends
    assert ("cable1_2", "bottom", "cable1_3", "top") in ends
    assert f.canonical()["segments"]["cable1"] == ["cable1_1", "cable1_2", "cable1_3",
                                                    "cable1_4"]


@pytest.mark.parametrize("value, message", [
    ("0", "segments must be a whole number from 1 to 32, got 0"),
    ("2.5", "segments must be a whole number from 1 to 32, got 2.5"),
    ("true", "segments must be a whole number from 1 to 32, got True"),
    ('"4"', "segments must be a whole number from 1 to 32, got '4'"),
])
def test_bad_segments_name_the_file_and_entry(tmp_path, value, message):
    text = (ROOT / "derive" / "formations" / "two_quad.toml").read_text()
    path = tmp_path / "bad.toml"
    path.write_text(text.replace('name = "cable1"\nkind = "cable"',
                                 f'name = "cable1"\nkind = "cable"\nsegments = {value}'))
    with pytest.raises(UserError) as err:
        load_formation(path)
    assert str(err.value) == f"{path}: body (cable1).segments: {message}"


def test_a_link_name_that_is_taken_is_refused(tmp_path):
    path = tmp_path / "clash.toml"
    path.write_text(textwrap.dedent("""
        name = "clash"
        [[body]]
        name = "q"
        kind = "quadrotor"
        [[body]]
        name = "c"
        kind = "cable"
        segments = 2
        [[body]]
        name = "c_1"
        kind = "cable"
        [[body]]
        name = "load"
        kind = "load"
        attach = { a = [0, 0, 0], b = [0, 0.1, 0] }
        [[joint]]
        between = ["q.hook", "c.top"]
        [[joint]]
        between = ["c.bottom", "load.a"]
        [[joint]]
        between = ["c_1.top", "load.b"]
    """))
    with pytest.raises(UserError, match=r"clash.toml: body \(c\).segments: cannot split c into "
                       r"segments: body name\(s\) c_1 already taken"):
        load_formation(path)


def _pair_with_cable(tmp_path, cable: str, segments: int):
    text = (ROOT / "derive" / "formations" / "two_quad.toml").read_text()
    text = text.replace('name = "cable1"\nkind = "cable"',
                        f'name = "{cable}"\nkind = "cable"\nsegments = {segments}')
    path = tmp_path / "long.toml"
    path.write_text(text.replace('"cable1.', f'"{cable}.'))
    return path


def test_a_link_name_longer_than_a_name_is_refused(tmp_path):
    # 31 characters: a legal cable name, whose links "<cable>_10" would be 34.
    cable = "c" * 31
    path = _pair_with_cable(tmp_path, cable, 10)
    with pytest.raises(UserError) as err:
        load_formation(path)
    assert str(err.value).startswith(f"{path}: body ({cable}).segments: link name ")
    assert "more than the 32 a body name may have" in str(err.value)
    # At the limit: a 30-character cable's links "<cable>_9" have 32 characters, accepted.
    load_formation(_pair_with_cable(tmp_path, "c" * 30, 9))


def test_links_beyond_the_body_limit_are_refused(tmp_path):
    path = _pair_with_cable(tmp_path, "cable1", 32)
    load_formation(path)  # 2 quadrotors + 32 links + load + the other cable: within 64
    text = path.read_text().replace('name = "cable2"\nkind = "cable"',
                                    'name = "cable2"\nkind = "cable"\nsegments = 32')
    path.write_text(text)
    with pytest.raises(UserError, match=r"long.toml: segments: splitting the cables \(cable1 = "
                       r"32, cable2 = 32\) gives 67 bodies, more than the 64"):
        load_formation(path)


@pytest.mark.slow
def test_cli_segments_override_writes_a_k_model(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "slungload.cli", "derive", "star:1",
                           "--segments", "2", "--out", str(tmp_path)], cwd=ROOT,
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    m = load_model("star1_k2", "numpy", root=tmp_path)
    assert m.layout.bodies == ("load", "quad1", "cable1_1", "cable1_2")
    assert m.spec["segments"] == {"cable1": ["cable1_1", "cable1_2"]}
    bad = subprocess.run([sys.executable, "-m", "slungload.cli", "derive", "--all",
                          "--segments", "2", "--out", str(tmp_path)], cwd=ROOT,
                         capture_output=True, text=True)
    assert bad.returncode == 2 and "--segments applies to named targets" in bad.stderr


# --------------------------------------------------------------------------------------------
# Convergence of star:1's pendulum towards the continuous heavy cable


def continuous_frequencies(g: float, rho: float, length: float, tip: float,
                           upto: float) -> list[float]:
    """Transverse frequencies of a uniform heavy cable with a tip mass, top fixed (rad/s).

    With s the height above the tip and sigma = s + tip/rho, the tension is rho g sigma and
    small swings y obey d/dsigma(g sigma y') + w^2 y = 0: y = A J0(z) + B Y0(z) with
    z = 2 w sqrt(sigma/g). The top is fixed: y = 0 at sigma_0 + L. The tip (tension tip g,
    horizontal pull tip g y') obeys -tip w^2 y = tip g y': w^2 y + g y' = 0 at
    sigma_0 = tip/rho, with dy/dsigma = -(A J1 + B Y1) w / sqrt(g sigma). The roots of the
    2x2 determinant, bracketed on a fine grid, are the frequencies.
    """
    s0 = tip / rho

    def det(w: float) -> float:
        zt, zb = 2 * w * np.sqrt((s0 + length) / g), 2 * w * np.sqrt(s0 / g)
        k = w / np.sqrt(g * s0)
        return (j0(zt) * (w * w * y0(zb) - g * k * y1(zb))
                - y0(zt) * (w * w * j0(zb) - g * k * j1(zb)))

    grid = np.linspace(0.5, upto, 4000)
    d = [det(w) for w in grid]
    return [brentq(det, a, b) for a, b, da, db in zip(grid, grid[1:], d, d[1:], strict=False)
            if da * db < 0]


@pytest.fixture(scope="module")
def star1_chains(tmp_path_factory):
    root = tmp_path_factory.mktemp("chains")
    regen.derive_targets(["star1_k2", "star1_k4", "star1_k8"], root, echo=False)
    return root


def pendulum_modes(model) -> np.ndarray:
    """Lowest two distinct swing frequencies of star:1 with a fixed pivot (rad/s)."""
    names = model.layout.param_names
    # The quadrotor scaled by 1e6 is the fixed pivot (tests/test_small_oscillation.py); the
    # load hangs from its centre so that it is a point mass, like the continuous model's tip.
    p = pendulum_params(names, model.default_params, **{"load.a1.z": 0.0})
    pv = np.array([p[n] for n in names])
    u = model.zero_input()
    u[model.layout.input_index("quad1.thrust")] = p["g"] * sum(
        v for n, v in p.items() if n.endswith(".mass"))
    A, acc = our_minimal_jacobian(model, level_state(model), u, pv)
    assert np.abs(acc).max() < 1e-12  # an equilibrium
    ev = np.linalg.eigvals(A)
    # Each swing comes twice (north and east); the pivot's own modes are below 0.5 rad/s.
    return np.unique(np.round(np.sort(ev.imag[ev.imag > 0.5]), 6))[:2]


@pytest.mark.slow
def test_pendulum_frequency_converges_to_the_continuous_cable(star1_chains):
    """The swing of star:1 tends to the heavy-cable value as K grows (second order in 1/K)."""
    g, m_c, L, m_L = 9.81, 0.01, 1.0, 0.2
    exact = continuous_frequencies(g, m_c / L, L, m_L, 60.0)
    slow = {1: pendulum_modes(load_model("star1", "numpy"))[0]}
    fast = {}
    for k in (2, 4, 8):
        modes = pendulum_modes(load_model(f"star1_k{k}", "numpy", root=star1_chains))
        slow[k], fast[k] = modes
    err_slow = {k: abs(v - exact[0]) for k, v in slow.items()}
    err_fast = {k: abs(v - exact[1]) for k, v in fast.items()}
    assert err_slow[1] > err_slow[2] > err_slow[4] > err_slow[8]
    # The fixed pivot is off by 1.2e-6 relative (test_small_oscillation.py) and the slow mode
    # of K = 8 by 1e-6 more; 3e-6 catches a wrong link mass or length (1e-3 and more).
    assert err_slow[8] / exact[0] < 3e-6
    # The chain's first own mode only exists for K >= 2; its error falls 4x per doubling of
    # K (second order); 1 % at K = 8 (measured 0.65 %).
    assert err_fast[2] > err_fast[4] > err_fast[8]
    assert 3.0 < err_fast[4] / err_fast[8] < 5.0
    assert err_fast[8] / exact[1] < 0.01


# --------------------------------------------------------------------------------------------
# The shipped chain model three_quad_k4: energy, joints, hover


def test_energy_is_conserved_with_four_links(rng):
    """Free motion of three_quad_k4 (16 bodies): the drift is rounding only, as for K = 1."""
    m = model("three_quad_k4")
    p = params_without(m, drag=False)
    _, states = _free_motion(m, rng, 1.5, p, samples=16)
    energy = np.array([m.energy(x, p) for x in states])
    kinetic = np.array([m.energy_parts(x, p)[0] for x in states])
    # Same bound and reason as test_conservation.py: DOP853 at 1e-13 drifts ~1e-12 of the
    # kinetic energy; a wrong link inertia or joint term drifts by percent.
    assert np.abs(energy - energy[0]).max() / kinetic.max() <= 1e-9


def test_link_joints_coincide_along_a_trajectory(rng):
    m = model("three_quad_k4")
    p = m.default_params
    x0 = random_state(m, rng, spin=1.0)
    # Random thrusts and torques; external forces on 2.5 g links would whip the chain faster
    # than a fixed step follows.
    u = rng.normal(size=m.layout.nu) * np.array([n.rsplit(".", 1)[1] in ("thrust", "tx", "ty",
                                                                         "tz")
                                                 for n in m.layout.input_names])
    states = integrate.integrate_fixed(m, x0, lambda t: u, p, np.linspace(0, 1, 11), 5e-4)
    worst = max(joint_residuals(m, x, p).max() for x in states)
    assert len(m.layout.joints) == 15
    # Minimal coordinates: joints meet by construction; only rounding on ~10 m positions.
    assert worst <= 1e-12


def test_hover_with_links_is_an_equilibrium():
    """Each quadrotor lifts itself, its four links and a third of the load, all level."""
    m = model("three_quad_k4")
    L = m.layout
    value = dict(zip(L.param_names, m.default_params, strict=True))
    x = make_state(m, (0, 0, -10))
    u = np.zeros(L.nu)
    for q, k in zip(L.quadrotors, (1, 2, 3), strict=True):
        share = value[f"{q}.mass"] + sum(value[f"cable{k}_{j}.mass"] for j in (1, 2, 3, 4))
        u[L.input_index(f"{q}.thrust")] = (share + value["load.mass"] / 3) * value["g"]
    vel = slice(3 + 4 * len(L.bodies), L.nx)
    # As in test_hover_and_joints.py: forces of ~10 N cancel to rounding.
    assert np.abs(m.rhs(0, x, u, m.default_params)[vel]).max() <= 1e-10
    u[L.input_index("quad1.thrust")] *= 1.01
    assert np.abs(m.rhs(0, x, u, m.default_params)[vel]).max() > 1e-3


def test_expanded_spec_reads_back_as_it_was():
    """The lock's canonical spec of a chain model validates to the same formation (models are
    rebuilt from it), and a bad segments table is one clear error."""
    from slungload.derive.spec import validate

    f = load_formation("three_quad_k4")
    again = validate(f.canonical(), "lock")
    assert again.canonical_json() == f.canonical_json() and again.segments == f.segments
    raw = f.canonical()
    raw["segments"]["cable1"] = ["cable1_1", "quad1"]
    with pytest.raises(UserError,
                       match=r"^lock: segments.cable1\[1\]: 'quad1' is not a cable body$"):
        validate(raw, "lock")
