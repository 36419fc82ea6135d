"""What a long command says while it works: stage lines and a progress bar, on stderr only.

Stdout stays for results (JSON summaries, tables), so scripts can read it; every stage line and
bar goes to stderr. ``slungload --quiet`` silences both. Bars use tqdm and draw only on a
terminal.
"""

from __future__ import annotations

import re
import sys
import time
from pathlib import Path
from typing import Any

_state = {"quiet": False}


def set_quiet(quiet: bool) -> None:
    """Silence (or restore) stage lines and progress bars for this process."""
    _state["quiet"] = bool(quiet)


def quiet() -> bool:
    """Whether feedback is silenced."""
    return _state["quiet"]


def stage(message: str) -> None:
    """Say on stderr what starts now, e.g. ``compiling two_quad (first use)``."""
    if not _state["quiet"]:
        print(f"slungload: {message}", file=sys.stderr, flush=True)


class Progress:
    """A progress bar over simulated time (tqdm), drawn only on a terminal.

    Parameters
    ----------
    total : float
        Simulated seconds of the run.
    label : str
        What is running.
    """

    def __init__(self, total: float, label: str = "flying"):
        self.total, self.start = float(total), time.perf_counter()
        self.bar = None
        if not _state["quiet"] and sys.stderr.isatty():
            from tqdm import tqdm

            self.bar = tqdm(total=self.total, desc=label, unit="s sim", file=sys.stderr,
                            bar_format="{desc} {bar} {n:.2f}/{total:.2f} s simulated "
                                       "[{elapsed}<{remaining}]", leave=True)

    def __call__(self, t: float) -> None:
        """Report simulated time ``t``."""
        if self.bar is not None:
            self.bar.n = min(float(t), self.total)
            self.bar.refresh()

    def close(self) -> None:
        """End the bar."""
        if self.bar is not None:
            self.bar.close()


_PACKAGE = re.compile(r"[/\\](?:site|dist)-packages[/\\]([^/\\]+)")


def warning_line(message: Warning | str, category: type[Warning], filename: str,
                 lineno: int, file: Any = None, line: str | None = None) -> None:
    """Show a warning as one ``slungload: warning:`` line, without a path or a source line.

    NumPy's and SciPy's ``RuntimeWarning`` (an overflow, a division by zero) would otherwise
    print a site-packages path and the library's source line; this names the library only.
    The command line (:func:`slungload.cli.main`) and the sweep's workers use it as
    :data:`warnings.showwarning`.
    """
    found = _PACKAGE.search(filename)
    origin = found.group(1).split(".")[0] if found else Path(filename).stem
    text = " ".join(str(message).split())
    hint = ("; a value is too large, too small or undefined for the numerics, so the results "
            "may hold inf or NaN" if issubclass(category, RuntimeWarning) else "")
    print(f"slungload: warning: {origin}: {text}{hint}", file=sys.stderr if file is None
          else file)
