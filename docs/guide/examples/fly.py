"""Step 3: fly short_pair with the paper's controllers (LQT + Lyapunov guidance).

Usage: SLUNGLOAD_MODELS=DIR python docs/guide/examples/fly.py [OUT_DIR] [--no-figures]

Runs ``slungload simulate short-pair-flight.toml --out OUT_DIR`` (default out/guide/fly), the
command a user types, then reads summary.json and prints the follower's largest formation
error, the load's peak swing, the least cable tension and whether a rotor saturated.
Needs the model from derive_formation.py.
"""

import json
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
FLIGHT = HERE / "short-pair-flight.toml"


def main(out: Path, figures: bool = True) -> dict:
    """Fly the flight file into ``out``; return a few numbers of its summary."""
    command = [sys.executable, "-m", "slungload.cli", "simulate", str(FLIGHT), "--out",
               str(out)]
    subprocess.run(command + ([] if figures else ["--no-figures"]), check=True,
                   stdout=subprocess.DEVNULL)
    summary = json.loads((out / "summary.json").read_text())
    error = summary["formation_error_m"]["wing"]["max_abs"]
    tension = summary["cables"]["min_tension_N"]
    facts = {
        "max_error_m": {k: error[k] for k in ("x", "y", "z")},
        "load_swing_deg": summary["load_peak_deg"]["swing"],
        "least_tension_N": min(c["value"] for c in tension.values()),
        "rigid_cable_valid": summary["cables"]["rigid_cable_valid"],
        "saturated_s": summary["saturated_s"],
        "loop": summary["loop"],
    }
    print(f"wing's largest formation error x / y / z: {error['x']:.3f} / {error['y']:.3f} / "
          f"{error['z']:.4f} m")
    print(f"peak load swing {facts['load_swing_deg']:.1f} deg; least cable tension "
          f"{facts['least_tension_N']:.3f} N; rotors saturated {facts['saturated_s']:g} s; "
          f"{facts['loop']} loop")
    return facts


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if a != "--no-figures"]
    main(Path(args[0] if args else "out/guide/fly"), figures="--no-figures" not in sys.argv)
