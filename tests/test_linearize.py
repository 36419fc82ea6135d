r"""Linearization around trims: Jacobians, minimal coordinates, export, and physics checks.

Hand derivation for the star1 hover eigenvalues (test_star1_heavy_quad_pendulum_frequencies)
--------------------------------------------------------------------------------------------
star1 is quadrotor - cable - load.  The quadrotor is free, so its hook is not a fixed pivot;
the limit that can be done by hand makes the quadrotor very heavy: scale its mass and inertia
by ``S`` (1e6).  Its thrust still equals the whole weight, so it hovers, and it barely moves
while the cable and load swing: the hook becomes a fixed pivot as ``S -> inf``.

In one vertical plane let ``a`` be the cable's angle from the vertical and ``b`` the angle of
the load's body axis (the line from its attach point to its centre, ``load.a1 = (0, 0, -R)``).
Cable: uniform rod, mass ``m_c``, length ``L``, inertia ``I_c`` about its centre (the
transverse one, ``cable1.Iyy`` for swings in the x-z plane).  Load: mass ``m_L``, inertia ``I_L``
about its centre.  For small angles the horizontal positions are ``(L/2) a`` (cable centre) and
``L a + R b`` (load centre); the heights below the pivot are ``(L/2) cos a`` and
``L cos a + R cos b``.  So

    T = 1/2 (I_c + m_c L^2 / 4) a'^2 + 1/2 I_L b'^2 + 1/2 m_L (L a' + R b')^2
    V = g (m_c / 2 + m_L) L (1 - cos a) + g m_L R (1 - cos b)

and the linear equations are ``M q'' + K q = 0``, ``q = (a, b)``, with

    M = [[I_c + m_c L^2/4 + m_L L^2, m_L L R], [m_L L R, I_L + m_L R^2]]
    K = diag(g L (m_c/2 + m_L), g m_L R).

The frequencies solve ``det(K - w^2 M) = 0``: ``det(M) w^4 - (M11 K22 + M22 K11) w^2 +
K11 K22 = 0``.  Table 1 (m_c 0.01 kg, I_c 8.3e-4 kg m^2, L 1 m, m_L 0.2 kg, I_L 0.02 kg m^2,
R 0.5 m, g 9.81): w = 2.5081 and 8.6073 rad/s, each twice in A (x-z and y-z planes).

With the load attached at its centre (R = 0) the load's rotation decouples (isotropic inertia,
force through the centre) and one compound pendulum remains:
``w^2 = g L (m_c/2 + m_L) / (I_c + m_c L^2/4 + m_L L^2)`` (3.1449 rad/s).

The finite quadrotor shifts the modes by O(1/S): the pivot recoils by the pendulum-to-quadrotor
mass ratio and the hook's pull (0.05 m below the centre of mass) tilts the quadrotor and its
thrust.  The test checks the 1/S law itself: the deviation shrinks 100-fold from S = 1e4 to
S = 1e6.  The real (light) quadrotor of Table 1 changes the modes a lot (4.53 and 8.79 rad/s,
and an unstable 0.39 +- 0.74i pair): that case is checked against an independent planar
Lagrangian model (test_free_quadrotor_planar_modes).
"""

import math

import numpy as np
import pytest
import scipy.io
import sympy as sp
from conftest import model, random_state

from slungload import linearization_io as lio
from slungload import linearize as lz
from slungload import modes, trim
from slungload.cli import main
from slungload.control.formation_lqr import (
    controllable_subspace,
    rotor_inputs,
    uncontrollable_modes,
)
from slungload.derive.errors import UserError
from slungload.model.core import load_model

# --------------------------------------------------------------------------------------------
# 1. The generated Jacobians against central differences of the right-hand side
# --------------------------------------------------------------------------------------------
# Step h = 1e-5 (times max(1, |x_j|)): truncation error ~h^2 |f'''| ~ 1e-10 x O(100), rounding
# ~eps |f| / h ~ 1e-16 x O(100) / 1e-5 = 1e-9; measured worst 2.7e-9 (relative to the row's
# largest entry).  1e-7 leaves 37x margin and catches any wrong term (O(1) of the row).
FD_STEP = 1e-5
FD_RTOL = 1e-7
# Cable spin rows: the torque about a cable's own axis is identically zero (AD gives exact
# zeros) but is evaluated as a sum of ~1 N m terms divided by the axial inertia 1e-7 kg m^2, so
# the differences carry rounding noise eps * 1 / 1e-7 / h ~ 1e-4 at worst (measured 1.5e-7).
SPIN_ATOL = 1e-4


def _fd_jacobians(m, x, u, p):
    hx = FD_STEP * np.maximum(1.0, np.abs(x))
    jx = np.column_stack([(m.rhs(0, x + hx[j] * e, u, p) - m.rhs(0, x - hx[j] * e, u, p))
                          / (2 * hx[j]) for j, e in enumerate(np.eye(len(x)))])
    hu = FD_STEP * np.maximum(1.0, np.abs(u))
    ju = np.column_stack([(m.rhs(0, x, u + hu[j] * e, p) - m.rhs(0, x, u - hu[j] * e, p))
                          / (2 * hu[j]) for j, e in enumerate(np.eye(len(u)))])
    return jx, ju


@pytest.mark.parametrize("backend",
                         [pytest.param("c", marks=pytest.mark.needs_cc), "casadi", "numpy"])
@pytest.mark.parametrize("name", ["star1", "star2", "star3", "star4", "two_quad"])
def test_jacobians_match_central_differences(name, backend, rng):
    m = model(name, backend)
    L = m.layout
    spin = [L.state_index(f"{b}.wz") for b in L.bodies if L.kinds[b] == "cable"]
    other = np.setdiff1d(np.arange(L.nx), spin)
    for _ in range(2):
        x = random_state(m, rng, spin=2.0, speed=2.0)
        u = rng.normal(size=L.nu)
        p = m.default_params
        jx, ju = m.jacobians(x, u, p)
        fx, fu = _fd_jacobians(m, x, u, p)
        J, F = np.hstack([jx, ju]), np.hstack([fx, fu])
        scale = np.maximum(np.abs(J).max(axis=1), 1.0)[:, None]
        assert np.max(np.abs(J - F)[other] / scale[other]) <= FD_RTOL
        assert np.max(np.abs(J - F)[spin]) <= SPIN_ATOL
        assert np.all(J[spin] == 0.0)  # axisymmetric cable: no torque about its axis at all


# --------------------------------------------------------------------------------------------
# 2. The minimal-coordinate linearization against the exact minimal dynamics
# --------------------------------------------------------------------------------------------
def _skew(v):
    return np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


def _right_jacobian_inverse(th):
    """J_r^-1 of SO(3): with R = R0 Exp(th) and R' = R [w]x, th' = J_r^-1(th) w."""
    a = np.linalg.norm(th)
    S = _skew(th)
    if a < 1e-8:
        return np.eye(3) + S / 2 + S @ S / 12
    return np.eye(3) + S / 2 + (1 / a**2 - (1 + math.cos(a)) / (2 * a * math.sin(a))) * S @ S


def _minimal_rhs(m, x0, z, u, p):
    """Exact dz/dt at z: positions from velocities, attitude errors through J_r^-1."""
    L = m.layout
    nb = len(L.bodies)
    x = lz.from_minimal(m, x0, z)
    xdot = m.rhs(0.0, x, u, p)
    out = np.empty_like(z)
    v0 = 3 + 4 * nb
    out[0:3] = x[v0:v0 + 3]
    for k in range(nb):
        w = x[v0 + 3 + 3 * k:v0 + 6 + 3 * k]
        out[3 + 3 * k:6 + 3 * k] = _right_jacobian_inverse(z[3 + 3 * k:6 + 3 * k]) @ w
    out[3 + 3 * nb:] = xdot[v0:]
    return out


def _check_against_minimal_fd(m, tr, tol=1e-7):
    lin = lz.linearize(m, tr)
    nz = lin.A.shape[0]
    h = 1e-6
    # h = 1e-6 on attitude errors of O(1) and rates: truncation ~1e-12 x O(100), rounding
    # ~1e-16 x O(100) / 1e-6 = 1e-8; tolerance 1e-7 of the largest entry (A has entries ~60).
    A = np.column_stack([(_minimal_rhs(m, tr.x, h * e, tr.u, tr.params)
                          - _minimal_rhs(m, tr.x, -h * e, tr.u, tr.params)) / (2 * h)
                         for e in np.eye(nz)])
    B = np.column_stack([(_minimal_rhs(m, tr.x, np.zeros(nz), tr.u + h * e, tr.params)
                          - _minimal_rhs(m, tr.x, np.zeros(nz), tr.u - h * e, tr.params)) / (2 * h)
                         for e in np.eye(m.layout.nu)])
    scale = max(1.0, np.abs(lin.A).max())
    assert np.abs(lin.A - A).max() <= tol * scale
    assert np.abs(lin.B - B).max() <= tol * max(1.0, np.abs(lin.B).max())
    return lin


@pytest.mark.parametrize("name,velocity", [("three_quad", (3.0, 1.0, -0.5)), ("star1", (6, 0, 0)),
                                           ("two_quad", (0, 0, 0))])
def test_linearization_is_the_minimal_dynamics(name, velocity):
    """A and B equal central differences of the exact dynamics of z (attitude errors move by
    J_r^-1(dth) w), at tilted level-flight trims where q_trim is not the identity."""
    m = model(name)
    lin = _check_against_minimal_fd(m, trim.solve_trim(m, velocity))
    assert lin.A.shape == (6 + 6 * len(m.layout.bodies),) * 2
    assert lin.state_names == lz.minimal_state_names(m)


def test_linearization_away_from_equilibrium(rng):
    """The chain rule T (df/dx) P is the exact first-order model at any state, rates included
    (the -1/2 [w]x term of the attitude kinematics comes out of the quaternion map)."""
    m = model("two_quad")
    x = random_state(m, rng, spin=1.5)
    u = rng.normal(size=m.layout.nu)
    fake = trim.Trim("two_quad", x, u, m.default_params, np.zeros(3), 0.0, np.inf, 0)
    _check_against_minimal_fd(m, fake)


def test_minimal_map_round_trip(rng):
    m = model("star3")
    x0 = random_state(m, rng)
    z = 0.3 * rng.normal(size=6 + 6 * len(m.layout.bodies))
    np.testing.assert_allclose(lz.to_minimal(m, x0, lz.from_minimal(m, x0, z)), z, atol=1e-13)


def test_kinematic_outputs_match_differences():
    """C rows for body positions, velocities and Euler angles against central differences of
    the model's kinematics (h = 1e-6: smooth maps of O(1), error ~1e-12; tolerance 1e-9)."""
    from slungload.rotation import quat_to_euler

    m = model("two_quad")
    tr = trim.level_flight(m, (2.0, 1.0, 0.0))
    outs = ["quad2.x", "quad2.y", "quad1.z", "cable1.vx", "quad2.vz", "load.vy", "quad1.phi",
            "cable2.theta", "quad2.psi", "load.thy", "quad1.wz"]
    lin = lz.linearize(m, tr, outputs=outs)
    L = m.layout

    def y(z):
        x = lz.from_minimal(m, tr.x, z)
        pos, vel = m.kinematics(x, tr.params)
        k = {b: i for i, b in enumerate(L.bodies)}
        eul = {b: quat_to_euler(x[L.state_index(f"{b}.qw"):][:4]) for b in L.bodies}
        zz = dict(zip(lz.minimal_state_names(m), z, strict=True))
        return np.array([pos[k["quad2"], 0], pos[k["quad2"], 1], pos[k["quad1"], 2],
                         vel[k["cable1"], 0], vel[k["quad2"], 2], vel[k["load"], 1],
                         eul["quad1"][0], eul["cable2"][1], eul["quad2"][2], zz["load.thy"],
                         zz["quad1.wz"]])

    nz = lin.A.shape[0]
    h = 1e-6
    C = np.column_stack([(y(h * e) - y(-h * e)) / (2 * h) for e in np.eye(nz)])
    np.testing.assert_allclose(lin.C, C, rtol=0, atol=1e-9)
    assert lin.output_names == tuple(outs)
    assert not lin.D.any()
    with pytest.raises(UserError, match="unknown output"):
        lz.linearize(m, tr, outputs=["quad9.x"])


# --------------------------------------------------------------------------------------------
# 3. Export: files load back and match the Python API
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("fmt", ["npz", "mat", "json"])
def test_export_round_trip(fmt, tmp_path):
    m = model("three_quad")
    lin = lz.linearize(m, trim.level_flight(m, 2.5), outputs=["quad1.x", "load.psi"])
    path = lin.save(tmp_path / f"lin.{fmt}")
    back = lz.load(path)
    for key in ("A", "B", "C", "D", "x_trim", "u_trim", "params", "velocity"):
        np.testing.assert_array_equal(getattr(back, key), getattr(lin, key), err_msg=key)
    for key in ("state_names", "input_names", "output_names", "model", "heading",
                "x_trim_names", "param_names", "trim_residual", "overrides"):
        assert getattr(back, key) == getattr(lin, key), key
    # The names are the model's, one per value.
    assert back.param_names == m.layout.param_names and len(back.params) == len(m.default_params)
    assert back.x_trim_names == m.layout.state_names and len(back.x_trim) == m.layout.nx
    # The mode table and its words come back as written.
    raw = lio.read(path)
    assert modes.from_columns(raw) == lin.modes()
    assert raw["mode_summary"] == lin.describe()


@pytest.mark.parametrize("fmt", ["npz", "mat", "json"])
def test_export_records_overrides(fmt, tmp_path):
    m = model("two_quad")
    lin = lz.linearize(m, trim.hover(m, m.param_vector({"load.mass": 0.3, "cable2.length": 1.5})),
                       overrides={"load.mass": 0.3, "cable2.length": 1.5})
    back = lz.load(lin.save(tmp_path / f"o.{fmt}"))
    assert back.overrides == {"load.mass": 0.3, "cable2.length": 1.5}
    assert back.params[back.param_names.index("load.mass")] == 0.3


def test_mat_file_is_plain_matlab(tmp_path):
    """What MATLAB/Octave see: double matrices and cell arrays of strings."""
    m = model("star2")
    lin = lz.linearize(m, trim.hover(m))
    lin.save(tmp_path / "s.mat")
    d = scipy.io.loadmat(tmp_path / "s.mat")
    np.testing.assert_array_equal(d["A"], lin.A)
    assert d["A"].dtype == np.float64 and d["B"].shape == lin.B.shape
    assert d["state_names"].shape == (len(lin.state_names), 1)
    assert [str(c[0][0]) for c in d["state_names"]] == list(lin.state_names)
    # Parameter and trim names are cell arrays of char arrays too, beside their values.
    for names, values in (("param_names", "params"), ("x_trim_names", "x_trim")):
        assert d[names].shape == (d[values].size, 1) and d[names].dtype == object
    assert [str(c[0][0]) for c in d["param_names"]] == list(m.layout.param_names)
    assert d["mode_kind"].shape == (d["mode_real"].size, 1)


def test_statespace():
    import control

    m = model("star1")
    lin = lz.linearize(m, trim.hover(m))
    sys = lin.statespace()
    assert isinstance(sys, control.StateSpace)
    np.testing.assert_array_equal(sys.A, lin.A)
    np.testing.assert_array_equal(sys.B, lin.B)
    assert sys.state_labels == [n.replace(".", "_") for n in lin.state_names]
    assert sys.input_labels[0] == "quad1_thrust"
    assert len(set(sys.state_labels)) == len(sys.state_labels)


@pytest.mark.needs_cc
def test_cli_writes_what_the_api_computes(tmp_path, capsys):
    out = tmp_path / "star2.mat"
    assert main(["linearize", "star:2", "--trim", "level:3", "--out", str(out)]) == 0
    assert "wrote" in capsys.readouterr().out
    m = load_model("star2", "c")
    lin = lz.linearize(m, trim.level_flight(m, 3.0))
    back = lz.load(out)
    np.testing.assert_array_equal(back.A, lin.A)
    np.testing.assert_array_equal(back.B, lin.B)
    assert back.state_names == lin.state_names
    out = tmp_path / "tq.json"
    assert main(["linearize", "two_quad", "--trim", "hover", "--format", "json", "--out",
                 str(out), "--outputs", "quad1.x,load.psi"]) == 0
    assert lz.load(out).C.shape == (2, lz.load(out).A.shape[0])


@pytest.mark.parametrize("argv,message", [
    (["star77"], "no generated model"),
    (["star2", "--trim", "level:fast"], "--trim"),
    (["star2", "--trim", "sideways"], "--trim"),
    (["star2", "--heading", "north"], "--heading"),
    (["star2", "--outputs", "load.banana"], "unknown output"),
    (["star1", "--trim", "level:400"], "thrust"),
])
def test_cli_user_errors(argv, message, tmp_path, capsys):
    out = tmp_path / "x.npz"
    assert main(["linearize", *argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    # Without a compiler the c backend also says, once, that it falls back to casadi.
    err = "\n".join(line for line in err.splitlines() if "using the casadi backend" not in line)
    assert message in err and "\n" not in err and "Traceback" not in err
    assert not out.exists()


def test_cli_unknown_suffix(tmp_path, capsys):
    assert main(["linearize", "star2", "--out", str(tmp_path / "x.txt")]) == 2
    assert "--format" in capsys.readouterr().err


# --------------------------------------------------------------------------------------------
# 4. Physics: pendulum modes at hover
# --------------------------------------------------------------------------------------------
def double_pendulum(g, m_c, I_c, L, m_L, I_L, R):
    """(slow, fast) frequencies of the cable-load double pendulum (module docstring)."""
    M11, M12, M22 = I_c + m_c * L**2 / 4 + m_L * L**2, m_L * L * R, I_L + m_L * R**2
    K11, K22 = g * L * (m_c / 2 + m_L), g * m_L * R
    a, b, c = M11 * M22 - M12**2, M11 * K22 + M22 * K11, K11 * K22
    d = math.sqrt(b * b - 4 * a * c)
    return math.sqrt((b - d) / (2 * a)), math.sqrt((b + d) / (2 * a))


def _heavy(m, S, **extra):
    p = {n: v for n, v in zip(m.layout.param_names, m.default_params, strict=True)}
    over = {f"quad1.{k}": p[f"quad1.{k}"] * S for k in ("mass", "Ixx", "Iyy", "Izz")}
    over.update(extra)
    return m.param_vector(over), {**p, **over}


def _oscillations(m, params, floor=1.0):
    lin = lz.linearize(m, trim.hover(m, params, max_thrust=None))
    ev = np.linalg.eigvals(lin.A)
    return np.sort(ev.imag[ev.imag > floor]), ev


def test_star1_heavy_quad_pendulum_frequencies():
    m = model("star1")
    params, p = _heavy(m, 1e6)
    R = -p["load.a1.z"]
    assert p["load.a1.x"] == p["load.a1.y"] == 0 and R > 0
    assert p["cable1.Ixx"] == p["cable1.Iyy"] and p["load.Ixx"] == p["load.Iyy"]
    slow, fast = double_pendulum(p["g"], p["cable1.mass"], p["cable1.Iyy"], p["cable1.length"],
                                 p["load.mass"], p["load.Iyy"], R)
    ours, ev = _oscillations(m, params)
    # Two planes, two modes: exactly four oscillatory eigenvalues above 1 rad/s.
    assert len(ours) == 4
    # S = 1e6: the finite quadrotor moves the slow mode by 1.2e-6 (1.19/S), the fast one by
    # 2e-8; 1e-5 is 8x the former and fails for any wrong inertia or lever term (dropping I_c
    # moves them by 8e-4 and 6e-3).
    np.testing.assert_allclose(ours, [slow, slow, fast, fast], rtol=1e-5)
    # Undamped in the limit: the heavy quadrotor's drag (0.1 N s/m on 6.5e5 kg) is negligible.
    assert np.abs(ev[np.abs(ev.imag) > 1].real).max() <= 1e-6

    # The limit is approached like 1/S (the finite-quadrotor correction, module docstring).
    dev = {}
    for S in (1e4, 1e6):
        dev[S] = _oscillations(m, _heavy(m, S)[0])[0][0] / slow - 1
    assert 50 <= dev[1e4] / dev[1e6] <= 200


def test_star1_load_at_its_centre_is_one_compound_pendulum():
    """R = 0: one swing frequency per plane, w^2 = g L (m_c/2 + m_L) / (I_c + m_c L^2/4 +
    m_L L^2); the load's rotation decouples and leaves no oscillation."""
    m = model("star1")
    params, p = _heavy(m, 1e6, **{"load.a1.z": 0.0})
    L, m_c, m_L = p["cable1.length"], p["cable1.mass"], p["load.mass"]
    w = math.sqrt(p["g"] * L * (m_c / 2 + m_L) / (p["cable1.Iyy"] + m_c * L**2 / 4 + m_L * L**2))
    ours, _ = _oscillations(m, params)
    np.testing.assert_allclose(ours, [w, w], rtol=1e-5)


@pytest.mark.parametrize("name", ["two_quad", "three_quad", "star4"])
def test_heavy_quads_parallel_swing(name):
    """n heavy quadrotors (fixed hooks) over attach points at the load's centre height whose
    centroid is the centre of mass: the n cables can swing in parallel with the load
    translating without turning (the horizontal cable pulls act at the centre's height and,
    tensions being equal, have no net moment).  One angle a: kinetic energy
    1/2 [n (I_c + m_c L^2/4) + m_L L^2] a'^2, potential g L (n m_c/2 + m_L)(1 - cos a), so
    w^2 = g L (n m_c/2 + m_L) / (n (I_c + m_c L^2/4) + m_L L^2), in both horizontal
    directions (two_quad 3.1573 rad/s, three_quad 3.1692, star4 3.1808)."""
    m = model(name)
    L = m.layout
    p = dict(zip(L.param_names, m.default_params, strict=True))
    S = 1e6
    over = {f"{q}.{k}": p[f"{q}.{k}"] * S for q in L.quadrotors
            for k in ("mass", "Ixx", "Iyy", "Izz")}
    n = len(L.quadrotors)
    cables = [b for b in L.bodies if L.kinds[b] == "cable"]
    m_c, I_c, Lc = (p[f"cable1.{k}"] for k in ("mass", "Ixx", "length"))
    assert all(p[f"{c}.{k}"] == p[f"cable1.{k}"] for c in cables
               for k in ("mass", "Ixx", "Iyy", "length"))
    a = np.array([[p[f"load.a{k}.{c}"] for c in "xyz"] for k in range(1, n + 1)])
    assert np.abs(a[:, 2]).max() == 0 and np.abs(a.mean(axis=0)).max() < 1e-12
    w = math.sqrt(p["g"] * Lc * (n * m_c / 2 + p["load.mass"])
                  / (n * (I_c + m_c * Lc**2 / 4) + p["load.mass"] * Lc**2))
    ours, _ = _oscillations(m, m.param_vector(over))
    # Exactly two eigenvalues at the hand value (x and y swings); 1e-5 relative as for star1
    # (finite-S shifts ~1e-6), while the other modes are > 10 % away.
    assert np.sum(np.abs(ours / w - 1) <= 1e-5) == 2
    assert np.sort(np.abs(ours / w - 1))[2] > 0.1


def planar_modes(load, branches, g, plane_inertia):
    """Eigenvalues of an independent planar Lagrangian model (SymPy), free quadrotors included.

    Root load at (Y, Z) with angle beta; per branch a cable (angle th) hanging from the load
    point ``a`` (in-plane body coordinates, second one down) and a quadrotor (angle ph, hook
    ``d`` below its centre) with constant thrust ``T`` along its body "down" axis (upwards)
    and drag ``-k v``.  Angles rotate (h, v) by [[c, -s], [s, c]].
    """
    n = len(branches)
    Y, Z, be = sp.symbols("Y Z beta")
    th = sp.symbols(f"th0:{n}")
    ph = sp.symbols(f"ph0:{n}")
    q = [Y, Z, be, *th, *ph]

    def rot(a, v):
        return sp.Matrix([sp.cos(a) * v[0] - sp.sin(a) * v[1], sp.sin(a) * v[0] + sp.cos(a) * v[1]])

    P = sp.Matrix([Y, Z])
    bodies = [(P, 2, load["mass"], load[plane_inertia])]
    thrusters = []
    for k, br in enumerate(branches):
        attach = P + rot(be, br["a"])
        bodies.append((attach - rot(th[k], (0, br["L"] / 2)), 3 + k, br["m_c"], br["I_c"]))
        top = attach - rot(th[k], (0, br["L"]))
        quad = top - rot(ph[k], (0, br["d"]))
        bodies.append((quad, 3 + n + k, br["m_q"], br["I_q"]))
        thrusters.append((quad, ph[k], br["T"], br["k"]))
    zero = dict.fromkeys(q, 0)
    nq = len(q)
    M = np.zeros((nq, nq))
    V = 0
    for pos, ang, mass, inertia in bodies:
        J = np.array(pos.jacobian(q).subs(zero), dtype=float)
        M += mass * J.T @ J
        M[ang, ang] += inertia
        V += -mass * g * pos[1]
    K = np.array(sp.hessian(V, q).subs(zero), dtype=float)
    D = np.zeros((nq, nq))
    grad = sp.Matrix([V]).jacobian(q)
    for pos, ang, T, k in thrusters:
        Jsym = pos.jacobian(q)
        Q = Jsym.T * (-T * rot(ang, (0, 1)))  # generalized thrust force
        grad -= Q.T
        K -= np.array(Q.jacobian(q).subs(zero), dtype=float)
        J = np.array(Jsym.subs(zero), dtype=float)
        D += k * J.T @ J
    assert np.abs(np.array(grad.subs(zero), dtype=float)).max() <= 1e-9  # an equilibrium
    Minv = np.linalg.inv(M)
    A = np.block([[np.zeros((nq, nq)), np.eye(nq)], [-Minv @ K, -Minv @ D]])
    return np.linalg.eigvals(A)


@pytest.mark.parametrize("name", ["star1", "two_quad"])
def test_free_quadrotor_planar_modes(name):
    """With the real (free, light) quadrotors every eigenvalue of an independent planar
    Lagrangian model is an eigenvalue of our A: star1 in the x-z plane, two_quad in the y-z
    plane (the plane of its load attach points).  This includes the open-loop instability
    (star1: 0.388 +- 0.735i; two_quad: 2.16, quadrotors pulling apart)."""
    m = model(name)
    tr = trim.hover(m)
    p = dict(zip(m.layout.param_names, tr.params, strict=True))
    L = m.layout
    plane, idx = ("Iyy", (0, 2)) if name == "star1" else ("Ixx", (1, 2))
    cables = [b for b in L.bodies if L.kinds[b] == "cable"]
    branches = []
    for k, (quad, cab) in enumerate(zip(L.quadrotors, cables, strict=True)):
        a = np.array([p[f"load.a{k + 1}.{c}"] for c in "xyz"])
        branches.append({"a": (a[idx[0]], a[idx[1]]), "L": p[f"{cab}.length"],
                         "m_c": p[f"{cab}.mass"], "I_c": p[f"{cab}.{plane}"],
                         "m_q": p[f"{quad}.mass"], "I_q": p[f"{quad}.{plane}"],
                         "d": p[f"{quad}.hook.z"], "k": p[f"{quad}.kx"],
                         "T": tr.u[L.input_index(f"{quad}.thrust")]})
    assert all(p[f"{q}.kx"] == p[f"{q}.ky"] == p[f"{q}.kz"] for q in L.quadrotors)
    planar = planar_modes({"mass": p["load.mass"], plane: p[f"load.{plane}"]}, branches,
                          p["g"], plane)
    ours = np.linalg.eigvals(lz.linearize(m, tr).A)
    # Eigenvalues of A to ~1e-12 except the defective zeros (Jordan chains: ~sqrt(eps) = 1e-8);
    # 1e-6 (1 + |lam|) separates them from any wrong mode (the modes differ by > 0.01).
    for lam in planar:
        assert np.abs(ours - lam).min() <= 1e-6 * (1 + abs(lam)), lam
    assert planar.real.max() > 0.3  # the instability is in the independent model too


# --------------------------------------------------------------------------------------------
# 5. Controllability from the rotor inputs
# --------------------------------------------------------------------------------------------
EXPECTED_SPINS = {
    # Cables spin about their own axis (z): both joints and the centre of mass are on it and
    # the inertia is axisymmetric, so no force anywhere applies a torque about it.
    # star1's load hangs from one point straight above its centre, two_quad's from two points
    # on its y axis: rotation about that line is as free as a cable's spin.
    "star1": {"cable1": "z", "load": "z"},
    "two_quad": {"cable1": "z", "cable2": "z", "load": "y"},
    "three_quad": {f"cable{k}": "z" for k in (1, 2, 3)},
    "star4": {f"cable{k}": "z" for k in (1, 2, 3, 4)},
}


@pytest.mark.parametrize("name", list(EXPECTED_SPINS))
def test_uncontrollable_modes_are_the_free_spins(name):
    """The staircase finds the controllable subspace; its complement is exactly the spin angle
    and rate of the bodies listed, and the PBH test finds them at eigenvalue 0 only (one lost
    rank per spinning body: the chain angle <- rate)."""
    m = model(name)
    lin = lz.linearize(m, trim.hover(m))
    A, B = lin.A, lin.B[:, rotor_inputs(m)]
    V, U = controllable_subspace(A, B)
    names = lin.state_names
    spins = EXPECTED_SPINS[name]
    E = np.zeros((len(names), 2 * len(spins)))
    for j, (body, axis) in enumerate(spins.items()):
        E[names.index(f"{body}.th{axis}"), 2 * j] = 1.0
        E[names.index(f"{body}.w{axis}"), 2 * j + 1] = 1.0
    assert V.shape[1] == len(names) - 2 * len(spins)
    # Same subspace: projectors agree to rounding (1e-8; the staircase works at 1e-9).
    assert np.abs(U @ U.T - E @ E.T).max() <= 1e-8
    modes = uncontrollable_modes(A, B)
    assert len(modes) == 1
    lam, loss = modes[0]
    assert abs(lam) <= 1e-8 and loss == len(spins)
    # The spin rows of A and B are zero: the spin rate is constant (FACTS.md) and unforced.
    for body, axis in spins.items():
        i = names.index(f"{body}.w{axis}")
        assert not A[i].any() and not lin.B[i].any()


# --------------------------------------------------------------------------------------------
# 6. Relabelling quadrotors permutes A and B consistently
# --------------------------------------------------------------------------------------------
def _symmetry_maps(m, perm, R):
    """State map T and input map S of 'transform by R (world and each body frame) and
    relabel body b as perm[b]'; angular quantities are pseudovectors (det R) R."""
    L = m.layout
    nb = len(L.bodies)
    nz = 6 + 6 * nb
    pseudo = np.linalg.det(R) * R
    T = np.zeros((nz, nz))
    T[0:3, 0:3] = R
    T[3 + 3 * nb:6 + 3 * nb, 3 + 3 * nb:6 + 3 * nb] = R
    bi = {b: k for k, b in enumerate(L.bodies)}
    for b, k in bi.items():
        j = bi[perm.get(b, b)]
        T[3 + 3 * j:6 + 3 * j, 3 + 3 * k:6 + 3 * k] = pseudo
        T[6 + 3 * nb + 3 * j:9 + 3 * nb + 3 * j, 6 + 3 * nb + 3 * k:9 + 3 * nb + 3 * k] = pseudo
    S = np.zeros((L.nu, L.nu))
    for q in L.quadrotors:
        t = perm.get(q, q)
        S[L.input_index(f"{t}.thrust"), L.input_index(f"{q}.thrust")] = 1.0
        to = [L.input_index(f"{t}.t{c}") for c in "xyz"]
        fr = [L.input_index(f"{q}.t{c}") for c in "xyz"]
        S[np.ix_(to, fr)] = pseudo
    for b in L.bodies:
        to = [L.input_index(f"{perm.get(b, b)}.f{c}") for c in "xyz"]
        fr = [L.input_index(f"{b}.f{c}") for c in "xyz"]
        S[np.ix_(to, fr)] = R
    return T, S


def _rz(a):
    return np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])


CASES = {
    # Rotating star N by 360/N degrees about z maps attach point k to k + 1.
    "star3": ({**{f"quad{k}": f"quad{k % 3 + 1}" for k in (1, 2, 3)},
               **{f"cable{k}": f"cable{k % 3 + 1}" for k in (1, 2, 3)}}, _rz(2 * math.pi / 3)),
    "star5": ({**{f"quad{k}": f"quad{k % 5 + 1}" for k in range(1, 6)},
               **{f"cable{k}": f"cable{k % 5 + 1}" for k in range(1, 6)}}, _rz(2 * math.pi / 5)),
    # Mirrors y -> -y (improper: angular quantities flip as pseudovectors).
    "two_quad": ({"quad1": "quad2", "quad2": "quad1", "cable1": "cable2", "cable2": "cable1"},
                 np.diag([1.0, -1.0, 1.0])),
    "three_quad": ({"quad2": "quad3", "quad3": "quad2", "cable2": "cable3", "cable3": "cable2"},
                   np.diag([1.0, -1.0, 1.0])),
}


@pytest.mark.parametrize("name", list(CASES))
def test_relabelling_quadrotors_permutes_a_and_b(name):
    """At hover (every body level, so the symmetry maps the trim to itself), the linear model
    commutes with the symmetry: T A = A T and T B = B S.  Attach points are written to 12
    digits, so the symmetry holds to ~1e-12 relative; tolerance 1e-9 of the largest entry."""
    m = model(name)
    perm, R = CASES[name]
    lin = lz.linearize(m, trim.hover(m))
    T, S = _symmetry_maps(m, perm, R)
    assert np.abs(T @ T.T - np.eye(len(T))).max() <= 1e-15
    assert np.abs(T @ lin.A - lin.A @ T).max() <= 1e-9 * np.abs(lin.A).max()
    assert np.abs(T @ lin.B - lin.B @ S).max() <= 1e-9 * np.abs(lin.B).max()
    # And a wrong relabelling fails: a quadrotor swapped in without its cable.
    if len(m.layout.quadrotors) >= 2:
        bad = dict(perm)
        for c in [b for b in bad if b.startswith("cable")]:
            bad[c] = c
        T2, _ = _symmetry_maps(m, bad, R)
        assert np.abs(T2 @ lin.A - lin.A @ T2).max() > 1e-3 * np.abs(lin.A).max()


# --------------------------------------------------------------------------------------------
# 7. The mode summary: unstable and marginal modes named, PBH controllability
# --------------------------------------------------------------------------------------------
def test_mode_summary_two_quad_hover():
    """Every eigenvalue of A lands in exactly one mode of the right kind; each unstable mode
    names first the coordinate its own eigenvector (from an independent eig) moves most; the
    uncontrollable modes are the free spins of section 5, at eigenvalue 0."""
    m = model("two_quad")
    lin = lz.linearize(m, trim.hover(m))
    ms = lin.modes()
    ev, vecs = np.linalg.eig(lin.A)
    tol = modes.MARGINAL_TOL * np.linalg.norm(lin.A, 2)
    # Multiplicities count each sign of the imaginary part once: pairs count twice.
    assert sum(k.multiplicity * (2 if k.eigenvalue.imag else 1) for k in ms) == len(ev)
    for kind, inside in (("unstable", ev.real > tol), ("marginal", abs(ev.real) <= tol),
                         ("stable", ev.real < -tol)):
        counted = sum(k.multiplicity * (2 if k.eigenvalue.imag else 1) for k in ms
                      if k.kind == kind)
        assert counted == inside.sum(), kind
    unstable = [k for k in ms if k.kind == "unstable"]
    assert unstable and unstable[0].eigenvalue.real == pytest.approx(ev.real.max(), rel=1e-9)
    nq = len(lin.state_names) // 2
    for mode in unstable:
        if mode.multiplicity > 1:
            continue  # a repeated eigenvalue has no single eigenvector to compare with
        j = int(np.argmin(abs(ev - mode.eigenvalue)))
        v = vecs[:, j]
        # The rates of an eigenvector are lam times its coordinates: coordinates decide.
        assert lin.state_names[int(np.argmax(abs(v[:nq])))] == mode.states[0]
        assert all(n in lin.state_names[:nq] for n in mode.states)
    hidden = {n for k in ms for n in k.uncontrollable_states}
    assert hidden == {f"{b}.w{a}" for b, a in EXPECTED_SPINS["two_quad"].items()}
    assert all(k.eigenvalue == 0 for k in ms if k.uncontrollable)
    words = "\n".join(lin.describe())
    assert words.startswith("open-loop hover is unstable")
    assert f"{ev.real.max():+.3g} 1/s ({', '.join(unstable[0].states[:modes.SHOWN])}" in words
    assert "uncontrollable from the rotors: 3 at 0 1/s" in words


def _oscillator(omega, zeta):
    return np.array([[0.0, 1.0], [-omega**2, -2 * zeta * omega]])


def _interleave(blocks):
    """Block-diagonal of (q, v) pairs, reordered to all q first, then all v (our layout)."""
    n = len(blocks)
    A = np.zeros((2 * n, 2 * n))
    for i, b in enumerate(blocks):
        idx = [i, n + i]
        A[np.ix_(idx, idx)] = b
    return A


def test_pbh_flags_a_mode_made_uncontrollable():
    """Three oscillators, one unstable (negative damping) and two with the same frequency (a
    repeated eigenvalue).  The input drives the unstable one and only the sum of the twins: the
    twins' difference is uncontrollable, found at their eigenvalue with rank loss 1, named by
    both twins; a weak but real input (1e-3) is not mistaken for none, nor is rounding noise
    (1e-13 on A) mistaken for an input.  (Measured smallest singular values, relative to
    ||[A, B]||: 1e-16 for the hidden difference, 7.5e-5 for the weakly driven mode; RANK_TOL =
    1e-7 sits between.)"""
    names = ["p.x", "t1.x", "t2.x", "p.vx", "t1.vx", "t2.vx"]
    A = _interleave([_oscillator(1.0, -0.2), _oscillator(3.0, 0.1), _oscillator(3.0, 0.1)])
    B = np.zeros((6, 1))
    B[3, 0] = 1e-3  # weak, but it reaches the unstable mode
    B[4, 0] = B[5, 0] = 1.0  # the twins' sum
    rng = np.random.default_rng(1)
    A_noisy = A + 1e-13 * rng.standard_normal(A.shape)
    for AA in (A, A_noisy):
        ms = modes.analyse(AA, B, names)
        unstable = [k for k in ms if k.kind == "unstable"]
        assert len(unstable) == 1 and unstable[0].uncontrollable == 0
        assert unstable[0].eigenvalue.real == pytest.approx(0.2, rel=1e-9)
        assert unstable[0].states == ("p.x",)
        hidden = [k for k in ms if k.uncontrollable]
        assert len(hidden) == 1 and hidden[0].uncontrollable == 1
        assert hidden[0].eigenvalue == pytest.approx(complex(-0.3, 3 * math.sqrt(0.99)),
                                                     rel=1e-9)
        assert set(hidden[0].uncontrollable_states) == {"t1.x", "t1.vx", "t2.x", "t2.vx"}
        assert hidden[0].multiplicity == 2 and set(hidden[0].states) == {"t1.x", "t2.x"}
    # One input cannot steer two identical independent oscillators: driving t1 alone hides t2.
    B1 = B.copy()
    B1[5, 0] = 0.0
    (hidden,) = [k for k in modes.analyse(A, B1, names) if k.uncontrollable]
    assert set(hidden.uncontrollable_states) == {"t2.x", "t2.vx"}
    # A second input on t2 makes every mode controllable.
    B2 = np.hstack([B1, np.eye(6)[:, [5]]])
    assert not any(k.uncontrollable for k in modes.analyse(A, B2, names))


def test_pbh_finds_a_hidden_jordan_block():
    """Two double integrators (position, velocity): a defective eigenvalue 0 twice.  Forcing
    their sum leaves the difference's velocity uncontrollable (rank loss 1) and marginal."""
    names = ["a.x", "b.x", "a.vx", "b.vx"]
    A = _interleave([np.array([[0.0, 1.0], [0.0, 0.0]])] * 2)
    B = np.array([[0.0], [0.0], [1.0], [1.0]])
    (mode,) = modes.analyse(A, B, names)
    assert mode.kind == "marginal" and mode.multiplicity == 4 and mode.uncontrollable == 1
    assert set(mode.uncontrollable_states) == {"a.vx", "b.vx"}
    words = modes.describe([mode])
    assert words[0] == "open-loop hover is marginally stable (no eigenvalue with Re > 0)"
    assert words[-1] == "uncontrollable from the rotors: 1 at 0 1/s (a.vx, b.vx)"


# --------------------------------------------------------------------------------------------
# 8. Parameter overrides on the command line
# --------------------------------------------------------------------------------------------
def _total_thrust(lin):
    return sum(lin.u_trim[lin.input_names.index(n)] for n in lin.input_names
               if n.endswith(".thrust"))


def test_cli_set_load_mass_scales_the_hover_thrust(tmp_path, capsys):
    """Hover carries the whole weight: total thrust = g * total mass, so setting the load mass
    from 0.2 to 0.3 kg scales it by (M + 0.1) / M exactly (M the total mass), and the file
    records the override and the parameter vector it used."""
    m = model("two_quad")
    p = dict(zip(m.layout.param_names, m.default_params, strict=True))
    total = sum(p[f"{b}.mass"] for b in m.layout.bodies)
    runs = {}
    for tag, extra in (("default", []), ("heavy", ["--set", "load.mass=0.3"])):
        out = tmp_path / f"{tag}.json"
        assert main(["linearize", "two_quad", "--backend", "numpy", "--out", str(out),
                     *extra]) == 0
        runs[tag] = (lz.load(out), capsys.readouterr().out)
    (base, _), (heavy, printed) = runs["default"], runs["heavy"]
    ratio = (total - p["load.mass"] + 0.3) / total
    assert _total_thrust(heavy) / _total_thrust(base) == pytest.approx(ratio, rel=1e-9)
    assert _total_thrust(base) == pytest.approx(p["g"] * total, rel=1e-9)
    assert heavy.overrides == {"load.mass": 0.3}
    assert heavy.params[heavy.param_names.index("load.mass")] == 0.3
    assert not np.allclose(heavy.A, base.A)  # the linearization changed with it
    assert "parameters load.mass=0.3" in printed and "open-loop hover is unstable" in printed


def test_cli_params_file_and_set(tmp_path):
    """--params reads quoted keys, dotted keys and tables alike; --set wins over the file."""
    f = tmp_path / "p.toml"
    f.write_text('"load.mass" = 0.25\ncable1.length = 1.2\n[quad1]\nmass = 0.7\n')
    out = tmp_path / "o.npz"
    assert main(["linearize", "two_quad", "--backend", "numpy", "--out", str(out),
                 "--params", str(f), "--set", "quad1.mass=0.8"]) == 0
    lin = lz.load(out)
    assert lin.overrides == {"load.mass": 0.25, "cable1.length": 1.2, "quad1.mass": 0.8}
    value = dict(zip(lin.param_names, lin.params, strict=True))
    assert (value["load.mass"], value["cable1.length"], value["quad1.mass"]) == (0.25, 1.2, 0.8)


@pytest.mark.parametrize("argv,expected", [
    (["--set", "load.mas=0.3"], ["--set: ", "unknown parameter 'load.mas'",
                                 "did you mean load.mass?", "load.{mass, Ixx", "cable1.{"]),
    (["--set", "load.mass=heavy"], ["--set: load.mass: 'heavy' is not a number"]),
    (["--set", "load.mass=nan"], ["--set: load.mass: expected a finite number"]),
    (["--set", "load.mass=-0.3"], ["--set: load.mass=-0.3: ", "mass must be positive"]),
    (["--set", "cable2.length=0"], ["--set: cable2.length=0: ", "length must be positive"]),
    (["--set", "load.mass"], ["--set: expected KEY=VALUE"]),
    (["--params", "missing.toml"], ["--params missing.toml: file not found"]),
])
def test_cli_override_errors(argv, expected, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "x.npz"
    assert main(["linearize", "two_quad", "--backend", "numpy", "--out", str(out), *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "Traceback" not in err
    for text in expected:
        assert text in err
    assert not out.exists()


def test_cli_params_file_errors(tmp_path, capsys):
    f = tmp_path / "p.toml"
    for body, expected in (('load.mass = "x"', "load.mass: expected a number"),
                           ("load.mass = -1", "load.mass: mass must be positive"),
                           ("[parameters]\nload.mass = 1", "unknown parameter "
                            "'parameters.load.mass'")):
        f.write_text(body)
        out = tmp_path / "x.npz"
        assert main(["linearize", "two_quad", "--backend", "numpy", "--out", str(out),
                     "--params", str(f)]) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith(f"slungload: error: --params {f}: ") and expected in err, err
        assert "\n" not in err and not out.exists()
