"""The identification pipeline of one prototype: data, base parameters, Models 1, 2 and 3, validation.

The records come from :mod:`.data` (the trajectories run on the plant);
:func:`identify` turns them into models: measured samples (:mod:`.measurement`), base
parameters (:mod:`workbench.identification.base`), the Fig. 1 loop
(:mod:`workbench.identification.reduction`) and the
relative force-prediction error of every step on the held-out trajectory
(Fig. 8). The result holds everything the report needs.

The three models, each named for what it is:

* Model 1 (``complete``), the paper's complete model: every base
  parameter (28 without the symmetry ties), weighted least squares.
* Model 2 (``reduced``), the paper's relevant set: the Fig. 1 loop on
  Model 1, the kept estimate judged as identified (the sign rule, then a
  consistent standard set whose image equals the kept values, the removed
  parameters free in that check; the controller sets them to zero). Its
  values are its own least-squares estimate, unshifted. When the loop
  reaches its floor without a feasible set there is no Model 2: the
  identification says so and the study runs no Model 2 for that seed.
* Model 3 (``consistent``), ours: Model 1 moved to the nearest physically
  consistent point (least Mahalanobis distance under Model 1's
  covariance, all parameters kept). Not the paper's Model 2.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from workbench.errors import IdentificationError
from workbench.identification.base import BaseOptions, BaseParameters, base_parameters
from workbench.identification.checks import least_rigid_body_eigenvalue, relative_error
from workbench.identification.excitation import ExcitationOptions
from workbench.experiments.measurement import (
    FilterOptions,
    NoiseOptions,
    Record,
    Samples,
    concatenate,
    equation_mask,
    exact_samples,
    measure,
)
from workbench.experiments.runs import ExperimentOptions
from workbench.identification.reduction import (
    FeasibilityCheck,
    ReductionOptions,
    ReductionResult,
    SDPOptions,
    consistent_point,
    prepare_checks,
    reduce_parameters,
    sdp_check,
    sign_check,
)
from workbench.identification.simplification import SimplificationOptions
from workbench.identification.wls import WLSOptions
from workbench.robot import dynamics as dyn
from workbench.robot.dynamic_model import DynamicModel, true_model
from workbench.robot.prototype import Prototype

__all__ = [
    "IDENT_TRAJECTORIES",
    "VALIDATION_TRAJECTORY",
    "IdentificationOptions",
    "Identification",
    "RecordEquations",
    "record_equations",
    "IdentificationFit",
    "fit_equations",
    "prepare_identification",
    "identify_records",
]

IDENT_TRAJECTORIES = tuple(f"ident_{k}" for k in range(1, 7))
VALIDATION_TRAJECTORY = "ident_validation"
#: Regularisation of sign(dq) in the Coulomb columns (m/s), as the prototypes use.
SMOOTHING_VELOCITY = 1e-3


@dataclass(frozen=True)
class IdentificationOptions:
    """Everything that decides an identification.

    Attributes
    ----------
    trajectories : tuple of str
        Identification trajectory names (files ``<name>.toml``).
    validation : str
        Held-out trajectory.
    trajectories_dir : str or None
        Folder of the trajectory files (default: ``scenarios/trajectories``).
    noise_free : bool
        Identify from the plant's exact states and forces (no noise; the
        same zero-phase filter on all of them, see
        :func:`~workbench.experiments.measurement.exact_samples`).
    noise : NoiseOptions
        Scale (``level``) of the prototype's measurement chain and the seed.
    simplify : SimplificationOptions
        The simplification step of Fig. 1 (symmetric legs, straight rods):
        off by default, the paper's models have the 28 untied base parameters.
    sdp : SDPOptions
        The physical bounds of the feasibility check and of Model 3's projection.
    reduction : ReductionOptions
        The loop; its floor is one parameter, and reaching it without a
        feasible set is reported (no Model 2), not an error.
    """

    trajectories: tuple[str, ...] = IDENT_TRAJECTORIES
    validation: str = VALIDATION_TRAJECTORY
    trajectories_dir: str | None = None
    noise_free: bool = False
    excitation: ExcitationOptions = ExcitationOptions()
    experiment: ExperimentOptions = ExperimentOptions()
    noise: NoiseOptions = NoiseOptions()
    filter: FilterOptions = FilterOptions()
    base: BaseOptions = BaseOptions()
    wls: WLSOptions = WLSOptions()
    sdp: SDPOptions = SDPOptions()
    reduction: ReductionOptions = ReductionOptions(allow_infeasible=True)
    simplify: SimplificationOptions = SimplificationOptions()
    eigen_poses: int = 1000


@dataclass(frozen=True)
class Identification:
    """The result of :func:`identify`.

    Attributes
    ----------
    prototype : Prototype
    base : BaseParameters
    reduction : ReductionResult
        Its step 0 is Model 1; ``reduction.reduced`` is Model 2 (None when
        the loop reached its floor without a feasible set).
    complete, reduced, consistent : DynamicModel
        Model 1 (the weighted least-squares estimate of every base
        parameter), Model 2 (the first feasible set of the loop at its own
        estimate; None when there is none) and Model 3 (Model 1 at the
        nearest physically consistent point). Each carries its covariance.
    reduced_checks : tuple of FeasibilityCheck
        The checks of Model 2's set (empty without Model 2); the semidefinite
        one holds the consistent standard set (``point.phi``) whose image its
        kept values are, the removed parameters free.
    consistent_check : FeasibilityCheck
        The projection that gives Model 3 (``point.phi``: its standard set).
    true_base : ndarray
        True values of the base parameters (Fc, Fv: the linear part of the
        prototype's friction law).
    validation_error : ndarray
        Relative RMS error of the predicted forces on the held-out
        trajectory (measured data, the equations the regression would use),
        per reduction step.
    validation_error_exact : ndarray
        The same against the plant's exact states and forces, every sample.
    consistent_error : tuple of float
        Model 3's held-out relative errors (measured, exact).
    held_out_force_rms : float
        RMS of the plant's exact forces on the held-out run (N): times
        ``validation_error_exact``, the RMS force error in newtons.
    complete_check : tuple of FeasibilityCheck
        The loop's own check of Model 1 (sign rule, then the semidefinite
        check with nothing removed): its first step's checks.
    least_eigenvalue : dict
        Least eigenvalue of the rigid-body mass matrix ``M - diag(J)`` (kg)
        over ``eigen_poses`` random workspace poses, for ``complete``,
        ``reduced`` (its removed parameters at zero, as the controller uses
        it; absent without Model 2), ``consistent`` and ``true``.
    n_samples : int
    """

    prototype: Prototype
    base: BaseParameters
    reduction: ReductionResult
    complete: DynamicModel
    reduced: DynamicModel | None
    consistent: DynamicModel
    true_base: np.ndarray
    validation_error: np.ndarray
    validation_error_exact: np.ndarray
    consistent_error: tuple
    held_out_force_rms: float
    complete_check: tuple
    consistent_check: FeasibilityCheck
    least_eigenvalue: dict
    reduced_checks: tuple
    n_samples: int
    options: IdentificationOptions = field(default_factory=IdentificationOptions, compare=False)

    @property
    def models(self) -> dict:
        """The identified models by kind (``complete``, ``reduced`` when there is one, ``consistent``)."""
        out = {"complete": self.complete, "reduced": self.reduced, "consistent": self.consistent}
        return {k: m for k, m in out.items() if m is not None}

    def to_pandas(self):
        """The base parameters as a :class:`pandas.DataFrame` indexed by key (the columns of ``parameters.csv``)."""
        from workbench.experiments.identification_report import parameter_rows
        from workbench.tables import require_pandas

        pd = require_pandas()
        rows = parameter_rows(self)
        return pd.DataFrame(rows[1:], columns=rows[0]).set_index("key")

    def plot(self, ax=None):
        """Fig. 8: the held-out force error against the number of parameters; returns the matplotlib axes."""
        from workbench.experiments.identification_report import plot_fig8

        return plot_fig8(self, ax)


@dataclass(frozen=True)
class RecordEquations:
    """The equations one record gives the identification: its samples and their base regressor.

    What :func:`identify_records` computes from each record before it fits.
    A caller that gets the records one by one (the runs of a pool finishing)
    computes each as it comes (:func:`record_equations`) and passes them in;
    the models are the same bit for bit, since the regressor is computed
    sample by sample (tested).

    Attributes
    ----------
    name : str
        The trajectory's name.
    samples : Samples
        The measured (or, noise-free, the exact filtered) samples.
    regressor : ndarray, shape (N, 3, n_base)
        Their base regressor.
    exact, exact_regressor : Samples and ndarray, or None
        The held-out trajectory only: the plant's exact samples and their
        base regressor (the error against the true forces).
    """

    name: str
    samples: Samples
    regressor: np.ndarray
    exact: Samples | None = None
    exact_regressor: np.ndarray | None = None


def record_equations(prototype: Prototype, name: str, record: Record,
                     options: IdentificationOptions = IdentificationOptions()) -> RecordEquations:
    """The equations of the record of trajectory ``name`` (one of ``options.trajectories`` or its validation).

    Raises
    ------
    IdentificationError
        A name the options do not list, a record of another prototype, or a
        prototype without a measurement chain (measured data).
    """
    from threadpoolctl import threadpool_limits

    if name in options.trajectories:
        stream = options.trajectories.index(name)
    elif name == options.validation:
        stream = len(options.trajectories)
    else:
        raise IdentificationError(f"identification data: {name!r} is not one of the trajectories "
                                  f"{', '.join((*options.trajectories, options.validation))}")
    if record.meta.get("prototype") != prototype.name:
        raise IdentificationError(f"identification data {name}: recorded on {record.meta.get('prototype')!r}, not {prototype.name!r}")
    g = prototype.geometry
    with threadpool_limits(limits=1, user_api="blas"):
        base = base_parameters(g, options.base, options.simplify)

        def rows(s: Samples) -> np.ndarray:
            return base.regressor(dyn.regressor(g, s.q, s.dq, s.ddq, smoothing_velocity=SMOOTHING_VELOCITY))

        samples = _samples(record, prototype, options, stream)
        if name != options.validation:
            return RecordEquations(name, samples, rows(samples))
        exact = exact_samples(record, options.filter)
        return RecordEquations(name, samples, rows(samples), exact, rows(exact))


def _samples(record: Record, prototype: Prototype, options: IdentificationOptions, stream: int) -> Samples:
    if options.noise_free:
        return exact_samples(record, options.filter, filtered=True)
    if prototype.measurement is None:
        raise IdentificationError(f"{prototype.source or prototype.name}: measurement: missing table; identification "
                                  "needs the drives' measurement chain (a [measurement] section, see models/prototypes)")
    return measure(record, prototype.measurement, options.noise, options.filter, stream=stream)


def _versions() -> dict:
    import importlib.metadata as md

    out = {}
    for pkg in ("workbench", "numpy", "scipy", "cvxpy", "clarabel", "exudyn"):
        try:
            out[pkg] = md.version(pkg)
        except md.PackageNotFoundError:
            out[pkg] = "absent"
    return out


def prepare_identification(prototype: Prototype, options: IdentificationOptions = IdentificationOptions()) -> None:
    """Do now, in this process, what :func:`identify_records` pays for once per process and prototype.

    The imports (scipy.signal, cvxpy), the base parameters, the
    semidefinite programmes of the feasibility checks and the regressor of
    the mass-matrix check (about 1.5 s of CPU time together); nothing that
    depends on the data. A caller with the data still to simulate runs it
    beside the simulation (:func:`workbench.experiments.job.simulate_and_identify`:
    a thread), so the identification that follows starts warm; the results
    are the same either way.
    """
    import scipy.signal  # noqa: F401  (the measurements' filter)
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):
        base = base_parameters(prototype.geometry, options.base, options.simplify)
        prepare_checks(base.mapping, options.sdp, ties=base.ties)
        least_rigid_body_eigenvalue(true_model(prototype), prototype.geometry, options.eigen_poses)


def identify_records(prototype: Prototype, records: dict[str, Record], options: IdentificationOptions = IdentificationOptions(),
             progress: Callable[[str], None] | None = None,
             equations: dict[str, RecordEquations] | None = None,
             fit: IdentificationFit | None = None) -> Identification:
    """Identify Model 1 and Model 2 from simulated records.

    ``equations`` may hold the :func:`record_equations` of some records,
    computed while the others were still simulating; the rest are computed
    here. ``fit`` may be the :func:`fit_equations` of the excitation records,
    computed while the held-out run simulated (with the same ``equations``).
    The models are the same either way.

    The linear algebra runs on one BLAS thread: its matrices (a few
    thousand rows by at most 29 columns, 79-column regressors) gain nothing
    from a second thread, and on a machine whose cores are busy (the study's
    two identification workers, a batch beside them) OpenBLAS's waiting
    threads cost up to five times the CPU time of the whole identification.
    Measured on Prototype 1, the models came out the same bit for bit as
    with OpenBLAS's default threads.

    Raises
    ------
    IdentificationError
        Missing records, records of another prototype, too few samples, a
        rank-deficient regressor, or no feasible set.
    """
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):
        return _identify_records(prototype, records, options, progress, dict(equations or {}), fit)


@dataclass(frozen=True)
class IdentificationFit:
    """What the identification computes from the excitation records alone, before the held-out one enters.

    Model 1, the Fig. 1 loop (every step's estimate and checks) and Model 3's
    consistent point; the held-out record adds only the validation errors
    (:func:`identify_records`). A caller whose held-out run is still
    simulating computes this meanwhile (:func:`fit_equations`).

    Attributes
    ----------
    base : BaseParameters
    samples : Samples
        The excitation records' samples, stacked.
    reduction : ReductionResult
    consistent_check : FeasibilityCheck
        The projection that gives Model 3.
    messages : tuple of str
        The progress messages of the fit, said again by :func:`identify_records`.
    """

    base: BaseParameters
    samples: Samples
    reduction: ReductionResult
    consistent_check: FeasibilityCheck
    messages: tuple[str, ...] = ()


def fit_equations(prototype: Prototype, equations: dict[str, RecordEquations],
                  options: IdentificationOptions = IdentificationOptions()) -> IdentificationFit:
    """Model 1, the Fig. 1 loop and Model 3's point from the :func:`record_equations` of the excitation records.

    Raises
    ------
    IdentificationError
        A missing record, too few samples, a rank-deficient regressor, or no feasible set.
    """
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):
        return _fit(prototype, equations, options, [])


def _fit(prototype: Prototype, equations: dict[str, RecordEquations], options: IdentificationOptions,
         messages: list[str], say: Callable[[str], None] | None = None) -> IdentificationFit:
    def tell(msg: str) -> None:
        messages.append(msg)
        if say is not None:
            say(msg)

    missing = [n for n in options.trajectories if n not in equations]
    if missing:
        raise IdentificationError(f"identification data: no record of trajectory {missing[0]!r}")
    base = base_parameters(prototype.geometry, options.base, options.simplify)
    ident = concatenate([equations[n].samples for n in options.trajectories])
    if ident.size * 3 < 2 * base.rank:
        raise IdentificationError(f"identification data: {ident.size} samples for {base.rank} base parameters; need at least {-(-2 * base.rank // 3)}")
    w = np.concatenate([equations[n].regressor for n in options.trajectories])
    keys, combos = base.keys, base.combinations

    def check(kept, res) -> list[FeasibilityCheck]:
        # The paper's reading, on the kept estimate as identified: the sign rule first (cheap); only when it
        # holds, the semidefinite check (a consistent standard set whose image equals the kept values, the
        # removed parameters free). No slack and no zero for the removed ones (see SDPOptions for why).
        sign = sign_check(res.values, [combos[i] for i in kept], [keys[i] for i in kept])
        if not sign.feasible:
            return [sign, FeasibilityCheck("sdp", False, ("not run: the sign rule fails",), "skipped")]
        return [sign, sdp_check(base.mapping, kept, res.values, options.sdp, ties=base.ties)]

    def on_step(step):
        tell(f"reduction: {len(step.kept)} parameters" + (" (feasible)" if step.feasible else ""))

    mask = equation_mask(ident, options.filter)
    red = reduce_parameters(w, ident.tau, keys, check, options.reduction, options.wls, progress=on_step, mask=mask)
    tell("Model 3: the nearest consistent point to Model 1")
    r1 = red.complete.result
    c3 = consistent_point(base.mapping, r1.values, r1.covariance, options.sdp, ties=base.ties)
    return IdentificationFit(base, ident, red, c3, tuple(messages))


def _identify_records(prototype: Prototype, records: dict[str, Record], options: IdentificationOptions,
                      progress: Callable[[str], None] | None, equations: dict[str, RecordEquations],
                      fit: IdentificationFit | None) -> Identification:
    say = progress or (lambda msg: None)
    g = prototype.geometry
    for name in (*options.trajectories, options.validation):
        if name not in records:
            raise IdentificationError(f"identification data: no record of trajectory {name!r}")
        if records[name].meta.get("prototype") != prototype.name:
            raise IdentificationError(f"identification data {name}: recorded on {records[name].meta.get('prototype')!r}, not {prototype.name!r}")
    say("base parameters")
    base = base_parameters(g, options.base, options.simplify)
    say("measurements and regressor")
    for n in (*options.trajectories, options.validation):
        if n not in equations:
            equations[n] = record_equations(prototype, n, records[n], options)
    if fit is None:
        fit = _fit(prototype, equations, options, [], say)
    else:  # computed while the held-out run simulated: its messages said now, in their place
        for msg in fit.messages:
            say(msg)
    ident, red, c3 = fit.samples, fit.reduction, fit.consistent_check
    keys, combos = base.keys, base.combinations
    val = equations[options.validation]
    assert val.exact is not None and val.exact_regressor is not None  # record_equations gives them to the held-out run
    held, held_exact = val.samples, val.exact
    w_val, w_val_x = val.regressor, val.exact_regressor
    mask_val = equation_mask(held, options.filter)
    errs, errs_x = [], []
    for step in red.steps:
        idx = list(step.kept)
        errs.append(relative_error((w_val[:, :, idx] @ step.result.values)[mask_val], held.tau[mask_val]))
        errs_x.append(relative_error(w_val_x[:, :, idx] @ step.result.values, held_exact.tau))
    true_base = base.true_values(prototype)
    provenance = {
        "trajectories": list(options.trajectories),
        "trajectory_digests": [records[n].meta.get("trajectory", "") for n in options.trajectories],
        "validation_trajectory": options.validation,
        "data": "noise-free plant states" if options.noise_free else "noisy, filtered measurements",
        "measurement": _describe_chain(prototype, options),
        "noise_level": options.noise.level,
        "offset_level": options.noise.offset_level,
        "noise_seed": options.noise.seed,
        "simplification": options.simplify.describe(),
        "feasibility_rule": ("the kept estimate as identified: the sign rule, then a physically consistent standard "
                             f"set (pseudo-inertias PSD, masses >= {options.sdp.min_mass:g} kg, J, Fc, Fv >= 0) whose "
                             "image equals the kept values, the removed base parameters free; no slack"),
        "filter": f"Butterworth order {options.filter.order}, cut-off {options.filter.cutoff} Hz, filtfilt; central differences; "
                  f"trim {options.filter.trim} s, decimate by {options.filter.decimate}, equations with |dq| < {options.filter.min_speed} m/s left out",
        "controller": options.experiment.describe(),
        "engines": sorted({str(records[n].meta.get("engine", "direct")) for n in (*options.trajectories, options.validation)}),
        "base_seed": options.base.seed,
        "base_rank": base.rank,
        "samples": int(ident.size),
        "reduction_sizes": [len(s.kept) for s in red.steps],
        "validation_error": [float(e) for e in errs],
        "reduction": red.describe(),
        "versions": _versions(),
    }

    weights = base.weights

    def model(kept, kind: str, values: np.ndarray, std: np.ndarray, cov: np.ndarray, extra: dict) -> DynamicModel:
        idx = list(kept)
        prov = dict(provenance)
        prov.update(extra)
        return DynamicModel(
            name=f"{prototype.name}-{kind}", kind=kind,
            keys=tuple(keys[i] for i in idx), columns=tuple(base.columns[i] for i in idx),
            values=np.array(values), std=np.array(std),
            combinations=tuple(combos[i] for i in idx), smoothing_velocity=SMOOTHING_VELOCITY,
            prototype=prototype.name, provenance=prov,
            weights=tuple(weights[i] for i in idx) if weights else (),
            covariance=np.array(cov),
        )

    def verdict_text(checks) -> str:
        return "; ".join(f"{c.name}: {'feasible' if c.feasible else 'infeasible'}"
                         + (f" ({c.violations[0]})" if c.violations else "") for c in checks)

    c1 = red.complete.checks
    r1 = red.complete.result
    complete = model(red.complete.kept, "complete", r1.values, r1.std, r1.covariance, {
        "feasibility": "the loop's check of the complete set: " + verdict_text(c1),
        "held_out_relative_error": errs[0]})
    reduced = None
    reduced_checks: tuple = ()
    if red.reduced is not None:
        reduced_checks = red.reduced.checks
        rr = red.reduced.result
        point = next(c.point for c in reduced_checks if c.name == "sdp")
        reduced = model(red.reduced.kept, "reduced", rr.values, rr.std, rr.covariance, {
            "feasibility": "the loop's check: " + verdict_text(reduced_checks),
            "feasible_set_found": True,
            "values": "the reduced set's own weighted least-squares estimate, unshifted; the removed base parameters "
                      "are zero in the model (a consistent standard set has them at up to "
                      f"{point.removed_residual:.3g} in magnitude)",
            "covariance": "the reduced set's weighted least-squares covariance",
            "held_out_relative_error": errs[int(red.reduced_index or 0)]})  # set: a feasible set was found
    if not c3.feasible:
        raise IdentificationError(f"Model 3: {'; '.join(c3.violations)}")
    shift = float(np.max(np.abs(c3.point.shift_std)))
    all_idx = list(red.complete.kept)
    consistent_error = (relative_error((w_val[:, :, all_idx] @ c3.point.values)[mask_val], held.tau[mask_val]),
                        relative_error(w_val_x[:, :, all_idx] @ c3.point.values, held_exact.tau))
    consistent = model(red.complete.kept, "consistent", c3.point.values, r1.std, r1.covariance, {
        "feasibility": "physically consistent by construction (the image of the standard set found)",
        "values": ("ours, not the paper's Model 2: Model 1 moved to the nearest physically consistent point (least "
                   f"Mahalanobis distance under Model 1's covariance); largest shift {shift:.3g} std"),
        "covariance": ("Model 1's weighted least-squares covariance: the projection is not linear (its active "
                       "constraints change with the estimate), so a draw of Model 3 is the projection of a draw of "
                       "Model 1 from this covariance"),
        "held_out_relative_error": consistent_error[0]})
    say("mass matrices")
    eig = {kind: least_rigid_body_eigenvalue(m, g, options.eigen_poses)
           for kind, m in (("complete", complete), ("reduced", reduced), ("consistent", consistent),
                           ("true", true_model(prototype))) if m is not None}
    return Identification(
        prototype=prototype, base=base, reduction=red, complete=complete, reduced=reduced, consistent=consistent,
        true_base=true_base, validation_error=np.array(errs), validation_error_exact=np.array(errs_x),
        consistent_error=consistent_error, held_out_force_rms=float(np.sqrt(np.mean(held_exact.tau ** 2))),
        complete_check=tuple(c1), consistent_check=c3, least_eigenvalue=eig,
        reduced_checks=tuple(reduced_checks), n_samples=int(ident.size), options=options,
    )


def _describe_chain(prototype: Prototype, options: IdentificationOptions) -> str:
    m = prototype.measurement
    if options.experiment.engine == "rig" and not options.noise_free:
        return (f"the rig's own chain (models/prototypes/rig.toml): motor-side encoder readings of "
                f"{1e6 * m.position_step:.4g} um counts, force from current with white noise {100 * m.current_noise:.3g} % "
                f"and offset {100 * m.current_offset:.3g} % (std) of the rated {m.rated_force:.0f} N, drive seed "
                f"{options.experiment.drive_seed}")
    if options.noise_free or m is None:
        return "exact plant states and forces"
    lv, lo = options.noise.level, options.noise.offset_level
    return (f"level {lv:g} x the prototype's chain: encoder step {1e6 * lv * m.position_step:.4g} um, force from "
            f"current with white noise {100 * lv * m.current_noise:.3g} %, and offset level {lo:g}: a current-sensor "
            f"offset {100 * lo * m.current_offset:.3g} % (std) of the rated {m.rated_force:.0f} N, which the drives' "
            "current loops regulate against (the same offset in the loop)")
