"""The sweep report: ``report.md`` with figures of every metric, the failures and worst runs.

Figures (in ``figures/``): ``histograms.png`` (one panel per metric), ``trends.png`` (each
metric against each numeric swept value, with the median in ten quantile bins as the trend),
``failures.png`` (the failure map: every run's outcome, failed or its validity ``valid``,
``compression`` or ``lost``, against each numeric swept value, and over the first two). The
Markdown has the counts (solver status and validity), per-metric quantiles, Spearman rank
correlations (the trend as a number), where the formation errors first exceed the paper's
bounds (flights with ``paper = "V.A"``), the failures by reason and the worst runs with the
command that replays them.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from slungload.derive.escape import figure_text, md_code, md_text
from slungload.sweep import run
from slungload.sweep.spec import SweepSpec
from slungload.sweep.table import write_atomic

SKIP = {"diverged", "diverged_at_s"}
"""Metrics that are not plotted as distributions (a flag, and a time only failed runs have)."""
ERRORS = ("formation_error_x_m", "formation_error_y_m", "formation_error_z_m")


def _numeric(rows: Sequence[dict[str, Any]], name: str) -> np.ndarray | None:
    values = [r[name] for r in rows]
    if not values or not all(isinstance(v, int | float) and not isinstance(v, bool)
                             for v in values):
        return None
    return np.array(values, dtype=float)


def _fmt(v: float) -> str:
    return "-" if not math.isfinite(v) else f"{v:.4g}"


def write_report(out_dir: Path, spec: SweepSpec, rows: Sequence[dict[str, Any]]) -> Path:
    """Write ``report.md`` and ``figures/*.png`` for the assembled ``rows``; return its path."""
    out_dir = Path(out_dir)
    ok = [r for r in rows if r["status"] == "ok"]
    metrics = [m for m in run.metric_names(spec) if m not in SKIP
               and (a := _numeric(ok, m)) is not None and np.isfinite(a).any()]
    axes = [a.name for a in spec.axes if _numeric(rows, a.name) is not None]
    figures = _figures(out_dir / "figures", rows, ok, metrics, axes) if rows else []
    lines = [f"# Sweep {md_text(spec.name)}", ""]  # the user's strings: text, never markup
    if spec.description:
        lines += [md_text(spec.description), ""]
    failed = [r for r in rows if r["status"] != "ok"]
    diverged = sum(bool(r.get("diverged")) for r in rows)
    wall = sum(r["wall_s"] or 0.0 for r in rows)
    seeds = (" (each run its own turbulence and sensor seed: the `seed` column)"
             if spec.per_run_seeds else "")
    lines += [f"Base: {md_code(spec.base)} ({spec.base_kind.replace('_', '-')}), seed {spec.seed}"
              f"{seeds}, {spec.samples} draw(s) per grid point. {len(rows)} runs: {len(ok)} ok, "
              f"{len(failed)} failed ({diverged} diverged). Flight time summed over runs: "
              f"{wall:.1f} s. Table: `results.parquet`, `results.csv`.", ""]
    lines += _validity_counts(rows)
    lines += ["",
              "| axis | target | distribution |", "| --- | --- | --- |"]
    lines += [f"| {md_text(a.name)} | {a.kind} {md_code(a.target, cell=True)} | "
              f"{a.distribution} {md_text(str(list(a.args)))} |" for a in spec.axes]
    lines += ["", "## Metrics (ok runs)", "", "| metric | min | median | p95 | max |",
              "| --- | --- | --- | --- | --- |"]
    for m in metrics:
        v = _numeric(ok, m)
        v = v[np.isfinite(v)]
        q = np.quantile(v, [0, 0.5, 0.95, 1])
        lines.append(f"| {m} | " + " | ".join(_fmt(x) for x in q) + " |")
    if metrics and axes:
        lines += ["", "## Trends", "", "Spearman rank correlation of each metric with each "
                  "swept value (ok runs; +1: grows with it, 0: no monotone trend).", "",
                  "| metric | " + " | ".join(map(md_text, axes)) + " |",
                  "|---" * (len(axes) + 1) + "|"]
        for m in metrics:
            lines.append(f"| {m} | " + " | ".join(_fmt(_spearman(ok, a, m)) for a in axes)
                         + " |")
    lines += _bounds(spec, ok, axes)
    lines += ["", "## Failures", ""]
    if failed:
        lines += ["| reason | runs |", "| --- | --- |"]
        for reason, n in Counter(r["reason"].split(":")[0] + ": "
                                 + r["reason"].split(":", 1)[-1][:80].strip()
                                 for r in failed).most_common():
            lines.append(f"| {md_text(reason)} | {n} |")
    else:
        lines.append("None.")
    lines += _worst(rows, spec, out_dir)
    if figures:
        lines += ["", "## Figures", ""] + [f"![{f}](figures/{f})" for f in figures]
    path = out_dir / "report.md"
    write_atomic(path, ("\n".join(lines) + "\n").encode())
    return path


OUTCOMES = ("valid", "compression", "lost", "failed")
"""A run's outcome on the failure map: its validity when it finished, else ``failed``."""
_STYLE = {"valid": ("o", "C2"), "compression": ("s", "C1"), "lost": ("^", "C4"),
          "failed": ("x", "C3")}


def outcome(row: dict[str, Any]) -> str:
    """``failed``, or the validity of a finished run (``valid`` when it has none: open loop)."""
    if row["status"] != "ok":
        return "failed"
    return row.get("validity") or "valid"


def _validity_counts(rows: Sequence[dict[str, Any]]) -> list[str]:
    """Counts of each validity status among the finished flights (none for open loop)."""
    done = [r for r in rows if r["status"] == "ok" and r.get("validity")]
    if not done:
        return []
    n = Counter(r["validity"] for r in done)
    return ["Validity of the finished flights (`validity` column; valid: no cable pushed and "
            "the formation held; compression: a rigid cable pushed; lost: a cable past 90 deg "
            "from the vertical, the load upside down, or rotors saturated for more than half "
            "the flight):", "", "| validity | runs | share |", "| --- | --- | --- |"] + [
        f"| {s} | {n[s]} | {100 * n[s] / len(done):.1f} % |"
        for s in ("valid", "compression", "lost")]


def _spearman(rows: Sequence[dict[str, Any]], axis: str, metric: str) -> float:
    from scipy.stats import spearmanr

    x, y = _numeric(rows, axis), _numeric(rows, metric)
    if x is None or y is None:
        return math.nan
    keep = np.isfinite(x) & np.isfinite(y)
    if keep.sum() < 3 or np.ptp(x[keep]) == 0 or np.ptp(y[keep]) == 0:
        return math.nan
    return float(spearmanr(x[keep], y[keep]).statistic)


def _bounds(spec: SweepSpec, ok: Sequence[dict[str, Any]], axes: list[str]) -> list[str]:
    """Where the formation errors first exceed the paper's section V.A bounds."""
    from slungload.report.markdown import PAPER

    if spec.base_kind != "flight" or spec.base_raw.get("paper") != "V.A" or not ok:
        return []
    bounds = PAPER["V.A"]["bounds_m"]
    over = np.zeros(len(ok), dtype=bool)
    for ax in "xyz":
        over |= _numeric(ok, f"formation_error_{ax}_m") >= bounds[ax]
    text = ", ".join(f"|d{k}| < {v:g} m" for k, v in bounds.items())
    each = ", ".join(f"{int((_numeric(ok, f'formation_error_{ax}_m') >= b).sum())} over the "
                     f"{ax} bound" for ax, b in bounds.items())
    lines = ["", "## Against the paper's bounds", "",
             f"Section V.A bounds: {text}. {int(over.sum())} of {len(ok)} ok runs exceed at "
             f"least one ({each}). Per swept value, where the runs over the bounds begin and "
             "how far the runs within them reach (an overlap means the other values matter "
             "too):"]
    for a in axes:
        x = _numeric(ok, a)
        low = _fmt(float(x[over].min())) if over.any() else "-"
        high = _fmt(float(x[~over].max())) if (~over).any() else "-"
        lines.append(f"- {md_text(a)}: runs over the bounds from {low}; runs within them up to "
                     f"{high}.")
    return lines


def _score(r: dict[str, Any]) -> float:
    values = [r.get(k) for k in (ERRORS if "formation_error_x_m" in r else
                                 ("max_joint_residual_m",))]
    finite = [v for v in values if isinstance(v, float) and math.isfinite(v)]
    return max(finite) if finite else math.inf


def _worst(rows: Sequence[dict[str, Any]], spec: SweepSpec, out_dir: Path) -> list[str]:
    ranked = sorted(rows, key=lambda r: (r["status"] == "ok", -_score(r)))[:10]
    axes = [a.name for a in spec.axes]
    key = ERRORS if spec.base_kind == "flight" else ("max_joint_residual_m",)
    lines = ["", "## Worst runs", "", "Failed runs first, then the largest formation error "
             f"(replay one: {md_code(f'slungload sweep {out_dir} --replay RUN_ID')}).", "",
             "| run_id | " + " | ".join([*map(md_text, axes), *key]) + " | status | validity |",
             "|---" * (len(axes) + len(key) + 3) + "|"]
    for r in ranked:
        cells = [md_text(str(r[a])) if not isinstance(r[a], float) else _fmt(r[a]) for a in axes]
        cells += [_fmt(r[k]) if isinstance(r[k], float) else "-" for k in key]
        lines.append(f"| `{r['run_id']}` | " + " | ".join(cells)
                     + f" | {r['status']} | {r.get('validity') or '-'} |")
    return lines


def _figures(folder: Path, rows: Sequence[dict[str, Any]], ok: Sequence[dict[str, Any]],
             metrics: list[str], axes: list[str]) -> list[str]:
    from matplotlib.figure import Figure

    def subplots(nrow: int, ncol: int, size: tuple[float, float]) -> tuple[Any, np.ndarray]:
        fig = Figure(figsize=size)
        return fig, np.atleast_2d(fig.subplots(nrow, ncol, squeeze=False))

    folder.mkdir(parents=True, exist_ok=True)
    written = []
    if metrics:
        cols = 3
        nrow = math.ceil(len(metrics) / cols)
        fig, axs = subplots(nrow, cols, (10, 2.6 * nrow))
        for ax, m in zip(axs.flat, metrics, strict=False):
            v = _numeric(ok, m)
            ax.hist(v[np.isfinite(v)], bins=min(30, max(5, len(v) // 5)), color="C0")
            ax.set_title(m, fontsize=9)
        for ax in list(axs.flat)[len(metrics):]:
            ax.axis("off")
        fig.tight_layout()
        _save(fig, folder / "histograms.png")
        written.append("histograms.png")
    if metrics and axes:
        fig, axs = subplots(len(metrics), len(axes), (3.3 * len(axes) + 1, 2.3 * len(metrics)))
        for i, m in enumerate(metrics):
            y = _numeric(ok, m)
            for j, a in enumerate(axes):
                x = _numeric(ok, a)
                ax = axs[i, j]
                ax.plot(x, y, ".", ms=3, alpha=0.6, color="C0")
                tx, ty = _trend(x, y)
                ax.plot(tx, ty, "-", color="C3", lw=1.5)
                if i == len(metrics) - 1:
                    ax.set_xlabel(figure_text(a))
                if j == 0:
                    ax.set_ylabel(m, fontsize=8)
        fig.tight_layout()
        _save(fig, folder / "trends.png")
        written.append("trends.png")
    if axes:
        _save(_failure_map(rows, axes, subplots), folder / "failures.png")
        written.append("failures.png")
    return written


def _failure_map(rows: Sequence[dict[str, Any]], axes: list[str], subplots: Any) -> Any:
    """Each run's outcome against every swept value, then over the first two of them."""
    kinds = np.array([outcome(r) for r in rows])
    level = {k: i for i, k in enumerate(OUTCOMES)}
    y = np.array([level[k] for k in kinds], dtype=float)
    # A deterministic jitter, so that runs with the same value and outcome do not hide.
    y += (np.arange(len(rows)) * 0.618034 % 1.0 - 0.5) * 0.35
    panels = len(axes) + (len(axes) > 1)
    fig, axs = subplots(1, panels, (3.6 * panels + 0.5, 3.6))
    for j, a in enumerate(axes):
        ax, x = axs[0, j], _numeric(rows, a)
        for k in OUTCOMES:
            sel = kinds == k
            marker, color = _STYLE[k]
            ax.plot(x[sel], y[sel], marker, ms=4, color=color, ls="none",
                    label=f"{k} ({int(sel.sum())})")
        ax.set_yticks(range(len(OUTCOMES)), OUTCOMES)
        ax.set_xlabel(figure_text(a))
        ax.set_title(figure_text(f"outcome against {a}"), fontsize=9)
    if len(axes) > 1:
        ax = axs[0, -1]
        x, z = _numeric(rows, axes[0]), _numeric(rows, axes[1])
        for k in OUTCOMES:
            sel = kinds == k
            marker, color = _STYLE[k]
            ax.plot(x[sel], z[sel], marker, ms=4, color=color, ls="none",
                    label=f"{k} ({int(sel.sum())})")
        ax.set_xlabel(figure_text(axes[0]))
        ax.set_ylabel(figure_text(axes[1]))
        ax.set_title("failure map", fontsize=9)
    axs[0, -1].legend(fontsize=7)
    fig.tight_layout()
    return fig


def _trend(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Median of ``y`` in (up to) ten quantile bins of ``x``: a trend that assumes no shape."""
    keep = np.isfinite(x) & np.isfinite(y)
    x, y = x[keep], y[keep]
    if len(np.unique(x)) <= 10:
        ux = np.unique(x)
        return ux, np.array([np.median(y[x == u]) for u in ux])
    edges = np.unique(np.quantile(x, np.linspace(0, 1, 11)))
    idx = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, len(edges) - 2)
    cx = [np.median(x[idx == k]) for k in range(len(edges) - 1) if (idx == k).any()]
    cy = [np.median(y[idx == k]) for k in range(len(edges) - 1) if (idx == k).any()]
    return np.array(cx), np.array(cy)


def _save(fig: Any, path: Path) -> None:
    """Draw on an Agg canvas (no pyplot state), to a temporary file, then rename."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig)
    tmp = path.with_name(f".{path.name}.tmp.png")
    fig.savefig(tmp, dpi=80)
    tmp.replace(path)
