"""The study's report: the verdicts first, then the paper's tables and figures beside ours.

:func:`write_study_report` writes into the batch folder:

* ``summary.csv``: one row per run (the batch columns, then ``ident_seed``,
  ``n_parameters`` and ``ident_noise``);
* ``verdict.csv``, ``identification.csv``, ``table_rms.csv`` and, for a
  noise sweep, ``noise_sweep.csv``;
* ``index.html``, self-contained (figures embedded): the verdict per
  prototype (:mod:`.verdict`), the identifications (Model 2's size and
  parameters per seed, feasibility, least eigenvalues of ``M - diag(J)``,
  the simplification's effect), Tables V-VII, the noise sweep, Tables VIII
  and II, Figs. 4, 5, 8, 9, and a footer with the commit, the package
  versions and the date. Paths are written relative to the repository or
  the report, never as the machine's absolute paths.
"""

from __future__ import annotations

import base64
import csv
import datetime
import html
import io
import math
from pathlib import Path

import numpy as np

from workbench.batch.report import read_results_csv, write_summary_csv
from workbench.study.run import ABLATION_AXIS, ABLATION_BASE, IDENTIFIED_MODELS, REIDENTIFIED_MODELS
from workbench.study.verdict import diagnosis, verdict

__all__ = ["write_study_report", "figure_prototype", "MODEL_LABELS"]

MODEL_LABELS = {"complete": "Model 1 (complete)", "reduced": "Model 2 (relevant)",
                "complete-nosimp": "Model 1, not simplified", "reduced-nosimp": "Model 2, not simplified",
                "true": "PD+ true model", "true-linear": "PD+ true parameters, linear friction", "pd": "PD",
                "complete-reid": "Model 1 identified without the effect",
                "reduced-reid": "Model 2 identified without the effect"}
_ORDER = ("complete", "reduced", "complete-nosimp", "reduced-nosimp", "true", "true-linear", "pd", "complete-reid",
          "reduced-reid")
_REPO = Path(__file__).resolve().parents[2]


def _num(text: str):
    try:
        return (0, float(text), "")
    except ValueError:
        return (1, 0.0, text)


def _f(v, digits: int = 4) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return f"{v:.{digits}g}"


def _rel(path: Path) -> str:
    """A path as the report may show it: relative to the repository, else its name."""
    try:
        return str(Path(path).resolve().relative_to(_REPO))
    except ValueError:
        return Path(path).name


def _png(fig) -> bytes:
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    return buf.getvalue()


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _img(png: bytes | None, caption: str, name: str, out: Path) -> str:
    if png is None:
        return f"<p class='note'>{html.escape(caption)}</p>"
    (out / name).write_bytes(png)
    return (f"<figure><img alt='{html.escape(caption)}' src='data:image/png;base64,{base64.b64encode(png).decode()}'>"
            f"<figcaption>{html.escape(caption)} ({html.escape(name)})</figcaption></figure>")


def _table(header: list[str], rows: list[list[str]], left: int = 1) -> str:
    h = "".join(f"<th class='{'l' if k < left else ''}'>{html.escape(x)}</th>" for k, x in enumerate(header))
    body = "".join("<tr>" + "".join(f"<td class='{'l' if k < left else ''}'>{html.escape(x)}</td>"
                                    for k, x in enumerate(r)) + "</tr>" for r in rows)
    return f"<div class='wrap'><table><tr>{h}</tr>{body}</table></div>"


def _write_csv(path: Path, header: list[str], rows: list[list[str]]) -> None:
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(header)
        w.writerows(rows)


def _t975(n: int) -> float:
    from scipy.stats import t

    return float(t.ppf(0.975, n - 1))


def _mean_ci(values: list[float]) -> tuple[float, float, float]:
    a = np.asarray(values, float)
    if a.size == 0:
        return math.nan, math.nan, math.nan
    m = float(a.mean())
    if a.size < 2:
        return m, math.nan, math.nan
    half = _t975(a.size) * float(a.std(ddof=1)) / math.sqrt(a.size)
    return m, m - half, m + half


# -- data ------------------------------------------------------------------------------------------------


def _rms_index(batch) -> dict[tuple[str, str, str, str, str], float]:
    """(prototype, level, model, trajectory, seed) -> RMS (mm) of the ok runs (of the whole rig, for the rig)."""
    out = {}
    for o in batch.outcomes:
        if o.status != "ok" or o.rms_error_mm is None or not math.isfinite(o.rms_error_mm):
            continue
        c = o.coords
        if c.get(ABLATION_AXIS, ABLATION_BASE) != ABLATION_BASE:  # the rig's ablation: its own section
            continue
        out[(c.get("prototype", ""), c.get("ident_noise", "1"), c.get("model", ""), c.get("trajectory", ""),
             c.get("seed", "0"))] = float(o.rms_error_mm)
    return out


def _summary_columns(batch, idents, models_root: Path) -> dict[str, dict[str, object]]:
    from workbench.robot.model import load_model
    from workbench.study.identified import true_linear_file

    by = {(s.prototype, str(s.seed), s.level, s.simplify, s.effects): s for s in idents}
    ident_seed, n_par, noise = {}, {}, {}
    sizes: dict[str, int] = {}
    for o in batch.outcomes:
        c = o.coords
        m, p, s, lv = c.get("model", ""), c.get("prototype", ""), c.get("seed", "0"), c.get("ident_noise", "1")
        eff = c.get(ABLATION_AXIS, ABLATION_BASE) if m in REIDENTIFIED_MODELS else ABLATION_BASE
        key = (p, s, lv, IDENTIFIED_MODELS.get(m), eff)
        noise[o.run_id] = lv if m in IDENTIFIED_MODELS else ""
        if m in IDENTIFIED_MODELS and key in by:
            ident_seed[o.run_id] = int(s)
            n_par[o.run_id] = by[key].complete_size if m.startswith("complete") else by[key].reduced_size
        elif m in ("true", "true-linear"):
            key = f"{m}:{p}"
            if key not in sizes:
                from workbench.robot.model import true_model
                from workbench.robot.prototype import load_prototype

                sizes[key] = (true_model(load_prototype(p)).size if m == "true"
                              else load_model(true_linear_file(models_root, p)).size)
            n_par[o.run_id] = sizes[key]
        elif m == "pd":
            n_par[o.run_id] = 0
    return {"ident_seed": ident_seed, "n_parameters": n_par, "ident_noise": noise}


# -- sections ----------------------------------------------------------------------------------------------


def _verdicts(rms, protos, levels, out: Path, idents=()) -> str:
    level = "1" if "1" in levels else levels[0]
    rows, blocks = [], []
    for p in protos:
        sub = {(m, t, s): v for (pp, lv, m, t, s), v in rms.items() if pp == p and lv == level}
        v = verdict(p, sub)
        means: dict[tuple[str, str], list[float]] = {}
        for (m, t, s), x in sub.items():
            means.setdefault((m, t), []).append(x)
        d = diagnosis(p, {k: float(np.mean(x)) for k, x in means.items()},
                      own="the rig's nominal model (Prototype 3's)" if p == "rig" else "the prototype's own model")
        rows.append([p, _f(v.paper, 3), _f(v.mean, 3), _f(v.low, 3), _f(v.high, 3), str(v.n_seeds), v.word,
                     d.dominant, _f(d.model1_vs_true, 3), _f(d.class_ratio, 3), _f(d.estimate_ratio, 3)])
        interval = (f"[{v.low:+.2f}, {v.high:+.2f}] %" if math.isfinite(v.low) else "no interval (fewer than 2 seeds)")
        label = "What dominates the error" if v.word == "confirmed" else "Where the claim fails"
        why = f"<p class='why'>{label}: {html.escape(d.text)}</p>" if d.dominant else ""
        mine = [x for x in idents if x.prototype == p and x.level == level and x.simplify]
        if mine:
            sizes = sorted({x.reduced_size for x in mine})
            found = sum(x.feasible_found for x in mine)
            why = (f"<p><b>Model 2's size:</b> {'/'.join(map(str, sizes))} of {mine[0].complete_size} parameters "
                   f"(the paper: 12 of 28); a feasible set found in {found} of {len(mine)} identifications"
                   + ("; Model 2 keeps every parameter and differs from Model 1 only by its physically consistent "
                      "values." if sizes == [mine[0].complete_size] else ".") + "</p>" + why)
        blocks.append(
            f"<div class='verdict {v.word}'><h3>Prototype {html.escape(p)}: <span>{v.word}</span></h3>"
            f"<p><b>The paper:</b> Model 2's RMS lower by {-v.paper:.1f} % ({html.escape(v.claim)}).</p>"
            f"<p><b>Ours:</b> Model 2 against Model 1 {v.mean:+.2f} % (mean over {v.n_seeds} identification seeds "
            f"of the mean over the test trajectories), 95 % interval {interval}.</p>{why}</div>")
    _write_csv(out / "verdict.csv", ["prototype", "paper_percent", "mean_percent", "ci95_low", "ci95_high", "n_seeds",
                                     "verdict", "dominant", "model1_over_true", "class_ratio", "estimate_ratio"], rows)
    rule = ("Rule, fixed before the data (workbench/study/verdict.py): per identification seed, the mean over the "
            "test trajectories of 100 (RMS<sub>2</sub> - RMS<sub>1</sub>) / RMS<sub>1</sub>; over the seeds, its "
            "mean and Student 95 % interval. <b>Confirmed</b> when the interval lies below 0, <b>refuted</b> when "
            "it lies at or above 0, <b>inconclusive</b> otherwise. The verdict judges the direction of the claim; "
            "the size is beside the paper's. A seed re-identifies both models from independently noised "
            f"experiments and seeds the loop's sensor noise. Identification noise level {html.escape(level)}.")
    return "<h2>Verdict</h2><div class='verdicts'>" + "".join(blocks) + f"</div><p class='note'>{rule}</p>"


def _identification_section(idents, out: Path, rms=None) -> str:
    rows = []
    for s in idents:
        if not s.simplify:
            continue
        ev = s.least_eigenvalue
        rows.append([s.prototype, s.level, str(s.seed), str(s.complete_size), str(s.reduced_size),
                     "yes" if s.feasible_found else "no (closest set)", "yes" if s.complete_feasible else "no",
                     _f(ev.get("complete"), 4), _f(ev.get("reduced"), 4), _f(ev.get("true"), 4),
                     _f(s.held_out_rms_n[0], 4), _f(s.held_out_rms_n[1], 4), _f(s.wall_time_s, 3),
                     " ".join(s.reduced_keys)])
    header = ["prototype", "noise level", "seed", "Model 1 size", "Model 2 size", "feasible set found",
              "Model 1 feasible", "min eig M-diag(J) Model 1 (kg)", "Model 2 (kg)", "true (kg)",
              "held-out force RMS Model 1 (N)", "Model 2 (N)", "time (s)", "Model 2 keeps"]
    _write_csv(out / "identification.csv", header, rows)
    rms = rms or {}
    nosimp = {(s.prototype, s.seed) for s in idents if not s.simplify and s.level == "1"}
    srows = []
    for p, seed in sorted(nosimp, key=lambda k: (_num(k[0]), k[1])):
        for flag in (True, False):
            s = next((x for x in idents if x.prototype == p and x.seed == seed and x.level == "1"
                      and x.simplify == flag), None)
            if s is None:
                continue
            suffix = "" if flag else "-nosimp"
            track = []
            for m in ("complete", "reduced"):
                v = [x for (pp, lv, mm, t, sd), x in rms.items() if pp == p and lv == "1" and mm == m + suffix
                     and sd == str(seed)]
                track.append(_f(float(np.mean(v)), 4) if v else "-")
            srows.append([p, "on" if flag else "off", str(s.seed), str(s.complete_size), str(s.reduced_size),
                          *track, _f(s.held_out_rms_n[0], 4), _f(s.held_out_rms_n[1], 4)])
    text = ("<h2>Identification (Fig. 1)</h2><p class='note'>Each row: one identification from the seven "
            "simulated experiments, measured through the drives' chain (encoder quantisation, velocities and "
            "accelerations by filtered differentiation, force from current with noise and offset; levels and "
            "sources in models/prototypes/*.toml). Model 1: the simplified base parameters by weighted least "
            "squares. Model 2: the reduction loop of Fig. 1 (remove the worst relative standard deviation until "
            "feasible) with feasibility in the paper's sense: the removed parameters exactly zero and the kept "
            "ones within 3 standard deviations of a physically consistent set; its values are that consistent "
            "point. When no set is feasible, Model 2 is the set closest to feasible, at its consistent point. "
            "The least eigenvalue of the rigid-body mass matrix M - diag(J) over 1000 random workspace poses is "
            "reported for Model 1, not asserted (the paper finds models above 12 parameters infeasible).</p>"
            + _table(header, rows, left=3)
            + "<h3>The simplification step (symmetric legs, straight rods)</h3><p class='note'>Parameter counts, "
              "tracking RMS error (eq. 16, mean over the test trajectories) and the held-out force prediction "
              "(RMS error against the plant's exact forces on the held-out run), with and without it, noise "
              "level 1, one seed.</p>"
            + _table(["prototype", "simplification", "seed", "Model 1 size", "Model 2 size",
                      "Model 1 tracking (mm)", "Model 2 tracking (mm)", "Model 1 force RMS (N)",
                      "Model 2 force RMS (N)"], srows, left=3))
    return text


def _tables_rms(rms, protos, level, out: Path) -> str:
    from workbench.batch.paper_data import RMS_TABLES

    parts, csv_rows = [], []
    trajs = sorted({k[3] for k in rms}, key=_num)
    for p in protos:
        tno = {"1": "V", "2": "VI", "3": "VII", "rig": "IX"}.get(p, "")
        cells = {}
        for (pp, lv, m, t, s), v in rms.items():
            if pp == p and lv == level:
                cells.setdefault((m, t), []).append(v)
        header = ["model"] + [f"traj {t}" for t in trajs]
        rows = []
        for m in [x for x in _ORDER if any((x, t) in cells for t in trajs)]:
            r = [MODEL_LABELS.get(m, m)]
            for t in trajs:
                mean, lo, hi = _mean_ci(cells.get((m, t), []))
                paper = RMS_TABLES.get(p, {}).get(m, (None,) * 4)
                pv = paper[int(t) - 1] if t.isdigit() and 0 < int(t) <= len(paper) else None
                txt = _f(mean, 4) + (f" [{_f(lo, 3)}, {_f(hi, 3)}]" if math.isfinite(lo) else "")
                if pv is not None:
                    txt += f" (paper {pv:.4g})"
                r.append(txt)
                csv_rows.append([p, level, m, t, str(len(cells.get((m, t), []))), _f(mean, 6), _f(lo, 6), _f(hi, 6),
                                 _f(pv, 6) if pv is not None else ""])
            rows.append(r)
        rel = ["Model 2 vs Model 1"]
        for t in trajs:
            a, b = cells.get(("complete", t)), cells.get(("reduced", t))
            paper = RMS_TABLES.get(p, {})
            pr = ""
            if t.isdigit() and "complete" in paper and 0 < int(t) <= 4:
                c1, c2 = paper["complete"][int(t) - 1], paper["reduced"][int(t) - 1]
                pr = f" (paper {100 * (c2 - c1) / c1:+.1f} %)"
            rel.append((f"{100 * (np.mean(b) - np.mean(a)) / np.mean(a):+.2f} %" if a and b else "-") + pr)
        rows.append(rel)
        note = " The paper's Table VI repeats Table V digit for digit; its text gives 10 % for Prototype 2." if p == "2" else ""
        if p == "rig":
            note = (" The paper's values are Table IX, the actual robot, whose stand-in the rig is; \"PD+ true model\" "
                    "is PD+ with the rig's nominal model (Prototype 3's).")
        parts.append(f"<h3>Prototype {html.escape(p)} (Table {tno} analogue)</h3><p class='note'>RMS tracking error "
                     f"of eq. (16), mm: mean over seeds [95 % interval] (the paper's value).{note}</p>"
                     + _table(header, rows))
    _write_csv(out / "table_rms.csv", ["prototype", "ident_noise", "model", "trajectory", "n", "rms_mean_mm",
                                       "ci95_low_mm", "ci95_high_mm", "paper_mm"], csv_rows)
    return "<h2>Tracking error (Tables V-VII)</h2>" + "".join(parts)


def _sweep(rms, idents, protos, levels, out: Path) -> str:
    if len(levels) < 2:
        return ""
    plt = _plt()
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(13, 4.4))
    rows = []
    lv_f = [float(x) for x in levels]
    top = 0
    for p in protos:
        means, lows, highs, sizes = [], [], [], []
        for lv in levels:
            sub = {(m, t, s): v for (pp, l2, m, t, s), v in rms.items() if pp == p and l2 == lv}
            v = verdict(p, sub)
            ratio = [1 + d / 100 for d in v.per_seed]
            mean, lo, hi = _mean_ci(ratio)
            means.append(mean), lows.append(lo), highs.append(hi)
            sz = [s.reduced_size for s in idents if s.prototype == p and s.level == lv and s.simplify]
            sizes.append(float(np.mean(sz)) if sz else math.nan)
            rows.append([p, lv, str(v.n_seeds), _f(mean, 4), _f(lo, 4), _f(hi, 4), v.word, _f(sizes[-1], 3),
                         " ".join(str(x) for x in sz)])
        m, lo, hi = (np.array(x, float) for x in (means, lows, highs))
        marker = "os^vD"[protos.index(p) % 5]
        line = ax1.plot(lv_f, m, marker + "-", label=f"Prototype {p}")[0]
        ax1.fill_between(lv_f, lo, hi, color=line.get_color(), alpha=0.18)
        # equal sizes would hide each other: a thicker, earlier line under a thinner one, distinct markers
        ax2.plot(lv_f, sizes, marker + "-", color=line.get_color(), lw=6 - 2 * protos.index(p) % 5, ms=11 - 3 * (protos.index(p) % 3),
                 label=f"Prototype {p}: Model 2", alpha=0.8)
        full = [s.complete_size for s in idents if s.prototype == p and s.simplify]
        top = max(top, max(full, default=0))
    ax1.axhline(1.0, color="k", lw=0.8)
    ax2.axhline(top, color="0.4", ls="--", lw=1, label=f"Model 1 ({top} parameters)")
    ax2.axhline(12, color="0.4", ls=":", lw=1, label="the paper's Model 2 (12 of 28)")
    ax2.set_ylim(0, top + 3)
    for ax in (ax1, ax2):
        ax.set_xscale("log")
        ax.set_xlabel("identification noise level (x the measurement chain of models/prototypes)")
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
    ax1.set_ylabel("RMS Model 2 / RMS Model 1")
    ax1.set_title("Model 2 / Model 1 tracking error (mean, 95 % interval over seeds)", fontsize=10)
    ax2.set_ylabel("Model 2 parameters (mean over seeds)")
    ax2.set_title("Size of Model 2", fontsize=10)
    header = ["prototype", "noise level", "seeds", "ratio mean", "ci95 low", "ci95 high", "verdict", "Model 2 size",
              "sizes per seed"]
    _write_csv(out / "noise_sweep.csv", header, rows)
    return ("<h2>When does the relevant-parameter model win? (noise sweep)</h2><p class='note'>The identification "
            "is repeated at several levels of the measurement chain (encoder step, current noise and offset scaled "
            "together); below 1 Model 2 tracks better.</p>"
            + _img(_png(fig), "Model 2 / Model 1 RMS ratio and Model 2's size against the identification noise level",
                   "noise_sweep.png", out) + _table(header, rows, left=2))


def _table_viii(idents, models_root: Path, protos) -> str:
    from workbench.fmu.export import column_unit
    from workbench.robot.model import load_model
    from workbench.robot.prototype import load_prototype
    from workbench.batch.paper_data import TABLE_VIII
    from workbench.study.identified import IdentificationJob, model_folder

    rows = []
    for p in protos:
        seeds = sorted(s.seed for s in idents if s.prototype == p and s.level == "1" and s.simplify)
        if not seeds:
            continue
        f = model_folder(models_root, IdentificationJob(p, seeds[0], "1")) / "reduced.toml"
        if not f.is_file():
            continue
        m = load_model(f)
        if p == "rig":  # the rig's plant: the nominal data with the payload on the platform
            from workbench.robot.rig import load_rig

            true = m.true_values(load_rig("rig").plant_prototype())
        else:
            true = m.true_values(load_prototype(p))
        from workbench.robot.model import format_combination

        for j, key in enumerate(m.keys):
            sd = m.std[j] if m.std is not None else math.nan
            rows.append([f"{p} (seed {seeds[0]})", key, format_combination(m.combinations[j], 4), column_unit(m.columns[j]),
                         _f(float(m.values[j]), 5), _f(float(sd), 3),
                         _f(100 * abs(sd / m.values[j]), 3) if m.values[j] else "-", _f(float(true[j]), 5)])
    for d, v, s in TABLE_VIII:
        rows.append(["paper (actual robot)", "", d, "", _f(v, 5), _f(s, 3), _f(100 * abs(s / v), 3), ""])
    return ("<h2>Relevant parameters (Table VIII analogue)</h2><p class='note'>Model 2 of the first seed per "
            "prototype: each parameter, the standard parameters it combines (their names as in "
            "workbench/robot/dynamics.py: m, mx.. Izz per body 1-7, J, Fc, Fv per joint), its unit, value and "
            "standard deviation, and the true value computed from the prototype file (the rig: its nominal data "
            "with the payload; friction at the Stribeck law's high-speed asymptote, ripple and elasticity have no "
            "counterpart in the model).</p>"
            + _table(["prototype", "parameter", "combines", "unit", "value", "std", "std %", "true value"], rows, left=3))


def _table_ii(idents, models_root: Path, protos) -> str:
    from workbench.batch.opcount import TERMS, count_model
    from workbench.batch.paper_data import TABLE_II
    from workbench.robot.model import load_model
    from workbench.robot.prototype import load_prototype
    from workbench.study.identified import IdentificationJob, model_folder

    # the first prototype with identified models (their size is the same for every prototype of a study)
    p, seed = next(((p, min(s.seed for s in idents if s.prototype == p and s.level == "1" and s.simplify))
                    for p in protos if any(s.prototype == p and s.level == "1" and s.simplify for s in idents)),
                   (None, None))
    if p is None:
        return ""
    folder = model_folder(models_root, IdentificationJob(p, seed, "1"))
    counts = {}
    for kind in ("complete", "reduced"):
        m = load_model(folder / f"{kind}.toml").expanded()
        counts[kind] = count_model(kind, load_prototype(p).geometry, m.column_indices, m.values)
    rows = []
    for term in TERMS:
        r = [term]
        for kind in ("complete", "reduced"):
            c = counts[kind].terms[term]
            pa, pm = TABLE_II[kind][term]
            r += [f"{c.additions} / {c.multiplications}", f"{pa} / {pm}"]
        rows.append(r)
    sizes = f"Model 1 {counts['complete'].n_parameters}, Model 2 {counts['reduced'].n_parameters} parameters"
    return ("<h2>Cost of the model (Table II analogue)</h2><p class='note'>Additions / multiplications of the "
            f"generated straight-line code for M, C and G, Prototype {html.escape(p)}, seed {seed} ({sizes}); "
            "the paper's counts beside (574 against 5998 operations for M + C + G). Our counts depend on how the "
            "expressions are written, so compare Model 1 with Model 2 here, not digit for digit with the paper.</p>"
            + _table(["term", "Model 1 (ours)", "Model 1 (paper)", "Model 2 (ours)", "Model 2 (paper)"], rows))


# -- figures -------------------------------------------------------------------------------------------------


def figure_prototype(prototype, q=(0.30, 0.20, 0.26)) -> bytes:
    """Fig. 4 analogue: the virtual prototype at a pose (rails, sliders, rods, platform), matplotlib 3D."""
    from workbench.robot import kinematics as kin
    from workbench.robot.geometry import radial_axes

    plt = _plt()
    g = prototype.geometry
    cfg = kin.forward_kinematics(g, np.asarray(q, float))
    u = radial_axes()
    s = np.asarray(cfg.joints)[0]
    fig = plt.figure(figsize=(7.5, 7))
    ax = fig.add_subplot(projection="3d")
    lo, hi = g.stroke
    for i in range(3):
        base = g.rb * u[i]
        ax.plot(*np.column_stack([base + [0, 0, lo - 0.05], base + [0, 0, hi + 0.05]]), color="0.35", lw=4,
                solid_capstyle="butt", label="rails" if i == 0 else None)
        b = base + [0, 0, q[i]]
        ax.scatter(*b, s=160, marker="s", color="tab:blue", label="sliders" if i == 0 else None)
        ax.plot(*np.column_stack([b, s[i]]), color="tab:orange", lw=3, label="rods" if i == 0 else None)
    tri = np.vstack([s, s[:1]])
    ax.plot(*tri.T, color="tab:green", lw=2)
    ax.add_collection3d(__import__("mpl_toolkits.mplot3d.art3d", fromlist=["Poly3DCollection"]).Poly3DCollection(
        [s], alpha=0.35, facecolor="tab:green", label="platform"))
    ax.scatter(*s.T, s=40, color="k", label="spherical joints")
    ax.set_xlabel("x (m)"), ax.set_ylabel("y (m)"), ax.set_zlabel("z (m)")
    ax.set_box_aspect((1, 1, 1.6))
    ax.set_title(f"{prototype.name} at q = {', '.join(f'{x:.2f}' for x in q)} m "
                 f"(roll {np.degrees(cfg.rpy[0, 0]):.1f}, pitch {np.degrees(cfg.rpy[0, 1]):.1f} deg)", fontsize=10)
    ax.legend(fontsize=8, loc="upper left")
    return _png(fig)


def _pick(batch, **want):
    want.setdefault(ABLATION_AXIS, ABLATION_BASE)
    defaults = {"ident_noise": "1", ABLATION_AXIS: ABLATION_BASE}
    for o in batch.outcomes:
        if o.status == "ok" and all(o.coords.get(k, defaults.get(k, "")) == v for k, v in want.items()):
            return o
    return None


def _fig5(batch, models_root: Path, protos) -> tuple[bytes | None, str]:
    from workbench.robot.model import load_model
    from workbench.robot.prototype import load_prototype
    from workbench.study.identified import IdentificationJob, model_folder

    p = "3" if "3" in protos else protos[-1]
    o = _pick(batch, prototype=p, model="true")
    if o is None:
        return None, "Fig. 5 analogue: needs an ok run of PD+ with the true model"
    t, cols = read_results_csv(batch.out_dir / "runs" / o.run_id / "results.csv")
    need = [f"plant.q{i}" for i in (1, 2, 3)] + [f"plant.dq{i}" for i in (1, 2, 3)] + ["ctrl.tau1"]
    if not all(n in cols for n in need):
        return None, f"Fig. 5 analogue: run {o.run_id} does not record {', '.join(n for n in need if n not in cols)}"
    proto = load_prototype(p)
    q = np.column_stack([cols[f"plant.q{i}"] for i in (1, 2, 3)])
    dq = np.column_stack([cols[f"plant.dq{i}"] for i in (1, 2, 3)])
    ddq = np.gradient(dq, t, axis=0)
    seed = o.coords.get("seed", "0")
    folder = model_folder(models_root, IdentificationJob(p, int(seed), "1"))
    plt = _plt()
    fig, (ax, ax2) = plt.subplots(2, 1, figsize=(13, 6.5), sharex=True, gridspec_kw={"height_ratios": [2, 1]})
    f_app = cols["ctrl.tau1"]
    ax.plot(t, f_app, color="k", lw=2.2, label="virtual prototype: applied force")
    styles = {"complete": ("tab:red", "--"), "reduced": ("tab:blue", "-")}
    for kind, (color, ls) in styles.items():
        f = folder / f"{kind}.toml"
        if f.is_file():
            pred = load_model(f).forces(proto.geometry, q, dq, ddq)[:, 0]
            ax.plot(t, pred, ls, color=color, lw=1.3, label=f"{MODEL_LABELS[kind]} prediction")
            ax2.plot(t, pred - f_app, ls, color=color, lw=1.1, label=f"{MODEL_LABELS[kind]} - applied")
    steady = f_app[t > t[0] + 0.3]
    if steady.size:
        lo, hi = np.percentile(steady, [0.5, 99.5])
        pad = 0.12 * (hi - lo + 1.0)
        ax.set_ylim(lo - pad, hi + pad)
    ax.set_ylabel("actuator 1 force (N)")
    ax2.set_ylabel("prediction error (N)")
    ax2.set_xlabel("time (s)")
    ax2.axhline(0, color="k", lw=0.6)
    for a in (ax, ax2):
        a.legend(fontsize=8, loc="upper right")
        a.grid(alpha=0.3)
    ax.set_title(f"Fig. 5 analogue: actuator 1 of prototype {p}, trajectory {o.coords.get('trajectory', '')}", fontsize=10)
    return _png(fig), (f"Run {o.run_id}: the force applied to slider 1 against the inverse-dynamics prediction of "
                       f"the seed-{seed} models from the plant's positions and velocities (accelerations by central "
                       "differences); below, each prediction's error.")


def _fig8(idents, protos) -> tuple[bytes | None, str]:
    curves = {}
    for p in protos:
        s = sorted((x for x in idents if x.prototype == p and x.level == "1" and x.simplify), key=lambda x: x.seed)
        if s and s[0].reduction_sizes:
            curves[p] = s[0]
    if not curves:
        return None, "Fig. 8 analogue: no identification summaries"
    plt = _plt()
    fig, ax = plt.subplots(figsize=(13, 4.5))
    for p, s in curves.items():
        line = ax.plot(s.reduction_sizes, 100 * np.array(s.reduction_errors), "o-", ms=4, label=f"Prototype {p}")[0]
        ax.plot([s.reduced_size], [100 * s.held_out_error[1]], "*", ms=14, color=line.get_color(),
                label=f"Prototype {p}: Model 2 ({s.reduced_size} parameters)")
    ax.set_xlabel("number of parameters")
    ax.set_ylabel("held-out relative force error (%)")
    ax.set_yscale("log")
    ax.invert_xaxis()
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8, ncol=2)
    ax.set_title("Fig. 8 analogue: force prediction error along the reduction (first seed per prototype)",
                 fontsize=10)
    return _png(fig), ("Relative RMS force error on the held-out trajectory at each step of the reduction loop "
                       "(estimates against the plant's exact forces); the star is Model 2 at its consistent values.")


def _fig9(batch, protos) -> tuple[bytes | None, str]:
    for p in reversed(protos):
        a = _pick(batch, prototype=p, model="complete")
        if a is None:
            continue
        b = _pick(batch, prototype=p, model="reduced", trajectory=a.coords.get("trajectory", ""),
                  seed=a.coords.get("seed", ""))
        if b is None:
            continue
        plt = _plt()
        fig, ax = plt.subplots(figsize=(13, 4))
        for o, color in ((a, "tab:red"), (b, "tab:blue")):
            tt, cols = read_results_csv(batch.out_dir / "runs" / o.run_id / "results.csv")
            ax.plot(tt, np.abs(cols["plant.q1"] - cols["traj.qd1"]) * 1000, lw=1, color=color,
                    label=MODEL_LABELS[o.coords["model"]])
        ax.set_xlabel("time (s)")
        ax.set_ylabel("|q1 - qd1| (mm)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        ax.set_title(f"Fig. 9 analogue: joint 1 absolute error, prototype {p}, trajectory "
                     f"{a.coords.get('trajectory', '')}, seed {a.coords.get('seed', '')}", fontsize=10)
        return _png(fig), f"Runs {a.run_id} and {b.run_id}."
    return None, "Fig. 9 analogue: needs ok runs of Model 1 and Model 2"


# -- page -----------------------------------------------------------------------------------------------------


_CSS = """
body { font-family: system-ui, -apple-system, 'Segoe UI', sans-serif; margin: 24px auto; max-width: 1240px;
       color: #222; line-height: 1.45; padding: 0 16px; }
h1 { font-size: 1.6em; margin-bottom: 0.2em; } h2 { font-size: 1.25em; margin-top: 1.8em;
       border-bottom: 1px solid #ddd; padding-bottom: 4px; } h3 { font-size: 1.05em; }
table { border-collapse: collapse; margin: 8px 0 12px 0; font-size: 0.8em; }
.wrap { overflow-x: auto; max-width: 100%; }
th, td { border: 1px solid #ccc; padding: 3px 7px; text-align: right; vertical-align: top; }
th { background: #f0f3f7; } td.l, th.l { text-align: left; }
.note { color: #555; font-size: 0.9em; } figure { margin: 10px 0 18px 0; } img { width: 100%; border: 1px solid #eee; }
figcaption { color: #555; font-size: 0.85em; }
.verdicts { display: flex; gap: 12px; flex-wrap: wrap; }
.verdict { flex: 1 1 340px; border: 2px solid #999; border-radius: 6px; padding: 4px 14px; }
.verdict h3 span { text-transform: uppercase; letter-spacing: 0.05em; }
.confirmed { border-color: #17702a; } .confirmed h3 span { color: #17702a; }
.refuted { border-color: #b00020; } .refuted h3 span { color: #b00020; }
.inconclusive { border-color: #b36b00; } .inconclusive h3 span { color: #b36b00; }
.why { background: #fbf6ec; padding: 4px 8px; } footer { margin-top: 2.5em; color: #666; font-size: 0.85em;
       border-top: 1px solid #ddd; padding-top: 8px; }
"""


def _footer() -> str:
    import importlib.metadata as md
    import subprocess

    try:
        commit = subprocess.run(["git", "-C", str(_REPO), "rev-parse", "--short", "HEAD"], capture_output=True,
                                text=True, timeout=5).stdout.strip() or "unknown"
        dirty = subprocess.run(["git", "-C", str(_REPO), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=5).stdout.strip()
        commit += " (with local changes)" if dirty else ""
    except (OSError, subprocess.SubprocessError):
        commit = "unknown"
    vers = []
    for pkg in ("workbench", "numpy", "scipy", "exudyn", "fmpy", "pythonfmu", "cvxpy", "clarabel", "matplotlib"):
        try:
            vers.append(f"{pkg} {md.version(pkg)}")
        except md.PackageNotFoundError:
            vers.append(f"{pkg} absent")
    date = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    return (f"<footer>Commit {html.escape(commit)}; {html.escape(', '.join(vers))}; written {date}.</footer>")


def write_study_report(batch, idents, models_root: str | Path, identification_time_s: float = math.nan) -> Path:
    """Write the study's CSVs, figures and ``index.html`` into the batch folder; return the index path."""
    from workbench.robot.prototype import load_prototype

    out = Path(batch.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    models_root = Path(models_root)
    write_summary_csv(batch, out / "summary.csv", _summary_columns(batch, idents, models_root))
    ablation_idents = [s for s in idents if s.effects != ABLATION_BASE]  # the rig's ablation: its own section
    idents = [s for s in idents if s.effects == ABLATION_BASE]
    rms = _rms_index(batch)
    protos = sorted({o.coords.get("prototype", "") for o in batch.outcomes}, key=_num)
    levels = sorted({k[1] for k in rms} or {"1"}, key=_num)
    level = "1" if "1" in levels else levels[0]
    ok = sum(o.status == "ok" for o in batch.outcomes)
    failed = [o for o in batch.outcomes if o.status != "ok"]
    m = batch.matrix
    seeds = sorted({o.coords.get("seed", "") for o in batch.outcomes}, key=_num)
    parts = [f"<h1>The paper's study: {html.escape(m.name)}</h1>",
             f"<p>{html.escape(m.description)}. Matrix <code>{html.escape(_rel(m.path))}</code>: "
             f"{len(batch.outcomes)} runs ({ok} ok, {len(failed)} failed, {batch.n_skipped} reused), "
             f"prototypes {', '.join(protos)}, seeds {', '.join(seeds)}; identifications "
             f"{identification_time_s:.1f} s, runs {batch.wall_time_s:.1f} s. Data: "
             "<a href='summary.csv'>summary.csv</a>, <a href='verdict.csv'>verdict.csv</a>, "
             "<a href='identification.csv'>identification.csv</a>, <a href='table_rms.csv'>table_rms.csv</a>.</p>"]
    parts.append(_verdicts(rms, protos, levels, out, idents))
    parts.append(_identification_section(idents, out, rms))
    parts.append(_tables_rms(rms, protos, level, out))
    parts.append(_sweep(rms, idents, protos, levels, out))
    for fn in (lambda: _table_viii(idents, models_root, protos), lambda: _table_ii(idents, models_root, protos)):
        parts.append(fn())
    parts.append("<h2>Figures</h2>")
    parts.append("<h3>Fig. 4: the virtual prototype</h3>" + _img(
        figure_prototype(load_prototype(protos[0] if protos else 1)),
        "Fig. 4 analogue: rails, sliders, rods and platform of the Exudyn prototype at a tilted pose", "fig4.png", out))
    png, cap = _fig5(batch, models_root, protos)
    parts.append("<h3>Fig. 5: force of the virtual prototype against the models</h3>" + _img(png, cap, "fig5.png", out))
    png, cap = _fig8(idents, protos)
    parts.append("<h3>Fig. 8: prediction error against model size</h3>" + _img(png, cap, "fig8.png", out))
    png, cap = _fig9(batch, protos)
    parts.append("<h3>Fig. 9: joint error, Model 1 against Model 2</h3>" + _img(png, cap, "fig9.png", out))
    if "rig" in protos:
        from workbench.study.rig_report import rig_sections

        parts.append(rig_sections(batch, out, (_f, _table, _write_csv, MODEL_LABELS), ablation_idents))
    if failed:
        parts.append("<h2>Failed runs</h2>" + _table(["run", "error"], [[o.run_id, o.error] for o in failed], left=2))
    parts.append(_footer())
    doc = ("<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>" + html.escape(m.name)
           + " study</title><style>" + _CSS + "</style></head><body>" + "\n".join(parts) + "</body></html>\n")
    index = out / "index.html"
    index.write_text(doc)
    return index
