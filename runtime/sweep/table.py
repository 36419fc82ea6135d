"""The results of a sweep: one small file per finished run, assembled into Parquet and CSV.

Each finished row is written at once, atomically, as ``parts/<run_id>.json`` (floats by
``repr``, so they read back bit for bit): a killed sweep loses at most the runs in flight, a
rerun skips every run that has a part, and a run flown twice (a rescheduled task) writes the
same file twice. ``results.parquet`` and ``results.csv`` are rebuilt from the parts, in plan
order, one row per run id.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from slungload.files import write_bytes
from slungload.sweep.samples import Sample

HEAD = ("run_id", "index", "seed")
"""Leading columns: the run's id, its place in the plan and its own seed (empty if shared)."""
INTEGER = {"index", "seed"}


def write_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` durably and atomically (:func:`slungload.files.write_bytes`)."""
    write_bytes(path, data, durable=True)


def _jsonable(value: Any) -> Any:
    return None if isinstance(value, float) and not math.isfinite(value) else value


class PartStore:
    """The ``parts/`` folder of a sweep's output folder."""

    def __init__(self, out_dir: Path):
        self.folder = Path(out_dir) / "parts"

    def write(self, row: Mapping[str, Any]) -> None:
        """Record one finished run (NaN and infinities are stored as null)."""
        text = json.dumps({k: _jsonable(v) for k, v in row.items()}, allow_nan=False)
        write_atomic(self.folder / f"{row['run_id']}.json", text.encode())

    def rows(self) -> dict[str, dict[str, Any]]:
        """Every recorded run by id.

        A part that does not parse (a full disk), is not a row of its own run (``{}``,
        ``null``, an edited id) or is not text is skipped: that run is flown again and its
        part rewritten, so a broken part never stops a sweep.
        """
        out = {}
        if self.folder.is_dir():
            for path in sorted(self.folder.glob("*.json")):
                try:
                    row = json.loads(path.read_text(encoding="utf-8"))
                except (OSError, ValueError):
                    continue
                if isinstance(row, dict) and row.get("run_id") == path.stem:
                    out[path.stem] = row
        return out

    def remove(self, run_ids: Iterable[str]) -> None:
        """Forget runs (to fly them again)."""
        for rid in run_ids:
            (self.folder / f"{rid}.json").unlink(missing_ok=True)


def columns(axes: Sequence[str], metrics: Sequence[str]) -> list[str]:
    """Column order: id, index, seed, swept values, status, validity, reason, metrics, ..."""
    return [*HEAD, *axes, "status", "validity", "reason", *metrics, "wall_s", "cpu_s", "worker"]


def assemble(out_dir: Path, plan: Sequence[Sample], axes: Sequence[str],
             metrics: Sequence[str]) -> list[dict[str, Any]]:
    """Write ``results.parquet`` and ``results.csv`` from the parts of the planned runs.

    Returns
    -------
    list of dict
        The rows in plan order (runs without a part are left out); NaN where a metric is
        missing.

    """
    store = PartStore(out_dir)
    parts = store.rows()
    names = columns(axes, metrics)
    rows = []
    for s in plan:
        if s.run_id in parts:
            row = parts[s.run_id]
            out = {k: (math.nan if row.get(k) is None and k in metrics else row.get(k))
                   for k in names}
            out["index"] = s.index  # the plan's order (it moves when ``samples`` grows)
            rows.append(out)
    write_atomic(Path(out_dir) / "results.parquet", _parquet(rows, names, set(axes)))
    write_atomic(Path(out_dir) / "results.csv", _csv(rows, names))
    return rows


def _kind(values: list[Any]) -> str:
    present = [v for v in values if v is not None]
    if present and all(isinstance(v, bool) for v in present):
        return "bool"
    if all(isinstance(v, int | float) and not isinstance(v, bool) for v in present):
        return "float"
    if all(isinstance(v, str) for v in present):
        return "str"
    return "json"


def _cell(value: Any, kind: str) -> Any:
    if kind == "json":
        return json.dumps(value)
    if kind == "float":
        return None if value is None else float(value)
    return value


def _parquet(rows: list[dict[str, Any]], names: list[str], axes: set[str]) -> bytes:
    import pyarrow as pa
    import pyarrow.parquet as pq

    types = {"bool": pa.bool_(), "float": pa.float64(), "str": pa.string(), "json": pa.string()}
    arrays, fields = [], []
    for name in names:
        values = [r[name] for r in rows]
        if name in INTEGER:
            ints = [None if v is None else int(v) for v in values]
            arrays.append(pa.array(ints, pa.int64()))
        else:
            kind = _kind(values)
            arrays.append(pa.array([_cell(v, kind) for v in values], types[kind],
                                   from_pandas=True))
        meta = {b"swept": b"1"} if name in axes else None
        fields.append(pa.field(name, arrays[-1].type, metadata=meta))
    buf = io.BytesIO()
    pq.write_table(pa.Table.from_arrays(arrays, schema=pa.schema(fields)), buf)
    return buf.getvalue()


def _csv(rows: list[dict[str, Any]], names: list[str]) -> bytes:
    text = io.StringIO()
    writer = csv.writer(text, lineterminator="\n")
    writer.writerow(names)
    kinds = {n: _kind([r[n] for r in rows]) for n in names}
    for r in rows:
        out = []
        for n in names:
            v = r[n]
            if v is None or (isinstance(v, float) and math.isnan(v)):
                out.append("")
            elif kinds[n] == "json":
                out.append(json.dumps(v))
            else:
                out.append(repr(v) if isinstance(v, float) else str(v))
        writer.writerow(out)
    return text.getvalue().encode()
