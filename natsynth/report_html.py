"""``report.html``: the page a person opens or sends — the verdict first, in one sentence, then
every check, every figure, the design in the spec's units and what made it (versions, the spec's
SHA-256).

Self-contained on purpose: the figures are embedded as ``data:`` URIs and the style is inline, so
the file reads the same offline, mailed or moved out of its folder; there is no script. Every text
that comes from a spec (names, labels, details) is HTML-escaped, so a name such as
``<script>`` is shown, never run.
"""

from __future__ import annotations

import base64
import datetime
import html
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from natsynth.output_files import atomic_write_text

REPORT = "report.html"

_BODY_STYLE = """body{font-family:system-ui,-apple-system,'Segoe UI',sans-serif;margin:1.5em auto;max-width:70em;
padding:0 1em;color:#1b1b1b}"""
#: the element styles alone (a notebook cell must not restyle the notebook's own body)
ELEMENT_STYLE = """
.verdict{font-size:1.6em;font-weight:700;padding:.6em .8em;border-radius:.3em;margin:.2em 0 .6em}
.pass{background:#e3f4e5;border-left:.4em solid #1e8e3e}.fail{background:#fde7e7;border-left:.4em solid #c5221f}
.why{font-size:.62em;font-weight:400;display:block;margin-top:.3em}
table{border-collapse:collapse;margin:.5em 0 1.2em;font-size:.92em}
th,td{border-bottom:1px solid #ddd;padding:.25em .6em;text-align:left;vertical-align:top}
td.num{text-align:right;font-variant-numeric:tabular-nums;white-space:nowrap}
tr.bad td{background:#fde7e7}.mark-ok{color:#1e8e3e;font-weight:700}.mark-bad{color:#c5221f;font-weight:700}
.mark-info{color:#666}figure{margin:1em 0}img{max-width:100%;border:1px solid #eee}
figcaption{color:#555;font-size:.9em}.meta{color:#555;font-size:.85em}
"""
_STYLE = _BODY_STYLE + ELEMENT_STYLE


def _e(text: Any) -> str:
    return html.escape(str(text), quote=True)


def _num(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return f"{v:.6g}"
    return _e(v)


def figure_tag(path: Path, caption: str) -> str:
    """An ``<img>`` with the image's bytes inline (a data URI: the page needs no other file)."""
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    mime = "image/gif" if path.suffix == ".gif" else "image/png"
    return (f'<figure><img alt="{_e(caption)}" src="data:{mime};base64,{data}">'
            f"<figcaption>{_e(caption)}</figcaption></figure>")


def check_table(checks: Iterable[dict[str, Any]]) -> str:
    """The check lines (``validation.json``'s ``checks``): failed ones highlighted."""
    rows = []
    for c in checks:
        info = not c.get("requirement", True)
        mark = ("info", "mark-info") if info else (("ok", "mark-ok") if c["ok"] else ("FAIL", "mark-bad"))
        tol = ("residual, no tolerance" if c.get("value") is not None else "") if info else _num(c.get("tolerance"))
        rows.append(f'<tr class="{"" if c["ok"] or info else "bad"}"><td class="{mark[1]}">{mark[0]}</td>'
                    f"<td>{_e(c.get('group', ''))}</td><td>{_e(c['name'])}</td>"
                    f'<td class="num">{_num(c.get("value"))}</td><td class="num">{tol}</td>'
                    f"<td>{_e(c.get('unit', ''))}</td><td>{_e(c.get('detail', ''))}</td></tr>")
    return ("<table><tr><th></th><th>side</th><th>check</th><th>value</th><th>tolerance</th><th>unit</th>"
            "<th>detail</th></tr>" + "".join(rows) + "</table>")


def key_value_table(rows: Iterable[tuple[Any, ...]], header: tuple[str, ...]) -> str:
    body = "".join("<tr>" + "".join(f'<td class="num">{_num(v)}</td>' if isinstance(v, float)
                                    else f"<td>{_e(v)}</td>" for v in r) + "</tr>" for r in rows)
    return "<table><tr>" + "".join(f"<th>{_e(h)}</th>" for h in header) + "</tr>" + body + "</table>"


def page(title: str, ok: bool, why: str, sections: list[tuple[str, str]], provenance: dict[str, Any]) -> str:
    """The whole document: the verdict banner, then ``sections`` (heading, HTML body) in order,
    then the provenance."""
    word = "PASS" if ok else "FAIL"
    prov = key_value_table(((k, "none" if v is None else v) for k, v in provenance.items()), ("", "version / hash"))
    when = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
    parts = [f'<!DOCTYPE html><html lang="en"><head><meta charset="utf-8"><title>{_e(title)}: {word}</title>',
             f'<meta name="viewport" content="width=device-width"><style>{_STYLE}</style></head><body>',
             f'<div class="verdict {"pass" if ok else "fail"}" id="verdict">{word}'
             f'<span class="why">{_e(why)}</span></div>', f"<h1>{_e(title)}</h1>"]
    for heading, body in sections:
        parts.append(f"<h2>{_e(heading)}</h2>{body}")
    parts.append(f'<h2>What made this report</h2>{prov}<p class="meta">written {when}</p></body></html>')
    return "\n".join(parts)


def verdict_sentence(checks: list[dict[str, Any]]) -> str:
    """One sentence: every requirement met, or the first failed one and why."""
    req = [c for c in checks if c.get("requirement", True)]
    bad = [c for c in req if not c["ok"]]
    if not bad:
        return f"Every requirement was checked and met ({len(req)} checks)."
    c = bad[0]
    detail = f": {c['detail']}" if c.get("detail") else ""
    more = f" ({len(bad) - 1} more failed)" if len(bad) > 1 else ""
    return f"{c['group']}: {c['name']} failed{detail}{more}."


def write(folder: Path, title: str, checks: list[dict[str, Any]], provenance: dict[str, Any],
          sections: list[tuple[str, str]], figures: list[tuple[str, str]]) -> Path:
    """``folder/report.html``: the checks first, then ``sections``, then every figure
    (``figures``: (file name in ``folder``, caption); files that were not drawn are skipped)."""
    ok = all(c["ok"] for c in checks if c.get("requirement", True))
    body = [("Checks", check_table(checks)), *sections]
    figs = "".join(figure_tag(folder / f, cap) for f, cap in figures if (folder / f).is_file())
    if figs:
        body.append(("Figures", figs))
    out = folder / REPORT
    atomic_write_text(out, page(title, ok, verdict_sentence(checks), body, provenance))
    return out


#: the figures a run may draw, with their captions, in reading order
RUN_FIGURES = [("coupler_path.png", "coupler point over the whole circuit: solver by branch, MuJoCo, limit positions"),
               ("output_angles.png", "output vs input angle, solver and MuJoCo"),
               ("structural_error.png", "structural error per precision point (MuJoCo)"),
               ("suspension_curves.png", "wheel curves over the travel, solver and MuJoCo"),
               ("motion.gif", "the mechanism moving through MuJoCo's sweep, precision points marked")]


def write_run(folder: Path, name: str, validation: dict[str, Any], result: dict[str, Any],
              command: str = "run", checked: dict[str, float] | None = None) -> Path:
    """``report.html`` of ``natsynth run`` / ``check``: ``validation`` as in validation.json,
    ``result`` as in result.json (design in the spec's units); ``checked``: the design the checks
    judged when a what-if (``--perturb``) or ``--jitter`` changed it after synthesis (spec units),
    shown beside the synthesised one."""
    units = (result.get("units") or {}).get("design", {})
    held = set(result.get("held", []))
    design = [(k, float(v), units.get(k, ""), float(result.get("design_initial", {}).get(k, v)),
               "held" if k in held else "") for k, v in result.get("design", {}).items()]
    header: tuple[str, ...] = ("design variable", "value", "unit", "initial", "")
    if checked is not None:
        design = [(k, float(checked[k]), *row) for k, *row in design]
        header = ("design variable", "checked", "synthesised (result.json)", "unit", "initial", "")
    synthesis = (f"<p>{_e(result.get('outcome', ''))}: {_e(result.get('message', ''))} "
                 f"({_e(result.get('method', ''))}, {_e(result.get('iterations', ''))} iterations)</p>")
    title = "Design" if checked is None else "Design (changed after synthesis: every check judges the 'checked' column)"
    sections = [(title, key_value_table(design, header)), ("Synthesis", synthesis)]
    notes = validation.get("notes") or []
    if notes:
        sections.append(("Notes", "<ul>" + "".join(f"<li>{_e(n)}</li>" for n in notes) + "</ul>"))
    return write(folder, f"natsynth {command}: {name}", validation["checks"], validation.get("provenance") or {},
                 sections, RUN_FIGURES)


def column_unit(column: str) -> str:
    """The unit a metric column's name ends in (``camber_deg`` deg, ``bump_steer_deg_per_m`` deg/m)."""
    for suffix, unit in (("_deg_per_m", "deg/m"), ("_deg", "deg"), ("_mm", "mm"), ("_pct", "%")):
        if column.endswith(suffix):
            return unit
    return ""


def write_analysis(folder: Path, name: str, report: dict[str, Any]) -> Path:
    """``report.html`` of ``natsynth analyze`` (``report``: agreement.json's content): one check
    line per metric column, solver vs MuJoCo, within the tolerance."""
    tol = float(report.get("tolerance", 0.0))
    cols = report.get("agreement_compared")
    if cols is None:
        checks = [{"group": "mujoco", "name": "MuJoCo sweep", "value": None, "tolerance": None, "unit": "",
                   "ok": False, "requirement": True, "detail": str(report.get("mujoco", ""))}]
    else:
        checks = [{"group": "agreement", "name": f"{c}: solver vs MuJoCo (largest |Δ|)", "value": float(d),
                   "tolerance": tol, "unit": column_unit(c), "ok": bool(d <= tol), "requirement": True,
                   "detail": ""} for c, d in cols.items()]
        problems = report.get("mujoco_problems")
        checks.append({"group": "mujoco", "name": "settled at every station", "value": 0.0 if not problems else 1.0,
                       "tolerance": 0.0, "unit": "", "ok": not problems, "requirement": True,
                       "detail": str(problems or "")})
    facts = [("architecture", report.get("architecture", "")), ("side", report.get("side", "")),
             ("travel, mm", f"{report['travel_mm'][0]:g} .. {report['travel_mm'][1]:g}"),
             ("stations", report.get("steps", ""))]
    notes = [report[k] for k in ("differences", "agreement_note", "roll") if report.get(k)]
    sections = [("Analysis", key_value_table(facts, ("", ""))
                 + "".join(f'<p class="meta">{_e(n)}</p>' for n in notes))]
    return write(folder, f"natsynth analyze: {name}", checks, report.get("provenance") or {}, sections,
                 [("curves.png", "every metric over the travel, solver and MuJoCo")])


def write_tune(folder: Path, name: str, rep: dict[str, Any]) -> Path:
    """``report.html`` of ``natsynth tune`` (``rep``: tune.json's content): one check per target,
    its largest error over its travel against its tolerance, in the metric's unit."""
    checks = []
    for t in rep["targets"]:
        lo, hi = t["travel_mm"]
        dev = t["max_abs_error"]
        checks.append({"group": "target", "name": f"target[{t['target']}]: {t['metric']} = {t['value']:g} over "
                                                  f"{lo:g}..{hi:g} mm ({rep['measured_on']})",
                       "value": dev, "tolerance": t["tolerance"], "unit": column_unit(t["metric"]),
                       "ok": bool(t["met"]), "requirement": True,
                       "detail": "" if dev is not None else "not checked: no station of the analysis in its travel"})
    bound = set(rep.get("at_bound", []))
    moves = [(k, float(v), "mm", "at its bound" if k in bound else "") for k, v in rep["moves_mm"].items()]
    sections = [("Moves", key_value_table(moves, ("coordinate", "move", "unit", ""))),
                ("Synthesis", f"<p>{_e(rep['method'])}: {_e(rep['status'])}; tuned table: {_e(rep['table'])}; "
                              f"camber curve changed by at most {rep['camber_curve_change_max_abs_deg']:.4g} deg</p>")]
    return write(folder, f"natsynth tune: {name}", checks, rep.get("provenance") or {}, sections,
                 [("tune.png", "each targeted metric before and after, with its target band"),
                  ("analysis/curves.png", "every metric of the tuned table, solver and MuJoCo")])


#: the atlas columns a person reads first (solutions.csv has every one)
EXPLORE_COLUMNS = ("id", "starts_found", "defect_free", "defects", "grashof", "limits_deg", "min_transmission_deg",
                   "other_drives", "mujoco_proof")


def write_explore(folder: Path, name: str, summary: dict[str, Any]) -> Path:
    """``report.html`` of ``natsynth explore``: how many distinct exact designs the starts found, how
    many are defect-free for the declared input (the banner: PASS when at least one is), the
    MuJoCo proofs, the atlas table (solutions.csv's main columns) and atlas.png."""
    import csv
    import io

    from natsynth.base.files import read_text

    n, free = int(summary["distinct_solutions"]), int(summary["defect_free"])
    checks = [{"group": "atlas", "name": "defect-free exact designs for the declared input", "value": float(free),
               "tolerance": None, "unit": "", "ok": free > 0, "requirement": True,
               "detail": f"{free} of {n} distinct exact solutions from {summary['starts']} starts"}]
    for sid, proven in (summary.get("proofs") or {}).items():
        checks.append({"group": "mujoco", "name": f"solution #{sid}: natsynth run's checks in MuJoCo",
                       "value": None, "tolerance": None, "unit": "", "ok": bool(proven), "requirement": False,
                       "detail": "PASS" if proven else "FAIL (its defects, above)"})
    rows = list(csv.DictReader(io.StringIO(read_text(folder / "solutions.csv")))) \
        if (folder / "solutions.csv").is_file() else []
    table = key_value_table(([r.get(c, "") for c in EXPLORE_COLUMNS] for r in rows[:200]), EXPLORE_COLUMNS)
    facts = [("starts", summary["starts"]), ("accepted", summary["accepted"]), ("exact", summary["exact"]),
             ("starts that raised", summary["errors"]), ("poses", summary.get("poses", ""))]
    sections = [("Atlas", table + (f"<p class='meta'>first 200 of {len(rows)}: solutions.csv has all</p>"
                                   if len(rows) > 200 else "")),
                ("Starts", key_value_table(facts, ("", "")))]
    return write(folder, f"natsynth explore: {name}", checks, summary.get("provenance") or {}, sections,
                 [("atlas.png", "every distinct exact solution: its coupler path and flags")])
