"""The reduced mass matrix is symmetric positive definite and consistent with the dynamics."""

import numpy as np
import pytest
from conftest import model, random_state

TOPOLOGIES = ["two_quad", "three_quad", "star1", "star5", "star8"]


@pytest.mark.parametrize("name", TOPOLOGIES)
def test_mass_matrix_is_spd(name, rng):
    m = model(name)
    for _ in range(5):
        x = random_state(m, rng)
        M = m.mass_matrix(x, m.default_params)
        # Symmetric to rounding: it is assembled as sum J^T m J + H^T I H.
        assert np.abs(M - M.T).max() <= 1e-14 * np.abs(M).max()
        eig = np.linalg.eigvalsh(M)
        # The smallest eigenvalue is a cable's 1e-7 kg m^2 spin inertia: positive, not rounding.
        assert eig.min() > 0.5e-7


@pytest.mark.parametrize("name", ["two_quad", "three_quad", "star4"])
def test_mass_matrix_times_acceleration_is_the_generalised_force(name, rng):
    """M(x) nu_dot is linear in the applied loads: M (xdot(u1) - xdot(u0)) = J^T (F1 - F0).

    Changing only one body's external force by dF changes M nu_dot by J_b^T dF, with J_b the
    body's velocity Jacobian; J_b^T dF is checked by the virtual power dF . v_b.
    """
    m = model(name)
    L = m.layout
    x = random_state(m, rng)
    p = m.default_params
    M = m.mass_matrix(x, p)
    u0 = rng.normal(size=L.nu)
    nb = len(L.bodies)
    vstart = 3 + 4 * nb
    for k, body in enumerate(L.bodies):
        du = np.zeros(L.nu)
        dF = rng.normal(size=3)
        du[[L.input_index(f"{body}.f{c}") for c in "xyz"]] = dF
        dnu = m.rhs(0, x, u0 + du, p)[vstart:] - m.rhs(0, x, u0, p)[vstart:]
        gen = M @ dnu
        # Virtual power: for any generalised speed nu, gen . nu = dF . v_body(nu).
        nu = rng.normal(size=L.nv)
        xv = x.copy()
        xv[vstart:] = nu
        v_body = m.velocities(xv, p)[k]
        assert gen @ nu == pytest.approx(dF @ v_body, rel=1e-9, abs=1e-9)
