"""The batch report: DIR/summary.csv, the paper's tables as CSV and Markdown, figures, DIR/index.html.

:func:`write_report` reads every run's ``run.json`` (and, for the figures,
its ``results.csv``) and writes:

* ``summary.csv``: one row per run, columns ``prototype, trajectory, model,
  seed, status, rms_error_mm, max_error_mm, wall_time_s, real_time_factor,
  error`` then any other axes and ``run_id``;
* ``table_rms.csv`` / ``.md`` (Tables V-VII analogue): RMS error of eq. (16)
  per prototype x trajectory x model, mean and 95 % interval over seeds
  (Student t, ``mean +- t_{0.975, n-1} s / sqrt(n)``), the paper's value and
  the relative difference of Model 2 against Model 1;
* ``table_ops.csv`` / ``.md`` (Table II analogue, :mod:`.opcount`);
* ``table_params.csv`` / ``.md`` (Table VIII analogue: the identified
  reduced models);
* figures (PNG, embedded in ``index.html`` as base64): Fig. 5 (actuator force
  of the virtual prototype against the models' prediction), Fig. 6 (test
  trajectories and the platform's roll and pitch), Fig. 8 (force prediction
  error against the number of parameters, from the identification's model
  files) and Fig. 9 (joint error over time, Model 1 against Model 2).

Failed runs are listed with their reason and left out of the statistics.
"""

from __future__ import annotations

import base64
import csv
import html
import io
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["SUMMARY_COLUMNS", "SETTLE_S", "settled_rms_mm", "write_summary_csv", "rms_table", "write_report", "read_results_csv"]

SUMMARY_COLUMNS = ("prototype", "trajectory", "model", "seed", "status", "rms_error_mm", "max_error_mm",
                   "wall_time_s", "real_time_factor", "error")
_MODELS = ("complete", "reduced", "true", "pd")
_MODEL_LABEL = {"complete": "Model 1 (complete)", "reduced": "Model 2 (reduced)", "true": "PD+ true parameters",
                "pd": "PD"}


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
                   _fmt(o.real_time_factor, 4), o.error]
            more = [_fmt(col.get(o.run_id)) for col in columns.values()]
            w.writerow([*row, *more, *(c.get(a, "") for a in extra), o.run_id])
    return path


def read_results_csv(path: str | Path) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Read a run's ``results.csv``: time and a dict of columns."""
    with open(path) as fh:
        header = fh.readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    cols = {n: data[:, k] for k, n in enumerate(header)}
    return cols.pop("time"), cols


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
class RMSCell:
    """Statistics of one prototype x trajectory x model cell over seeds (mm)."""

    prototype: str
    trajectory: str
    model: str
    n: int
    mean: float
    low: float
    high: float
    std: float


def _t975(dof: int) -> float:
    from scipy.stats import t

    return float(t.ppf(0.975, dof))


def rms_table(outcomes, values: dict | None = None) -> list[RMSCell]:
    """Mean and 95 % interval of the RMS error per prototype x trajectory x model (ok runs only).

    ``values`` (run_id -> number) replaces each run's ``rms_error_mm`` (e.g. the settled RMS).
    """
    groups: dict[tuple, list[float]] = {}
    for o in outcomes:
        v = o.rms_error_mm if values is None else values.get(o.run_id)
        if o.status != "ok" or v is None or not math.isfinite(v):
            continue
        c = o.coords
        groups.setdefault((c.get("prototype", ""), c.get("trajectory", ""), c.get("model", "")), []).append(
            float(v))
    cells = []
    for (p, t, m), v in groups.items():
        a = np.array(v)
        mean = float(a.mean())
        if len(a) > 1:
            s = float(a.std(ddof=1))
            half = _t975(len(a) - 1) * s / math.sqrt(len(a))
        else:
            s, half = math.nan, math.nan
        cells.append(RMSCell(p, t, m, len(a), mean, mean - half, mean + half, s))
    return cells


def _sort_key(text: str):
    return (0, float(text), "") if text.replace(".", "", 1).isdigit() else (1, 0.0, text)


def _md_table(header: list[str], rows: list[list[str]]) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "|".join(" --- " for _ in header) + "|"]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(out) + "\n"


def _write_table(out: Path, stem: str, header: list[str], rows: list[list[str]]) -> str:
    with open(out / f"{stem}.csv", "w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(header)
        w.writerows(rows)
    md = _md_table(header, rows)
    (out / f"{stem}.md").write_text(md)
    return md


def _rms_rows(cells: list[RMSCell], settled: list[RMSCell] | None = None) -> tuple[list[str], list[list[str]]]:
    from workbench.batch.paper_data import RMS_TABLES

    by = {(c.prototype, c.trajectory, c.model): c for c in cells}
    bys = {(c.prototype, c.trajectory, c.model): c for c in (settled or [])}
    protos = sorted({c.prototype for c in cells}, key=_sort_key)
    trajs = sorted({c.trajectory for c in cells}, key=_sort_key)
    models = [m for m in _MODELS if any(c.model == m for c in cells)] + sorted(
        {c.model for c in cells} - set(_MODELS))
    header = ["prototype", "trajectory", "model", "n_seeds", "rms_mean_mm", "ci95_low_mm", "ci95_high_mm",
              "paper_mm", "model2_vs_model1_percent", "settled_mean_mm", "settled_ci95_low_mm",
              "settled_ci95_high_mm", "settled_model2_vs_model1_percent"]
    rows = []
    for p in protos:
        for t in trajs:
            c1, c2 = by.get((p, t, "complete")), by.get((p, t, "reduced"))
            rel = 100.0 * (c2.mean - c1.mean) / c1.mean if c1 and c2 and c1.mean else math.nan
            s1, s2 = bys.get((p, t, "complete")), bys.get((p, t, "reduced"))
            srel = 100.0 * (s2.mean - s1.mean) / s1.mean if s1 and s2 and s1.mean else math.nan
            for m in models:
                c = by.get((p, t, m))
                if c is None:
                    continue
                paper = math.nan
                try:
                    paper = RMS_TABLES[p][m][int(t) - 1]
                except (KeyError, ValueError, IndexError):
                    pass
                sc = bys.get((p, t, m))
                rows.append([p, t, m, str(c.n), _fmt(c.mean, 5), _fmt(c.low, 5), _fmt(c.high, 5), _fmt(paper, 5),
                             _fmt(rel, 3) if m == "reduced" else "",
                             _fmt(sc.mean, 5) if sc else "", _fmt(sc.low, 5) if sc else "",
                             _fmt(sc.high, 5) if sc else "", _fmt(srel, 3) if m == "reduced" else ""])
    return header, rows


# -- figures ---------------------------------------------------------------------------------------


def _png(fig) -> bytes:
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.tight_layout()
    fig.savefig(buf, format="png", dpi=90)
    plt.close(fig)
    return buf.getvalue()


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _pick(outcomes, **want) -> Any:
    """The first ok run whose coordinates match ``want`` (values tried in order)."""
    for o in outcomes:
        if o.status == "ok" and all(o.coords.get(k) == v for k, v in want.items()):
            return o
    return None


def _fig5(batch) -> tuple[bytes | None, str]:
    """Actuator force applied to the virtual prototype vs the models' inverse-dynamics prediction."""
    from workbench.robot import load_prototype
    from workbench.robot.model import load_model

    o = None
    for p in ("1", "2", "3"):
        o = _pick(batch.outcomes, prototype=p, model="true") or _pick(batch.outcomes, prototype=p)
        if o:
            break
    if o is None:
        return None, "no successful run to show"
    t, cols = read_results_csv(batch.out_dir / "runs" / o.run_id / "results.csv")
    need = [f"plant.q{i}" for i in (1, 2, 3)] + [f"plant.dq{i}" for i in (1, 2, 3)] + ["ctrl.tau1"]
    if not all(n in cols for n in need):
        return None, f"run {o.run_id} does not record {', '.join(n for n in need if n not in cols)}"
    proto = load_prototype(o.coords.get("prototype", "1"))
    q = np.column_stack([cols[f"plant.q{i}"] for i in (1, 2, 3)])
    dq = np.column_stack([cols[f"plant.dq{i}"] for i in (1, 2, 3)])
    ddq = np.gradient(dq, t, axis=0)
    plt = _plt()
    fig, ax = plt.subplots(figsize=(9, 3.6))
    ax.plot(t, cols["ctrl.tau1"], lw=1.6, label="virtual prototype (applied force)")
    mdir = Path(__file__).resolve().parents[2] / "models" / "identified" / f"prototype{o.coords.get('prototype', '1')}"
    for kind, style in (("complete", "--"), ("reduced", ":")):
        f = mdir / f"{kind}.toml"
        if f.is_file():
            m = load_model(f)
            ax.plot(t, m.forces(proto.geometry, q, dq, ddq)[:, 0], style, lw=1.2,
                    label=f"{_MODEL_LABEL[kind]} prediction")
    # the start-up transient (the loop settling from rest in the first ~0.1 s) would dwarf the rest
    steady = cols["ctrl.tau1"][t > t[0] + 0.3]
    if steady.size:
        lo, hi = np.percentile(steady, [0.5, 99.5])
        pad = 0.15 * (hi - lo + 1.0)
        ax.set_ylim(lo - pad, hi + pad)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("actuator 1 force (N)")
    ax.legend(fontsize=8)
    ax.set_title(f"Fig. 5 analogue: actuator 1, run {o.run_id}")
    return _png(fig), (f"Run {o.run_id}: the force the controller applied to slider 1 against the inverse-dynamics "
                       "prediction of the identified models from the plant's positions and velocities "
                       "(accelerations by central differences of the recorded velocities).")


def _trajectory_files(batch) -> dict[str, Path]:
    from workbench.cosim.scenario import load_scenario

    out: dict[str, Path] = {}
    for run in batch.matrix.runs:
        name = run.coord("trajectory")
        if not name or name in out:
            continue
        sc = load_scenario(batch.out_dir / "runs" / run.run_id / "scenario.toml")
        for spec in sc.fmus:
            v = spec.parameter_dict().get("trajectory_file")
            if v:
                out[name] = Path(v)
    return out


def _fig6(batch) -> tuple[bytes | None, str]:
    from workbench.batch.test_trajectories import fk_path
    from workbench.robot import load_prototype
    from workbench.robot.trajectory import load_trajectory

    files = _trajectory_files(batch)
    if not files:
        return None, "the matrix has no trajectory axis"
    g = load_prototype(1).geometry
    plt = _plt()
    n = len(files)
    fig, axes = plt.subplots(n, 2, figsize=(10, 2.3 * n), squeeze=False)
    for k, (name, f) in enumerate(sorted(files.items(), key=lambda kv: _sort_key(kv[0]))):
        tr = load_trajectory(f)
        t = np.linspace(0, tr.period, 1001)
        q, dq, _ = tr.evaluate(t)
        cfg = fk_path(g, q.T)
        ax = axes[k, 0]
        for i in range(3):
            ax.plot(t, q[i] * 1000, label=f"q{i + 1}")
        ax.set_ylabel("mm")
        ax.set_title(f"trajectory {name}: slider positions (peak speed {np.abs(dq).max() * 1000:.0f} mm/s)", fontsize=9)
        ax.legend(fontsize=7, loc="upper right")
        ax = axes[k, 1]
        ax.plot(t, np.degrees(cfg.rpy[:, 0]), label="roll")
        ax.plot(t, np.degrees(cfg.rpy[:, 1]), label="pitch")
        ax.set_ylabel("deg")
        ax.set_title(f"trajectory {name}: platform roll and pitch", fontsize=9)
        ax.legend(fontsize=7, loc="upper right")
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    return _png(fig), "Fig. 6 analogue: the test trajectories (eq. 15, nH = 11) and the tilt they give the platform."


def _fig8() -> tuple[bytes | None, str]:
    """Force prediction error against the number of parameters, from the identified models' provenance."""
    import tomllib

    root = Path(__file__).resolve().parents[2] / "models" / "identified"
    curves = {}
    for p in ("1", "2", "3"):
        f = root / f"prototype{p}" / "complete.toml"
        if not f.is_file():
            continue
        prov = tomllib.loads(f.read_text()).get("provenance", {})
        sizes = prov.get("reduction_sizes") or prov.get("n_parameters_per_step")
        err = prov.get("validation_error") or prov.get("reduction_validation_error")
        if isinstance(sizes, list) and isinstance(err, list) and len(sizes) == len(err) and sizes:
            curves[p] = (np.array(sizes, float), np.array(err, float))
    if not curves:
        pngs = [root / f"prototype{p}" / "fig8.png" for p in ("1", "2", "3")]
        pngs = [f for f in pngs if f.is_file()]
        if pngs:  # the identification's own figures (workbench identify writes fig8.png beside the models)
            return [f.read_bytes() for f in pngs], ("Figures written by `workbench identify` beside the committed "
                                                    "models: " + ", ".join(str(f.relative_to(root.parent.parent))
                                                                          for f in pngs))
        return None, "not available: no identified models with a reduction curve in models/identified/"
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 3.6))
    for p, (n, e) in curves.items():
        ax.plot(n, 100 * e if e.max() < 1.5 else e, "o-", ms=3, label=f"Prototype {p}")
    ax.set_xlabel("number of parameters")
    ax.set_ylabel("relative force error (%)")
    ax.invert_xaxis()
    ax.legend(fontsize=8)
    ax.set_title("Fig. 8 analogue: held-out force prediction error along the reduction")
    return _png(fig), "Relative RMS force prediction error on the held-out trajectory at each reduction step."


def _fig9(batch) -> tuple[bytes | None, str]:
    protos = sorted({o.coords.get("prototype", "") for o in batch.outcomes}, key=_sort_key)
    trajs = sorted({o.coords.get("trajectory", "") for o in batch.outcomes}, key=_sort_key)
    for p in reversed(protos):
        for t in reversed(trajs):
            seed = None
            a = _pick(batch.outcomes, prototype=p, trajectory=t, model="complete")
            if a is not None:
                seed = a.coords.get("seed")
                b = _pick(batch.outcomes, prototype=p, trajectory=t, model="reduced", seed=seed) if seed else \
                    _pick(batch.outcomes, prototype=p, trajectory=t, model="reduced")
                if b is not None:
                    break
        else:
            continue
        break
    else:
        return None, "needs an ok run of both Model 1 and Model 2 for one prototype and trajectory"
    plt = _plt()
    fig, ax = plt.subplots(figsize=(9, 3.6))
    for o, label in ((a, _MODEL_LABEL["complete"]), (b, _MODEL_LABEL["reduced"])):
        tt, cols = read_results_csv(batch.out_dir / "runs" / o.run_id / "results.csv")
        ax.plot(tt, np.abs(cols["plant.q1"] - cols["traj.qd1"]) * 1000, lw=1, label=label)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("|q1 - qd1| (mm)")
    ax.legend(fontsize=8)
    ax.set_title(f"Fig. 9 analogue: joint 1 absolute error, prototype {p}, trajectory {t}"
                 + (f", seed {seed}" if seed else ""))
    return _png(fig), f"Runs {a.run_id} and {b.run_id}."


# -- tables from models -----------------------------------------------------------------------------


def _identified(p: str, kind: str):
    from workbench.robot.model import load_model

    f = Path(__file__).resolve().parents[2] / "models" / "identified" / f"prototype{p}" / f"{kind}.toml"
    return load_model(f) if f.is_file() else None


def _ops_rows(protos: list[str]) -> tuple[list[str], list[list[str]], str]:
    from workbench.batch.opcount import TERMS, count_model
    from workbench.batch.paper_data import TABLE_II
    from workbench.robot import load_prototype

    header = ["prototype", "model", "n_parameters", "term", "additions", "multiplications", "functions",
              "us_per_evaluation", "paper_additions", "paper_multiplications"]
    rows = []
    note = ""
    for p in protos:
        for kind in ("complete", "reduced"):
            m = _identified(p, kind)
            if m is None:
                note = "identified models missing for some prototypes (models/identified/prototypeN/)"
                continue
            mx = m.expanded()
            mc = count_model(kind, load_prototype(p).geometry, mx.column_indices, mx.values)
            for term in TERMS:
                c = mc.terms[term]
                pa, pm = TABLE_II[kind][term]
                rows.append([p, kind, str(mc.n_parameters), term, str(c.additions), str(c.multiplications),
                             str(c.functions), f"{c.microseconds:.1f}", str(pa), str(pm)])
    return header, rows, note


def _params_rows(protos: list[str]) -> tuple[list[str], list[list[str]]]:
    from workbench.batch.paper_data import TABLE_VIII
    from workbench.robot.model import format_combination

    header = ["prototype", "parameter", "definition", "value", "std", "std_percent", "true_value"]
    rows = []
    for p in protos:
        m = _identified(p, "reduced")
        if m is None:
            continue
        from workbench.robot import load_prototype

        true = m.true_values(load_prototype(p))
        for j, key in enumerate(m.keys):
            s = m.std[j] if m.std is not None else math.nan
            rows.append([p, key, format_combination(m.combinations[j], 4), _fmt(float(m.values[j]), 5),
                         _fmt(float(s), 3), _fmt(100 * abs(s / m.values[j]) if m.values[j] else math.nan, 3),
                         _fmt(float(true[j]), 5)])
    for d, v, s in TABLE_VIII:
        rows.append(["paper (actual robot)", "", d, _fmt(v), _fmt(s), _fmt(100 * abs(s / v), 3), ""])
    return header, rows


# -- html ----------------------------------------------------------------------------------------------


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


def _html_table(header: list[str], rows: list[list[str]], left: int = 1, group_col: int | None = None) -> str:
    out = ['<div class="wrap"><table><tr>' + "".join(f'<th class="{"l" if k < left else ""}">{html.escape(h.replace("_", " "))}</th>'
                                   for k, h in enumerate(header)) + "</tr>"]
    prev = None
    for r in rows:
        cls = ' class="sep"' if group_col is not None and prev is not None and r[group_col] != prev else ""
        prev = r[group_col] if group_col is not None else None
        out.append(f"<tr{cls}>" + "".join(f'<td class="{"l" if k < left else ""}">{html.escape(v)}</td>'
                                           for k, v in enumerate(r)) + "</tr>")
    return "\n".join(out) + "</table></div>"


def _img(png, caption: str) -> str:
    if png is None:
        return f'<p class="note">{html.escape(caption)}</p>'
    pngs = png if isinstance(png, list) else [png]
    width = "" if len(pngs) == 1 else f' style="width: {96 // len(pngs)}%"'
    return ("".join(f'<img{width} alt="{html.escape(caption)}" src="data:image/png;base64,'
                    f'{base64.b64encode(b).decode()}">' for b in pngs)
            + f'<p class="note">{html.escape(caption)}</p>')


def _finding(cells: list[RMSCell]) -> str:
    by = {(c.prototype, c.trajectory, c.model): c for c in cells}
    lines = []
    for p in sorted({c.prototype for c in cells}, key=_sort_key):
        better = worse = 0
        rels = []
        for t in sorted({c.trajectory for c in cells}, key=_sort_key):
            c1, c2 = by.get((p, t, "complete")), by.get((p, t, "reduced"))
            if c1 and c2:
                rels.append(100 * (c2.mean - c1.mean) / c1.mean)
                if c2.n > 1 and c1.n > 1 and c2.high < c1.low:
                    better += 1
                elif c2.n > 1 and c1.n > 1 and c2.low > c1.high:
                    worse += 1
        if rels:
            nmin = min(c.n for c in cells if c.prototype == p and c.model in ("complete", "reduced"))
            spread = (f"95 % intervals separate in favour of Model 2 on {better}, of Model 1 on {worse} of "
                      f"{len(rels)} trajectories" if nmin > 1 else "one seed per cell: no interval")
            lines.append(f"Prototype {p}: Model 2 vs Model 1 RMS {min(rels):+.1f} % to {max(rels):+.1f} % over the "
                         f"trajectories (mean {np.mean(rels):+.1f} %); {spread}.")
    return "<br>".join(html.escape(x) for x in lines) or "Model 1 and Model 2 are not both in this batch."


def write_report(batch, options: dict | None = None) -> Path:
    """Write summary.csv, the tables and index.html of a batch; return the index path.

    Parameters
    ----------
    batch : BatchResult
    options : dict, optional
        ``{"op_counts": False}`` skips the Table II analogue.
    """
    options = options or {}
    out = Path(batch.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    write_summary_csv(batch, out / "summary.csv")
    cells = rms_table(batch.outcomes)
    settled_v = {}
    for o in batch.outcomes:
        if o.status == "ok":
            try:
                settled_v[o.run_id] = settled_rms_mm(out / "runs" / o.run_id)
            except (OSError, KeyError, ValueError):
                pass
    settled = rms_table(batch.outcomes, settled_v)
    rms_h, rms_r = _rms_rows(cells, settled)
    _write_table(out, "table_rms", rms_h, rms_r)
    protos = sorted({o.coords.get("prototype", "") for o in batch.outcomes if o.coords.get("prototype")},
                    key=_sort_key)
    protos = [p for p in protos if p in ("1", "2", "3")]
    sections = []
    ok = sum(o.status == "ok" for o in batch.outcomes)
    failed = [o for o in batch.outcomes if o.status not in ("ok", "terminated")]  # a termination request is a normal end
    m = batch.matrix
    sections.append(f"<h1>Batch report: {html.escape(m.name)}</h1>"
                    f"<p>{html.escape(m.description)}</p>"
                    f"<p>Matrix <code>{html.escape(str(m.path))}</code>, base scenario "
                    f"<code>{html.escape(str(m.base))}</code>; axes "
                    + ", ".join(f"<b>{html.escape(a.name)}</b> ({', '.join(map(html.escape, a.names))})" for a in m.axes)
                    + f".</p><p><span class='ok'>{ok} ok</span>, <span class='{'fail' if failed else 'ok'}'>"
                    f"{len(failed)} failed</span> of {len(batch.outcomes)} runs ({batch.n_skipped} reused from an "
                    f"earlier call); wall time of this call {batch.wall_time_s:.1f} s. "
                    "Data: <a href='summary.csv'>summary.csv</a>, one folder per run in <code>runs/</code>.</p>")
    sections.append("<h2>Tracking error (Tables V-VII analogue)</h2>"
                    "<p class='note'>RMS tracking error of eq. (16) in mm over the recorded samples of each run; "
                    "mean over noise seeds with the 95 % interval (Student t); the paper's value beside it "
                    "(Tables V-VII); last column: relative difference of Model 2 against Model 1 "
                    "(negative: Model 2 tracks better). Also in table_rms.csv / table_rms.md. "
                    f"The settled columns leave out the first {SETTLE_S:g} s of each run (the loop's start-up "
                    "transient, common to every controller).</p>"
                    f"<p><b>Whole run:</b> {_finding(cells)}<br><b>Settled:</b> {_finding(settled)}</p>"
                    + _html_table(rms_h, rms_r, left=3, group_col=1))
    if options.get("op_counts", True) and protos:
        try:
            oh, orows, note = _ops_rows(protos)
            _write_table(out, "table_ops", oh, orows)
            sections.append("<h2>Cost of the model (Table II analogue)</h2><p class='note'>Additions and "
                            "multiplications of the generated straight-line code for M, C and G (constant folding "
                            "and common subexpressions shared within each term; forward kinematics not counted), "
                            "microseconds per evaluation of that code in Python, and the paper's counts. "
                            + html.escape(note) + "</p>" + _html_table(oh, orows, left=2, group_col=1))
        except Exception as exc:  # a report section must not lose the batch's results
            sections.append(f"<h2>Cost of the model (Table II analogue)</h2><p class='fail'>not computed: "
                            f"{html.escape(str(exc).splitlines()[0] if str(exc) else type(exc).__name__)}</p>")
    if protos:
        ph, prow = _params_rows(protos)
        _write_table(out, "table_params", ph, prow)
        sections.append("<h2>Relevant parameters (Table VIII analogue)</h2><p class='note'>The identified "
                        "reduced models (Model 2) with their standard deviations and the true values computed from "
                        "the prototype's physical parameters; the paper's values for its actual robot last.</p>"
                        + _html_table(ph, prow, left=3, group_col=0))
    sections.append("<h2>Figures</h2>")
    for title, fn in (("Fig. 5: force of the virtual prototype against the models", lambda: _fig5(batch)),
                      ("Fig. 6: test trajectories", lambda: _fig6(batch)),
                      ("Fig. 8: prediction error against model size", _fig8),
                      ("Fig. 9: joint error, Model 1 against Model 2", lambda: _fig9(batch))):
        try:
            png, cap = fn()
        except Exception as exc:
            png, cap = None, f"not drawn: {type(exc).__name__}: {exc}"
        sections.append(f"<h3>{html.escape(title)}</h3>" + _img(png, cap))
    if failed:
        sections.append("<h2>Failed runs</h2>" + _html_table(
            ["run", "error"], [[o.run_id, o.error] for o in failed], left=2))
    doc = ("<!DOCTYPE html><html><head><meta charset='utf-8'><title>" + html.escape(m.name)
           + " batch report</title><style>" + _CSS + "</style></head><body>" + "\n".join(sections)
           + "</body></html>\n")
    index = out / "index.html"
    index.write_text(doc)
    return index
