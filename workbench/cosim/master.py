"""The co-simulation master: load FMUs, initialise, step with a fixed communication step, record.

A :class:`System` is given a validated
:class:`~workbench.cosim.scenario_types.Scenario` and the ``.fmu`` file of
each of its FMUs (resolved beforehand, see
:func:`~workbench.cosim.execution.simulate_scenario`); it reads every model
description, checks the scenario against them, and only then instantiates.

The signals of a run are one float64 vector (:mod:`workbench.cosim.plan`);
each communication step is one call of the scenario's algorithm
(:mod:`workbench.cosim.steps`); recorded samples go into a preallocated
array. The loop does no name lookups, builds no dicts or strings, and
allocates nothing (integer and boolean signals take a slower per-value path).

An ``FMUError`` (discard, error or fatal from any FMU) stops the run cleanly:
the samples up to the last completed communication point are kept and the
result says ``status="failed"`` with the FMU's own messages. A request to
terminate (FMI 2 discard with ``fmi2Terminated``, FMI 3 ``terminateSimulation``)
is a normal end: the step is finished for every FMU, its row kept, and the
result says ``status="terminated"``. After the loop, a NaN or infinity in a
routed or metric signal fails the run naming the FMU, the variable and the
first time (a recorded-only one is a warning). Integer signals also travel as
exact Python ints (``RunResult.exact``), range-checked into narrower inputs.

The loop steps and records, nothing else: progress, the profile of the
get/set calls, the hooks around the loop, the child process's watchdog and
the check for non-finite values are observers
(:mod:`workbench.cosim.observers`), all with the one interface.

``MasterOptions(isolate=True)`` runs all this in a child process
(:mod:`workbench.cosim.isolate`); the loop itself is the same code, and the
in-process path carries none of the child's bookkeeping.
"""

from __future__ import annotations

import shutil
import time as _time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from workbench.cosim.check import check_against_models, expand_record, read_models
from workbench.cosim.observers import Observer, ProgressObserver, observers_from_options, step_observers
from workbench.cosim.run_result import RunResult, RunStatus
from workbench.cosim.native_sweep import CALLS, CHUNK, native_sweep
from workbench.cosim.plan import SignalPlan, build_plan, signal_count
from workbench.cosim.scenario_types import Scenario, derived_seed, n_steps
from workbench.cosim.steps import ALGORITHM_STEPS, Clock, get_outputs, put_inputs
from workbench.errors import FMUError, ScenarioError
from workbench.fmi.extract import extraction_dir
from workbench.fmi.instance import FMUInstance, TerminationRequest, open_instance
from workbench.fmi.log import logged_warnings

__all__ = ["MasterOptions", "System", "check_memory", "memory_limit"]


@dataclass(frozen=True)
class MasterOptions:
    """How the master runs (the scenario says what it runs).

    Attributes
    ----------
    fmu_dir : Path or None
        Where the workbench's own FMUs are built; default
        :func:`workbench.fmu.builder.default_fmu_dir` (used by
        :func:`~workbench.cosim.execution.simulate_scenario` to resolve them; the master builds nothing).
    build_missing : bool
        Build workbench FMUs that are missing or outdated before the run (ditto).
    logging_on : bool
        Instantiate FMUs with logging on, so their messages reach errors.
    progress : callable or None
        ``progress(t, stop, wall_elapsed_s)``, called every ``progress_every`` steps.
    progress_every : int
        Steps between progress calls.
    profile : bool
        Also time the get/set calls (``RunResult.io_time_s``); costs a few
        clock reads per FMU and step.
    loop_hooks : (callable, callable) or None
        ``(before, after)``, called with no arguments right before the first
        communication step and right after the last one (or the failed one):
        for tools that measure the step loop alone (``bench/instructions.py``
        switches valgrind's instruction counting on and off with them).
    isolate : bool
        Run the FMUs in a child process (:mod:`workbench.cosim.isolate`): a
        crash, an ``exit()``, a hang or Ctrl-C ends the run with its results
        kept, not the calling process. Off: in this process, nothing added to the loop.
    timeout : float or None
        With ``isolate``: wall-clock seconds for the whole run; when over, the
        run fails naming the FMI call that was running.
    observers : tuple of Observer
        More observers of the run (:mod:`workbench.cosim.observers`), after those
        ``progress``, ``profile`` and ``loop_hooks`` ask for.
    """

    fmu_dir: Path | None = None
    build_missing: bool = True
    logging_on: bool = True
    progress: Callable[[float, float, float], None] | None = None
    progress_every: int = 200
    profile: bool = False
    loop_hooks: tuple[Callable[[], None], Callable[[], None]] | None = None
    isolate: bool = False
    timeout: float | None = None
    observers: tuple[Observer, ...] = ()


class System:
    """Loaded, connected FMU instances of one scenario, ready to run.

    Parameters
    ----------
    scenario : Scenario
    paths : dict of str to Path
        The .fmu file of every FMU (see :func:`~workbench.cosim.prepare.resolve_fmu_paths`).
    options : MasterOptions
    models : dict, optional
        Model descriptions already read (see :func:`~workbench.cosim.check.read_models`).

    Attributes
    ----------
    unzip_root : Path or None
        Where FMUs are extracted; a temporary folder of the System's own (removed at close) when None.
    observers : list of Observer
        The run's observers (:func:`~workbench.cosim.observers.observers_from_options`; the child process
        puts its watchdog first).
    signals : SignalPlan or None
        The run's signal plan, once instantiated.
    """

    def __init__(self, scenario: Scenario, paths: Mapping[str, Path], options: MasterOptions = MasterOptions(),
                 models: Mapping[str, Any] | None = None):
        self.scenario = scenario
        self.options = options
        self.models = models if models is not None else read_models(scenario, paths)
        check_against_models(scenario, self.models)
        self.record_names = tuple(expand_record(scenario, self.models))
        check_memory(scenario, self.n_signals())
        self.paths = dict(paths)
        self.instances: dict[str, FMUInstance] = {}
        self.own_unzip: str | None = None
        self.unzip_root: Path | None = None
        self.observers: list[Observer] = observers_from_options(options)
        self.signals: SignalPlan | None = None
        self.clock = Clock()
        #: Which step loop ran (``"native"``: :mod:`workbench.cosim.native_sweep`, ``"python"``); set by :meth:`run`.
        self.loop = "python"

    def n_signals(self) -> int:
        """Number of values in the signal vector (connection sources and recorded variables, arrays whole)."""
        return signal_count(self.scenario, self.models, self.record_names)

    @property
    def index(self) -> dict[str, int]:
        """``"fmu.var"`` -> position in the signal vector."""
        return self.signals.index

    @property
    def record_index(self) -> np.ndarray:
        """Positions of the recorded variables in the signal vector, in column order."""
        return np.array([self.signals.index[n] for n in self.record_names], dtype=np.intp)

    # -- set-up ------------------------------------------------------------------

    def instantiate(self) -> None:
        """Extract, load and instantiate every FMU; set parameters; build the signal plan."""
        sc = self.scenario
        if self.unzip_root is None:
            self.own_unzip = extraction_dir()
        root = Path(self.own_unzip if self.unzip_root is None else self.unzip_root)
        mark = self.phase
        unzip: dict[Path, Path] = {}
        for i, spec in enumerate(sc.fmus):
            p = Path(self.paths[spec.name]).resolve()
            if p not in unzip:
                unzip[p] = root / f"fmu{len(unzip)}"
            inst = open_instance(self.models[spec.name], spec.name, unzip_dir=unzip[p])
            self.instances[spec.name] = inst
            mark(i, "load")
            inst.load()
            mark(i, "instantiate")
            inst.instantiate(logging_on=self.options.logging_on)
            mark(i, "set parameters")
            params = spec.parameter_dict()
            seed_var = inst.model.variable("seed")
            if "seed" not in params and seed_var is not None and seed_var.kind == "integer" and seed_var.settable:
                params["seed"] = derived_seed(sc.seed, spec.name)
            for name, value in params.items():
                inst.set(inst.model.variable(name), value)
        self.signals = build_plan(sc, self.models, self.instances, self.record_names)
        for o in self.observers:  # they may wrap the raw calls (the watchdog's marks, the profile's timing)
            o.instantiated(self)
        self.signals.bind()

    def phase(self, k: int, call: str) -> None:
        """Tell the observers that ``call`` on FMU ``k`` comes next (outside the step loop)."""
        for o in self.observers:
            o.phase(k, call)

    def record_shape(self) -> tuple[int, int]:
        """Shape of the recorder's rows: (points + 1, signals + 1), known before instantiation."""
        sc = self.scenario
        return n_steps(sc.start, sc.stop, sc.step) // sc.record_every + 2, self.n_signals() + 1

    def initialize(self) -> None:
        """Set up the experiment, run initialisation mode and propagate initial values."""
        sc = self.scenario
        plans = self.signals.plans
        mark = self.phase

        def get_all() -> None:
            for p in plans:
                get_outputs(p)

        def sweep() -> None:  # one sweep in declared order
            for p in plans:
                put_inputs(p)
                get_outputs(p)

        for k, p in enumerate(plans):
            mark(k, "initialization")
            p.instance.setup_experiment(sc.start, sc.stop)
        for k, p in enumerate(plans):
            mark(k, "initialization")
            p.instance.enter_initialization_mode()
        get_all()
        sweep()
        for k, p in enumerate(plans):
            mark(k, "initialization")
            p.instance.exit_initialization_mode()
        get_all()
        sweep()

    # -- the loop -----------------------------------------------------------------

    def run(self, rows: np.ndarray | None = None) -> RunResult:
        """Initialise and step to the stop time; never raises FMUError (it ends the run).

        A KeyboardInterrupt (Ctrl-C, or SIGTERM and SIGHUP through
        :mod:`workbench.termination`) ends it too: status ``"interrupted"``, with
        the rows of every completed communication point. Python runs a signal's
        handler when the FMU's C call in progress returns, so an FMU hung inside
        a call is stopped only by an isolated run (:mod:`workbench.cosim.isolate`).

        Parameters
        ----------
        rows : numpy.ndarray, optional
            Preallocated recorder rows of :meth:`record_shape` (the child process records into shared
            memory); None: allocated here.
        """
        sc = self.scenario
        sig = self.signals
        n = n_steps(sc.start, sc.stop, sc.step)
        every = sc.record_every
        n_rec = n // every + 1
        y = sig.y
        # whole signal vector per recorded point (one copyto, no index gather in the loop);
        # the recorded columns are selected once at the end. One row more than the grid: the row
        # of a step at which an FMU asked to terminate is kept even off the record_every grid.
        if rows is not None:
            full = rows
            if full.shape != (n_rec + 1, y.size):
                raise ValueError(f"record buffer of shape {full.shape}, expected {(n_rec + 1, y.size)}")
        else:
            full = np.full((n_rec + 1, y.size), np.nan)
        row = list(full)
        rec_t = sc.start + np.arange(n_rec + 1) * (every * sc.step)
        # exact integer columns (object array of Python ints), filled on the slow integer path only
        sig.exact_rows = np.zeros((n_rec + 1, len(sig.exact_names)), dtype=object) if sig.exact_names else None
        copyto = np.copyto
        pc = _time.perf_counter
        start, h = sc.start, sc.step
        algorithm = ALGORITHM_STEPS[sc.algorithm]
        step, plans, clock = algorithm.step, sig.plans, self.clock
        observers = self.observers
        stepping = step_observers(observers)
        # the one test per step for the observers: the next step count at which one of them asks to be called
        next_call = min(o.interval for o in stepping) if stepping else n + 1
        status, error, termination = RunStatus.OK, None, None
        done = filled = 0
        w0 = pc()
        loop_start = w0
        try:
            self.initialize()
            copyto(row[0], y)
            filled = 1
            if sig.exact_rows is not None:
                sig.record_exact(0)
                for p in plans:
                    p.gets = 0
            self.clock.step = self.clock.io = 0.0
            for o in observers:
                o.started(self)
            sweep = native_sweep(plans, y, full, sc.algorithm)
            self.loop = "native" if sweep is not None else "python"
            loop_start = pc()
            if sweep is not None:  # the same steps in C, CHUNK at a time (workbench.cosim.native_sweep)
                progress = sweep.progress
                try:
                    while done < n:
                        ok = sweep.run(done, min(n, next_call, done + CHUNK), start, h, full, every, filled)
                        done, filled = progress.done, progress.filled
                        clock.step += progress.step_time
                        if not ok:
                            _raise_failed_call(plans[progress.fmu], progress.call, progress.status, start + done * h, h)
                        if done == next_call:
                            next_call = _notify(stepping, done, start + done * h)
                finally:  # a signal's KeyboardInterrupt may come between the C call's return and the counts' update
                    done, filled = progress.done, progress.filled
            else:
                for i in range(n):
                    step(plans, start + i * h, h, clock)
                    done = i + 1
                    if done % every == 0:
                        copyto(row[filled], y)
                        filled += 1
                    if done == next_call:
                        next_call = _notify(stepping, done, start + done * h)
        except TerminationRequest as req:
            status, termination = RunStatus.TERMINATED, req
            try:
                if req.completed:  # finish the communication step for every FMU, then keep its row
                    k = next(j for j, p in enumerate(plans) if p.instance is req.instance)
                    algorithm.complete(plans, k, start + done * h, h)
                    done += 1
                    copyto(row[filled], y)
                    sig.record_exact(filled)
                    rec_t[filled] = start + done * h
                    filled += 1
            except FMUError as exc:
                status, error = RunStatus.FAILED, f"{req}; then {exc}"
        except FMUError as exc:
            status, error = RunStatus.FAILED, str(exc)
        except KeyboardInterrupt:  # Ctrl-C, SIGTERM, SIGHUP (workbench.termination): the rows so far are kept
            from workbench.termination import describe

            status = RunStatus.INTERRUPTED
            error = (f"interrupted ({describe()}) at t={start + done * h:.9g} s "
                     f"(the last completed communication point)")
        finally:
            w1 = pc()
            for o in observers:
                o.ended(self, done, start + done * h)
            final = self.final_discrete_outputs()
            logged = logged_warnings(self.instances)  # what the FMUs warned about (a clamped value): on the page
            self.close(failed=status == RunStatus.FAILED)
        warnings: list[str] = []
        if status != RunStatus.FAILED and filled:
            for o in observers:
                found = o.finished(self, full[:filled], rec_t[:filled])
                if found is not None and found.fatal and status != RunStatus.FAILED:
                    status, error = RunStatus.FAILED, found.message
                elif found is not None:
                    warnings.append(found.message)
        warnings += logged
        loop = max(w1 - loop_start, 1e-12)
        sim = done * h
        if termination is not None and not termination.completed:
            sim = max(0.0, termination.time - start)
        for o in observers:
            if isinstance(o, ProgressObserver):
                o.final(start + sim, w1 - w0)
        rows_exact = sig.exact_rows
        return RunResult(
            scenario=sc, time=rec_t[:filled].copy(), names=self.record_names,
            data=full[:filled][:, self.record_index], status=status, error=error,
            wall_time_s=w1 - w0, simulated_time_s=sim, real_time_factor=sim / loop if done else 0.0,
            steps=done, do_step_time_s=self.clock.step, io_time_s=self.clock.io if self.options.profile else None,
            loop_time_s=loop if done else 0.0,
            metrics={"final_outputs": final} if final else {},
            exact={n: rows_exact[:filled, j].copy() for j, n in enumerate(sig.exact_names)}
            if rows_exact is not None else {},
            terminated_by=termination.instance.name if termination is not None else None,
            termination=str(termination) if termination is not None else None,
            warnings=tuple(warnings), loop=self.loop,
        )

    def final_discrete_outputs(self) -> dict[str, dict[str, Any]]:
        """Current values of every FMU's discrete real, integer and boolean outputs (reports such as gains used).

        Read once at the end of a run; an FMU that cannot answer is left out.
        """
        out: dict[str, dict[str, Any]] = {}
        for name, inst in self.instances.items():
            vals: dict[str, Any] = {}
            for v in self.models[name].outputs():
                if v.variability != "discrete" or v.kind not in ("real", "integer", "boolean") or v.array:
                    continue
                try:
                    vals[v.name] = inst.get(v)
                except FMUError:
                    vals = {}
                    break
            if vals:
                out[name] = vals
        return out

    def close(self, failed: bool = False) -> None:
        """Terminate and free every instance, and remove the System's own extraction folder.

        Parameters
        ----------
        failed : bool
            The run failed (an FMU returned error or fatal, or could not be
            instantiated): free the instances without calling their terminate
            function, since a failed run has nothing to finalise and FMI allows
            terminate only after a successful initialisation. False: terminate
            every instance that is stepping, then free it. Either way, what was
            recorded stays; errors while closing are ignored.
        """
        self.phase(0, "terminate")
        for inst in self.instances.values():
            if not failed:
                try:
                    inst.terminate()
                except FMUError:
                    pass
            inst.free()
        self.instances = {}
        if self.own_unzip is not None:
            shutil.rmtree(self.own_unzip, ignore_errors=True)
            self.own_unzip = None


def _raise_failed_call(p, call: int, status: int, t: float, h: float) -> None:
    """Raise as the Python step functions do for the C loop's failing call (0 setReal, 1 doStep, 2 getReal)."""
    if call == 1:
        p.instance.check_step(status, t, h)
    p.instance.check(status, CALLS[call])
    raise AssertionError(f"the C step loop stopped at a call of status {status}")  # pragma: no cover (check raised)


def _notify(stepping: list[Observer], done: int, t: float) -> int:
    """Call the observers due at ``done`` steps; return the next step count at which one is due."""
    nxt = None
    for o in stepping:
        iv = o.interval
        if done % iv == 0:
            o.step_complete(done, t)
        due = (done // iv + 1) * iv
        nxt = due if nxt is None or due < nxt else nxt
    return nxt if nxt is not None else done + 1


def memory_limit() -> int:
    """Bytes a run's recorder may take: half of this machine's physical memory."""
    import os

    try:
        return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE") // 2
    except (ValueError, OSError, AttributeError):  # pragma: no cover - not POSIX
        return 8 * 1024**3


def check_memory(scenario: Scenario, n_signals: int) -> None:
    """Refuse a run whose recorder would not fit in memory (before anything is instantiated).

    The recorder keeps ``n_steps / record_every + 1`` points of ``n_signals + 1`` float64 values.

    Raises
    ------
    ScenarioError
        Stating the points, the signals, the bytes needed and the limit.
    """
    n = n_steps(scenario.start, scenario.stop, scenario.step)
    points = n // scenario.record_every + 1
    need = points * (n_signals + 1) * 8
    limit = memory_limit()
    if need > limit:
        raise ScenarioError(
            f"{scenario.path}: stop: a run whose results fit in memory; {n} steps of {scenario.step:g} s "
            f"recorded every {scenario.record_every} give {points} points x {n_signals + 1} values = "
            f"{need / 2**30:.4g} GiB, more than the {limit / 2**30:.3g} GiB allowed (half of this machine's memory); "
            "shorten the run or raise record_every")
