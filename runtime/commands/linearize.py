"""``slungload linearize``: A, B, C, D of a formation around a trim, written to a file."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from slungload.derive.errors import UserError

BACKENDS = ("c", "casadi", "numpy")


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register the ``linearize`` sub-command."""
    p = subparsers.add_parser(
        "linearize",
        help="linearize a formation around hover or steady flight and export A, B, C, D",
        description="Solve for a trim of the whole formation (quadrotors, cables, load) and "
        "write its linearization in minimal coordinates (attitude errors as rotation vectors) "
        "with state, input and output names.",
    )
    p.add_argument("topology", metavar="TOPOLOGY",
                   help="generated model (two_quad, three_quad, starN or star:N) or a "
                   "formation file")
    p.add_argument("--trim", default="hover", metavar="hover|level:VX[,VY,VZ]",
                   help="hover, or steady flight at a world NED velocity in m/s "
                   "(default hover)")
    p.add_argument("--heading", default="0", metavar="DEG",
                   help="yaw every body is trimmed at, degrees (default 0)")
    p.add_argument("--outputs", default=None, metavar="NAME,...",
                   help="output names (default: the full minimal state); e.g. quad1.x,load.psi")
    p.add_argument("--format", choices=("npz", "mat", "json"), default=None,
                   help="file format (default: from the --out suffix)")
    p.add_argument("--out", required=True, type=Path, metavar="FILE", help="file to write")
    p.add_argument("--backend", choices=BACKENDS, default="c",
                   help="model backend for the Jacobians (default c)")
    add_override_arguments(p)
    p.set_defaults(run=run)


def add_override_arguments(p: argparse.ArgumentParser) -> None:
    """``--set KEY=VALUE`` (repeatable) and ``--params FILE`` (also used by ``simulate``)."""
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", dest="set",
                   help="override a model parameter, e.g. load.mass=0.3 or cable1.length=1.5 "
                   "(repeatable; keys are the model's parameter names: g, <body>.mass, "
                   "<body>.Ixx..Iyz, <cable>.length, <quad>.kx..kz, <body>.<point>.x..z)")
    p.add_argument("--params", type=Path, default=None, metavar="FILE.toml",
                   help="a TOML table of parameter overrides with the same keys "
                   "(\"load.mass\" = 0.3); --set wins over it")


def run(args: argparse.Namespace) -> int:
    """Trim, linearize and write the file; print the trim and the modes in words."""
    from slungload.files import check_output_file
    from slungload.linearize import FORMATS, linearize, save
    from slungload.model.core import load_model
    from slungload.overrides import check, from_args
    from slungload.scenarios.open_loop import resolve_topology
    from slungload.trim import parse_trim, solve_trim

    velocity = parse_trim(args.trim)
    overrides = from_args(args.set, args.params)
    try:
        heading = math.radians(float(args.heading))
    except ValueError:
        raise UserError(f"--heading: {args.heading!r} is not a number") from None
    if not math.isfinite(heading):
        raise UserError(f"--heading: {args.heading!r} is not a finite number")
    fmt = args.format or args.out.suffix.lstrip(".").lower()
    if fmt not in FORMATS:
        raise UserError(f"--out {args.out}: cannot tell the format from the suffix; give "
                        f"--format ({', '.join(FORMATS)})")
    check_output_file(args.out)  # before the trim: a bad --out fails at once
    # A formation file is matched by its spec hash (derived if needed), never by its name.
    name, root = resolve_topology(args.topology, args.topology)
    model = load_model(name, args.backend, root)
    params = check(model, overrides)
    trim = solve_trim(model, velocity, params, heading=heading)
    outputs = None
    if args.outputs is not None:
        outputs = [s.strip() for s in args.outputs.split(",") if s.strip()]
        if not outputs:
            raise UserError("--outputs: give at least one output name")
    lin = linearize(model, trim, outputs=outputs, overrides=overrides.values)
    path = save(lin, args.out, fmt)
    L = model.layout
    thrust = sum(trim.u[L.input_index(f"{q}.thrust")] for q in L.quadrotors)
    changed = ", ".join(f"{k}={v:g}" for k, v in overrides.values.items())
    print(f"{L.name}: {trim.kind} trim at {[float(v) for v in trim.velocity]} m/s "
          f"(residual {trim.residual:.2g}, total thrust {thrust:.4g} N"
          + (f"; parameters {changed}" if changed else "") + f"); A {lin.A.shape[0]}x"
          f"{lin.A.shape[1]}, B {lin.B.shape[0]}x{lin.B.shape[1]}, C {lin.C.shape[0]}x"
          f"{lin.C.shape[1]}")
    for line in lin.describe():
        print(line)
    print(f"wrote {path}")
    return 0
