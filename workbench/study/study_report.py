"""The study's report: the verdicts first, then the paper's tables and figures beside ours.

:func:`write_study_report` writes into the batch folder:

* ``summary.csv``: one row per run (the batch columns, then ``ident_seed``,
  ``n_parameters`` and ``ident_noise``);
* ``verdict.csv``, ``identification.csv``, ``table_rms.csv``, ``table_ii.csv``
  and, for a noise sweep, ``noise_sweep.csv``;
* ``index.html``, self-contained (figures embedded): the verdict per
  prototype (:mod:`.verdict`), the identifications (Model 2's size and
  parameters per seed, feasibility, least eigenvalues of ``M - diag(J)``,
  the simplification's effect), Tables V-VII with why ours differs from the
  paper's where it does by more than 2x (:mod:`.paper_gap`), the noise sweep,
  Tables VIII and II (both forms, :mod:`.table_ii`), Figs. 4, 5, 6, 8, 9,
  the animations (:mod:`.animations`), and a footer with the commit, the
  package versions and the date. Paths are written relative to the repository or
  the report, never as the machine's absolute paths.

The prototypes, seeds and noise levels are those of the batch's results.
The data (``summary.csv``) are written first; a section or a figure that
cannot be made is said in the report and on stderr, and the rest is written.
"""

from __future__ import annotations

import html
import logging
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from workbench.batch.run_figures import drawn
from workbench.batch.batch_report import write_summary_csv
from workbench.study import animations, paper_figures as figures, paper_gap, sections, table_ii
from workbench.study.page import CSS, MODEL_LABELS, fmt, footer, img, num_key, relative, table, write_table_csv
from workbench.study.study_run import ABLATION_BASE

__all__ = ["StudyReportOptions", "write_study_report"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class StudyReportOptions:
    """What the study's report needs besides the batch and the identifications.

    Attributes
    ----------
    models_root : Path
        The folder of the identified models (``{identified}`` of the matrix).
    identification_time_s : float
        Wall time of the identifications, for the report's first lines (NaN: not known).
    robustness_root : Path or None
        The robustness studies' folder (:func:`workbench.study.robustness_study.study_robustness`), if any.
    workers : int
        Processes that render the animations while the rest of the report is written (0: this one, in turn).
    """

    models_root: Path
    identification_time_s: float = math.nan
    robustness_root: Path | None = None
    workers: int = 2


def _section(title: str, make: Callable[[], str]) -> str:
    """``make()``'s HTML, or a note that the section could not be made (also logged as a warning)."""
    try:
        return make()
    except Exception as exc:  # one section must not cost the report: say why, keep going
        reason = f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}".rstrip(": ")
        log.warning("report: %s: not written (%s)", title, reason)
        return f"<h2>{html.escape(title)}</h2><p class='note'>Not written: {html.escape(reason)}.</p>"


def _figure(title: str, name: str, out: Path, make, scale: float = 1.0) -> str:
    fig = drawn(title, make)
    return f"<h3>{html.escape(title)}</h3>" + img(fig.png, fig.caption, name, out, scale)


def _cost(batch, idents, options: StudyReportOptions) -> str:
    """What this call took, and what the study's parts cost when they were made (a reused part costs nothing now)."""
    import json

    from workbench.study.identified import SIMULATION_TIME_FILE

    made_id = sum(float(s.wall_time_s) for s in idents if s.wall_time_s is not None)
    times = [float(o.wall_time_s) for o in batch.outcomes if o.wall_time_s is not None]
    sims = []
    for f in sorted((Path(batch.out_dir) / "identification" / "data").rglob(SIMULATION_TIME_FILE)):
        try:
            sims.append(float(json.loads(f.read_text())["wall_time_s"]))
        except (OSError, ValueError, KeyError, TypeError):
            continue
    sim = (f"the simulated identification experiments {sum(sims):.1f} s ({len(sims)} sets), " if sims else "")
    t_id = options.identification_time_s
    reused = f", {batch.n_skipped} of {len(batch.outcomes)} runs reused" if batch.n_skipped else ""
    now = (f"This call took {t_id + batch.wall_time_s:.1f} s (identifications {t_id:.1f} s, runs "
           f"{batch.wall_time_s:.1f} s{reused})." if math.isfinite(t_id)
           else f"This call's runs took {batch.wall_time_s:.1f} s{reused}.")
    return (now + f" The study's parts cost, when they were made: {sim}{len(idents)} identifications {made_id:.1f} s and "
            f"{len(times)} runs {sum(times):.1f} s, each part's own wall time summed (the worker processes ran "
            "them side by side, so the wall time of a first call is less).")


def write_study_report(batch, idents, options: StudyReportOptions) -> Path:
    """Write the study's CSVs, figures and ``index.html`` into the batch folder; return the index path.

    Parameters
    ----------
    batch : BatchResult
        The study matrix's runs.
    idents : sequence of IdentificationSummary
        The identifications the runs used (:mod:`workbench.study.identified`).
    options : StudyReportOptions
    """
    out = Path(batch.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    models_root = Path(options.models_root)
    write_summary_csv(batch, out / "summary.csv", sections.summary_columns(batch, idents, models_root))
    all_idents = list(idents)
    ablation_idents = [s for s in idents if s.effects != ABLATION_BASE]  # the rig's ablation: its own section
    idents = [s for s in idents if s.effects == ABLATION_BASE]
    rms = sections.rms_index(batch)
    protos = sorted({o.coords.get("prototype", "") for o in batch.outcomes}, key=num_key)
    levels = sorted({k[1] for k in rms} or {"1"}, key=num_key)
    level = "1" if "1" in levels else levels[0]
    ok = sum(o.status == "ok" for o in batch.outcomes)
    failed = [o for o in batch.outcomes if o.status != "ok"]
    m = batch.matrix
    seeds = sorted({o.coords.get("seed", "") for o in batch.outcomes}, key=num_key)
    parts = [f"<h1>The paper's study: {html.escape(m.name)}</h1>",
             f"<p>{html.escape(m.description)}. Matrix <code>{html.escape(relative(m.path))}</code>: "
             f"{len(batch.outcomes)} runs ({ok} ok, {len(failed)} failed, {batch.n_skipped} reused), "
             f"prototypes {', '.join(protos)}, seeds {', '.join(seeds)}. {_cost(batch, all_idents, options)} Data: "
             "<a href='summary.csv'>summary.csv</a>, <a href='verdict.csv'>verdict.csv</a>, "
             "<a href='identification.csv'>identification.csv</a>, <a href='table_rms.csv'>table_rms.csv</a>, "
             "<a href='table_ii.csv'>table_ii.csv</a>.</p>"]
    from workbench.study.implementations import implementation_paragraph

    # the animations (the report's largest part) render in other processes while this one writes the rest
    try:
        anim: animations.AnimationsInProgress | Exception = animations.start_animations(batch, protos, out, options.workers)
    except Exception as exc:  # said in its section, as a failure there would be
        anim = exc
    try:
        parts += _sections(batch, idents, ablation_idents, options, models_root, out, rms, protos, levels, level, failed,
                           anim, implementation_paragraph(batch))
    finally:
        if not isinstance(anim, Exception):
            anim.close()
    doc = ("<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>" + html.escape(m.name)
           + " study</title><style>" + CSS + "</style></head><body>" + "\n".join(parts) + "</body></html>\n")
    index = out / "index.html"
    index.write_text(doc)
    return index


def _animations(anim) -> str:
    if isinstance(anim, Exception):
        raise anim
    return anim.section()


def _sections(batch, idents, ablation_idents, options: StudyReportOptions, models_root: Path, out: Path, rms, protos,
              levels, level, failed, anim, implementations: str) -> list[str]:
    """The report's parts after its first lines, in order."""
    from workbench.robot.prototype import load_prototype

    parts = [implementations]
    parts.append(_section("Verdicts", lambda: sections.verdicts_section(rms, protos, levels, out, idents)))
    parts.append(_section("Identifications", lambda: sections.identification_section(idents, out, rms)))
    parts.append(_section("Tables V-VII", lambda: sections.rms_section(rms, protos, level, out)))
    parts.append(_section("Differences from the paper", lambda: paper_gap.paper_gap_section(rms, protos, level)))
    if options.robustness_root is not None:
        from workbench.study.robustness_report import study_section

        parts.append(_section("Robustness", lambda: study_section(options.robustness_root, protos, out)))
    parts.append(_section("Noise sweep", lambda: sections.sweep_section(rms, idents, protos, levels, out)))
    parts.append(_section("Table VIII", lambda: sections.table_viii_section(idents, models_root, protos)))
    parts.append(_section("Table II", lambda: table_ii.table_ii_section(idents, models_root, protos, out)))
    parts.append("<h2>Figures</h2>")
    parts.append(_figure("Fig. 4: the virtual prototype", "fig4.png", out, lambda: (
        figures.figure_prototype(load_prototype(protos[0] if protos else 1), dpi=220),
        "Fig. 4 analogue: rails, sliders, rods and platform of the Exudyn prototype at a tilted pose"), scale=2))
    parts.append(_figure("Fig. 5: force of the virtual prototype against the models", "fig5.png", out,
                         lambda: figures.fig5(batch, models_root, protos)))
    parts.append(_figure("Fig. 6: test trajectories", "fig6.png", out, lambda: figures.fig6(batch)))
    parts.append(_figure("Fig. 8: prediction error against model size", "fig8.png", out,
                         lambda: figures.fig8(idents, protos)))
    parts.append(_figure("Fig. 9: joint error, Model 1 against Model 2", "fig9.png", out,
                         lambda: figures.fig9(batch, protos)))
    parts.append(_section("Animations", lambda: _animations(anim)))
    if "rig" in protos:
        from workbench.study.rig_report import rig_sections

        parts.append(_section("The rig", lambda: rig_sections(batch, out, (fmt, table, write_table_csv, MODEL_LABELS),
                                                              ablation_idents)))
    if failed:
        parts.append("<h2>Failed runs</h2>" + table(["run", "error"], [[o.run_id, o.error] for o in failed], left=2))
    parts.append(footer())
    return parts
