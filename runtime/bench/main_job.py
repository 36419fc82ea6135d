"""The ``main-job`` part of ``slungload bench``: the whole ``simulate paper-two-quad``, per stage.

Each repeat runs ``slungload simulate FLIGHT --out TMP`` in a fresh interpreter, exactly as a
user types it (figures, animation and report included), and timestamps the stage lines it
prints on stderr (:func:`slungload.feedback.stage`) as they arrive. The time between two stage
lines is the earlier stage's; the stages are grouped into flight (interpreter start-up, model
loading, the flight and the controller comparison), figures, animation and the rest (report and
exit), and the total is the process's wall time. A first run, not counted, fills the compile
cache, so the repeats measure a warm cache.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path

from slungload.bench.core import Stats, Table

__all__ = ["FLIGHT", "GROUPS", "main_job_rows", "run_once", "stage_times"]

FLIGHT = "paper-two-quad"
GROUPS = ("flight", "figures", "animation", "rest", "total")
PREFIX = "slungload: "


def _group(message: str) -> str:
    """The group of a stage line (its text after ``slungload: ``)."""
    if message.startswith("drawing the figures"):
        return "figures"
    if message.startswith("animating"):
        return "animation"
    if message.startswith(("flying", "compiling")):
        return "flight"
    return "rest"


def stage_times(lines: list[tuple[float, str]], start: float, end: float) -> dict[str, float]:
    """Seconds per group from timestamped stderr lines of one ``simulate`` run.

    Parameters
    ----------
    lines : list of (float, str)
        ``(perf_counter time, line)`` in arrival order; lines without the ``slungload: ``
        prefix (warnings, progress bars) do not start a stage.
    start, end : float
        When the process was started and when it exited.

    Returns
    -------
    dict
        One entry per :data:`GROUPS` name; time before the first stage line counts as flight
        (interpreter start-up and imports).

    """
    out = dict.fromkeys(GROUPS, 0.0)
    current, since = "flight", start
    for t, line in lines:
        if not line.startswith(PREFIX) or line.startswith(PREFIX + "warning"):
            continue
        group = _group(line[len(PREFIX):])
        out[current] += t - since
        current, since = group, t
    out[current] += end - since
    out["total"] = end - start
    return out


def run_once(flight: str, out_dir: Path) -> dict[str, float]:
    """Run ``slungload simulate flight --out out_dir`` in a subprocess; seconds per group.

    Raises
    ------
    RuntimeError
        When the command fails (its last stderr lines are in the message).

    """
    cmd = [sys.executable, "-m", "slungload.cli", "simulate", flight, "--out", str(out_dir)]
    start = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            bufsize=1)
    lines: list[tuple[float, str]] = []
    assert proc.stderr is not None
    for line in proc.stderr:
        lines.append((time.perf_counter(), line.rstrip("\n")))
    code = proc.wait()
    end = time.perf_counter()
    if code != 0:
        tail = " | ".join(text for _, text in lines[-3:])
        raise RuntimeError(f"{' '.join(cmd[2:])} exited with {code}: {tail}")
    return stage_times(lines, start, end)


def main_job_rows(table: Table, repeats: int, flight: str = FLIGHT) -> dict[str, float]:
    """Time the whole ``simulate`` of ``flight`` ``repeats`` times from a warm cache.

    Returns
    -------
    dict
        Group name -> median seconds (empty when the command failed; the table says why).

    """
    samples: dict[str, list[float]] = {g: [] for g in GROUPS}
    try:
        with tempfile.TemporaryDirectory(prefix="slungload-bench-main-") as tmp:
            run_once(flight, Path(tmp) / "warm")  # fills the compile cache; not counted
            for k in range(max(1, repeats)):
                for g, v in run_once(flight, Path(tmp) / f"run{k}").items():
                    samples[g].append(v)
    except (OSError, RuntimeError) as exc:
        table.add("main job", f"simulate {flight}", None, f"failed: {exc}"[:200])
        return {}
    notes = {"flight": "start-up, model, flight, controller comparison",
             "figures": "every PNG", "animation": "flight.gif",
             "rest": "report.md and exit", "total": "wall time of the command"}
    out = {}
    for g in GROUPS:
        stats = Stats(tuple(samples[g]))
        out[g] = stats.median
        table.add("main job", f"simulate {flight}: {g}", stats, notes[g])
    return out
