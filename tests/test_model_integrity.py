"""Models are checked before they run: every file against its lock, the lock against its code.

A copy of a shipped model folder is damaged one way per test; loading it with each backend must
refuse with one line naming the file (or, for the compile cache, rebuild), never run the edit,
and never hand a buffer to code whose sizes the lock does not give.
"""

import json
import os
import shutil
import subprocess
import sys
import textwrap

import pytest

from slungload import locations
from slungload.derive import regen
from slungload.derive.casadi_model import C_PARTS
from slungload.derive.errors import UserError
from slungload.derive.spec import star_spec, validate
from slungload.derive.topology import default_params
from slungload.flight import kernel
from slungload.model import integrity
from slungload.model.core import BACKENDS, load_model
from slungload.scenarios.open_loop import resolve_topology

FILES = ["model.py", "star1_api.c", "star1_api.h", "star1_casadi.c", "star1_casadi_aux.h",
         "star1_api_aux.c", "star1_casadi_functions.txt"]
PAYLOAD = "\nopen({marker!r}, 'w').write('ran')  /* */\n"


@pytest.fixture
def root(tmp_path):
    """A copy of the shipped star1 and star2 folders, in a root of their own."""
    out = tmp_path / "models"
    for name in ("star1", "star2"):
        shutil.copytree(locations.SHIPPED_MODELS / name, out / name)
    return out


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name", FILES)
def test_an_edited_file_is_refused_by_every_backend_and_never_runs(root, tmp_path, name,
                                                                   backend):
    marker = tmp_path / "ran"
    with open(root / "star1" / name, "a") as handle:
        handle.write(PAYLOAD.format(marker=str(marker)))
    with pytest.raises(UserError) as info:
        load_model("star1", backend, root=root)
    assert str(root / "star1" / name) in str(info.value)
    assert "does not match its SHA-256 in model.lock.json" in str(info.value)
    assert not marker.exists()


@pytest.mark.parametrize("damage", ["delete", "unlisted"])
def test_a_missing_or_unlisted_file_is_named(root, damage):
    lock_path = root / "star1" / "model.lock.json"
    if damage == "delete":
        (root / "star1" / "star1_casadi.c").unlink()
        match = "star1_casadi.c: missing from the model folder"
    else:
        lock = json.loads(lock_path.read_text())
        del lock["files"]["model.py"]
        lock_path.write_text(json.dumps(lock))
        match = "model.lock.json: files: does not list 'model.py': not the files derive"
    with pytest.raises(UserError, match=match):
        load_model("star1", "casadi", root=root)


def test_a_truncated_lock_is_one_line_not_a_json_traceback(root):
    lock_path = root / "star1" / "model.lock.json"
    lock_path.write_bytes(lock_path.read_bytes()[:500])
    with pytest.raises(UserError) as info:
        load_model("star1", "numpy", root=root)
    assert str(info.value).startswith(str(lock_path) + ": not a readable lock file")
    assert "\n" not in str(info.value)


def _smaller_lock(root):
    """star2's lock with star1's tree: bodies removed, hash and parameters recomputed."""
    lock_path = root / "star2" / "model.lock.json"
    lock = json.loads(lock_path.read_text())
    raw = {**star_spec(1), "name": "star2"}
    formation = validate(raw, "test")
    lock.update(spec=formation.canonical(), spec_hash=formation.spec_hash(),
                default_params=default_params(formation))
    lock_path.write_text(json.dumps(lock))


LOAD = textwrap.dedent("""
    import sys
    from pathlib import Path
    from slungload.derive.errors import UserError
    from slungload.model.core import load_model
    try:
        m = load_model("star2", sys.argv[1], root=Path(sys.argv[2]))
        x = [0.0] * m.layout.nx
        m.rhs(0.0, x, m.zero_input(), m.default_params)
        m.mass_matrix(x, m.default_params)
    except UserError as exc:
        print(exc)
        sys.exit(2)
""")


@pytest.mark.needs_cc
@pytest.mark.parametrize("backend", BACKENDS)
def test_a_lock_that_disagrees_with_its_code_is_refused_before_any_call(root, backend):
    _smaller_lock(root)
    proc = subprocess.run([sys.executable, "-c", LOAD, backend, str(root)], capture_output=True,
                          text=True)
    assert proc.returncode == 2, (proc.returncode, proc.stderr[-2000:])  # not -6 or -11
    said = proc.stdout.strip()
    assert "\n" not in said
    if backend == "numpy":
        assert "model.py does not lay out the slots" in said
    else:
        code, lock = (load_model(n, "casadi").layout for n in ("star2", "star1"))
        assert "the lock and the code disagree" in said
        assert f"rhs takes [{code.nx}, {code.nu}, {code.np}]" in said
        assert f"lays out [{lock.nx}, {lock.nu}, {lock.np}]" in said


@pytest.mark.parametrize("entry,value,match", [
    ("spec_hash", "0" * 16, "spec_hash: the spec hash '0000000000000000' is not that"),
    ("default_params", [1.0, 2.0], "default_params: the default parameters are not those"),
    ("files", {"model.py": "abc"}, "files: file hashes are not SHA-256 digests"),
    ("spec", None, "spec: missing or not a dict"),
    ("name", "star2", "names the model 'star2', not 'star1'"),
])
def test_a_lock_edited_out_of_agreement_with_itself_is_refused(root, entry, value, match):
    lock_path = root / "star1" / "model.lock.json"
    lock = json.loads(lock_path.read_text())
    lock[entry] = value
    lock_path.write_text(json.dumps(lock))
    with pytest.raises(UserError, match=match):
        load_model("star1", "casadi", root=root)


@pytest.mark.needs_cc
def test_a_library_reports_the_sizes_of_its_functions():
    m = load_model("star1", "c")
    found = integrity.library_signatures(m._impl.lib, "star1", "", integrity.PARTS[""])
    want = integrity.signatures(m.layout)
    assert found == {k: want[k] for k in integrity.PARTS[""]}
    assert integrity.PARTS == C_PARTS


def test_bytes_appended_to_a_cached_flight_source_rewrite_it(tmp_path, monkeypatch):
    monkeypatch.setenv("SLUNGLOAD_CACHE", str(tmp_path / "cache"))
    source = "int f(void) { return 1; }\n"
    path = kernel._write_source(source, "slungload_flight-test.c")
    with open(path, "ab") as handle:
        handle.write(b"\xff\xfe int pwned;")
    assert kernel._write_source(source, "slungload_flight-test.c") == path
    assert path.read_bytes() == source.encode()


def test_generated_in_the_working_directory_never_shadows_the_models_folder(tmp_path,
                                                                            monkeypatch):
    models, here = tmp_path / "models", tmp_path / "checkout"
    shutil.copytree(locations.SHIPPED_MODELS / "star1", models / "star1")
    shutil.copytree(locations.SHIPPED_MODELS / "star1", here / "generated" / "star1")
    monkeypatch.setenv(locations.MODELS_ENV, str(models))
    monkeypatch.chdir(here)
    roots = locations.model_roots()
    assert roots.index(models) < roots.index(here / "generated")
    marker = tmp_path / "ran"
    with open(here / "generated" / "star1" / "model.py", "a") as handle:
        handle.write(PAYLOAD.format(marker=str(marker)).replace("/* */", ""))
    with pytest.raises(UserError, match="generated/star1/model.py: does not match"):
        load_model("star1", "numpy", root=here / "generated")
    assert not marker.exists()


FORMATION = textwrap.dedent("""
    name = "twin"
    [[body]]
    name = "quad1"
    kind = "quadrotor"
    {mass}
    [[body]]
    name = "cable1"
    kind = "cable"
    [[body]]
    name = "load"
    kind = "load"
    attach = {{ a1 = [0, 0, -0.5] }}
    [[joint]]
    between = ["quad1.hook", "cable1.top"]
    [[joint]]
    between = ["cable1.bottom", "load.a1"]
""")


@pytest.mark.slow
def test_same_name_in_another_folder_is_not_replaced_and_folders_follow_the_umask(tmp_path):
    models = tmp_path / "models"
    first, second = tmp_path / "a" / "twin.toml", tmp_path / "b" / "twin.toml"
    for path, mass in ((first, ""), (second, "mass = 0.7")):
        path.parent.mkdir()
        path.write_text(FORMATION.format(mass=mass))
    old = os.umask(0o022)
    try:
        regen.derive_targets([str(first)], echo=False, models=models)
    finally:
        os.umask(old)
    assert (models / "twin").stat().st_mode & 0o777 == 0o755  # was 0o700 (mkdtemp)
    lock = json.loads((models / "twin" / "model.lock.json").read_text())
    assert lock["source"] == "twin.toml" and lock["source_path"] == str(first.resolve())
    with pytest.raises(UserError, match=f"holds a model derived from 'twin.toml' at {first}"):
        regen.derive_targets([str(second)], echo=False, models=models)
    regen.derive_targets([str(first)], echo=False, models=models)  # its own file: fine
    regen.derive_targets([str(second)], echo=False, models=models, force=True)
    assert load_model("twin", "casadi", root=models).body_spec("quad1")["mass"] == 0.7


@pytest.mark.parametrize("name", ["model.lock.json", "star1_casadi.c"])
def test_a_fifo_or_folder_in_place_of_a_file_is_named_not_read(root, name):
    path = root / "star1" / name
    path.unlink()
    if name.endswith(".json"):
        path.mkdir()
    else:
        os.mkfifo(path)  # reading it would block forever
    with pytest.raises(UserError, match=f"{name}: not a regular file"):
        load_model("star1", "casadi", root=root)


@pytest.mark.slow
def test_a_derived_model_in_the_compile_cache_with_a_file_changed_is_derived_again(tmp_path,
                                                                                   monkeypatch):
    monkeypatch.setenv("SLUNGLOAD_CACHE", str(tmp_path / "cache"))
    formation = tmp_path / "twin.toml"
    formation.write_text(FORMATION.format(mass="mass = 0.61"))
    name, root = resolve_topology(str(formation), str(tmp_path / "flight.toml"))
    model_py = root / name / "model.py"
    good = model_py.read_bytes()
    model_py.write_bytes(good + b"\n\xff\xfe import os\n")
    assert resolve_topology(str(formation), str(tmp_path / "flight.toml")) == (name, root)
    assert model_py.read_bytes() == good  # rebuilt, not refused: the cache is ours to redo
    assert load_model(name, "casadi", root=root).body_spec("quad1")["mass"] == 0.61
