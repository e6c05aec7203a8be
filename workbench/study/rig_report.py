"""The rig's sections of the study report: Section V's path errors, Fig. 5 on the rig, and the effect ablation.

:func:`rig_sections` returns the HTML of what the paper's Section V reports
beyond Tables VIII and IX (which the general report writes for the rig as
for any prototype, with Table IX beside): the path error (the maximum
Cartesian error of the platform, forward kinematics of the true slider
positions against the desired ones) beside the paper's 2 mm and 3.5 mm, a
Fig. 5 analogue (actuator 1's force on Prototype 3 and on the rig, same
trajectory and controller) and the ablation table (each rig effect off in
turn; ``effects`` axis of ``scenarios/rig/matrix.toml``). It also writes
``path_error.csv`` and ``ablation.csv``.
"""

from __future__ import annotations

import html
import math
from pathlib import Path

import numpy as np

__all__ = ["EFFECT_LABELS", "path_error_mm", "rig_sections"]

#: The ablation axis's values, in the order of the table, and what each switches off.
EFFECT_LABELS = {
    "all": "none off (the whole rig)",
    "elasticity": "elastic transmission",
    "lag": "current-loop lag",
    "saturation": "current limit (peak force, i^2 t fold-back)",
    "quantisation": "quantisation (encoder counts and command)",
    "delay": "computation delay",
    "ripple": "friction ripple",
    "payload": "payload",
    "none": "every effect (the rig is Prototype 3)",
}


def path_error_mm(geometry, q: np.ndarray, qd: np.ndarray) -> float:
    """Maximum over samples of the distance (mm) between the platform centroids at ``q`` and at ``qd`` (N, 3)."""
    from workbench.robot import kinematics as kin

    a = kin.forward_kinematics(geometry, np.asarray(q, float)).centroid
    b = kin.forward_kinematics(geometry, np.asarray(qd, float)).centroid
    return float(1e3 * np.max(np.linalg.norm(a - b, axis=1)))


def _outcomes(batch, **want):
    from workbench.study.study_run import ABLATION_AXIS, ABLATION_BASE

    for o in batch.outcomes:
        if o.status != "ok":
            continue
        c = dict(o.coords)
        c.setdefault(ABLATION_AXIS, ABLATION_BASE)
        if all(c.get(k, "") == v for k, v in want.items()):
            yield o


def _columns(batch, o, names):
    from workbench.batch.run_figures import read_results_csv

    t, cols = read_results_csv(Path(batch.out_dir) / "runs" / o.run_id / "results.csv")
    if not all(n in cols for n in names):
        return t, None
    return t, cols


def _path_errors(batch, geometry, out: Path, helpers) -> str:
    from workbench.study.paper_data import PATH_ERRORS_MM

    _f, _table, _write_csv, labels = helpers
    need = [f"plant.q{i}" for i in (1, 2, 3)] + [f"traj.qd{i}" for i in (1, 2, 3)]
    cells: dict[tuple[str, str], list[float]] = {}
    csv_rows = []
    for o in _outcomes(batch, prototype="rig", effects="all"):
        m = o.coords.get("model", "")
        _, cols = _columns(batch, o, need)
        if cols is None:
            continue
        q = np.column_stack([cols[f"plant.q{i}"] for i in (1, 2, 3)])
        qd = np.column_stack([cols[f"traj.qd{i}"] for i in (1, 2, 3)])
        e = path_error_mm(geometry, q, qd)
        cells.setdefault((m, o.coords.get("trajectory", "")), []).append(e)
        csv_rows.append([o.run_id, m, o.coords.get("trajectory", ""), o.coords.get("seed", ""), _f(e, 6)])
    _write_csv(out / "path_error.csv", ["run", "model", "trajectory", "seed", "path_error_mm"], csv_rows)
    if not cells:
        return "<p class='note'>Path error: no ok rig runs record plant.q and traj.qd.</p>"
    trajs = sorted({t for _, t in cells}, key=lambda x: (len(x), x))
    rows = []
    for m in ("complete", "reduced", "consistent", "true", "true-linear", "pd"):
        if not any((m, t) in cells for t in trajs):
            continue
        per = [float(np.mean(cells[(m, t)])) if (m, t) in cells else math.nan for t in trajs]
        worst = max((max(cells[(m, t)]) for t in trajs if (m, t) in cells), default=math.nan)
        paper = PATH_ERRORS_MM.get(m)
        rows.append([labels.get(m, m), *[_f(x, 3) for x in per], _f(worst, 3),
                     f"within {paper:g}" if paper is not None else ""])
    return ("<h3>Path error (Section V)</h3><p class='note'>Maximum Cartesian error of the platform (mm): the "
            "distance between the platform centroid by forward kinematics of the true slider positions (plant.q, "
            "the positions eq. 16 uses; the encoders read them within the spring deflection and a count, a few "
            "um) and of the desired ones, maximum over the run (200 Hz samples). Per trajectory the mean over "
            "seeds; then the largest of any run. The paper: Model 2 within 2 mm, Model 1 within 3.5 mm, "
            "\"further tests\" on the actual robot.</p>"
            + _table(["model", *[f"traj {t}" for t in trajs], "largest (mm)", "paper (mm)"], rows))


def _fig5_rig(batch, helpers) -> tuple[bytes | None, str]:
    from workbench.batch.run_figures import pyplot as _plt

    need = ["drive.f1", "ctrl.tau1"]
    pair = []
    for eff in ("none", "all"):
        o = next(iter(_outcomes(batch, prototype="rig", model="true", effects=eff, trajectory="1")), None)
        if o is None:
            return None, "Fig. 5 analogue (Section V): needs the nominal PD+ runs on trajectory 1 with effects none and all"
        t, cols = _columns(batch, o, need)
        if cols is None:
            return None, f"Fig. 5 analogue: run {o.run_id} does not record {', '.join(need)}"
        pair.append((o, t, cols))
    plt = _plt()
    fig, (ax, ax2) = plt.subplots(2, 1, figsize=(13, 6), sharex=True, gridspec_kw={"height_ratios": [2, 1]})
    (o0, t0, c0), (o1, t1, c1) = pair
    ax.plot(t0, c0["drive.f1"], color="k", lw=2.0, label="Prototype 3 (the rig with every effect off)")
    ax.plot(t1, c1["drive.f1"], color="tab:orange", lw=1.0, label="the rig (drive output, applied force)")
    n = min(len(t0), len(t1))
    ax2.plot(t1[:n], c1["drive.f1"][:n] - c0["drive.f1"][:n], color="tab:orange", lw=0.9, label="rig - Prototype 3")
    ax.set_ylabel("actuator 1 force (N)")
    ax2.set_ylabel("difference (N)")
    ax2.set_xlabel("time (s)")
    for a in (ax, ax2):
        a.grid(alpha=0.3)
        a.legend(fontsize=8, loc="upper right")
    ax.set_title("Fig. 5 analogue (Section V): actuator 1, PD+ with the nominal model, test trajectory 1", fontsize=10)
    d = c1["drive.f1"][:n] - c0["drive.f1"][:n]
    return _png(fig), (f"Runs {o0.run_id} and {o1.run_id}: the force applied to slider 1 on Prototype 3 and on the "
                       f"rig, same trajectory and controller (the paper compares the virtual and the actual robot so). "
                       f"Difference rig - Prototype 3: mean {np.mean(d):.3g} N, RMS {np.sqrt(np.mean(d ** 2)):.3g} N, "
                       f"largest {np.max(np.abs(d)):.3g} N (force range of Prototype 3: {np.ptp(c0['drive.f1']):.4g} N).")


def _png(fig) -> bytes:
    from workbench.batch.run_figures import png_bytes as png

    return png(fig)


def _ablation(batch, out: Path, helpers, ablation_idents=()) -> str:
    """Both ablation tables: over every trajectory, and over those on which the drives' current limit does not act."""
    cells = _ablation_cells(batch)
    if not cells:
        return ""
    trajs = sorted({k[2] for k in cells if k[0] == "all"}, key=lambda x: (len(x), x))
    seeds = sorted({k[3] for k in cells if k[0] not in ("all",)}, key=lambda x: (len(x), x))
    # a trajectory is free of the current limit when switching the limit off changes both models' RMS by
    # less than 1 % on every ablation seed
    free = [t for t in trajs if all((("saturation", m, t, s) in cells and ("all", m, t, s) in cells
                                     and abs(cells[("saturation", m, t, s)] / cells[("all", m, t, s)] - 1) < 0.01)
                                    for m in ("complete", "reduced") for s in seeds)]
    html_all = _ablation_table(cells, trajs, seeds, out, helpers, ablation_idents, write=True)
    if not html_all:
        return ""
    n = len(seeds)
    intro = ("<h2>Effect ablation (issue 16, item 4)</h2><p class='note'>RMS tracking error of eq. (16), mm, mean over "
             f"the test trajectories and over identification seeds {', '.join(seeds)}, with one rig effect switched "
             "off in turn (and every effect, where the rig is Prototype 3). Beside each mean, the change against the "
             "whole rig: per seed, the relative change of the trajectories' mean RMS, then its mean over the seeds "
             f"with a Student 95 % interval ({n} seeds; an interval that contains 0 says the effect is not told apart "
             "from the spread of the identifications). Two readings. <b>Loop only</b>: the models identified on the "
             "whole rig, run on the rig without the effect: what the effect costs a model that was identified with "
             "it (a model that learned the payload is wrong without it, so removing an effect can raise the error). "
             "<b>Re-identified</b>: the paper's whole procedure on the rig without the effect (identification "
             "experiments and test runs both without it): what the effect costs the procedure. Per trajectory and "
             "seed in ablation.csv.</p>")
    text = intro + f"<h3>Test trajectories {', '.join(trajs)}</h3>" + html_all
    if free and len(free) < len(trajs):
        text += (f"<h3>Trajectories on which the drives' current limit does not act: {', '.join(free)}</h3>"
                 "<p class='note'>Those whose RMS changes by less than 1 % for both models on every seed when the "
                 "limit is switched off.</p>"
                 + _ablation_table(cells, free, seeds, out, helpers, ablation_idents, write=False))
    return text


def _ablation_cells(batch) -> dict:
    """RMS (mm) keyed by (effect off, model, trajectory, seed) for the rig's runs."""
    cells: dict[tuple[str, str, str, str], float] = {}
    for o in _outcomes(batch, prototype="rig"):
        if o.rms_error_mm is None or not math.isfinite(o.rms_error_mm):
            continue
        key = (o.coords.get("effects", "all"), o.coords.get("model", ""), o.coords.get("trajectory", ""),
               o.coords.get("seed", ""))
        cells[key] = float(o.rms_error_mm)
    for (e, m, t, s), v in list(cells.items()):  # the whole procedure on the whole rig is the study's own run
        if e == "all" and m in ("complete", "reduced"):
            cells.setdefault((e, f"{m}-reid", t, s), v)
    return cells


def _mean_interval(values) -> tuple[float, float]:
    """Mean of ``values`` and the half-width of its Student 95 % interval (nan for fewer than 2)."""
    from scipy.stats import t as student

    v = np.asarray([x for x in values if math.isfinite(x)], float)
    if v.size == 0:
        return math.nan, math.nan
    if v.size < 2:
        return float(v.mean()), math.nan
    return float(v.mean()), float(student.ppf(0.975, v.size - 1) * np.std(v, ddof=1) / math.sqrt(v.size))


def _ablation_table(cells, trajs, seeds, out: Path, helpers, ablation_idents, write: bool) -> str:
    _f, _table, _write_csv, labels = helpers
    effects = [e for e in EFFECT_LABELS if any(k[0] == e for k in cells)]
    if len(effects) < 2:
        return ""
    models = [m for m in ("complete", "reduced", "complete-reid", "reduced-reid")
              if any(k[1] == m and k[0] != "all" for k in cells)]

    def per_seed(e, m):
        """Seed -> mean RMS over ``trajs`` (only seeds with every trajectory)."""
        out_ = {}
        for s in seeds:
            v = [cells.get((e, m, t, s)) for t in trajs]
            if v and all(x is not None for x in v):
                out_[s] = float(np.mean(v))
        return out_

    def change(e, m, ref):
        """Mean and half-interval over seeds of 100 (RMS_e - RMS_ref) / RMS_ref."""
        a, b = per_seed(e, m), per_seed(*ref)
        return _mean_interval([100 * (a[s] - b[s]) / b[s] for s in a if s in b and b[s]])

    def pct(mi) -> str:
        m, h = mi
        if not math.isfinite(m):
            return "-"
        return f"{m:+.1f} %" + (f" [{m - h:+.1f}, {m + h:+.1f}]" if math.isfinite(h) else "")

    size: dict[str, set[int]] = {}
    for s in ablation_idents:
        size.setdefault(s.effects, set()).add(s.reduced_size)
    rows, csv_rows = [], []
    for e in effects:
        r = [e, EFFECT_LABELS[e]]
        for m in models:
            v = per_seed(e, m)
            r += [_f(float(np.mean(list(v.values()))) if v else math.nan, 4),
                  pct(change(e, m, ("all", m))) if e != "all" else ""]
            for t in trajs:
                for sd in seeds:
                    if (e, m, t, sd) in cells:
                        csv_rows.append([e, m, t, sd, _f(cells[(e, m, t, sd)], 6)])
        for a, b in (("complete", "reduced"), ("complete-reid", "reduced-reid")):
            if a in models and b in models:
                r.append(pct(change(e, b, (e, a))))
        if "reduced-reid" in models:
            r.append(", ".join(str(x) for x in sorted(size.get(e, ()))) if e != "all" else "")
        rows.append(r)
    if write:
        _write_csv(out / "ablation.csv", ["effect_off", "model", "trajectory", "seed", "rms_mm"], csv_rows)
    single = [e for e in effects if e not in ("all", "none")]
    text = []
    for m in models:
        vals = {e: change(e, m, ("all", m)) for e in single}
        vals = {e: v for e, v in vals.items() if math.isfinite(v[0])}
        if not vals:
            continue
        top = min(vals, key=lambda e: vals[e][0])
        worst = max(vals, key=lambda e: vals[e][0])
        how = "in the loop only" if not m.endswith("-reid") else "in the whole procedure (identified again)"

        def told(mi: tuple[float, float]) -> bool:
            return math.isfinite(mi[1]) and abs(mi[0]) > mi[1]

        text.append(f"{labels.get(m.replace('-reid', ''), m)}, effect off {how}: the {EFFECT_LABELS[top]} lowers the "
                    f"RMS most, {pct(vals[top])}" + ("" if told(vals[top]) else " (not told apart from 0)")
                    + (f"; switching off the {EFFECT_LABELS[worst]} raises it most, {pct(vals[worst])}"
                       + ("" if told(vals[worst]) else " (not told apart from 0)") if vals[worst][0] > 0 else "") + ".")
    head = {"complete": "Model 1, loop only", "reduced": "Model 2, loop only",
            "complete-reid": "Model 1, re-identified", "reduced-reid": "Model 2, re-identified"}
    header = ["effect off", "what"] + sum(([f"{head[m]} RMS (mm)", "vs whole rig [95 %]"] for m in models), [])
    header += [f"Model 2 vs Model 1 ({w}) [95 %]" for a, b, w in (("complete", "reduced", "loop only"),
                                                                  ("complete-reid", "reduced-reid", "re-identified"))
               if a in models and b in models]
    if "reduced-reid" in models:
        header.append("re-identified Model 2 size")
    return _table(header, rows, left=2) + "".join(f"<p>{html.escape(x)}</p>" for x in text)


def rig_sections(batch, out: Path, helpers, ablation_idents=()) -> str:
    """The rig's sections (HTML): path errors, the Fig. 5 analogue of Section V and the ablation.

    ``helpers`` is ``(format, table, write_csv, model_labels)`` of :mod:`.report`;
    ``ablation_idents`` the summaries of the ablation's re-identifications.
    """
    from workbench.robot.prototype import load_prototype
    from workbench.study.page import img as _img

    geometry = load_prototype("rig").geometry
    parts = ["<h2>Section V on the rig</h2><p class='note'>The rig (models/prototypes/rig.toml) stands in for the "
             "paper's actual robot: Prototype 3 with an elastic transmission, drives (lag, current limit, command "
             "quantisation, one-sample delay), motor-side encoders, friction ripple and a payload, each magnitude "
             "from a physical source stated in the file; no value was chosen to bring the errors near Table IX. "
             "Both models are identified on it from its own measurements; the controller knows the nominal data "
             "(Prototype 3's). \"PD+ true model\" on the rig is PD+ with that nominal model.</p>"]
    parts.append(_path_errors(batch, geometry, out, helpers))
    png, cap = _fig5_rig(batch, helpers)
    parts.append("<h3>Fig. 5 analogue: Prototype 3 against the rig</h3>" + _img(png, cap, "fig5_rig.png", out))
    parts.append(_ablation(batch, out, helpers, ablation_idents))
    return "".join(parts)
