"""Issue 22: a sweep's inputs (names, grids, samples, part files, sweep.json, the scheduler)
and its processes (workers die with the sweep's main process)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from sweep_helpers import write_sweep

from slungload import cli
from slungload.derive.errors import UserError
from slungload.sweep import driver, executors, run, table
from slungload.sweep.columns import MAX_RUNS
from slungload.sweep.spec import load_sweep

TINY = """\
base = "paper-two-quad"

[set]
simulation = {{ duration = 0.2 }}

[[axis]]
{axis}
"""
"""A sweep of 0.2 s flights with one axis (``{axis}``)."""


def tiny(folder: Path, axis: str = 'parameter = "load.mass"\ngrid = [0.2, 0.25]',
         extra: str = "") -> Path:
    return write_sweep(folder, extra + TINY.format(axis=axis))


def refused(path: Path, entry: str, *words: str) -> UserError:
    with pytest.raises(UserError) as info:
        load_sweep(path)
    exc = info.value
    assert exc.entry and exc.entry.startswith(entry), str(exc)
    assert "\n" not in str(exc)
    for w in words:
        assert w in exc.message, exc.message
    return exc


@pytest.mark.parametrize("name", ["saturated_s", "min_cable_tension_N", "diverged",
                                  "validity"])
def test_an_axis_named_like_a_column_is_refused(tmp_path: Path, name: str) -> None:
    """The metric overwrote the swept values in the table (the docstring promised this)."""
    path = tiny(tmp_path, f'name = "{name}"\nparameter = "load.mass"\ngrid = [0.2, 0.3]')
    refused(path, "axis[0].name", "is taken")


@pytest.mark.parametrize("values, words", [
    ("grid = [1979-05-27]", "dates and times"),
    ("grid = [07:32:00]", "dates and times"),
    ("choice = [1979-05-27T07:32:00Z, 0.3]", "dates and times"),
    ("grid = [0.2, inf]", "finite"),
    ("choice = [nan]", "finite"),
    ("grid = [[0.2, -inf]]", "finite"),
])
def test_dates_times_and_non_finite_values_in_a_grid_are_refused(tmp_path: Path, values: str,
                                                                 words: str) -> None:
    path = tiny(tmp_path, f'path = "leader.points[2][1]"\n{values}')
    exc = refused(path, f"axis[0].{values.split(' ')[0]}", words)
    assert exc.source == str(path)


def test_a_huge_integer_in_a_shortcut_grid_is_one_line(tmp_path: Path) -> None:
    """An OverflowError traceback in the leader_speed shortcut before."""
    path = tiny(tmp_path, 'shortcut = "leader_speed"\ngrid = [1' + "0" * 400 + "]")
    refused(path, "axis[0].grid[0]", "64 bits")


def test_samples_are_capped_before_any_plan(tmp_path: Path) -> None:
    path = tiny(tmp_path, 'parameter = "load.mass"\nuniform = [0.1, 0.3]',
                extra="samples = 10000000\n")
    started = time.perf_counter()
    refused(path, "samples", f"{MAX_RUNS:,}")
    assert time.perf_counter() - started < 10  # planned for minutes and took 1 GB before


@pytest.mark.parametrize("value", ["[-1e308, 1e308]", "[0.1, 1e400]"])
def test_uniform_bounds_must_have_a_finite_width(tmp_path: Path, value: str) -> None:
    text = f'parameter = "load.mass"\nuniform = {value}'
    if "1e400" in value:  # TOML reads 1e400 as inf
        refused(tiny(tmp_path, text), "axis[0].uniform", "finite")
    else:
        refused(tiny(tmp_path, text), "axis[0].uniform")


@pytest.mark.parametrize("content", ["{}", "null", "[1, 2]", '{"run_id": "other"}',
                                     "\u00ff\u00fe"])
def test_a_broken_part_file_does_not_stop_the_sweep(tmp_path: Path, content: str) -> None:
    spec = load_sweep(tiny(tmp_path, 'parameter = "load.mass"\ngrid = [0.2]'))
    out = tmp_path / "out"
    first = driver.run_sweep(spec, out, executor=executors.InProcess(), progress=False,
                             report=False)
    part = next((out / "parts").glob("*.json"))
    part.write_text(content, encoding="latin-1")
    # KeyError / TypeError on every rerun before: the sweep was stuck until it was removed.
    again = driver.run_sweep(spec, out, executor=executors.InProcess(), progress=False,
                             report=False)
    assert first["runs"] == again["runs"] == again["flown"] == 1
    row = json.loads(part.read_text())
    assert row["run_id"] == part.stem and row["status"] == "ok"


def test_the_table_of_finished_runs_is_written_when_a_sweep_stops(tmp_path: Path) -> None:
    spec = load_sweep(tiny(tmp_path))

    class Dies:
        def run(self, spec, samples, on_row):
            on_row(run.fly(spec, samples[0]))
            raise RuntimeError("the cluster went away")

    out = tmp_path / "out"
    with pytest.raises(RuntimeError):
        driver.run_sweep(spec, out, executor=Dies(), progress=False, report=False)
    lines = (out / "results.csv").read_text().splitlines()
    assert len(lines) == 2 and ",ok," in lines[1]  # the header and the run that finished


def test_part_files_hold_no_infinity(tmp_path: Path) -> None:
    store = table.PartStore(tmp_path)
    store.write({"run_id": "abc", "x": float("inf"), "y": float("nan"), "z": 1.5})
    assert json.loads((tmp_path / "parts" / "abc.json").read_text()) == {
        "run_id": "abc", "x": None, "y": None, "z": 1.5}  # ValueError on inf before


@pytest.fixture(scope="module")
def flown(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("replay")
    out = folder / "out"
    driver.run_sweep(load_sweep(tiny(folder)), out, executor=executors.InProcess(),
                     progress=False, report=False)
    return out


@pytest.mark.parametrize("edit", [
    lambda d: d["axes"][0].update(args=[1e308]),
    lambda d: d["axes"][0].update(distribution="uniform", args="xy"),
    lambda d: d["axes"][0].update(kind="nonsense"),
    lambda d: d.update(samples=-3),
    lambda d: d.update(base_raw=[1, 2]),
    lambda d: d.update(axes=[{"name": 1}]),
    lambda d: d.update(seeds="per_run", fingerprint="0"),
])
def test_an_edited_sweep_json_on_replay_is_one_line(flown: Path, tmp_path: Path, edit,
                                                    capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "copy"
    out.mkdir()
    data = json.loads((flown / driver.MANIFEST).read_text())
    edit(data)
    (out / driver.MANIFEST).write_text(json.dumps(data))
    run_id = json.loads(next((flown / "parts").glob("*.json")).read_text())["run_id"]
    assert cli.main(["--quiet", "sweep", str(out), "--replay", run_id]) == 2
    err = capsys.readouterr().err
    assert err.startswith("slungload: error: ") and err.count("\n") == 1, err
    assert "sweep.json" in err


def test_an_unedited_sweep_json_replays(flown: Path) -> None:
    run_id = json.loads(next((flown / "parts").glob("*.json")).read_text())["run_id"]
    spec, plan = driver.load_output(flown)
    assert run_id in {s.run_id for s in plan} and spec.samples == 1


@pytest.mark.parametrize("address", ["notanaddress", "tcp://", "tcp://host:99999",
                                     "http://host:8786", "host:port", "a b:1", ""])
def test_a_bad_scheduler_address_is_refused_at_once(address: str) -> None:
    started = time.perf_counter()
    with pytest.raises(UserError, match="not a scheduler address") as info:
        driver.make_executor(None, address or " ")
    assert info.value.entry == "--scheduler"
    assert time.perf_counter() - started < 1  # waited 40 s, then a traceback, before


@pytest.mark.parametrize("address", ["tcp://10.0.0.5:8786", "127.0.0.1:8786",
                                     "tls://scheduler.example.org:8786", "tcp://[::1]:8786",
                                     "ws://host"])
def test_good_scheduler_addresses_pass(address: str) -> None:
    assert executors.checked_address(address) == address


def _children(pid: int) -> list[int]:
    """Every living descendant of ``pid`` (from /proc)."""
    out = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid and fields[0] != "Z":
            out += [int(entry.name), *_children(int(entry.name))]
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("how", [signal.SIGKILL, signal.SIGTERM])
def test_killing_the_main_process_ends_every_worker(tmp_path: Path, how: int) -> None:
    """The fork server, the resource tracker and the workers outlived a killed sweep."""
    path = tiny(tmp_path, 'parameter = "load.mass"\nuniform = [0.1, 0.4]', extra="samples = 8\n")
    out = tmp_path / "out"
    main = subprocess.Popen([sys.executable, "-c", "import sys; from slungload.cli import main; "
                             "sys.exit(main())", "--quiet", "sweep", str(path), "--out", str(out),
                             "--workers", "2", "--no-progress", "--no-report"],
                            start_new_session=True, stderr=subprocess.DEVNULL)
    kids: list[int] = []
    try:
        deadline = time.monotonic() + 240
        while not list(out.glob("parts/*.json")):
            assert main.poll() is None and time.monotonic() < deadline, "no run finished"
            time.sleep(0.1)
        kids = _children(main.pid)
        assert len(kids) >= 3  # the fork server, the resource tracker, the workers
        os.kill(main.pid, how)
        main.wait(30)
        deadline = time.monotonic() + 20
        while any(map(_alive, kids)) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert not [k for k in kids if _alive(k)]
    finally:
        for k in [main.pid, *kids]:
            if _alive(k):
                os.kill(k, signal.SIGKILL)
