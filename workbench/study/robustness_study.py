"""Robustness of a controller to its model's uncertainty: draws from the identification's covariance run in the PD+ loop.

The identification reports the covariance of the values it estimates (the
weighted least squares of :mod:`workbench.identification.wls`, written as
``covariance`` in the model file). :func:`run_robustness` asks the question a
control engineer asks next: given how well the parameters are known, how
well will the controller track, and how often badly?

1. Draws: ``N`` parameter sets from the Gaussian of the estimate and its
   covariance (:func:`draw_parameters`, seeded; the square root of the
   covariance by its eigen-decomposition, so a singular or zero covariance is
   drawn exactly: a zero covariance gives the estimate itself, bit for bit).
2. Physical consistency (:func:`least_rigid_body_eigenvalue` of each draw):
   a draw whose rigid-body mass matrix ``M - diag(J)`` is indefinite at one
   of the sampled workspace poses is inconsistent. It is run as drawn, or
   (``inconsistent = "project"``) moved to the nearest physically consistent
   point first (:class:`ConsistentProjection`: the semidefinite programme of
   :func:`workbench.identification.reduction.consistent_point` with no bound on the
   shift, the distance being the estimate's Mahalanobis one). The report says
   how many were inconsistent and what was done with them.
3. Runs: the study's PD+ loop (``scenarios/paper/base.toml``, or a scenario
   the user names) with each draw as the controller's model, through the batch
   executors (local processes or Dask, resumable: a second call reruns only
   what changed), beside the model itself ("nominal") and the prototype's own
   parameters ("true": the threshold's default is twice its RMS).
4. Sensitivity: per parameter the Spearman rank correlation of its draws
   with the RMS error, and the RMS change for a step of one standard
   deviation up and down from the estimate (one run per parameter and sign).
   The three parameters of largest step change are named.

The report (:mod:`.robustness_report`) holds the RMS distribution (median,
5-95 %, worst), the probability of exceeding the threshold, the tracking-error
envelope over time, the consistency counts, the sensitivity table and the draws
that failed, with their reasons.
"""

from __future__ import annotations

import json
import math
import re
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable

import numpy as np

from workbench.batch.execute import BatchOptions
from workbench.errors import ModelFileError, ScenarioError, WorkbenchError
from workbench.robot.dynamic_model import DynamicModel

__all__ = ["INCONSISTENT_ACTIONS", "RobustnessOptions", "DrawOutcome", "SensitivityRow", "Envelope",
           "RobustnessResult", "default_scenario", "draw_parameters", "rigid_body_eigenvalue",
           "ConsistentProjection", "prepare_draws", "run_robustness", "STUDY_MODELS", "StoredRobustness", "read_robustness",
           "study_robustness"]

#: What is done with a physically inconsistent draw: run as drawn, or projected to the nearest consistent point.
INCONSISTENT_ACTIONS = ("run", "project")
#: Run names of the matrix's ``draw`` axis besides the draws: the model as identified and the true parameters.
NOMINAL, TRUE = "nominal", "true"
#: Percentiles of the distribution and of the envelope.
LOW, HIGH = 5.0, 95.0


def default_scenario() -> Path:
    """The study's scenario, ``scenarios/paper/base.toml``: the paper's PD+ loop with sensor noise, 10 s of test trajectory 1."""
    return Path(__file__).resolve().parents[2] / "scenarios" / "paper" / "base.toml"


@dataclass(frozen=True)
class RobustnessOptions:
    """What a robustness study draws and runs.

    Attributes
    ----------
    draws : int
        Parameter sets drawn (default 50).
    seed : int
        Seed of the draws (the same seed gives the same draws and report).
    prototype : str or None
        The plant's prototype (``"1"``, ``"2"``, ``"3"`` or a file); default: the model file's ``prototype``.
    scenario : Path or None
        The loop (default :func:`default_scenario`); its controller FMU gets
        each draw as its model, its plant the prototype.
    trajectory : Path or None
        A trajectory file for the scenario's trajectory FMU (default: the scenario's).
    stop : float or None
        End time of the runs (s; default: the scenario's).
    threshold_mm : float or None
        RMS error (mm) whose exceedance probability is reported; default twice the true model's RMS.
    inconsistent : str
        ``"run"`` (as drawn) or ``"project"`` (to the nearest physically consistent point).
    sensitivity : bool
        Run the one-standard-deviation steps (two runs per parameter).
    poses : int
        Workspace poses at which each draw's rigid-body mass matrix is checked.
    run : BatchOptions
        How the runs are executed (workers, Dask scheduler, timeout, ...).
    """

    draws: int = 50
    seed: int = 0
    prototype: str | None = None
    scenario: Path | None = None
    trajectory: Path | None = None
    stop: float | None = None
    threshold_mm: float | None = None
    inconsistent: str = "run"
    sensitivity: bool = True
    poses: int = 1000
    run: BatchOptions = BatchOptions()


@dataclass(frozen=True)
class DrawOutcome:
    """One draw: its values, its consistency, what was done with it, and its run.

    Attributes
    ----------
    index : int
    values : ndarray
        The drawn values (before any projection).
    least_eigenvalue : float
        Least eigenvalue of the drawn values' rigid-body mass matrix over the sampled poses (kg).
    action : str
        ``"as drawn"``, ``"run as drawn (inconsistent)"``, ``"projected (largest shift X std)"`` or
        ``"projection failed: ..."``.
    run_values : ndarray
        The values the controller used.
    status : str
        ``"ok"`` or ``"failed"`` (the run's status, or the projection's failure).
    error : str
    rms_mm : float
        Eq. (16) over the run (NaN when it failed).
    """

    index: int
    values: np.ndarray
    least_eigenvalue: float
    action: str
    run_values: np.ndarray
    status: str
    error: str = ""
    rms_mm: float = math.nan

    @property
    def consistent(self) -> bool:
        """The drawn rigid-body mass matrix is positive definite at every sampled pose."""
        return self.least_eigenvalue > 0

    @property
    def ok(self) -> bool:
        return self.status == "ok" and math.isfinite(self.rms_mm)


@dataclass(frozen=True)
class SensitivityRow:
    """How much one parameter matters.

    Attributes
    ----------
    key, definition : str
    value, std : float
        The estimate and its standard deviation.
    rank_correlation : float
        Spearman's rho of the parameter's draws with the RMS (successful draws; NaN below 3 of them).
    p_value : float
    rms_plus_mm, rms_minus_mm : float
        RMS with the parameter at ``value + std`` and ``value - std`` (the others at the estimate).
    delta_plus_mm, delta_minus_mm : float
        Their differences from the nominal run's RMS.
    """

    key: str
    definition: str
    value: float
    std: float
    rank_correlation: float = math.nan
    p_value: float = math.nan
    rms_plus_mm: float = math.nan
    rms_minus_mm: float = math.nan
    delta_plus_mm: float = math.nan
    delta_minus_mm: float = math.nan

    @property
    def step_effect_mm(self) -> float:
        """The larger of ``|delta_plus|`` and ``|delta_minus|`` (NaN when neither ran)."""
        d = [abs(x) for x in (self.delta_plus_mm, self.delta_minus_mm) if math.isfinite(x)]
        return max(d) if d else math.nan


@dataclass(frozen=True)
class Envelope:
    """The tracking error over time across the successful draws (mm).

    ``error`` is the instantaneous error of eq. (16), ``1000 sqrt(mean_j (q_j - qd_j)^2)``, whose RMS over
    time is the run's RMS. ``low``, ``median``, ``high`` are its 5th, 50th and 95th percentiles over draws,
    ``worst`` its maximum, ``nominal`` the nominal run's.
    """

    time: np.ndarray
    low: np.ndarray
    median: np.ndarray
    high: np.ndarray
    worst: np.ndarray
    nominal: np.ndarray | None = None


@dataclass(frozen=True)
class RobustnessResult:
    """A finished robustness study.

    Attributes
    ----------
    model_file : Path
    model : DynamicModel
    prototype : str
    options : RobustnessOptions
    out_dir : Path
    draws : tuple of DrawOutcome
    nominal_rms_mm, true_rms_mm : float
        The model as identified, and the prototype's own parameters (NaN when that run failed).
    threshold_mm : float
    sensitivity : tuple of SensitivityRow
        In the model's parameter order (empty without ``options.sensitivity``).
    envelope : Envelope or None
    batch : BatchResult
    wall_time_s : float
    report : Path or None
        ``index.html``, once written.
    """

    model_file: Path
    model: DynamicModel
    prototype: str
    options: RobustnessOptions
    out_dir: Path
    draws: tuple[DrawOutcome, ...]
    nominal_rms_mm: float
    true_rms_mm: float
    threshold_mm: float
    sensitivity: tuple[SensitivityRow, ...]
    envelope: Envelope | None
    batch: object = field(repr=False, default=None)
    wall_time_s: float = math.nan
    report: Path | None = None

    @property
    def rms(self) -> np.ndarray:
        """RMS errors (mm) of the successful draws, in draw order."""
        return np.array([d.rms_mm for d in self.draws if d.ok])

    @property
    def n_ok(self) -> int:
        return int(self.rms.size)

    @property
    def n_failed(self) -> int:
        return len(self.draws) - self.n_ok

    @property
    def n_inconsistent(self) -> int:
        return sum(not d.consistent for d in self.draws)

    @property
    def n_projected(self) -> int:
        return sum(d.action.startswith("projected") for d in self.draws)

    def quantiles(self) -> dict[str, float]:
        """``median``, ``p5``, ``p95`` and ``worst`` of the successful draws' RMS (mm; NaN without any)."""
        r = self.rms
        if not r.size:
            return {"median": math.nan, "p5": math.nan, "p95": math.nan, "worst": math.nan}
        return {"median": float(np.median(r)), "p5": float(np.percentile(r, LOW)),
                "p95": float(np.percentile(r, HIGH)), "worst": float(np.max(r))}

    def exceedance(self) -> tuple[float, float, float]:
        """Probability that the RMS exceeds the threshold: the fraction of successful draws, and its 95 % Wilson interval."""
        r = self.rms
        if not r.size or not math.isfinite(self.threshold_mm):
            return math.nan, math.nan, math.nan
        k, n = int(np.sum(r > self.threshold_mm)), r.size
        p, z = k / n, 1.959964
        centre = (p + z * z / (2 * n)) / (1 + z * z / n)
        half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
        return p, 0.0 if k == 0 else max(0.0, centre - half), 1.0 if k == n else min(1.0, centre + half)

    def most_sensitive(self, k: int = 3, by: str = "step") -> tuple[SensitivityRow, ...]:
        """The ``k`` parameters that matter most (fewer when fewer matter at all).

        ``by="step"``: the largest RMS change for a one-standard-deviation step of the parameter alone;
        ``by="correlation"``: the largest ``|rank correlation|`` of its draws with the RMS (all drawn together).
        """
        if by == "correlation":
            rows = [r for r in self.sensitivity if math.isfinite(r.rank_correlation) and r.rank_correlation != 0]
            return tuple(sorted(rows, key=lambda r: -abs(r.rank_correlation))[:k])
        rows = [r for r in self.sensitivity if math.isfinite(r.step_effect_mm) and r.step_effect_mm > 0]
        return tuple(sorted(rows, key=lambda r: -r.step_effect_mm)[:k])

    def summary(self) -> dict:
        """The figures of the study as plain data (what ``robustness.json`` holds, without the draws' values)."""
        p, lo, hi = self.exceedance()
        return {
            "model_file": self.model_file.name, "model": self.model.name, "kind": self.model.kind,
            "n_parameters": self.model.size, "prototype": self.prototype, "draws": len(self.draws),
            "seed": self.options.seed, "inconsistent_action": self.options.inconsistent,
            "n_ok": self.n_ok, "n_failed": self.n_failed, "n_inconsistent": self.n_inconsistent,
            "n_projected": self.n_projected, "nominal_rms_mm": self.nominal_rms_mm, "true_rms_mm": self.true_rms_mm,
            "threshold_mm": self.threshold_mm, **{f"rms_{k}_mm": v for k, v in self.quantiles().items()},
            "p_exceed": p, "p_exceed_low": lo, "p_exceed_high": hi,
            "most_sensitive": [r.key for r in self.most_sensitive()],
            "most_correlated": [r.key for r in self.most_sensitive(by="correlation")], "wall_time_s": self.wall_time_s,
        }

    def to_pandas(self):
        """One row per draw: index, status, RMS (mm), least eigenvalue, action, error."""
        from workbench.tables import require_pandas

        pd = require_pandas()
        return pd.DataFrame([[d.index, d.status, d.rms_mm, d.least_eigenvalue, d.action, d.error] for d in self.draws],
                            columns=["draw", "status", "rms_error_mm", "least_eigenvalue", "action", "error"])

    def plot(self, ax=None):
        """The RMS distribution: a histogram with the median, 5-95 %, nominal, true and threshold marked."""
        from workbench.study.robustness_report import plot_distribution

        return plot_distribution(self, ax)


def draw_parameters(values: np.ndarray, covariance: np.ndarray, n: int, seed: int = 0) -> np.ndarray:
    """``n`` draws from the Gaussian of mean ``values`` and covariance ``covariance``, shape (n, len(values)).

    The square root is ``V diag(sqrt(max(w, 0)))`` of the eigen-decomposition
    ``covariance = V diag(w) V^T``, so a singular covariance is drawn on its
    range and a zero one gives ``values`` exactly. The standard normal
    numbers come from ``numpy.random.default_rng(seed)``, ``n`` rows at once:
    the first ``k`` draws do not depend on ``n``.
    """
    values = np.asarray(values, dtype=float)
    cov = np.asarray(covariance, dtype=float)
    if cov.shape != (values.size, values.size):
        raise ValueError(f"covariance of shape {cov.shape} for {values.size} values")
    w, v = np.linalg.eigh(0.5 * (cov + cov.T))
    root = v * np.sqrt(np.clip(w, 0.0, None))[None, :]
    z = np.random.default_rng(seed).standard_normal((n, values.size))
    return values[None, :] + z @ root.T


def rigid_body_eigenvalue(model: DynamicModel, geometry, poses: int = 1000) -> float:
    """Least eigenvalue (kg) of the model's rigid-body mass matrix over ``poses`` random workspace poses (seed 0)."""
    from workbench.identification.checks import least_rigid_body_eigenvalue

    return least_rigid_body_eigenvalue(model, geometry, poses)


class ConsistentProjection:
    """The nearest physically consistent point to a model's values, by the identification's semidefinite check.

    A model's values ``x`` predict the forces of the standard parameters
    ``basis^T x`` (its :meth:`~workbench.robot.dynamic_model.DynamicModel.equivalent_vector`).
    They are physically consistent when some standard set ``phi`` with every
    pseudo-inertia positive semidefinite (masses at least 0.1 kg, ``J, Fc,
    Fv >= 0``) predicts the same forces for every motion: ``R phi = R basis^T x``,
    with ``R`` the base parameters of the unsimplified regressor (its row space).
    With ``B = R basis^T`` (full column rank) and ``A = [pinv(B); U_perp^T]``,
    ``A R phi`` is ``x`` on its first rows and zero on the others: the mapping
    that :func:`~workbench.identification.reduction.consistent_point` takes, the
    model's parameters at the least Mahalanobis distance under its covariance
    and the rest held at zero (to the verification tolerance): the projection.
    """

    def __init__(self, model: DynamicModel, geometry):
        from workbench.identification.base import BaseOptions, base_parameters
        from workbench.identification.simplification import SimplificationOptions

        base = base_parameters(geometry, BaseOptions(), SimplificationOptions(symmetric_legs=False, straight_rods=False))
        b = base.mapping @ model.basis.T
        u, s, vt = np.linalg.svd(b, full_matrices=True)
        n = model.size
        if s.size < n or s[n - 1] <= 1e-10 * s[0]:
            raise WorkbenchError(f"model {model.name}: its parameters are not independent combinations of base "
                                 "parameters; no consistent projection")
        pinv = vt[:n].T @ np.diag(1.0 / s[:n]) @ u[:, :n].T
        self.mapping = np.vstack([pinv, u[:, n:].T]) @ base.mapping
        self.model = model
        cov = model.covariance
        self.std = None if cov is None else np.sqrt(np.clip(np.diag(cov), 0.0, None))
        self.covariance = cov if cov is not None and np.all(self.std > 0) else None
        if self.std is not None and not np.all(self.std > 0):
            self.std = None

    def __call__(self, values: np.ndarray) -> tuple[np.ndarray, float]:
        """The consistent values nearest to ``values`` and the largest shift (standard deviations).

        Raises
        ------
        WorkbenchError
            When the programme finds no consistent point (the solver's reason).
        """
        from workbench.identification.reduction import SDPOptions, consistent_point

        tol = SDPOptions().tolerance
        r, n = self.mapping.shape[0], self.model.size
        target = np.zeros(r)
        target[:n] = values
        # the model's parameters at the least Mahalanobis distance under its covariance; the rows beyond them are
        # zero in the model (what the controller uses), so they get a standard deviation at the verification
        # tolerance: held at zero to that tolerance, as the consistency of the model as used requires
        cov = np.zeros((r, r))
        if self.covariance is not None:
            cov[:n, :n] = self.covariance
        elif self.std is not None:
            cov[:n, :n] = np.diag(self.std ** 2)
        floor = (tol * np.maximum(np.abs(target), 1.0)) ** 2
        cov[np.diag_indices(r)] = np.maximum(np.diag(cov), floor)
        check = consistent_point(self.mapping, target, cov, SDPOptions())
        if not check.feasible:
            raise WorkbenchError("; ".join(check.violations) or check.status)
        shift = float(np.max(np.abs(check.point.shift_std[:n]))) if n else 0.0
        return np.array(check.point.values[:n]), shift


def prepare_draws(model: DynamicModel, geometry, options: RobustnessOptions = RobustnessOptions()) -> list[DrawOutcome]:
    """The draws of a model with a covariance, checked for consistency and (``options.inconsistent``) projected.

    Returns one :class:`DrawOutcome` per draw with status ``"pending"`` (to be run) or ``"failed"`` (no
    consistent point was found for it).
    """
    values = draw_parameters(model.values, model.covariance, options.draws, options.seed)
    projector = None
    nominal_has_none = None  # asked once, at the first failure: whether the estimate itself has no consistent point
    draws: list[DrawOutcome] = []
    for k, v in enumerate(values):
        eig = rigid_body_eigenvalue(replace(model, values=v), geometry, options.poses)
        if eig > 0:
            draws.append(DrawOutcome(k, v, eig, "as drawn", v, "pending"))
        elif options.inconsistent == "run":
            draws.append(DrawOutcome(k, v, eig, "run as drawn (inconsistent)", v, "pending"))
        else:
            try:
                projector = projector or ConsistentProjection(model, geometry)
                pv, shift = projector(v)
                draws.append(DrawOutcome(k, v, eig, f"projected (largest shift {shift:.3g} std)", pv, "pending"))
            except WorkbenchError as exc:
                reason = str(exc)
                if projector is not None and nominal_has_none is None:
                    try:
                        projector(model.values)
                        nominal_has_none = False
                    except WorkbenchError:
                        nominal_has_none = True
                if nominal_has_none:  # the model's form, not the draw: say so
                    reason += "; the model as identified has none either"
                draws.append(DrawOutcome(k, v, eig, f"projection failed: {reason}", v, "failed",
                                         f"no consistent point: {reason}"))
    return draws


def _prototype_of(model: DynamicModel, given: str | None, path: Path) -> str:
    if given:
        return str(given)
    m = re.fullmatch(r"prototype(\d+)", model.prototype or "")
    if m:
        return m.group(1)
    if model.prototype:
        return model.prototype
    raise ModelFileError(path, "prototype", "the prototype the model was identified on (or give --prototype)")


def _fmu_of(scenario, source: str, path: Path) -> str:
    names = [f.name for f in scenario.fmus if f.builtin and f.source == source]
    if len(names) != 1:
        raise ScenarioError(f"{path}: fmus: a scenario with one workbench {source!r} FMU for a robustness study, "
                            f"it has {len(names)}")
    return names[0]


def _matrix_text(scenario: Path, sets: dict, axis: dict[str, dict]) -> str:
    """A matrix file over the scenario: ``[set]`` for every run, one axis ``draw``."""
    q = json.dumps
    lines = ["# written by workbench robustness: one run per draw, the nominal model, the true model and the",
             "# sensitivity steps", 'name = "robustness"', f"scenario = {q(str(scenario))}", "", "[set]"]
    lines += [f"{q(k)} = {q(v) if isinstance(v, str) else repr(v)}" for k, v in sets.items()]
    for name, overrides in axis.items():
        lines += ["", f"[axes.draw.values.{q(name)}]"]
        lines += [f"{q(k)} = {q(v)}" for k, v in overrides.items()]
    return "\n".join(lines) + "\n"


def _draw_name(k: int) -> str:
    return f"d{k:03d}"


def _step_name(j: int, sign: str) -> str:
    return f"p{j:02d}{sign}"


def run_robustness(model_file: str | Path, output: str | Path, options: RobustnessOptions = RobustnessOptions(),
                   progress: Callable[[str], None] | None = None, report: bool = True) -> RobustnessResult:
    """Draw parameter sets from a model file's covariance, run the loop with each, and (``report``) write the report.

    Parameters
    ----------
    model_file : path-like
        An identified model file with a ``covariance``.
    output : path-like
        Folder: ``draws/``, ``sensitivity/``, ``matrix.toml``, ``runs/``
        (the batch's), ``draws.csv``, ``sensitivity.csv``,
        ``robustness.json``, ``index.html``.
    options : RobustnessOptions
    progress : callable, optional
        Called with a line of text at each stage.

    Returns
    -------
    RobustnessResult

    Raises
    ------
    ModelFileError
        A model file that is missing, invalid or has no covariance.
    ScenarioError
        A bad scenario, trajectory or option (before anything runs).
    """
    from workbench.batch.execute import run_matrix
    from workbench.cosim.scenario_file import load_scenario
    from workbench.robot.dynamic_model import load_model, save_model
    from workbench.robot.prototype import load_prototype

    t0 = time.perf_counter()
    say = progress or (lambda msg: None)
    path = Path(model_file).resolve()
    model = load_model(path)
    if model.covariance is None:
        raise ModelFileError(path, "covariance", "the covariance of the identified values, which robustness draws "
                                                 "from; this file has none (identify again: `workbench identify` "
                                                 "writes it)")
    if options.inconsistent not in INCONSISTENT_ACTIONS:
        raise ScenarioError(f"--inconsistent {options.inconsistent}: one of {', '.join(INCONSISTENT_ACTIONS)}")
    if not isinstance(options.draws, int) or options.draws < 1:
        raise ScenarioError(f"--draws {options.draws}: a whole number of draws, at least 1")
    if options.threshold_mm is not None and not (math.isfinite(options.threshold_mm) and options.threshold_mm > 0):
        raise ScenarioError(f"--threshold {options.threshold_mm}: a positive RMS error in mm")
    if options.stop is not None and not (math.isfinite(options.stop) and options.stop > 0):
        raise ScenarioError(f"--stop {options.stop}: a positive end time in s")
    proto = _prototype_of(model, options.prototype, path)
    geometry = load_prototype(proto).geometry
    from workbench.robot.physical import allow_if_nonphysical, physical_problem

    problem, _ = physical_problem(model, geometry)
    if problem:  # the nominal run would be refused: say so before anything is drawn
        raise ModelFileError(path, None, problem)
    scen_path = Path(options.scenario or default_scenario()).resolve()
    scenario = load_scenario(scen_path)
    ctrl, plant, traj = (_fmu_of(scenario, s, scen_path) for s in ("controller", "plant", "trajectory"))
    if scenario.metrics is None:
        raise ScenarioError(f"{scen_path}: metrics: a [metrics] table (reference and actual) for the RMS error")
    out = Path(output).resolve()
    out.mkdir(parents=True, exist_ok=True)

    say(f"{options.draws} draws of {model.name} ({model.size} parameters), seed {options.seed}")
    draws = prepare_draws(model, geometry, options)
    n_bad = sum(not d.consistent for d in draws)
    say(f"{n_bad} of {len(draws)} draws physically inconsistent ({options.inconsistent})")

    ddir, sdir = out / "draws", out / "sensitivity"
    ddir.mkdir(exist_ok=True)
    header = (f"draw of {path.name} (seed {options.seed}): a parameter set for the controller, written by "
              "workbench robustness")
    axis: dict[str, dict] = {TRUE: {f"fmus.{ctrl}.parameters.model": "true"},
                             NOMINAL: {f"fmus.{ctrl}.parameters.model": f"file:{path}"}}
    for k, d in enumerate(draws):
        if d.status == "failed":
            continue
        dm = replace(model, name=f"{model.name}-{_draw_name(d.index)}", values=d.run_values, std=None, covariance=None)
        if options.inconsistent == "run":  # as drawn, even where M(q) with J is indefinite (the run's summary says so)
            dm = allow_if_nonphysical(dm, geometry)
        f = save_model(dm, ddir / f"{_draw_name(d.index)}.toml", header=header)
        try:  # what the controller will read: a draw it refuses (a negative J, say) fails here, not the batch
            problem, _ = physical_problem(load_model(f), geometry)
        except ModelFileError as exc:
            problem = f"{exc.key}: {exc.expected}"
        if problem:
            draws[k] = replace(d, status="failed", error=f"the controller refuses it: {problem}")
            continue
        axis[_draw_name(d.index)] = {f"fmus.{ctrl}.parameters.model": f"file:{f}"}
    std = np.sqrt(np.clip(np.diag(model.covariance), 0.0, None))
    if options.sensitivity:
        sdir.mkdir(exist_ok=True)
        for j in range(model.size):
            if not std[j] > 0:
                continue
            for sign, s in (("+", 1.0), ("-", -1.0)):
                v = model.values.copy()
                v[j] += s * std[j]
                step = allow_if_nonphysical(replace(model, name=f"{model.name}-{model.keys[j]}{sign}1std", values=v,
                                                    std=None, covariance=None), geometry)  # an analysis: run it
                f = save_model(step, sdir / f"{_step_name(j, sign)}.toml",
                               header=f"{model.keys[j]} of {path.name} moved by {sign}1 std")
                try:  # a step the controller refuses (J below zero, say) is not run: its change is NaN
                    load_model(f)
                except ModelFileError as exc:
                    say(f"sensitivity: {model.keys[j]} {sign}1 std not run ({exc.key}: {exc.expected})")
                    continue
                axis[_step_name(j, sign)] = {f"fmus.{ctrl}.parameters.model": f"file:{f}"}
    sets: dict = {f"fmus.{plant}.parameters.prototype": proto, f"fmus.{ctrl}.parameters.prototype": proto,
                  f"fmus.{ctrl}.parameters.variant": "pdplus"}
    if options.trajectory is not None:
        tpath = Path(options.trajectory).resolve()
        if not tpath.is_file():
            raise ScenarioError(f"--trajectory {options.trajectory}: an existing trajectory file, not found")
        sets[f"fmus.{traj}.parameters.trajectory_file"] = f"file:{tpath}"
    if options.stop is not None:
        sets["stop"] = float(options.stop)
    matrix = out / "matrix.toml"
    text = _matrix_text(scen_path, sets, axis)
    if not matrix.is_file() or matrix.read_text() != text:
        matrix.write_text(text)
    say(f"{len(axis)} runs ({len(axis) - 2 - (2 * int(np.sum(std > 0)) if options.sensitivity else 0)} draws, "
        f"nominal, true{', sensitivity steps' if options.sensitivity else ''})")
    batch = run_matrix(matrix, out, options.run)
    say(f"{len(batch.outcomes)} runs done ({batch.n_failed} failed); the report")
    by = {o.coords.get("draw"): o for o in batch.outcomes}

    def rms_of(name: str) -> float:
        o = by.get(name)
        return float(o.rms_error_mm) if o is not None and o.status == "ok" and o.rms_error_mm is not None else math.nan

    done = []
    for d in draws:
        o = by.get(_draw_name(d.index))
        if d.status == "failed" or o is None:
            done.append(replace(d, status="failed", error=d.error or "not run"))
        elif o.status == "ok" and o.rms_error_mm is not None and math.isfinite(o.rms_error_mm):
            done.append(replace(d, status="ok", rms_mm=float(o.rms_error_mm)))
        else:
            done.append(replace(d, status="failed", error=o.error or f"run status {o.status}"))
    nominal, true = rms_of(NOMINAL), rms_of(TRUE)
    threshold = options.threshold_mm if options.threshold_mm is not None else 2.0 * true
    rows = _sensitivity(model, std, done, rms_of, nominal, options.sensitivity)
    envelope = _envelope(out, scenario, done, by)
    result = RobustnessResult(path, model, proto, options, out, tuple(done), nominal, true, threshold, tuple(rows),
                              envelope, batch, time.perf_counter() - t0)
    if report:
        from workbench.study.robustness_report import write_robustness_report

        result = replace(result, report=write_robustness_report(result))
    return result


def _sensitivity(model: DynamicModel, std: np.ndarray, draws: list[DrawOutcome], rms_of, nominal: float,
                 steps: bool) -> list[SensitivityRow]:
    from scipy.stats import spearmanr

    from workbench.robot.dynamic_model import format_combination

    ok = [d for d in draws if d.ok]
    rms = np.array([d.rms_mm for d in ok])
    rows = []
    for j, key in enumerate(model.keys):
        x = np.array([d.values[j] for d in ok])
        rho = p = math.nan
        if len(ok) >= 3 and np.ptp(x) > 0 and np.ptp(rms) > 0:
            res = spearmanr(x, rms)
            rho, p = float(res.statistic), float(res.pvalue)
        row = SensitivityRow(key, format_combination(model.combinations[j]), float(model.values[j]), float(std[j]),
                             rho, p)
        if steps:
            if std[j] > 0:
                rp, rm = rms_of(_step_name(j, "+")), rms_of(_step_name(j, "-"))
            else:  # no uncertainty: the step is the nominal run itself
                rp = rm = nominal
            row = replace(row, rms_plus_mm=rp, rms_minus_mm=rm, delta_plus_mm=rp - nominal, delta_minus_mm=rm - nominal)
        rows.append(row)
    return rows


def _error_track(run_dir: Path, scenario) -> tuple[np.ndarray, np.ndarray]:
    """Time and the instantaneous error of eq. (16) (mm) of one run's ``results.csv``."""
    from workbench.batch.run_figures import read_results_csv

    t, cols = read_results_csv(run_dir / "results.csv")
    e = np.stack([cols[a] - cols[r] for a, r in zip(scenario.metrics.actual, scenario.metrics.reference)], axis=1)
    return t, 1000.0 * np.sqrt(np.mean(e ** 2, axis=1))


def _envelope(out: Path, scenario, draws: list[DrawOutcome], by: dict) -> Envelope | None:
    tracks, t_ref = [], None
    for d in draws:
        if not d.ok:
            continue
        try:
            t, e = _error_track(out / "runs" / by[_draw_name(d.index)].run_id, scenario)
        except (OSError, KeyError, ValueError):
            continue
        if t_ref is None:
            t_ref = t
        if t.shape == t_ref.shape:
            tracks.append(e)
    if not tracks:
        return None
    a = np.array(tracks)
    nominal = None
    o = by.get(NOMINAL)
    if o is not None and o.status == "ok":
        try:
            t, e = _error_track(out / "runs" / o.run_id, scenario)
            nominal = e if t.shape == t_ref.shape else None
        except (OSError, KeyError, ValueError):
            nominal = None
    return Envelope(t_ref, np.percentile(a, LOW, axis=0), np.median(a, axis=0), np.percentile(a, HIGH, axis=0),
                    np.max(a, axis=0), nominal)


#: The identified models a study's robustness section compares, in order (whichever exist): Models 1, 2, 3.
STUDY_MODELS = ("complete", "reduced", "consistent")


@dataclass(frozen=True)
class StoredRobustness:
    """A robustness study read back from its folder (``robustness.json`` and ``draws.csv``), for the study's report.

    Attributes
    ----------
    folder : Path
    summary : dict
        :meth:`RobustnessResult.summary`.
    rms : ndarray
        RMS errors (mm) of the successful draws.
    """

    folder: Path
    summary: dict
    rms: np.ndarray

    @property
    def nominal_rms_mm(self) -> float:
        v = self.summary.get("nominal_rms_mm")
        return math.nan if v is None else float(v)

    @property
    def true_rms_mm(self) -> float:
        v = self.summary.get("true_rms_mm")
        return math.nan if v is None else float(v)


def read_robustness(folder: str | Path) -> StoredRobustness | None:
    """The study in ``folder`` (None when it has no ``robustness.json`` and ``draws.csv``)."""
    import csv

    folder = Path(folder)
    try:
        summary = json.loads((folder / "robustness.json").read_text())
        with open(folder / "draws.csv") as fh:
            rows = list(csv.DictReader(fh))
    except (OSError, ValueError):
        return None
    rms = np.array([float(r["rms_error_mm"]) for r in rows if r["status"] == "ok"])
    return StoredRobustness(folder, summary, rms[np.isfinite(rms)])


def study_robustness(models_root: str | Path, prototypes, seed: int, out_root: str | Path, scenario: Path,
                     draws: int, run: BatchOptions, progress: Callable[[str], None] | None = None) -> list[Path]:
    """The study's robustness runs: per prototype, each of Models 1-3 identified with ``seed`` that exists.

    Each runs ``draws`` draws (seed 0, no sensitivity steps: ``workbench robustness`` gives those) in the
    study's ``scenario`` into ``out_root/prototype<P>/<model>/``; a model without a covariance, or a study
    that fails, is said through ``progress`` and left out. Returns the folders written.
    """
    say = progress or (lambda msg: None)
    done = []
    for p in prototypes:
        for kind in STUDY_MODELS:
            f = Path(models_root) / "noise1" / f"prototype{p}" / f"seed{seed}" / f"{kind}.toml"
            if not f.is_file():
                continue
            dest = Path(out_root) / f"prototype{p}" / kind
            say(f"robustness: prototype {p}, {kind}: {draws} draws")
            try:
                run_robustness(f, dest, RobustnessOptions(draws=draws, seed=0, prototype=str(p), scenario=scenario,
                                                          sensitivity=False, run=run))
            except WorkbenchError as exc:
                say(f"robustness: prototype {p}, {kind}: not run ({exc})")
                continue
            done.append(dest)
    return done
