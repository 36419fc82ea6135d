"""Work is bounded before it starts, and absurd nesting is one line, for every file kind.

Each case ran for minutes, or ended in a traceback, before it was refused up front.
"""

import pytest

from slungload import cli

DEEP = 5000  # tomllib recurses once per level: RecursionError far below this


def _run(argv, capsys):
    code = cli.main(argv)
    return code, capsys.readouterr().err


@pytest.mark.parametrize("kind", ["formation", "open-loop", "flight", "sweep", "sweep-base",
                                  "task", "params"])
@pytest.mark.parametrize("brackets", ["[]", "{}"])
def test_thousands_of_nested_brackets_are_one_line_in_every_file_kind(kind, brackets, tmp_path,
                                                                      capsys):
    opening, closing = brackets
    value = (opening + ("x = " if opening == "{" else "")) * DEEP + "1" + closing * DEEP
    deep = tmp_path / "deep.toml"
    deep.write_text(f"name = \"deep\"\nvalue = {value}\n")
    out = tmp_path / "out"
    if kind == "sweep-base":
        sweep = tmp_path / "s.sweep.toml"
        sweep.write_text('base = "deep.toml"\n[[axis]]\nname = "x"\nvalues = [1]\n')
    argv = {
        "formation": ["derive", str(deep), "--models", str(tmp_path / "models")],
        "open-loop": ["simulate", str(deep), "--out", str(out)],
        "flight": ["simulate", str(deep), "--out", str(out)],
        "sweep": ["sweep", str(deep), "--out", str(out)],
        "sweep-base": ["sweep", str(tmp_path / "s.sweep.toml"), "--out", str(out)],
        "task": ["plan", str(deep), "--out", str(out)],
        "params": ["simulate", "paper-two-quad", "--out", str(out), "--params", str(deep)],
    }[kind]
    code, err = _run(argv, capsys)
    assert code == 2, err
    assert err.count("\n") == 1 and "Traceback" not in err and "Recursion" not in err
    assert "deep.toml" in err and "nested too deeply" in err
    assert not out.exists()
