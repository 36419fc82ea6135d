"""A whole sweep: plan, skip what is done, fly the rest, assemble the table, write the report.

An output folder holds ``sweep.json`` (the sweep as flown: base table, axes, seed), ``parts/``
(one file per finished run), ``results.parquet``, ``results.csv``, ``report.md`` with
``figures/``, and ``replay/<run_id>/`` for replayed runs.
"""

from __future__ import annotations

import contextlib
import json
import os
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

from slungload import files
from slungload.derive.errors import UserError
from slungload.sweep import executors, run, table
from slungload.sweep.samples import Sample, plan
from slungload.sweep.spec import Axis, SweepSpec, checked

MANIFEST = "sweep.json"


def default_workers() -> int:
    """Every core this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def make_executor(workers: int | None = None, scheduler: str | None = None
                  ) -> executors.Executor:
    """Dask when ``scheduler`` is given; else ``workers`` local processes (0: in-process)."""
    if scheduler:
        return executors.Dask(scheduler)
    n = default_workers() if workers is None else workers
    return executors.InProcess() if n == 0 else executors.LocalProcesses(n)


def run_sweep(spec: SweepSpec, out_dir: Path, *, executor: executors.Executor | None = None,
              progress: bool = True, retry_failed: bool = False, report: bool = True
              ) -> dict[str, Any]:
    """Fly every run of ``spec`` not yet in ``out_dir`` and write the table and report.

    Parameters
    ----------
    spec : SweepSpec
        From :func:`slungload.sweep.spec.load_sweep`.
    out_dir : pathlib.Path
        Output folder; a rerun into the same folder resumes.
    executor : Executor, optional
        Default: one local process per core.
    progress : bool
        Show a progress bar with an ETA (on stderr).
    retry_failed : bool
        Fly the runs recorded as failed again.
    report : bool
        Write ``report.md`` and its figures.

    Returns
    -------
    dict
        ``runs``, ``flown`` (this time), ``skipped`` (already done), ``failed``, ``wall_s``.

    Raises
    ------
    UserError
        When ``out_dir`` holds the results of a different sweep.

    """
    out_dir = Path(out_dir)
    _claim(out_dir, spec)
    samples = plan(spec)
    store = table.PartStore(out_dir)
    done = store.rows()
    if retry_failed:
        failed = [rid for rid, r in done.items() if r.get("status") != "ok"]
        store.remove(failed)
        done = {k: v for k, v in done.items() if k not in failed}
    todo = [s for s in samples if s.run_id not in done]
    bar = None
    if progress and todo:
        from tqdm import tqdm

        bar = tqdm(total=len(samples), initial=len(samples) - len(todo), unit="run",
                   desc=spec.name, smoothing=0.05)
    started = time.perf_counter()

    def on_row(row: dict[str, Any]) -> None:
        store.write(row)
        if bar is not None:
            bar.update(1)

    axes = [a.name for a in spec.axes]
    try:
        (executor or make_executor()).run(spec, todo, on_row)
    except BaseException:
        # Never lost: whatever stopped the sweep, the table of the runs that finished is
        # written before the error goes on (a rerun then flies only the rest).
        with contextlib.suppress(Exception):  # the first error is the one to report
            table.assemble(out_dir, samples, axes, run.metric_names(spec))
        raise
    finally:
        if bar is not None:
            bar.close()
    wall = time.perf_counter() - started
    rows = table.assemble(out_dir, samples, axes, run.metric_names(spec))
    if report:
        from slungload.sweep import report as sweep_report

        sweep_report.write_report(out_dir, spec, rows)
    return {"runs": len(samples), "flown": len(todo), "skipped": len(samples) - len(todo),
            "failed": sum(r["status"] != "ok" for r in rows), "wall_s": wall}


def _manifest(spec: SweepSpec) -> dict[str, Any]:
    d = asdict(spec)
    d["fingerprint"] = spec.fingerprint
    return d


def is_sweep_folder(folder: Path) -> bool:
    """Empty, or a sweep's (it holds ``sweep.json``; a flight's results folder is not one)."""
    return (folder / MANIFEST).is_file() or next(folder.iterdir(), None) is None


def _claim(out_dir: Path, spec: SweepSpec) -> None:
    """Write ``sweep.json``, or check that the folder's one is this sweep's.

    The folder follows every command's ``--out`` rule (:func:`slungload.files.check_output_folder`):
    a folder of other files (a user's own ``report.md``, ``results.csv``, ``figures/``), ``.``,
    ``..``, ``/``, a link or a file is refused before any run.
    """
    files.check_output_folder(out_dir, "--out", ours=is_sweep_folder)
    path = out_dir / MANIFEST
    if path.is_file():
        old = _read_manifest(out_dir)
        if old.fingerprint != spec.fingerprint:
            raise UserError(f"{out_dir} holds the results of another sweep ({old.source}, base "
                            f"{old.base}); give a new --out folder", spec.source)
    text = json.dumps(_manifest(spec), indent=1, default=list)
    table.write_atomic(path, text.encode())
    (out_dir / files.MARKER).touch()


def _read_manifest(out_dir: Path) -> SweepSpec:
    path = Path(out_dir) / MANIFEST
    try:
        d = json.loads(path.read_text(encoding="utf-8"))
        d["axes"] = tuple(Axis(**{**a, "args": tuple(a["args"])}) for a in d["axes"])
        stored = d.pop("fingerprint", None)
        # Written before runs had seeds of their own (and before the fingerprint held them).
        current = "seeds" in d
        d.setdefault("seeds", "shared")
        spec = SweepSpec(**d)
        fingerprint = spec.fingerprint
    except (OSError, ValueError, TypeError, KeyError, AttributeError) as exc:
        raise UserError(f"not a sweep output folder ({MANIFEST} unreadable: {exc})",
                        str(out_dir)) from None
    checked(spec, str(path))
    if current and stored != fingerprint:
        raise UserError("edited since the sweep wrote it (its fingerprint does not match its "
                        "content); run the sweep file again into a new --out folder",
                        str(path))
    return spec


def load_output(out_dir: Path) -> tuple[SweepSpec, list[Sample]]:
    """The sweep recorded in an output folder, and its plan."""
    spec = _read_manifest(out_dir)
    return spec, plan(spec)


def replay(out_dir: Path, run_id: str) -> Path:
    """Fly run ``run_id`` (or a unique prefix of it) again with full outputs.

    Returns
    -------
    pathlib.Path
        ``out_dir/replay/<run_id>``, holding the flight's files and report.

    """
    spec, samples = load_output(out_dir)
    matches = [s for s in samples if s.run_id.startswith(run_id)] if run_id else []
    if len(matches) != 1:
        raise UserError(f"{'no' if not matches else 'more than one'} run of this sweep has the "
                        f"id {run_id!r} (the run_id column of results.csv)", str(out_dir),
                        "--replay")
    target = Path(out_dir) / "replay" / matches[0].run_id
    run.replay(spec, matches[0], target)
    table.write_atomic(target / "sample.json",
                       json.dumps(matches[0].values, indent=1).encode())
    return target
