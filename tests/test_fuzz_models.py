"""Fuzzing model folders: a damaged copy of a generated model never crashes, never runs an edit.

Each example copies the shipped star1 folder, damages one file (truncates it, appends bytes,
flips a byte, deletes it, or replaces a field of the lock) and loads the copy with one backend
in a fresh interpreter, then calls the model. Whatever the damage, the interpreter exits
cleanly: with the model working when no file the runtime reads changed, else with one line
naming the damaged file (the lock, for its fields). Appended Python never runs, and damaged C
is never compiled: the compile cache holds only the pristine libraries afterwards.
"""

import json
import os
import shutil
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from slungload import locations
from slungload.model import integrity

pytestmark = [pytest.mark.slow, pytest.mark.needs_cc]  # one interpreter per example

SOURCE = locations.SHIPPED_MODELS / "star1"
FILES = sorted(p.name for p in SOURCE.iterdir() if p.is_file())
READ = set(integrity.runtime_files("star1"))  # every file but equations.md
LOCK_FIELDS = ["schema", "name", "spec", "spec_hash", "default_params", "files", "source",
               "tools", "layout", "op_counts"]

LOAD = textwrap.dedent("""
    import sys
    from pathlib import Path
    import numpy as np
    from slungload.derive.errors import UserError
    from slungload.model.core import load_model
    try:
        m = load_model("star1", sys.argv[1], root=Path(sys.argv[2]))
        x = np.zeros(m.layout.nx)
        x[list(m.layout.quaternion_slots)] = 1.0
        assert np.isfinite(m.rhs(0.0, x, m.zero_input(), m.default_params)).all()
        assert np.isfinite(m.mass_matrix(x, m.default_params)).all()
        print("ok")
    except UserError as exc:
        print(exc)
        sys.exit(2)
""")

json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-10, 10**20) | st.floats(allow_nan=False)
    | st.text(max_size=20),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=8), inner,
                                                                   max_size=3),
    max_leaves=6)

edits = st.one_of(
    st.tuples(st.just("truncate"), st.sampled_from(FILES), st.floats(0, 1)),
    st.tuples(st.just("append"), st.sampled_from(FILES), st.binary(min_size=1, max_size=40)),
    st.tuples(st.just("flip"), st.sampled_from(FILES), st.floats(0, 1)),
    st.tuples(st.just("delete"), st.sampled_from(FILES), st.none()),
    st.tuples(st.just("lock"), st.sampled_from(LOCK_FIELDS), json_values),
    st.tuples(st.just("lock-files"), st.sampled_from(sorted(READ)), json_values),
)


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    """A compile cache holding the pristine star1 libraries, shared by every example."""
    folder = tmp_path_factory.mktemp("cache")
    env = {**os.environ, "SLUNGLOAD_CACHE": str(folder)}
    root = tmp_path_factory.mktemp("pristine")
    shutil.copytree(SOURCE, root / "star1")
    proc = subprocess.run([sys.executable, "-c", LOAD, "c", str(root)], capture_output=True,
                          text=True, env=env)
    assert proc.stdout.strip() == "ok", proc.stderr
    return folder, env, {p.name for p in folder.iterdir()}


HARMLESS = ("source", "tools", "layout", "op_counts")
"""Lock fields the runtime does not rely on (it warns about ``tools``), or only by type."""


def _lock_verdict(old: dict, new_text: bytes) -> str:
    """``must`` fail, ``may`` fail (only harmless fields changed) or ``ok`` for a new lock."""
    try:
        new = json.loads(new_text)
    except ValueError:
        return "must"
    if not isinstance(new, dict):
        return "must"
    checked = {k for k in set(old) | set(new) if k not in HARMLESS}
    if any(old.get(k, ...) != new.get(k, ...) for k in checked):
        return "must"
    return "may" if new != old else "ok"


def _damage(folder: Path, edit: tuple, marker: Path) -> tuple[str, str]:
    """Apply ``edit``; return the file it damaged and :func:`_lock_verdict`'s kind of verdict."""
    kind, target, arg = edit
    lock_path = folder / "model.lock.json"
    lock = json.loads(lock_path.read_text())
    if kind in ("lock", "lock-files"):
        new_lock = json.loads(json.dumps(lock))
        (new_lock if kind == "lock" else new_lock["files"])[target] = arg
        lock_path.write_text(json.dumps(new_lock))
        return "model.lock.json", _lock_verdict(lock, lock_path.read_bytes())
    path = folder / target
    data = path.read_bytes()
    if kind == "truncate":
        new = data[:int(arg * len(data))]
    elif kind == "append":  # random bytes, then Python that would leave a mark if it ran
        new = data + arg + f"\nopen({str(marker)!r}, 'w').close()\n".encode()
    elif kind == "flip":
        i = min(int(arg * len(data)), len(data) - 1)
        new = data[:i] + bytes([data[i] ^ 0x20]) + data[i + 1:]
    else:
        path.unlink()
        return target, "must" if target in READ or target == "model.lock.json" else "ok"
    path.write_bytes(new)
    if target == "model.lock.json":
        return target, _lock_verdict(lock, new)
    return target, "must" if new != data and target in READ else "ok"


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(edit=edits, backend=st.sampled_from(["numpy", "casadi", "c"]))
def test_a_damaged_model_folder_is_refused_in_one_line_and_never_runs(cache, edit, backend):
    folder, env, pristine = cache
    with tempfile.TemporaryDirectory() as tmp:
        root, marker = Path(tmp) / "models", Path(tmp) / "ran"
        shutil.copytree(SOURCE, root / "star1")
        damaged, verdict = _damage(root / "star1", edit, marker)
        proc = subprocess.run([sys.executable, "-c", LOAD, backend, str(root)],
                              capture_output=True, text=True, env=env, timeout=300)
        said = proc.stdout.strip()
        assert proc.returncode in (0, 2), (edit, proc.returncode, proc.stderr[-3000:])
        assert "Traceback" not in proc.stderr, (edit, proc.stderr[-3000:])
        if proc.returncode == 0:
            assert verdict != "must" and said == "ok", (edit, said)
        else:
            assert verdict != "ok", (edit, said)
            assert "\n" not in said and damaged in said, (edit, said)
        assert not marker.exists(), edit
    assert {p.name for p in folder.iterdir()} == pristine, edit  # nothing edited was compiled
