"""One rule for every command's --out: results never replace what slungload did not write.

Issue 22, section 1 and the path cases of section 6: ``.``, ``..``, ``/``, ``""``, links,
devices, FIFOs, files where a folder is needed, a user's folder given to ``sweep``, names too
long, and what killed runs leave behind (staging folders, half-written libraries).
"""

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from slungload import cli, files, pathkind
from slungload.model import cbuild
from slungload.scenarios import open_loop
from slungload.sweep import driver

TINY = 'topology = "two_quad"\nduration = 0.02\noutput_rate = 100.0\nbackend = "numpy"\n'


class StoppedError(Exception):
    """Raised where the command's work would start: the --out check passed."""


def stop(*args, **kwargs):
    raise StoppedError


@pytest.fixture
def stopped(monkeypatch):
    """Every command stops at its first piece of work (no flight, trim, solve or sweep)."""
    monkeypatch.setattr(open_loop, "run_scenario", stop)
    monkeypatch.setattr(open_loop, "resolve_topology", stop)  # linearize, plan: the model
    monkeypatch.setattr(driver, "plan", stop)  # sweep: after claiming --out


@pytest.fixture
def here(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "s.toml").write_text(TINY)
    return tmp_path


def command(name, out):
    return {"simulate": ["simulate", "s.toml", "--out", out],
            "linearize": ["linearize", "two_quad", "--format", "npz", "--out", out],
            "sweep": ["sweep", "paper-two-quad-robustness", "--out", out, "--workers", "0"],
            "plan": ["plan", "swing-free-two-quad", "--out", out]}[name]


def one_line(argv, capsys):
    code = cli.main(argv)
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and err.startswith("slungload: error: "), err
    return err


def snapshot(root):
    """Every path under ``root`` (links not followed) with its content or link target."""
    out = {}
    for folder, dirs, names in os.walk(root):
        for n in dirs + names:
            p = os.path.join(folder, n)
            if os.path.islink(p):
                out[p] = ("link", os.readlink(p))
            elif os.path.isfile(p):
                with open(p, "rb") as fh:
                    out[p] = ("file", fh.read())
            else:
                out[p] = ("other", os.path.isdir(p))
    return out


@pytest.mark.parametrize("name", ["simulate", "linearize", "sweep", "plan"])
@pytest.mark.parametrize(("out", "words"), [
    (".", "is the current folder"), ("", "is the current folder"),
    ("..", "is a folder above the current one"), ("/", "is the root folder")])
def test_no_command_writes_into_the_current_parent_or_root_folder(here, stopped, capsys, name,
                                                                   out, words):
    before = snapshot(here)
    err = one_line(command(name, out), capsys)
    assert words in err and "must not replace" in err
    assert snapshot(here) == before


def test_sweep_keeps_a_users_report_table_and_figures(here, stopped, capsys):
    mine = here / "mine"
    (mine / "figures").mkdir(parents=True)
    for name in ("report.md", "results.csv", "figures/trend.png"):
        (mine / name).write_text("my own work")
    before = snapshot(here)
    err = one_line(command("sweep", "mine"), capsys)
    assert "--out mine: is a folder of other files" in err
    assert snapshot(here) == before


def test_a_sweep_folder_is_marked_and_resumed_and_older_ones_are_still_accepted(here, stopped):
    with pytest.raises(StoppedError):
        cli.main(command("sweep", "new"))
    assert (here / "new" / files.MARKER).is_file() and (here / "new" / "sweep.json").is_file()
    with pytest.raises(StoppedError):  # the same sweep again: it resumes there
        cli.main(command("sweep", "new"))
    (here / "new" / files.MARKER).unlink()  # as written before the marker
    assert driver.is_sweep_folder(here / "new")
    (here / "new" / "sweep.json").rename(here / "new" / "other.json")
    assert not driver.is_sweep_folder(here / "new")
    flight = here / "flight"  # a flight's results are slungload's, but not a sweep's to mix in
    flight.mkdir()
    (flight / files.MARKER).touch()
    (flight / "summary.json").write_text("{}")
    assert not driver.is_sweep_folder(flight)


@pytest.mark.parametrize("name", ["simulate", "sweep", "linearize"])
@pytest.mark.parametrize(("make", "words"), [
    (lambda d: os.symlink("nowhere", d / "link"), "is a symbolic link to nowhere, which does "
                                                  "not exist"),
    (lambda d: [(d / "real").mkdir(), os.symlink("real", d / "link")],
     "is a symbolic link to real; give the real path"),
    (lambda d: [(d / "real").write_text("mine"), os.symlink("real", d / "link")],
     "is a symbolic link to real; give the real path"),
    (lambda d: os.mkfifo(d / "link"), "is a FIFO (named pipe)")])
def test_links_and_fifos_as_out_get_one_line_and_stay(here, stopped, capsys, name, make, words):
    make(here)
    before = snapshot(here)
    err = one_line(command(name, "link"), capsys)
    assert f"--out link: {words}" in err
    assert snapshot(here) == before


def test_linearize_refuses_a_character_device(here, stopped, capsys):
    assert os.path.exists("/dev/null")
    err = one_line(command("linearize", "/dev/null"), capsys)
    assert "--out /dev/null: is a character device, not a regular file" in err
    assert os.path.exists("/dev/null") and not os.path.isfile("/dev/null")


@pytest.mark.parametrize("argv", [["sweep", "paper-two-quad-robustness", "--out", "f"],
                                  ["derive", "two_quad", "--out", "f"],
                                  ["derive", "f.toml", "--models", "f"]])
def test_a_file_where_a_folder_is_needed(here, capsys, argv):
    (here / "f").write_text("my notes")
    (here / "f.toml").write_text('name = "mine"\n' + FORMATION)
    err = one_line(argv, capsys)
    option = argv[-2]
    assert f"{option} f: is an existing file; give a folder" in err
    assert (here / "f").read_text() == "my notes"


LONG = "n" * 300


@pytest.mark.parametrize("argv", [
    ["simulate", "s.toml", "--out", LONG], ["simulate", LONG, "--out", "o"],
    ["simulate", f"{LONG}.toml", "--out", "o"], ["linearize", "two_quad", "--out",
                                                  f"{LONG}.npz"],
    ["linearize", LONG, "--out", "a.npz"], ["sweep", LONG, "--out", "o"],
    ["sweep", "paper-two-quad-robustness", "--out", f"d/{LONG}"], ["derive", LONG],
    ["derive", f"{LONG}.toml"], ["derive", "s.toml", "--models", LONG],
    ["plan", LONG, "--out", "o"]])
def test_names_too_long_get_one_line(here, capsys, argv):
    err = one_line(argv, capsys)
    assert "File name too long" in err or "no such" in err or "not found" in err


@pytest.mark.parametrize("make", [lambda p: p.mkdir(), lambda p: os.mkfifo(p)])
@pytest.mark.parametrize("argv", [["simulate", "x.toml", "--out", "o"], ["derive", "x.toml"],
                                  ["sweep", "x.toml", "--out", "o"]])
def test_a_folder_or_fifo_given_as_a_file_says_what_it_is_without_blocking(here, argv, make):
    make(here / "x.toml")
    # A fresh process with a timeout: opening the FIFO would block it forever.
    proc = subprocess.run([sys.executable, "-m", "slungload.cli", *argv], cwd=here,
                          capture_output=True, text=True, timeout=120)
    what = "a folder" if (here / "x.toml").is_dir() else "a FIFO (named pipe)"
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr == f"slungload: error: x.toml: is {what}, not a regular file; give a " \
                          "TOML file\n"


def test_a_byte_order_mark_is_skipped_in_every_toml_reader(here, capsys, monkeypatch):
    from slungload.derive import validation
    from slungload.derive.spec import load_formation
    from slungload.sweep.spec import load_sweep

    bom = "\ufeff"
    (here / "o.toml").write_text(bom + TINY, encoding="utf-8")
    assert validation.read_toml(here / "o.toml")["duration"] == 0.02
    seen = []
    monkeypatch.setattr(open_loop, "run_scenario", lambda s, folder: seen.append(s) or {})
    assert cli.main(["simulate", "o.toml", "--out", "o"]) == 0
    assert seen[0].duration == 0.02
    (here / "f.toml").write_text(bom + 'name = "bom_pair"\n' + FORMATION, encoding="utf-8")
    assert load_formation(here / "f.toml").name == "bom_pair"
    (here / "w.sweep.toml").write_text(bom + 'base = "paper-two-quad"\nsamples = 2\n'
                                       '[[axis]]\nparameter = "load.mass"\n'
                                       'uniform = [0.1, 0.2]\n', encoding="utf-8")
    assert load_sweep(here / "w.sweep.toml").samples == 2


FORMATION = (Path(__file__).parent.parent / "derive" / "formations" / "two_quad.toml"
             ).read_text().replace('name = "two_quad"', "")


def dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def age(path, seconds):
    t = time.time() - seconds
    os.utime(path, (t, t), follow_symlinks=False)


def test_a_killed_runs_staging_folder_goes_at_the_next_run_and_a_running_ones_stays(
        here, capsys):
    host = pathkind.owner().rsplit(".", 1)[0]
    killed = here / f".o.new-{host}.{dead_pid()}-abcd1234"
    running = here / f".o.new-{pathkind.owner()}-efgh5678"
    young = here / ".other.new-ijkl9012"  # an older slungload's: no owner in the name
    old = here / ".other.new-mnop3456"
    mine = here / ".o.new-notes"  # not a staging name: the user's
    for folder in (killed, running, young, old, mine):
        folder.mkdir()
        (folder / files.MARKER).touch()
        (folder / "trajectory.csv").write_text("megabytes")
        age(folder, 2 * pathkind.GRACE)
    age(old, 2 * pathkind.STALE_AGE)
    assert cli.main(["simulate", "s.toml", "--out", "o"]) == 0, capsys.readouterr().err
    left = {p.name for p in here.iterdir() if p.name.startswith(".")}
    assert left == {running.name, young.name, mine.name}
    assert (here / "o" / "trajectory.csv").is_file()


@pytest.mark.needs_cc
def test_a_killed_compiles_temporaries_go_at_the_next_build(tmp_path, monkeypatch):
    cache = tmp_path / "cache"
    cache.mkdir()
    monkeypatch.setenv("SLUNGLOAD_CACHE", str(cache))
    src = tmp_path / "small.c"
    src.write_text("double small_twice(double x) { return 2 * x; }\n")
    host = pathkind.owner().rsplit(".", 1)[0]

    def leftovers():
        killed = [cache / f".lib-0123456789abcdef.so.{host}.{dead_pid()}.abcd1234.so{s}"
                  for s in ("", ".json")]
        running = cache / f".lib-0123456789abcdef.so.{pathkind.owner()}.efgh5678.so"
        legacy_old = cache / ".lib-0123456789abcdef.so.ijkl9012.so"
        legacy_young = cache / ".lib-0123456789abcdef.so.mnop3456.so"
        mine = cache / "notes.so"
        for p in (*killed, running, legacy_old, legacy_young, mine):
            p.write_bytes(b"\0" * 1000)
            age(p, 2 * pathkind.GRACE)
        age(legacy_old, 2 * pathkind.STALE_AGE)
        return {running.name, legacy_young.name, mine.name}

    for compiled in ("now", "already"):  # the next compile, and the next load of a cached one
        kept = leftovers()
        lib = cbuild.build([src], "small")
        assert cbuild.verified(lib), compiled
        assert {p.name for p in cache.iterdir() if not p.name.startswith("small-")} == kept


@pytest.mark.parametrize("make", [lambda p: p.mkdir(), lambda p: os.mkfifo(p)])
def test_a_flights_plan_file_that_is_a_folder_or_fifo_says_so_without_blocking(here, make):
    (here / "f.toml").write_text('name = "f"\ncontroller = "tvlqr"\n[plan]\nfile = "p.npz"\n')
    make(here / "p.npz")
    proc = subprocess.run([sys.executable, "-m", "slungload.cli", "simulate", "f.toml", "--out",
                           "o"], cwd=here, capture_output=True, text=True, timeout=120)
    what = "a folder" if (here / "p.npz").is_dir() else "a FIFO (named pipe)"
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1, proc.stderr
    assert proc.stderr.startswith("slungload: error: f.toml: plan.file ")
    assert proc.stderr.endswith(f"p.npz: is {what}, not a regular file; give the plan's .npz "
                                "file\n")


def test_the_staging_folder_of_a_flight_killed_with_sigkill_goes_at_the_next_run(here, capsys):
    (here / "long.toml").write_text(TINY.replace("duration = 0.02", "duration = 600.0"))
    proc = subprocess.Popen([sys.executable, "-m", "slungload.cli", "simulate", "long.toml",
                             "--out", "o"], cwd=here, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120
        while not list(here.glob(".o.new-*")) and time.monotonic() < deadline:
            time.sleep(0.2)
        stages = list(here.glob(".o.new-*"))
        assert stages and proc.poll() is None
        time.sleep(0.5)  # into the flight
    finally:
        proc.kill()
        proc.wait()
    assert [p for p in stages if p.is_dir()] == stages  # what the issue saw: left forever
    for p in stages:
        age(p, 2 * pathkind.GRACE)
    assert cli.main(["simulate", "s.toml", "--out", "o"]) == 0, capsys.readouterr().err
    assert not list(here.glob(".o.new-*")) and (here / "o" / "summary.json").is_file()
