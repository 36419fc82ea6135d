"""Writing results safely: one atomic file writer, strict JSON, and staged output folders.

Nothing already written is lost and no folder mixes two runs:

- :func:`atomic_write` writes a file through a temporary sibling and a rename, with the
  permissions of an ordinary new file (``0666`` less the umask, unlike ``mkstemp``'s ``0600``);
- :func:`json_text` writes strict JSON: a non-finite float (NaN, infinity) becomes ``null``;
- :func:`staged_output` prepares an output folder *before* the work (so a bad ``--out`` fails
  in a second, not after the simulation) and swaps the finished results in as a whole.

Every command's ``--out`` follows one rule, checked before any work (:func:`check_output_folder`
for folders, :func:`check_output_file` for files, :func:`check_folder` for folders that only
receive files, such as a models folder): results never replace what slungload did not write.
Refused, each with one line: ``""``, ``.``, ``..``, ``/``, the current folder or one above it;
a symbolic link (never written through nor replaced: give the real path); a folder of other
files; anything that is not a folder (for folders) or not a regular file (for files: devices,
FIFOs, sockets); a name longer than the file system allows. A killed run's staging folder is
removed by the next run beside it (:func:`remove_abandoned`).
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import fnmatch
import json
import math
import os
import re
import shutil
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from slungload.derive.errors import UserError
from slungload.pathkind import abandoned, check_name, kind, owner

MARKER = ".slungload-output"
"""Empty file that marks a folder as slungload results (so replacing it loses nothing else)."""

RESULT_PATTERNS = ("trajectory.csv", "summary.json", "report.md", "flight.gif", "comparison.png",
                   "leader_velocity.png", "paths_3d.png", "formation_errors.png",
                   "load_angles.png", "rotor_speeds_*.png")
"""The names an older slungload (before the marker) wrote: a folder holding only these is
results; any other file means it is the user's folder, which a run must not replace."""

_STAGE = re.compile(r"\..*\.new-(?:(?P<owner>[A-Za-z0-9-]+\.\d+)-)?[a-z0-9_]{8}")
"""A staging folder's name: ``.OUT.new-HOST.PID-XXXXXXXX`` (``.OUT.new-XXXXXXXX`` before the
owner was put in)."""


def umask() -> int:
    """The process umask (read by setting and restoring it)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def atomic_write(path: str | os.PathLike, write: Callable[[str], None],
                 suffix: str | None = None) -> Path:
    """Create or replace ``path`` with what ``write(tmp)`` writes to a temporary sibling.

    Parameters
    ----------
    path : str or os.PathLike
        The file to create or replace; its folder is created if needed.
    write : callable
        Called with the temporary file's path (a str); writes the whole content there.
    suffix : str, optional
        Suffix of the temporary name (default: ``path``'s), for writers that pick the format
        from it (matplotlib, scipy.io).

    Returns
    -------
    pathlib.Path
        ``path``.

    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent,
                               suffix=path.suffix if suffix is None else suffix)
    os.close(fd)
    try:
        os.chmod(tmp, 0o666 & ~umask())
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    return path


def write_text(path: str | os.PathLike, text: str) -> Path:
    """Atomically write UTF-8 ``text``, line ends as given."""

    def write(tmp: str) -> None:
        with open(tmp, "w", encoding="utf-8", newline="") as fh:
            fh.write(text)

    return atomic_write(path, write)


def write_bytes(path: str | os.PathLike, data: bytes, durable: bool = False) -> Path:
    """Atomically write ``data``; ``durable`` also flushes it to disk before the rename.

    Durable writes are for records that must survive the process being killed right after
    (a sweep's finished runs).
    """

    def write(tmp: str) -> None:
        with open(tmp, "wb") as fh:
            fh.write(data)
            if durable:
                fh.flush()
                os.fsync(fh.fileno())

    return atomic_write(path, write)


def finite_or_none(value: Any) -> Any:
    """``value`` with NumPy types made plain and every non-finite float replaced by None."""
    if isinstance(value, np.ndarray):
        value = value.tolist()
    elif isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: finite_or_none(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [finite_or_none(v) for v in value]
    if value is None or isinstance(value, str | int | bool):
        return value
    raise TypeError(f"cannot write {type(value).__name__} as JSON")


def json_text(data: Any) -> str:
    """Strict JSON (RFC 8259): sorted keys, one space indent; NaN and infinities as ``null``."""
    return json.dumps(finite_or_none(data), indent=1, sort_keys=True, allow_nan=False) + "\n"


# ---------------------------------------------------------------------------------------------
# Staged output folders


def _is_results_folder(folder: Path) -> bool:
    """Empty, marked, or holding only names that slungload writes (and our temporaries)."""
    names = [p.name for p in folder.iterdir()]
    if MARKER in names:
        return True
    return all(any(fnmatch.fnmatchcase(n, p) for p in RESULT_PATTERNS) for n in names)


def _problem(exc: OSError) -> str:
    return exc.strerror or str(exc)


def remove_abandoned(parent: str | os.PathLike) -> list[Path]:
    """Delete the staging folders (``.OUT.new-*``, marked) that killed runs left in ``parent``."""
    removed = []
    with contextlib.suppress(OSError):
        for p in Path(parent).iterdir():
            m = _STAGE.fullmatch(p.name)
            if m and not p.is_symlink() and (p / MARKER).is_file() and abandoned(p, m["owner"]):
                shutil.rmtree(p, ignore_errors=True)
                removed.append(p)
    return removed


def _what(path: Path, label: str) -> str | None:
    check_name(path, label)
    try:
        return kind(path)
    except OSError as exc:
        raise UserError(f"cannot look at it ({_problem(exc)})", label) from None


def _forbidden_place(path: Path) -> str | None:
    """``the root folder``, ``the current folder`` or ``a folder above the current one``."""
    cwd = {Path.cwd(), Path.cwd().resolve()}
    places = {Path(os.path.abspath(path)), Path(os.path.realpath(path))}
    if any(p == Path(p.anchor) for p in places):
        return "the root folder"
    if path.name in ("", ".") or places & cwd:
        return "the current folder"
    if path.name == ".." or any(p in c.parents for p in places for c in cwd):
        return "a folder above the current one"
    return None


def _check_replaceable(path: Path, label: str, noun: str) -> str | None:
    """The rules for a path that results replace as a whole; returns :func:`kind`."""
    what = _what(path, label)
    which = _forbidden_place(path)
    if which:
        raise UserError(f"is {which}, which results must not replace; give a new {noun}", label)
    if what is not None and what.startswith("a symbolic link"):
        raise UserError(f"is {what}; give the real path (a link is neither written through nor "
                        "replaced)", label)
    return what


def check_folder(path: str | os.PathLike, source: str = "--models") -> Path:
    """Check a folder that files are written into (created if missing, never replaced).

    Raises
    ------
    UserError
        When ``path`` is something other than a folder (a file, a FIFO, a dangling link), lies
        under a file, or has a name the file system cannot hold.

    """
    path = Path(path)
    label = f"{source} {path}"
    what = _what(path, label)
    if what is not None and what != "a folder" and not os.path.isdir(path):
        raise UserError(f"is {what}; give a folder", label)
    _check_ancestors(path, label)
    return path


def _check_ancestors(path: Path, label: str) -> None:
    """Refuse a path below an existing file (mkdir would only say "File exists")."""
    for parent in path.absolute().parents:
        if parent.exists():
            if not parent.is_dir():
                raise UserError(f"lies under the file {parent}", label)
            return


def check_output_folder(out: str | os.PathLike, source: str = "--out",
                        ours: Callable[[Path], bool] = _is_results_folder) -> Path:
    """The rule for every command's ``--out`` folder, checked before any work.

    Parameters
    ----------
    out : str or os.PathLike
        The folder for the results.
    source : str
        How messages name it.
    ours : callable
        Whether an existing folder holds results slungload wrote (default: marked, empty, or
        only the names of :data:`RESULT_PATTERNS`).

    Returns
    -------
    pathlib.Path
        ``out``.

    Raises
    ------
    UserError
        For ``""``, ``.``, ``..``, ``/`` or a folder above the current one, a symbolic link, a
        file or anything else that is not a folder, a path under a file, a name too long, and
        a folder of other files (results would replace or mix with them).

    """
    out = Path(out)
    label = f"{source} {out}"
    what = _check_replaceable(out, label, "folder name")
    if what not in (None, "a folder"):
        raise UserError(f"is {what}; give a folder for the results", label)
    _check_ancestors(out, label)
    try:
        theirs = what is not None and not ours(out)
    except OSError as exc:
        raise UserError(f"cannot look inside ({_problem(exc)})", label) from None
    if theirs:
        raise UserError("is a folder of other files; the results replace the folder as a whole, "
                        "so give a new or empty folder (or one slungload wrote)", label)
    return out


def prepare_output(out: str | os.PathLike, source: str = "--out") -> Path:
    """Check ``out`` (:func:`check_output_folder`) and create its staging folder beside it.

    Staging folders that killed runs left beside ``out`` are removed first.

    Raises
    ------
    UserError
        See :func:`check_output_folder`; also when the folder cannot be written.

    """
    out = check_output_folder(out, source)
    label = f"{source} {out}"
    parent = out.absolute().parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
        remove_abandoned(parent)
        stage = Path(tempfile.mkdtemp(prefix=f".{out.name[:100]}.new-{owner()}-", dir=parent))
        os.chmod(stage, 0o777 & ~umask())
        (stage / MARKER).touch()
    except OSError as exc:
        raise UserError(f"cannot write there ({_problem(exc)})", label) from None
    return stage


def check_output_file(path: str | os.PathLike, source: str = "--out") -> Path:
    """Check, before any work, that the file ``path`` can be created or replaced.

    Only a new path or an existing regular file is replaced; a symbolic link is refused (give
    the file it points to), like a device, a FIFO or a socket.

    Raises
    ------
    UserError
        When ``path`` is a folder, a link or anything but a regular file, lies under a file,
        has a name too long, or its folder cannot be written.

    """
    path = Path(path)
    label = f"{source} {path}"
    what = _check_replaceable(path, label, "file name")
    if what == "a folder":
        raise UserError("is a folder; give a file name", label)
    if what not in (None, "an existing file"):
        raise UserError(f"is {what}, not a regular file; give a new file name (or a regular "
                        "file to replace)", label)
    _check_ancestors(path, label)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=f".{path.name[:100]}.", dir=path.parent)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise UserError(f"cannot write there ({_problem(exc)})", label) from None
    return path


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths in one step (Linux ``renameat2(RENAME_EXCHANGE)``); False if unsupported."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    at_fdcwd, rename_exchange = -100, 2
    ok = renameat2(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0
    return ok


def commit_output(stage: Path, out: str | os.PathLike) -> None:
    """Put the finished ``stage`` in place of ``out``; the old results go only after that."""
    out = Path(out)
    if not out.exists():
        os.rename(stage, out)
        return
    if _exchange(stage, out):  # now ``stage`` holds the old results
        shutil.rmtree(stage, ignore_errors=True)
        return
    old = out.parent / f".{out.name[:100]}.old-{stage.name[-8:]}"
    os.rename(out, old)
    os.rename(stage, out)
    shutil.rmtree(old, ignore_errors=True)


@contextlib.contextmanager
def staged_output(out: str | os.PathLike, source: str = "--out") -> Iterator[Path]:
    """Yield a fresh staging folder for a run's results; on success it replaces ``out``.

    ``out`` is checked (see :func:`prepare_output`) before the body runs. If the body fails or
    is interrupted, the staging folder is removed and ``out`` is left exactly as it was. A
    write error (disk full, permissions) becomes one :class:`UserError`.
    """
    stage = prepare_output(out, source)
    try:
        try:
            yield stage
        except OSError as exc:
            if exc.errno in (errno.ENOSPC, errno.EDQUOT, errno.EACCES, errno.EROFS, errno.EIO):
                raise UserError(f"writing the results failed ({_problem(exc)}); the old "
                                "results, if any, are unchanged", f"{source} {out}") from None
            raise
        commit_output(stage, out)
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        raise
