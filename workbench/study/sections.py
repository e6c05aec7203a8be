"""The sections of the study's report: the verdicts, the identifications, Tables V-VIII, the noise sweep.

Each section function returns its HTML and writes its CSV beside the report;
the data are the batch's outcomes (:func:`rms_index`) and the
identifications' summaries.
"""

from __future__ import annotations

import html
import math
from pathlib import Path

import numpy as np

from workbench.batch.run_figures import png_bytes, pyplot
from workbench.study.page import MODEL_LABELS, MODEL_ORDER, fmt, img, num_key, table, write_table_csv
from workbench.study.study_run import ABLATION_AXIS, ABLATION_BASE, IDENTIFIED_MODELS, REIDENTIFIED_MODELS
from workbench.study.verdict import diagnosis, verdict

__all__ = ["mean_ci", "rms_index", "summary_columns", "verdicts_section", "identification_section", "rms_section",
           "sweep_section", "table_viii_section"]


def _t975(n: int) -> float:
    from scipy.stats import t

    return float(t.ppf(0.975, n - 1))


def mean_ci(values: list[float]) -> tuple[float, float, float]:
    a = np.asarray(values, float)
    if a.size == 0:
        return math.nan, math.nan, math.nan
    m = float(a.mean())
    if a.size < 2:
        return m, math.nan, math.nan
    half = _t975(a.size) * float(a.std(ddof=1)) / math.sqrt(a.size)
    return m, m - half, m + half


def rms_index(batch) -> dict[tuple[str, str, str, str, str], float]:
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


def summary_columns(batch, idents, models_root: Path) -> dict[str, dict[str, object]]:
    from workbench.robot.dynamic_model import load_model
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
                from workbench.robot.dynamic_model import true_model
                from workbench.robot.prototype import load_prototype

                sizes[key] = (true_model(load_prototype(p)).size if m == "true"
                              else load_model(true_linear_file(models_root, p)).size)
            n_par[o.run_id] = sizes[key]
        elif m == "pd":
            n_par[o.run_id] = 0
    return {"ident_seed": ident_seed, "n_parameters": n_par, "ident_noise": noise}


def verdicts_section(rms, protos, levels, out: Path, idents=()) -> str:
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
        rows.append([p, fmt(v.paper, 3), fmt(v.mean, 3), fmt(v.low, 3), fmt(v.high, 3), str(v.n_seeds), v.word,
                     d.dominant, fmt(d.model1_vs_true, 3), fmt(d.class_ratio, 3), fmt(d.estimate_ratio, 3)])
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
    write_table_csv(out / "verdict.csv", ["prototype", "paper_percent", "mean_percent", "ci95_low", "ci95_high", "n_seeds",
                                     "verdict", "dominant", "model1_over_true", "class_ratio", "estimate_ratio"], rows)
    rule = ("Rule, fixed before the data (workbench/study/verdict.py): per identification seed, the mean over the "
            "test trajectories of 100 (RMS<sub>2</sub> - RMS<sub>1</sub>) / RMS<sub>1</sub>; over the seeds, its "
            "mean and Student 95 % interval. <b>Confirmed</b> when the interval lies below 0, <b>refuted</b> when "
            "it lies at or above 0, <b>inconclusive</b> otherwise. The verdict judges the direction of the claim; "
            "the size is beside the paper's. A seed re-identifies both models from independently noised "
            f"experiments and seeds the loop's sensor noise. Identification noise level {html.escape(level)}.")
    return "<h2>Verdict</h2><div class='verdicts'>" + "".join(blocks) + f"</div><p class='note'>{rule}</p>"


def _kept_list(rows: list[list[str]]) -> str:
    """The last column of the identification rows (Model 2's parameters) as a list below the table: it wraps as text."""
    items = "".join(f"<li>Prototype {html.escape(r[0])}, noise level {html.escape(r[1])}, seed {html.escape(r[2])} "
                    f"({html.escape(r[4])}): {html.escape(r[-1])}</li>" for r in rows)
    return f"<p class='note'>Model 2 keeps:</p><ul class='keeps'>{items}</ul>" if rows else ""


def identification_section(idents, out: Path, rms=None) -> str:
    rows = []
    for s in idents:
        if not s.simplify:
            continue
        ev = s.least_eigenvalue
        rows.append([s.prototype, s.level, str(s.seed), str(s.complete_size), str(s.reduced_size),
                     "yes" if s.feasible_found else "no (closest set)", "yes" if s.complete_feasible else "no",
                     fmt(ev.get("complete"), 4), fmt(ev.get("reduced"), 4), fmt(ev.get("true"), 4),
                     fmt(s.held_out_rms_n[0], 4), fmt(s.held_out_rms_n[1], 4), fmt(s.wall_time_s, 3),
                     " ".join(s.reduced_keys)])
    header = ["prototype", "noise level", "seed", "Model 1 size", "Model 2 size", "feasible set found",
              "Model 1 feasible", "min eig M-diag(J) Model 1 (kg)", "Model 2 (kg)", "true (kg)",
              "held-out force RMS Model 1 (N)", "Model 2 (N)", "time (s)", "Model 2 keeps"]
    write_table_csv(out / "identification.csv", header, rows)
    rms = rms or {}
    nosimp = {(s.prototype, s.seed) for s in idents if not s.simplify and s.level == "1"}
    srows = []
    for p, seed in sorted(nosimp, key=lambda k: (num_key(k[0]), k[1])):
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
                track.append(fmt(float(np.mean(v)), 4) if v else "-")
            srows.append([p, "on" if flag else "off", str(s.seed), str(s.complete_size), str(s.reduced_size),
                          *track, fmt(s.held_out_rms_n[0], 4), fmt(s.held_out_rms_n[1], 4)])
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
            + table(header[:-1], [r[:-1] for r in rows], left=3) + _kept_list(rows))
    if srows:  # only a matrix that identifies without the simplification too (the paper's) has this table
        text += ("<h3>The simplification step (symmetric legs, straight rods)</h3><p class='note'>Parameter counts, "
              "tracking RMS error (eq. 16, mean over the test trajectories) and the held-out force prediction "
              "(RMS error against the plant's exact forces on the held-out run), with and without it, noise "
              "level 1, one seed.</p>"
            + table(["prototype", "simplification", "seed", "Model 1 size", "Model 2 size",
                      "Model 1 tracking (mm)", "Model 2 tracking (mm)", "Model 1 force RMS (N)",
                      "Model 2 force RMS (N)"], srows, left=3))
    return text


def rms_section(rms, protos, level, out: Path) -> str:
    from workbench.study.paper_data import RMS_TABLES

    parts, csv_rows = [], []
    trajs = sorted({k[3] for k in rms}, key=num_key)
    for p in protos:
        tno = {"1": "V", "2": "VI", "3": "VII", "rig": "IX"}.get(p, "")
        cells = {}
        for (pp, lv, m, t, s), v in rms.items():
            if pp == p and lv == level:
                cells.setdefault((m, t), []).append(v)
        header = ["model"] + [f"traj {t}" for t in trajs]
        rows = []
        for m in [x for x in MODEL_ORDER if any((x, t) in cells for t in trajs)]:
            r = [MODEL_LABELS.get(m, m)]
            for t in trajs:
                mean, lo, hi = mean_ci(cells.get((m, t), []))
                paper = RMS_TABLES.get(p, {}).get(m, (None,) * 4)
                pv = paper[int(t) - 1] if t.isdigit() and 0 < int(t) <= len(paper) else None
                txt = fmt(mean, 4) + (f" [{fmt(lo, 3)}, {fmt(hi, 3)}]" if math.isfinite(lo) else "")
                if pv is not None:
                    txt += f" (paper {pv:.4g})"
                r.append(txt)
                csv_rows.append([p, level, m, t, str(len(cells.get((m, t), []))), fmt(mean, 6), fmt(lo, 6), fmt(hi, 6),
                                 fmt(pv, 6) if pv is not None else ""])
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
                     + table(header, rows))
    write_table_csv(out / "table_rms.csv", ["prototype", "ident_noise", "model", "trajectory", "n", "rms_mean_mm",
                                       "ci95_low_mm", "ci95_high_mm", "paper_mm"], csv_rows)
    return "<h2>Tracking error (Tables V-VII)</h2>" + "".join(parts)


def sweep_section(rms, idents, protos, levels, out: Path) -> str:
    if len(levels) < 2:
        return ""
    plt = pyplot()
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
            mean, lo, hi = mean_ci(ratio)
            means.append(mean), lows.append(lo), highs.append(hi)
            sz = [s.reduced_size for s in idents if s.prototype == p and s.level == lv and s.simplify]
            sizes.append(float(np.mean(sz)) if sz else math.nan)
            rows.append([p, lv, str(v.n_seeds), fmt(mean, 4), fmt(lo, 4), fmt(hi, 4), v.word, fmt(sizes[-1], 3),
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
    write_table_csv(out / "noise_sweep.csv", header, rows)
    return ("<h2>When does the relevant-parameter model win? (noise sweep)</h2><p class='note'>The identification "
            "is repeated at several levels of the measurement chain (encoder step, current noise and offset scaled "
            "together); below 1 Model 2 tracks better.</p>"
            + img(png_bytes(fig), "Model 2 / Model 1 RMS ratio and Model 2's size against the identification noise level",
                   "noise_sweep.png", out) + table(header, rows, left=2))


def table_viii_section(idents, models_root: Path, protos) -> str:
    from workbench.fmu.controller_interface import column_unit
    from workbench.robot.dynamic_model import load_model
    from workbench.robot.prototype import load_prototype
    from workbench.study.paper_data import TABLE_VIII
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
        from workbench.robot.dynamic_model import format_combination

        for j, key in enumerate(m.keys):
            sd = m.std[j] if m.std is not None else math.nan
            rows.append([f"{p} (seed {seeds[0]})", key, format_combination(m.combinations[j], 4), column_unit(m.columns[j]),
                         fmt(float(m.values[j]), 5), fmt(float(sd), 3),
                         fmt(100 * abs(sd / m.values[j]), 3) if m.values[j] else "-", fmt(float(true[j]), 5)])
    for d, v, s in TABLE_VIII:
        rows.append(["paper (actual robot)", "", d, "", fmt(v, 5), fmt(s, 3), fmt(100 * abs(s / v), 3), ""])
    return ("<h2>Relevant parameters (Table VIII analogue)</h2><p class='note'>Model 2 of the first seed per "
            "prototype: each parameter, the standard parameters it combines (their names as in "
            "workbench/robot/dynamics.py: m, mx.. Izz per body 1-7, J, Fc, Fv per joint), its unit, value and "
            "standard deviation, and the true value computed from the prototype file (the rig: its nominal data "
            "with the payload; friction at the Stribeck law's high-speed asymptote, ripple and elasticity have no "
            "counterpart in the model).</p>"
            + table(["prototype", "parameter", "combines", "unit", "value", "std", "std %", "true value"], rows, left=3))

