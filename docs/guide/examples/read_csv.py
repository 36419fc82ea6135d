"""Step 6: read a flight's trajectory.csv with pandas, with the unit of every column.

Usage: python docs/guide/examples/read_csv.py FLIGHT_DIR [OUT_DIR]

FLIGHT_DIR is a folder ``slungload simulate`` wrote (default out/guide/fly, from fly.py).
pandas is optional (``pip install pandas``; the ``test`` extra has it): slungload itself
writes and reads its CSV with NumPy. Writes OUT_DIR/units.csv (one row per column: name,
unit, meaning, frame) and OUT_DIR/csv.json (default out/guide/csv).
"""

import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from slungload.output import column_family, column_units


def main(flight: Path, out: Path) -> dict:
    """Read ``flight``/trajectory.csv with its units; return a few numbers."""
    df = pd.read_csv(flight / "trajectory.csv")      # float64 columns, round-trip exact
    units = column_units(df.columns)                  # every column's SI unit
    print(f"{len(df)} rows x {len(df.columns)} columns, t = {df.t.iloc[0]:g} .. "
          f"{df.t.iloc[-1]:g} {units['t']}")
    for name in ("load.z", "wing.dx", "lead.psi", "load.swing", "rope_a.tension_top",
                 "lead.rpm1"):
        print(f"  {name:20} [{units[name]:5}] {column_family(name).meaning}")

    # Angles are radians in the CSV; convert for a plot or a table.
    swing_deg = np.degrees(df["load.swing"].abs().max())
    height = -df["load.z"]                            # NED: z is down
    print(f"peak load swing {swing_deg:.1f} deg; the load climbed "
          f"{height.iloc[-1] - height.iloc[0]:.2f} m")

    out.mkdir(parents=True, exist_ok=True)
    table = pd.DataFrame([{"column": n, "unit": u, "meaning": column_family(n).meaning,
                           "frame": column_family(n).frame} for n, u in units.items()])
    table.to_csv(out / "units.csv", index=False)
    facts = {"rows": len(df), "columns": len(df.columns),
             "peak_swing_deg": float(swing_deg),
             "climb_m": float(height.iloc[-1] - height.iloc[0])}
    (out / "csv.json").write_text(json.dumps(facts, indent=1))
    return facts


if __name__ == "__main__":
    main(Path(sys.argv[1] if len(sys.argv) > 1 else "out/guide/fly"),
         Path(sys.argv[2] if len(sys.argv) > 2 else "out/guide/csv"))
