"""A generated model folder is checked against its lock before anything in it runs.

The lock (``model.lock.json``) records the SHA-256 of every generated file. Every file the
runtime reads (``model.py``, the C sources and headers, the serialized CasADi functions) is
checked against it, for every backend, and only the checked bytes are used: ``model.py`` is
executed from them and the C is compiled from a private copy of them, so a file edited after
the check never runs. The lock itself is checked for shape and for agreement with its own spec,
and a compiled library or deserialized function is checked against the sizes the spec lays out
before any buffer is passed to it: a lock that disagrees with its code is refused instead of
corrupting the heap.
"""

from __future__ import annotations

import ctypes
import hashlib
import json
import math
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from slungload.derive.errors import UserError
from slungload.derive.spec import Formation
from slungload.derive.toolchain import SCHEMA
from slungload.derive.topology import Layout, default_params

LOCK = "model.lock.json"
DOCUMENT = "equations.md"
"""The one generated file the runtime never reads (so it is not checked)."""
_SHA256 = re.compile(r"[0-9a-f]{64}")
_LOCK_KEYS = {"name": str, "source": str, "spec": dict, "spec_hash": str, "tools": dict,
              "default_params": list, "files": dict}

PARTS = {"": ("rhs", "kinematics", "energy"), "_aux": ("mass_matrix", "joint_forces", "rhs_jvp")}
"""The CasADi functions in each compiled library (``derive.casadi_model.C_PARTS``)."""

Signature = tuple[tuple[int, ...], tuple[int, ...]]
"""Sizes of a function's inputs and of its outputs (numbers of values, dense)."""


def _fix(lock: Mapping[str, Any] | None = None) -> str:
    source = lock.get("source") if isinstance(lock, Mapping) else None
    what = source if isinstance(source, str) and source else "FILE_OR_NAME"
    return f"regenerate the model with `slungload derive {what}`"


def read_lock(folder: Path) -> dict[str, Any]:
    """The parsed lock of the model folder ``folder``, its entries checked for shape.

    Raises
    ------
    UserError
        When the lock is missing, unreadable, not JSON (a truncated file), of another schema,
        or lacks an entry or has one of the wrong type; the message names the lock file.
    """
    path = folder / LOCK
    if path.exists() and not path.is_file():  # a FIFO would block the read forever
        raise UserError(f"not a regular file; {_fix()}", str(path))
    try:
        lock = json.loads(path.read_bytes().decode("utf-8"))
    except FileNotFoundError:
        raise UserError(f"missing: no generated model {folder.name!r} in {folder.parent}; run "
                        f"`slungload derive {folder.name}` (or star:N) first",
                        str(path)) from None
    except OSError as exc:
        raise UserError(f"cannot read the lock file ({exc.strerror or exc})", str(path)) from None
    except (UnicodeDecodeError, ValueError, RecursionError):
        raise UserError(f"not a readable lock file (truncated or edited: not JSON); {_fix()}",
                        str(path)) from None
    if not isinstance(lock, dict):
        raise UserError(f"not a lock file (a JSON {type(lock).__name__}); {_fix()}", str(path))
    if lock.get("schema") != SCHEMA:
        raise UserError(f"generated with schema {str(lock.get('schema'))[:20]}, this slungload "
                        f"reads schema {SCHEMA}; {_fix(lock)}", str(path))
    for key, kind in _LOCK_KEYS.items():
        if not isinstance(lock.get(key), kind):
            raise UserError(f"missing or not a {kind.__name__} (edited or corrupted); "
                            f"{_fix(lock)}", str(path), key)
    if lock["name"] != folder.name:
        raise UserError(f"names the model {lock['name'][:60]!r}, not {folder.name!r} (a lock "
                        f"copied from another model); {_fix(lock)}", str(path), "name")
    bad = [n for n, h in lock["files"].items() if not (isinstance(h, str) and
                                                       _SHA256.fullmatch(h))]
    if bad or any("/" in n or n.startswith(".") for n in lock["files"]):
        raise UserError(f"file hashes are not SHA-256 digests of files in the folder; "
                        f"{_fix(lock)}", str(path), "files")
    listed, wanted = set(lock["files"]) - {DOCUMENT}, set(runtime_files(folder.name))
    if listed != wanted:
        odd = sorted(wanted - listed)[:3] or sorted(listed - wanted)[:3]
        raise UserError(f"{'does not list' if wanted - listed else 'lists'} "
                        f"{', '.join(map(repr, odd))}: not the files derive generates; "
                        f"{_fix(lock)}", str(path), "files")
    values = lock["default_params"]
    if not all(isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
               for v in values):
        raise UserError(f"not a list of finite numbers; {_fix(lock)}", str(path),
                        "default_params")
    return lock


def check_consistent(lock: Mapping[str, Any], formation: Formation, layout: Layout,
                     folder: Path) -> None:
    """The lock's spec hash and default parameters must be those of its own spec."""
    path = str(folder / LOCK)
    if lock["spec_hash"] != formation.spec_hash():
        raise UserError(f"the spec hash {lock['spec_hash'][:20]!r} is not that of the spec it "
                        f"records ({formation.spec_hash()}): edited; {_fix(lock)}", path,
                        "spec_hash")
    values = [float(v) for v in lock["default_params"]]
    if len(values) != layout.np or values != default_params(formation):
        raise UserError(f"the default parameters are not those of the spec it records "
                        f"({len(values)} values, the spec gives {layout.np}): edited; "
                        f"{_fix(lock)}", path, "default_params")


def verified_bytes(folder: Path, name: str, lock: Mapping[str, Any]) -> bytes:
    """The bytes of ``folder/name``, after checking them against the lock's SHA-256.

    Raises
    ------
    UserError
        Naming the file, when it is not listed in the lock, is missing or unreadable, or its
        bytes do not match (edited, truncated, appended to).
    """
    path = folder / name
    digest = lock["files"].get(name)
    if digest is None:
        raise UserError(f"not listed in {LOCK} (not a file derive generated); {_fix(lock)}",
                        str(path))
    if path.exists() and not path.is_file():  # a FIFO would block the read forever
        raise UserError(f"not a regular file; {_fix(lock)}", str(path))
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise UserError(f"missing from the model folder; {_fix(lock)}", str(path)) from None
    except OSError as exc:
        raise UserError(f"cannot read the file ({exc.strerror or exc}); {_fix(lock)}",
                        str(path)) from None
    if hashlib.sha256(data).hexdigest() != digest:
        raise UserError(f"does not match its SHA-256 in {LOCK} (edited or corrupted); refusing "
                        f"to use it; {_fix(lock)}", str(path))
    return data


def runtime_files(name: str) -> list[str]:
    """The files of model ``name`` that the runtime reads, one backend or another."""
    return ["model.py", f"{name}_casadi_functions.txt"] + [
        f"{name}_{kind}{part}.{ext}" for kind in ("api", "casadi") for part in PARTS
        for ext in ("c", "h")]


def check_files(folder: Path, lock: Mapping[str, Any]) -> None:
    """Check every file the runtime reads against its hash, whichever backend will read it.

    :func:`read_lock` has checked that the lock lists these and the document, no more.
    """
    for name in runtime_files(folder.name):
        verified_bytes(folder, name, lock)


def intact(folder: Path) -> bool:
    """Whether ``folder`` holds a model whose lock reads and whose files all match it."""
    try:
        check_files(folder, read_lock(folder))
    except UserError:
        return False
    return True


def stage_sources(folder: Path, lock: Mapping[str, Any], sources: list[str],
                  into: Path) -> list[Path]:
    """Copy the checked ``sources`` and every header of the lock into ``into``; their paths.

    The compiler then reads only checked bytes (``#include "..."`` finds the copied headers
    beside the copied sources).
    """
    for name in lock["files"]:
        if name.endswith(".h"):
            (into / name).write_bytes(verified_bytes(folder, name, lock))
    out = []
    for name in sources:
        (into / name).write_bytes(verified_bytes(folder, name, lock))
        out.append(into / name)
    return out


def signatures(layout: Layout) -> dict[str, Signature]:
    """The input and output sizes every generated function must have for ``layout``."""
    L = layout
    nb, nj = len(L.bodies), len(L.joints)
    xup, xp = (L.nx, L.nu, L.np), (L.nx, L.np)
    return {"rhs": (xup, (L.nx,)), "kinematics": (xp, (3 * nb, 3 * nb)), "energy": (xp, (2,)),
            "mass_matrix": (xp, (L.nv * L.nv,)), "joint_forces": (xup, (3 * nj,)),
            "rhs_jvp": ((L.nx, L.nu, L.np, L.nx, L.nu), (L.nx,))}


def check_signatures(found: Mapping[str, Signature], layout: Layout, what: Path,
                     lock: Mapping[str, Any]) -> None:
    """Refuse code whose functions' sizes are not those the lock's spec lays out."""
    want = signatures(layout)
    for fname, sizes in found.items():
        if fname in want and sizes != want[fname]:
            raise UserError(
                f"its function {fname} takes {list(sizes[0])} and gives {list(sizes[1])} values, "
                f"but the spec in {LOCK} lays out {list(want[fname][0])} and "
                f"{list(want[fname][1])}: the lock and the code disagree; {_fix(lock)}",
                str(what))


def casadi_signature(function: Any) -> Signature:
    """Input and output sizes of a CasADi ``Function`` (dense counts)."""
    return (tuple(function.numel_in(i) for i in range(function.n_in())),
            tuple(function.numel_out(i) for i in range(function.n_out())))


def library_signatures(lib: ctypes.CDLL, model: str, part: str,
                       names: tuple[str, ...]) -> dict[str, Signature]:
    """What a compiled model library itself reports of its CasADi functions' sizes.

    ``part`` is ``""`` (the main library) or ``"_aux"``; the functions ``<model>_<name>`` of
    CasADi's generated C report their sparsity; a sparse argument counts as missing values.
    """
    try:
        int_size = getattr(lib, f"{model}_casadi{part}_casadi_int_size")()
    except AttributeError:
        int_size = 0
    cint = {4: ctypes.c_int32, 8: ctypes.c_int64}.get(int_size)
    found: dict[str, Signature] = {}
    if cint is None:
        return {n: ((-1,), (-1,)) for n in names}  # not CasADi's C: nothing matches
    for name in names:
        try:
            count = {k: getattr(lib, f"{model}_{name}_n_{k}") for k in ("in", "out")}
            sparsity = {k: getattr(lib, f"{model}_{name}_sparsity_{k}") for k in ("in", "out")}
        except AttributeError:
            found[name] = ((-1,), (-1,))
            continue
        sizes = []
        for k in ("in", "out"):
            count[k].restype = cint
            sparsity[k].restype = ctypes.POINTER(cint)
            sparsity[k].argtypes = [cint]
            n = int(count[k]())
            if not 0 <= n <= 64:
                sizes.append((-1,))
                continue
            dims = []
            for i in range(n):
                sp = sparsity[k](i)
                nrow, ncol = int(sp[0]), int(sp[1])
                # CasADi's compressed form: [nrow, ncol, 1] when dense, else the column starts
                # (the first is 0) and the rows.
                dense = int(sp[2]) == 1 or (0 <= ncol <= 1 << 20 and
                                            int(sp[2 + ncol]) == nrow * ncol)
                dims.append(nrow * ncol if dense else -1)
            sizes.append(tuple(dims))
        found[name] = (sizes[0], sizes[1])
    return found
