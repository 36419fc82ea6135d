"""Step 5: export short_pair's hover linearization to MATLAB and read it back with SciPy.

Usage: SLUNGLOAD_MODELS=DIR python docs/guide/examples/export_matlab.py [OUT_DIR]

Runs ``slungload linearize short_pair --trim hover --out OUT_DIR/short_pair_hover.mat``
(default OUT_DIR out/guide/matlab), then loads the file with ``scipy.io.loadmat`` the way
MATLAB's ``load`` sees it: A, B, C, D as double matrices and the names as cell arrays.
"""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import scipy.io


def main(out: Path) -> dict:
    """Write the .mat file and read it back; return its shapes and names."""
    out.mkdir(parents=True, exist_ok=True)
    mat = out / "short_pair_hover.mat"
    subprocess.run([sys.executable, "-m", "slungload.cli", "linearize", "short_pair",
                    "--trim", "hover", "--out", str(mat)], check=True)

    data = scipy.io.loadmat(mat)
    A, B, C, D = (data[k] for k in ("A", "B", "C", "D"))
    states = [str(c[0]) for c in data["state_names"].ravel()]   # a cell array of strings
    inputs = [str(c[0]) for c in data["input_names"].ravel()]
    print(f"{mat.name}: A {A.shape}, B {B.shape}, C {C.shape}, D {D.shape}")
    print(f"states {states[0]} ... {states[-1]}; inputs {inputs[0]} ... {inputs[-1]}")
    print(f"trim thrust of lead: {data['u_trim'].ravel()[inputs.index('lead.thrust')]:.4f} N")
    facts = {"file": mat.name, "A": list(A.shape), "B": list(B.shape), "C": list(C.shape),
             "D": list(D.shape), "states": states, "inputs": inputs,
             "max_real_eig_A": float(np.linalg.eigvals(A).real.max())}
    (out / "matlab.json").write_text(json.dumps(facts, indent=1))
    return facts


if __name__ == "__main__":
    main(Path(sys.argv[1] if len(sys.argv) > 1 else "out/guide/matlab"))
