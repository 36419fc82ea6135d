"""``slungload bench``: speed of derivation, evaluation and simulation, side by side with peers.

Prints the machine, then one table per part (median, min and max over repeats), the ratios of
our times over the peers' and the issue's targets as met / not met.  ``--markdown FILE`` writes
the same as Markdown.  Peers that do not import (MuJoCo, PyDy, Cython: ``pip install
slungload[bench]``) are reported as "not installed"; the rest still runs.
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from pathlib import Path

from slungload.derive.errors import UserError

PARTS = ("derive", "eval", "rk4", "closed-loop", "peers", "sweep", "main-job", "plan",
         "nmpc")
MAIN = ["two_quad", "three_quad"]
SWEEP = [f"star:{n}" for n in range(1, 9)]
QUICK_SWEEP = ["star:1", "star:2", "star:4"]
LARGE, QUICK_LARGE = "star:8", "star:4"  # the large star in the eval and rk4 parts


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register the ``bench`` sub-command."""
    p = subparsers.add_parser(
        "bench",
        help="time derivation, evaluation and simulation, next to MuJoCo and Kane/PyDy",
        description="Benchmarks: derivation + generation + C compile per topology, right-hand "
                    "side per backend, RK4 steps, closed-loop flights, the whole simulate "
                    "paper-two-quad per stage (main-job), and the same on MuJoCo and "
                    "sympy.physics.mechanics (Kane) / PyDy, and a 50-node plan per "
                    "topology (plan). A full run takes about 5 minutes on 2 cores (10 with "
                    "nothing compiled yet); the plan part alone about 20 (star:6 and "
                    "three_quad_k4 stop at the plan's 300 s limit); --quick about 1, and 3 "
                    "for the plan part.")
    p.add_argument("--parts", default=",".join(PARTS), metavar="LIST",
                   help=f"comma-separated parts to run, from {', '.join(PARTS)} (default: all)")
    p.add_argument("--repeats", metavar="N", help="repeats of every fast timing (default 5, "
                   "--quick 3); each repeat loops for about 0.1 s")
    p.add_argument("--slow-repeats", metavar="N",
                   help="repeats of derivations, compiles, Kane/PyDy generation and flights for "
                        "two_quad and three_quad, and their plan solves (default 3, --quick 1; "
                        "larger plans are solved once)")
    p.add_argument("--sweep-repeats", metavar="N",
                   help="repeats of the star:N derivation sweep (default 1)")
    p.add_argument("--quick", action="store_true",
                   help="fewer repeats; star:1,2,4 only in the sweep, star:4 instead of star:8 "
                        "in eval and rk4; Kane/PyDy and paper-three-quad skipped for three_quad; "
                        "plans of two_quad and three_quad only")
    p.add_argument("--markdown", metavar="FILE", help="also write the tables as Markdown")
    p.set_defaults(run=run)


def _count(text: str | None, default: int, option: str) -> int:
    if text is None:
        return default
    try:
        value = int(text)
    except ValueError:
        raise UserError(f"--{option}: {text!r} is not a whole number") from None
    if value < 1:
        raise UserError(f"--{option}: must be at least 1, got {value}")
    return value


def _parts(text: str) -> list[str]:
    parts = [p.strip() for p in text.split(",") if p.strip()]
    aliases = {"rhs": "eval", "closed_loop": "closed-loop", "flight": "closed-loop",
               "main_job": "main-job", "simulate": "main-job"}
    parts = [aliases.get(p, p) for p in parts]
    unknown = [p for p in parts if p not in PARTS]
    if unknown or not parts:
        raise UserError(f"--parts: unknown part(s) {', '.join(unknown) or '(none)'}; choose "
                        f"from {', '.join(PARTS)}")
    return parts


def _say(message: str) -> None:
    print(f"[bench {time.strftime('%H:%M:%S')}] {message}", file=sys.stderr, flush=True)


def _x(ours: float, theirs: float) -> str:
    """``ours/theirs = r (k x faster|slower)``."""
    r = ours / theirs
    speed = f"{1 / r:.1f}x faster" if r <= 1 else f"{r:.1f}x slower"
    return f"ours/theirs = {r:.3g} ({speed})"


def run(args: argparse.Namespace) -> int:
    """Run the selected parts and print (and optionally write) the tables."""
    from slungload.bench import core, ours
    from slungload.bench.kane_peer import kane_rows
    from slungload.bench.mujoco_peer import mujoco_rows

    parts = _parts(args.parts)
    quick = bool(args.quick)
    repeats = _count(args.repeats, 3 if quick else 5, "repeats")
    slow = _count(args.slow_repeats, 1 if quick else 3, "slow-repeats")
    sweep_repeats = _count(args.sweep_repeats, 1, "sweep-repeats")
    markdown = Path(args.markdown) if args.markdown else None
    if markdown is not None and not markdown.parent.is_dir():
        raise UserError(f"--markdown: folder {markdown.parent} does not exist")
    machine = core.machine_info()
    table = core.Table()
    started = time.perf_counter()

    derived: dict[str, dict[str, float]] = {}
    rhs: dict = {}
    rk4: dict = {}
    flights: dict[str, float] = {}
    mj: dict[str, float] = {}
    kane: dict[str, dict[str, float]] = {}
    sweep = QUICK_SWEEP if quick else SWEEP
    large = QUICK_LARGE if quick else LARGE
    peer_names = MAIN[:1] if quick else MAIN

    if "derive" in parts:
        _say(f"derive + generate + compile: {', '.join(MAIN)} x{slow}")
        derived.update(ours.derive_rows(table, MAIN, slow))
        _say(f"derive + generate + compile sweep: {', '.join(sweep)} x{sweep_repeats}")
        derived.update(ours.derive_rows(table, sweep, sweep_repeats))
    if "eval" in parts:
        _say("right-hand side per backend")
        rhs = ours.rhs_rows(table, MAIN + [large], repeats)
    if "rk4" in parts:
        _say("RK4 steps")
        rk4 = ours.rk4_rows(table, MAIN + [large], MAIN + sweep, repeats)
        _say("RK4 steps with cables of K links")
        ours.segment_rows(table, (1, 2) if quick else (1, 2, 4, 8), repeats)
    if "closed-loop" in parts:
        _say("closed-loop flights")
        flights = ours.closed_loop_rows(table, slow, ours.FLIGHTS[:1] if quick else ours.FLIGHTS)
    if "peers" in parts:
        _say(f"MuJoCo: {', '.join(MAIN)}")
        mj = mujoco_rows(table, MAIN, repeats, dt=ours.DT)
        _say(f"Kane / lambdify / PyDy: {', '.join(peer_names)} x{slow}")
        kane = kane_rows(table, peer_names, slow, repeats)
        if "rk4" not in parts:
            rk4 = ours.rk4_rows(table, [], MAIN, repeats)

    if "sweep" in parts:
        from slungload.sweep.throughput import sweep_rows

        _say("sweep throughput: paper-two-quad flights on 1 and 2 worker processes")
        sweep_rows(table, 200 if quick else 1000)

    main_job: dict[str, float] = {}
    if "main-job" in parts:
        from slungload.bench.main_job import FLIGHT, main_job_rows

        _say(f"main job: slungload simulate {FLIGHT} with figures and animation x{slow}")
        main_job = main_job_rows(table, slow)

    plans: dict = {}
    if "plan" in parts:
        from slungload.bench import plans as plan_part

        names = plan_part.QUICK if quick else plan_part.QUADS
        plans = plan_part.plan_rows(table, names, slow, () if quick else (2, 4), say=_say,
                                    large_repeats=1)

    nmpc: dict = {}
    if "nmpc" in parts:
        from slungload.bench import nmpc as nmpc_part

        nmpc = nmpc_part.nmpc_rows(table, nmpc_part.QUICK if quick else nmpc_part.CASES,
                                   say=_say)

    _ratios(table, rhs, rk4, derived, mj, kane)
    _targets(table, rk4, derived, mj, kane, flights, quick)
    _main_job_targets(table, main_job, "main-job" in parts)
    from slungload.bench.plans import plan_targets

    plan_targets(table, plans, ran="plan" in parts)
    from slungload.bench.nmpc import nmpc_targets

    nmpc_targets(table, nmpc, ran="nmpc" in parts)

    elapsed = time.perf_counter() - started
    command = "slungload bench " + " ".join(shlex.quote(a) for a in sys.argv[2:]) \
        if sys.argv[1:2] == ["bench"] else "slungload bench"
    machine["load average (1/5/15 min) at end"] = core.load_average()
    machine["bench wall time"] = f"{elapsed:.0f} s"
    lines = [f"{k}: {v}" for k, v in machine.items()]
    print("\n".join(lines) + "\n")
    print(table.to_text())
    if markdown is not None:
        core.write_text_atomic(markdown, table.to_markdown(machine, command.strip()))
        _say(f"wrote {markdown}")
    return 0


def _ratios(table, rhs, rk4, derived, mj, kane) -> None:
    for name in MAIN:
        if (name, "c-loop") in rk4 and name in mj:
            table.add("ratios", f"{name} RK4 step: our C vs MuJoCo mj_step",
                      note=_x(rk4[name, "c-loop"], mj[name]) + ", both looping in C")
        k = kane.get(name, {})
        if "total" in derived.get(name, {}) and "total" in k:
            table.add("ratios", f"{name} derive+generate+compile: ours vs Kane+PyDy Cython",
                      note=_x(derived[name]["total"], k["total"]))
        if name in derived and "derive" in k:
            table.add("ratios", f"{name} derive+generate: ours vs Kane derive+lambdify",
                      note=_x(derived[name]["derive"], k["derive"] + k["lambdify"]))
        if (name, "numpy") in rhs and "lambdify_rhs" in k:
            table.add("ratios", f"{name} rhs per call: our numpy vs Kane lambdified",
                      note=_x(rhs[name, "numpy"], k["lambdify_rhs"]))
        if (name, "c") in rhs and "pydy_rhs" in k:
            table.add("ratios", f"{name} rhs per call: our C (ctypes) vs PyDy Cython",
                      note=_x(rhs[name, "c"], k["pydy_rhs"]))
        if (name, "c-loop") in rk4 and "pydy_rhs" in k:
            table.add("ratios", f"{name} rhs: our C inside the RK4 loop vs PyDy Cython per call",
                      note=_x(rk4[name, "c-loop"] / 4, k["pydy_rhs"]))
    if ("star2", "c-loop") in rk4 and ("star8", "c-loop") in rk4:
        base = rk4["star2", "c-loop"]
        growth = ", ".join(f"star:{n} {rk4[f'star{n}', 'c-loop'] / base:.2f}"
                           for n in range(1, 9) if (f"star{n}", "c-loop") in rk4)
        table.add("ratios", "RK4 step in C relative to star:2", note=growth)
    if "compile" in derived.get("star2", {}) and "compile" in derived.get("star8", {}):
        base = derived["star2"]
        table.add("ratios", "star:8 over star:2: derive+generate / compile / ops",
                  note=f"{derived['star8']['derive'] / base['derive']:.2f} / "
                       f"{derived['star8']['compile'] / base['compile']:.2f} / "
                       f"{derived['star8']['ops'] / base['ops']:.2f}")


def _verdict(ok: bool, text: str) -> str:
    return ("met: " if ok else "NOT met: ") + text


def _targets(table, rk4, derived, mj, kane, flights, quick) -> None:
    skipped = "not measured in this run" + (" (--quick)" if quick else "")
    for name in MAIN:
        case = f"{name}: C RK4 step >= 5x faster than MuJoCo"
        if (name, "c-loop") in rk4 and name in mj:
            f = mj[name] / rk4[name, "c-loop"]
            table.add("targets", case, note=_verdict(f >= 5, f"{f:.2f}x"))
        else:
            table.add("targets", case, note=skipped)
    case = "RK4 step linear in N: star:8 <= 5x star:2"
    if ("star2", "c-loop") in rk4 and ("star8", "c-loop") in rk4:
        f = rk4["star8", "c-loop"] / rk4["star2", "c-loop"]
        table.add("targets", case, note=_verdict(f <= 5, f"{f:.2f}x"))
    else:
        table.add("targets", case, note=skipped)
    for name in MAIN:
        case = f"{name}: derive+generate+compile <= 0.5 x Kane+PyDy Cython"
        if "total" in derived.get(name, {}) and "total" in kane.get(name, {}):
            r = derived[name]["total"] / kane[name]["total"]
            table.add("targets", case, note=_verdict(r <= 0.5, f"{r:.2f}x ("
                      f"{derived[name]['total']:.2f} s vs {kane[name]['total']:.2f} s)"))
        else:
            table.add("targets", case, note=skipped)
    for name, limit in (("three_quad", 10.0), ("star8", 60.0)):
        case = f"{name}: derive+generate+compile < {limit:g} s"
        if "total" in derived.get(name, {}):
            t = derived[name]["total"]
            table.add("targets", case, note=_verdict(t < limit, f"{t:.2f} s"))
        else:
            table.add("targets", case, note=skipped)
    case = "paper-two-quad closed loop >= 500x real time (c)"
    if "paper-two-quad" in flights:
        f = flights["paper-two-quad"]
        whole = flights.get("paper-two-quad end-to-end")
        extra = f" (whole run_flight call incl. setup and output files: {whole:.0f}x)" \
            if whole else ""
        table.add("targets", case, note=_verdict(f >= 500, f"{f:.0f}x for the flight loop"
                                                 + extra))
    else:
        table.add("targets", case, note=skipped + " or run_flight unavailable")


def _main_job_targets(table, main_job: dict[str, float], ran: bool) -> None:
    case = "simulate paper-two-quad (figures + animation) < 10 s warm"
    if "total" in main_job:
        t = main_job["total"]
        table.add("targets", case, note=_verdict(t < 10.0, f"{t:.2f} s"))
    else:
        table.add("targets", case, note="not measured in this run" if not ran else "failed")
    case = "animation <= 4 s warm"
    if "animation" in main_job:
        t = main_job["animation"]
        table.add("targets", case, note=_verdict(t <= 4.0, f"{t:.2f} s"))
