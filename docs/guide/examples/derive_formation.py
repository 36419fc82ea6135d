"""Step 2: derive short_pair.toml, load the generated model and check that it hovers.

Usage: SLUNGLOAD_MODELS=DIR python docs/guide/examples/derive_formation.py [OUT_DIR]

Runs ``slungload derive short_pair.toml`` (into $SLUNGLOAD_MODELS, else the user data folder,
e.g. ~/.local/share/slungload/models), loads the model with the C backend (compiled on first
use into the compile cache) and evaluates the right-hand side at the level hover with each
quadrotor's weight-share thrust: every acceleration must vanish. Writes OUT_DIR/derive.json
(default out/guide/derive).
"""

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from slungload.locations import models_dir
from slungload.model import load_model
from slungload.trim import level_state, thrust_solution

HERE = Path(__file__).resolve().parent
FILE = HERE / "short_pair.toml"


def main(out: Path) -> dict:
    """Derive short_pair, load it and evaluate it at hover; return the facts."""
    t0 = time.perf_counter()
    # The command line a user types; --force is not needed, the folder is short_pair's own.
    subprocess.run([sys.executable, "-m", "slungload.cli", "derive", str(FILE)], check=True)
    t1 = time.perf_counter()
    model = load_model("short_pair", backend="c")  # compiles on first use
    t2 = time.perf_counter()

    L = model.layout
    params = model.default_params
    x = level_state(model, (0.0, 0.0, -5.0))
    thrusts, _ = thrust_solution(model, x, params)
    u = np.zeros(L.nu)
    for quad, thrust in zip(L.quadrotors, thrusts, strict=True):
        u[L.input_index(f"{quad}.thrust")] = thrust
    rates = model.rhs(0.0, x, u, params)
    print(f"{L.name}: {L.nx} states, {L.nu} inputs, bodies {', '.join(L.bodies)}")
    print(f"hover thrusts {np.round(thrusts, 4).tolist()} N; "
          f"largest rate at hover {np.abs(rates).max():.1e}")
    facts = {"models_dir": str(models_dir()), "files": sorted(
        p.name for p in (models_dir() / "short_pair").iterdir()),
        "nx": L.nx, "nu": L.nu, "bodies": list(L.bodies),
        "hover_thrust_N": [float(t) for t in thrusts],
        "hover_max_rate": float(np.abs(rates).max()),
        "derive_s": t1 - t0, "load_s": t2 - t1}
    out.mkdir(parents=True, exist_ok=True)
    (out / "derive.json").write_text(json.dumps(facts, indent=1))
    return facts


if __name__ == "__main__":
    main(Path(sys.argv[1] if len(sys.argv) > 1 else "out/guide/derive"))
