"""One prototype identified end to end, models and report written: what ``workbench identify`` and ``workbench.identify`` do.

:class:`IdentifyJob` is the typed description of the job (the command line's
flags, one field each); :func:`identify_prototype` simulates (or reloads) the
runs, identifies Models 1, 2 and 3 (:func:`~workbench.experiments.pipeline.identify_records`)
and writes ``complete.toml``, ``reduced.toml`` (only when the loop found a
feasible set; a stale one is removed), ``consistent.toml`` and the report
(:mod:`workbench.experiments.identification_report`) into the output folder.
"""

from __future__ import annotations

import math
import time
import tomllib
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Callable

from workbench.errors import IdentificationError, WorkbenchError
from workbench.experiments.data import load_data, simulate_data
from workbench.experiments.measurement import Record
from workbench.experiments.pipeline import (
    Identification,
    IdentificationFit,
    IdentificationOptions,
    RecordEquations,
    fit_equations,
    identify_records,
    prepare_identification,
    record_equations,
)
from workbench.experiments.identification_report import write_identification_report
from workbench.identification.simplification import SimplificationOptions
from workbench.robot.dynamic_model import save_model
from workbench.robot.prototype import Prototype, load_prototype, models_dir, prototype_path

__all__ = ["IdentifyJob", "IdentifiedPrototype", "SimulatedIdentification", "identify_prototype", "simulate_and_identify",
           "is_rig_file"]


@dataclass(frozen=True)
class IdentifyJob:
    """What to identify and where the results go.

    Attributes
    ----------
    prototype : str
        ``"1"``, ``"2"``, ``"3"``, ``"rig"`` or a prototype file.
    output : Path or None
        Output folder; default ``identify-<prototype name>``.
    seed : int
        Seed of the measurement noise and the drives' offsets (a rig's drive seed).
    noise_level : float
        Scale of the prototype's measurement chain (finite, >= 0; a rig measures through its own chain: 1).
    noise_free : bool
        Identify from the plant's exact states and forces.
    simplify : bool
        Apply the symmetry ties of Fig. 1's simplification step (symmetric
        legs, straight rods); off by default (the paper's 28 base parameters).
    reuse_data : bool
        Identify from the runs already in ``output/data``.
    workers : int
        Processes for the simulated runs.
    install : bool
        Also write the models and the report to ``models/identified/<prototype>/``.
    """

    prototype: str
    output: Path | None = None
    seed: int = 0
    noise_level: float = 1.0
    noise_free: bool = False
    simplify: bool = False
    reuse_data: bool = False
    workers: int = 2
    install: bool = False

    def options(self) -> IdentificationOptions:
        """The identification's options for this job; :class:`~workbench.errors.IdentificationError` for a bad level."""
        level = self.noise_level
        if not (isinstance(level, (int, float)) and math.isfinite(level) and level >= 0):
            raise IdentificationError(f"--noise-level {level}: expected a finite number >= 0")
        options = IdentificationOptions(noise_free=self.noise_free)
        options = replace(options, noise=replace(options.noise, seed=self.seed, level=level))
        if is_rig_file(self.prototype):
            if level != 1.0:
                raise IdentificationError(f"--noise-level {level:g}: the rig measures through its own chain "
                                          "(its file's levels); expected 1")
            options = replace(options, experiment=replace(options.experiment, engine="rig", drive_seed=self.seed))
        if self.simplify:
            options = replace(options, simplify=SimplificationOptions.both())
        return options

    def header(self) -> str:
        """The provenance line written at the top of the model files."""
        return (f"Identified by `workbench identify --prototype {self.prototype}`"
                f"{' --noise-free' if self.noise_free else ''}{' --simplify' if self.simplify else ''}"
                f" (seed {self.seed}, noise level {self.noise_level:g}); see the report of that run.")


@dataclass(frozen=True)
class IdentifiedPrototype:
    """What :func:`identify_prototype` wrote.

    Attributes
    ----------
    identification : Identification
        Model 1, Model 2 and what the report shows (``to_pandas()``, ``plot()``).
    output : Path
        The output folder.
    report : Path
        Its ``report.md`` (``report.html`` beside it).
    simulation_time_s, identification_time_s : float
        Wall time of the runs (or of loading them) and of the identification.
    """

    identification: Identification
    output: Path
    report: Path
    simulation_time_s: float
    identification_time_s: float

    def to_pandas(self):
        """The base parameters as a :class:`pandas.DataFrame` (see :meth:`Identification.to_pandas`)."""
        return self.identification.to_pandas()

    def plot(self, ax=None):
        """Fig. 8 of the identification (see :meth:`Identification.plot`)."""
        return self.identification.plot(ax)


def identify_prototype(job: IdentifyJob, *, on_simulation: Callable[[str, float], None] | None = None,
                       on_step: Callable[[str], None] | None = None) -> IdentifiedPrototype:
    """Identify one prototype and write its models and report.

    Parameters
    ----------
    job : IdentifyJob
    on_simulation : callable, optional
        ``on_simulation(run name, fraction done)`` while the runs simulate.
    on_step : callable, optional
        ``on_step(message)`` at each step of the identification.

    Returns
    -------
    IdentifiedPrototype
    """
    proto = load_prototype(job.prototype)
    options = job.options()
    out = Path(job.output or f"identify-{proto.name}")
    if job.reuse_data:
        t0 = time.perf_counter()
        records = load_data(proto, options, out / "data")
        t_sim = time.perf_counter() - t0
        result = identify_records(proto, records, options, progress=on_step)
        t_id = time.perf_counter() - t0 - t_sim
    else:
        run = simulate_and_identify(proto, options, out / "data", job.workers, on_simulation, on_step)
        result, t_sim, t_id = run.identification, run.simulation_time_s, run.identification_time_s
    header = job.header()
    report = _write_models(result, out, header)
    if job.install:
        _write_models(result, models_dir() / "identified" / proto.name, header)
    return IdentifiedPrototype(result, out, report, t_sim, t_id)


@dataclass(frozen=True)
class SimulatedIdentification:
    """What :func:`simulate_and_identify` returns.

    Attributes
    ----------
    records : dict of str to Record
        The runs' records, by trajectory name.
    identification : Identification
        Models 1, 2 and 3.
    simulation_time_s : float
        Wall time until the last record was in, its equations computed (those
        of the others, and the fit when the held-out record came last, were
        computed while the last runs simulated).
    identification_time_s : float
        Wall time of what followed: the validation errors and the models (the
        fit and the reduction too when they could not start earlier).
    """

    records: dict[str, Record]
    identification: Identification
    simulation_time_s: float
    identification_time_s: float


def simulate_and_identify(prototype: Prototype, options: IdentificationOptions = IdentificationOptions(),
                          data_dir: str | Path | None = None, workers: int = 2,
                          on_simulation: Callable[[str, float], None] | None = None,
                          on_step: Callable[[str], None] | None = None) -> SimulatedIdentification:
    """Simulate a prototype's identification runs and identify it, the work spread over the machine's cores.

    With ``workers > 1`` the runs go to a pool of that many processes
    (:func:`~workbench.experiments.data.simulate_data`); this process
    meanwhile prepares the identification (imports, base parameters,
    semidefinite programmes: :func:`~workbench.experiments.pipeline.prepare_identification`)
    and computes each record's equations as the record arrives
    (:func:`~workbench.experiments.pipeline.record_equations`); once the six
    excitation records are in, it fits Model 1 and runs the Fig. 1 loop
    (:func:`~workbench.experiments.pipeline.fit_equations`) while the
    held-out run still simulates (the pool starts it last), so that after the
    last run only its equations and the validation errors are left. The models are
    the same bit for bit as :func:`~workbench.experiments.pipeline.identify_records`
    on the same records (tested).

    Parameters
    ----------
    prototype : Prototype
    options : IdentificationOptions
    data_dir : path, optional
        Where the records are written (``<name>.npz``); not written without it.
    workers : int
        Processes for the runs.
    on_simulation, on_step : callable, optional
        As in :func:`identify_prototype`.

    Raises
    ------
    IdentificationError
        A run or the identification fails.
    """
    equations: dict[str, RecordEquations] = {}
    fitted: list[IdentificationFit] = []

    def take(name: str, record: Record) -> None:
        try:
            equations[name] = record_equations(prototype, name, record, options)
            if (not fitted and options.validation not in equations
                    and all(n in equations for n in options.trajectories)):
                fitted.append(fit_equations(prototype, equations, options))  # while the held-out run simulates
        except WorkbenchError:  # left for identify_records, which meets the record again and says what is wrong
            pass

    t0 = time.perf_counter()
    prepare = (lambda: prepare_identification(prototype, options)) if workers > 1 else None
    records = simulate_data(prototype, options, data_dir, progress=on_simulation, workers=workers, meanwhile=prepare,
                            on_record=take)
    t_sim = time.perf_counter() - t0
    result = identify_records(prototype, records, options, progress=on_step, equations=equations,
                              fit=fitted[0] if fitted else None)
    return SimulatedIdentification(records, result, t_sim, time.perf_counter() - t0 - t_sim)


def _write_models(result: Identification, folder: Path, header: str) -> Path:
    """The three models (Model 2 only when there is one, a stale file removed) and the report into ``folder``."""
    for kind, model in (("complete", result.complete), ("reduced", result.reduced), ("consistent", result.consistent)):
        if model is not None:
            save_model(model, folder / f"{kind}.toml", header=header)
        else:
            (folder / f"{kind}.toml").unlink(missing_ok=True)
    return write_identification_report(result, folder)




def is_rig_file(spec: str) -> bool:
    """Whether a prototype argument names a rig file (a ``[rig]`` table beside the prototype's)."""
    try:
        return "rig" in tomllib.loads(prototype_path(spec).read_text())
    except (OSError, tomllib.TOMLDecodeError):
        return False
