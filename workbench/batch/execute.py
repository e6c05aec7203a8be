"""Running a matrix's runs: local worker processes or a Dask cluster, with resume and per-run failures.

:func:`run_batch` loads and validates the whole matrix (every run's scenario
against its FMUs' model descriptions) before anything runs, builds the
workbench FMUs once in the calling process, skips runs whose results exist
for the same scenario content, and hands the others to an executor:

* local: a :class:`concurrent.futures.ProcessPoolExecutor` with ``workers``
  processes (spawned, so each starts clean);
* Dask: a ``dask.distributed.Client`` connected to ``scheduler``; an
  unreachable scheduler is one :class:`~workbench.errors.WorkbenchError` line
  after ``connect_timeout`` seconds.

Each run writes ``DIR/runs/<run_id>/results.csv``, ``summary.json`` and, last,
``run.json`` (run id, coordinates, content hash, status, error, metrics):
a run counts as done only when ``run.json`` says ``ok`` for the same hash.
The workbench FMUs are copied into ``DIR/fmus/`` when the batch starts, so
that every run of one call uses one build of them. A
run that fails (an FMU error, an exception in the worker, a crashed worker)
is recorded with its reason and the others go on.
"""

from __future__ import annotations

import os
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable

from workbench.batch.task import RunOutcome, RunTask, execute_run, one_line_capped, read_outcome, write_outcome
from workbench.errors import ScenarioError, WorkbenchError

__all__ = ["BatchOptions", "BatchResult", "BatchInterrupted", "prepare_batch", "run_matrix", "collect_batch",
           "ProgressLines", "LOG_EVERY_S"]


@dataclass(frozen=True)
class BatchOptions:
    """How a batch runs.

    Attributes
    ----------
    workers : int
        Local worker processes (ignored with ``scheduler``).
    scheduler : str or None
        Address of a Dask distributed scheduler (``tcp://host:8786``).
    fmu_dir : Path or None
        Where the workbench's FMUs are built (default: the repository's ``fmus/``).
    force : bool
        Rerun every run, even those with results for the same content.
    progress : str
        ``"auto"`` (a rich progress bar when stderr is a terminal; otherwise plain lines for a log,
        :class:`ProgressLines`: at each finished run and at least every 30 s), ``"on"`` (the bar)
        or ``"off"`` (nothing).
    connect_timeout : float
        Seconds to wait for a Dask scheduler.
    timeout : float or None
        Wall-clock seconds per run: a run past them (a hung FMU) fails, naming
        the FMI call, and the batch goes on. None: no limit.
    isolate : bool
        Each run in a child process of its worker (a crash fails that run
        only). Off: in the worker itself, without starting a child per run, but
        a crash takes the worker down (its runs are then rerun one at a time).
    """

    workers: int = 2
    scheduler: str | None = None
    fmu_dir: Path | None = None
    force: bool = False
    progress: str = "auto"
    connect_timeout: float = 5.0
    timeout: float | None = None
    isolate: bool = True


@dataclass(frozen=True)
class BatchResult:
    """Outcomes of every run of a matrix, in matrix order.

    Attributes
    ----------
    matrix : Matrix
    out_dir : Path
    outcomes : tuple of RunOutcome
    wall_time_s : float
        Wall time of the whole call (validation, build and runs).
    """

    matrix: object
    out_dir: Path
    outcomes: tuple[RunOutcome, ...]
    wall_time_s: float

    @property
    def n_failed(self) -> int:
        """Number of failed runs."""
        return sum(o.status not in ("ok", "terminated") for o in self.outcomes)

    @property
    def n_skipped(self) -> int:
        """Number of runs reused from an earlier call."""
        return sum(o.skipped for o in self.outcomes)

    def to_pandas(self):
        """One row per run, in matrix order: the axes' value names, status, errors (mm), times and ``run_id``."""
        from workbench.tables import require_pandas

        pd = require_pandas()
        axes = list(self.matrix.axis_names)
        rows = [[*(o.coords.get(a, "") for a in axes), o.status, o.rms_error_mm, o.max_error_mm, o.wall_time_s,
                 o.real_time_factor, o.error, o.run_id] for o in self.outcomes]
        return pd.DataFrame(rows, columns=[*axes, "status", "rms_error_mm", "max_error_mm", "wall_time_s",
                                           "real_time_factor", "error", "run_id"])

    def plot(self, ax=None):
        """Eq. (16)'s RMS error of every run that succeeded, mm, one bar per run; returns the matplotlib axes."""
        from workbench.tables import axes

        ax = axes(ax, figsize=(max(6.4, 0.25 * len(self.outcomes)), 4.0))
        done = [o for o in self.outcomes if o.status in ("ok", "terminated") and o.rms_error_mm is not None]
        ax.bar(range(len(done)), [o.rms_error_mm for o in done])
        ax.set_xticks(range(len(done)), [o.run_id for o in done], rotation=90, fontsize=6)
        ax.set_ylabel("RMS error of eq. (16) (mm)")
        ax.set_title(f"{self.matrix.name}: {len(done)} of {len(self.outcomes)} runs")
        return ax


class BatchInterrupted(KeyboardInterrupt):
    """A batch stopped by Ctrl-C, SIGTERM or SIGHUP: ``result`` holds the outcomes so far (the rest ``interrupted``).

    It is a :class:`KeyboardInterrupt`, so a caller that does not look at it
    stops as before; ``workbench batch`` writes the report of what was done.
    """

    def __init__(self, result: "BatchResult"):
        super().__init__("the batch was interrupted")
        self.result = result


def prepare_batch(matrix_file: str | Path, out_dir: str | Path, fmu_dir: str | Path | None = None,
                  only: dict | None = None, timeout: float | None = None, isolate: bool = True,
                  variables: dict | None = None, exclude: list[dict] | None = None):
    """Load and expand a matrix, write and validate every run's scenario, build the FMUs.

    Returns
    -------
    matrix : Matrix
    tasks : list of RunTask
        In matrix order.

    Raises
    ------
    ScenarioError
        For any problem of the matrix or of a run's scenario (nothing has run).
    """
    from workbench.batch.matrix import load_matrix, write_run_scenarios
    from workbench.cosim.check import check_against_models
    from workbench.cosim.implementation import apply_implementations
    from workbench.cosim.master import MasterOptions
    from workbench.cosim.prepare import resolve_fmu_paths
    from workbench.fmi import read_model
    from workbench.fmu.builder import default_fmu_dir

    from workbench.cosim.result_files import estimated_output_bytes
    from workbench.output_dirs import check_room, claim_output_dir

    matrix = load_matrix(matrix_file, only=only, variables=variables, exclude=exclude)
    out = claim_output_dir(out_dir, "batch folder").resolve()  # before anything is written there
    fdir = Path(fmu_dir).resolve() if fmu_dir else default_fmu_dir().resolve()
    written = write_run_scenarios(matrix, out / "runs")
    check_room(out, sum(estimated_output_bytes(sc) for _, sc, _ in written.values()), "batch folder")
    snap_dir = out / "fmus"
    built: dict[str, Path] = {}
    model_cache: dict[Path, object] = {}
    opts = MasterOptions(fmu_dir=fdir, build_missing=True)
    tasks = []
    for run in matrix.runs:
        f, sc, digest = written[run.run_id]
        try:
            apply_implementations(sc)  # the native FMUs the run asks for, built once here, not per worker
            need = [s.source for s in sc.fmus if s.builtin and s.source not in built]
            if need:
                paths = resolve_fmu_paths(sc, fmu_dir=opts.fmu_dir, build=opts.build_missing)
                for s in sc.fmus:
                    if s.builtin and s.source not in built:
                        built[s.source] = _snapshot(paths[s.name], snap_dir)
            paths = {s.name: (built[s.source] if s.builtin else Path(s.source)) for s in sc.fmus}
            models = {}
            for s in sc.fmus:
                p = paths[s.name]
                if p not in model_cache:
                    try:
                        model_cache[p] = read_model(p)
                    except WorkbenchError as exc:
                        raise ScenarioError(f"{sc.path}: fmus.{s.name}.fmu: a valid co-simulation FMU ({exc})") from None
                models[s.name] = model_cache[p]
            check_against_models(sc, models)
        except WorkbenchError as exc:
            raise ScenarioError(f"{matrix.path}: run {run.run_id}: {exc}") from None
        tasks.append(RunTask(run.run_id, str(f), str(f.parent), str(snap_dir), run.coords, digest, timeout, isolate))
    return matrix, tasks


def _snapshot(fmu: Path, snap_dir: Path) -> Path:
    """Copy a built workbench FMU into the batch folder: every run of the batch uses this one build,
    even if the shared ``fmus/`` folder is rebuilt meanwhile (its hash covers all of the workbench's code)."""
    import shutil

    snap_dir.mkdir(parents=True, exist_ok=True)
    target = snap_dir / fmu.name
    tmp = snap_dir / f".{fmu.name}.{os.getpid()}"
    shutil.copy2(fmu, tmp)
    os.replace(tmp, target)
    return target


#: Off a terminal, the longest time between two progress lines (s).
LOG_EVERY_S = 30.0


def _duration(seconds: float) -> str:
    s = int(round(seconds))
    return f"{s // 3600}h{s % 3600 // 60:02d}m{s % 60:02d}s" if s >= 3600 else f"{s // 60}m{s % 60:02d}s"


class ProgressLines:
    """Progress as plain lines on stderr, for a log: at each finished run and at least every ``every`` s.

    Each line: ``label: done/total runs, N failed, elapsed T, about R left`` (the estimate from the
    mean time per finished run so far; "estimate after the first run" before one has finished).
    """

    def __init__(self, total: int, label: str, every: float = LOG_EVERY_S, stream=None):
        import threading

        self.total, self.label, self.every = total, label, every
        self.done = self.failed = 0
        self._stream = stream if stream is not None else sys.stderr
        self._t0 = time.perf_counter()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self.line(f"{label}: {total} runs to do")
        self._thread = threading.Thread(target=self._beat, name="progress-lines", daemon=True)
        self._thread.start()

    def _beat(self) -> None:
        while not self._stop.wait(self.every):
            self.line(self.status())

    def status(self) -> str:
        """The current line."""
        elapsed = time.perf_counter() - self._t0
        left = (f"about {_duration(elapsed / self.done * (self.total - self.done))} left" if self.done
                else "estimate after the first run")
        return (f"{self.label}: {self.done}/{self.total} runs, {self.failed} failed, "
                f"elapsed {_duration(elapsed)}, {left}")

    def line(self, text: str) -> None:
        """Write one line (whole, flushed)."""
        with self._lock:
            print(text, file=self._stream, flush=True)

    def advance(self, failed: bool) -> None:
        """One more run finished."""
        self.done += 1
        self.failed += bool(failed)
        self.line(self.status())

    def close(self) -> None:
        """Stop the heartbeat; a last line (once)."""
        if self._stop.is_set():
            return
        self._stop.set()
        self._thread.join(timeout=1.0)
        self.line(self.status().replace(", estimate after the first run", "").replace(", about 0m00s left", "")
                  + " (done)")


class _Progress:
    """A rich progress bar over runs on stderr, or plain lines off a terminal; a no-op when off."""

    def __init__(self, mode: str, total: int, label: str):
        self.enabled = mode == "on" or (mode == "auto" and sys.stderr.isatty())
        self._p = None
        self._lines = ProgressLines(total, label) if mode == "auto" and not self.enabled and total else None
        if self.enabled and total:
            from rich.console import Console
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

            self._p = Progress(TextColumn(f"[bold]{label}"), BarColumn(), MofNCompleteColumn(),
                               TextColumn("{task.fields[failed]} failed"), TextColumn("{task.fields[last]}"),
                               TimeElapsedColumn(), console=Console(stderr=True), transient=False)
            self._p.start()
            self._task = self._p.add_task("runs", total=total, failed=0, last="")
            self._failed = 0

    def advance(self, outcome: RunOutcome) -> None:
        if self._lines is not None:
            self._lines.advance(outcome.status != "ok")
        if self._p is not None:
            self._failed += outcome.status != "ok"
            self._p.update(self._task, advance=1, failed=self._failed, last=outcome.run_id)

    def close(self) -> None:
        if self._lines is not None:
            self._lines.close()
        if self._p is not None:
            self._p.stop()


#: Modules a worker imports when it starts, before it forks its first run: what the workbench's own FMUs
#: load (Exudyn, the control laws, python-control). A run's child then starts with them, as every later
#: run's child does after :func:`workbench.cosim.isolate.warm_up`.
_PRELOAD = ("fmpy", "pythonfmu", "workbench.plant.plant", "workbench.control.controller",
            "workbench.control.evaluation", "workbench.control.gains", "control")


def _worker_init(parent: int) -> None:
    """Start of a local worker: it dies with the batch process, even when that is killed with SIGKILL."""
    from workbench.cosim.isolate import request_stop
    from workbench.fmi.child import die_with_parent
    from workbench.termination import install_stop_request

    die_with_parent()
    # Ctrl-C reaches the workers too (SIGTERM and SIGHUP as well, or the batch forwards it): the run in
    # progress stops (recorded as interrupted, with its results) and the runs still queued here are not started
    install_stop_request(request_stop)
    import importlib

    for name in _PRELOAD:
        try:
            importlib.import_module(name)
        except Exception:  # noqa: BLE001 - an optional module missing here is imported (or not) by the run
            pass
    if os.getppid() != parent:  # the parent died before the request took effect
        os._exit(1)


def _run_local(tasks: list[RunTask], workers: int, done: Callable[[RunOutcome], None]) -> None:
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from concurrent.futures.process import BrokenProcessPool

    ctx = mp.get_context("spawn")  # a clean interpreter per worker: no inherited FMU or thread state
    lost: list[RunTask] = []
    init = dict(initializer=_worker_init, initargs=(os.getpid(),))
    with ProcessPoolExecutor(max_workers=max(1, workers), mp_context=ctx, **init) as pool:
        futures = {pool.submit(execute_run, t): t for t in tasks}
        finished: set[str] = set()
        try:
            for fut in as_completed(futures):
                try:
                    done(fut.result())
                    finished.add(futures[fut].run_id)
                except BrokenProcessPool:
                    lost.append(futures[fut])
        except KeyboardInterrupt:
            # Ctrl-C, SIGTERM or SIGHUP: the runs in progress stop (their workers got Ctrl-C from the terminal,
            # or get it here) and record "interrupted" with their results; the runs not started are dropped
            _forward_stop(pool)
            pool.shutdown(wait=True, cancel_futures=True)
            for fut, t in futures.items():
                if fut.done() and not fut.cancelled() and t.run_id not in finished:
                    try:
                        done(fut.result())
                    except Exception:  # noqa: BLE001 - a worker lost on the way: that run is not done
                        pass
            raise
    # A worker died (a crash inside an FMU, or killed): the pool lost every unfinished run. Run those
    # again one at a time, so the run that kills its worker is the one recorded as failed.
    order = {t.run_id: i for i, t in enumerate(tasks)}
    pool = None
    try:
        for t in sorted(lost, key=lambda t: order[t.run_id]):
            if pool is None:
                pool = ProcessPoolExecutor(max_workers=1, mp_context=ctx, **init)
            try:
                done(pool.submit(execute_run, t).result())
            except BrokenProcessPool:
                pool.shutdown(wait=False, cancel_futures=True)
                pool = None
                out = RunOutcome(t.run_id, dict(t.coords), t.scenario_hash, "failed",
                                 "the worker process died while running this run (a crash inside an FMU?)")
                write_outcome(Path(t.out_dir), out)
                done(out)
    finally:
        if pool is not None:
            pool.shutdown()


def _forward_stop(pool) -> None:
    """Ask every worker of a local pool to stop (SIGINT: its run in progress ends as interrupted)."""
    import signal

    from workbench.termination import received

    sig = received() or signal.SIGINT  # the workers name what stopped the batch
    for proc in list(getattr(pool, "_processes", {}).values()):
        try:
            os.kill(proc.pid, sig)
        except (ProcessLookupError, PermissionError):
            pass


def _connect(scheduler: str, timeout: float):
    try:
        from distributed import Client
    except ImportError:  # pragma: no cover
        raise WorkbenchError("--scheduler: dask.distributed is not installed (pip install 'dask[distributed]')") from None
    import logging

    logging.getLogger("distributed").setLevel(logging.CRITICAL)
    try:
        return Client(scheduler, timeout=timeout)
    except (OSError, TimeoutError, ValueError) as exc:
        reason = one_line_capped(str(exc)) or type(exc).__name__
        raise WorkbenchError(f"--scheduler {scheduler}: a reachable Dask scheduler, none answered within "
                             f"{timeout:g} s ({reason})") from None


def _run_dask(tasks: list[RunTask], scheduler: str, timeout: float, done: Callable[[RunOutcome], None]) -> None:
    client = _connect(scheduler, timeout)
    try:
        from distributed import as_completed

        futures = client.map(execute_run, tasks, pure=False, key=[f"wb-{t.run_id}-{t.scenario_hash[:8]}-{time.time_ns()}"
                                                                   for t in tasks])
        by_key = {f.key: t for f, t in zip(futures, tasks)}
        for fut in as_completed(futures):
            t = by_key[fut.key]
            try:
                done(fut.result())
            except Exception as exc:  # a worker that died (KilledWorker) or lost connection
                out = RunOutcome(t.run_id, dict(t.coords), t.scenario_hash, "failed",
                                 one_line_capped(f"Dask: {type(exc).__name__}: {exc}"))
                write_outcome(Path(t.out_dir), out)
                done(out)
    finally:
        client.close()


def collect_batch(matrix_file: str | Path, out_dir: str | Path, only: dict | None = None,
                  variables: dict | None = None, exclude: list[dict] | None = None) -> BatchResult:
    """The recorded outcomes of a matrix's runs in ``out_dir``, running nothing (for a report).

    Runs without a ``run.json`` for their current content are left out.
    """
    from workbench.batch.matrix import load_matrix, write_run_scenarios

    from workbench.output_dirs import claim_output_dir

    t0 = time.perf_counter()
    matrix = load_matrix(matrix_file, only=only, variables=variables, exclude=exclude)
    claim_output_dir(out_dir, "batch folder")
    written = write_run_scenarios(matrix, Path(out_dir) / "runs")
    outcomes = []
    for run in matrix.runs:
        f, _, digest = written[run.run_id]
        prev = read_outcome(f.parent)
        if prev is not None and prev.scenario_hash == digest:
            outcomes.append(RunOutcome(**{**asdict(prev), "skipped": True}))
    return BatchResult(matrix, Path(out_dir).resolve(), tuple(outcomes), time.perf_counter() - t0)


def run_matrix(matrix_file: str | Path, out_dir: str | Path, options: BatchOptions = BatchOptions(),
              only: dict | None = None, variables: dict | None = None, exclude: list[dict] | None = None) -> BatchResult:
    """Run every run of a matrix that has no results yet; return all outcomes.

    Parameters
    ----------
    matrix_file : path-like
    out_dir : path-like
        The batch folder: runs go to ``out_dir/runs/<run_id>/``.
    options : BatchOptions
    only : dict, optional
        Axis name -> value names to keep (see :func:`~workbench.batch.matrix.load_matrix`).
    variables : dict, optional
        Values of the matrix's non-axis placeholders (see :func:`~workbench.batch.matrix.load_matrix`).
    exclude : list of dict, optional
        More exclusions (see :func:`~workbench.batch.matrix.load_matrix`).

    Returns
    -------
    BatchResult

    Raises
    ------
    ScenarioError
        When the matrix or a run's scenario is invalid (before anything runs).
    WorkbenchError
        When the Dask scheduler cannot be reached.
    """
    t0 = time.perf_counter()
    if options.scheduler:
        _connect(options.scheduler, options.connect_timeout).close()  # fail fast, before validation work
    matrix, tasks = prepare_batch(matrix_file, out_dir, options.fmu_dir, only, options.timeout, options.isolate,
                                  variables, exclude)
    outcomes: dict[str, RunOutcome] = {}
    todo = []
    for t in tasks:
        prev = None if options.force else read_outcome(t.out_dir)
        if (prev is not None and prev.status in ("ok", "terminated") and prev.scenario_hash == t.scenario_hash
                and (Path(t.out_dir) / "results.csv").is_file()):
            outcomes[t.run_id] = RunOutcome(**{**asdict(prev), "skipped": True})
        else:
            todo.append(t)
    bar = _Progress(options.progress, len(todo), f"batch {matrix.name}")

    def done(o: RunOutcome) -> None:
        outcomes[o.run_id] = o
        bar.advance(o)

    try:
        if todo:
            if options.scheduler:
                _run_dask(todo, options.scheduler, options.connect_timeout, done)
            else:
                _run_local(todo, options.workers, done)
    except KeyboardInterrupt:  # Ctrl-C, SIGTERM, SIGHUP: the outcomes so far, the rest not run
        bar.close()
        ordered = tuple(outcomes.get(t.run_id) or RunOutcome(t.run_id, dict(t.coords), t.scenario_hash, "interrupted",
                                                             "not run: the batch was interrupted") for t in tasks)
        raise BatchInterrupted(BatchResult(matrix, Path(out_dir).resolve(), ordered,
                                           time.perf_counter() - t0)) from None
    finally:
        bar.close()
    ordered = tuple(outcomes[t.run_id] for t in tasks)
    return BatchResult(matrix, Path(out_dir).resolve(), ordered, time.perf_counter() - t0)
