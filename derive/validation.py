"""One kit for checking user TOML files: read a file safely, then check its values by type.

Every check raises :class:`~slungload.derive.errors.UserError` naming the file (``source``),
the entry (a dotted path such as ``simulation.duration`` or ``input[2].quad1.torque[0]``) and
the problem, so a caller needs no ``try`` of its own. The formation, open-loop and flight
formats all use it, so the same mistake reads the same way in every file.
"""

from __future__ import annotations

import json
import math
import os
import re
import tomllib
from collections.abc import Collection, Iterable, Mapping
from pathlib import Path
from typing import Any

from slungload.derive.errors import UserError
from slungload.pathkind import check_name, kind

_BARE = re.compile(r"[A-Za-z0-9_.-]+")

__all__ = ["choice", "entry_of", "keys", "matrix_or_diagonal", "number", "parse_toml", "quoted",
           "read_toml", "require", "shown", "string", "table", "vector"]


BOM = "\ufeff"
"""The UTF-8 byte order mark some editors put first; TOML files are read without it."""


def input_file(path: str | Path, source: str | None = None, entry: str | None = None,
               wanted: str = "a TOML file") -> Path:
    """Check that ``path`` is a file to read, without opening it (a FIFO cannot block).

    Parameters
    ----------
    path : str or pathlib.Path
        The file; a symbolic link is followed.
    source : str, optional
        How messages name it (default: ``str(path)``).
    entry : str, optional
        The entry that named the file, when ``source`` is another file.
    wanted : str
        What to give instead, for the message.

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    UserError
        Saying what is there instead: nothing, a folder, a FIFO, a device, a dangling link, or
        a name too long for the file system.

    """
    source = str(path) if source is None else source
    path = Path(path)
    label = source if entry is None else f"{source}: {entry}"
    check_name(path, label)
    try:
        what = kind(path)
        if what is not None and what.startswith("a symbolic link") and os.path.exists(path):
            what = kind(os.path.realpath(path))
    except OSError as exc:
        raise UserError(f"cannot look at the file ({exc.strerror or exc})", label) from None
    if what is None:
        raise UserError("file not found", label)
    if what != "an existing file":
        raise UserError(f"is {what}, not a regular file; give {wanted}", label)
    return path


def read_toml(path: str | Path, source: str | None = None) -> dict[str, Any]:
    """Read and parse a TOML file.

    Parameters
    ----------
    path : str or pathlib.Path
        The file.
    source : str, optional
        How messages name it (default: ``str(path)``).

    Returns
    -------
    dict
        The parsed table.

    Raises
    ------
    UserError
        When the file is missing, is not a regular file (:func:`input_file`), cannot be read,
        is not UTF-8 text or is not valid TOML. A UTF-8 byte order mark first is skipped.

    """
    source = str(path) if source is None else source
    path = input_file(path, source)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise UserError(f"cannot read the file ({exc.strerror or exc})", source) from None
    try:
        text = data.decode("utf-8").removeprefix(BOM)
    except UnicodeDecodeError as exc:
        raise UserError(f"not a UTF-8 text file (bad byte at offset {exc.start})",
                        source) from None
    return parse_toml(text, source)


def parse_toml(text: str, source: str) -> dict[str, Any]:
    """Parse TOML text; every way it can fail is one :class:`UserError` naming ``source``.

    Parameters
    ----------
    text : str
        The file's text.
    source : str
        How messages name the file.

    Returns
    -------
    dict
        The parsed table.

    Raises
    ------
    UserError
        When the text is not valid TOML, or nests arrays or tables too deeply for the parser
        (``tomllib`` recurses once per level and would raise ``RecursionError``).

    """
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise UserError(f"not valid TOML: {exc}", source) from None
    except RecursionError:
        raise UserError("not a readable TOML file: arrays or tables are nested too deeply "
                        "(hundreds of levels)", source) from None


def quoted(key: str) -> str:
    """``key`` as TOML writes a quoted key: ``"quad1.mass"`` (escapes keep it one line)."""
    return json.dumps(str(key))


def entry_of(prefix: str, key: str | int) -> str:
    """The entry name of ``key`` inside ``prefix``: ``a.b``, ``a[3]``, or ``b`` at the top.

    A key with characters beyond letters, digits, ``_``, ``-`` and ``.`` is quoted, so that a
    hostile key cannot break the one-line message.
    """
    if isinstance(key, int):
        return f"{prefix}[{key}]"
    text = key if _BARE.fullmatch(key) else quoted(key)
    return f"{prefix}.{text}" if prefix else text


def keys(value: Mapping[str, Any], allowed: Collection[str], source: str, entry: str) -> None:
    """Refuse any key of ``value`` not in ``allowed`` (the entry named is the bad key)."""
    for key in value:
        if key not in allowed:
            raise UserError(f"unknown key; allowed keys are {', '.join(sorted(allowed))}",
                            source, entry_of(entry, key))


def table(value: Any, source: str, entry: str,
          allowed: Collection[str] | None = None) -> Mapping[str, Any]:
    """A table (TOML ``[entry]`` or inline ``{...}``), optionally with only ``allowed`` keys."""
    if not isinstance(value, Mapping):
        raise UserError(f"expected a table, got {_kind(value)} {shown(value)}", source,
                        entry or None)
    if allowed is not None:
        keys(value, allowed, source, entry)
    return value


def require(value: Mapping[str, Any], key: str, source: str, entry: str, what: str) -> Any:
    """``value[key]``, or an error saying the key is missing and what it should be."""
    if key not in value:
        raise UserError(f"missing key {key!r} ({what})", source, entry_of(entry, key))
    return value[key]


def number(value: Any, source: str, entry: str, *, positive: bool = False,
           nonnegative: bool = False, maximum: float | None = None) -> float:
    """A finite number (TOML integer or float, not a boolean), optionally bounded.

    Parameters
    ----------
    value : Any
        The parsed value.
    source, entry : str
        For the message.
    positive, nonnegative : bool
        Require ``> 0`` or ``>= 0``.
    maximum : float, optional
        Require ``<= maximum`` (for values whose size drives run time or overflows).

    Returns
    -------
    float
        The value.

    """
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise UserError(f"expected a number, got {_kind(value)} {shown(value)}", source, entry)
    try:
        out = float(value)
    except OverflowError:  # a TOML integer beyond the double range
        raise UserError(f"expected a finite number, got {shown(value)}", source, entry) from None
    if not math.isfinite(out):
        raise UserError(f"expected a finite number, got {value!r}", source, entry)
    if positive and out <= 0:
        raise UserError(f"must be positive, got {out:g}", source, entry)
    if nonnegative and out < 0:
        raise UserError(f"must not be negative, got {out:g}", source, entry)
    if maximum is not None and out > maximum:
        raise UserError(f"must be at most {maximum:g}, got {out:g}", source, entry)
    return out


def vector(value: Any, n: int, source: str, entry: str) -> tuple[float, ...]:
    """A list of exactly ``n`` finite numbers."""
    if not isinstance(value, list) or len(value) != n:
        raise UserError(f"expected a list of {n} numbers, got {shown(value)}", source, entry)
    return tuple(number(v, source, entry_of(entry, i)) for i, v in enumerate(value))


def matrix_or_diagonal(value: Any, n: int, source: str,
                       entry: str) -> list[list[float]]:
    """``n`` numbers (a diagonal) or an ``n x n`` list of lists of finite numbers."""
    if isinstance(value, list) and value and all(isinstance(r, list) for r in value):
        if len(value) != n or any(len(r) != n for r in value):
            raise UserError(f"expected {n} numbers or an {n}x{n} matrix, got {shown(value)}",
                            source, entry)
        return [[number(v, source, f"{entry}[{i}][{j}]") for j, v in enumerate(r)]
                for i, r in enumerate(value)]
    diag = vector(value, n, source, entry)
    return [[diag[i] if i == j else 0.0 for j in range(n)] for i in range(n)]


def string(value: Any, source: str, entry: str) -> str:
    """A string."""
    if not isinstance(value, str):
        raise UserError(f"expected a string, got {_kind(value)} {shown(value)}", source, entry)
    return value


def choice(value: Any, options: Iterable[str], source: str, entry: str,
           what: str = "value") -> str:
    """A string that is one of ``options``."""
    options = tuple(options)
    text = string(value, source, entry)
    if text not in options:
        raise UserError(f"unknown {what} {text!r}; choose one of {', '.join(options)}",
                        source, entry)
    return text


def _kind(value: Any) -> str:
    return {dict: "table", list: "list", str: "string", bool: "boolean", int: "integer",
            float: "number"}.get(type(value), type(value).__name__)


def shown(value: Any, limit: int = 60) -> str:
    """``repr`` cut to one short line: a message must stay one readable line."""
    text = repr(value)
    return text if len(text) <= limit else text[:limit - 3] + "..."
