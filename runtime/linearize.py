r"""Linearization of the full formation model around a trim, in minimal local coordinates.

State of the linear model (``6 + 6 nb + 2 ns`` slots, names from :func:`minimal_state_names`)::

    root position (3) | attitude error dth_b per body (3 each) | root velocity (3) | body rates
    | stretches s (ns) | stretch rates sdot (ns)

The last two blocks exist for elastic cables only (``ns`` sliders, :mod:`slungload.elastic`):
they are ordinary coordinates, named as in the full state (``<cable>.<point>.s``, ``.sdot``).
The spring law ``step(s) ramp(k s + c sdot)`` is smooth only while every spring is taut, so a
trim with a slack spring is refused (:func:`slungload.elastic.require_taut`).

The attitude error of body ``b`` is the rotation vector ``dth_b`` with
``q_b = q_b,trim (x) exp(dth_b / 2)``: a small rotation in the body's own (trim) frame, named
``<b>.thx``, ``<b>.thy``, ``<b>.thz`` [rad].  Positions and velocities are world NED, rates are
body frame, as in the full model.

With ``x = phi(z)`` the map from minimal to full coordinates, its derivative at the trim is
``P = d phi / d z`` (identity on positions, velocities and rates; ``Xi(q_b) / 2`` on each
quaternion, :func:`slungload.trim.quat_right_jacobian`; identity on stretches and their rates)
and ``T`` its left inverse on the tangent
space (identity, and ``2 Xi(q_b)^T`` on each quaternion's derivative).  Then

    A = T (d f / d x) P,        B = T (d f / d u)

with the automatic-differentiation Jacobians of the model (:meth:`Model.jacobians`).  This is
the exact first-order dynamics of ``z``: the time derivative of ``exp(dth/2)`` is
``exp(dth/2) (x) (0, w) / 2``, whose vector part is ``(w + dth x w / 2) / 2`` to first order,
which is what ``2 Xi(q_trim)^T q_dot`` gives.

Outputs (rows of ``C``, ``D``) are named: any minimal state name, or ``<b>.x/y/z`` (world
centre-of-mass position of any body), ``<b>.vx/vy/vz`` (its world velocity) and
``<b>.phi/theta/psi`` (its ZYX Euler angles), differentiated exactly (see ``_output_rows``).
No output depends on the input, so ``D = 0``.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from slungload import modes as _modes
from slungload.derive.errors import UserError
from slungload.elastic import require_taut
from slungload.model.core import Model
from slungload.rotation import quat_conj, quat_exp, quat_log, quat_mul, quat_right_jacobian
from slungload.trim import Trim

FORMATS = ("npz", "mat", "json")


def minimal_state_names(model: Model) -> tuple[str, ...]:
    """Names of the minimal state: ``<root>.x..z``, ``<b>.thx..thz``, ``<root>.vx..``, rates.

    Then, for elastic cables, every slider's ``<cable>.<point>.s`` and ``.sdot`` (full state
    order).
    """
    L = model.layout
    names = [f"{L.root}.{c}" for c in "xyz"]
    names += [f"{b}.th{c}" for b in L.bodies for c in "xyz"]
    names += [f"{L.root}.v{c}" for c in "xyz"]
    names += [f"{b}.w{c}" for b in L.bodies for c in "xyz"]
    names += list(L.state_names[3 + 4 * len(L.bodies) + 3 + 3 * len(L.bodies):])
    return tuple(names)


def minimal_size(model: Model) -> int:
    """Number of minimal coordinates, ``6 + 6 nb + 2 ns``."""
    L = model.layout
    return 6 + 6 * len(L.bodies) + 2 * len(L.sliders)


def tangent_maps(model: Model, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``P = d x / d z`` (nx, nz) and its left inverse ``T`` (nz, nx) at the full state ``x``."""
    L = model.layout
    nb = len(L.bodies)
    nz = minimal_size(model)
    P = np.zeros((L.nx, nz))
    T = np.zeros((nz, L.nx))
    P[0:3, 0:3] = T[0:3, 0:3] = np.eye(3)
    for k, i in enumerate(L.quaternion_slots):
        q = np.asarray(x[i:i + 4], dtype=float)
        q = q / np.linalg.norm(q)
        Xi = quat_right_jacobian(q)
        P[i:i + 4, 3 + 3 * k:6 + 3 * k] = Xi / 2
        T[3 + 3 * k:6 + 3 * k, i:i + 4] = 2 * Xi.T
    v0 = 3 + 4 * nb
    P[v0:, 3 + 3 * nb:] = np.eye(L.nx - v0)
    T[3 + 3 * nb:, v0:] = np.eye(L.nx - v0)
    return P, T


def to_minimal(model: Model, x_trim: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Minimal coordinates of the full state ``x`` relative to ``x_trim``.

    Positions, velocities and rates are differences; attitude errors are rotation vectors
    ``dth_b = log(q_b,trim^-1 (x) q_b)``.
    """
    L = model.layout
    nb = len(L.bodies)
    z = np.zeros(minimal_size(model))
    z[0:3] = x[0:3] - x_trim[0:3]
    for k, i in enumerate(L.quaternion_slots):
        z[3 + 3 * k:6 + 3 * k] = quat_log(quat_mul(quat_conj(x_trim[i:i + 4]), x[i:i + 4]))
    v0 = 3 + 4 * nb
    z[3 + 3 * nb:] = x[v0:] - x_trim[v0:]
    return z


def from_minimal(model: Model, x_trim: np.ndarray, z: np.ndarray) -> np.ndarray:
    """The full state at minimal coordinates ``z`` relative to ``x_trim``.

    The inverse of :func:`to_minimal` (for rotation angles below pi).
    """
    L = model.layout
    nb = len(L.bodies)
    x = np.array(x_trim, dtype=float)
    x[0:3] += z[0:3]
    for k, i in enumerate(L.quaternion_slots):
        x[i:i + 4] = quat_mul(x_trim[i:i + 4], quat_exp(z[3 + 3 * k:6 + 3 * k]))
    v0 = 3 + 4 * nb
    x[v0:] += z[3 + 3 * nb:]
    return x


@dataclass(frozen=True)
class Linearization:
    """``dz/dt = A z + B du``, ``y = C z + D du`` around a trim, with names.

    Attributes
    ----------
    model : str
        Generated model name.
    A, B, C, D : numpy.ndarray
        The state-space matrices.
    state_names, input_names, output_names : tuple of str
        Row/column names (inputs are the full model's).
    x_trim, u_trim, params : numpy.ndarray
        The trim (full state, full input) and the parameters.
    velocity : numpy.ndarray
        Trim velocity (world NED) [m/s].
    heading : float
        Trim yaw of every body [rad].
    x_trim_names, param_names : tuple of str
        Names of the full state and of the parameters (the model's layout).
    trim_residual : float
        Largest acceleration left at the trim (m/s^2, rad/s^2).
    overrides : dict
        Parameters set away from the model's defaults (name to value), as given.
    """

    model: str
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    output_names: tuple[str, ...]
    x_trim: np.ndarray
    u_trim: np.ndarray
    params: np.ndarray
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    heading: float = 0.0
    x_trim_names: tuple[str, ...] = ()
    param_names: tuple[str, ...] = ()
    trim_residual: float = float("nan")
    overrides: dict[str, float] = field(default_factory=dict)

    @property
    def trim_kind(self) -> str:
        """``hover`` (zero velocity) or ``level``."""
        return "hover" if not np.any(self.velocity) else "level"

    def modes(self) -> list[_modes.Mode]:
        """The modes of ``A`` with the rotor inputs' PBH test (:func:`slungload.modes.analyse`).

        Needs the full minimal state (the model's ``state_names``) and rotor inputs in ``B``.
        Computed once per linearization (2.3 s for three_quad_k4_elastic's 132 states), which
        ``describe`` and the files then share.
        """
        return list(self._modes)

    @functools.cached_property
    def _modes(self) -> tuple[_modes.Mode, ...]:
        cols = _modes.rotor_columns(self.input_names)
        # analyse wants configuration coordinates, then their rates in the same order; the
        # minimal state holds an elastic model's stretches and stretch rates at its end.
        names = list(self.state_names)
        ns = sum(n.endswith(".s") for n in names)  # sliders: <cable>.<point>.s, then .sdot
        n_rigid = len(names) - 2 * ns
        half = n_rigid // 2
        order = (list(range(half)) + list(range(n_rigid, n_rigid + ns))
                 + list(range(half, n_rigid)) + list(range(n_rigid + ns, len(names))))
        return tuple(_modes.analyse(self.A[np.ix_(order, order)], self.B[order][:, cols],
                                    [names[i] for i in order]))

    def describe(self) -> list[str]:
        """The mode summary in words (:func:`slungload.modes.describe`), a few lines."""
        return _modes.describe(self.modes(), self._trim_words())

    def _trim_words(self) -> str:
        if self.trim_kind == "hover":
            return "hover"
        return f"level flight at {[round(float(v), 6) for v in self.velocity]} m/s"

    def statespace(self) -> Any:
        """A python-control ``StateSpace`` with the state, input and output names.

        python-control reserves ``.`` in signal names (it separates subsystem and signal in
        interconnections), so ``quad1.thrust`` is labelled ``quad1_thrust`` there.
        """
        import control

        def labels(names: tuple[str, ...]) -> list[str]:
            return [n.replace(".", "_") for n in names]

        return control.ss(self.A, self.B, self.C, self.D, states=labels(self.state_names),
                          inputs=labels(self.input_names), outputs=labels(self.output_names),
                          name=self.model)

    def as_dict(self) -> dict[str, Any]:
        """Everything as plain arrays, lists and numbers (the export layout).

        Besides the matrices and names: the trim (``x_trim`` over ``x_trim_names``, ``u_trim``
        over ``input_names``, ``velocity``, ``heading``, ``trim_residual``), the parameters
        (``params`` over ``param_names``), the overrides (``override_names``,
        ``override_values``), the modes as parallel ``mode_*`` lists
        (:func:`slungload.modes.to_columns`) and ``mode_summary`` (the lines of
        :meth:`describe`).
        """
        modes = self.modes()
        return {"model": self.model, "A": self.A, "B": self.B, "C": self.C, "D": self.D,
                "state_names": list(self.state_names), "input_names": list(self.input_names),
                "output_names": list(self.output_names), "x_trim": self.x_trim,
                "x_trim_names": list(self.x_trim_names), "u_trim": self.u_trim,
                "params": self.params, "param_names": list(self.param_names),
                "velocity": self.velocity, "heading": self.heading,
                "trim_residual": self.trim_residual,
                "override_names": list(self.overrides),
                "override_values": np.array(list(self.overrides.values()), dtype=float),
                **_modes.to_columns(modes),
                "mode_summary": _modes.describe(modes, self._trim_words())}

    def save(self, path: str | os.PathLike, fmt: str | None = None) -> Path:
        """Write to ``path`` as ``npz``, ``mat`` or ``json`` (default: from the suffix)."""
        return save(self, path, fmt)


def _euler_gradients(q: np.ndarray) -> dict[str, np.ndarray]:
    """Gradients of the ZYX angles (phi, theta, psi) with respect to the quaternion."""
    w, x, y, z = q
    n = w * w + x * x + y * y + z * z

    def atan2_grad(a, b, da, db):
        return (b * da - a * db) / (a * a + b * b)

    phi = atan2_grad(2 * (w * x + y * z), w * w - x * x - y * y + z * z,
                     2 * np.array([x, w, z, y]), 2 * np.array([w, -x, -y, z]))
    psi = atan2_grad(2 * (w * z + x * y), w * w + x * x - y * y - z * z,
                     2 * np.array([z, y, x, w]), 2 * np.array([w, x, -y, -z]))
    num = 2 * (w * y - z * x)
    s = num / n
    ds = (2 * np.array([y, -z, w, -x]) * n - num * 2 * np.asarray(q)) / n**2
    theta = ds / np.sqrt(max(1 - s * s, 1e-300))
    return {"phi": phi, "theta": theta, "psi": psi}


def _output_rows(model: Model, x: np.ndarray, params: np.ndarray,
                 names: Sequence[str]) -> np.ndarray:
    """Rows of ``C`` for the named outputs, exact (no finite differences).

    A body's centre of mass is the root position plus rotated body vectors ``C_k r_k`` along
    the tree, and its world velocity the root velocity plus ``C_k (w_k x r_k)``.  A right
    perturbation ``C_k (I + [dth_k]x)`` moves ``C_k r_k`` by ``C_k (dth_k x r_k)``: the same
    coefficient as ``w_k``.  So ``d p_b / d dth_k = d v_b / d w_k``, which the model's own
    kinematics gives exactly, being linear in the rates: evaluate it with unit rates.  With
    zero trim rates the velocities do not depend on the attitudes to first order.  Likewise a
    stretch ``s`` shifts an attach point by ``s u`` along the cable axis ``u``, as its rate
    ``sdot`` moves it: ``d p_b / d s = d v_b / d sdot``.
    """
    L = model.layout
    nb = len(L.bodies)
    nz = minimal_size(model)
    minimal = minimal_state_names(model)
    index = {n: i for i, n in enumerate(minimal)}
    C = np.zeros((len(names), nz))
    v0, ns = 3 + 4 * nb, len(L.sliders)
    # Body rates and stretch rates: velocities are linear in them, and a stretch moves the
    # positions as its rate moves the velocities (positions are linear in the stretches).
    rates = list(range(v0 + 3, v0 + 3 + 3 * nb)) + list(range(L.nx - ns, L.nx))
    dv_dw = None
    for r, n in enumerate(names):
        if n in index:
            C[r, index[n]] = 1.0
            continue
        body, _, what = n.rpartition(".")
        if body not in L.bodies or what not in ("x", "y", "z", "vx", "vy", "vz", "phi",
                                                 "theta", "psi"):
            raise UserError(f"unknown output {n!r}; outputs are minimal state names "
                            f"({', '.join(minimal[:4])}, ...) or <body>.x/y/z, .vx/vy/vz, "
                            f".phi/theta/psi for bodies {', '.join(L.bodies)}", L.name)
        k = L.bodies.index(body)
        if what in ("phi", "theta", "psi"):
            i = L.quaternion_slots[k]
            q = np.asarray(x[i:i + 4], dtype=float)
            q = q / np.linalg.norm(q)
            C[r, 3 + 3 * k:6 + 3 * k] = _euler_gradients(q)[what] @ quat_right_jacobian(q) / 2
            continue
        if dv_dw is None:
            if np.any(x[rates]):
                raise ValueError("kinematic outputs are linearized at zero body rates only")
            base = np.array(x, dtype=float)
            base[v0:v0 + 3] = 0.0
            base[rates] = 0.0
            dv_dw = np.empty((nb, 3, len(rates)))
            for j, slot in enumerate(rates):
                xj = base.copy()
                xj[slot] = 1.0
                dv_dw[:, :, j] = model.velocities(xj, params)
        c = "xyz".index(what[-1])
        if what in ("x", "y", "z"):
            C[r, c] = 1.0
            C[r, 3:3 + 3 * nb] = dv_dw[k, c, :3 * nb]
            C[r, nz - 2 * ns:nz - ns] = dv_dw[k, c, 3 * nb:]
        else:
            C[r, 3 + 3 * nb + c] = 1.0
            C[r, 6 + 3 * nb:6 + 6 * nb] = dv_dw[k, c, :3 * nb]
            C[r, nz - ns:] = dv_dw[k, c, 3 * nb:]
    return C


def linearize(model: Model, trim: Trim, *, outputs: Sequence[str] | None = None,
              overrides: dict[str, float] | None = None) -> Linearization:
    """Linearize the full model around a trim in minimal local coordinates.

    Parameters
    ----------
    model : Model
        The generated model the trim belongs to.
    trim : Trim
        From :func:`slungload.trim.solve_trim` (any state works; away from an equilibrium the
        result is the local linear model without the drift term).
    outputs : sequence of str, optional
        Output names (module docstring); default the full minimal state (``C = I``).
    overrides : dict, optional
        The parameter overrides ``trim.params`` was made with, to record (name to value).

    Returns
    -------
    Linearization
        ``A`` (nz, nz), ``B`` (nz, nu) over the full model input (rotor inputs and external
        forces), ``C``, ``D`` and the names.
    """
    L = model.layout
    if trim.model != L.name:
        raise UserError(f"trim is for {trim.model!r}, model is {L.name!r}", L.name)
    x, u, p = trim.x, trim.u, trim.params
    require_taut(L, x, p, "linearize")
    jx, ju = model.jacobians(x, u, p)
    P, T = tangent_maps(model, x)
    A = T @ jx @ P
    B = T @ ju
    names = minimal_state_names(model)
    out = tuple(outputs) if outputs is not None else names
    if outputs is None:
        C = np.eye(len(names))
    else:
        C = _output_rows(model, x, p, out)
    D = np.zeros((len(out), L.nu))
    return Linearization(L.name, A, B, C, D, names, tuple(L.input_names), out, x.copy(),
                         u.copy(), np.asarray(p, dtype=float).copy(), trim.velocity.copy(),
                         trim.heading, tuple(L.state_names), tuple(L.param_names),
                         float(trim.residual), {k: float(v) for k, v in (overrides or {}).items()})


# --- files (slungload.linearization_io) -----------------------------------------------------

def save(lin: Linearization, path: str | os.PathLike, fmt: str | None = None) -> Path:
    """Write as ``npz``, ``mat`` or ``json``: :func:`slungload.linearization_io.save`."""
    from slungload.linearization_io import save as _save

    return _save(lin, path, fmt)


def load(path: str | os.PathLike) -> Linearization:
    """Read a file written by :func:`save`; see :func:`slungload.linearization_io.load`."""
    from slungload.linearization_io import load as _load

    return _load(path)
