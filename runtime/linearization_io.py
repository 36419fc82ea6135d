"""Linearization files: ``npz``, ``mat`` (MATLAB/Octave) and ``json``, the same entries in each.

Entries (:meth:`slungload.linearize.Linearization.as_dict`): ``model``; ``A``, ``B``, ``C``,
``D``; ``state_names``, ``input_names``, ``output_names``; the trim ``x_trim`` (full state,
named by ``x_trim_names``), ``u_trim`` (by ``input_names``), ``velocity`` [m/s], ``heading``
[rad], ``trim_residual``; the parameters ``params`` named by ``param_names``; the overrides
``override_names`` and ``override_values``; the modes as parallel lists ``mode_real``,
``mode_imag``, ``mode_multiplicity``, ``mode_kind``, ``mode_states`` and
``mode_uncontrollable_states`` (comma-separated state names), ``mode_uncontrollable`` (lost
rank) (see :mod:`slungload.modes`), and ``mode_summary``, the summary's lines.

Lists of names are string arrays in ``npz``, cell arrays of char arrays (n x 1) in ``.mat``
(``scipy.io.loadmat`` and MATLAB read them back), JSON lists in ``json``.  Files from before the
trim names, parameters and modes were recorded still load (those entries empty).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from slungload.derive.errors import UserError
from slungload.files import atomic_write
from slungload.linearize import FORMATS, Linearization

NAME_LISTS = ("state_names", "input_names", "output_names", "x_trim_names", "param_names",
              "override_names", "mode_kind", "mode_states", "mode_uncontrollable_states",
              "mode_summary")
"""Entries that are lists of strings."""
VECTORS = ("x_trim", "u_trim", "params", "velocity", "override_values", "mode_real",
           "mode_imag", "mode_multiplicity", "mode_uncontrollable")
"""Entries that are 1-D (MATLAB stores them as 1 x n)."""


def format_of(path: Path, fmt: str | None) -> str:
    """The format of ``path``: ``fmt``, else its suffix; a clear error for anything else."""
    fmt = fmt or path.suffix.lstrip(".").lower()
    if fmt not in FORMATS:
        raise UserError(f"unknown format {fmt!r} for {path}; choose one of "
                        f"{', '.join(FORMATS)} (or name the file .npz, .mat or .json)")
    return fmt


def _cell(names: list[str]) -> np.ndarray:
    cell = np.empty((len(names), 1), dtype=object)
    cell[:, 0] = names
    return cell


def save(lin: Linearization, path: str | os.PathLike, fmt: str | None = None) -> Path:
    """Write a linearization as ``npz``, ``mat`` or ``json`` (module docstring), atomically."""
    path = Path(path)
    fmt = format_of(path, fmt)
    data = lin.as_dict()
    if fmt == "npz":
        arrays = {k: (np.array(v, dtype=str) if k in NAME_LISTS or isinstance(v, str)
                      else np.asarray(v)) for k, v in data.items()}

        def write(tmp: str) -> None:
            with open(tmp, "wb") as fh:
                np.savez(fh, **arrays)

        atomic_write(path, write, ".npz")
    elif fmt == "mat":
        import scipy.io

        mdict = {k: (_cell(v) if k in NAME_LISTS else np.asarray(v, dtype=float)
                     if isinstance(v, list) else v) for k, v in data.items()}
        atomic_write(path, lambda tmp: scipy.io.savemat(tmp, mdict, do_compression=True),
                     ".mat")
    else:
        from slungload.output import write_json

        write_json(path, data)
    return path


def _mat_strings(cell: np.ndarray) -> list[str]:
    return ["".join(str(s) for s in np.ravel(c)) for c in np.ravel(cell)]


def read(path: str | os.PathLike) -> dict[str, Any]:
    """Every entry of a linearization file: names as lists of str, numbers as arrays.

    Entries a file does not have (older files) are missing from the result.
    """
    path = Path(path)
    fmt = format_of(path, None)
    if not path.is_file():
        raise UserError(f"no such file: {path}")
    if fmt == "npz":
        with np.load(path, allow_pickle=False) as f:
            raw = {k: f[k] for k in f.files}
        d = {k: ([str(s) for s in np.ravel(v)] if k in NAME_LISTS else v)
             for k, v in raw.items()}
        d["model"] = str(raw["model"])
    elif fmt == "mat":
        import scipy.io

        raw = scipy.io.loadmat(path)
        d = {k: (_mat_strings(v) if k in NAME_LISTS else np.ravel(v) if k in VECTORS else v)
             for k, v in raw.items() if not k.startswith("__")}
        d["model"] = str(np.ravel(raw["model"])[0])
    else:
        d = json.loads(path.read_text())
    return d


def load(path: str | os.PathLike) -> Linearization:
    """Read a file written by :func:`save` (format from the suffix)."""
    d = read(path)

    def names(k: str) -> tuple[str, ...]:
        return tuple(d.get(k, ()))

    def arr(k: str) -> np.ndarray:
        return np.asarray(d[k], dtype=float).reshape(-1)

    nz, nu, ny = (len(names(k)) for k in ("state_names", "input_names", "output_names"))

    def mat(k: str, rows: int, cols: int) -> np.ndarray:
        return np.asarray(d[k], dtype=float).reshape(rows, cols)

    overrides = dict(zip(names("override_names"),
                         map(float, arr("override_values") if "override_values" in d else []),
                         strict=True))
    return Linearization(
        str(d["model"]), mat("A", nz, nz), mat("B", nz, nu), mat("C", ny, nz),
        mat("D", ny, nu), names("state_names"), names("input_names"), names("output_names"),
        arr("x_trim"), arr("u_trim"), arr("params"), arr("velocity"),
        float(np.ravel(d["heading"])[0]), names("x_trim_names"), names("param_names"),
        float(np.ravel(d["trim_residual"])[0]) if "trim_residual" in d else float("nan"),
        overrides)
