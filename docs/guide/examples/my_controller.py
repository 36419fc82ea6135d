"""Step 7: a controller of your own, registered from user code, flown on short_pair.

Usage: SLUNGLOAD_MODELS=DIR python docs/guide/examples/my_controller.py [OUT_DIR]

``CascadeController`` is a textbook cascade per quadrotor: velocity errors (in the heading
frame) ask for a tilt and a thrust change, and a PD loop on the Euler angles and body rates
gives the torques. It implements the ``Controller`` protocol of slungload.control.law using
only ``ops`` arithmetic, so the compiled C loop runs it. ``register_controller`` makes its
name known without editing the package: from then on a flight file may say
``controller = "cascade"`` (or list it in ``compare``). The script flies step 3's flight with
that one line changed. Writes OUT_DIR (default out/guide/controller) with the flight file,
trajectory.csv and summary.json.
"""

import sys
from pathlib import Path
from typing import Any

from slungload.control.heading import to_heading_frame
from slungload.control.registry import register_controller
from slungload.flight.outputs import write_outputs
from slungload.flight.setup import quad_params
from slungload.flight.simulate import simulate
from slungload.rotation import wrap_angle
from slungload.scenarios.flight import load_scenario

HERE = Path(__file__).resolve().parent
FLIGHT = HERE / "short-pair-flight.toml"


class CascadeController:
    """Velocity loop -> attitude loop per quadrotor.

    Parameters
    ----------
    quads : list of (name, mass, Ixx, Iyy, Izz, arm, trim thrust, g)
        Leader first.
    k_v, k_vz : float
        Horizontal and vertical velocity gains [1/s].
    w_att, w_yaw : float
        Natural frequency of the tilt and heading loops [rad/s], critically damped.
    """

    name = "cascade"
    symbolic = True             # commands() uses ops arithmetic only: compilable
    follows_references = True   # it tracks the guidance's follower references

    def __init__(self, quads: list[tuple], k_v: float = 1.5, k_vz: float = 4.0,
                 w_att: float = 8.0, w_yaw: float = 3.0, max_tilt: float = 0.35):
        self.quads = quads
        self.gains = {"k_v": k_v, "k_vz": k_vz, "w_att": w_att, "w_yaw": w_yaw,
                      "max_tilt": max_tilt}

    def add_parameters(self, block: Any) -> dict[str, Any]:
        """Every number is a law parameter, so one compiled loop serves any gains."""
        values = {f"cascade.{k}": v for k, v in self.gains.items()}
        for name, m, Ix, Iy, Iz, d, trim, g in self.quads:
            values.update({f"{name}.cascade": [m, Ix, Iy, Iz, d, trim, g]})
        for key in values:
            block.add(key, (7,) if key.endswith(".cascade") else ())
        return values

    def commands(self, ops: Any, t: Any, x: Any, measured: list, references: list,
                 p: dict[str, Any]) -> list[tuple]:
        """``(U1, U2, U3, U4)`` per quadrotor; torques are ``(d U2, d U3, U4)``."""
        k_v, k_vz = p["cascade.k_v"], p["cascade.k_vz"]
        w, wy, tilt = p["cascade.w_att"], p["cascade.w_yaw"], p["cascade.max_tilt"]
        out = []
        for (name, *_), s, (vx_ref, vy_ref, vz_ref, psi_ref) in zip(self.quads, measured,
                                                                   references, strict=True):
            m, Ix, Iy, Iz, d, trim, g = (p[f"{name}.cascade"][i] for i in range(7))
            # Velocity error in the heading frame (forward, right), NED.
            ef, er = to_heading_frame(ops, s.psi, vx_ref - s.vx, vy_ref - s.vy)
            # Thrust along body -z: pitch down (theta < 0) accelerates forward, roll right
            # (phi > 0) accelerates right.
            theta_c = ops.clip(-k_v * ef / g, -tilt, tilt)
            phi_c = ops.clip(k_v * er / g, -tilt, tilt)
            U1 = (trim + m * k_vz * (s.vz - vz_ref)) / (ops.cos(s.phi) * ops.cos(s.theta))
            U2 = Ix * (w * w * (phi_c - s.phi) - 2.0 * w * s.p) / d
            U3 = Iy * (w * w * (theta_c - s.theta) - 2.0 * w * s.q) / d
            U4 = Iz * (wy * wy * wrap_angle(ops, psi_ref - s.psi) - 2.0 * wy * s.r)
            out.append((U1, U2, U3, U4))
        return out


def cascade_factory(setup: dict[str, Any]) -> CascadeController:
    """What CONTROLLERS holds: the setup so far (scenario, model, params, quads, slots) in."""
    model, params = setup["model"], setup["params"]
    quads = []
    for q in setup["quads"]:
        qp = quad_params(model, params, q.name)
        quads.append((q.name, qp.m, qp.Ix, qp.Iy, qp.Iz, qp.d, q.trim, qp.g))
    return CascadeController(quads)


def main(out: Path) -> dict:
    """Register the cascade, fly it and write its outputs; return the summary."""
    register_controller("cascade", cascade_factory)    # from user code
    out.mkdir(parents=True, exist_ok=True)
    flight = out / "short-pair-cascade.toml"
    flight.write_text(FLIGHT.read_text().replace('controller = "lqt"', 'controller = "cascade"')
                      .replace('name = "short-pair"', 'name = "short-pair-cascade"'))
    scenario = load_scenario(str(flight))
    result = simulate(scenario, backend="c")
    write_outputs(result, out, figures=False, animation=False)
    s = result.summary
    error = s["formation_error_m"]["wing"]["max_abs"]
    vel = s["leader_velocity_rms_error_mps"]
    print(f"{s['controller']} ({s['loop']} loop): wing's largest error x / y / z "
          f"{error['x']:.3f} / {error['y']:.3f} / {error['z']:.4f} m; leader velocity RMS error "
          f"{vel['norm']:.3f} m/s; peak load swing {s['load_peak_deg']['swing']:.1f} deg")
    return s


if __name__ == "__main__":
    main(Path(sys.argv[1] if len(sys.argv) > 1 else "out/guide/controller"))
