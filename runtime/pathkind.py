"""What is at a path, whether its name fits the file system, and whose a temporary is.

The words are for one-line messages (:mod:`slungload.files` builds the ``--out`` rules on them);
:func:`owner` and :func:`abandoned` let a run remove what a killed run left (staging folders,
half-written libraries in the compile cache) without touching a running one's.
"""

from __future__ import annotations

import os
import re
import socket
import stat
import time
from pathlib import Path

from slungload.derive.errors import UserError

NAME_MAX = 255
"""Bytes in one path component on Linux file systems (ext4, xfs, btrfs, tmpfs)."""
PATH_MAX = 4096
"""Bytes in a whole path on Linux."""
STALE_AGE = 3600.0
"""Seconds after which a temporary whose owner cannot be checked (another host, or an older
slungload that did not name it) counts as abandoned."""
GRACE = 60.0
"""Seconds a temporary of a dead process is kept anyway (a pid just reused, clock skew)."""

_HOST = re.sub(r"[^A-Za-z0-9-]", "", socket.gethostname())[:16] or "host"
_KINDS = ((stat.S_ISDIR, "a folder"), (stat.S_ISREG, "an existing file"),
          (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
          (stat.S_ISFIFO, "a FIFO (named pipe)"), (stat.S_ISSOCK, "a socket"))



def owner() -> str:
    """``host.pid`` of this process, put into temporary names.

    A later run tells a killed run's leftovers (dead pid) from a running one's by it.
    """
    return f"{_HOST}.{os.getpid()}"


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # EPERM: it exists, as another user's process
        return True
    return True


def abandoned(path: str | os.PathLike, tag: str | None) -> bool:
    """Whether the temporary ``path``, made by owner ``tag`` (see :func:`owner`), is left over.

    True when its owner ran on this host and is dead (and the file is :data:`GRACE` seconds
    old), or when its owner cannot be checked (``tag`` None or another host) and it is older
    than :data:`STALE_AGE`. A concurrent run's temporaries are never abandoned.
    """
    try:
        age = time.time() - os.lstat(path).st_mtime
    except OSError:
        return False
    host, _, pid = (tag or "").rpartition(".")
    if host == _HOST and pid.isdigit():
        return age > GRACE and not _alive(int(pid))
    return age > STALE_AGE


def kind(path: str | os.PathLike) -> str | None:
    """What is at ``path``, in words; None when nothing is there.

    For example ``a folder``, ``an existing file``, ``a FIFO (named pipe)``, ``a symbolic link
    to X`` (links are not followed).

    Raises
    ------
    OSError
        When ``path`` cannot be looked at (permissions, a name too long).

    """
    try:
        mode = os.lstat(path).st_mode
    except (FileNotFoundError, NotADirectoryError):
        return None
    if stat.S_ISLNK(mode):
        gone = "" if os.path.exists(path) else ", which does not exist"
        return f"a symbolic link to {os.readlink(path)}{gone}"
    return next((words for test, words in _KINDS if test(mode)), "not a file or a folder")


def check_name(path: str | os.PathLike, label: str) -> None:
    """Refuse a path the file system cannot hold, before it fails with ``File name too long``.

    Raises
    ------
    UserError
        When a part is over :data:`NAME_MAX` bytes or the whole over :data:`PATH_MAX`.

    """
    for part in Path(path).parts:
        if len(os.fsencode(part)) > NAME_MAX:
            raise UserError(f"has a name of {len(os.fsencode(part))} bytes; the file system "
                            f"allows {NAME_MAX} (File name too long)", label)
    if len(os.fsencode(os.path.abspath(path))) >= PATH_MAX:
        raise UserError(f"is longer than the {PATH_MAX} bytes a path may have (File name too "
                        "long)", label)
