"""The generic batch report: DIR/summary.csv, the RMS table over seeds, a figure, the failed runs, DIR/index.html.

:func:`write_report` reads every run's outcome (and, for the settled
columns, its ``results.csv``) and writes, for any matrix:

* ``summary.csv``: one row per run, columns ``prototype, trajectory, model,
  seed, status, rms_error_mm, max_error_mm, wall_time_s, real_time_factor,
  error, warnings`` then any other axes and ``run_id`` (``warnings``: what an
  ok run warned about, such as a NaN in a recorded-only signal);
* ``table_rms.csv`` / ``.md``: the RMS error of eq. (16) per combination of
  the matrix's axes other than ``seed``, mean and 95 % interval over the
  seeds (Student t, ``mean +- t_{0.975, n-1} s / sqrt(n)``), over the whole
  run and settled (after :attr:`ReportOptions.settle_s`);
* ``index.html``: the matrix, the table, the RMS error of every run as a
  figure, the failed runs with their reason (left out of the statistics) and
  the runs with warnings. A matrix whose scenario has no ``[metrics]`` has no
  tracking error: the table and the figure are left out, with one sentence.

The paper's tables and figures are the study's (:mod:`workbench.study.study_report`).
A figure or a settled value that cannot be computed is said in the report
and on stderr; the data are written first.
"""

from __future__ import annotations

import base64
import csv
import html
import logging
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from workbench.batch.run_figures import drawn, png_bytes, pyplot, read_results_csv

__all__ = ["SUMMARY_COLUMNS", "SETTLE_S", "ReportOptions", "RMSCell", "settled_rms_mm", "write_summary_csv",
           "rms_table", "write_table", "write_batch_report", "sort_key"]

log = logging.getLogger(__name__)

SUMMARY_COLUMNS = ("prototype", "trajectory", "model", "seed", "status", "rms_error_mm", "max_error_mm",
                   "wall_time_s", "real_time_factor", "error", "warnings")


def _fmt(v: Any, digits: int = 6) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return "" if not math.isfinite(v) else f"{v:.{digits}g}"
    return str(v)


def write_summary_csv(batch, path: str | Path, columns: dict[str, dict[str, Any]] | None = None) -> Path:
    """Write ``summary.csv`` of a :class:`~workbench.batch.execute.BatchResult`.

    Parameters
    ----------
    columns : dict, optional
        Further columns, after the standard ones: column name -> {run_id: value}.
    """
    path = Path(path)
    columns = columns or {}
    extra = [a for a in batch.matrix.axis_names if a not in SUMMARY_COLUMNS and a not in columns]
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow([*SUMMARY_COLUMNS, *columns, *extra, "run_id"])
        for o in batch.outcomes:
            c = o.coords
            row = [c.get("prototype", ""), c.get("trajectory", ""), c.get("model", ""), c.get("seed", ""),
                   o.status, _fmt(o.rms_error_mm, 17), _fmt(o.max_error_mm, 17), _fmt(o.wall_time_s, 4),
                   _fmt(o.real_time_factor, 4), o.error, o.warnings]
            more = [_fmt(col.get(o.run_id)) for col in columns.values()]
            w.writerow([*row, *more, *(c.get(a, "") for a in extra), o.run_id])
    return path


#: Start-up time left out of the "settled" RMS columns, s.
SETTLE_S = 0.5


def settled_rms_mm(run_dir: str | Path, t_skip: float = SETTLE_S) -> float:
    """Eq. (16) over a run's recorded samples after ``t_skip`` seconds from its start, mm."""
    import json

    run_dir = Path(run_dir)
    summary = json.loads((run_dir / "summary.json").read_text())
    t, cols = read_results_csv(run_dir / "results.csv")
    keep = t >= t[0] + t_skip - 1e-12
    e = np.column_stack([cols[a][keep] - cols[r][keep]
                         for a, r in zip(summary["metrics_actual"], summary["metrics_reference"])])
    return float(1000.0 * np.sqrt(np.mean(e**2))) if e.size else math.nan


@dataclass(frozen=True)
class ReportOptions:
    """What the generic batch report shows.

    Attributes
    ----------
    settle_s : float
        Start-up time left out of the settled columns, s.
    figures : bool
        Draw the figure of every run's RMS error.
    """

    settle_s: float = SETTLE_S
    figures: bool = True


@dataclass(frozen=True)
class RMSCell:
    """Statistics of one combination of axes (``seed`` aside) over its seeds (mm).

    Attributes
    ----------
    coords : tuple of (str, str)
        (axis, value name) of the combination, in axis order.
    n : int
        Number of ok runs (seeds) in it.
    mean, low, high, std : float
        Mean, 95 % interval (NaN for one run) and standard deviation.
    """

    coords: tuple[tuple[str, str], ...]
    n: int
    mean: float
    low: float
    high: float
    std: float


def _t975(dof: int) -> float:
    from scipy.stats import t

    return float(t.ppf(0.975, dof))


def rms_table(outcomes, axes: tuple[str, ...], values: dict | None = None) -> list[RMSCell]:
    """Mean and 95 % interval of the RMS error per combination of ``axes`` (ok runs only), in first-seen order.

    ``values`` (run_id -> number) replaces each run's ``rms_error_mm`` (e.g. the settled RMS).
    """
    groups: dict[tuple, list[float]] = {}
    for o in outcomes:
        v = o.rms_error_mm if values is None else values.get(o.run_id)
        if o.status != "ok" or v is None or not math.isfinite(v):
            continue
        groups.setdefault(tuple((a, o.coords.get(a, "")) for a in axes), []).append(float(v))
    cells = []
    for coords, v in groups.items():
        a = np.array(v)
        mean = float(a.mean())
        if len(a) > 1:
            sd = float(a.std(ddof=1))
            half = _t975(len(a) - 1) * sd / math.sqrt(len(a))
        else:
            sd, half = math.nan, math.nan
        cells.append(RMSCell(coords, len(a), mean, mean - half, mean + half, sd))
    return cells


def sort_key(text: str):
    """Order value names as numbers where they are numbers, then as text."""
    return (0, float(text), "") if text.replace(".", "", 1).isdigit() else (1, 0.0, text)


def _md_table(header: list[str], rows: list[list[str]]) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "|".join(" --- " for _ in header) + "|"]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(out) + "\n"


def write_table(out: Path, stem: str, header: list[str], rows: list[list[str]]) -> str:
    """Write ``stem.csv`` and ``stem.md`` into ``out``; return the Markdown."""
    with open(out / f"{stem}.csv", "w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(header)
        w.writerows(rows)
    md = _md_table(header, rows)
    (out / f"{stem}.md").write_text(md)
    return md


def _rms_rows(cells: list[RMSCell], settled: list[RMSCell], axes: tuple[str, ...]) -> tuple[list[str], list[list[str]]]:
    by_settled = {c.coords: c for c in settled}
    header = [*axes, "n_seeds", "rms_mean_mm", "ci95_low_mm", "ci95_high_mm", "settled_mean_mm",
              "settled_ci95_low_mm", "settled_ci95_high_mm"]
    rows = []
    for c in sorted(cells, key=lambda c: [sort_key(v) for _, v in c.coords]):
        sc = by_settled.get(c.coords)
        rows.append([*(v for _, v in c.coords), str(c.n), _fmt(c.mean, 5), _fmt(c.low, 5), _fmt(c.high, 5),
                     _fmt(sc.mean, 5) if sc else "", _fmt(sc.low, 5) if sc else "", _fmt(sc.high, 5) if sc else ""])
    return header, rows


def _rms_figure(batch) -> tuple[bytes | None, str]:
    ok = [o for o in batch.outcomes if o.status == "ok" and o.rms_error_mm is not None]
    if not ok:
        return None, "No run succeeded: nothing to draw."
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(max(6.4, 0.25 * len(batch.outcomes)), 4.0))
    batch.plot(ax)
    return png_bytes(fig), "RMS error of eq. (16) of every run that succeeded (mm), in matrix order."


_CSS = """
body { font-family: system-ui, -apple-system, 'Segoe UI', sans-serif; margin: 24px auto; max-width: 1180px;
       color: #222; line-height: 1.4; padding: 0 16px; }
h1 { font-size: 1.6em; margin-bottom: 0.2em; } h2 { font-size: 1.25em; margin-top: 1.6em;
       border-bottom: 1px solid #ddd; padding-bottom: 4px; }
table { border-collapse: collapse; margin: 8px 0 12px 0; font-size: 0.8em; }
.wrap { overflow-x: auto; max-width: 100%; }
th, td { border: 1px solid #ccc; padding: 3px 8px; text-align: right; }
th { background: #f0f3f7; white-space: normal; max-width: 7em; } td.l, th.l { text-align: left; }
tr.sep td { border-top: 2px solid #888; }
.fail { color: #b00020; } .ok { color: #17702a; } .note { color: #555; font-size: 0.9em; }
img { max-width: 100%; border: 1px solid #eee; }
"""


def _html_table(header: list[str], rows: list[list[str]], left: int = 1) -> str:
    out = ['<div class="wrap"><table><tr>' + "".join(f'<th class="{"l" if k < left else ""}">{html.escape(h.replace("_", " "))}</th>'
                                   for k, h in enumerate(header)) + "</tr>"]
    for r in rows:
        out.append("<tr>" + "".join(f'<td class="{"l" if k < left else ""}">{html.escape(v)}</td>'
                                    for k, v in enumerate(r)) + "</tr>")
    return "\n".join(out) + "</table></div>"


def _img(png: bytes | None, caption: str, failed: bool = False) -> str:
    note = f'<p class="{"fail" if failed else "note"}">{html.escape(caption)}</p>'
    if png is None:
        return note
    return f'<img alt="{html.escape(caption)}" src="data:image/png;base64,{base64.b64encode(png).decode()}">' + note


def _settled_values(batch, out: Path, settle_s: float) -> tuple[dict[str, float], list[str]]:
    values, missing = {}, []
    for o in batch.outcomes:
        if o.status == "ok" and o.rms_error_mm is not None:  # a run without [metrics] has no tracking error
            try:
                values[o.run_id] = settled_rms_mm(out / "runs" / o.run_id, settle_s)
            except (OSError, KeyError, ValueError) as exc:
                missing.append(f"{o.run_id}: {type(exc).__name__}: {exc}")
                log.warning("report: settled RMS of run %s not computed (%s: %s)", o.run_id, type(exc).__name__, exc)
    return values, missing


def write_batch_report(batch, options: ReportOptions = ReportOptions()) -> Path:
    """Write summary.csv, table_rms and index.html of a batch; return the index path.

    Parameters
    ----------
    batch : BatchResult
    options : ReportOptions
    """
    out = Path(batch.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    write_summary_csv(batch, out / "summary.csv")
    m = batch.matrix
    axes = tuple(a for a in m.axis_names if a != "seed")
    settled_v, missing = _settled_values(batch, out, options.settle_s)
    rms_h, rms_r = _rms_rows(rms_table(batch.outcomes, axes), rms_table(batch.outcomes, axes, settled_v), axes)
    write_table(out, "table_rms", rms_h, rms_r)
    ok = sum(o.status == "ok" for o in batch.outcomes)
    failed = [o for o in batch.outcomes if o.status not in ("ok", "terminated")]  # a termination request is a normal end
    sections = [f"<h1>Batch report: {html.escape(m.name)}</h1>"
                f"<p>{html.escape(m.description)}</p>"
                f"<p>Matrix <code>{html.escape(str(m.path))}</code>, base scenario "
                f"<code>{html.escape(str(m.base))}</code>; axes "
                + ", ".join(f"<b>{html.escape(a.name)}</b> ({', '.join(map(html.escape, a.names))})" for a in m.axes)
                + f".</p><p><span class='ok'>{ok} ok</span>, <span class='{'fail' if failed else 'ok'}'>"
                f"{len(failed)} failed</span> of {len(batch.outcomes)} runs ({batch.n_skipped} reused from an "
                f"earlier call); wall time of this call {batch.wall_time_s:.1f} s. "
                "Data: <a href='summary.csv'>summary.csv</a>, <a href='table_rms.csv'>table_rms.csv</a>, "
                "one folder per run in <code>runs/</code>.</p>"]
    has_metrics = any(o.rms_error_mm is not None for o in batch.outcomes)
    if not has_metrics:
        sections.append("<p class='note'>" + ("The runs have no tracking error (the scenario has no "
                                              "<code>[metrics]</code>): no table of RMS errors and no figure."
                                              if ok else "No run succeeded: no table of RMS errors and no figure.")
                        + "</p>")
    sections.append("" if not has_metrics else "<h2>Tracking error over seeds</h2>"
                    "<p class='note'>RMS tracking error of eq. (16) in mm over the recorded samples of each run, "
                    "per combination of the axes other than seed: mean over the seeds with the 95 % interval "
                    f"(Student t). The settled columns leave out the first {options.settle_s:g} s of each run (the "
                    "loop's start-up transient).</p>" + _html_table(rms_h, rms_r, left=len(axes)))
    if missing:
        sections.append("<p class='fail'>Settled RMS not computed for: "
                        + html.escape("; ".join(missing)) + "</p>")
    if options.figures and has_metrics:
        fig = drawn("RMS error per run", lambda: _rms_figure(batch))
        sections.append("<h2>Figure</h2>" + _img(fig.png, fig.caption, fig.failed))
    if failed:
        sections.append("<h2>Failed runs</h2>" + _html_table(
            ["run", "error"], [[o.run_id, o.error] for o in failed], left=2))
    warned = [o for o in batch.outcomes if o.warnings and o.status in ("ok", "terminated")]
    if warned:
        sections.append("<h2>Warnings</h2><p class='note'>Runs that ended ok but warned (counted in the statistics)."
                        "</p>" + _html_table(["run", "warning"], [[o.run_id, o.warnings] for o in warned], left=2))
    doc = ("<!DOCTYPE html><html><head><meta charset='utf-8'><title>" + html.escape(m.name)
           + " batch report</title><style>" + _CSS + "</style></head><body>" + "\n".join(sections)
           + "</body></html>\n")
    index = out / "index.html"
    index.write_text(doc)
    return index
