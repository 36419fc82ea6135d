"""The sweep file (``*.sweep.toml``): a base flight, fixed changes, axes, samples and a seed.

.. code-block:: toml

    name = "mass-cable-speed"        # default: the file name without .sweep.toml
    description = "..."
    base = "paper-two-quad"          # a built-in flight, or a flight / open-loop scenario file
                                     # (relative to this file)
    samples = 200                    # random draws per grid point (default 1)
    seed = 12                        # of the random draws and the runs' seeds (default 0)
    seeds = "per_run"                # "per_run" (default): each run's turbulence and sensor
                                     # noise get their own seed, from seed and the run id;
                                     # "shared": every run keeps the base file's seeds

    [set]                            # merged into the base file's tables for every run
    simulation = { duration = 10.0 }

    [[axis]]                         # one table per swept value
    parameter = "load.mass"          # a model parameter (or a list of them, set alike), or
    # path = "leader.points[2][1]"   # any value of the base file (slungload.sweep.paths), or
    # shortcut = "leader_speed"      # a named value (slungload.sweep.paths.SHORTCUTS)
    name = "mass"                    # column name (default: the target as written); never
                                     # a column of the table (run_id, status, any metric...)
    uniform = [0.1, 0.3]             # one of: grid = [v, ...] (every value), uniform = [low,
                                     # high], normal = [mean, std], lognormal = [median,
                                     # std of log], choice = [v, ...] (one drawn per sample)

Grid and choice values are finite numbers, strings, booleans, or lists and tables of them (no
TOML dates or times, no ``inf`` or ``nan``); a sweep plans at most
:data:`~slungload.sweep.columns.MAX_RUNS` runs.

Grid axes multiply (cartesian product); every grid point gets the same ``samples`` random draws
(common random numbers, so grid values compare like with like). Each random axis draws from
its own stream seeded by ``(seed, axis name)``: adding an axis or raising ``samples`` keeps the
other draws. The controller comparison (``compare``) is never flown in a sweep.

**Seeds.** With ``seeds = "per_run"`` the runs of a flight sweep are independent realisations:
run ``r`` flies its Dryden turbulence with the seed ``s_r`` (the ``seed`` column of the results,
:func:`slungload.sweep.samples.run_seed`, 32 bits from the sweep's ``seed`` and the run id) and
its sensor noise with ``s_r + 2^32`` (so the two streams never share a seed), where the file
has those tables. The run id is a hash of the swept values alone, so a run keeps its seed when
``samples`` grows and a resumed sweep skips it. An axis that sets ``wind.turbulence.seed`` or
``sensors.seed`` itself keeps its value. ``seeds = "shared"`` keeps the base file's seeds in
every run: the same gust pattern at every swept strength (common random numbers).
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from slungload.derive import validation as val
from slungload.derive.errors import UserError
from slungload.derive.validation import parse_toml
from slungload.sweep import paths
from slungload.sweep.columns import MAX_RUNS, RESERVED, count, distribution, text

TOP = {"name", "description", "base", "samples", "seed", "seeds", "set", "axis"}
SEED_MODES = ("per_run", "shared")
SENSOR_SEED_OFFSET = 2 ** 32
"""A run's sensor seed is its turbulence seed plus this (run seeds are below it)."""
SEED_PATHS = {("wind", "turbulence", "seed"): 0, ("sensors", "seed"): SENSOR_SEED_OFFSET}
"""Where a run's seed goes in a flight table, and what is added to it there."""
TARGETS = ("parameter", "path", "shortcut")
DISTRIBUTIONS = ("grid", "uniform", "normal", "lognormal", "choice")
AXIS_KEYS = {"name", *TARGETS, *DISTRIBUTIONS}


@dataclass(frozen=True)
class Axis:
    """One swept value.

    Attributes
    ----------
    name : str
        Its column in the results table.
    kind : {"parameter", "path", "shortcut"}
        What ``target`` names.
    target : str
        As written in the sweep file.
    distribution : str
        One of :data:`DISTRIBUTIONS`.
    args : tuple
        The grid or choice values, or the distribution's two numbers.
    entry : str
        ``axis[i]``, for messages.
    """

    name: str
    kind: str
    target: str
    distribution: str
    args: tuple[Any, ...]
    entry: str

    @property
    def random(self) -> bool:
        """Whether the axis is drawn per sample (not a grid)."""
        return self.distribution != "grid"

    def probe(self) -> Any:
        """A representative value (to check the axis against the base file)."""
        return self.args[0]  # the first grid or choice value, the low end, mean or median

    def apply(self, raw: dict[str, Any], value: Any, base_kind: str) -> None:
        """Put ``value`` into the scenario table ``raw`` (in place).

        Raises
        ------
        paths.PathError
            When the target does not lead to a value of ``raw``.

        """
        if self.kind == "shortcut":
            paths.SHORTCUTS[self.target][0](raw, value)
            return
        if self.kind == "parameter":
            table = "parameters" if base_kind == "flight" else "params"
            for name in self.target.split(","):
                paths.set_value(raw, (table, name), copy.deepcopy(value))
            return
        paths.set_value(raw, paths.parse(self.target), copy.deepcopy(value))


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep file.

    Attributes
    ----------
    source : str
        The sweep file (for messages).
    name, description : str
        Identification.
    base : str
        The base as written (a built-in name or a path).
    base_source : str
        The base file's path, used as the source of each run's scenario.
    base_kind : {"flight", "open_loop"}
        Closed-loop flight or open-loop scenario.
    base_raw : dict
        The base file's table with ``[set]`` merged in (and no ``compare``).
    samples, seed : int
        Random draws per grid point, and their seed.
    axes : tuple of Axis
        In file order.
    seeds : {"per_run", "shared"}
        Whether each run flies its own turbulence and sensor seeds (module docstring).
    """

    source: str
    name: str
    description: str
    base: str
    base_source: str
    base_kind: str
    base_raw: dict[str, Any]
    samples: int
    seed: int
    axes: tuple[Axis, ...]
    seeds: str = "per_run"

    @property
    def per_run_seeds(self) -> bool:
        """Whether each run gets its own seed (a flight sweep with ``seeds = "per_run"``)."""
        return self.seeds == "per_run" and self.base_kind == "flight"

    @property
    def fingerprint(self) -> str:
        """Hash of everything that decides a run's result except ``samples``."""
        blob = json.dumps({"base": self.base_raw, "kind": self.base_kind, "seed": self.seed,
                           "seeds": self.seeds,
                           "axes": [[a.name, a.kind, a.target, a.distribution, list(a.args)]
                                    for a in self.axes]}, sort_keys=True, default=str)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]

    def scenario_raw(self, values: Mapping[str, Any], seed: int | None = None
                     ) -> dict[str, Any]:
        """The base table with every axis set to ``values[axis.name]``, and the run's seed.

        ``seed`` (a run's, :attr:`per_run_seeds`) goes to the turbulence and the sensors the
        table has, unless an axis sets their seed (module docstring).
        """
        raw = copy.deepcopy(self.base_raw)
        for axis in self.axes:
            axis.apply(raw, values[axis.name], self.base_kind)
        if seed is not None:
            swept = {paths.parse(a.target) for a in self.axes if a.kind == "path"}
            for where, offset in SEED_PATHS.items():
                try:
                    table = paths.get_value(raw, where[:-1])
                except paths.PathError:
                    continue  # no turbulence, or no sensors: nothing to seed
                if isinstance(table, dict) and where not in swept:
                    table[where[-1]] = seed + offset
        return raw


def load_sweep(path: str | Path) -> SweepSpec:
    """Read and check a sweep file.

    Raises
    ------
    UserError
        Naming the file, the entry and the problem (one line).

    """
    source = str(path)
    path = Path(path)
    if not os.path.lexists(path):
        from slungload.scenarios.flight import SCENARIO_DIR

        shipped = SCENARIO_DIR / f"{source}.sweep.toml"
        if "/" in source or not os.path.isfile(shipped):
            names = sorted(p.name.removesuffix(".sweep.toml")
                           for p in SCENARIO_DIR.glob("*.sweep.toml"))
            raise UserError(f"sweep file not found (shipped sweeps: {', '.join(names)})",
                            source)
        path = shipped
    raw = val.read_toml(path, source)
    default = path.name.removesuffix(".toml").removesuffix(".sweep")
    return parse_sweep(raw, source, path.parent, default)


def parse_sweep(raw: Mapping[str, Any], source: str, folder: Path,
                default_name: str = "sweep") -> SweepSpec:
    """Check a parsed sweep table; ``folder`` resolves a relative ``base``."""
    for key in raw:
        if key not in TOP:
            raise UserError(f"unknown key; allowed keys are {', '.join(sorted(TOP))}", source,
                            key)
    name = text(raw.get("name", default_name), source, "name")
    description = text(raw.get("description", "-"), source, "description")
    if "base" not in raw:
        raise UserError("missing; name a built-in flight (paper-two-quad) or a scenario file",
                        source, "base")
    base = text(raw["base"], source, "base")
    base_path, base_table = _read_base(base, folder, source)
    kind = "flight" if any(k in base_table for k in ("leader", "guidance")) else "open_loop"
    samples = count(raw.get("samples", 1), source, "samples", 1)
    seed = count(raw.get("seed", 0), source, "seed", 0)
    seeds = raw.get("seeds", "per_run")
    if seeds not in SEED_MODES:
        raise UserError(f"expected one of {', '.join(map(repr, SEED_MODES))}, got {seeds!r}",
                        source, "seeds")
    extra = raw.get("set", {})
    if not isinstance(extra, Mapping):
        raise UserError("expected a table of changes to the base file", source, "set")
    base_raw = paths.merge(base_table, extra)
    if kind == "flight":
        base_raw.pop("compare", None)
    if description == "-":
        description = ""
    axes = _axes(raw.get("axis", []), source, kind)
    runs = math.prod(len(a.args) for a in axes if not a.random) * samples
    if runs > MAX_RUNS:
        raise UserError(f"{runs:,} runs (grid points times samples) is more than the limit "
                        f"{MAX_RUNS:,}; split the sweep", source, "samples")
    if samples > 1 and not any(a.random for a in axes):
        raise UserError(f"samples = {samples} needs a random axis (uniform, normal, lognormal "
                        "or choice); grids alone give each run once", source, "samples")
    spec = SweepSpec(source, name, description, base, str(base_path), kind, base_raw, samples,
                     seed, axes, seeds)
    _check(spec)
    return spec


def checked(spec: SweepSpec, source: str) -> None:
    """Check a sweep read back from its ``sweep.json`` as a sweep file is checked.

    Raises
    ------
    UserError
        Naming ``source`` and the entry that no sweep file could have written.
    """
    for key, value in (("name", spec.name), ("base", spec.base), ("base_source",
                                                                   spec.base_source)):
        text(value, source, key)
    count(spec.samples, source, "samples", 1)
    count(spec.seed, source, "seed", 0)
    if spec.seeds not in SEED_MODES or spec.base_kind not in ("flight", "open_loop"):
        raise UserError("unknown seeds or base_kind", source, "seeds")
    if not isinstance(spec.base_raw, dict):
        raise UserError("expected a table", source, "base_raw")
    raw = [{"name": a.name, a.kind: a.target, a.distribution: list(a.args)}
           if a.kind in TARGETS and a.distribution in DISTRIBUTIONS else {"kind": a.kind}
           for a in spec.axes]
    _axes(raw, source, spec.base_kind)


def _read_base(base: str, folder: Path, source: str) -> tuple[Path, dict[str, Any]]:
    from slungload.scenarios.flight import SCENARIO_DIR, builtin_flight_scenarios

    candidates = [folder / base, Path(base)]
    if not base.endswith(".toml"):
        candidates.append(SCENARIO_DIR / f"{base}.toml")
    found = next((p for p in candidates if os.path.isfile(p)), None)
    if found is None:
        raise UserError(f"no such scenario {base!r}; built-in flights are "
                        f"{', '.join(builtin_flight_scenarios())}, or give a file relative to "
                        "the sweep file", source, "base")
    try:
        return found, parse_toml(found.read_text(encoding="utf-8").removeprefix(val.BOM),
                                 str(found))
    except UnicodeDecodeError as exc:
        raise UserError(f"{found} is not a readable TOML file: {exc}", source, "base") from None
    except UserError as exc:
        raise UserError(f"{found} is not a readable TOML file: {exc.message}", source,
                        "base") from None


def _axes(value: Any, source: str, kind: str) -> tuple[Axis, ...]:
    if not isinstance(value, list) or not value:
        raise UserError("expected at least one [[axis]] table", source, "axis")
    out: list[Axis] = []
    for i, item in enumerate(value):
        entry = f"axis[{i}]"
        if not isinstance(item, Mapping):
            raise UserError("expected a table", source, entry)
        for key in item:
            if key not in AXIS_KEYS:
                raise UserError(f"unknown key; allowed keys are {', '.join(sorted(AXIS_KEYS))}",
                                source, f"{entry}.{key}")
        targets = [k for k in TARGETS if k in item]
        if len(targets) != 1:
            raise UserError("give exactly one of parameter, path or shortcut (what to sweep)",
                            source, entry)
        tkind = targets[0]
        where = f"{entry}.{tkind}"
        given = item[tkind]
        if tkind == "parameter" and isinstance(given, list) and given:
            # Several parameters that take the same value (both cable lengths, say).
            given = ",".join(text(v, source, f"{where}[{j}]") for j, v in enumerate(given))
        target = text(given, source, where)
        if tkind == "path":
            try:
                paths.parse(target)
            except paths.PathError as exc:
                raise UserError(str(exc), source, where) from None
        if tkind == "shortcut":
            if target not in paths.SHORTCUTS:
                raise UserError(f"unknown shortcut {target!r}; shortcuts are "
                                f"{', '.join(paths.SHORTCUTS)}", source, where)
            if kind != "flight":
                raise UserError("shortcuts apply to flight files only", source, where)
        dists = [k for k in DISTRIBUTIONS if k in item]
        if len(dists) != 1:
            raise UserError(f"give exactly one of {', '.join(DISTRIBUTIONS)} (how to sweep)",
                            source, entry)
        dist = dists[0]
        args = distribution(dist, item[dist], source, f"{entry}.{dist}")
        name = text(item.get("name", target), source, f"{entry}.name")
        if name in RESERVED or name in {a.name for a in out}:
            raise UserError(f"the column name {name!r} is taken; give the axis another name",
                            source, f"{entry}.name")
        if any(a.kind == tkind and a.target == target for a in out):
            raise UserError(f"{target!r} is swept twice", source, where)
        out.append(Axis(name, tkind, target, dist, args, entry))
    return tuple(out)


def _check(spec: SweepSpec) -> None:
    """Fly nothing, but build each axis's scenario once so a wrong target fails now."""
    from slungload.sweep.run import build_scenario

    try:
        build_scenario(spec, spec.base_raw)
    except UserError as exc:
        raise UserError(f"the base with [set] is not a valid scenario: {exc}", spec.source,
                        "set" if spec.base_raw else "base") from None
    for axis in spec.axes:
        where = f"{axis.entry}.{axis.kind}"
        raw = copy.deepcopy(spec.base_raw)
        try:
            axis.apply(raw, axis.probe(), spec.base_kind)
        except paths.PathError as exc:
            raise UserError(str(exc), spec.source, where) from None
        except (TypeError, ValueError, ArithmeticError) as exc:
            raise UserError(f"cannot apply {axis.probe()!r}: {exc}", spec.source,
                            where) from None
        try:
            build_scenario(spec, raw)
        except UserError as exc:
            raise UserError(f"the base rejects {axis.probe()!r} here: {exc}", spec.source,
                            where) from None
