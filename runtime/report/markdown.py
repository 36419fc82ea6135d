"""``report.md`` of a flight: the scenario, the figures and our numbers beside the paper's.

The paper (section V) reports bounds and qualitative statements, not tables; they are quoted
here as :data:`PAPER` and put next to the measured values. Only scenarios with
``paper = "V.A"`` or ``"V.B"`` get the comparison table. Scenarios with a ``compare`` list get
a controller comparison section (:func:`controller_comparison`).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from slungload.derive.escape import md_code, md_text
from slungload.files import write_text
from slungload.report import validity
from slungload.report.definitions import definitions
from slungload.report.validity import number as _fmt

if TYPE_CHECKING:
    from slungload.flight import FlightResult

# The paper's reported results (section V and docs/paper-notes.md), as printed.
PAPER = {
    "V.A": {
        "title": "two quadrotors, follower at (0, 1, 0) from the leader",
        "bounds_m": {"x": 0.5, "y": 0.05, "z": 0.02},
        "load": "swings, rocks and yaws, most at the start (the sudden jerk); no numbers given",
        "saturation": "none",
    },
    "V.B": {
        "title": "three quadrotors, followers at (-0.5, -0.5, 0) and (-0.5, 0.5, 0)",
        "errors": {"x": "small along-track error, quickly recovered",
                   "y": "small", "z": "small"},
        "load": {"swing": "jumps to about 80 deg during the climb, returns to zero",
                 "rock": "almost zero", "heading": "almost zero"},
        "saturation": "none",
    },
}


def describe_profile(rows: list[list[float]]) -> list[str]:
    """Plain-language segments of a leader profile (knot rows ``[t, vx, vy, vz, psi_deg]``)."""
    names = ("vx", "vy", "vz", "psi")
    units = ("m/s", "m/s", "m/s", "deg")
    lines = []
    for a, b in zip(rows[:-1], rows[1:], strict=True):
        changes = [f"{n} {_fmt(a[i + 1], 2)} -> {_fmt(b[i + 1], 2)} {u}"
                   for i, (n, u) in enumerate(zip(names, units, strict=True))
                   if b[i + 1] != a[i + 1]]
        if not changes:
            continue
        when = (f"t = {a[0]:g} s: step" if b[0] == a[0]
                else f"t = {a[0]:g}-{b[0]:g} s: ramp")
        lines.append(f"{when} {', '.join(changes)}")
    return lines


def _scenario_table(result: FlightResult) -> list[str]:
    s, S = result.scenario, result.summary
    gain = s.guidance.gain
    diag = np.allclose(gain, np.diag(np.diag(gain)))
    gtxt = (f"diag({', '.join(_fmt(v, 2) for v in np.diag(gain))}) 1/s" if diag
            else f"{np.round(gain, 3).tolist()}")
    rows = [
        ("topology", f"{md_code(s.topology, cell=True)} (leader `{result.leader}`"
         + (f", follower{'s' if len(result.followers) > 1 else ''} "
            f"{', '.join(f'`{f}`' for f in result.followers)})" if result.followers else ")")),
        ("controller", f"{s.controller.upper()}"
         + (" per quadrotor + Lyapunov guidance (eq. 28-32)" if s.controller == "lqt" else "")),
        ("duration", f"{s.duration:g} s"),
        ("control rate", f"{s.control_rate:g} Hz, zero-order hold"),
        ("plant", f"RK4, step {s.plant_dt:g} s ({s.substeps} per control period), "
                  f"{S['backend']} backend"),
        ("output rate", f"{s.output_rate:g} Hz"),
        ("guidance gain Q^-1 R", gtxt),
        ("rotor limits", f"{s.rotors.min_rpm:g}-{s.rotors.max_rpm:.0f} rpm"),
        ("initial state", f"level hover, cables vertical, load at {list(s.load_position)} m "
                          "(NED)"),
    ]
    for f in result.followers:
        rows.append((f"offset of {f}", f"{np.round(result.offsets[f], 4).tolist()} m "
                     "(NED, from the leader)"))
    for q in result.quads:
        rows.append((f"trim thrust {q.name}", f"{q.trim:.4f} N "
                     f"({S['rotors'][q.name]['hover_rpm']:.0f} rpm per rotor)"))
    out = ["| setting | value |", "|---|---|"]
    out += [f"| {k} | {v} |" for k, v in rows]
    return out


def _check(ok: bool) -> str:
    return "yes" if ok else "**no**"


def _measured_note(true: float, measured: float | None, digits: int = 4) -> str:
    """`` (measured X)`` when the law's measured value differs from the true one."""
    if measured is None or _fmt(measured, digits) == _fmt(true, digits):
        return ""
    return f" (measured by the law: {_fmt(measured, digits)})"


def _swing_rows(S: dict[str, Any], paper: str | None = None) -> list[str]:
    """The cables' swing from the vertical (headline), then the load's own rotation.

    With ``paper`` the rows have the comparison table's four cells, else two.
    """
    w = S.get("swing_peak_deg", {})
    ld = S["load_peak_deg"]
    rows = []
    if "cables_from_vertical" in w:
        rows.append(f"| swing: largest cable angle from the vertical | "
                    f"{w['cables_from_vertical']:.1f} deg ({w['cable']}, t = {w['t_s']:.2f} s) "
                    f"| {paper} | - |")
    if "load_about_attach_line" in w:
        rows.append("| load's rotation about its attach line (no cable feels it) / rock / "
                    f"heading, peak | {w['load_about_attach_line']:.1f} / {ld['rock']:.1f} / "
                    f"{ld['heading']:.1f} deg | not given | - |")
    else:
        rows.append(f"| load pitch / rock / heading (ZYX), peak | {ld['swing']:.1f} / "
                    f"{ld['rock']:.1f} / {ld['heading']:.1f} deg | not given | - |")
    if paper is None:
        return [r.rsplit(" | ", 2)[0] + " |" for r in rows]
    return rows


def _comparison(result: FlightResult) -> list[str]:
    s, S = result.scenario, result.summary
    if s.paper is None:
        return []
    paper = PAPER[s.paper]
    fe = S["formation_error_m"]
    sat = S["saturated"]
    load = S["load_peak_deg"]
    out = [f"## Our numbers beside the paper's (section {s.paper}: {paper['title']})", "",
           "| quantity | this run | paper | within? |", "|---|---|---|---|"]
    seen = S.get("measured", {}).get("formation_error_m", {})
    if s.paper == "V.A":
        for f in result.followers:
            for ax in ("x", "y", "z"):
                v, bound = fe[f]["max_abs"][ax], paper["bounds_m"][ax]
                out.append(f"| max \\|d{ax}\\| of {f}, true | {_fmt(v, 4)} m"
                           f"{_measured_note(v, seen.get(f, {}).get('max_abs', {}).get(ax))} "
                           f"| < {bound:g} m | {_check(v < bound)} |")
        out += _swing_rows(S, paper["load"])
    else:
        for f in result.followers:
            for ax in ("x", "y", "z"):
                v = fe[f]["max_abs"][ax]
                fin = fe[f]["final"][ax]
                out.append(f"| max \\|d{ax}\\| of {f}, true (final) | {_fmt(v, 4)} m "
                           f"({_fmt(fin, 4)} m)"
                           f"{_measured_note(v, seen.get(f, {}).get('max_abs', {}).get(ax))} "
                           f"| {paper['errors'][ax]} | - |")
        for k in ("swing", "rock", "heading"):
            out.append(f"| load {k} peak | {load[k]:.2f} deg | {paper['load'][k]} | - |")
        tilt = max(S["cable_tilt_peak_deg"].values())
        out.append(f"| largest cable tilt from vertical (the cables' swing) | "
                   f"{tilt:.1f} deg | not given | - |")
    ours = f"yes, {S['saturated_s']:.2f} s" if sat else "none"
    out.append(f"| rotor saturation | {ours} | {paper['saturation']} | {_check(not sat)} |")
    out.append(f"| peak rotor speed | {peak_rotor_speed(S)} | not given | - |")
    out.append("")
    if s.paper == "V.B":
        from slungload.report.swing import swing_mechanism

        out += swing_mechanism(result)
    return out


def _speeds(commanded: float | None, delivered: float, limit: float | None = None) -> str:
    """``commanded X rpm, delivered Y rpm (limit Z)``: never the clipped value alone."""
    cap = f" (limit {limit:.0f})" if limit is not None else ""
    if commanded is None:
        return f"delivered {delivered:.0f} rpm{cap}; commanded not recorded"
    return f"commanded {commanded:.0f} rpm, delivered {delivered:.0f} rpm{cap}"


def peak_rotor_speed(summary: dict[str, Any]) -> str:
    """The largest commanded and delivered rotor speeds of a flight, with the limit.

    Under saturation the delivered peak is the limit; the commanded peak says how far beyond
    it the controller asked.

    Parameters
    ----------
    summary : dict
        A flight's summary (``rotors`` per quadrotor, ``rotor_limits_rpm``).

    Returns
    -------
    str
        ``commanded X rpm, delivered Y rpm (limit Z)``.

    """
    rotors = summary["rotors"].values()
    delivered = max(max(r["peak_rpm"]) for r in rotors)
    commanded = (max(max(r["peak_command_rpm"]) for r in rotors)
                 if all("peak_command_rpm" in r for r in rotors) else None)
    limits = summary.get("rotor_limits_rpm")
    return _speeds(commanded, delivered, limits[1] if limits else None)


def _metrics(result: FlightResult) -> list[str]:
    S = result.summary
    out = ["## Metrics", "", "Formation and leader errors are **true** (the plant's state); "
           "the rows marked *measured* are what the control law computed from its sensors "
           "(noise, bias and latency included: the same numbers with ideal sensors).", "",
           "| metric | value |", "|---|---|"]
    sets = [("", S)] + ([(", *measured*", S["measured"])] if "measured" in S else [])
    for label, T in sets:
        for f, e in T["formation_error_m"].items():
            m, r = e["max_abs"], e["rms"]
            out.append(f"| formation error of {f}{label}, max \\|dx\\|, \\|dy\\|, \\|dz\\|, "
                       f"\\|dpsi\\| | {_fmt(m['x'], 4)} m, {_fmt(m['y'], 4)} m, "
                       f"{_fmt(m['z'], 4)} m, {m['psi_deg']:.2f} deg |")
            out.append(f"| formation error of {f}{label}, RMS | {_fmt(r['x'], 4)} m, "
                       f"{_fmt(r['y'], 4)} m, {_fmt(r['z'], 4)} m, {r['psi_deg']:.2f} deg |")
    for label, T in sets:
        v = T["leader_velocity_rms_error_mps"]
        out.append(f"| leader velocity RMS error{label} vx, vy, vz | {_fmt(v['vx'], 4)}, "
                   f"{_fmt(v['vy'], 4)}, {_fmt(v['vz'], 4)} m/s |")
        out.append(f"| leader heading RMS error{label} | "
                   f"{T['leader_heading_rms_error_deg']:.2f} deg |")
    out += _swing_rows(S)
    tilts = ", ".join(f"{b} {v:.1f}" for b, v in S["cable_tilt_peak_deg"].items())
    out.append(f"| peak cable tilt from the vertical, per cable | {tilts} deg |")
    out.append(f"| peak rotor speed, any rotor | {peak_rotor_speed(S)} |")
    for q, r in S["rotors"].items():
        out.append(f"| {q} peak rotor speeds, delivered | "
                   f"{', '.join(f'{x:.0f}' for x in r['peak_rpm'])} rpm |")
        cmd = r.get("peak_command_rpm")
        if cmd is not None and max(abs(a - b) for a, b in zip(cmd, r["peak_rpm"],
                                                                 strict=True)) > 0.5:
            out.append(f"| {q} peak rotor speeds, commanded | "
                       f"{', '.join(f'{x:.0f}' for x in r['peak_command_rpm'])} rpm |")
        out.append(f"| {q} time saturated per rotor | "
                   f"{', '.join(f'{x:.2f}' for x in r['saturated_s'])} s |")
    out.append(f"| largest joint residual | {S['max_joint_residual_m']:.1e} m |")
    out.append(f"| wall time of the control loop ({S.get('loop', 'python')}) | "
               f"{S['wall_time_s']:.3f} s ({S['real_time_factor']:.0f}x real time) |")
    return out + [""]


CONTROLLER_NAMES = {"lqt": "LQT + guidance (per quadrotor)", "lqr": "full-formation LQR",
                    "tvlqr": "plan + time-varying LQR"}
COMPARISON_FIGURE = "comparison.png"


def controller_comparison(result: FlightResult, picture: str | None = None) -> list[str]:
    """The controller comparison section: one column per controller, then notes and figure.

    Parameters
    ----------
    result : FlightResult
        The main flight; its ``summary["comparison"]`` (from
        :func:`slungload.flight.fly_comparison`) is rendered; none: no section.
    picture : str, optional
        File name of the comparison figure, shown below the table.

    Returns
    -------
    list of str
        Markdown lines.

    """
    C = result.summary.get("comparison")
    if not C:
        return []
    names = C["controllers"]
    runs = [C["runs"][c] for c in names]
    out = ["## Controller comparison: LQT + guidance vs full-formation LQR", "",
           "The same scenario (leader profile, topology, parameters, rotor limits, duration) "
           "flown with each controller, every run with offsets in the leader's heading frame "
           f"(`offset_frame = \"{C['offset_frame']}\"`): the formation turns with the leader, "
           "as the full-formation LQR turns it with the heading reference.", "",
           "| quantity | " + " | ".join(CONTROLLER_NAMES.get(c, c) for c in names) + " |",
           "|---|" + "---|" * len(names)]

    def row(label: str, cells: list[str]) -> None:
        out.append(f"| {label} | " + " | ".join(cells) + " |")

    row("load peak swing / rock / heading", [
        f"{r['load_peak_deg']['swing']:.2f} / {r['load_peak_deg']['rock']:.2f} / "
        f"{r['load_peak_deg']['heading']:.2f} deg" for r in runs])
    row("load heading minus leader heading reference, peak",
        [f"{r['load_peak_deg']['heading_vs_reference']:.2f} deg" for r in runs])
    cables = list(runs[0]["cable_tilt_peak_deg"])
    row(f"peak cable tilt ({', '.join(cables)})", [
        ", ".join(f"{r['cable_tilt_peak_deg'][b]:.1f}" for b in cables) + " deg" for r in runs])
    for f in runs[0]["formation_error_max_abs_m"]:
        for ax in ("x", "y", "z"):
            row(f"max \\|d{ax}\\| of {f}",
                [f"{_fmt(r['formation_error_max_abs_m'][f][ax], 4)} m" for r in runs])
        row(f"max \\|dpsi\\| of {f}",
            [f"{r['formation_error_max_abs_m'][f]['psi_deg']:.2f} deg" for r in runs])
    row("leader velocity RMS error vx, vy, vz (norm)", [
        ", ".join(_fmt(r["leader_velocity_rms_error_mps"][k], 4) for k in ("vx", "vy", "vz"))
        + f" ({_fmt(r['leader_velocity_rms_error_mps']['norm'], 4)}) m/s" for r in runs])
    row("load velocity RMS error (norm)",
        [f"{_fmt(r['load_velocity_rms_error_mps']['norm'], 4)} m/s" for r in runs])
    row("peak rotor speed", [_speeds(r.get("peak_command_rpm"), r["peak_rpm"]) for r in runs])
    row("time saturated (any rotor)",
        [f"{r['saturated_s']:.2f} s" if r["saturated"] else "none" for r in runs])
    row("wall time of the control loop",
        [f"{r['wall_time_s']:.3f} s ({r['loop']})" for r in runs])
    out.append("")
    out += [f"- {n}" for n in C["notes"]]
    out += ["- Formation error in this table: true (the plant's state): the leader's position "
            "plus the offset rotated by the leader's heading, minus the follower's position "
            "(both controllers)."]
    out.append("")
    if picture:
        out += [f"![controller comparison]({picture})", ""]
    return out


def render(result: FlightResult, pictures: list[str], gif: str | None) -> str:
    """Markdown text of the report."""
    s, S = result.scenario, result.summary
    lines = [f"# Flight report: {md_text(s.name)}", ""]  # user strings: text, never markup
    if s.description:
        lines += [md_text(s.description), ""]
    src = s.source if s.source.endswith(".toml") else s.name
    lines += [f"Reproduce with {md_code(f'slungload simulate {src} --out DIR')}.", ""]
    lines += ["## Scenario", ""] + _scenario_table(result) + [""]
    lines += ["### Leader reference profile", "",
              "Piecewise linear in time (world frame NED, vz < 0 climbs)."
              + (" The paper's Figure 3 is lost; this profile is our design: it starts "
                 "abruptly enough to swing the load, climbs, moves along all three axes and "
                 "turns." if s.paper else ""), ""]
    if s.plan is not None:  # the plan's leader velocity at every node: see the tracking
        lines += [f"- the plan's leader velocity and heading at its {len(s.leader.times)} "
                  "nodes", ""]
    else:
        lines += [f"- {d}" for d in describe_profile(S["leader_profile"]["rows"])] + [""]
    lines += validity.status(result) + validity.cables(result) + validity.lyapunov(result)
    lines += _comparison(result)
    from slungload.flight.plan_tracking import tracking_lines

    lines += tracking_lines(S)
    lines += _metrics(result)
    comparison_picture = COMPARISON_FIGURE if COMPARISON_FIGURE in pictures else None
    lines += controller_comparison(result, comparison_picture)
    pictures = [p for p in pictures if p != comparison_picture]
    if gif:
        lines += ["## Animation", "", f"![flight animation]({gif})", ""]
    if pictures:
        lines += ["## Figures", ""]
        for p in pictures:
            lines += [f"![{Path(p).stem.replace('_', ' ')}]({p})", ""]
    lines += [definitions(result)]
    return "\n".join(lines).rstrip() + "\n"


def write_report(result: FlightResult, path: Path, pictures: list[str],
                 gif: str | None) -> Path:
    """Write ``report.md`` atomically.

    Parameters
    ----------
    result : FlightResult
        The flight (its ``summary`` must be filled in).
    path : pathlib.Path
        Output file.
    pictures : list of str
        PNG file names (relative to the report's folder), in display order.
    gif : str or None
        Animation file name, if one was made.

    Returns
    -------
    pathlib.Path
        ``path``.

    """
    text = render(result, pictures, gif)
    write_text(path, text)
    return path


def summary_rows(summary: dict[str, Any]) -> list[tuple[str, str]]:
    """A few headline numbers of a summary, for a terminal printout."""
    from slungload.flight.validity import validity_line

    rows = []
    if "validity" in summary:
        rows.append(("validity", validity_line(summary["validity"]).split(": ", 1)[1]))
    seen = summary.get("measured", {}).get("formation_error_m", {})
    for f, e in summary["formation_error_m"].items():
        m = e["max_abs"]
        rows.append((f"max formation error {f}, true",
                     f"x {m['x']:.3f} m, y {m['y']:.3f} m, z {m['z']:.3f} m"))
        if f in seen:
            m = seen[f]["max_abs"]
            rows.append((f"max formation error {f}, measured by the law",
                         f"x {m['x']:.3f} m, y {m['y']:.3f} m, z {m['z']:.3f} m"))
    w, ld = summary.get("swing_peak_deg", {}), summary["load_peak_deg"]
    if "cables_from_vertical" in w:
        rows.append(("swing: largest cable angle from the vertical",
                     f"{w['cables_from_vertical']:.1f} deg ({w['cable']})"))
    if "load_about_attach_line" in w:
        rows.append(("load about its attach line (no cable feels it)/rock/heading",
                     f"{w['load_about_attach_line']:.1f}/{ld['rock']:.1f}/"
                     f"{ld['heading']:.1f} deg"))
    else:
        rows.append(("load pitch/rock/heading (ZYX)",
                     f"{ld['swing']:.1f}/{ld['rock']:.1f}/{ld['heading']:.1f} deg"))
    rows.append(("saturated", f"{summary['saturated']} ({summary['saturated_s']:.2f} s)"))
    least = summary.get("cables", {}).get("min_tension_N", {})
    if least:
        c, m = min(least.items(), key=lambda item: item[1]["value"])
        rows.append(("least cable tension", f"{m['value']:.3f} N ({c}, t = {m['t_s']:.2f} s)"))
    rows.append(("wall time", f"{summary['wall_time_s']:.3f} s "
                 f"({summary['real_time_factor']:.0f}x real time)"))
    return rows
