"""The NMPC as a controller of the flight law (``controller = "nmpc"``).

What it tracks: the formation's hover geometry carried along the leader's profile.  The
reference of every node is the hover trim of the NMPC model at the flight's start, moved by the
integral of the leader's velocity reference, with every body's velocity that reference and
every quadrotor turned to the heading reference (world-frame offsets: the geometry does not
turn).  Its cost is the time-varying LQR's (:mod:`slungload.control.tvlqr`): ``z^T Q z +
du^T R du`` per interval in minimal coordinates, with the infinite-horizon LQR of the hover as
terminal cost, so that without active constraints it *is* that LQR near hover.

What it measures: like ``tvlqr``, the quadrotors' attitudes and rates from their sensors, the
rest from the plant state (there is no estimator).

It solves a QP every step in compiled C and HPIPM called from Python, so it flies in the Python
loop only: the compiled flight loop is one generated C function of the law, and the QP solver
cannot be part of it.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from typing import Any

import numpy as np

from slungload.control.blocks import NamedBlock
from slungload.control.formation_lqr import rotor_inputs, spin_axes
from slungload.control.law import QuadMeasurement, QuadSlots
from slungload.control.tvlqr import expm_step, hover_terminal, weight_matrices
from slungload.control.tvlqr_law import euler_quat
from slungload.derive.errors import UserError
from slungload.model.core import Model
from slungload.nmpc.condensed import CondensedQP
from slungload.nmpc.horizon import build
from slungload.nmpc.qp import StageQP
from slungload.nmpc.rti import RealTimeIteration
from slungload.nmpc.settings import NMPCSettings
from slungload.nmpc.state_map import StateMap
from slungload.planning.dynamics import rotor_map
from slungload.rotation import quat_mul, yaw_quat
from slungload.trim import solve_trim

OFFSET_TOLERANCE = 0.01
"""m: how far a follower's offset may be from the hover geometry the NMPC tracks."""
FINE_STEP = 1e-3
"""s: the grid on which the leader's velocity reference is integrated to a position."""


def _sqrtm(M: np.ndarray) -> np.ndarray:
    """Symmetric square root of a positive semi-definite matrix (negative rounding clipped)."""
    w, V = np.linalg.eigh(0.5 * (M + M.T))
    return (V * np.sqrt(np.clip(w, 0.0, None))) @ V.T


def _percentile(values: Sequence[float], q: float) -> float:
    return float(np.percentile(np.asarray(values), q)) if len(values) else math.nan


class NMPCController:
    """Real-time-iteration NMPC of the whole formation (module docstring).

    Parameters
    ----------
    scenario : FlightScenario
        The flight (leader profile, start, control rate, rotor limits).
    model : Model
        The NMPC's own model (may differ from the plant in parameters).
    params : numpy.ndarray
        Its parameters.
    settings : NMPCSettings
        The ``[nmpc]`` table.
    slots : sequence of QuadSlots
        Every quadrotor in the law's order.
    rotor_limits : sequence of (float, float)
        Least and largest thrust per rotor of every quadrotor [N], as the law saturates.
    arms : sequence of float
        Every quadrotor's lever arm [m].
    state_map : StateMap
        The plant's state to the NMPC model's.
    """

    name = "nmpc"
    symbolic = False
    follows_references = False

    def __init__(self, scenario: Any, model: Model, params: np.ndarray,
                 settings: NMPCSettings, slots: Sequence[QuadSlots],
                 rotor_limits: Sequence[tuple[float, float]], arms: Sequence[float],
                 state_map: StateMap):
        self.scenario, self.model, self.settings = scenario, model, settings
        self.state_map = state_map
        self.slots, self.arms = tuple(slots), [float(a) for a in arms]
        L = model.layout
        self.layout = L
        s = settings
        self.h = s.interval
        self.period = 1.0 / scenario.control_rate
        self.trim = solve_trim(model, params=params, root_position=scenario.load_position)
        self._check_offsets(params)
        rotor = rotor_inputs(model)
        self.B_rotor = rotor_map(model)[rotor]
        self.f_hover = np.linalg.lstsq(self.B_rotor, self.trim.u[rotor], rcond=None)[0]
        self.u_hover = self.trim.u[rotor]
        Q, R = weight_matrices(model, s.q, s.r)
        A_h, B_h = expm_step(model, self.trim.x, self.trim.u, params, self.h, rotor)
        try:
            P, self.K_hover, V, U = hover_terminal(A_h, B_h, Q, R, self.h)
        except (ValueError, np.linalg.LinAlgError) as exc:
            # Measured on three_quad_k4: no DARE solution at 0.1 s intervals, one at 0.05 s.
            raise UserError(f"the hover LQR of {model.name} over intervals of {self.h:g} s, the "
                            f"NMPC's terminal cost, has no solution ({exc}); use more nodes "
                            "(shorter intervals) for this model", scenario.source,
                            "nmpc.nodes") from None
        self.spins = spin_axes(model, U)
        Pi = V @ V.T
        self.Q, self.R, self.P = Pi @ Q @ Pi, R, P
        self.horizon = build(model, s.nodes, s.substeps, self.spins, s.tension_min,
                             s.separation_min, s.refresh)
        ng = len(self.horizon.labels)
        qp_class = CondensedQP if s.qp_solver == "daqp" else StageQP
        self.qp = qp_class(s.nodes, L.nx, self.horizon.nf, ng, s.qp_iterations)
        lo = np.repeat([b[0] for b in rotor_limits], 4)
        hi = np.repeat([b[1] for b in rotor_limits], 4)
        weights = (_sqrtm(self.Q), np.sqrt(np.diag(R)), _sqrtm(P))
        self.rti = RealTimeIteration(self.horizon, self.qp, params, self.h, (lo, hi), weights,
                                     tuple(L.quaternion_slots), s.refresh)
        self._reference_grid()

    def _check_offsets(self, params: np.ndarray) -> None:
        """The followers' offsets must be the model's hover geometry (what the NMPC tracks)."""
        L, s = self.layout, self.scenario
        pos = self.model.kinematics(self.trim.x, params)[0]
        lead = pos[L.bodies.index(L.quadrotors[0])]
        for f in s.followers:
            if f.offset is None:
                continue
            geometric = pos[L.bodies.index(f.quadrotor)] - lead
            if np.max(np.abs(np.subtract(f.offset, geometric))) > OFFSET_TOLERANCE:
                raise UserError(
                    f"the NMPC tracks the hover geometry of {self.model.name}, where "
                    f"{f.quadrotor} is at {np.round(geometric, 4).tolist()} m from the leader, "
                    f"not {list(f.offset)}", s.source, "follower.offset")
        if any(any(f.offset_rate) for f in s.followers):
            raise UserError("the NMPC tracks the hover geometry; offset_rate must be zero",
                            s.source, "follower.offset_rate")

    # -- references -----------------------------------------------------------------------

    def _reference_grid(self) -> None:
        """The leader's reference, and its integral, on a fine grid up to the last horizon."""
        s = self.scenario
        end = s.duration + self.settings.horizon + self.period
        t = np.arange(0.0, end + FINE_STEP, FINE_STEP)
        ref = s.leader.sample(t)
        v = ref[:, :3]
        disp = np.concatenate([np.zeros((1, 3)), np.cumsum(0.5 * (v[1:] + v[:-1]) * FINE_STEP,
                                                            axis=0)])
        self._t, self._ref, self._disp = t, ref, disp
        self._psi_rate = s.leader.heading_rate(t)

    def references(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Node states ``(N+1, nx)`` and rotor inputs ``(N, 4 nq)`` of the horizon from ``t``."""
        L, N = self.layout, self.settings.nodes
        tk = t + self.h * np.arange(N + 1)
        ref = np.stack([np.interp(tk, self._t, self._ref[:, c]) for c in range(4)], axis=1)
        disp = np.stack([np.interp(tk, self._t, self._disp[:, c]) for c in range(3)], axis=1)
        rate = np.interp(tk, self._t, self._psi_rate)
        X = np.tile(self.trim.x, (N + 1, 1))
        nb = len(L.bodies)
        v0 = 3 + 4 * nb
        X[:, 0:3] += disp
        X[:, v0:v0 + 3] = ref[:, :3]
        for q in L.quadrotors:
            k = L.bodies.index(q)
            i, w = L.quaternion_slots[k], v0 + 3 + 3 * k
            q0 = self.trim.x[i:i + 4]
            X[:, i:i + 4] = [quat_mul(yaw_quat(psi), q0) for psi in ref[:, 3]]
            X[:, w + 2] = rate
        return X, np.tile(self.u_hover, (N, 1))

    # -- the law's interface ---------------------------------------------------------------

    def add_parameters(self, block: NamedBlock) -> dict[str, Any]:
        """None: the NMPC keeps its own numbers."""
        return {}

    def _measured_state(self, x: Sequence[float], measured: list[QuadMeasurement]
                        ) -> np.ndarray:
        """The plant state with every quadrotor's attitude and rates as its sensors give them."""
        z = np.array(x, dtype=float)
        for sl, m in zip(self.slots, measured, strict=True):
            z[sl.quaternion:sl.quaternion + 4] = euler_quat(np, m.phi, m.theta, m.psi)
            z[sl.rate:sl.rate + 3] = (m.p, m.q, m.r)
        return z

    def rotor_thrusts(self, t: float, x: np.ndarray) -> np.ndarray:
        """One real-time iteration at ``t`` from state ``x``: the rotor thrusts to fly."""
        Xref, Uref = self.references(t)
        if self.rti.X is None:
            X0 = Xref.copy()
            X0[0] = x
            self.rti.start(X0, np.tile(self.f_hover, (self.settings.nodes, 1)))
        else:
            self.rti.shift(self.period / self.h)
        return self.rti.step(x, Xref, Uref)

    def commands(self, ops: Any, t: Any, x: Sequence[Any], measured: list[QuadMeasurement],
                 references: list[tuple], p: dict[str, Any]) -> list[tuple]:
        """The first input of the horizon as ``(U1, U2, U3, U4)`` per quadrotor."""
        f = self.rotor_thrusts(float(t), self.state_map(self._measured_state(x, measured)))
        u = self.B_rotor @ f
        return [(u[4 * i], u[4 * i + 1] / d, u[4 * i + 2] / d, u[4 * i + 3])
                for i, d in enumerate(self.arms)]

    def summary(self) -> dict[str, Any]:
        """Solve times per control step and what happened when a QP failed (summary.json)."""
        tm, s = self.rti.times, self.settings
        total = np.asarray(tm.total)
        rest = total - np.asarray(tm.model) - np.asarray(tm.qp)

        def stats(v: Sequence[float]) -> dict[str, float]:
            return {"median_ms": 1e3 * _percentile(v, 50), "p99_ms": 1e3 * _percentile(v, 99),
                    "max_ms": 1e3 * (float(np.max(v)) if len(v) else math.nan)}

        load = os.getloadavg()[0] if hasattr(os, "getloadavg") else math.nan
        return {
            "model": self.model.name, "horizon_s": s.horizon, "nodes": s.nodes,
            "substeps": s.substeps, "refresh": s.refresh, "tension_min_N": s.tension_min,
            "separation_min_m": s.separation_min, "qp_solver": s.qp_solver,
            "compiled": self.horizon.compiled,
            "steps": int(total.size),
            "solve_time": {"what": "wall time of the whole control step in this process (model "
                           "and Jacobians, QP, the rest), every control step",
                           "total": stats(total), "model_and_jacobians": stats(tm.model),
                           "qp": stats(tm.qp), "rest": stats(rest),
                           "load_average_1min": load},
            "steps_over_control_period": int(np.sum(total > self.period)),
            "control_period_ms": 1e3 * self.period,
            "qp_iterations": {"median": _percentile(tm.qp_iterations, 50),
                              "max": int(max(tm.qp_iterations, default=0))},
            "relaxed_steps": tm.relaxed, "kept_steps": tm.failures,
            "qp_failure_status": dict(tm.failure_status),
            "fallback": "when the QP with the tension and separation constraints fails "
                        "(infeasible horizon or solver failure) the same QP without them is "
                        "flown (relaxed_steps); when that fails too, the previous solution "
                        "shifted by the period is kept and its first input flown (kept_steps)",
        }


def from_setup(setup: dict[str, Any], settings: NMPCSettings, model: Model,
               params: np.ndarray) -> NMPCController:
    """The controller of a flight's setup (``flight.setup``'s registry factory calls it)."""
    s = setup["scenario"]
    if s.offset_frame != "world":
        raise UserError("the NMPC tracks world-frame offsets only", s.source,
                        "guidance.offset_frame")
    state_map = StateMap(setup["model"], setup["params"], model, s.source)
    quads = setup["quads"]
    return NMPCController(s, model, params, settings, setup["slots"],
                          [(q.f_min, q.f_max) for q in quads], [q.arm for q in quads],
                          state_map)
