"""Generate a topology's files, write them without ever losing the old ones, check staleness.

``generated/<name>/`` holds, for one topology: ``model.py`` (NumPy), the CasADi C source
and header (``<name>_casadi.c``, with ``_aux`` the functions a simulation does not need), the
thin C API (``<name>_api.c``, ``<name>_api_aux.c``), ``equations.md`` and
``model.lock.json`` (canonical spec and hash, layout, tool versions, file hashes).
``generated/MANIFEST.json`` lists the models and the versions of the tools that shaped their bytes.
"""

from __future__ import annotations

import difflib
import hashlib
import json
import re
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from slungload.derive import casadi_model, render, writing
from slungload.derive.errors import UserError
from slungload.derive.spec import STAR_MAX, Formation, load_formation, shipped_names
from slungload.derive.sympy_model import build_jvp_program, build_program
from slungload.derive.toolchain import tool_versions
from slungload.derive.topology import default_params, make_layout
from slungload.feedback import stage
from slungload.locations import SHIPPED_MODELS as GENERATED
from slungload.locations import models_dir

PYTHON_FUNCTIONS = ("rhs", "mass_matrix", "kinematics", "energy", "joint_forces")
SEGMENTED = ("three_quad_k4",)
"""Shipped models whose cables are chains of links (``<name>_k<K>``), for shipped scenarios."""


def all_targets() -> list[str]:
    """Every shipped topology: the formation files, star:1 ... star:8 and :data:`SEGMENTED`."""
    return shipped_names() + [f"star:{n}" for n in range(1, STAR_MAX + 1)] + list(SEGMENTED)


MODEL_PY_BYTES_PER_OP = 55
"""Bytes of ``model.py`` per CasADi operation (inlined): 48 to 64 over the shipped models."""
FOLDER_BYTES = (0.85e6, 122)
"""A model folder's bytes: a fixed part and bytes per operation (within 10 % when shipped)."""


def size_estimate(ops: int) -> str:
    """What to expect of a model of ``ops`` CasADi operations: sizes of model.py and folder."""
    model_py = MODEL_PY_BYTES_PER_OP * ops / 1e6
    folder = (FOLDER_BYTES[0] + FOLDER_BYTES[1] * ops) / 1e6
    return f"expect model.py of about {model_py:.2g} MB, {folder:.2g} MB in all"


def generate_files(formation: Formation, progress: Callable[[str], None] | None = None
                   ) -> tuple[dict[str, str], dict[str, float]]:
    """Derive and render every file of one topology in memory.

    ``progress`` gets a line as each stage starts (spec, CasADi, SymPy, rendering), the second
    with the size to expect, measured on the CasADi graph before the slow SymPy stage.

    Returns
    -------
    files : dict
        File name to text.
    timings : dict
        Seconds spent per stage (derivation on each backend, rendering).
    """
    say = progress or (lambda line: None)
    layout = make_layout(formation)
    name = layout.name
    say(f"{name}: spec of {len(layout.bodies)} bodies ({layout.nx} states, {layout.np} "
        "parameters); building the CasADi graph")
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    functions = casadi_model.casadi_functions(layout)
    # Counted on the inlined graph: in the generated C a subroutine call stands for its body.
    op_counts: dict[str, dict[str, int]] = {
        fname: {"casadi": casadi_model.op_count(f)}
        for fname, f in casadi_model.casadi_functions(layout, inline=True).items()}
    timings["casadi"] = time.perf_counter() - t0
    ops = sum(c["casadi"] for c in op_counts.values())
    say(f"{name}: CasADi graph of {ops} operations ({timings['casadi']:.1f} s); "
        f"{size_estimate(ops)}; deriving with SymPy (the slow stage)")
    t0 = time.perf_counter()
    programs = {fname: build_program(layout, fname) for fname in PYTHON_FUNCTIONS}
    programs["rhs_jvp"] = build_jvp_program(layout)
    timings["sympy"] = time.perf_counter() - t0
    for fname, prog in programs.items():
        op_counts[fname]["python"] = prog.op_count()
    say(f"{name}: SymPy done ({timings['sympy']:.1f} s); rendering Python, C and the document")

    t0 = time.perf_counter()
    env = render.environment()
    files: dict[str, str] = {}
    files["model.py"] = env.get_template("model.py.jinja").render(
        render.python_view(formation, layout, programs, op_counts))
    files["equations.md"] = env.get_template("equations.md.jinja").render(
        render.document_context(formation, layout, op_counts))
    for part, names in casadi_model.C_PARTS.items():
        c_functions = {k: functions[k] for k in names}
        with tempfile.TemporaryDirectory() as tmp:
            base = casadi_model.generate_c(layout, c_functions, Path(tmp), part)
            for ext in ("c", "h"):
                text = (Path(tmp) / f"{base}.{ext}").read_text()
                files[f"{base}.{ext}"] = render.header(formation, "casadi CodeGenerator",
                                                       "c") + "\n" + text
        api = f"{layout.name}_api{part}"
        view = render.c_api_view(formation, layout, c_functions, base, api)
        for ext in ("c", "h"):
            files[f"{api}.{ext}"] = env.get_template(f"model_api.{ext}.jinja").render(view)
    files.update(casadi_model.serialized_files(formation, layout, functions))
    lock = {
        "schema": render.SCHEMA,
        "name": layout.name,
        "source": render._source(formation),
        "spec": formation.canonical(),
        "spec_hash": formation.spec_hash(),
        "tools": tool_versions(),
        "layout": {"root": layout.root, "bodies": list(layout.bodies),
                   "state": list(layout.state_names), "input": list(layout.input_names),
                   "param": list(layout.param_names)},
        "default_params": default_params(formation),
        "op_counts": op_counts,
        "files": {n: hashlib.sha256(t.encode()).hexdigest() for n, t in sorted(files.items())},
    }
    if source_path(formation) is not None:  # a user's file: which one, not only its name
        lock["source_path"] = source_path(formation)
    files["model.lock.json"] = render.dumps(lock)
    timings["render"] = time.perf_counter() - t0
    return files, timings


def is_shipped_target(target: str) -> bool:
    """True for the names of shipped topologies (``two_quad``, ``star:3``, ``star3``).

    Also for a shipped topology with its cables split into links (``three_quad_k4``).
    """
    split = re.fullmatch(r"(\w+?)_k\d+", target)
    if split and target not in shipped_names():
        return is_shipped_target(split[1])
    return target in shipped_names() or bool(re.fullmatch(r"star:?\d+", target))


def shipped_model_names() -> list[str]:
    """Folder names of every shipped topology (``two_quad``, ``star1``, ...)."""
    return [t.replace(":", "") for t in all_targets()]


def plan(targets: list[str], out: Path | None = None, models: Path | None = None,
         force: bool = False, segments: int | None = None) -> list[tuple[Formation, Path]]:
    """Validate every target and choose where its folder goes, before anything is written.

    Shipped topologies go to the shipped ``generated/``, formation files to the models folder
    (``models`` or :func:`slungload.locations.models_dir`); ``out`` overrides both.
    ``segments`` splits every cable of every target into that many links (``<name>_k<K>``).

    Raises
    ------
    UserError
        For an invalid spec, and, unless ``force``, for a file whose name is a shipped
        topology's or whose folder holds a model derived from another file.
    """
    shipped = {n.lower() for n in shipped_model_names()}
    result = []
    for target in targets:
        formation = load_formation(target, segments)
        if is_shipped_target(target):
            root = out or GENERATED
        else:
            root = out or models or models_dir()
            if formation.name.lower() in shipped and not force:
                raise UserError(
                    f"name {formation.name!r} is a shipped topology, which a formation file "
                    "cannot replace; choose another name (or --force to write it to "
                    f"{root} anyway, where the shipped model still comes first when loading)",
                    formation.source, "name")
            if not force and _lock_source(root / formation.name) != "?":
                _check_source(root / formation.name, formation)  # again, locked, when writing
        result.append((formation, root))
    return result


def source_path(formation: Formation) -> str | None:
    """The absolute path of a user's formation file; None for a shipped topology."""
    src = formation.source
    if "/" not in src and not src.endswith(".toml"):
        return None
    return str(Path(src).resolve())


def _check_source(folder: Path, formation: Formation) -> None:
    """Refuse to replace a folder holding a model from another file (or no model at all).

    Files are told apart by their absolute path (a lock without one, from before it was
    recorded, by file name): two files called ``mine.toml`` in different folders are two.
    """
    previous = _lock_source(folder)
    if previous is None:
        return
    if previous == "?":
        what = "something that is not a model"
    else:
        name, path = previous
        if name == render._source(formation) and path in (None, source_path(formation)):
            return
        what = f"a model derived from {name!r}" + (f" at {path}" if path else "")
    raise UserError(f"{folder} holds {what}; rename this formation or pass --force to "
                    "replace it", formation.source, "name")


def _lock_source(folder: Path) -> tuple[str, str | None] | str | None:
    """The source (name, path) recorded in ``folder``'s lock; ``"?"`` if it is not a model."""
    if not folder.exists():
        return None
    try:
        lock = json.loads((folder / "model.lock.json").read_text(encoding="utf-8"))
        path = lock.get("source_path")
        return str(lock["source"]), None if path is None else str(path)
    except (OSError, ValueError, KeyError, TypeError, AttributeError, RecursionError):
        return "?"


def manifest_text(locks: dict[str, dict]) -> str:
    """``MANIFEST.json`` for the given lock files (model name to parsed lock)."""
    models = {name: {"source": lock["source"], "spec_hash": lock["spec_hash"],
                     "files": lock["files"]} for name, lock in sorted(locks.items())}
    return render.dumps({"schema": render.SCHEMA, "tools": tool_versions(), "models": models})


def _locks_in(root: Path) -> dict[str, dict]:
    locks = {}
    for lock_path in sorted(root.glob("*/model.lock.json")):
        if lock_path.parent.name.startswith("."):
            continue
        try:
            lock = json.loads(lock_path.read_text(encoding="utf-8"))
            locks[str(lock["name"])] = lock
        except (OSError, ValueError, KeyError, TypeError):
            continue  # not a model slungload wrote: not listed
    return locks


def write_manifest(root: Path = GENERATED) -> None:
    """Rewrite ``MANIFEST.json`` from the lock files present (unique temp file, one rename)."""
    with writing.locked(root):
        writing.write_text_atomic(root / "MANIFEST.json", manifest_text(_locks_in(root)))


def derive_targets(targets: list[str], root: Path | None = None, echo: bool = True, *,
                   models: Path | None = None, force: bool = False,
                   segments: int | None = None) -> dict[str, dict[str, float]]:
    """Load, derive and write every target; all are validated before anything is written.

    ``segments`` splits every cable into that many links (:func:`plan`).

    ``root`` is the ``--out`` folder (default: see :func:`plan`).  ``MANIFEST.json`` of every
    folder written to is rewritten for the targets that succeeded, even if a later one fails.
    """
    report = {}
    touched: list[Path] = []
    try:
        for formation, dest in plan(targets, root, models, force, segments):
            files, timings = generate_files(formation, stage if echo else None)
            if dest not in touched:
                touched.append(dest)
            user_file = not (force or is_shipped_target(formation.source))
            writing.write_model(dest / formation.name, files, check=(
                (lambda folder, f=formation: _check_source(folder, f)) if user_file else None))
            report[formation.name] = timings
            if echo:
                total = sum(timings.values())
                print(f"{formation.name}: {len(files)} files in {total:.2f} s "
                      f"(sympy {timings['sympy']:.2f}, casadi {timings['casadi']:.2f}, "
                      f"render {timings['render']:.2f}) -> {dest / formation.name}")
    finally:
        for dest in touched:
            write_manifest(dest)
    return report


def check_targets(targets: list[str], root: Path | None = None,
                  models: Path | None = None,
                  progress: Callable[[str], None] | None = None) -> list[str]:
    """Regenerate in memory and compare with the folders on disk; return problems with diffs.

    With every shipped target, also compare ``MANIFEST.json`` and the set of model folders
    (a folder no target generates is an orphan). ``progress`` gets one line per topology as
    it is checked (``two_quad: up to date (3.1 s)``).
    """
    problems = []
    locks: dict[Path, dict[str, dict]] = {}
    for formation, dest in plan(targets, root, models, force=True):
        start, before = time.perf_counter(), len(problems)
        _check_folder(formation, dest, locks, problems)
        if progress is not None:
            verdict = "up to date" if len(problems) == before else "STALE"
            progress(f"{formation.name}: {verdict} ({time.perf_counter() - start:.1f} s)")
    complete = sorted(set(targets)) == sorted(all_targets())
    for dest, expected in locks.items():
        problems += _check_manifest(dest, expected, complete and dest == (root or GENERATED))
    return problems


def _check_folder(formation: Formation, dest: Path, locks: dict[Path, dict[str, dict]],
                  problems: list[str]) -> None:
    """Regenerate one formation in memory and append how its folder differs to ``problems``."""
    files, _ = generate_files(formation)
    locks.setdefault(dest, {})[formation.name] = json.loads(files["model.lock.json"])
    folder = dest / formation.name
    if not folder.is_dir():
        problems.append(f"{formation.name}/ is missing from {dest}")
        return
    present = {p.name for p in folder.iterdir()}
    for name, text in sorted(files.items()):
        path = folder / name
        old = path.read_text(encoding="utf-8") if path.is_file() else ""
        if old != text:
            diff = difflib.unified_diff(old.splitlines(), text.splitlines(),
                                        f"committed/{formation.name}/{name}",
                                        f"regenerated/{formation.name}/{name}", lineterm="",
                                        n=1)
            lines = list(diff)
            shown = "\n".join(lines[:40]) + ("\n..." if len(lines) > 40 else "")
            problems.append(f"{formation.name}/{name} is stale:\n{shown}")
    for extra in sorted(present - set(files) - {"__pycache__"}):
        problems.append(f"{formation.name}/{extra} is no longer generated (delete it)")


def _check_manifest(root: Path, expected: dict[str, dict], complete: bool) -> list[str]:
    """Compare ``root/MANIFEST.json`` (and, if ``complete``, the folder set) with ``expected``."""
    problems = []
    try:
        manifest = json.loads((root / "MANIFEST.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return [f"{root}/MANIFEST.json is missing or not JSON"]
    if complete:
        if (root / "MANIFEST.json").read_text(encoding="utf-8") != manifest_text(expected):
            problems.append("MANIFEST.json is stale")
        folders = {p.name for p in root.iterdir() if p.is_dir()
                   and not p.name.startswith((".", "__"))}
        for orphan in sorted(folders - set(expected)):
            problems.append(f"{orphan}/ is not a shipped topology (an orphan: delete it)")
        for name in sorted(set(manifest.get("models", {})) - set(expected)):
            problems.append(f"MANIFEST.json lists {name!r}, which no target generates")
    else:
        entries = json.loads(manifest_text(expected))["models"]
        for name, entry in entries.items():
            if manifest.get("models", {}).get(name) != entry:
                problems.append(f"MANIFEST.json entry for {name!r} is stale")
    return problems


def user_models(models: Path | None = None) -> list[str]:
    """Names of the models in the user's models folder (``--check`` does not check them)."""
    root = models or models_dir()
    return sorted(_locks_in(root)) if root.is_dir() else []


def fix_command(targets: list[str]) -> str:
    """The command that brings ``generated/`` up to date."""
    return ("slungload derive --all" if sorted(targets) == sorted(all_targets())
            else "slungload derive " + " ".join(targets))

