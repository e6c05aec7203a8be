"""The robustness study's report: the RMS distribution, the exceedance, the envelope, consistency, sensitivity, failures.

:func:`write_robustness_report` writes into the study's folder
``draws.csv`` (one row per draw), ``sensitivity.csv``, ``robustness.json``
(the figures of :meth:`~workbench.study.robustness_study.RobustnessResult.summary`)
and ``index.html``, self-contained (figures embedded, also written as PNG).
A figure that cannot be drawn is a note with its reason; a draw that failed
is listed with its reason and the others are reported.
"""

from __future__ import annotations

import html
import json
import math
from pathlib import Path

import numpy as np

from workbench.batch.run_figures import drawn, png_bytes, pyplot
from workbench.study.page import CSS, fmt, footer, img, relative, table, write_table_csv

__all__ = ["plot_distribution", "plot_envelope", "plot_sensitivity", "write_robustness_report",
           "distribution_rows", "models_figure", "study_section"]


def plot_distribution(result, ax=None):
    """Histogram of the successful draws' RMS with the median, 5-95 %, nominal, true and threshold; returns the axes."""
    from workbench.tables import axes

    ax = axes(ax, figsize=(7.5, 4.0))
    r = result.rms
    if r.size:
        ax.hist(r, bins=min(30, max(5, r.size // 2)), color="#7aa6d6", edgecolor="#3d6a99", label=f"{r.size} draws")
        q = result.quantiles()
        ax.axvspan(q["p5"], q["p95"], color="#3d6a99", alpha=0.12, label="5-95 %")
        ax.axvline(q["median"], color="#1f3f66", lw=2, label=f"median {q['median']:.4g} mm")
    for x, label, style in ((result.nominal_rms_mm, "nominal", ("k", "--")), (result.true_rms_mm, "true model", ("g", ":")),
                            (result.threshold_mm, "threshold", ("r", "-."))):
        if math.isfinite(x):
            ax.axvline(x, color=style[0], ls=style[1], lw=1.5, label=f"{label} {x:.4g} mm")
    ax.set_xlabel("RMS tracking error of eq. (16) (mm)")
    ax.set_ylabel("draws")
    ax.set_title(f"{result.model.name}: RMS over {len(result.draws)} draws", fontsize=10)
    if ax.get_legend_handles_labels()[0]:  # beside the axes: over them it hides the histogram's tallest bars
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    return ax


def plot_envelope(result) -> bytes:
    """The tracking error over time: median, 5-95 % band and worst over draws, and the nominal run."""
    plt = pyplot()
    env = result.envelope
    fig, ax = plt.subplots(figsize=(12, 4))
    ax.fill_between(env.time, env.low, env.high, color="#3d6a99", alpha=0.25, label="5-95 % of draws")
    ax.plot(env.time, env.median, color="#1f3f66", lw=1.2, label="median")
    ax.plot(env.time, env.worst, color="#b00020", lw=0.8, label="worst (pointwise max)")
    if env.nominal is not None:
        ax.plot(env.time, env.nominal, color="k", lw=0.8, ls="--", label="nominal model")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("tracking error (mm)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("instantaneous error of eq. (16), sqrt(mean over joints of (q - qd)^2)", fontsize=10)
    return png_bytes(fig)


def plot_sensitivity(result, k: int = 12) -> bytes:
    """The RMS change for +/- one standard deviation of the ``k`` parameters that matter most (a tornado chart)."""
    plt = pyplot()
    rows = [r for r in result.sensitivity if math.isfinite(r.step_effect_mm)]
    rows = sorted(rows, key=lambda r: -r.step_effect_mm)[:k][::-1]
    fig, ax = plt.subplots(figsize=(7.5, 0.35 * len(rows) + 1.2))
    y = np.arange(len(rows))
    ax.barh(y - 0.2, [r.delta_plus_mm for r in rows], height=0.4, color="#c0504d", label="+1 std")
    ax.barh(y + 0.2, [r.delta_minus_mm for r in rows], height=0.4, color="#4f81bd", label="-1 std")
    ax.set_yticks(y, [r.key for r in rows])
    ax.axvline(0, color="k", lw=0.8)
    ax.set_xlabel("change of the RMS error from the nominal run (mm)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, axis="x")
    return png_bytes(fig)


def distribution_rows(result) -> list[str]:
    """One table row of a result's distribution: model, parameters, ok/failed, nominal, median, 5-95, worst, P, inconsistent."""
    q = result.quantiles()
    p, lo, hi = result.exceedance()
    return [result.model.name, str(result.model.size), f"{result.n_ok} / {result.n_failed}", fmt(result.nominal_rms_mm),
            fmt(q["median"]), f"{fmt(q['p5'])} - {fmt(q['p95'])}" if result.n_ok else "-", fmt(q["worst"]),
            fmt(result.threshold_mm), f"{fmt(p, 3)} ({fmt(lo, 2)} - {fmt(hi, 2)})" if math.isfinite(p) else "-",
            f"{result.n_inconsistent} ({result.n_projected} projected)"]


DISTRIBUTION_HEADER = ["model", "parameters", "draws ok / failed", "nominal RMS (mm)", "median (mm)", "5-95 % (mm)",
                       "worst (mm)", "threshold (mm)", "P(RMS > threshold) (95 % interval)", "inconsistent"]


def models_figure(results: list, labels: list[str], title: str) -> tuple[bytes | None, str]:
    """The RMS distributions of several models on one figure: a strip of the draws and a box per model."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 0.9 * len(results) + 1.5))
    rng = np.random.default_rng(0)  # the strip's vertical jitter only
    for k, (res, label) in enumerate(zip(results, labels)):
        r = res.rms
        if r.size:
            ax.boxplot([r], positions=[k], orientation="horizontal", widths=0.5, whis=(5, 95), showfliers=False)
            ax.plot(r, k + rng.uniform(-0.18, 0.18, r.size), "o", ms=3, alpha=0.5)
        if math.isfinite(res.nominal_rms_mm):
            ax.plot([res.nominal_rms_mm], [k], "kD", ms=6, label="nominal" if k == 0 else None)
    trues = [r.true_rms_mm for r in results if math.isfinite(r.true_rms_mm)]
    if trues:
        ax.axvline(trues[0], color="g", ls=":", label=f"true model {trues[0]:.4g} mm")
        ax.axvline(2 * trues[0], color="r", ls="-.", label="twice the true model")
    ax.set_yticks(range(len(results)), labels)
    ax.set_xlabel("RMS tracking error of eq. (16) (mm)")
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3, axis="x")
    if ax.get_legend_handles_labels()[0]:  # beside the axes, clear of the strips
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    return png_bytes(fig), (f"{title}: each draw's RMS (dots), the box spans 25-75 % with whiskers at 5 and 95 %, "
                            "the diamond the model as identified")


def _figure(title: str, name: str, out: Path, make) -> str:
    fig = drawn(title, make)
    return f"<h3>{html.escape(title)}</h3>" + img(fig.png, fig.caption, name, out)


def _write_data(result) -> None:
    out = result.out_dir
    write_table_csv(out / "draws.csv", ["draw", "status", "rms_error_mm", "least_eigenvalue_kg", "action", "error",
                                  *result.model.keys],
              [[str(d.index), d.status, repr(d.rms_mm), repr(d.least_eigenvalue), d.action, d.error,
                *(repr(float(v)) for v in d.run_values)] for d in result.draws])
    write_table_csv(out / "sensitivity.csv", ["key", "definition", "value", "std", "rank_correlation", "p_value",
                                        "rms_plus_mm", "rms_minus_mm", "delta_plus_mm", "delta_minus_mm"],
              [[r.key, r.definition, repr(r.value), repr(r.std), repr(r.rank_correlation), repr(r.p_value),
                repr(r.rms_plus_mm), repr(r.rms_minus_mm), repr(r.delta_plus_mm), repr(r.delta_minus_mm)]
               for r in result.sensitivity])

    def clean(v):
        return None if isinstance(v, float) and not math.isfinite(v) else v

    (out / "robustness.json").write_text(json.dumps({k: clean(v) for k, v in result.summary().items()}, indent=2) + "\n")


def _correlated_partners(model) -> list[str]:
    """Per parameter, the other parameter whose estimate is most correlated with it, with the correlation."""
    cov = model.covariance
    if cov is None or model.size < 2:
        return ["-"] * model.size
    d = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(d, d)
    out = []
    for j in range(model.size):
        c = np.where(np.arange(model.size) == j, 0.0, np.nan_to_num(corr[j]))
        k = int(np.argmax(np.abs(c)))
        out.append(f"{model.keys[k]} ({c[k]:+.3f})" if d[j] > 0 and c[k] != 0 else "-")
    return out


def write_robustness_report(result) -> Path:
    """Write ``draws.csv``, ``sensitivity.csv``, ``robustness.json`` and ``index.html``; return the index's path."""
    out = Path(result.out_dir)
    _write_data(result)
    o = result.options
    q = result.quantiles()
    p, lo, hi = result.exceedance()
    m = result.model
    parts = [f"<h1>Robustness of PD+ with {html.escape(m.name)} to its identification's uncertainty</h1>",
             f"<p>Model file <code>{html.escape(relative(result.model_file))}</code> ({html.escape(m.kind)}, "
             f"{m.size} parameters), prototype {html.escape(result.prototype)}; {len(result.draws)} draws "
             f"(seed {o.seed}) from the estimate and its covariance, each the controller's model in the loop of "
             f"<code>{html.escape(relative(o.scenario) if o.scenario else 'scenarios/paper/base.toml')}</code>"
             + (f" on <code>{html.escape(relative(o.trajectory))}</code>" if o.trajectory else "")
             + f"; {result.wall_time_s:.1f} s. Data: <a href='draws.csv'>draws.csv</a>, "
               "<a href='sensitivity.csv'>sensitivity.csv</a>, <a href='robustness.json'>robustness.json</a>.</p>"]
    parts.append("<h2>RMS tracking error over the draws</h2>")
    parts.append(table(DISTRIBUTION_HEADER, [distribution_rows(result)]))
    if not result.n_ok:
        parts.append(f"<p>No draw ran successfully (the reasons are under Failed draws below): no distribution and "
                     f"no probability. The model as identified {fmt(result.nominal_rms_mm)} mm, the prototype's own "
                     f"parameters {fmt(result.true_rms_mm)} mm.</p>")
    else:
        parts.append(f"<p>Median {fmt(q['median'])} mm, 5-95 % {fmt(q['p5'])} - {fmt(q['p95'])} mm, worst "
                     f"{fmt(q['worst'])} mm over {result.n_ok} successful draws; the model as identified "
                     f"{fmt(result.nominal_rms_mm)} mm, the prototype's own parameters {fmt(result.true_rms_mm)} mm. "
                     f"Probability that the RMS exceeds {fmt(result.threshold_mm)} mm"
                     + (" (the threshold given)" if o.threshold_mm is not None else " (twice the true model's)")
                     + f": {fmt(p, 3)} (95 % Wilson interval {fmt(lo, 2)} - {fmt(hi, 2)}).</p>")
    parts.append(_figure("Distribution", "robustness_distribution.png", out, lambda: (
        (png_bytes(plot_distribution(result).figure), "RMS of every successful draw")
        if result.n_ok else (None, "No successful draw: no distribution."))))
    parts.append(_figure("Tracking-error envelope", "robustness_envelope.png", out, lambda: (
        (plot_envelope(result), "the instantaneous error over time across the successful draws")
        if result.envelope is not None else (None, "No successful draw: no envelope."))))
    parts.append("<h2>Physical consistency of the draws</h2>")
    act = ("run as drawn (a draw whose M(q), J included, is indefinite says allow_nonphysical = true in its file)"
           if o.inconsistent == "run" else
           "moved to the nearest physically consistent point (the identification's semidefinite check, no bound on "
           "the shift, the estimate's Mahalanobis distance) and run there")
    parts.append(f"<p>{result.n_inconsistent} of {len(result.draws)} draws are physically inconsistent: their "
                 f"rigid-body mass matrix M - diag(J) is indefinite at one of {o.poses} sampled workspace poses. "
                 f"They were {act} (option <code>inconsistent = \"{o.inconsistent}\"</code>); "
                 f"{result.n_projected} projected.</p>")
    bad = [d for d in result.draws if not d.consistent]
    if bad:
        parts.append(table(["draw", "least eigenvalue (kg)", "what was done", "status", "RMS (mm)"],
                           [[str(d.index), fmt(d.least_eigenvalue), d.action, d.status, fmt(d.rms_mm)] for d in bad],
                           left=1))
        ok_c = [d.rms_mm for d in result.draws if d.ok and d.consistent]
        ok_i = [d.rms_mm for d in result.draws if d.ok and not d.consistent]
        parts.append(f"<p>Median RMS of the consistent draws {fmt(float(np.median(ok_c)) if ok_c else math.nan)} mm, "
                     f"of the inconsistent ones {fmt(float(np.median(ok_i)) if ok_i else math.nan)} mm.</p>")
    parts.append("<h2>Which parameters matter</h2>")
    if result.sensitivity:
        top = result.most_sensitive()
        if top and o.sensitivity:
            parts.append("<p>The three that matter most (largest RMS change for a one-standard-deviation step): "
                         + ", ".join(f"<b>{html.escape(r.key)}</b> ({html.escape(r.definition)}; "
                                     f"up to {r.step_effect_mm:.3g} mm)" for r in top) + ".</p>")
        corr = result.most_sensitive(by="correlation")
        if corr:
            parts.append("<p>The three whose draws go most with the RMS (largest |rank correlation|, all parameters "
                         "drawn together): " + ", ".join(f"<b>{html.escape(r.key)}</b> ({html.escape(r.definition)}; "
                                                        f"rho {r.rank_correlation:+.2f}, p {r.p_value:.2g})"
                                                        for r in corr) + ".</p>")
        partner = _correlated_partners(m)
        parts.append(table(["key", "definition", "value", "std", "most correlated estimate", "rank correlation with RMS",
                            "p-value", "RMS +1 std (mm)", "RMS -1 std (mm)", "change + (mm)", "change - (mm)"],
                           [[r.key, r.definition, fmt(r.value), fmt(r.std), partner[j], fmt(r.rank_correlation, 3),
                             fmt(r.p_value, 2), fmt(r.rms_plus_mm), fmt(r.rms_minus_mm), fmt(r.delta_plus_mm, 3),
                             fmt(r.delta_minus_mm, 3)] for j, r in enumerate(result.sensitivity)], left=2))
        parts.append("<p class='note'>Rank correlation: Spearman's rho of the parameter's draws with the RMS over the "
                     "successful draws (all parameters drawn together, so it mixes in the others' effect through "
                     "their correlation). Step: one run with the parameter at estimate +/- one standard deviation, "
                     "the others at the estimate; a parameter the controller does not use changes nothing; a step "
                     "the controller refuses as a model (a J below zero, say) is not run ('-'). A step "
                     "moves one parameter alone: where its estimate is strongly correlated with another's (the "
                     "column 'most correlated estimate'), the data allow it to move only together with that one, so "
                     "a step effect far above the draws' spread says the parameter is known jointly, not alone.</p>")
        if o.sensitivity:
            parts.append(_figure("Sensitivity", "robustness_sensitivity.png", out, lambda: (
                plot_sensitivity(result), "RMS change for +/- one standard deviation, the twelve largest")))
    failed = [d for d in result.draws if not d.ok]
    parts.append("<h2>Failed draws</h2>")
    if failed:
        parts.append(table(["draw", "what was done", "reason"], [[str(d.index), d.action, d.error] for d in failed],
                           left=3))
    else:
        parts.append("<p>None: every draw ran.</p>")
    others = [x for x in result.batch.outcomes if x.status != "ok" and not str(x.coords.get("draw", "")).startswith("d")] \
        if result.batch is not None else []
    if others:
        parts.append("<p>Other runs that failed:</p>" + table(["run", "reason"], [[x.run_id, x.error] for x in others],
                                                             left=2))
    parts.append(footer())
    doc = ("<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>robustness " + html.escape(m.name)
           + "</title><style>" + CSS + "</style></head><body>" + "\n".join(parts) + "</body></html>\n")
    index = out / "index.html"
    index.write_text(doc)
    return index


def _stored_row(label: str, s) -> list[str]:
    d = s.summary
    true = s.true_rms_mm
    p2 = float(np.mean(s.rms > 2 * true)) if s.rms.size and math.isfinite(true) else math.nan
    v = {k: (math.nan if d.get(k) is None else float(d[k])) for k in ("rms_median_mm", "rms_p5_mm", "rms_p95_mm",
                                                                       "rms_worst_mm")}
    return [label, str(d.get("n_parameters", "")), f"{d.get('n_ok', 0)} / {d.get('n_failed', 0)}",
            fmt(s.nominal_rms_mm), fmt(v["rms_median_mm"]),
            f"{fmt(v['rms_p5_mm'])} - {fmt(v['rms_p95_mm'])}" if math.isfinite(v["rms_p5_mm"]) else "-",
            fmt(v["rms_worst_mm"]), fmt(true), fmt(p2, 3), f"{d.get('n_inconsistent', 0)} of {d.get('draws', 0)}"]


def _link(target: Path, out: Path) -> str:
    """``target`` relative to the report's folder (a link that survives moving the whole output folder)."""
    import os

    return Path(os.path.relpath(Path(target).resolve(), Path(out).resolve())).as_posix()


def study_section(root: str | Path, protos, out: Path) -> str:
    """The study's section: per prototype, Models 1, 2 and 3 (whichever were run) on one figure and in a table.

    Reads ``root/prototype<P>/<model>/`` (:func:`workbench.study.robustness_study.study_robustness`); empty when
    nothing was run there.
    """
    from workbench.study.page import MODEL_LABELS
    from workbench.study.robustness_study import STUDY_MODELS, read_robustness

    labels = {**MODEL_LABELS, "consistent": "Model 3 (consistent)"}
    root = Path(root)
    parts = []
    for p in protos:
        found = [(k, read_robustness(root / f"prototype{p}" / k)) for k in STUDY_MODELS]
        found = [(k, s) for k, s in found if s is not None]
        if not found:
            continue
        rows = [_stored_row(labels.get(k, k), s) for k, s in found]
        d0 = found[0][1].summary
        parts.append(f"<h3>Prototype {html.escape(str(p))}</h3>")
        parts.append(table(["model", "parameters", "draws ok / failed", "nominal RMS (mm)", "median (mm)",
                            "5-95 % (mm)", "worst (mm)", "true model (mm)", "P(RMS > 2 x true)", "inconsistent"],
                           rows))
        best = min(found, key=lambda ks: (lambda q: q if math.isfinite(q) else math.inf)(
            float(np.percentile(ks[1].rms, 95)) if ks[1].rms.size else math.nan))
        parts.append(f"<p>Most robust to its own uncertainty (lowest 95th percentile): "
                     f"{html.escape(labels.get(best[0], best[0]))}. Details: "
                     + ", ".join(f"<a href='{html.escape(_link(s.folder / 'index.html', out))}'>"
                                 f"{html.escape(labels.get(k, k))}</a>" for k, s in found)
                     + f"; {d0.get('draws', '')} draws each (seed {d0.get('seed', '')}), inconsistent draws "
                       f"{'run as drawn' if d0.get('inconsistent_action') == 'run' else 'projected'}.</p>")
        parts.append(_figure(f"Prototype {p}: RMS over the draws of each model", f"robustness_prototype{p}.png", out,
                             lambda found=found, p=p: models_figure(
                                 [s for _, s in found], [labels.get(k, k) for k, _ in found],
                                 f"Prototype {p}: PD+ with draws from each model's covariance")))
    if not parts:
        return ("<h2>Robustness to the identification's uncertainty</h2><p class='note'>Not run in this study "
                "(it adds 52 runs per model and prototype): <code>workbench study --robustness-draws 50</code> "
                "adds Models 1-3 of the first seed per prototype on one figure; <code>workbench robustness "
                "MODEL</code> runs one model with its sensitivity table.</p>")
    return ("<h2>Robustness to the identification's uncertainty</h2><p class='note'>Each model of the first "
            "identification seed, drawn from its estimate and covariance (the identification's weighted least "
            "squares), run as the PD+ controller's model in the study's loop (test trajectory 1): which model's "
            "controller is most robust to its own uncertainty. The sensitivity of each parameter: "
            "<code>workbench robustness MODEL</code>.</p>" + "".join(parts))
