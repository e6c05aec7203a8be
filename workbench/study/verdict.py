"""Does the paper's claim hold? The verdict rule, fixed before any data, and the diagnosis of what dominates the error.

The paper claims that PD+ with Model 2 (the relevant parameters) tracks
better than with Model 1 (the complete model): by 11-18 % on Prototype 1
(Table V, mean -15.4 %; the text calls the two "similar"), by 10 % on
Prototype 2 (the text of Section IV-C; the published Table VI repeats Table
V) and by 5-27 % on Prototype 3 (Table VII, mean -15.1 %; the text says
18 %). The numbers are computed from the tables in
:mod:`workbench.study.paper_data`.

The rule (:func:`verdict`), stated here before the study's data were seen:

* For each identification seed ``s`` (one seed re-identifies both models and
  seeds the loop's sensor noise, so the two models of a seed are paired),
  ``d_s`` is the mean over the test trajectories of
  ``100 (RMS_2 - RMS_1) / RMS_1``, in percent.
* ``d`` is the mean of the ``d_s`` and its 95 % interval is Student's,
  ``d +- t(0.975, n - 1) sd(d_s) / sqrt(n)``, over the ``n`` seeds.
* **confirmed** when the whole interval is below 0 (Model 2 tracks better);
  **refuted** when the whole interval is at or above 0 (Model 2 does not
  track better); **inconclusive** when the interval contains values on both
  sides of 0, or fewer than 2 seeds were run. This judges the direction.
* The size: **agrees in size** when the paper's value lies inside the
  interval; otherwise the interval lies wholly **above** the paper's value
  (a smaller gain, or a loss) or wholly **below** it (a larger gain).
* The same rule compares any two models of a seed (:func:`verdict`'s ``a``
  and ``b``): the report gives Model 2 against Model 1 (the paper's claim),
  Model 3 (ours) against Model 1 and Model 3 against Model 2; the last two
  have no value in the paper, so no size verdict. Only seeds that have both
  models count (a seed without a Model 2 drops out of its comparisons).

What dominates the error (:func:`diagnosis`) compares, per prototype, the
median over trajectories of three RMS ratios: Model 1 against PD+ with the
prototype's own parameters and friction law ("true"), the true parameters
in the identification's model class (linear friction, "true-linear")
against "true" (the model class), and Model 1 against "true-linear" (the
estimates). The larger of the last two names what dominates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from workbench.study.paper_data import PAPER_CLAIMS

__all__ = ["PAPER_CLAIMS", "COMPARISONS", "Verdict", "verdict", "size_word", "Diagnosis", "diagnosis"]

#: The comparisons the report gives per prototype: (model b, against model a); the first is the paper's claim.
COMPARISONS = (("reduced", "complete"), ("consistent", "complete"), ("consistent", "reduced"))


@dataclass(frozen=True)
class Verdict:
    """The verdict for one prototype.

    Attributes
    ----------
    prototype : str
    word : str
        ``"confirmed"``, ``"refuted"`` or ``"inconclusive"``.
    mean, low, high : float
        Mean of the per-seed differences ``d_s`` (%) and its 95 % interval.
    n_seeds : int
    per_seed : tuple of float
        ``d_s`` per seed (%).
    paper : float
        The paper's claimed difference (%; NaN: the paper has none for this comparison).
    claim : str
        Where the paper claims it.
    size : str
        ``"agrees in size"`` (the paper's value inside the interval), ``"above the paper's"``,
        ``"below the paper's"``, or ``""`` (no interval, or no value of the paper).
    a, b : str
        The models compared: ``b`` against ``a`` (``d_s = 100 (RMS_b - RMS_a) / RMS_a``).
    """

    prototype: str
    word: str
    mean: float
    low: float
    high: float
    n_seeds: int
    per_seed: tuple[float, ...]
    paper: float
    claim: str
    size: str = ""
    a: str = "complete"
    b: str = "reduced"


def size_word(low: float, high: float, paper: float) -> str:
    """Where the paper's value lies against our 95 % interval ``[low, high]``."""
    if not (math.isfinite(low) and math.isfinite(high) and math.isfinite(paper)):
        return ""
    if low <= paper <= high:
        return "agrees in size"
    return "above the paper's" if low > paper else "below the paper's"


def verdict(prototype: str, rms: dict[tuple[str, str, str], float], a: str = "complete", b: str = "reduced") -> Verdict:
    """Apply the rule to ``rms[(model, trajectory, seed)]`` (mm) of one prototype: model ``b`` against ``a``.

    Only seeds with both models on every trajectory of that prototype count.
    The paper's value (and so the size verdict) exists for ``reduced``
    against ``complete`` only.
    """
    from scipy.stats import t as student

    trajs = sorted({k[1] for k in rms})
    seeds = sorted({k[2] for k in rms}, key=lambda s: (len(s), s))
    per_seed = []
    for s in seeds:
        rel = []
        for tr in trajs:
            ra, rb = rms.get((a, tr, s)), rms.get((b, tr, s))
            if ra is None or rb is None or not (math.isfinite(ra) and math.isfinite(rb)) or ra <= 0:
                break
            rel.append(100.0 * (rb - ra) / ra)
        else:
            if rel:
                per_seed.append(float(np.mean(rel)))
    if (a, b) == ("complete", "reduced"):
        paper, claim = PAPER_CLAIMS.get(prototype, (math.nan, "no claim in the paper for this prototype"))
    else:
        paper, claim = math.nan, "ours: the paper has no such model"
    n = len(per_seed)
    if n == 0:
        return Verdict(prototype, "inconclusive", math.nan, math.nan, math.nan, 0, (), paper, claim, "", a, b)
    mean = float(np.mean(per_seed))
    if n < 2:
        return Verdict(prototype, "inconclusive", mean, math.nan, math.nan, n, tuple(per_seed), paper, claim, "", a, b)
    half = float(student.ppf(0.975, n - 1) * np.std(per_seed, ddof=1) / math.sqrt(n))
    low, high = mean - half, mean + half
    word = "confirmed" if high < 0 else "refuted" if low >= 0 else "inconclusive"
    return Verdict(prototype, word, mean, low, high, n, tuple(per_seed), paper, claim, size_word(low, high, paper), a, b)


@dataclass(frozen=True)
class Diagnosis:
    """What dominates Model 1's tracking error on one prototype (median ratios over trajectories).

    Attributes
    ----------
    model1_vs_true : float
        RMS of Model 1 over RMS of PD+ with the prototype's own model and friction law.
    class_ratio : float
        RMS of the true parameters with linear friction over RMS of "true": the model class.
    estimate_ratio : float
        RMS of Model 1 over RMS of the true parameters with linear friction: the estimates.
    dominant : str
        ``"model class"`` or ``"estimates"`` (or ``""`` when the runs are missing).
    text : str
        One sentence for the report.
    """

    model1_vs_true: float
    class_ratio: float
    estimate_ratio: float
    dominant: str
    text: str


def diagnosis(prototype: str, rms: dict[tuple[str, str], float], own: str = "the prototype's own model") -> Diagnosis:
    """Diagnose from ``rms[(model, trajectory)]`` (mm, mean over seeds) of one prototype.

    ``own`` names the "true" reference in the text (on the rig: its nominal model).
    """
    trajs = sorted({k[1] for k in rms})

    def ratio(a: str, b: str) -> float:
        vals = [rms[(a, t)] / rms[(b, t)] for t in trajs if (a, t) in rms and (b, t) in rms and rms[(b, t)] > 0]
        return float(np.median(vals)) if vals else math.nan

    m1_true = ratio("complete", "true")
    cls = ratio("true-linear", "true")
    est = ratio("complete", "true-linear")
    if not (math.isfinite(cls) and math.isfinite(est)):
        return Diagnosis(m1_true, cls, est, "", "the reference runs (true, true-linear) are missing")
    dominant = "model class" if abs(math.log(cls)) >= abs(math.log(est)) else "estimates"
    text = (f"PD+ with {own} tracks {m1_true:.3g} times better than with Model 1. The "
            f"identification's model class alone (true parameters, linear friction) costs a factor {cls:.3g}; "
            f"the estimated values on top of it a factor {est:.3g}: the {dominant} {'dominates' if dominant == 'model class' else 'dominate'}"
            + (" (the identification's linear friction law against the plant's friction)." if dominant == "model class"
               else "."))
    return Diagnosis(m1_true, cls, est, dominant, text)
