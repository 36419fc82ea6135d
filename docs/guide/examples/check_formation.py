"""Step 1: read and check a formation file, and see what a mistake in one looks like.

Usage: python docs/guide/examples/check_formation.py [OUT_DIR]

Prints the bodies, joints and spec hash of short_pair.toml, then writes a copy with a
negative cable length to OUT_DIR (default out/guide/formation) and prints the one-line error
it gets. Nothing is derived yet.
"""

import json
import sys
from pathlib import Path

from slungload.derive.errors import UserError
from slungload.derive.spec import load_formation

HERE = Path(__file__).resolve().parent
FILE = HERE / "short_pair.toml"


def main(out: Path) -> dict:
    """Check short_pair.toml and a broken copy; return what was found."""
    formation = load_formation(FILE)
    print(f"{formation.name}: {formation.description}")
    for body in formation.bodies:
        print(f"  {body.kind:9} {body.name:7} {body.mass:g} kg")
    for joint in formation.joints:
        print(f"  joint {joint.a_body}.{joint.a_point} -- {joint.b_body}.{joint.b_point}")
    print(f"  spec hash {formation.spec_hash()}")

    out.mkdir(parents=True, exist_ok=True)
    broken = out / "broken_pair.toml"
    broken.write_text(FILE.read_text().replace("length = 0.5", "length = -0.5", 1))
    try:
        load_formation(broken)
    except UserError as exc:
        error = str(exc)
    else:
        raise SystemExit("the broken file was accepted")
    print(f"a broken copy: {error}")
    facts = {"name": formation.name, "bodies": len(formation.bodies),
             "quadrotors": list(formation.quadrotors), "error": error}
    (out / "formation.json").write_text(json.dumps(facts, indent=1))
    return facts


if __name__ == "__main__":
    main(Path(sys.argv[1] if len(sys.argv) > 1 else "out/guide/formation"))
