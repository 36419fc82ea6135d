"""Tabulate flights side by side from their ``summary.json`` (the README's NMPC tables).

``python -m slungload.nmpc.compare DIR...`` prints one Markdown table, a column per flight
folder (``slungload simulate ... --out DIR``).  Every number is the flight's own summary:

- *formation error*: the largest true ``|x_F - x_L - offset|`` component over the followers and
  the output samples (``formation_error_m``);
- *peak swing*: the largest cable angle from the vertical at the samples (``swing_peak_deg``);
- *least tension*: the least tension at any cable end over every plant step
  (``cables.every_plant_step``);
- *rotor saturation*: seconds with a rotor at a limit (``saturated_s``);
- *compression*: seconds with a cable pushing (``cables.compression``, at the samples);
- *solve time*: the NMPC's wall time per control step in that run (``nmpc.solve_time``).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

ROWS = ("largest formation error", "peak swing (cables from vertical)",
        "least cable tension (every plant step)", "rotor saturation", "cable compression",
        "solve time per step: median / p99 / max")


def metrics(summary: dict[str, Any]) -> dict[str, str]:
    """The table's cells of one flight."""
    errors = [v for f in summary.get("formation_error_m", {}).values()
              for v in f.get("max_abs", {}).values()]
    every = summary["cables"]["every_plant_step"]["cables"]
    least = min(c["min_tension_N"]["value"] for c in every.values())
    compression = sum(float(c.get("duration_s", 0.0))
                      for c in summary["cables"].get("compression", {}).values())
    n = summary.get("nmpc")
    solve = "-" if n is None else " / ".join(
        f"{n['solve_time']['total'][k]:.1f}" for k in ("median_ms", "p99_ms", "max_ms")) + " ms"
    return {ROWS[0]: f"{max(errors):.3f} m" if errors else "-",
            ROWS[1]: f"{summary['swing_peak_deg']['cables_from_vertical']:.1f} deg",
            ROWS[2]: f"{least:.3f} N",
            ROWS[3]: f"{summary['saturated_s']:.2f} s",
            ROWS[4]: f"{compression:.2f} s",
            ROWS[5]: solve}


def table(folders: list[Path]) -> str:
    """The Markdown table of the flights in ``folders``."""
    cells = []
    names = []
    for folder in folders:
        summary = json.loads((folder / "summary.json").read_text())
        cells.append(metrics(summary))
        names.append(f"{summary['scenario']} ({summary['controller']})")
    lines = ["| metric | " + " | ".join(names) + " |", "|---" * (len(names) + 1) + "|"]
    lines += [f"| {row} | " + " | ".join(c[row] for c in cells) + " |" for row in ROWS]
    return "\n".join(lines)


if __name__ == "__main__":  # pragma: no cover - a command for the README's tables
    print(table([Path(a) for a in sys.argv[1:]]))
