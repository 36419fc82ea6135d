"""Where things live on disk: the shipped models, the user's models, and the search between them.

Shipped models (package data ``slungload.generated``, the committed ``generated/``) are
read-only to users: ``slungload derive FILE`` writes a user's own models to the models
directory instead.  That is ``$SLUNGLOAD_MODELS`` if set, else the platform's user data folder
(``~/.local/share/slungload/models`` on Linux).
"""

from __future__ import annotations

import os
from pathlib import Path

from slungload import generated

SHIPPED_MODELS = Path(generated.__file__).resolve().parent
"""The committed ``generated/`` folder (package data ``slungload.generated``)."""

MODELS_ENV = "SLUNGLOAD_MODELS"


def models_dir() -> Path:
    """The folder ``slungload derive FILE`` writes a user's models to (it may not exist yet)."""
    if os.environ.get(MODELS_ENV):
        return Path(os.environ[MODELS_ENV]).expanduser()
    import platformdirs

    return platformdirs.user_data_path("slungload") / "models"


def model_roots() -> list[Path]:
    """Where :func:`find_model` looks, in order: shipped, the models folder, ``./generated``.

    A ``generated/`` folder in the working directory (a checkout, perhaps an untrusted one)
    comes last, so it never shadows a model of the user's; whatever folder a model is found
    in, :class:`slungload.model.core.Model` checks every file against its lock before use.
    """
    roots: list[Path] = []
    for root in (SHIPPED_MODELS, models_dir(), Path.cwd() / "generated"):
        if root.resolve() not in [r.resolve() for r in roots]:
            roots.append(root)
    return roots


def find_model(name: str) -> Path:
    """The first folder of :func:`model_roots` holding the generated model ``name``.

    Raises
    ------
    UserError
        When no root has ``<root>/<name>/model.py``, naming every place searched.
    """
    from slungload.derive.errors import UserError
    from slungload.derive.spec import NAME_RE

    if not NAME_RE.fullmatch(name):
        raise UserError("not a model name (letters, digits and single underscores)", repr(name))
    roots = model_roots()
    for root in roots:
        if (root / name / "model.py").is_file():
            return root
    raise UserError(f"no generated model {name!r} in {', '.join(map(str, roots))}; run "
                    f"`slungload derive FILE` (or star:N) first", name)
