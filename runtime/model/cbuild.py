"""Compile a generated model's C into a shared library, cached by the hash of its sources.

Each library ``<name>-<hash>.so`` has a sidecar ``<name>-<hash>.so.json`` with its size and
SHA-256, written after the library is in place. A library whose sidecar is missing or does not
match (a truncated or overwritten file would crash the process with a bus error when loaded)
is rebuilt. Old libraries of a name are pruned (see :data:`KEEP` and :data:`PRUNE_AGE`).

A compile writes ``.<lib>.<host>.<pid>.XXXXXXXX.so`` (and its ``.json``) and renames it into
place; a compile that was killed leaves them behind, and the next build (every load of a
compiled model) removes them once their pid is dead (:func:`slungload.pathkind.abandoned`; a
concurrent compile's are never touched).
"""

from __future__ import annotations

import contextlib
import ctypes
import hashlib
import json
import os
import re
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

from slungload.derive.errors import UserError
from slungload.feedback import stage
from slungload.pathkind import abandoned, owner

CFLAGS = ["-O2", "-fPIC", "-shared", "-std=c99", "-Wall", "-Wextra", "-Werror",
          "-Wno-unused-parameter", "-Wno-unused-function"]
KEEP = 3
"""Libraries always kept per name: the shipped and a derived variant of a model can alternate."""
PRUNE_AGE = 7 * 24 * 3600.0
"""Seconds unused before a library beyond the newest :data:`KEEP` is deleted. Checkouts of
different versions share the cache, so a library in recent use is never taken from under one."""


_TEMPORARY = re.compile(r"\.[^/]+\.so\.(?:(?P<owner>[A-Za-z0-9-]+\.\d+)\.)?[a-z0-9_]{8}\.so"
                        r"(?:\.json)?")
"""Temporary names of a compile in progress (older versions did not put the owner in)."""


class CacheUnavailableError(RuntimeError):
    """The compile cache cannot be written (read-only, full): callers fall back to casadi."""


def cache_dir() -> Path:
    """Where compiled models live: ``$SLUNGLOAD_CACHE`` or ``~/.cache/slungload``."""
    env = os.environ.get("SLUNGLOAD_CACHE")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "slungload"


def compiler() -> str | None:
    """The system C compiler (``$CC``, then cc, gcc, clang), or None."""
    for name in (os.environ.get("CC"), "cc", "gcc", "clang"):
        if name and shutil.which(name):
            return name
    return None


def _sidecar(lib: Path) -> Path:
    return lib.with_name(lib.name + ".json")


def _fingerprint(lib: Path) -> dict[str, object]:
    data = lib.read_bytes()
    return {"size": len(data), "sha256": hashlib.sha256(data).hexdigest()}


def verified(lib: Path) -> bool:
    """Whether ``lib`` exists and matches the size and SHA-256 recorded when it was built."""
    try:
        recorded = json.loads(_sidecar(lib).read_text(encoding="utf-8"))
        if lib.stat().st_size != recorded["size"]:  # cheap check first
            return False
        return _fingerprint(lib) == recorded
    except (OSError, ValueError, KeyError, TypeError):
        return False


def _prune(target: Path, name: str) -> None:
    """Delete libraries called ``name`` beyond the newest :data:`KEEP`, unused for a week."""
    pattern = re.compile(rf"{re.escape(name)}-[0-9a-f]{{16}}\.so")
    libs = [p for p in target.parent.iterdir() if pattern.fullmatch(p.name) and p != target]

    def used(p: Path) -> float:
        for q in (_sidecar(p), p):
            with contextlib.suppress(OSError):
                return q.stat().st_mtime
        return 0.0

    now = time.time()
    for old in sorted(libs, key=used, reverse=True)[KEEP - 1:]:
        if now - used(old) < PRUNE_AGE:
            continue
        for q in (_sidecar(old), old):
            with contextlib.suppress(OSError):
                q.unlink()  # a process that has it loaded keeps its mapping


def remove_abandoned(folder: Path) -> list[Path]:
    """Delete the temporaries that killed compiles left in the cache ``folder``."""
    removed = []
    with contextlib.suppress(OSError):
        for p in folder.iterdir():
            m = _TEMPORARY.fullmatch(p.name)
            if m and abandoned(p, m["owner"]):
                with contextlib.suppress(OSError):
                    p.unlink()
                    removed.append(p)
    return removed


def build(sources: list[Path], name: str) -> Path:
    """Compile ``sources`` into ``<cache>/<name>-<hash>.so`` unless a verified copy is there.

    The library is written under a temporary name and renamed, so a failed or concurrent
    build never leaves a broken library in the cache.

    Raises
    ------
    FileNotFoundError
        No C compiler.
    CacheUnavailableError
        The cache folder cannot be written.
    UserError
        The compiler failed (its output is in the message).

    """
    cc = compiler()
    if cc is None:
        raise FileNotFoundError("no C compiler found (set CC)")
    digest = hashlib.sha256()
    for src in sources:
        digest.update(src.name.encode() + b"\0" + src.read_bytes())
    digest.update(" ".join(CFLAGS).encode())
    target = cache_dir() / f"{name}-{digest.hexdigest()[:16]}.so"
    remove_abandoned(target.parent)  # every load: a killed compile's leftovers go at once
    if verified(target):
        with contextlib.suppress(OSError):
            os.utime(_sidecar(target))  # marks it used, for pruning
        return target
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.{owner()}.", suffix=".so",
                                   dir=target.parent)
        os.close(fd)
    except OSError as exc:
        raise CacheUnavailableError(f"cannot write the compile cache {target.parent} "
                               f"({exc.strerror or exc})") from None
    stage(f"compiling {name} (first use only; cached in {target.parent})")
    try:
        cmd = [cc, *CFLAGS, "-I", str(sources[0].parent), *map(str, sources), "-o", tmp, "-lm"]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            said = (proc.stderr + proc.stdout).strip()[-4000:]
            raise UserError(f"compiling the generated C failed: {cc} exited with status "
                            f"{proc.returncode}" + (f":\n{said}" if said else
                                                    " and printed nothing"), name)
        side_tmp = tmp + ".json"
        Path(side_tmp).write_text(json.dumps(_fingerprint(Path(tmp))), encoding="utf-8")
        os.replace(tmp, target)
        os.replace(side_tmp, _sidecar(target))  # last: a library without it is not trusted
    except OSError as exc:
        raise CacheUnavailableError(f"cannot write the compile cache {target.parent} "
                               f"({exc.strerror or exc})") from None
    finally:
        for leftover in (tmp, tmp + ".json"):
            with contextlib.suppress(OSError):
                os.unlink(leftover)
    with contextlib.suppress(OSError):
        _prune(target, name)
    return target


def load_library(path: Path) -> ctypes.CDLL:
    """Load a compiled model (built and verified by :func:`build`).

    Raises
    ------
    UserError
        When the library cannot be loaded (it is then deleted, so the next run rebuilds it).

    """
    try:
        return ctypes.CDLL(str(path))
    except OSError as exc:
        for q in (_sidecar(Path(path)), Path(path)):
            with contextlib.suppress(OSError):
                q.unlink()
        raise UserError(f"cannot load the compiled library ({exc}); it was removed, run again "
                        "to rebuild it", str(path)) from None
