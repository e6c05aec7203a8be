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
from workbench.study.study_run import ABLATION_AXIS, ABLATION_BASE, IDENTIFIED_MODELS, REIDENTIFIED_MODELS, model_kind
from workbench.study.verdict import COMPARISONS, diagnosis, verdict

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
            n_par[o.run_id] = by[key].sizes[model_kind(m)]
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


_NAMES = {"complete": "Model 1", "reduced": "Model 2", "consistent": "Model 3 (ours)"}


def verdicts_section(rms, protos, levels, out: Path, idents=()) -> str:
    level = "1" if "1" in levels else levels[0]
    rows, blocks = [], []
    for p in protos:
        sub = {(m, t, s): v for (pp, lv, m, t, s), v in rms.items() if pp == p and lv == level}
        vs = [verdict(p, sub, a, b) for b, a in COMPARISONS]
        v = vs[0]
        means: dict[tuple[str, str], list[float]] = {}
        for (m, t, s), x in sub.items():
            means.setdefault((m, t), []).append(x)
        d = diagnosis(p, {k: float(np.mean(x)) for k, x in means.items()},
                      own="the rig's nominal model (Prototype 3's)" if p == "rig" else "the prototype's own model")
        for c in vs:
            rows.append([p, f"{c.b} vs {c.a}", fmt(c.paper, 3), fmt(c.mean, 3), fmt(c.low, 3), fmt(c.high, 3),
                         str(c.n_seeds), c.word, c.size, d.dominant, fmt(d.model1_vs_true, 3), fmt(d.class_ratio, 3),
                         fmt(d.estimate_ratio, 3)])
        interval = (f"[{v.low:+.2f}, {v.high:+.2f}] %" if math.isfinite(v.low) else "no interval (fewer than 2 seeds)")
        label = "What dominates the error" if v.word == "confirmed" else "Where the claim fails"
        why = f"<p class='why'>{label}: {html.escape(d.text)}</p>" if d.dominant else ""
        mine = [x for x in idents if x.prototype == p and x.level == level and not x.simplify and x.effects == "all"]
        if mine:
            per = ", ".join(f"seed {x.seed}: {x.reduced_size}" if x.feasible_found else f"seed {x.seed}: none"
                            for x in sorted(mine, key=lambda x: x.seed))
            found = sum(x.feasible_found for x in mine)
            why = (f"<p><b>Model 2's size</b> (of {mine[0].complete_size}; the paper: 12 of 28): {per}. A feasible set "
                   f"in {found} of {len(mine)} identifications"
                   + ("" if found == len(mine) else "; a seed without one has no Model 2 and no Model 2 runs, and "
                      "drops out of the comparisons with Model 2") + ".</p>" + why)
        others = "".join(
            f"<p><b>{_NAMES[c.b]} against {_NAMES[c.a]}:</b> {c.mean:+.2f} % over {c.n_seeds} seeds, 95 % interval "
            + (f"[{c.low:+.2f}, {c.high:+.2f}] %" if math.isfinite(c.low) else "none (fewer than 2 seeds)")
            + f": {c.word}.</p>" for c in vs[1:])
        size = f" The size: {v.size} ({v.paper:+.1f} %)." if v.size else ""
        blocks.append(
            f"<div class='verdict {v.word}'><h3>Prototype {html.escape(p)}: <span>{v.word}</span></h3>"
            f"<p><b>The paper:</b> Model 2's RMS lower by {-v.paper:.1f} % ({html.escape(v.claim)}).</p>"
            f"<p><b>Ours, the paper's claim:</b> Model 2 against Model 1 {v.mean:+.2f} % (mean over {v.n_seeds} "
            f"identification seeds of the mean over the test trajectories), 95 % interval {interval}: the direction "
            f"{v.word}.{size}</p>{others}{why}</div>")
    write_table_csv(out / "verdict.csv", ["prototype", "comparison", "paper_percent", "mean_percent", "ci95_low", "ci95_high",
                                     "n_seeds", "verdict", "size", "dominant", "model1_over_true", "class_ratio",
                                     "estimate_ratio"], rows)
    rule = ("Rule, fixed before the data (workbench/study/verdict.py): per identification seed, the mean over the "
            "test trajectories of 100 (RMS<sub>b</sub> - RMS<sub>a</sub>) / RMS<sub>a</sub>; over the seeds, its "
            "mean and Student 95 % interval. <b>Confirmed</b> when the interval lies below 0 (b tracks better), "
            "<b>refuted</b> when it lies at or above 0, <b>inconclusive</b> otherwise: the direction. The size: "
            "<b>agrees in size</b> when the paper's value lies inside the interval, otherwise the interval lies "
            "wholly above or below it. Model 3 is ours (Model 1 at the nearest physically consistent point): the "
            "paper has no value for it. A seed re-identifies the models from independently noised experiments and "
            f"seeds the loop's sensor noise. Identification noise level {html.escape(level)}.")
    return "<h2>Verdict</h2><div class='verdicts'>" + "".join(blocks) + f"</div><p class='note'>{rule}</p>"


def _kept_list(rows: list[list[str]]) -> str:
    """The last column of the identification rows (Model 2's parameters) as a list below the table: it wraps as text."""
    items = "".join(f"<li>Prototype {html.escape(r[0])}, noise level {html.escape(r[1])}, seed {html.escape(r[2])} "
                    f"({html.escape(r[4])}): {html.escape(r[-1])}</li>" for r in rows)
    return f"<p class='note'>Model 2 keeps:</p><ul class='keeps'>{items}</ul>" if rows else ""


def identification_section(idents, out: Path, rms=None) -> str:
    rows = []
    for s in idents:
        if s.simplify:
            continue
        ev = s.least_eigenvalue
        rows.append([s.prototype, s.level, str(s.seed), str(s.complete_size),
                     str(s.reduced_size) if s.feasible_found else "none (floor reached)", str(s.consistent_size),
                     "; ".join(s.complete_checks) or ("holds" if s.complete_feasible else "fails"),
                     fmt(ev.get("complete"), 4), fmt(ev.get("reduced"), 4) if "reduced" in ev else "-",
                     fmt(ev.get("consistent"), 4), fmt(ev.get("true"), 4),
                     fmt(s.held_out_rms_n[0], 4), fmt(s.held_out_rms_n[1], 4), fmt(s.held_out_rms_n[2], 4),
                     fmt(s.wall_time_s, 3), " ".join(s.reduced_keys)])
    header = ["prototype", "noise level", "seed", "Model 1 size", "Model 2 size", "Model 3 size",
              "Model 1 under the loop's check (sign rule; consistent set whose image is Model 1)",
              "min eig M-diag(J) Model 1 (kg)", "Model 2 (kg)", "Model 3 (kg)", "true (kg)",
              "held-out force RMS Model 1 (N)", "Model 2 (N)", "Model 3 (N)", "time (s)", "Model 2 keeps"]
    write_table_csv(out / "identification.csv", header, rows)
    rms = rms or {}
    simp = {(s.prototype, s.seed) for s in idents if s.simplify and s.level == "1"}
    srows = []
    for p, seed in sorted(simp, key=lambda k: (num_key(k[0]), k[1])):
        for flag in (False, True):
            s = next((x for x in idents if x.prototype == p and x.seed == seed and x.level == "1"
                      and x.simplify == flag), None)
            if s is None:
                continue
            suffix = "-simp" if flag else ""
            track = []
            for m in ("complete", "reduced", "consistent"):
                v = [x for (pp, lv, mm, t, sd), x in rms.items() if pp == p and lv == "1" and mm == m + suffix
                     and sd == str(seed)]
                track.append(fmt(float(np.mean(v)), 4) if v else "-")
            srows.append([p, "on" if flag else "off", str(s.seed), str(s.complete_size),
                          str(s.reduced_size) if s.feasible_found else "none", *track,
                          fmt(s.held_out_rms_n[0], 4), fmt(s.held_out_rms_n[1], 4)])
    text = ("<h2>Identification (Fig. 1)</h2><p class='note'>Each row: one identification from the seven "
            "simulated experiments, measured through the drives' chain (encoder quantisation, velocities and "
            "accelerations by filtered differentiation, force from current with noise and the current sensors' "
            "offset, which the same drives' current loops regulate against in the test runs; levels and sources "
            "in models/prototypes/*.toml). Model 1: the 28 base parameters (no symmetry ties) by weighted least "
            "squares. Model 2: the reduction loop of Fig. 1 (remove the worst relative standard deviation until "
            "feasible), feasibility in the paper's sense judged on the kept estimate as identified: the sign rule, "
            "then a physically consistent standard set (pseudo-inertias PSD, masses >= 0.1 kg, J, Fc, Fv >= 0) "
            "whose image equals the kept values, the removed parameters free in that check; the controller sets "
            "them to zero. When the loop reaches one parameter without a feasible set there is no Model 2 for that "
            "seed. Model 3 (ours): Model 1 at the nearest physically consistent point. The column on Model 1 says "
            "which check holds or fails; the least eigenvalue of the rigid-body mass matrix M - diag(J) over 1000 "
            "random workspace poses is a separate check (Model 2's with its removed parameters at zero, as the "
            "controller uses it).</p>"
            + table(header[:-1], [r[:-1] for r in rows], left=3) + _kept_list(rows))
    if srows:  # only a matrix that also identifies with the symmetry ties (the "-simp" runs) has this table
        text += ("<h3>The symmetry ties (symmetric legs, straight rods)</h3><p class='note'>Parameter counts, "
              "tracking RMS error (eq. 16, mean over the test trajectories) and the held-out force prediction "
              "(RMS error against the plant's exact forces on the held-out run), without the ties (the paper's "
              "models) and with them, noise level 1, one seed.</p>"
            + table(["prototype", "ties", "seed", "Model 1 size", "Model 2 size",
                      "Model 1 tracking (mm)", "Model 2 tracking (mm)", "Model 3 tracking (mm)",
                      "Model 1 force RMS (N)", "Model 2 force RMS (N)"], srows, left=3))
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
        for b_, a_ in COMPARISONS[1:]:
            r = [f"{MODEL_LABELS.get(b_, b_)} vs {MODEL_LABELS.get(a_, a_)}"]
            for t in trajs:
                a, b = cells.get((a_, t)), cells.get((b_, t))
                r.append(f"{100 * (np.mean(b) - np.mean(a)) / np.mean(a):+.2f} %" if a and b else "-")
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
    fig, (ax1, ax3, ax2) = plt.subplots(1, 3, figsize=(16, 4.4))
    rows = []
    lv_f = [float(x) for x in levels]
    top = 0
    for p in protos:
        sizes = []
        curves = {}
        for lv in levels:
            sub = {(m, t, s): v for (pp, l2, m, t, s), v in rms.items() if pp == p and l2 == lv}
            mine = [s for s in idents if s.prototype == p and s.level == lv and not s.simplify]
            sz = [s.reduced_size for s in mine if s.feasible_found]
            sizes.append(float(np.mean(sz)) if sz else math.nan)
            for b_, a_ in COMPARISONS[:2]:
                v = verdict(p, sub, a_, b_)
                mean, lo, hi = mean_ci([1 + d / 100 for d in v.per_seed])
                curves.setdefault(b_, []).append((mean, lo, hi))
                rows.append([p, lv, f"{b_} / {a_}", str(v.n_seeds), fmt(mean, 4), fmt(lo, 4), fmt(hi, 4), v.word,
                             v.size, fmt(sizes[-1], 3),
                             " ".join(str(x.reduced_size) if x.feasible_found else "none"
                                      for x in sorted(mine, key=lambda x: x.seed))])
        marker = "os^vD"[protos.index(p) % 5]
        for ax, b_ in ((ax1, "reduced"), (ax3, "consistent")):
            m, lo, hi = (np.array(x, float) for x in zip(*curves[b_]))
            line = ax.plot(lv_f, m, marker + "-", label=f"Prototype {p}")[0]
            ax.fill_between(lv_f, lo, hi, color=line.get_color(), alpha=0.18)
        # equal sizes would hide each other: a thicker, earlier line under a thinner one, distinct markers
        ax2.plot(lv_f, sizes, marker + "-", color=line.get_color(), lw=6 - 2 * protos.index(p) % 5, ms=11 - 3 * (protos.index(p) % 3),
                 label=f"Prototype {p}: Model 2", alpha=0.8)
        full = [s.complete_size for s in idents if s.prototype == p and not s.simplify]
        top = max(top, max(full, default=0))
    ax2.axhline(top, color="0.4", ls="--", lw=1, label=f"Model 1 ({top} parameters)")
    ax2.axhline(12, color="0.4", ls=":", lw=1, label="the paper's Model 2 (12 of 28)")
    ax2.set_ylim(0, top + 3)
    for ax in (ax1, ax3, ax2):
        ax.set_xscale("log")
        ax.set_xticks(lv_f, [f"{x:g}" for x in lv_f])  # the levels run, not decades
        ax.minorticks_off()
        ax.set_xlabel("identification noise level (x encoder step and current noise)")
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
    for ax in (ax1, ax3):
        ax.axhline(1.0, color="k", lw=0.8)
    ax1.set_ylabel("RMS Model 2 / RMS Model 1")
    ax1.set_title("Model 2 / Model 1 (mean, 95 % interval over seeds)", fontsize=10)
    ax3.set_ylabel("RMS Model 3 / RMS Model 1")
    ax3.set_title("Model 3 (ours) / Model 1", fontsize=10)
    ax2.set_ylabel("Model 2 parameters (mean over seeds with one)")
    ax2.set_title("Size of Model 2", fontsize=10)
    fig.tight_layout()
    header = ["prototype", "noise level", "ratio", "seeds", "ratio mean", "ci95 low", "ci95 high", "verdict", "size",
              "Model 2 size", "sizes per seed"]
    write_table_csv(out / "noise_sweep.csv", header, rows)
    return ("<h2>When does the relevant-parameter model win? (noise sweep)</h2><p class='note'>The identification "
            "is repeated at several levels of the measurement chain (encoder step and current noise scaled "
            "together; the current sensors' offset stays at level 1: it belongs to the drives, which also run the "
            "loop); below 1 the model tracks better than Model 1. A seed without a Model 2 ('none') drops out of "
            "the Model 2 ratio.</p>"
            + img(png_bytes(fig), "Model 2 / Model 1 and Model 3 / Model 1 RMS ratios and Model 2's size against the "
                  "identification noise level", "noise_sweep.png", out) + table(header, rows, left=3))


def _paper_rows(geometry) -> list[tuple[str, np.ndarray]]:
    """The paper's Table VIII rows as combinations of our standard parameters (its body numbering is ours)."""
    from workbench.robot import dynamics as dyn

    idx = {n: i for i, n in enumerate(dyn.PARAMETER_NAMES)}

    def vec(terms: dict) -> np.ndarray:
        v = np.zeros(dyn.N_PARAMETERS)
        for k, c in terms.items():
            v[idx[k]] += c
        return v

    s = math.sin(2 * math.pi / 3) * geometry.lm
    m15 = {f"m{i}": 1.0 for i in range(1, 6)}
    return [("my3 - sin(2 pi/3) lm sum_{i=1..5} m_i", vec({"my3": 1.0, **{k: -s for k in m15}})),
            ("sum_{i=1..7} m_i", vec({f"m{i}": 1.0 for i in range(1, 8)})),
            ("Izz7 + lr^2 sum_{i=1..5} m_i", vec({"Izz7": 1.0, **{k: geometry.lr ** 2 for k in m15}}))]


def table_viii_section(idents, models_root: Path, protos) -> str:
    from workbench.robot import dynamics as dyn
    from workbench.robot.dynamic_model import load_model
    from workbench.robot.prototype import load_prototype
    from workbench.study.paper_data import TABLE_VIII
    from workbench.study.identified import IdentificationJob, model_folder

    rows = []
    for p in protos:
        seeds = sorted(s.seed for s in idents if s.prototype == p and s.level == "1" and not s.simplify
                       and s.effects == "all")
        if not seeds:
            continue
        folder = model_folder(models_root, IdentificationJob(p, seeds[0], "1"))
        if not (folder / "complete.toml").is_file():
            continue
        models = {k: load_model(folder / f"{k}.toml") for k in ("complete", "reduced", "consistent")
                  if (folder / f"{k}.toml").is_file()}
        m1 = models["complete"]
        if p == "rig":  # the rig's plant: the nominal data with the payload on the platform
            from workbench.robot.rig import load_rig

            proto = load_rig("rig").plant_prototype()
        else:
            proto = load_prototype(p)
        phi_true = dyn.parameter_vector(proto)
        # a row of the paper is a value of our models when it is a combination of our base parameters:
        # row = a^T mapping (the mapping's rows are the base parameters' combinations); then value = a . beta
        mapping = np.array([[c.get(n, 0.0) for n in dyn.PARAMETER_NAMES] for c in m1.combinations])
        for (d, c), (_, pv, ps) in zip(_paper_rows(proto.geometry), TABLE_VIII):
            a, *_ = np.linalg.lstsq(mapping.T, c, rcond=None)
            ok = np.linalg.norm(mapping.T @ a - c) <= 1e-8 * np.linalg.norm(c)
            cells = []
            for kind in ("complete", "reduced", "consistent"):
                m = models.get(kind)
                if m is None or not ok:
                    cells += ["-", "-"]
                    continue
                full = dict(zip(m.keys, m.values))
                beta = np.array([full.get(k, 0.0) for k in m1.keys])  # removed parameters at zero (Model 2)
                val = float(a @ beta)
                sd = math.nan
                if m.covariance is not None:
                    ak = np.array([a[m1.keys.index(k)] for k in m.keys])
                    sd = float(np.sqrt(max(ak @ m.covariance @ ak, 0.0)))
                cells += [fmt(val, 5), fmt(100 * sd / abs(val), 3) if val and math.isfinite(sd) else "-"]
            rows.append([f"{p} (seed {seeds[0]})", d, "yes" if ok else "no", *cells, fmt(float(c @ phi_true), 5),
                         fmt(pv, 5), fmt(ps, 3)])
    return ("<h2>Relevant parameters (Table VIII analogue)</h2><p class='note'>The paper's three rows (the actual "
            "robot's relevant parameters, its body numbering: sliders 1, 4, 6, rods 2, 5, 7, platform 3), each "
            "computed from our models of the first seed per prototype when it is a combination of our base "
            "parameters (\"identifiable\"; Model 2 with its removed parameters at zero), with its standard "
            "deviation as a percentage of the value (the paper's \"percentage deviation\", from the model's "
            "covariance), and the true value from the prototype file (the rig: its nominal data with the "
            "payload).</p>"
            + table(["prototype", "parameter (the paper's)", "identifiable", "Model 1", "std %", "Model 2", "std %",
                     "Model 3 (ours)", "std %", "true value", "paper (actual robot)", "paper std %"], rows, left=2))


