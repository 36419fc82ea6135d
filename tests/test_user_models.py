"""A user's models go to the models folder; derive never overwrites or loses files by surprise."""

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from slungload import locations
from slungload.derive import regen, writing
from slungload.derive.errors import UserError
from slungload.model.core import load_model

pytestmark = pytest.mark.slow  # every test derives formations into temporary folders (seconds each)

ROOT = Path(__file__).resolve().parent.parent
FORMATION = textwrap.dedent("""
    name = "{name}"
    [[body]]
    name = "quad1"
    kind = "quadrotor"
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


def _file(tmp_path, name, file_name=None):
    path = tmp_path / (file_name or f"{name}.toml")
    path.write_text(FORMATION.format(name=name))
    return path


def _derive(*args, env=None):
    return subprocess.run([sys.executable, "-m", "slungload.cli", "derive", *map(str, args)],
                          capture_output=True, text=True, cwd=ROOT,
                          env={**os.environ, **(env or {})})


def _tree(folder):
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file()}


def test_user_file_goes_to_the_models_folder_and_loads_by_name(tmp_path, monkeypatch):
    models = tmp_path / "models"
    monkeypatch.setenv(locations.MODELS_ENV, str(models))
    monkeypatch.chdir(tmp_path)
    shipped = _tree(locations.SHIPPED_MODELS)
    regen.derive_targets([str(_file(tmp_path, "mine"))], echo=False)
    assert (models / "mine" / "model.py").is_file()
    assert json.loads((models / "MANIFEST.json").read_text())["models"].keys() == {"mine"}
    assert _tree(locations.SHIPPED_MODELS) == shipped
    assert locations.find_model("mine") == models
    assert load_model("mine").root == models
    assert locations.find_model("two_quad") == locations.SHIPPED_MODELS  # shipped come first


def test_models_option_and_search_order(tmp_path, monkeypatch):
    monkeypatch.setenv(locations.MODELS_ENV, str(tmp_path / "env"))
    proc = _derive(_file(tmp_path, "mine"), "--models", tmp_path / "opt")
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "opt" / "mine" / "model.py").is_file()
    assert not (tmp_path / "env").exists()
    # ./generated comes after the models folder: it never shadows a user's model.
    (tmp_path / "generated").mkdir()
    (tmp_path / "opt" / "mine").rename(tmp_path / "generated" / "mine")
    monkeypatch.chdir(tmp_path)
    assert locations.find_model("mine") == tmp_path / "generated"
    monkeypatch.setenv(locations.MODELS_ENV, str(tmp_path / "opt"))
    proc = _derive(_file(tmp_path, "mine"))
    assert proc.returncode == 0, proc.stderr
    assert locations.find_model("mine") == tmp_path / "opt"
    with pytest.raises(UserError, match="no generated model 'nothere' in"):
        locations.find_model("nothere")
    with pytest.raises(UserError, match="not a model name"):
        locations.find_model("../mine")


def test_default_models_folder_is_the_user_data_folder(monkeypatch):
    import platformdirs

    monkeypatch.delenv(locations.MODELS_ENV, raising=False)
    assert locations.models_dir() == platformdirs.user_data_path("slungload") / "models"


@pytest.mark.parametrize("name", ["two_quad", "star3", "Star3", "THREE_QUAD"])
def test_a_file_named_like_a_shipped_topology_is_refused_unless_forced(tmp_path, name):
    shipped = _tree(locations.SHIPPED_MODELS)
    path = _file(tmp_path, name, "mine.toml")
    proc = _derive(path, "--models", tmp_path / "models")
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
    assert f"name {name!r} is a shipped topology" in proc.stderr and "--force" in proc.stderr
    assert not (tmp_path / "models").exists()
    if name == "star3":
        proc = _derive(path, "--models", tmp_path / "models", "--force")
        assert proc.returncode == 0, proc.stderr
        assert (tmp_path / "models" / "star3" / "model.py").is_file()
    assert _tree(locations.SHIPPED_MODELS) == shipped


def test_a_model_from_another_file_is_not_replaced_unless_forced(tmp_path):
    models = tmp_path / "models"
    regen.derive_targets([str(_file(tmp_path, "mine", "first.toml"))], echo=False, models=models)
    other = _file(tmp_path, "mine", "second.toml")
    with pytest.raises(UserError, match="holds a model derived from 'first.toml'"):
        regen.derive_targets([str(other)], echo=False, models=models)
    regen.derive_targets([str(other)], echo=False, models=models, force=True)
    lock = json.loads((models / "mine" / "model.lock.json").read_text())
    assert lock["source"] == "second.toml"


def test_a_folder_that_is_not_a_model_is_not_replaced_unless_forced(tmp_path):
    models = tmp_path / "models"
    (models / "mine").mkdir(parents=True)
    (models / "mine" / "notes.txt").write_text("mine")
    with pytest.raises(UserError, match="holds something that is not a model"):
        regen.derive_targets([str(_file(tmp_path, "mine"))], echo=False, models=models)
    assert sorted(p.name for p in (models / "mine").iterdir()) == ["notes.txt"]
    regen.derive_targets([str(_file(tmp_path, "mine"))], echo=False, models=models, force=True)
    assert (models / "mine" / "notes.txt").read_text() == "mine"
    assert (models / "mine" / "model.py").is_file()


def test_regeneration_keeps_files_it_did_not_generate(tmp_path):
    regen.derive_targets(["star:1"], tmp_path, echo=False)
    (tmp_path / "star1" / "notes.txt").write_text("mine")
    (tmp_path / "star1" / "plots").mkdir()
    (tmp_path / "star1" / "plots" / "a.svg").write_text("<svg/>")
    (tmp_path / "star1" / "model.py").write_text("# edited by hand\n")
    regen.derive_targets(["star:1"], tmp_path, echo=False)
    assert (tmp_path / "star1" / "notes.txt").read_text() == "mine"
    assert (tmp_path / "star1" / "plots" / "a.svg").read_text() == "<svg/>"
    assert (tmp_path / "star1" / "model.py").read_text().startswith("# Generated by")
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".star1")]


# --- fault injection: a failure at any rename leaves the old folder or the new one ------------

OLD = {"model.py": "old\n", "model.lock.json": json.dumps({"files": {"model.py": ""}})}
NEW = {"model.py": "new\n", "model.lock.json": json.dumps({"files": {"model.py": ""}}),
       "extra.h": "new\n"}


class Faults:
    """Count calls to os.rename / os.replace; raise at call ``at`` (and after, if sticky)."""

    def __init__(self, monkeypatch, at=None, sticky=False):
        self.calls, self.at, self.sticky = 0, at, sticky
        for name in ("rename", "replace"):
            real = getattr(os, name)
            monkeypatch.setattr(os, name, self._wrap(real))

    def _wrap(self, real):
        def call(*args, **kwargs):
            self.calls += 1
            if self.at is not None and (self.calls == self.at
                                        or (self.sticky and self.calls > self.at)):
                raise OSError(f"injected fault at call {self.calls}")
            return real(*args, **kwargs)
        return call


def _contents(folder):
    return {p.name: p.read_text() for p in folder.iterdir() if p.name != "notes.txt"}


def _setup(tmp_path):
    folder = tmp_path / "root" / "m"
    writing.write_model(folder, OLD)
    (folder / "notes.txt").write_text("keep")
    return folder


def _count_calls(tmp_path, monkeypatch):
    folder = _setup(tmp_path / "count")
    with monkeypatch.context() as m:
        faults = Faults(m)
        writing.write_model(folder, NEW)
        writing.write_text_atomic(folder.parent / "MANIFEST.json", "{}")
    return faults.calls


@pytest.mark.parametrize("sticky", [False, True])
def test_a_fault_at_any_rename_loses_nothing(tmp_path, monkeypatch, sticky):
    n = _count_calls(tmp_path, monkeypatch)
    assert n >= 3
    for at in range(1, n + 1):
        folder = _setup(tmp_path / f"at{at}")
        with monkeypatch.context() as m:
            Faults(m, at, sticky)
            try:
                writing.write_model(folder, NEW)
                writing.write_text_atomic(folder.parent / "MANIFEST.json", "{}")
            except OSError as exc:
                assert "injected fault" in str(exc)
        # After a sticky fault the process may die with the old copy aside: the next write
        # (or an explicit recover) puts it back before anything else.
        with writing.locked(folder.parent):
            writing.recover(folder)
        assert _contents(folder) in (OLD, NEW), at
        assert (folder / "notes.txt").read_text() == "keep"
        leftovers = [p.name for p in folder.parent.iterdir() if p.name.startswith(".")]
        assert leftovers == [], (at, leftovers)


def test_manifest_is_written_for_the_targets_that_succeeded(tmp_path, monkeypatch):
    real = regen.generate_files

    def fail_second(formation, progress=None):
        if formation.name == "star2":
            raise RuntimeError("injected")
        return real(formation, progress)

    monkeypatch.setattr(regen, "generate_files", fail_second)
    with pytest.raises(RuntimeError):
        regen.derive_targets(["star:1", "star:2"], tmp_path, echo=False)
    manifest = json.loads((tmp_path / "MANIFEST.json").read_text())
    assert list(manifest["models"]) == ["star1"]


CONCURRENT = """
import sys
from slungload.derive.regen import derive_targets
derive_targets(["star:1"], __import__("pathlib").Path(sys.argv[1]), echo=False)
"""


def test_concurrent_derives_of_one_target_never_fail(tmp_path):
    for trial in range(2):  # the first trial also races on creating the folder
        procs = [subprocess.Popen([sys.executable, "-c", CONCURRENT, str(tmp_path)],
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
                 for _ in range(3)]
        results = [(p.wait(), p.stderr.read()) for p in procs]
        for p in procs:
            p.stdout.close()
            p.stderr.close()
        assert all(rc == 0 for rc, _ in results), (trial, results)
    assert regen.check_targets(["star:1"], tmp_path) == []
    assert sorted(p.name for p in tmp_path.iterdir()) == ["MANIFEST.json", "star1"]


# --- --check: the manifest and the set of folders ---------------------------------------------

def test_check_reports_missing_orphan_and_stale_manifest(tmp_path):
    regen.derive_targets(["star:1"], tmp_path, echo=False)
    lock = json.loads((tmp_path / "star1" / "model.lock.json").read_text())
    assert regen._check_manifest(tmp_path, {"star1": lock}, complete=True) == []
    (tmp_path / "orphan").mkdir()
    manifest = json.loads((tmp_path / "MANIFEST.json").read_text())
    manifest["models"]["star1"]["spec_hash"] = "0"
    (tmp_path / "MANIFEST.json").write_text(json.dumps(manifest))
    problems = regen._check_manifest(tmp_path, {"star1": lock}, complete=True)
    assert "MANIFEST.json is stale" in problems
    assert "orphan/ is not a shipped topology (an orphan: delete it)" in problems
    assert regen.check_targets(["star:1"], tmp_path) == ["MANIFEST.json entry for 'star1' is "
                                                         "stale"]
    (tmp_path / "star1").rename(tmp_path / "gone")
    assert regen.check_targets(["star:1"], tmp_path)[0] == f"star1/ is missing from {tmp_path}"


def test_check_names_the_user_models_it_did_not_check(tmp_path, monkeypatch, capsys):
    from slungload.commands import derive as command

    models = tmp_path / "models"
    regen.derive_targets([str(_file(tmp_path, "mine"))], echo=False, models=models)
    monkeypatch.setattr(regen, "check_targets", lambda targets, root, models, progress=None: [])
    args = command.argparse.Namespace(targets=[], all=False, check=True, out=None,
                                      models=models, force=False)
    assert command.run(args) == 0
    assert "not checked: your models mine" in capsys.readouterr().err
