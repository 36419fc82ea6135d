r"""The modes of a linearization: which grow, which stay, what they move, what no input reaches.

The eigenvalues of ``A`` are grouped into *modes*: eigenvalues closer than ``tol`` to each
other are one mode (a repeated eigenvalue, or a Jordan block split by rounding), and a complex
mode stands for itself and its conjugate.  Each mode is

- ``unstable`` when ``Re(lam) > tol``, ``marginal`` when ``|Re(lam)| <= tol``, else ``stable``;
- described by the states it moves: the invariant subspace of its eigenvalues (and their
  conjugates) from a sorted Schur form, which also covers a defective eigenvalue whose
  eigenvectors do not span its generalized eigenspace.  Each configuration coordinate (a
  position or an attitude error) is weighted by the row norm of an orthonormal basis of that
  subspace over itself and its rate (the rate divided by ``max(|lam|, 1 1/s)``, so that the
  rate of an oscillation weighs like its amplitude); metres and radians count alike (a 1 rad
  swing of a 1 m cable moves its end 1 m).  Row norms of an orthonormal basis do not depend on
  the basis chosen, so the names are well defined for repeated eigenvalues;
- tested for controllability by the PBH test: ``rank [A - lam I, B] < n`` at the mode's mean
  eigenvalue.  ``B`` holds the rotor inputs only (thrust and body torques of every quadrotor):
  the external forces of the model are disturbances, not actuators.  The lost rank is the number
  of singular values below ``RANK_TOL`` times the norm (balanced, see Tolerances); the left
  singular vectors of those
  singular values (``w^H A = lam w^H``, ``w^H B = 0``: a combination of states that evolves as
  ``exp(lam t)`` whatever the inputs do) name the uncontrollable states, every state by name
  (a free spin is its rate: ``cable1.wz``), rates weighted by ``max(|lam|, 1 1/s)``, the
  covector form of the scaling above.

Tolerances
----------
``tol = MARGINAL_TOL * ||A_b||_2``, with ``A_b = D^-1 A D`` the balanced ``A``
(:func:`scipy.linalg.matrix_balance`; the PBH test below uses ``A_b`` and ``D^-1 B`` too, which
have the same rank).  The eigenvalue solver balances too, so rounding perturbs ``A_b`` by
about ``eps ||A_b||`` and moves a simple eigenvalue by as much, but splits a Jordan block of
size two by ``sqrt(eps) ||A_b||`` (1.5e-8 ``||A_b||``); ``MARGINAL_TOL = 1e-6`` is 70 times
that, and a real part below it (8.5e-6 1/s for two_quad, 2.2e-3 1/s for three_quad_k4_elastic)
is a time constant of minutes to days. ``||A||`` itself would not do: an elastic cable's k/m
entries make it 1.5e6 for three_quad_k4_elastic (balanced 2.2e3, largest eigenvalue 1.2e3
1/s), and a -0.98 +- 44i bounce would count as marginal.

``RANK_TOL = 1e-10``, on the balanced pair with every input column scaled to ``||A_b||``.
Testing at the mean of a mode's eigenvalues (their trace over the invariant subspace, accurate
to ``eps ||A||`` even where the eigenvalues themselves are split) leaves a smallest singular
value of about ``eps`` for an uncontrollable mode. Measured at the hover of every shipped
formation (two_quad, three_quad, three_quad_equator, star1, star4, star8, three_quad_k4,
three_quad_k4_elastic): the lost singular values are at most 6e-17 of the scale, and the
weakest controllable mode keeps 7.3e-7 (three_quad_k4; 9e-6 to 1e-3 for the others). 1e-10 sits
six decades above the first and nearly four below the second.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.linalg

MARGINAL_TOL = 1e-6
"""Real parts within ``MARGINAL_TOL * ||A||_2`` of zero are marginal; also the grouping radius."""
RANK_TOL = 1e-10
"""Singular values of the balanced ``[A - lam I, B]`` below ``RANK_TOL`` times its norm are lost."""
MAX_NAMES = 12
"""States kept per mode: those within half the largest weight, at most this many."""
SHOWN = 4
"""States printed per mode by :func:`describe` (then an ellipsis)."""
ROTOR_INPUTS = ("thrust", "tx", "ty", "tz")
KINDS = ("unstable", "marginal", "stable")


@dataclass(frozen=True)
class Mode:
    """One mode of ``A``: an eigenvalue (with its repeats and conjugate) and what it moves.

    Attributes
    ----------
    eigenvalue : complex
        The mean of the mode's eigenvalues, imaginary part >= 0 [1/s].
    multiplicity : int
        How many eigenvalues it stands for (a complex mode: per sign of the imaginary part).
    kind : str
        ``unstable``, ``marginal`` or ``stable``.
    states : tuple of str
        Configuration coordinates it moves most, largest first.
    uncontrollable : int
        Rank lost by ``[A - lam I, B]`` (0: controllable).
    uncontrollable_states : tuple of str
        The states (left null vectors) no input reaches, largest first.
    """

    eigenvalue: complex
    multiplicity: int
    kind: str
    states: tuple[str, ...]
    uncontrollable: int = 0
    uncontrollable_states: tuple[str, ...] = ()


def rotor_columns(input_names: Sequence[str]) -> list[int]:
    """Columns of the rotor inputs (``<quad>.thrust, .tx, .ty, .tz``) among ``input_names``."""
    quads = [n[:-len(".thrust")] for n in input_names if n.endswith(".thrust")]
    index = {n: i for i, n in enumerate(input_names)}
    return [index[f"{q}.{c}"] for q in quads for c in ROTOR_INPUTS if f"{q}.{c}" in index]


def _named(weights: np.ndarray, names: Sequence[str]) -> tuple[str, ...]:
    # Rounded: equal weights (symmetric bodies) list in state order, not in rounding order.
    order = np.argsort(-np.round(weights, 9), kind="stable")
    top = weights[order[0]] if len(order) else 0.0
    if top <= 0:
        return ()
    return tuple(names[i] for i in order[:MAX_NAMES] if weights[i] >= 0.5 * top)


def _coordinate_weights(Z: np.ndarray, lam: complex) -> np.ndarray:
    """Weight of each configuration coordinate in the subspace spanned by the columns of ``Z``.

    The state is ``(q, v)`` with ``v`` the rates of ``q`` (root velocity; body rates, the
    derivatives of the attitude errors at a trim without rotation), half each.
    """
    n = Z.shape[0] // 2
    S = Z.copy()
    S[n:] /= max(abs(lam), 1.0)
    Q, _ = np.linalg.qr(S)
    rows = np.sum(np.abs(Q) ** 2, axis=1)
    return np.sqrt(rows[:n] + rows[n:])


def _clusters(eig: np.ndarray, radius: float) -> list[np.ndarray]:
    """Eigenvalues with Im >= 0 (or -radius) grouped by single linkage within ``radius``."""
    upper = np.flatnonzero(eig.imag >= -radius)
    groups: list[list[int]] = []
    for i in upper[np.lexsort((eig[upper].imag, -eig[upper].real))]:
        for g in groups:
            if any(abs(eig[i] - eig[j]) <= radius for j in g):
                g.append(i)
                break
        else:
            groups.append([i])
    return [np.array(g) for g in groups]


def analyse(A: np.ndarray, B: np.ndarray, state_names: Sequence[str]) -> list[Mode]:
    """The modes of ``(A, B)``, unstable first, then by decreasing real part.

    Parameters
    ----------
    A : numpy.ndarray
        (n, n) with ``n`` even: configuration coordinates, then their rates, in the same order
        (the minimal state of :mod:`slungload.linearize`).
    B : numpy.ndarray
        (n, m): the actuator inputs the PBH test uses.
    state_names : sequence of str
        The ``n`` state names.

    Returns
    -------
    list of Mode
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float).reshape(A.shape[0], -1)
    n = A.shape[0]
    if n % 2 or len(state_names) != n:
        raise ValueError("A must be square over configuration coordinates and their rates, "
                         "with one name per state")
    # Tolerances scale with the balanced A (module docstring). The PBH test runs on the
    # balanced pair (D^-1 A D, D^-1 B), whose rank is that of (A, B); left vectors map back as
    # D^-1 w.
    _, (d, _) = scipy.linalg.matrix_balance(A, permute=False, separate=True)
    # A state no other state feeds (a free spin's zero row) drives the balancing scale without
    # bound (1e15 for two_quad); scales are powers of two, and beyond 2^13 they carry nothing.
    d = np.clip(d, 2.0 ** -13, 2.0 ** 13)
    Ab = A / d[:, None] * d[None, :]
    Bb = B / d[:, None]
    # Each input column scaled to the size of A_b (scaling inputs changes no rank), so that
    # no actuator is lost below the tolerance only because of its units.
    size = max(np.linalg.norm(Ab, 2), 1e-300)
    norms = np.linalg.norm(Bb, axis=0)
    Bb = Bb[:, norms > 0] * (size / norms[norms > 0])
    eig = np.linalg.eigvals(A)
    radius = MARGINAL_TOL * size
    scale = max(np.linalg.norm(np.hstack([Ab, Bb]), 2), 1e-300)
    coordinates = list(state_names[: n // 2])
    modes = []
    for group in _clusters(eig, radius):
        lam = complex(np.mean(eig[group]))
        if abs(lam.imag) <= radius:
            lam = complex(lam.real, 0.0)
        if abs(lam) <= radius:  # zero to within rounding: say so
            lam = 0j
        members = eig[group]

        def chosen(z: complex, members: np.ndarray = members) -> bool:
            return bool(np.min(np.abs(np.concatenate([members, members.conj()]) - z))
                        <= radius)

        _, Z, sdim = scipy.linalg.schur(A.astype(complex), output="complex", sort=chosen)
        states = _named(_coordinate_weights(Z[:, :sdim], lam), coordinates)
        U, s, _ = np.linalg.svd(np.hstack([Ab - lam * np.eye(n), Bb]))
        lost = int(np.sum(s < RANK_TOL * scale))
        hidden: tuple[str, ...] = ()
        if lost:
            # Left vectors act on states: in the scaled coordinates (q, v / r) of
            # _coordinate_weights their rate components scale by r instead.
            W = U[:, n - lost:] / d[:, None]
            W[n // 2:] *= max(abs(lam), 1.0)
            W, _ = np.linalg.qr(W)
            hidden = _named(np.sqrt(np.sum(np.abs(W) ** 2, axis=1)), state_names)
        kind = ("unstable" if lam.real > radius else "marginal" if lam.real >= -radius
                else "stable")
        modes.append(Mode(lam, len(group), kind, states, lost, hidden))
    modes.sort(key=lambda m: (KINDS.index(m.kind), -m.eigenvalue.real, m.eigenvalue.imag))
    return modes


# --- words -----------------------------------------------------------------------------------

def _value(lam: complex) -> str:
    if lam.imag == 0:
        return "0" if lam.real == 0 else f"{lam.real:+.3g}"
    return f"{lam.real:+.3g} ± {lam.imag:.3g}i"


def _count(m: Mode) -> str:
    what = "pair" if m.eigenvalue.imag else "real mode"
    plural = "s" if m.multiplicity > 1 else ""
    return f"{m.multiplicity} {what}{plural}"


def _listed(names: Sequence[str]) -> str:
    return ", ".join(names[:SHOWN]) + (" …" if len(names) > SHOWN else "")


def describe(modes: Sequence[Mode], what: str = "hover") -> list[str]:
    """A few lines: stability, the unstable and marginal modes, the uncontrollable ones.

    ``what`` names the trim (``hover``, ``level flight at [2, 0, 0] m/s``).
    """
    unstable = [m for m in modes if m.kind == "unstable"]
    marginal = [m for m in modes if m.kind == "marginal"]
    hidden = [m for m in modes if m.uncontrollable]

    def items(ms: Sequence[Mode]) -> str:
        return "; ".join(f"{_count(m)} at {_value(m.eigenvalue)} 1/s ({_listed(m.states)})"
                         for m in ms)

    if unstable:
        lines = [f"open-loop {what} is unstable: {items(unstable)}"]
    elif marginal:
        lines = [f"open-loop {what} is marginally stable (no eigenvalue with Re > 0)"]
    else:
        lines = [f"open-loop {what} is asymptotically stable"]
    if marginal:
        lines.append(f"marginal: {items(marginal)}")
    if hidden:
        lines.append("uncontrollable from the rotors: " + "; ".join(
            f"{m.uncontrollable} at {_value(m.eigenvalue)} 1/s "
            f"({_listed(m.uncontrollable_states)})" for m in hidden))
    else:
        lines.append("every mode is controllable from the rotors (PBH test)")
    return lines


# --- export ----------------------------------------------------------------------------------

def to_columns(modes: Sequence[Mode]) -> dict[str, list]:
    """The modes as parallel lists (the ``mode_*`` entries of a linearization file)."""
    return {"mode_real": [m.eigenvalue.real for m in modes],
            "mode_imag": [m.eigenvalue.imag for m in modes],
            "mode_multiplicity": [m.multiplicity for m in modes],
            "mode_kind": [m.kind for m in modes],
            "mode_states": [",".join(m.states) for m in modes],
            "mode_uncontrollable": [m.uncontrollable for m in modes],
            "mode_uncontrollable_states": [",".join(m.uncontrollable_states) for m in modes]}


def from_columns(d: dict[str, Sequence]) -> list[Mode]:
    """The inverse of :func:`to_columns`."""
    def names(text: str) -> tuple[str, ...]:
        return tuple(s for s in str(text).split(",") if s)

    return [Mode(complex(float(re), float(im)), int(k), str(kind), names(st), int(u), names(us))
            for re, im, k, kind, st, u, us in zip(
                *(d[key] for key in ("mode_real", "mode_imag", "mode_multiplicity", "mode_kind",
                                     "mode_states", "mode_uncontrollable",
                                     "mode_uncontrollable_states")), strict=True)]
