"""Tabulate flights side by side from their ``summary.json`` (the README's NMPC tables).

``python -m slungload.nmpc.compare DIR...`` prints one Markdown table, a column per flight
folder (``slungload simulate ... --out DIR``), headed by its controller.  Every number is
the flight's own summary:

- *leader velocity RMS error*: of the true leader velocity against its profile, over the
  samples (``leader_velocity_rms_error_mps.norm``);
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

ROWS = ("leader velocity RMS error", "largest formation error",
        "peak swing (cables from vertical)",
        "least cable tension (every plant step)", "rotor saturation", "cable compression",
        "solve time per step: median / p99 / max")


def metrics(summary: dict[str, Any]) -> dict[str, str]:
    """The table's cells of one flight."""
    errors = [f["max_abs"][axis] for f in summary.get("formation_error_m", {}).values()
              for axis in "xyz"]
    every = summary["cables"]["every_plant_step"]["cables"]
    least = min(c["min_tension_N"]["value"] for c in every.values())
    compression = sum(b - a for c in summary["cables"].get("compression", {}).values()
                      for a, b in c["intervals_s"])
    n = summary.get("nmpc")
    solve = "-" if n is None else " / ".join(
        f"{n['solve_time']['total'][k]:.1f}" for k in ("median_ms", "p99_ms", "max_ms")) + " ms"
    return {ROWS[0]: f"{summary['leader_velocity_rms_error_mps']['norm']:.3f} m/s",
            ROWS[1]: f"{max(errors):.3f} m" if errors else "-",
            ROWS[2]: f"{summary['swing_peak_deg']['cables_from_vertical']:.1f} deg",
            ROWS[3]: f"{least:.3f} N",
            ROWS[4]: f"{summary['saturated_s']:.2f} s",
            ROWS[5]: f"{compression:.2f} s",
            ROWS[6]: solve}


def label(summary: dict[str, Any]) -> str:
    """A column's heading: the controller of the flight."""
    return "NMPC" if summary["controller"] == "nmpc" else summary["controller"].upper()


def table(summaries: list[dict[str, Any]]) -> str:
    """The Markdown table of the flights' summaries, a column each."""
    cells = [metrics(s) for s in summaries]
    names = [label(s) for s in summaries]
    lines = ["| metric | " + " | ".join(names) + " |", "|---" * (len(names) + 1) + "|"]
    lines += [f"| {row} | " + " | ".join(c[row] for c in cells) + " |" for row in ROWS]
    return "\n".join(lines)


def main(folders: list[str]) -> str:
    """The table of the flight folders (``summary.json`` in each)."""
    return table([json.loads((Path(f) / "summary.json").read_text()) for f in folders])


if __name__ == "__main__":  # pragma: no cover - a command for the README's tables
    print(main(sys.argv[1:]))
