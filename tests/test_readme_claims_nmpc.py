"""README "Real-time NMPC": the comparison tables recomputed from fresh flights.

Slow: the two shipped NMPC flights (30 s each, in the Python loop) and their LQT flights. Every
cell but the solve time is compared at the precision printed; the solve time is a property of
the machine and its load (the README names both), so only its shape is checked here: three
numbers, median <= p99 <= max, and none for the LQT.
"""

from __future__ import annotations

import pytest
from readme_claims import agree, printed, section, table_rows

from slungload.flight.simulate import simulate
from slungload.nmpc.compare import ROWS, table
from slungload.scenarios.flight import load_scenario

FLIGHTS = {"harsh-step-three-quad": ("harsh-step-three-quad (three_quad", "paper-two-quad ("),
           "paper-two-quad": ("paper-two-quad (two_quad", "**Solve time")}


@pytest.mark.slow
@pytest.mark.parametrize("base", list(FLIGHTS))
def test_nmpc_beside_lqt_table(base):
    lqt = simulate(load_scenario(base)).summary
    nmpc = simulate(load_scenario(f"{base}-nmpc"), loop="python").summary
    fresh = table_rows(table([lqt, nmpc]), 3)
    readme = table_rows(section(*FLIGHTS[base]), 3)
    assert readme["metric"] == ["LQT", "NMPC"]
    for row in ROWS:
        assert row in readme, f"README's {base} table has no row {row!r}"
        if row.startswith("solve time"):
            assert readme[row][0] == "-"
            median, p99, worst = (v for v, _ in printed(readme[row][1]))
            assert median <= p99 <= worst
            continue
        for want, got in zip(readme[row], fresh[row], strict=True):
            agree(want, [v for v, _ in printed(got)], f"{base}: {row}")
