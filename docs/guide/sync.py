"""Copy every example script into the guide page that shows it.

Usage: python docs/guide/sync.py [--check]

A page shows a script as a fenced block right after a line ``<!-- include: examples/NAME -->``;
this rewrites those blocks from the files. ``--check`` changes nothing and exits 1 when a page
is out of date (tests/test_guide.py runs the same check).
"""

import re
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
# The block's body is optional (a new page can leave it empty) and never holds a ``` line.
BLOCK = re.compile(r"(<!-- include: (?P<path>[\w./-]+) -->\n)```(?P<lang>\w*)\n"
                   r"(?:(?:(?!```).*\n)*?)```\n")


def synced(page: Path) -> str:
    """The page's text with every included block equal to its file."""
    def fill(match: re.Match) -> str:
        body = (HERE / match["path"]).read_text().rstrip("\n")
        return f"{match[1]}```{match['lang']}\n{body}\n```\n"

    return BLOCK.sub(fill, page.read_text())


def stale_pages() -> list[Path]:
    """Pages whose included blocks differ from their files."""
    return [p for p in sorted(HERE.glob("*.md")) if synced(p) != p.read_text()]


if __name__ == "__main__":
    stale = stale_pages()
    if "--check" in sys.argv:
        print("\n".join(f"stale: {p}" for p in stale) or "every page is up to date")
        sys.exit(1 if stale else 0)
    for page in stale:
        page.write_text(synced(page))
        print(f"updated {page}")
