"""``slungload derive``: regenerate topologies, or check that ``generated/`` is up to date."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from slungload.files import check_folder


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register the ``derive`` sub-command."""
    p = sub.add_parser("derive", help="derive a formation's equations and generate its code",
                       description="Derive the Newton-Euler model of a formation and write its "
                       "folder (Python, C, equations document, lock file): shipped topologies "
                       "to the shipped generated/, formation files to your models folder.")
    p.add_argument("targets", nargs="*", metavar="FILE_OR_NAME",
                   help="formation file, shipped name (two_quad, three_quad) or star:N")
    p.add_argument("--all", action="store_true", help="every shipped topology")
    p.add_argument("--check", action="store_true",
                   help="regenerate in memory and fail with a diff if generated/ is stale")
    p.add_argument("--out", type=Path, default=None,
                   help="write every target to this folder instead")
    p.add_argument("--models", type=Path, default=None,
                   help="models folder for formation files (default $SLUNGLOAD_MODELS, else "
                   "the user data folder)")
    p.add_argument("--segments", type=int, default=None, metavar="K",
                   help="split every cable into K links (writes <name>_k<K>)")
    p.add_argument("--force", action="store_true",
                   help="write a formation file even if its name is a shipped topology's or "
                   "its folder holds a model from another file")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Derive or check the requested targets."""
    from slungload.derive import regen
    from slungload.derive.errors import UserError

    targets = regen.all_targets() if args.all or (args.check and not args.targets) else args.targets
    if not targets:
        raise UserError("name a formation (file, two_quad, three_quad, star:N) or use --all")
    segments = getattr(args, "segments", None)
    if segments is not None and (args.check or args.all):
        raise UserError("--segments applies to named targets, not to --all or --check")
    for option, folder in (("--out", args.out), ("--models", args.models)):
        if folder is not None:  # written into (read, with --check): checked before deriving
            check_folder(folder, option)
    if args.check:
        from slungload.feedback import stage

        stage(f"checking {len(targets)} topologies (each is derived again in memory)")
        problems = regen.check_targets(targets, args.out, args.models, progress=stage)
        skipped = [] if args.targets else regen.user_models(args.models)
        if skipped:
            print(f"not checked: your models {', '.join(skipped)} (derive them from their files "
                  "to refresh)", file=sys.stderr)
        if problems:
            print("\n\n".join(problems), file=sys.stderr)
            print(f"\ngenerated/ is stale. To fix run: {regen.fix_command(targets)}",
                  file=sys.stderr)
            return 1
        print(f"generated/ is up to date for {len(targets)} topologies")
        return 0
    regen.derive_targets(targets, args.out, models=args.models, force=args.force,
                         segments=segments)
    return 0
