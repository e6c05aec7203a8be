"""The identification data: the trajectories, run on the plant, and their records written and read.

:func:`load_trajectories` reads and checks the six identification
trajectories and the held-out one; :func:`simulate_data` runs them on the
plant (:mod:`.runs`) and writes the raw records; :func:`load_data` reads them
back, checking they belong to the prototype and the options. The
identification itself is :func:`workbench.experiments.pipeline.identify_records`.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Callable

from workbench.errors import IdentificationError, WorkbenchError
from workbench.experiments.measurement import Record, load_record, save_record
from workbench.experiments.runs import ExperimentOptions, simulate, simulate_timed
from workbench.identification.excitation import check_trajectory
from workbench.robot.prototype import Prototype, scenarios_dir
from workbench.robot.trajectory import FourierTrajectory, load_trajectory

if TYPE_CHECKING:  # the options type only: the pipeline is not needed to make or read the data
    from workbench.experiments.pipeline import IdentificationOptions

__all__ = ["trajectory_dir", "load_trajectories", "simulate_data", "save_records", "private_fmus", "simulation_pool",
           "submit_runs", "load_data"]


def trajectory_dir() -> Path:
    """The repository's ``scenarios/trajectories`` folder."""
    return scenarios_dir() / "trajectories"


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
                  progress: Callable[[str, float], None] | None = None, workers: int = 1,
                  meanwhile: Callable[[], None] | None = None,
                  on_record: Callable[[str, Record], None] | None = None) -> dict[str, Record]:
    """Run every trajectory on the plant; write ``<data_dir>/<name>.npz`` when ``data_dir`` is given.

    In engine mode the FMUs are built (when outdated) once, then copied to a
    private folder for all the runs (:func:`private_fmus`): the runs use one
    build, and a rebuild in the shared FMU folder meanwhile (another process,
    an edited package) cannot swap an FMU under a run. With ``workers > 1``
    the runs are spread over that many processes (:func:`simulation_pool`,
    :func:`submit_runs`; the records are the same: the runs are deterministic
    and independent).

    Parameters
    ----------
    progress : callable, optional
        ``progress(name, fraction done)``.
    workers : int
        Processes for the runs; 1 runs them here, one after the other.
    meanwhile : callable, optional
        Work of this process that does not need the records (the
        identification's preparation): with ``workers > 1`` it runs in a
        thread started once the runs are submitted, so that the pool's
        processes start first; otherwise before the runs. Its exceptions are
        its own to report: one that escapes is logged at debug level.
    on_record : callable, optional
        ``on_record(name, record)``, in this thread, as each record arrives
        (in the order the runs finish), after ``meanwhile`` has ended: a
        caller processes the records while the last runs simulate.
    """
    import tempfile

    from workbench.fmi.extract import temp_prefix

    if workers < 1:
        raise IdentificationError(f"workers: expected 1 or more, got {workers}")
    trajs = load_trajectories(options, prototype.geometry)
    records = {}
    with tempfile.TemporaryDirectory(prefix=temp_prefix("ident-fmus")) as tmp:
        xopts = private_fmus(options.experiment, tmp)
        if workers > 1:
            import concurrent.futures as cf

            with simulation_pool(min(workers, len(trajs))) as pool:
                futures = submit_runs(pool, prototype, trajs, xopts)
                side = _start_beside(meanwhile)
                try:
                    for fut in cf.as_completed(futures.values()):
                        name = next(n for n, f in futures.items() if f is fut)
                        records[name] = fut.result().record
                        if progress:
                            progress(name, 1.0)
                        if on_record:
                            side.join()
                            on_record(name, records[name])
                except BaseException:
                    for fut in futures.values():  # what has not started is not started; the pool waits for what runs
                        fut.cancel()
                    raise  # the daemon thread beside is not waited for
                side.join()
            records = {name: records[name] for name in trajs}
        else:
            _beside(meanwhile)
            for k, (name, traj) in enumerate(trajs.items()):
                cb = (lambda f, n=name: progress(n, f)) if progress else None
                records[name] = simulate(prototype, traj, _run_options(xopts, k), name=name, progress=cb)
                if progress:
                    progress(name, 1.0)
                if on_record:
                    on_record(name, records[name])
    if data_dir is not None:
        save_records(records, data_dir)
    return records


def _beside(work: Callable[[], None] | None) -> None:
    """Run ``work`` (if any); an exception is logged at debug level: its own caller meets it again where it is reported."""
    import logging

    try:
        if work is not None:
            work()
    except Exception as exc:
        logging.getLogger(__name__).debug("beside the runs: %s", exc)


def _start_beside(work: Callable[[], None] | None):
    """:func:`_beside` in a daemon thread; the thread, to ``join()``."""
    import threading

    thread = threading.Thread(target=_beside, args=(work,), name="beside-the-runs", daemon=True)
    thread.start()
    return thread


def save_records(records: dict[str, Record], data_dir: str | Path) -> None:
    """Write each record as ``<data_dir>/<name>.npz`` (what :func:`load_data` reads)."""
    for name, rec in records.items():
        save_record(rec, Path(data_dir) / f"{name}.npz")


def private_fmus(xopts: ExperimentOptions, folder: str | Path) -> ExperimentOptions:
    """The experiment options with the workbench FMUs its runs use copied into ``folder`` (built first when outdated).

    Only the engine and rig modes use FMUs; the direct mode's options come back unchanged.

    Raises
    ------
    IdentificationError
        An FMU that is not built (and may not be) or cannot be copied.
    """
    import shutil

    from workbench.experiments.runs import FMUS, RIG_FMUS

    if xopts.engine not in ("cosim", "rig"):
        return xopts
    from workbench.fmu.builder import build_fmu, fmu_path

    for fmu in (RIG_FMUS if xopts.engine == "rig" else FMUS):
        src = build_fmu(fmu, xopts.fmu_dir) if xopts.build else fmu_path(fmu, xopts.fmu_dir)
        try:
            shutil.copyfile(src, Path(folder) / src.name)
        except OSError as exc:
            raise IdentificationError(f"{src}: a built {fmu} FMU (run 'workbench build'): {exc.strerror}") from None
    return replace(xopts, fmu_dir=str(folder), build=False)


def simulation_pool(workers: int):
    """A pool of ``workers`` spawned processes for identification runs (and, in a study, the identifications).

    Spawned, so each starts clean; each ends without the C libraries'
    finalisers (:func:`~workbench.experiments.worker.end_without_finalizers`, whose module
    imports nothing else: a worker that only simulates does not import scipy). Use it as a context manager.
    """
    import concurrent.futures as cf
    import multiprocessing as mp

    from workbench.experiments.worker import end_without_finalizers

    return cf.ProcessPoolExecutor(max(1, workers), mp_context=mp.get_context("spawn"), initializer=end_without_finalizers)


def submit_runs(pool, prototype: Prototype, trajs: dict[str, FourierTrajectory], xopts: ExperimentOptions) -> dict:
    """Submit a prototype's runs to ``pool`` (options from :func:`private_fmus`); trajectory name -> future of a
    :class:`~workbench.experiments.runs.TimedRecord` (the task is :func:`~workbench.experiments.runs.simulate_timed`,
    whose module does not import scipy: a simulation worker does not pay for it)."""
    return {name: pool.submit(simulate_timed, prototype, traj, _run_options(xopts, k), name)
            for k, (name, traj) in enumerate(trajs.items())}


def _run_options(xopts: ExperimentOptions, k: int) -> ExperimentOptions:
    """The options of the ``k``-th run: on the rig, its own noise stream of the drives."""
    return replace(xopts, drive_stream=k + 1) if xopts.engine == "rig" else xopts




def load_data(prototype: Prototype, options: IdentificationOptions, data_dir: str | Path) -> dict[str, Record]:
    """Read the records written by :func:`simulate_data`, checking they match the prototype and trajectories.

    Rig records must also be of the options' engine and drive seed.
    """
    trajs = load_trajectories(options, prototype.geometry)
    out = {name: load_record(Path(data_dir) / f"{name}.npz", prototype, traj) for name, traj in trajs.items()}
    if options.experiment.engine == "rig":
        for name, rec in out.items():
            if not rec.measured or rec.meta.get("drive_seed") != options.experiment.drive_seed:
                raise IdentificationError(f"{Path(data_dir) / name}.npz: meta.drive_seed: data of drive seed "
                                          f"{rec.meta.get('drive_seed')!r}, expected {options.experiment.drive_seed}")
            if rec.meta.get("rig_off", []) != sorted(options.experiment.rig_off):
                raise IdentificationError(f"{Path(data_dir) / name}.npz: meta.rig_off: data with effects "
                                          f"{rec.meta.get('rig_off')!r} off, expected {sorted(options.experiment.rig_off)}")
    return out
