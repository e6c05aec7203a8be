"""The identification pipeline of one prototype: data, base parameters, Model 1, reduction to Model 2, validation.

:func:`simulate_data` runs the six identification trajectories and the
held-out one on the plant and writes the raw records; :func:`identify`
turns records into models: measured samples (:mod:`.experiment`), base
parameters (:mod:`.base`), the Fig. 1 loop (:mod:`.reduction`) and the
relative force-prediction error of every step on the held-out trajectory
(Fig. 8). The result holds everything the report needs.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable

import numpy as np

from workbench.errors import IdentificationError, WorkbenchError
from workbench.identification.base import BaseOptions, BaseParameters, base_parameters
from workbench.identification.excitation import ExcitationOptions, check_trajectory
from workbench.identification.experiment import (
    ExperimentOptions,
    FilterOptions,
    NoiseOptions,
    Record,
    Samples,
    concatenate,
    equation_mask,
    exact_samples,
    load_record,
    measure,
    save_record,
    simulate,
)
from workbench.identification.reduction import (
    FeasibilityCheck,
    ReductionOptions,
    ReductionResult,
    SDPOptions,
    reduce_parameters,
    sdp_check,
    sign_check,
)
from workbench.identification.wls import WLSOptions
from workbench.robot import dynamics as dyn
from workbench.robot.model import DynamicModel
from workbench.robot.prototype import Prototype, models_dir
from workbench.robot.trajectory import FourierTrajectory, load_trajectory

__all__ = [
    "IDENT_TRAJECTORIES",
    "VALIDATION_TRAJECTORY",
    "IdentificationOptions",
    "Identification",
    "trajectory_dir",
    "load_trajectories",
    "simulate_data",
    "load_data",
    "identify",
    "relative_error",
]

IDENT_TRAJECTORIES = tuple(f"ident_{k}" for k in range(1, 7))
VALIDATION_TRAJECTORY = "ident_validation"
#: Regularisation of sign(dq) in the Coulomb columns (m/s), as the prototypes use.
SMOOTHING_VELOCITY = 1e-3


def trajectory_dir() -> Path:
    """The repository's ``scenarios/trajectories`` folder."""
    return models_dir().parent / "scenarios" / "trajectories"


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
        :func:`~workbench.identification.experiment.exact_samples`).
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
    reduction: ReductionOptions = ReductionOptions()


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
    true_base : ndarray
        True values of the base parameters (Fc, Fv: the linear part of the
        prototype's friction law).
    validation_error : ndarray
        Relative RMS error of the predicted forces on the held-out
        trajectory (measured data, the equations the regression would use),
        per reduction step.
    validation_error_exact : ndarray
        The same against the plant's exact states and forces, every sample.
    sdp_3std : tuple of FeasibilityCheck
        The semidefinite check within 3 standard deviations (Model 1, Model 2).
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
    sdp_3std: tuple
    n_samples: int
    options: IdentificationOptions = field(default_factory=IdentificationOptions, compare=False)


def load_trajectories(options: IdentificationOptions, geometry) -> dict[str, FourierTrajectory]:
    """Load and check the identification and held-out trajectories.

    Raises
    ------
    IdentificationError
        A file is missing or invalid, or a trajectory leaves the workspace.
    """
    folder = Path(options.trajectories_dir) if options.trajectories_dir else trajectory_dir()
    out = {}
    for name in (*options.trajectories, options.validation):
        path = folder / f"{name}.toml"
        try:
            traj = load_trajectory(path)
        except WorkbenchError as exc:
            raise IdentificationError(str(exc)) from None
        check_trajectory(traj, geometry, options.excitation, name=str(path))
        out[name] = traj
    return out


def simulate_data(prototype: Prototype, options: IdentificationOptions, data_dir: str | Path | None = None,
                  progress: Callable[[str, float], None] | None = None) -> dict[str, Record]:
    """Run every trajectory on the plant; write ``<data_dir>/<name>.npz`` when ``data_dir`` is given.

    In engine mode the FMUs are built (when outdated) once, then copied to a
    private folder for all the runs: the runs use one build, and a rebuild in
    the shared FMU folder meanwhile (another process, an edited package)
    cannot swap an FMU under a run.
    """
    import shutil
    import tempfile

    from workbench.identification.experiment import FMUS

    trajs = load_trajectories(options, prototype.geometry)
    records = {}
    with tempfile.TemporaryDirectory(prefix="wb-ident-fmus-") as tmp:
        xopts = options.experiment
        if xopts.engine == "cosim":
            from workbench.fmu.build import build_fmu, fmu_path

            for fmu in FMUS:
                src = build_fmu(fmu, xopts.fmu_dir) if xopts.build else fmu_path(fmu, xopts.fmu_dir)
                try:
                    shutil.copyfile(src, Path(tmp) / src.name)
                except OSError as exc:
                    raise IdentificationError(f"{src}: a built {fmu} FMU (run 'workbench build'): {exc.strerror}") from None
            xopts = replace(xopts, fmu_dir=tmp, build=False)
        for name, traj in trajs.items():
            cb = (lambda f, n=name: progress(n, f)) if progress else None
            rec = simulate(prototype, traj, xopts, name=name, progress=cb)
            if data_dir is not None:
                save_record(rec, Path(data_dir) / f"{name}.npz")
            records[name] = rec
            if progress:
                progress(name, 1.0)
    return records


def load_data(prototype: Prototype, options: IdentificationOptions, data_dir: str | Path) -> dict[str, Record]:
    """Read the records written by :func:`simulate_data`, checking they match the prototype and trajectories."""
    trajs = load_trajectories(options, prototype.geometry)
    return {name: load_record(Path(data_dir) / f"{name}.npz", prototype, traj) for name, traj in trajs.items()}


def relative_error(pred: np.ndarray, tau: np.ndarray) -> float:
    """Relative RMS error ``|pred - tau| / |tau|`` over all samples and joints."""
    return float(np.linalg.norm(pred - tau) / np.linalg.norm(tau))


def _samples(record: Record, options: IdentificationOptions, stream: int) -> Samples:
    if options.noise_free:
        return exact_samples(record, options.filter, filtered=True)
    return measure(record, options.noise, options.filter, stream=stream)


def _versions() -> dict:
    import importlib.metadata as md

    out = {}
    for pkg in ("workbench", "numpy", "scipy", "cvxpy", "clarabel", "exudyn"):
        try:
            out[pkg] = md.version(pkg)
        except md.PackageNotFoundError:
            out[pkg] = "absent"
    return out


def identify(prototype: Prototype, records: dict[str, Record], options: IdentificationOptions = IdentificationOptions(),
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
    base = base_parameters(g, options.base)
    say("measurements")
    ident = concatenate([_samples(records[n], options, k) for k, n in enumerate(options.trajectories)])
    held = _samples(records[options.validation], options, len(options.trajectories))
    held_exact = exact_samples(records[options.validation], options.filter)
    if ident.size * 3 < 2 * base.rank:
        raise IdentificationError(f"identification data: {ident.size} samples for {base.rank} base parameters; need at least {-(-2 * base.rank // 3)}")
    say("regressor")
    w = base.regressor(dyn.regressor(g, ident.q, ident.dq, ident.ddq, smoothing_velocity=SMOOTHING_VELOCITY))
    w_val = base.regressor(dyn.regressor(g, held.q, held.dq, held.ddq, smoothing_velocity=SMOOTHING_VELOCITY))
    w_val_x = base.regressor(dyn.regressor(g, held_exact.q, held_exact.dq, held_exact.ddq, smoothing_velocity=SMOOTHING_VELOCITY))
    keys, combos = base.keys, base.combinations

    def check(kept, res) -> list[FeasibilityCheck]:
        return [
            sign_check(res.values, [combos[i] for i in kept], [keys[i] for i in kept]),
            sdp_check(base.mapping, kept, res.values, res.std, options.sdp),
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
    sdp3 = tuple(
        sdp_check(base.mapping, s.kept, s.result.values, s.result.std, replace(options.sdp, n_std=3.0))
        for s in (red.complete, red.reduced)
    )
    true_base = base.true_values(prototype)
    provenance = {
        "trajectories": list(options.trajectories),
        "trajectory_digests": [records[n].meta.get("trajectory", "") for n in options.trajectories],
        "validation_trajectory": options.validation,
        "data": "noise-free plant states" if options.noise_free else "noisy, filtered measurements",
        "sigma_q_m": options.noise.sigma_q,
        "sigma_tau_rel": options.noise.sigma_tau_rel,
        "noise_seed": options.noise.seed,
        "filter": f"Butterworth order {options.filter.order}, cut-off {options.filter.cutoff} Hz, filtfilt; central differences; "
                  f"trim {options.filter.trim} s, decimate by {options.filter.decimate}, equations with |dq| < {options.filter.min_speed} m/s left out",
        "controller": options.experiment.describe(),
        "engines": sorted({str(records[n].meta.get("engine", "direct")) for n in (*options.trajectories, options.validation)}),
        "base_seed": options.base.seed,
        "base_rank": base.rank,
        "samples": int(ident.size),
        "versions": _versions(),
    }

    def model(step, kind: str) -> DynamicModel:
        idx = list(step.kept)
        prov = dict(provenance)
        prov["held_out_relative_error"] = errs[red.steps.index(step)]
        prov["feasibility"] = "; ".join(f"{c.name}: {'feasible' if c.feasible else 'infeasible'}" for c in step.checks)
        return DynamicModel(
            name=f"{prototype.name}-{kind}", kind=kind,
            keys=tuple(keys[i] for i in idx), columns=tuple(base.columns[i] for i in idx),
            values=np.array(step.result.values), std=np.array(step.result.std),
            combinations=tuple(combos[i] for i in idx), smoothing_velocity=SMOOTHING_VELOCITY,
            prototype=prototype.name, provenance=prov,
        )

    return Identification(
        prototype=prototype, base=base, reduction=red,
        complete=model(red.complete, "complete"), reduced=model(red.reduced, "reduced"),
        true_base=true_base, validation_error=np.array(errs), validation_error_exact=np.array(errs_x),
        sdp_3std=sdp3, n_samples=int(ident.size), options=options,
    )
