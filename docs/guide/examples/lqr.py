"""Step 4: linearize short_pair at hover and design an LQR with python-control.

Usage: SLUNGLOAD_MODELS=DIR python docs/guide/examples/lqr.py [OUT_DIR]

Solves the hover trim, linearizes it in minimal coordinates (attitude errors as rotation
vectors), keeps the rotor inputs (thrust and body torques of both quadrotors), drops the
directions no rotor input reaches (each cable's spin about its own axis), designs
``control.lqr`` on the rest and checks that every closed-loop eigenvalue there is in the left
half plane. Writes OUT_DIR/lqr.npz (the gain on the full minimal state, A, B and the names)
and OUT_DIR/lqr.json (default out/guide/lqr).
"""

import json
import sys
from pathlib import Path

import control
import numpy as np

from slungload.control.formation_lqr import controllable_subspace, rotor_inputs
from slungload.linearize import linearize
from slungload.model import load_model
from slungload.trim import hover


def main(out: Path) -> dict:
    """Design the LQR and check its closed loop; return the facts."""
    model = load_model("short_pair")
    trim = hover(model)
    lin = linearize(model, trim)
    rotors = rotor_inputs(model)          # lead.thrust, lead.tx, ..., wing.tz
    A, B = lin.A, lin.B[:, rotors]
    print(f"hover trim residual {trim.residual:.1e}; A {A.shape}, B {B.shape}; open loop "
          f"max Re(eig) {np.linalg.eigvals(A).real.max():+.3f}")

    # The rotors cannot spin a cable about its own axis: those modes are uncontrollable, so
    # (A, B) is not stabilizable and no LQR exists on the full state. Restrict it.
    V, U = controllable_subspace(A, B)
    stuck = sorted({lin.state_names[i] for u in U.T for i in np.flatnonzero(np.abs(u) > 1e-6)})
    print(f"controllable: {V.shape[1]} of {A.shape[0]} directions; the rest is spanned by "
          f"{', '.join(stuck)}")

    # Weights: position and attitude errors 1, rates 0.1; inputs 1 (N, N m).
    q = np.where([n.split(".")[1].startswith(("v", "w")) for n in lin.state_names], 0.1, 1.0)
    Q = V.T @ np.diag(q) @ V
    R = np.eye(B.shape[1])
    K_r, _, poles = control.lqr(V.T @ A @ V, V.T @ B, Q, R)
    K = K_r @ V.T                          # du = -K dz on the full minimal state
    closed = np.linalg.eigvals(V.T @ (A - B @ K) @ V)
    print(f"closed loop on the controllable part: max Re(eig) {closed.real.max():+.3f} "
          f"(slowest time constant {-1 / closed.real.max():.2f} s)")
    assert closed.real.max() < 0, "the LQR closed loop is not stable"

    out.mkdir(parents=True, exist_ok=True)
    np.savez(out / "lqr.npz", K=K, A=A, B=B, V=V, state_names=np.array(lin.state_names),
             input_names=np.array([lin.input_names[i] for i in rotors]))
    facts = {"states": A.shape[0], "controllable": V.shape[1], "uncontrollable": stuck,
             "open_loop_max_real": float(np.linalg.eigvals(A).real.max()),
             "closed_loop_max_real": float(closed.real.max()),
             "python_control": control.__version__}
    (out / "lqr.json").write_text(json.dumps(facts, indent=1))
    return facts


if __name__ == "__main__":
    main(Path(sys.argv[1] if len(sys.argv) > 1 else "out/guide/lqr"))
