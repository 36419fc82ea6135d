"""Fuzz the output paths of simulate, linearize and sweep (issue 22: the fuzzers cover outputs).

Each example builds a small world of the user's own things (files, folders with files in them,
links to each, dangling links, FIFOs, a folder of earlier results) and gives one path as
``--out``: one of those, something under one, ``.``, ``..``, ``""``, ``/``, a name too long, a
path too long, or a new name. Every command either refuses it with one line or reaches its
first piece of work, where the test stops it (no flight runs). Afterwards everything the user
had is still there, byte for byte, link for link.
"""

import contextlib
import io
import os
import stat
import tempfile
from pathlib import Path

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from slungload import cli, files
from slungload.scenarios import open_loop
from slungload.sweep import driver

TINY = 'topology = "two_quad"\nduration = 0.02\noutput_rate = 100.0\nbackend = "numpy"\n'
KINDS = ("file", "folder", "empty", "results", "link-file", "link-folder", "dangling", "fifo")


class StoppedError(Exception):
    """The command passed its --out check and began its work."""


def stop(*args, **kwargs):
    raise StoppedError


def make(root: Path, name: str, kind: str) -> None:
    p = root / name
    if kind == "file":
        p.write_bytes(b"the user's own bytes " + name.encode())
    elif kind in ("folder", "empty", "results"):
        p.mkdir()
        if kind == "folder":
            (p / "report.md").write_text("my own report")
            (p / "figures").mkdir()
            (p / "figures" / "a.png").write_bytes(b"my own figure")
        elif kind == "results":
            (p / files.MARKER).touch()
            (p / "summary.json").write_text("{}")
    elif kind == "link-file":
        (root / f"{name}.target").write_text("linked file")
        os.symlink(f"{name}.target", p)
    elif kind == "link-folder":
        (root / f"{name}.dir").mkdir()
        (root / f"{name}.dir" / "keep.txt").write_text("linked folder's file")
        os.symlink(f"{name}.dir", p)
    elif kind == "dangling":
        os.symlink(f"{name}.nowhere", p)
    else:
        os.mkfifo(p)


def snapshot(root: Path) -> dict[str, tuple]:
    out = {}
    for folder, dirs, names in os.walk(root):
        for n in dirs + names:
            p = os.path.join(folder, n)
            mode = os.lstat(p).st_mode
            if stat.S_ISLNK(mode):
                out[p] = ("link", os.readlink(p))
            elif stat.S_ISREG(mode):
                out[p] = ("file", Path(p).read_bytes())
            else:
                out[p] = (stat.S_IFMT(mode),)
    return out


def argv(command: str, out: str) -> list[str]:
    return {"simulate": ["simulate", "s.toml", "--out", out],
            "linearize": ["linearize", "two_quad", "--format", "npz", "--out", out],
            "sweep": ["sweep", "paper-two-quad-robustness", "--out", out]}[command]


names = st.sampled_from(["a", "b", "out", "res"])
worlds = st.dictionaries(names, st.sampled_from(KINDS), max_size=4)
outs = st.one_of(
    names, st.builds(lambda n, s: f"{n}/{s}", names, st.sampled_from(["new", "..", ".", "x/y"])),
    st.sampled_from([".", "..", "", "/", "./", "new", "n" * 300, "d/" * 2100 + "x",
                     f"new/{'m' * 256}"]))


@settings(max_examples=60, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(world=worlds, out=outs, command=st.sampled_from(["simulate", "linearize", "sweep"]))
def test_no_output_path_gives_a_traceback_or_loses_the_users_things(monkeypatch, world, out,
                                                                     command):
    monkeypatch.setattr(open_loop, "run_scenario", stop)
    monkeypatch.setattr(open_loop, "resolve_topology", stop)
    monkeypatch.setattr(driver, "plan", stop)
    here = os.getcwd()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "w"
        root.mkdir()
        (root / "s.toml").write_text(TINY)
        for name, kind in world.items():
            make(root, name, kind)
        before = snapshot(root)
        err = io.StringIO()
        os.chdir(root)
        try:
            with contextlib.redirect_stderr(err):
                try:
                    code = cli.main(argv(command, out))
                except StoppedError:
                    code = None
        finally:
            os.chdir(here)
        after = snapshot(root)
        lost = {p: v for p, v in before.items() if after.get(p) != v}
        assert not lost, (out, world, lost)
        if code is not None:  # refused: one line, naming --out (or the path itself)
            text = err.getvalue()
            assert code == 2 and text.count("\n") == 1, text
            assert text.startswith("slungload: error: ") and "Traceback" not in text
        leftovers = [p for p in after if ".new-" in p and p not in before]
        assert not leftovers, leftovers  # no staging folder stays behind
