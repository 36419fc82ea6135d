"""Write a model folder and the manifest so that nothing already written is lost.

A model folder is replaced in two renames (old folder aside, staged folder in), under a lock on
the models root, so concurrent derives of one target take turns.  A failure at any step rolls
back to the old folder; a process killed between the two renames leaves the old folder under a
hidden name, which :func:`recover` puts back on the next write.  Files in the folder that derive
did not generate (a user's notes, plots) are carried over into the new folder.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path

try:
    import fcntl
except ImportError:  # Windows: no advisory locks; concurrent derives are then not serialised
    fcntl = None

LOCK_NAME = "model.lock.json"


@contextlib.contextmanager
def locked(root: Path) -> Iterator[None]:
    """Hold an exclusive lock on the folder ``root`` (flock on the directory itself).

    Locking the directory leaves no lock file behind in ``generated/``.
    """
    root.mkdir(parents=True, exist_ok=True)
    if fcntl is None:
        yield
        return
    fd = os.open(root, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)  # closing releases the lock


def recover(folder: Path) -> None:
    """Undo what a killed write of ``folder`` left behind; call with the root locked.

    Every writer holds the lock while its hidden folders exist, so any found now belong to a
    dead process: the old copy is put back if ``folder`` is missing, the rest deleted.
    """
    olds = sorted(folder.parent.glob(f".{folder.name}.old-*"))
    if olds and not folder.exists():
        os.rename(olds.pop(), folder)
    for stale in olds + sorted(folder.parent.glob(f".{folder.name}.new-*")):
        shutil.rmtree(stale, ignore_errors=True)


def _previously_generated(folder: Path) -> set[str]:
    """Names of the files the last derive wrote into ``folder`` (from its lock file)."""
    try:
        return set(json.loads((folder / LOCK_NAME).read_text(encoding="utf-8"))["files"])
    except (OSError, ValueError, KeyError, TypeError):
        return set()


def write_model(folder: Path, files: dict[str, str],
                check: Callable[[Path], None] | None = None) -> None:
    """Replace the generated files of ``folder``; keep every other file; lose nothing on failure.

    Parameters
    ----------
    folder : Path
        ``<root>/<model name>``; created if missing.
    files : dict
        File name to text, every file derive generates for this model.
    check : callable, optional
        Called with ``folder`` under the lock before anything changes; it may raise to refuse.
    """
    root = folder.parent
    with locked(root):
        recover(folder)
        if check is not None:
            check(folder)
        staging = Path(tempfile.mkdtemp(prefix=f".{folder.name}.new-", dir=root))
        staging.chmod(0o777 & ~_umask())  # mkdtemp makes it drwx------; a folder is as umask says
        old = root / f".{folder.name}.old-{staging.name.rsplit('-', 1)[-1]}"
        moved = False
        try:
            for name, text in files.items():
                (staging / name).write_text(text, encoding="utf-8")
            if folder.exists():
                generated = _previously_generated(folder) | set(files) | {LOCK_NAME}
                for entry in folder.iterdir():
                    if entry.name in generated or entry.name == "__pycache__":
                        continue
                    if entry.is_dir():
                        shutil.copytree(entry, staging / entry.name, symlinks=True)
                    else:
                        shutil.copy2(entry, staging / entry.name, follow_symlinks=False)
                os.rename(folder, old)
                moved = True
            try:
                os.rename(staging, folder)
            except BaseException:
                if moved:
                    os.rename(old, folder)  # if this fails too, recover() puts it back
                    moved = False
                raise
        except BaseException:
            if folder.exists():
                shutil.rmtree(staging, ignore_errors=True)
            raise
        if moved:
            shutil.rmtree(old, ignore_errors=True)


def _umask() -> int:
    """The process's umask (read by setting it and putting it straight back)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def write_text_atomic(path: Path, text: str) -> None:
    """Write ``path`` through a uniquely named temporary file and one rename."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as handle:
            handle.write(text)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
