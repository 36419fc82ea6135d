"""Escape text for each place a generated file prints it, so no input can become code.

Every string that reaches a template passes through one of these, chosen by where the
template prints it.  Each function is total: whatever the text, the output stays inside its
string, comment or paragraph (``tests/test_hostile_input.py`` checks this on random text).
"""

from __future__ import annotations

import json
import re
from typing import Any

_C_IDENTIFIER = re.compile(r"[A-Za-z][A-Za-z0-9_]*")
# The ASCII punctuation that can start Markdown, HTML or math anywhere in a line (``-``, ``+``,
# ``.`` and ``#`` only at its start, but the text may begin one).  CommonMark lets any ASCII
# punctuation be backslash-escaped; commas and quotes are left readable.
_MD_SPECIAL = frozenset("\\`*_{}[]<>#+-.!|$~&")


def comment_text(text: str) -> str:
    """Printable ASCII on one line: JSON string escapes for quotes, backslashes, controls.

    Safe after a Python ``#`` or inside a one-line comment of any language.
    """
    return json.dumps(text, ensure_ascii=True)[1:-1]


def c_comment(text: str) -> str:
    """Text inside a C ``/* ... */`` comment: one line, and ``*/`` cannot close it."""
    return comment_text(text).replace("*/", "*\\/")


def html_comment(text: str) -> str:
    """Text inside a Markdown/HTML ``<!-- ... -->`` comment: no ``--`` to close it."""
    return re.sub(r"-(?=-)", "-\\\\", comment_text(text))


def py_docstring(text: str) -> str:
    """Text inside a ``\"\"\"...\"\"\"`` docstring: quotes, backslashes, line breaks escaped.

    The docstring's value is ``text`` itself (``ast.literal_eval`` gives it back).
    """
    out = []
    for char in text:
        if char in '\\"':
            out.append("\\" + char)
        elif char.isprintable():
            out.append(char)
        else:
            out.append(ascii(char)[1:-1])  # \n, \x00, \u2028, ...
    return "".join(out)


def md_text(text: str) -> str:
    """Text in a Markdown paragraph or table cell, backslash before every markup character.

    Nothing in ``text`` can start emphasis, a link, HTML, a list, a table cell (``|``) or math
    (``$``); line breaks are printed as their escapes.
    """
    out = []
    for char in text:
        if char in _MD_SPECIAL:
            out.append("\\" + char)
        elif char.isprintable():
            out.append(char)
        else:
            out.append("\\" + ascii(char)[1:-1])
    return "".join(out)


def md_code(text: str, cell: bool = False) -> str:
    """Text as a Markdown code span: one line, fenced by more backticks than it holds.

    With ``cell`` the span sits in a table row, where GitHub-flavoured Markdown splits on
    ``|`` even inside code unless an odd number of backslashes precedes it, so each ``|`` gets
    one more where needed (the table parser removes it again).
    """
    line = "".join(c if c.isprintable() else ascii(c)[1:-1] for c in text)
    if cell:
        line = re.sub(r"(\\*)\|", lambda m: m[1] + "\\" * (len(m[1]) % 2 == 0) + "|", line)
    fence = "`" * (max((len(run) for run in re.findall("`+", line)), default=0) + 1)
    pad = " " if line[:1] in ("`", " ", "") or line[-1:] in ("`", " ") else ""
    return f"{fence}{pad}{line}{pad}{fence}"


def figure_text(text: str) -> str:
    """Text for a matplotlib title, label or legend: every ``$`` escaped.

    So a user's string never starts mathtext: a name such as ``$`` + ``nosuchcommand`` + ``$``
    would stop the figure with a parse error, after the whole flight.
    """
    return text.replace("$", "\\$")


def py_literal(value: Any) -> str:
    """A Python literal of strings, numbers, lists and dicts (JSON syntax, sorted keys).

    JSON's ``true``, ``null`` and ``NaN`` are not Python: such values are refused.
    """
    def check(v: Any) -> None:
        if isinstance(v, bool) or v is None:
            raise TypeError(f"no Python literal for {v!r} in JSON syntax")
        if isinstance(v, list | tuple):
            for item in v:
                check(item)
        if isinstance(v, dict):
            for item in v.values():
                check(item)

    check(value)
    return json.dumps(value, sort_keys=True, ensure_ascii=True, allow_nan=False)


def c_identifier(text: str) -> str:
    """``text`` unchanged if it is a plain C identifier; otherwise ValueError (never escape)."""
    if not _C_IDENTIFIER.fullmatch(text) or "__" in text:
        raise ValueError(f"not a safe C identifier: {text!r}")
    return text
