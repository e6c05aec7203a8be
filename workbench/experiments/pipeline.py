"""The identification pipeline of one prototype: data, base parameters, Model 1, reduction to Model 2, validation.

The records come from :mod:`.data` (the trajectories run on the plant);
:func:`identify` turns them into models: measured samples (:mod:`.measurement`), base
parameters (:mod:`workbench.identification.base`), the Fig. 1 loop
(:mod:`workbench.identification.reduction`) and the
relative force-prediction error of every step on the held-out trajectory
(Fig. 8). The result holds everything the report needs.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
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
        The simplification step of Fig. 1 (symmetric legs, straight rods: on,
        as in the paper).
    sdp : SDPOptions
        Feasibility in the paper's sense: removed parameters at zero, kept
        ones within 3 standard deviations of a physically consistent set.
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
        Its step 0 is Model 1; ``reduction.reduced`` is Model 2.
    complete, reduced : DynamicModel
        Model 1 (the weighted least-squares estimate) and Model 2 (the
        nearest physically consistent point within ``sdp.n_std`` standard
        deviations of its estimate, removed parameters at zero).
    reduced_estimate : ndarray
        Model 2's weighted least-squares values before that projection.
    reduced_checks : tuple of FeasibilityCheck
        The checks of Model 2's set; the semidefinite one holds the
        consistent point (``point.phi``) whose image Model 2 is.
    true_base : ndarray
        True values of the base parameters (Fc, Fv: the linear part of the
        prototype's friction law).
    validation_error : ndarray
        Relative RMS error of the predicted forces on the held-out
        trajectory (measured data, the equations the regression would use),
        per reduction step.
    validation_error_exact : ndarray
        The same against the plant's exact states and forces, every sample.
    reduced_error : tuple of float
        Model 2's held-out relative errors (measured, exact) at its
        consistent values (``validation_error`` holds the estimates').
    held_out_force_rms : float
        RMS of the plant's exact forces on the held-out run (N): times
        ``validation_error_exact``, the RMS force error in newtons.
    complete_check : FeasibilityCheck
        The strict semidefinite check of Model 1 (reported: the paper finds
        models above 12 parameters infeasible).
    least_eigenvalue : dict
        Least eigenvalue of the rigid-body mass matrix ``M - diag(J)`` (kg)
        over ``eigen_poses`` random workspace poses, for ``complete``,
        ``reduced`` and ``true``.
    n_samples : int
    """

    prototype: Prototype
    base: BaseParameters
    reduction: ReductionResult
    complete: DynamicModel
    reduced: DynamicModel
    true_base: np.ndarray
    validation_error: np.ndarray
    validation_error_exact: np.ndarray
    reduced_error: tuple
    held_out_force_rms: float
    complete_check: FeasibilityCheck
    least_eigenvalue: dict
    reduced_estimate: np.ndarray
    reduced_checks: tuple
    n_samples: int
    options: IdentificationOptions = field(default_factory=IdentificationOptions, compare=False)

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


def identify_records(prototype: Prototype, records: dict[str, Record], options: IdentificationOptions = IdentificationOptions(),
             progress: Callable[[str], None] | None = None) -> Identification:
    """Identify Model 1 and Model 2 from simulated records.

    Raises
    ------
    IdentificationError
        Missing records, records of another prototype, too few samples, a
        rank-deficient regressor, or no feasible set.
    """
    say = progress or (lambda msg: None)
    g = prototype.geometry
    for name in (*options.trajectories, options.validation):
        if name not in records:
            raise IdentificationError(f"identification data: no record of trajectory {name!r}")
        if records[name].meta.get("prototype") != prototype.name:
            raise IdentificationError(f"identification data {name}: recorded on {records[name].meta.get('prototype')!r}, not {prototype.name!r}")
    say("base parameters")
    base = base_parameters(g, options.base, options.simplify)
    say("measurements")
    ident = concatenate([_samples(records[n], prototype, options, k) for k, n in enumerate(options.trajectories)])
    held = _samples(records[options.validation], prototype, options, len(options.trajectories))
    held_exact = exact_samples(records[options.validation], options.filter)
    if ident.size * 3 < 2 * base.rank:
        raise IdentificationError(f"identification data: {ident.size} samples for {base.rank} base parameters; need at least {-(-2 * base.rank // 3)}")
    say("regressor")
    w = base.regressor(dyn.regressor(g, ident.q, ident.dq, ident.ddq, smoothing_velocity=SMOOTHING_VELOCITY))
    w_val = base.regressor(dyn.regressor(g, held.q, held.dq, held.ddq, smoothing_velocity=SMOOTHING_VELOCITY))
    w_val_x = base.regressor(dyn.regressor(g, held_exact.q, held_exact.dq, held_exact.ddq, smoothing_velocity=SMOOTHING_VELOCITY))
    keys, combos = base.keys, base.combinations

    def check(kept, res) -> list[FeasibilityCheck]:
        # The semidefinite check decides. The paper's sign check is reported beside it: on the raw estimate it
        # would refuse a value one standard deviation below zero that the 3-std band of the strict check allows.
        return [
            sign_check(res.values, [combos[i] for i in kept], [keys[i] for i in kept], decides=False),
            sdp_check(base.mapping, kept, res.values, res.std, options.sdp, ties=base.ties, covariance=res.covariance),
        ]

    def on_step(step):
        say(f"reduction: {len(step.kept)} parameters" + (" (feasible)" if step.feasible else ""))

    mask = equation_mask(ident, options.filter)
    mask_val = equation_mask(held, options.filter)
    red = reduce_parameters(w, ident.tau, keys, check, options.reduction, options.wls, progress=on_step, mask=mask)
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
        "noise_seed": options.noise.seed,
        "simplification": options.simplify.describe(),
        "feasibility_rule": (f"removed base parameters {options.sdp.removed}; kept within {options.sdp.n_std:g} std of "
                             f"a consistent set (pseudo-inertias PSD, masses >= {options.sdp.min_mass:g} kg, "
                             "J, Fc, Fv >= 0); the paper's sign check reported beside it"),
        "filter": f"Butterworth order {options.filter.order}, cut-off {options.filter.cutoff} Hz, filtfilt; central differences; "
                  f"trim {options.filter.trim} s, decimate by {options.filter.decimate}, equations with |dq| < {options.filter.min_speed} m/s left out",
        "controller": options.experiment.describe(),
        "engines": sorted({str(records[n].meta.get("engine", "direct")) for n in (*options.trajectories, options.validation)}),
        "base_seed": options.base.seed,
        "base_rank": base.rank,
        "samples": int(ident.size),
        "versions": _versions(),
    }

    weights = base.weights

    def model(step, kind: str, values: np.ndarray, extra: dict) -> DynamicModel:
        idx = list(step.kept)
        prov = dict(provenance)
        prov["held_out_relative_error"] = errs[red.steps.index(step)]
        prov.update(extra)
        return DynamicModel(
            name=f"{prototype.name}-{kind}", kind=kind,
            keys=tuple(keys[i] for i in idx), columns=tuple(base.columns[i] for i in idx),
            values=np.array(values), std=np.array(step.result.std),
            combinations=tuple(combos[i] for i in idx), smoothing_velocity=SMOOTHING_VELOCITY,
            prototype=prototype.name, provenance=prov,
            weights=tuple(weights[i] for i in idx) if weights else (),
            covariance=np.array(step.result.covariance),
        )

    say("feasibility of Model 1")
    c1 = sdp_check(base.mapping, red.complete.kept, red.complete.result.values, red.complete.result.std, options.sdp,
                   ties=base.ties, covariance=red.complete.result.covariance)
    if red.feasible_found:
        reduced_checks = red.reduced.checks
    else:
        red, reduced_checks = _fallback(red, base, options)
    point = next(c.point for c in reduced_checks if c.name == "sdp")
    shift = float(np.max(np.abs(point.shift_std))) if point.shift_std.size else 0.0
    complete = model(red.complete, "complete", red.complete.result.values, {
        "feasibility": f"strict check: {'feasible' if c1.feasible else 'infeasible'}"
                       + (f" ({c1.violations[0]})" if c1.violations else ""),
        "reduction_sizes": [len(s.kept) for s in red.steps],
        "validation_error": [float(e) for e in errs]})
    reduced = model(red.reduced, "reduced", point.values, {
        "feasibility": red.fallback or "; ".join(f"{c.name}: {'feasible' if c.feasible else 'infeasible'}"
                                                for c in reduced_checks),
        "feasible_set_found": red.feasible_found,
        "values": f"the nearest physically consistent point to the least-squares estimate: largest shift "
                  f"{shift:.3g} std (bound {options.sdp.n_std:g})",
        "estimate": [float(v) for v in red.reduced.result.values]})
    kidx = list(red.reduced.kept)
    reduced_error = (relative_error((w_val[:, :, kidx] @ reduced.values)[mask_val], held.tau[mask_val]),
                     relative_error(w_val_x[:, :, kidx] @ reduced.values, held_exact.tau))
    say("mass matrices")
    eig = {kind: least_rigid_body_eigenvalue(m, g, options.eigen_poses)
           for kind, m in (("complete", complete), ("reduced", reduced), ("true", true_model(prototype)))}
    return Identification(
        prototype=prototype, base=base, reduction=red, complete=complete, reduced=reduced,
        true_base=true_base, validation_error=np.array(errs), validation_error_exact=np.array(errs_x),
        reduced_error=reduced_error, held_out_force_rms=float(np.sqrt(np.mean(held_exact.tau ** 2))),
        complete_check=c1, least_eigenvalue=eig, reduced_estimate=np.array(red.reduced.result.values),
        reduced_checks=tuple(reduced_checks), n_samples=int(ident.size), options=options,
    )


def _fallback(red: ReductionResult, base: BaseParameters, options: IdentificationOptions):
    """Model 2 when no set is feasible: the set whose nearest consistent point needs the smallest shift.

    The paper's loop ends with a feasible set; when ours finds none (the
    strict check fails at every size), the controller still needs a model
    whose mass matrix is positive definite. The natural extension of the
    rule is the set that comes closest to feasibility: for every step, the
    nearest physically consistent point with the removed parameters at zero
    and no bound on the shift; Model 2 is the step whose largest shift (in
    standard deviations) is smallest (the larger set on a tie). Model 1
    always has such a point, so a Model 2 always exists. The model's
    provenance and the reports say that the paper's rule did not end.
    """
    import math

    unbounded = replace(options.sdp, n_std=math.inf)
    best = None
    for k, step in enumerate(red.steps):
        chk = sdp_check(base.mapping, step.kept, step.result.values, step.result.std, unbounded, ties=base.ties,
                        covariance=step.result.covariance)
        if not chk.feasible:
            continue
        shift = float(np.max(np.abs(chk.point.shift_std)))
        if best is None or shift < best[0]:
            best = (shift, k, chk)
    if best is None:
        raise IdentificationError("reduction: no parameter set has a physically consistent point, not even Model 1's")
    shift, k, chk = best
    step = red.steps[k]
    note = (f"no set is feasible within {options.sdp.n_std:g} std with the removed parameters at zero; Model 2 is "
            f"the set closest to feasible ({len(step.kept)} parameters), at its nearest physically consistent "
            f"point (largest shift {shift:.3g} std)")
    checks = tuple(c for c in step.checks if c.name != "sdp") + (chk,)
    return replace(red, reduced_index=k, fallback=note), checks


def _describe_chain(prototype: Prototype, options: IdentificationOptions) -> str:
    m = prototype.measurement
    if options.experiment.engine == "rig" and not options.noise_free:
        return (f"the rig's own chain (models/prototypes/rig.toml): motor-side encoder readings of "
                f"{1e6 * m.position_step:.4g} um counts, force from current with white noise {100 * m.current_noise:.3g} % "
                f"and offset {100 * m.current_offset:.3g} % (std) of the rated {m.rated_force:.0f} N, drive seed "
                f"{options.experiment.drive_seed}")
    if options.noise_free or m is None:
        return "exact plant states and forces"
    lv = options.noise.level
    return (f"level {lv:g} x the prototype's chain: encoder step {1e6 * lv * m.position_step:.4g} um, force from "
            f"current with white noise {100 * lv * m.current_noise:.3g} % and offset {100 * lv * m.current_offset:.3g} % "
            f"(std) of the rated {m.rated_force:.0f} N")
