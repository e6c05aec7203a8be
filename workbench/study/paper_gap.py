"""Where our tracking errors differ from the paper's by more than a factor, and what the reference runs say about why.

Tables V-VII put our RMS errors beside the paper's. Where ours is more than
:data:`FACTOR` times the paper's, the reference runs of the same prototype and
trajectory tell where the error comes from:

* PD+ with the prototype's own model (``true``): the loop with a perfect
  model. When it alone gives at least :data:`FLOOR` of our error, the floor is
  the plant and the trajectory (the loop's gains and step, the sensor chain),
  not the identification;
* PD+ with the true parameters and linear friction (``true-linear``): the best
  the identification's model class can do. When it gives that share and
  ``true`` does not, the model class is the cause (linear friction against the
  plant's friction law);
* otherwise the identified values are, by the factor between ours and
  ``true-linear``.

Where ours is less than the paper's divided by :data:`FACTOR`, the perfect
model's error says how much lower our plant and loop set the floor than the
paper's result (the paper gives no such reference).

The numbers in the sentences are the batch's, never written in the code.
"""

from __future__ import annotations

import html
import math
from dataclasses import dataclass

import numpy as np

__all__ = ["FACTOR", "FLOOR", "Gap", "paper_gaps", "paper_gap_section"]

#: A cell is explained when ours and the paper's differ by more than this factor.
FACTOR = 2.0
#: A reference explains the error when it gives at least this share of ours.
FLOOR = 0.8


@dataclass(frozen=True)
class Gap:
    """One prototype and trajectory where our error and the paper's differ by more than :data:`FACTOR`.

    Attributes
    ----------
    prototype, trajectory : str
    ours : dict
        Model (``complete``, ``reduced``) -> our mean RMS (mm) over the seeds, for the models past the factor.
    paper : dict
        Model -> the paper's RMS (mm).
    true, true_linear : float
        The reference runs' mean RMS (mm); NaN when missing.
    cause : str
        ``"plant and trajectory"``, ``"model class"``, ``"estimates"``; ``"lower floor"`` where ours is
        below the paper's; ``""`` when the references are missing.
    """

    prototype: str
    trajectory: str
    ours: dict
    paper: dict
    true: float
    true_linear: float
    cause: str


def _mean(rms, p: str, level: str, model: str, t: str) -> float:
    v = [x for (pp, lv, m, tt, _s), x in rms.items() if pp == p and lv == level and m == model and tt == t]
    return float(np.mean(v)) if v else math.nan


def paper_gaps(rms, protos, level: str = "1") -> list[Gap]:
    """The cells past the factor, per prototype and trajectory, with the references' verdict.

    Parameters
    ----------
    rms : dict
        ``(prototype, level, model, trajectory, seed) -> RMS`` (mm), as :func:`workbench.study.sections.rms_index`.
    protos : sequence of str
    level : str
        The identification noise level of the comparison.
    """
    from workbench.study.paper_data import RMS_TABLES

    out = []
    trajs = sorted({k[3] for k in rms if k[3].isdigit()}, key=int)
    for p in protos:
        paper_p = RMS_TABLES.get(p, {})
        for t in trajs:
            k = int(t) - 1
            ours, paper = {}, {}
            for m in ("complete", "reduced"):
                if m not in paper_p or not 0 <= k < len(paper_p[m]):
                    continue
                o, pv = _mean(rms, p, level, m, t), paper_p[m][k]
                if math.isfinite(o) and pv > 0 and not (1 / FACTOR <= o / pv <= FACTOR):
                    ours[m], paper[m] = o, pv
            if not ours:
                continue
            tr, tl = _mean(rms, p, level, "true", t), _mean(rms, p, level, "true-linear", t)
            low = min(ours.values())
            if not (math.isfinite(tr) and math.isfinite(tl)):
                cause = ""
            elif all(o < paper[m] for m, o in ours.items()):
                cause = "lower floor"
            elif tr >= FLOOR * low:
                cause = "plant and trajectory"
            elif tl >= FLOOR * low:
                cause = "model class"
            else:
                cause = "estimates"
            out.append(Gap(p, t, ours, paper, tr, tl, cause))
    return out


def _span(values) -> str:
    """A factor or the range of factors, two digits: ``4.5`` or ``4-4.5``."""
    lo, hi = f"{min(values):.2g}", f"{max(values):.2g}"
    return lo if lo == hi else f"{lo}-{hi}"


def _why(p: str, group: list[Gap]) -> str:
    """One sentence for the trajectories of a prototype that share a cause."""
    trajs = ", ".join(g.trajectory for g in group)
    head = f"Prototype {html.escape(p)}, trajector{'ies' if len(group) > 1 else 'y'} {html.escape(trajs)}: "
    cause = group[0].cause
    if not cause:
        return head + "the reference runs (true, true-linear) are missing, so the report cannot say why."
    share = f"{100 * FLOOR:.0f} %"
    low = [min(g.ours.values()) for g in group]
    if cause == "plant and trajectory":
        return head + (f"a perfect model (PD+ with the prototype's own model) tracks within {share} of our error, "
                       "so the error is set by the plant and the trajectory (the loop's gains and step, the sensor "
                       "chain), not by the identification; the paper reached its values with identified models, so "
                       "its prototype and loop allowed less.")
    if cause == "model class":
        return head + (f"the identification's model class alone (the true parameters with linear friction, against "
                       f"the plant's friction law) comes within {share} of our error, while the plant's own model "
                       f"tracks {_span([x / g.true for x, g in zip(low, group)])} times better.")
    if cause == "estimates":
        return head + (f"neither reference comes within {share} of our error, so the identified values are the "
                       f"cause: they cost a factor {_span([x / g.true_linear for x, g in zip(low, group)])} over the "
                       f"true parameters in the same model class, which itself costs a factor "
                       f"{_span([g.true_linear / g.true for g in group])} over the plant's own model.")
    return head + (f"with a perfect model our loop tracks {_span([min(g.paper.values()) / g.true for g in group])} "
                   "times below the paper's result, so our plant and loop set a lower floor than the paper's did "
                   "(the paper gives no such reference); the lower error is not the identification's merit.")


def paper_gap_section(rms, protos, level: str = "1") -> str:
    """The table and sentences for Tables V-VII (HTML); empty when no cell is past the factor."""
    from workbench.study.page import MODEL_LABELS, fmt, table

    gaps = paper_gaps(rms, protos, level)
    if not gaps:
        return ""
    rows = [[g.prototype, g.trajectory, MODEL_LABELS.get(m, m), fmt(v, 3), fmt(g.paper[m], 3), fmt(v / g.paper[m], 2),
             fmt(g.true, 3), fmt(g.true_linear, 3), g.cause or "-"] for g in gaps for m, v in g.ours.items()]
    groups: dict[tuple[str, str], list[Gap]] = {}
    for g in gaps:
        groups.setdefault((g.prototype, g.cause), []).append(g)
    return (f"<h3>Where ours and the paper's differ by more than {FACTOR:g} times</h3><p class='note'>Means over "
            f"the seeds, mm; the reference runs of the same prototype and trajectory say why (a reference within "
            f"{100 * FLOOR:.0f} % of our error explains it; workbench/study/paper_gap.py).</p>"
            + table(["prototype", "trajectory", "model", "ours", "paper", "ours / paper", "PD+ true model",
                     "PD+ true parameters, linear friction", "cause"], rows, left=3)
            + "<ul>" + "".join(f"<li>{_why(p, grp)}</li>" for (p, _c), grp in groups.items()) + "</ul>")
