"""The plant's state as the NMPC's model sees it, when the two models differ.

The NMPC may run on a simpler model than the plant: rigid cables (one body each) controlling
cables of several links, elastic or not.  The quadrotors and the load are the same bodies in
both, so their states are copied by name.  An NMPC cable stands for the plant's chain of the
same name: its axis is the chain's chord (top attach point to bottom attach point), its rate
the chord's turn rate (no spin about the axis, which no input reaches).  The slider states of
elastic plant cables have no counterpart.  The NMPC model's quadrotors then sit a chain's sag
closer to the load than the plant's: that is part of the model error the flight measures.
"""

from __future__ import annotations

import numpy as np

from slungload.derive.errors import UserError
from slungload.model.core import Model
from slungload.rotation import quat_conj, quat_rotate
from slungload.tension import cable_chains


def _axis_quat(d: np.ndarray) -> np.ndarray:
    """The shortest rotation taking the body z axis to the unit vector ``d`` (w, x, y, z)."""
    z = np.array([0.0, 0.0, 1.0])
    c = float(np.dot(z, d))
    if c < -1 + 1e-12:  # upside down: half a turn about x
        return np.array([0.0, 1.0, 0.0, 0.0])
    axis = np.cross(z, d)
    q = np.concatenate([[1.0 + c], axis])
    return q / np.linalg.norm(q)


class StateMap:
    """Plant state to NMPC-model state (module docstring); the identity for equal layouts.

    Raises
    ------
    UserError
        When the NMPC model has a body the plant lacks, or a cable that is no plant chain.
    """

    def __init__(self, plant: Model, plant_params: np.ndarray, model: Model, source: str):
        self.plant, self.model = plant, model
        self.params = np.asarray(plant_params, dtype=float)
        P, M = plant.layout, model.layout
        self.identity = P.bodies == M.bodies and P.nx == M.nx
        if self.identity:
            return
        chains = cable_chains(plant)
        self.chains: dict[str, list[str]] = {}
        for b in M.bodies:
            if M.kinds[b] == "cable":
                if b not in chains:
                    raise UserError(f"[nmpc] model {model.name}: cable {b} is no cable of the "
                                    f"plant {plant.name} (its cables: {', '.join(chains)})",
                                    source, "nmpc.model")
                self.chains[b] = chains[b]
            elif b not in P.bodies:
                raise UserError(f"[nmpc] model {model.name}: no body {b} in the plant "
                                f"{plant.name}", source, "nmpc.model")
        value = dict(zip(P.param_names, self.params, strict=True))
        self.lengths = {link: value[f"{link}.length"] for c in self.chains.values()
                        for link in c}

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """The NMPC model's state for the plant state ``x``."""
        if self.identity:
            return x
        P, M = self.plant.layout, self.model.layout
        nbp, nbm = len(P.bodies), len(M.bodies)
        vp, vm = 3 + 4 * nbp, 3 + 4 * nbm
        out = np.zeros(M.nx)
        out[0:3], out[vm:vm + 3] = x[0:3], x[vp:vp + 3]
        pos, vel = self.plant.kinematics(x, self.params)
        pos, vel = pos.reshape(-1, 3), vel.reshape(-1, 3)
        for k, b in enumerate(M.bodies):
            i_m, w_m = M.quaternion_slots[k], vm + 3 + 3 * k
            if b not in self.chains:
                j = P.bodies.index(b)
                i_p, w_p = P.quaternion_slots[j], vp + 3 + 3 * j
                out[i_m:i_m + 4], out[w_m:w_m + 3] = x[i_p:i_p + 4], x[w_p:w_p + 3]
                continue
            ends = []
            for link, sign in ((self.chains[b][0], -0.5), (self.chains[b][-1], 0.5)):
                j = P.bodies.index(link)
                q = x[P.quaternion_slots[j]:P.quaternion_slots[j] + 4]
                omega = quat_rotate(q, x[vp + 3 + 3 * j:vp + 6 + 3 * j])  # to the world
                arm = sign * self.lengths[link] * quat_rotate(q, np.array([0.0, 0.0, 1.0]))
                ends.append((pos[j] + arm, vel[j] + np.cross(omega, arm)))
            (top, v_top), (bottom, v_bottom) = ends
            chord = bottom - top
            length = float(np.linalg.norm(chord))
            d = chord / length
            q = _axis_quat(d)
            d_dot = (v_bottom - v_top) / length
            omega_world = np.cross(d, d_dot)  # the chord's turn, no spin about it
            out[i_m:i_m + 4] = q
            out[w_m:w_m + 3] = quat_rotate(quat_conj(q), omega_world)
        return out
