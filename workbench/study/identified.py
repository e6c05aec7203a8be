"""The study's identifications: Models 1, 2 and 3 per prototype, identification noise level and seed.

Each study seed re-identifies the models from independently noised
measurements of the same simulated experiments (the plant is deterministic,
so the seven runs of a prototype are simulated once and kept in
``<out>/identification/data/prototypeN``; the measurement chain's noise and
the drives' offsets are drawn per seed). The models are written to
:func:`model_folder`, which the study's matrix files reference through the
``{identified}`` placeholder::

    {identified}/noise<level>/prototype<P>/seed<S>/complete.toml   (Model 1)
    {identified}/noise<level>/prototype<P>/seed<S>/reduced.toml    (Model 2; absent when the loop found no feasible set)
    {identified}/noise<level>/prototype<P>/seed<S>/consistent.toml (Model 3, ours)
    {identified}/noise<level>/prototype<P>/seed<S>/drives.toml     (the drives' current-sensor offsets of that seed)
    {identified}/simplify/prototype<P>/seed<S>/...                 (the same with the symmetry ties)
    {identified}/true_linear/prototype<P>.toml                     (true parameters, linear friction)

A run of an identified model gives the plant the drives of its seed
(``drives.toml``: one measurement chain, :mod:`workbench.plant.drives`); on
the rig the drive FMU draws them from the seed, which the rig matrix sets.

The last one is the prototype's own parameters in the identification's
model class (rigid body, ``J``, linear friction at its high-speed asymptote):
the best Model 1 could be, which separates the error of the model class
from the error of the estimates.

The rig (prototype axis value :data:`RIG`, ``models/prototypes/rig.toml``)
is identified through its own loop and measurement chain (engine ``"rig"``
of :mod:`workbench.experiments.runs`): its drives' current noise
is part of the co-simulation, so its seven runs are simulated once per
identification seed (the drive seed), into
``<out>/identification/data/rig/seed<S>``. The ablation's re-identifications
on the rig with an effect off (job ``effects``, a value of the rig matrix's
``effects`` axis) go to ``data/rig/off-<effects>/seed<S>`` and
``{identified}/rig-off-<effects>/prototyperig/seed<S>/``.

Every identification also writes ``summary.json`` beside its models (sizes,
kept parameters, feasibility, least eigenvalues, held-out errors, time),
read back by :func:`read_summary` for the report.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Callable

__all__ = [
    "RIG",
    "SIMULATION_TIME_FILE",
    "is_rig",
    "rig_off",
    "identification_options",
    "IdentificationJob",
    "IdentificationSummary",
    "model_folder",
    "true_linear_file",
    "data_folder",
    "simulate_prototype_data",
    "run_identification",
    "identify_all",
    "read_summary",
]


#: The prototype axis value of the rig.
RIG = "rig"
#: Beside a prototype's simulated identification runs: the wall time their simulation took.
SIMULATION_TIME_FILE = "simulation_time.json"


def is_rig(prototype: str) -> bool:
    """Whether a prototype axis value names the rig (identified through its own chain)."""
    return str(prototype) == RIG


def rig_off(effects: str) -> tuple[str, ...]:
    """The rig effects an ablation value switches off: none for ``"all"``, every one for ``"none"``, else itself.

    Raises
    ------
    IdentificationError
        For a value that names no effect.
    """
    from workbench.errors import IdentificationError
    from workbench.experiments.runs import RIG_SWITCHES

    if effects == "all":
        return ()
    if effects == "none":
        return tuple(RIG_SWITCHES)
    if effects not in RIG_SWITCHES:
        raise IdentificationError(f"the rig's ablation: effects {effects!r}, expected all, none or one of "
                                  f"{', '.join(RIG_SWITCHES)}")
    return (effects,)


def identification_options(prototype: str, seed: int, level: str = "1", simplify: bool = False,
                           fmu_dir: str | None = None, effects: str = "all"):
    """The identification options of a study job: the default ones, seeded; on the rig, its own loop and chain.

    ``effects`` (the rig only): an ablation value, the effects switched off in the experiments (:func:`rig_off`).
    """
    from workbench.errors import IdentificationError
    from workbench.experiments.runs import ExperimentOptions
    from workbench.experiments.pipeline import IdentificationOptions
    from workbench.identification.simplification import SimplificationOptions

    opts = IdentificationOptions(experiment=ExperimentOptions(fmu_dir=fmu_dir))
    opts = replace(opts, noise=replace(opts.noise, seed=seed, level=float(level)))
    if is_rig(prototype):
        if float(level) != 1.0:
            raise IdentificationError(f"the rig: noise level {level}: the rig measures through its own chain; "
                                      "expected level 1")
        opts = replace(opts, experiment=replace(opts.experiment, engine="rig", drive_seed=seed, rig_off=rig_off(effects)))
    elif effects != "all":
        raise IdentificationError(f"prototype {prototype}: effects {effects!r}: only the rig has effects to switch off")
    if simplify:
        opts = replace(opts, simplify=SimplificationOptions.both())
    return opts


def data_folder(data_root: str | Path, prototype: str, seed: int, effects: str = "all") -> Path:
    """Where a prototype's identification runs are kept: one folder, or one per seed (and ablation value) on the rig."""
    if not is_rig(prototype):
        return Path(data_root) / f"prototype{prototype}"
    folder = Path(data_root) / RIG
    return (folder if effects == "all" else folder / f"off-{effects}") / f"seed{seed}"


@dataclass(frozen=True)
class IdentificationJob:
    """One identification of the study.

    Attributes
    ----------
    prototype : str
        The prototype axis value (``"1"``, or a prototype file).
    seed : int
        Seed of the measurement noise and the drives' offsets.
    level : str
        Noise level of the measurement chain, as the matrix names it (``"1"``).
    simplify : bool
        Apply the symmetry ties of Fig. 1's simplification step (off for
        the paper's models; the "-simp" runs identify once with them).
    effects : str
        The rig's ablation: ``"all"`` (the whole rig; every prototype), or the
        effect switched off in the experiments (:func:`rig_off`).
    """

    prototype: str
    seed: int
    level: str = "1"
    simplify: bool = False
    effects: str = "all"


@dataclass(frozen=True)
class IdentificationSummary:
    """What the report needs of one identification (also ``summary.json`` beside the models)."""

    prototype: str
    seed: int
    level: str
    simplify: bool
    complete_size: int
    reduced_size: int
    reduced_keys: list
    feasible_found: bool
    reduction: str
    complete_feasible: bool
    least_eigenvalue: dict
    held_out_error: list
    held_out_rms_n: list
    wall_time_s: float
    reduction_sizes: list
    reduction_errors: list
    effects: str = "all"
    consistent_size: int = 0
    complete_checks: list = ()
    drive_offsets: list = ()

    @property
    def sizes(self) -> dict:
        """Number of parameters per model kind (Model 2: 0 when there is none)."""
        return {"complete": self.complete_size, "reduced": self.reduced_size, "consistent": self.consistent_size}


def model_folder(root: str | Path, job: IdentificationJob) -> Path:
    """Where a job's models go (the layout the matrix files reference)."""
    sub = "simplify" if job.simplify else f"noise{job.level}"
    if job.effects != "all":
        sub = f"rig-off-{job.effects}"
    return Path(root) / sub / f"prototype{job.prototype}" / f"seed{job.seed}"


def true_linear_file(root: str | Path, prototype: str) -> Path:
    """The prototype's true parameters in the identification's model class."""
    return Path(root) / "true_linear" / f"prototype{prototype}.toml"


def simulate_prototype_data(prototype: str, data_root: str | Path, fmu_dir: str | None = None,
                            workers: int = 2, seed: int = 0, effects: str = "all") -> Path:
    """Simulate a prototype's identification runs once into ``data_root/prototypeN`` (kept when still valid).

    The rig's runs depend on the seed (its drives' noise): ``data_root/rig/seed<S>``.
    (:func:`identify_all` submits the runs of every prototype to one pool instead.)
    """
    from workbench.errors import IdentificationError
    from workbench.experiments.data import load_data, simulate_data
    from workbench.robot.prototype import load_prototype

    proto = load_prototype(prototype)
    folder = data_folder(data_root, prototype, seed, effects)
    opts = identification_options(prototype, seed if is_rig(prototype) else 0, fmu_dir=fmu_dir, effects=effects)
    try:
        load_data(proto, opts, folder)
        return folder
    except IdentificationError:
        pass
    t0 = time.perf_counter()
    simulate_data(proto, opts, folder, workers=workers)
    _write_simulation_time(folder, time.perf_counter() - t0)
    return folder


def _write_simulation_time(folder: Path, seconds: float) -> None:
    """What the simulation cost when made, for a later call's report (which reuses the data)."""
    (folder / SIMULATION_TIME_FILE).write_text(json.dumps({"wall_time_s": seconds}) + "\n")


def run_identification(job: IdentificationJob, data_root: str | Path, models_root: str | Path) -> IdentificationSummary:
    """Identify one job from the simulated data and write its models and ``summary.json``."""
    from workbench.experiments.data import load_data
    from workbench.experiments.pipeline import identify_records
    from workbench.robot.dynamic_model import save_model
    from workbench.robot.prototype import load_prototype

    t0 = time.perf_counter()
    proto = load_prototype(job.prototype)
    opts = identification_options(job.prototype, job.seed, job.level, job.simplify, effects=job.effects)
    records = load_data(proto, opts, data_folder(data_root, job.prototype, job.seed, job.effects))
    res = identify_records(proto, records, opts)
    out = model_folder(models_root, job)
    header = (f"Identified by `workbench study` (prototype {job.prototype}, identification seed {job.seed}, "
              f"noise level {job.level}, symmetry ties {'on' if job.simplify else 'off'}"
              + (f", rig effects off: {job.effects}" if job.effects != "all" else "") + ").")
    from workbench.robot.physical import allow_if_nonphysical

    # the study runs its identified models whatever they are; one whose M (J included) is indefinite says so
    save_model(allow_if_nonphysical(res.complete, proto.geometry), out / "complete.toml", header=header)
    save_model(allow_if_nonphysical(res.consistent, proto.geometry), out / "consistent.toml", header=header)
    if res.reduced is not None:
        save_model(allow_if_nonphysical(res.reduced, proto.geometry), out / "reduced.toml", header=header)
    else:  # no Model 2 for this seed: no file a run could take for one
        (out / "reduced.toml").unlink(missing_ok=True)
    offsets: list = []
    if not is_rig(job.prototype):
        from workbench.experiments.measurement import drive_offsets
        from workbench.plant.drives import save_drive_offsets

        offsets = [float(x) for x in drive_offsets(proto.measurement, opts.noise)]
        save_drive_offsets(out / "drives.toml", offsets, header=header + "\nThe drives of that seed: the current-sensor "
                           "offsets its measurement chain drew, which the loop's drives regulate against.")
    red = res.reduction
    exact = res.validation_error_exact * res.held_out_force_rms  # relative error x RMS force: N (Model 1: step 0)
    m2_err = float(res.validation_error_exact[red.reduced_index]) if red.reduced is not None else float("nan")
    summary = IdentificationSummary(
        prototype=job.prototype, seed=job.seed, level=job.level, simplify=job.simplify,
        complete_size=res.complete.size, reduced_size=res.reduced.size if res.reduced is not None else 0,
        reduced_keys=list(res.reduced.keys) if res.reduced is not None else [],
        feasible_found=bool(red.feasible_found), reduction=red.describe(),
        complete_feasible=bool(red.complete.feasible),
        least_eigenvalue={k: float(v) for k, v in res.least_eigenvalue.items()},
        held_out_error=[float(res.validation_error_exact[0]), m2_err, float(res.consistent_error[1])],
        held_out_rms_n=[float(exact[0]), m2_err * res.held_out_force_rms, float(res.consistent_error[1] * res.held_out_force_rms)],
        wall_time_s=time.perf_counter() - t0,
        reduction_sizes=[len(s.kept) for s in red.steps],
        reduction_errors=[float(e) for e in res.validation_error_exact],
        effects=job.effects,
        consistent_size=res.consistent.size,
        complete_checks=[f"{c.name}: {'holds' if c.feasible else 'fails'}" + (f" ({c.violations[0]})" if c.violations else "")
                         for c in res.complete_check],
        drive_offsets=offsets,
    )
    (out / "summary.json").write_text(json.dumps(asdict(summary), indent=1) + "\n")
    return summary


def read_summary(models_root: str | Path, job: IdentificationJob) -> IdentificationSummary | None:
    """The ``summary.json`` of a job, or None when it has not run."""
    f = model_folder(models_root, job) / "summary.json"
    try:
        return IdentificationSummary(**json.loads(f.read_text()))
    except (OSError, ValueError, TypeError):
        return None


def _write_true_linear(models_root: Path, prototype: str) -> None:
    from workbench.robot.dynamic_model import save_model, true_model
    from workbench.robot.prototype import load_prototype

    proto = load_prototype(prototype)
    m = replace(true_model(proto), name=f"{proto.name}-true-linear")
    save_model(m, true_linear_file(models_root, prototype),
               header="The prototype's own parameters in the identification's model class: rigid body, J and linear "
                      "friction (Fc, Fv; for a Stribeck prototype the high-speed asymptote of eq. 14).")


def identify_all(jobs: list[IdentificationJob], data_root: str | Path, models_root: str | Path, workers: int = 2,
                 fmu_dir: str | None = None, progress: Callable[[str], None] | None = None,
                 ) -> list[IdentificationSummary]:
    """Simulate each prototype's runs once, then run every job (in ``workers`` processes); return the summaries.

    One pool of ``workers`` processes does it all: the runs of every
    prototype whose data are missing or stale are submitted first, and a
    job as soon as its data are there (at once when they were kept), so the
    processes start once (their imports and compiled problems serve every
    task) and neither waits while the other finishes a prototype's last run.
    A prototype's ``simulation_time.json`` holds its runs' own wall times summed.
    A job whose models and summary already exist is not run again (delete
    the folder to force it).

    Raises
    ------
    IdentificationError
        When a run or an identification fails (with the job named).
    """
    import concurrent.futures as cf
    import tempfile

    from workbench.errors import IdentificationError, WorkbenchError
    from workbench.experiments.data import load_data, load_trajectories, private_fmus, save_records, simulation_pool, submit_runs
    from workbench.fmi.extract import temp_prefix
    from workbench.robot.prototype import load_prototype

    say = progress or (lambda msg: None)
    models_root = Path(models_root)

    def data_key(j: IdentificationJob) -> tuple:
        return (j.prototype, j.seed, j.effects) if is_rig(j.prototype) else (j.prototype, 0, "all")

    todo = [j for j in jobs if read_summary(models_root, j) is None
            or not (model_folder(models_root, j) / "consistent.toml").is_file()]
    done = {j: read_summary(models_root, j) for j in jobs if j not in todo}
    with tempfile.TemporaryDirectory(prefix=temp_prefix("ident-fmus")) as tmp, simulation_pool(workers) as pool:
        sims: dict[tuple, tuple[Path, dict]] = {}  # data key -> (folder, trajectory name -> future)
        private: dict[tuple, object] = {}  # one private copy of the FMUs per engine
        for p in dict.fromkeys(j.prototype for j in jobs):
            runs = sorted({(j.effects, j.seed) for j in jobs if j.prototype == p}) if is_rig(p) else [("all", 0)]
            for effects, seed in runs:
                proto = load_prototype(p)
                folder = data_folder(data_root, p, seed, effects)
                opts = identification_options(p, seed if is_rig(p) else 0, fmu_dir=fmu_dir, effects=effects)
                try:
                    load_data(proto, opts, folder)
                    continue
                except IdentificationError:
                    pass
                say(f"simulating the identification runs of prototype {p}" + (f", seed {seed}" if is_rig(p) else "")
                    + (f", {effects} off" if effects != "all" else ""))
                xo = opts.experiment
                where = (xo.engine, xo.fmu_dir, xo.build)
                if where not in private:
                    sub = Path(tmp) / str(len(private))
                    sub.mkdir()
                    private[where] = private_fmus(xo, sub)
                xopts = replace(xo, fmu_dir=private[where].fmu_dir, build=private[where].build)
                sims[(p, seed, effects)] = (folder, submit_runs(pool, proto, load_trajectories(opts, proto.geometry), xopts))
            _write_true_linear(models_root, p)
        tasks: dict = {}  # future -> ("run", data key, name) or ("job", job)
        for key, (_, futures) in sims.items():
            tasks.update({f: ("run", key, name) for name, f in futures.items()})

        def submit(j: IdentificationJob):
            fut = pool.submit(run_identification, j, str(data_root), str(models_root))
            tasks[fut] = ("job", j)
            return fut

        if todo:
            say(f"identifying {len(todo)} model sets")
        for j in todo:
            if data_key(j) not in sims:
                submit(j)
        got: dict[tuple, dict] = {key: {} for key in sims}
        pending = set(tasks)
        try:
            while pending:
                finished, pending = cf.wait(pending, return_when=cf.FIRST_COMPLETED)
                for fut in finished:
                    what = tasks[fut]
                    if what[0] == "run":
                        _, key, name = what
                        got[key][name] = fut.result()  # a failed run raises its IdentificationError
                        folder, futures = sims[key]
                        if len(got[key]) == len(futures):
                            save_records({n: got[key][n].record for n in futures}, folder)
                            _write_simulation_time(folder, sum(got[key][n].wall_time_s for n in futures))
                            pending |= {submit(j) for j in todo if data_key(j) == key}
                        continue
                    j = what[1]
                    try:
                        done[j] = fut.result()
                    except WorkbenchError as exc:
                        raise IdentificationError(f"identification of prototype {j.prototype}, seed {j.seed}, noise level "
                                                  f"{j.level}" + (f", {j.effects} off" if j.effects != "all" else "")
                                                  + f": {exc}") from None
                    say(f"identified prototype {j.prototype}, seed {j.seed}, level {j.level}"
                        + (f", {j.effects} off" if j.effects != "all" else ""))
        except BaseException:
            for fut in pending:  # what has not started is not started; the pool waits for what runs
                fut.cancel()
            raise
    return [done[j] for j in jobs]
