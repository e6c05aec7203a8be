"""The co-simulation master: load FMUs, initialise, step with a fixed communication step, record.

:func:`run_scenario` takes a validated :class:`~workbench.cosim.scenario.Scenario`,
builds the workbench FMUs it names (if missing or outdated), reads every
model description, checks the scenario against them, and only then
instantiates. A :class:`System` holds the running instances.

Signals live in one float64 buffer ``y``: after each ``doStep`` every FMU's
needed real variables (connection sources, recorded and metric variables)
are read straight into its slice of ``y`` with a raw ``fmi2GetReal``; the
inputs of an FMU are gathered from ``y`` with ``numpy.take`` into a fixed
buffer, scaled (``to = gain * from + offset``) and written with one raw
``fmi2SetReal``. Recorded samples go into a preallocated array. The step loop
does no name lookups, builds no dicts or strings, and allocates nothing
(integer and boolean signals take a slower per-value path).

Algorithms:

* Gauss-Seidel (default): FMUs in declared order; FMU k's inputs are set from
  the latest outputs (those of FMUs before it in the sweep are already at
  ``t + h``), then it steps and its outputs are read.
* Jacobi: every input is set from the outputs at ``t``, then all FMUs step,
  then all outputs are read.

An ``FMUError`` (discard, error or fatal from any FMU) stops the run cleanly:
the samples up to the last completed communication point are kept and the
result says ``status="failed"`` with the FMU's own messages. A request to
terminate (FMI 2 discard with ``fmi2Terminated``, FMI 3 ``terminateSimulation``)
is a normal end: the step is finished for every FMU, its row kept, and the
result says ``status="terminated"``. After the loop, a NaN or infinity in a
routed or metric signal fails the run naming the FMU, the variable and the
first time (a recorded-only one is a warning). Integer signals also travel as
exact Python ints (``RunResult.exact``), range-checked into narrower inputs.

``MasterOptions(isolate=True)`` runs all this in a child process
(:mod:`workbench.cosim.isolate`); the loop itself is the same code, and the
in-process path carries none of the child's bookkeeping.
"""

from __future__ import annotations

import shutil
import tempfile
import time as _time
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from workbench.cosim.fmi import TerminationRequest
from workbench.cosim.scenario import Scenario, check_against_models, expand_record, n_steps
from workbench.errors import FMUError, ScenarioError

__all__ = ["MasterOptions", "RunResult", "System", "run_scenario", "check_memory", "memory_limit", "extraction_dir",
           "integer_range", "resolve_fmu_paths", "read_models", "derived_seed"]


@dataclass(frozen=True)
class MasterOptions:
    """How the master runs (the scenario says what it runs).

    Attributes
    ----------
    fmu_dir : Path or None
        Where the workbench's own FMUs are built; default
        :func:`workbench.fmu.build.default_fmu_dir`.
    build_missing : bool
        Build workbench FMUs that are missing or outdated before the run.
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


@dataclass
class RunResult:
    """Outcome of one run.

    Attributes
    ----------
    scenario : Scenario
    time : numpy.ndarray
        Recorded communication points, s.
    names : tuple of str
        Recorded variables, ``"fmu.var"``, in column order.
    data : numpy.ndarray
        Shape (len(time), len(names)).
    status : str
        ``"ok"`` (the stop time was reached), ``"terminated"`` (an FMU asked to
        end the simulation: a normal end, at ``simulated_time_s``) or ``"failed"``.
    error : str or None
        One-line reason when failed.
    terminated_by : str or None
        The FMU that asked to terminate.
    termination : str or None
        One line saying which FMU asked to terminate, and when.
    exact : dict of str to numpy.ndarray
        The recorded integer variables as exact Python ints (object arrays,
        one value per recorded point): Int64 and UInt64 values beyond 2**53
        that ``data`` (float64) cannot hold exactly.
    warnings : tuple of str
        Problems that did not fail the run (a non-finite value in a variable
        that is only recorded), one line each.
    wall_time_s : float
        Wall time of initialisation plus the step loop.
    simulated_time_s : float
        Simulated time reached.
    real_time_factor : float
        ``simulated_time_s / loop wall time`` (> 1: faster than real time).
    steps : int
        Communication steps completed.
    do_step_time_s : float
        Wall time spent inside the FMUs' doStep calls.
    loop_time_s : float
        Wall time of the step loop.
    io_time_s : float or None
        Wall time inside the FMUs' get/set calls (only with ``MasterOptions.profile``).
    """

    scenario: Scenario
    time: np.ndarray
    names: tuple[str, ...]
    data: np.ndarray
    status: str = "ok"
    error: str | None = None
    wall_time_s: float = 0.0
    simulated_time_s: float = 0.0
    real_time_factor: float = 0.0
    steps: int = 0
    do_step_time_s: float = 0.0
    loop_time_s: float = 0.0
    io_time_s: float | None = None
    metrics: dict[str, Any] = field(default_factory=dict)
    terminated_by: str | None = None
    termination: str | None = None
    exact: dict[str, np.ndarray] = field(default_factory=dict)
    warnings: tuple[str, ...] = ()

    @property
    def ok(self) -> bool:
        """True when the run reached the stop time."""
        return self.status == "ok"

    @property
    def succeeded(self) -> bool:
        """True when the run ended normally: at the stop time, or where an FMU asked to terminate."""
        return self.status in ("ok", "terminated")

    @property
    def overhead_share(self) -> float:
        """Share of the step loop spent outside the FMUs' doStep (the master's overhead)."""
        return 1.0 - self.do_step_time_s / self.loop_time_s if self.loop_time_s > 0 else 0.0

    @property
    def master_share(self) -> float | None:
        """Share of the loop outside every FMU call (doStep, get, set): the master's own work.

        Needs ``MasterOptions(profile=True)``; None otherwise.
        """
        if self.io_time_s is None or self.loop_time_s <= 0:
            return None
        return 1.0 - (self.do_step_time_s + self.io_time_s) / self.loop_time_s

    def __getitem__(self, name: str) -> np.ndarray:
        """Recorded values of ``"fmu.var"``."""
        try:
            return self.data[:, self.names.index(name)]
        except ValueError:
            raise KeyError(name) from None

    @property
    def values(self) -> dict[str, np.ndarray]:
        """``"fmu.var"`` -> recorded values (column views)."""
        return {n: self.data[:, j] for j, n in enumerate(self.names)}


def derived_seed(seed: int, fmu_name: str) -> int:
    """Seed given to an FMU's ``seed`` parameter when the scenario does not set it.

    Deterministic in (scenario seed, FMU name), different for two FMUs of one run.
    """
    return int((seed * 1_000_003 + zlib.crc32(fmu_name.encode())) % 2**31)


def resolve_fmu_paths(scenario: Scenario, options: MasterOptions = MasterOptions()) -> dict[str, Path]:
    """Return FMU name -> .fmu path, building the workbench's own FMUs as needed."""
    from workbench.fmu import build

    out: dict[str, Path] = {}
    for spec in scenario.fmus:
        if not spec.builtin:
            out[spec.name] = Path(spec.source)
            continue
        if options.build_missing:
            try:
                out[spec.name] = build.build_fmu(spec.source, options.fmu_dir)
            except FMUError as exc:
                raise ScenarioError(f"{scenario.path}: fmus.{spec.name}.fmu: a workbench FMU that builds ({exc})") from None
        else:
            p = build.fmu_path(spec.source, options.fmu_dir)
            if not p.is_file():
                raise ScenarioError(f"{scenario.path}: fmus.{spec.name}.fmu: a built FMU at {p} (run 'workbench build')")
            out[spec.name] = p
    return out


def read_models(scenario: Scenario, paths: dict[str, Path]) -> dict[str, Any]:
    """Read every model description; a bad FMU file is a scenario error naming the key."""
    from workbench.cosim.fmi import read_model

    models = {}
    for spec in scenario.fmus:
        try:
            models[spec.name] = read_model(paths[spec.name])
        except FMUError as exc:
            raise ScenarioError(f"{scenario.path}: fmus.{spec.name}.fmu: a valid co-simulation FMU ({exc})") from None
    return models


class _Plan:
    """Pre-bound calls and buffers of one FMU for the step loop."""

    __slots__ = ("inst", "step", "reader", "writer", "idx", "u", "gain", "offset", "scaled", "direct",
                 "slow_in", "slow_out", "int_rec", "gets")


class System:
    """Loaded, connected FMU instances of one scenario, ready to run.

    Parameters
    ----------
    scenario : Scenario
    paths : dict of str to Path
        The .fmu file of every FMU (see :func:`resolve_fmu_paths`).
    options : MasterOptions
    models : dict, optional
        Model descriptions already read (see :func:`read_models`).
    """

    def __init__(self, scenario: Scenario, paths: dict[str, Path], options: MasterOptions = MasterOptions(),
                 models: dict[str, Any] | None = None):
        self.scenario = scenario
        self.options = options
        self.models = models if models is not None else read_models(scenario, paths)
        check_against_models(scenario, self.models)
        self.record_names = tuple(expand_record(scenario, self.models))
        check_memory(scenario, self.n_signals())
        self.paths = paths
        self.instances: dict[str, Any] = {}
        self._tmp: str | None = None
        self._plans: list[_Plan] = []
        #: Where FMUs are extracted; a temporary folder of the System's own (removed at close) when None.
        self.unzip_root: Path | None = None
        #: Preallocated recorder rows (``record_shape()``), e.g. shared with a watching process; None: allocated here.
        self.record_buffer: np.ndarray | None = None
        #: Told of every phase and FMI call (see :mod:`workbench.cosim.isolate`); None in-process: no cost.
        self.watch: Any = None
        self._int_rows: np.ndarray | None = None
        self.exact_names: tuple[str, ...] = ()

    def n_signals(self) -> int:
        """Number of values in the signal vector (connection sources and recorded variables)."""
        refs = {c.src for c in self.scenario.connections} | set(self.record_names)
        return len(refs)

    # -- set-up ------------------------------------------------------------------

    def instantiate(self) -> None:
        """Extract, load and instantiate every FMU; set parameters; build the signal plan."""
        from workbench.cosim.fmi import FMUInstance

        sc = self.scenario
        if self.unzip_root is None:
            self._tmp = extraction_dir()
        root = Path(self._tmp) if self.unzip_root is None else Path(self.unzip_root)
        watch = self.watch
        unzip: dict[Path, Path] = {}
        for i, spec in enumerate(sc.fmus):
            p = Path(self.paths[spec.name]).resolve()
            if p not in unzip:
                unzip[p] = root / f"fmu{len(unzip)}"
            inst = FMUInstance(self.models[spec.name], spec.name, unzip_dir=unzip[p])
            self.instances[spec.name] = inst
            if watch is not None:
                watch.mark(i, "load")
            inst.load()
            if watch is not None:
                watch.mark(i, "instantiate")
            inst.instantiate(logging_on=self.options.logging_on)
            if watch is not None:
                watch.mark(i, "set parameters")
            params = spec.parameter_dict()
            seed_var = inst.model.variable("seed")
            if "seed" not in params and seed_var is not None and seed_var.kind == "integer" and seed_var.settable:
                params["seed"] = derived_seed(sc.seed, spec.name)
            for name, value in params.items():
                inst.set(inst.model.variable(name), value)
        self._build_plan()

    def _build_plan(self) -> None:
        sc = self.scenario
        # which variables each FMU must deliver into y
        needed: dict[str, list] = {s.name: [] for s in sc.fmus}

        def need(fmu: str, var: str) -> None:
            v = self.models[fmu].variable(var)
            if v not in needed[fmu]:
                needed[fmu].append(v)

        for c in sc.connections:
            need(c.src_fmu, c.src_var)
        for ref in self.record_names:
            f, _, v = ref.partition(".")
            need(f, v)
        n_real = sum(1 for vs in needed.values() for v in vs if v.kind == "real")
        n_slow = sum(1 for vs in needed.values() for v in vs if v.kind != "real")
        # one element more than the signals: a constant 1 that marks a recorded row as written
        self.y = np.zeros(n_real + n_slow + 1)
        self.y[-1] = 1.0
        self.index: dict[str, int] = {}
        off = 0
        plans = []
        for spec in sc.fmus:
            inst = self.instances[spec.name]
            pl = _Plan()
            pl.inst = inst
            pl.step = inst.stepper()
            reals = [v for v in needed[spec.name] if v.kind == "real"]
            if reals:
                view = self.y[off:off + len(reals)]
                pl.reader = inst.real_reader([v.value_reference for v in reals], view)
            else:
                pl.reader = None
            for j, v in enumerate(reals):
                self.index[f"{spec.name}.{v.name}"] = off + j
            off += len(reals)
            plans.append(pl)
        # slow (integer / boolean) outputs after the reals
        for spec, pl in zip(sc.fmus, plans):
            slow = [v for v in needed[spec.name] if v.kind != "real"]
            pl.slow_out = []
            for v in slow:
                self.index[f"{spec.name}.{v.name}"] = off
                pl.slow_out.append((v, off))
                off += 1
        # integer signals also travel as exact Python ints (Int64 / UInt64 beyond 2**53 included)
        self.yi: dict[int, int] = {}
        int_cols = [n for n in self.record_names if self.models[n.partition(".")[0]].variable(
            n.partition(".")[2]).kind == "integer"]
        self.exact_names = tuple(int_cols)
        for spec, pl in zip(sc.fmus, plans):
            pl.int_rec = [(int_cols.index(f"{spec.name}.{v.name}"), i) for v, i in pl.slow_out
                          if f"{spec.name}.{v.name}" in int_cols]
            pl.gets = 0
        # inputs
        for spec, pl in zip(sc.fmus, plans):
            conns = [c for c in sc.connections if c.dst_fmu == spec.name]
            model = self.models[spec.name]
            # in value-reference order: usually the FMU's own declaration order, which
            # lets a slave store a run of consecutive inputs at once
            real_in = sorted((c for c in conns if model.variable(c.dst_var).kind == "real"),
                             key=lambda c: model.variable(c.dst_var).value_reference)
            pl.slow_in = [(model.variable(c.dst_var), self.index[c.src], c) for c in conns
                          if model.variable(c.dst_var).kind != "real"]
            if real_in:
                pl.idx = np.array([self.index[c.src] for c in real_in], dtype=np.intp)
                pl.u = np.zeros(len(real_in))
                pl.gain = np.array([c.gain for c in real_in])
                pl.offset = np.array([c.offset for c in real_in])
                pl.scaled = bool(np.any(pl.gain != 1.0) or np.any(pl.offset != 0.0))
                vrs = [model.variable(c.dst_var).value_reference for c in real_in]
                i0 = int(pl.idx[0])
                pl.direct = not pl.scaled and bool(np.all(pl.idx == np.arange(i0, i0 + len(real_in))))
                # contiguous, unscaled sources: set the inputs straight from y (no gather)
                src = self.y[i0:i0 + len(real_in)] if pl.direct else pl.u
                pl.writer = pl.inst.real_writer(vrs, src)
            else:
                pl.direct = False
                pl.idx = pl.u = pl.gain = pl.offset = None
                pl.scaled = False
                pl.writer = None
        self._plans = plans
        self.record_index = np.array([self.index[n] for n in self.record_names], dtype=np.intp)
        if self.watch is not None:
            for k, pl in enumerate(plans):
                self.watch.wrap(k, pl)

    # -- signal exchange (also used outside the hot loop) ---------------------------

    def _set_inputs(self, pl: _Plan) -> None:
        if pl.writer is not None:
            np.take(self.y, pl.idx, out=pl.u)  # harmless when the writer reads y directly
            if pl.scaled:
                np.multiply(pl.u, pl.gain, out=pl.u)
                np.add(pl.u, pl.offset, out=pl.u)
            pl.inst.check(pl.writer(), "setReal")
        for v, i, c in pl.slow_in:
            if v.kind == "integer":
                value = self.yi[i] if i in self.yi else int(self.y[i])
                lo, hi = integer_range(v.type)
                if not lo <= value <= hi:
                    raise FMUError(f"{self.scenario.path}: {c.key}: {c.src} = {value} is outside the range of "
                                   f"{v.type} input {c.dst} ({lo} .. {hi})")
                pl.inst.set_integer([v.value_reference], [value])
            else:
                pl.inst.set_boolean([v.value_reference], [bool(self.y[i])])

    def _get_outputs(self, pl: _Plan) -> None:
        if pl.reader is not None:
            pl.inst.check(pl.reader(), "getReal")
        y, yi = self.y, self.yi
        for v, i in pl.slow_out:
            value = pl.inst.get(v)
            y[i] = float(value)
            if v.kind == "integer":
                yi[i] = int(value)
        if pl.int_rec and self._int_rows is not None:
            pl.gets += 1
            if pl.gets % self.scenario.record_every == 0:
                row = pl.gets // self.scenario.record_every
                if row < len(self._int_rows):
                    for j, i in pl.int_rec:
                        self._int_rows[row, j] = yi[i]

    def _record_ints(self, row: int) -> None:
        """Write the current exact integer values into row ``row`` of the integer recorder."""
        if self._int_rows is not None:
            for pl in self._plans:
                for j, i in pl.int_rec:
                    self._int_rows[row, j] = self.yi[i]

    def record_shape(self) -> tuple[int, int]:
        """Shape of the recorder's rows: (points + 1, signals + 1), known before instantiation."""
        sc = self.scenario
        n = n_steps(sc.start, sc.stop, sc.step)
        refs = set()
        for c in sc.connections:
            refs.add(c.src)
        refs.update(self.record_names)
        return n // sc.record_every + 2, len(refs) + 1

    def initialize(self) -> None:
        """Set up the experiment, run initialisation mode and propagate initial values."""
        sc = self.scenario
        mark = self.watch.mark if self.watch is not None else (lambda k, call: None)
        for k, pl in enumerate(self._plans):
            mark(k, "initialization")
            pl.inst.setup_experiment(sc.start, sc.stop)
        for k, pl in enumerate(self._plans):
            mark(k, "initialization")
            pl.inst.enter_initialization_mode()
        for pl in self._plans:
            self._get_outputs(pl)
        for pl in self._plans:  # one sweep in declared order
            self._set_inputs(pl)
            self._get_outputs(pl)
        for k, pl in enumerate(self._plans):
            mark(k, "initialization")
            pl.inst.exit_initialization_mode()
        for pl in self._plans:
            self._get_outputs(pl)
        for pl in self._plans:
            self._set_inputs(pl)
            self._get_outputs(pl)

    # -- the loop -----------------------------------------------------------------

    def run(self) -> RunResult:
        """Initialise and step to the stop time; never raises FMUError (it ends the run)."""
        sc = self.scenario
        n = n_steps(sc.start, sc.stop, sc.step)
        every = sc.record_every
        n_rec = n // every + 1
        # whole signal vector per recorded point (one copyto, no index gather in the loop);
        # the recorded columns are selected once at the end. One row more than the grid: the row
        # of a step at which an FMU asked to terminate is kept even off the record_every grid.
        if self.record_buffer is not None:
            full = self.record_buffer
            if full.shape != (n_rec + 1, self.y.size):
                raise ValueError(f"record buffer of shape {full.shape}, expected {(n_rec + 1, self.y.size)}")
        else:
            full = np.full((n_rec + 1, self.y.size), np.nan)
        rows = list(full)
        rec_t = sc.start + np.arange(n_rec + 1) * (every * sc.step)
        # exact integer columns (object array of Python ints), filled on the slow integer path only
        self._int_rows = np.zeros((n_rec + 1, len(self.exact_names)), dtype=object) if self.exact_names else None
        y = self.y
        take, copyto = y.take, np.copyto  # the bound method: no Python-level dispatch of np.take
        mul, add = np.multiply, np.add
        pc = _time.perf_counter
        prof = self.options.profile
        progress, pevery = self.options.progress, max(1, int(self.options.progress_every))
        start, h = sc.start, sc.step
        # per-FMU tuples for the loop (unpacking is cheaper than attribute access)
        gs = [(p.writer, p.idx if not p.direct else None, p.u, p.gain, p.offset, p.scaled, p.step, p.reader,
               p.slow_in, p.slow_out, p) for p in self._plans]
        jacobi = sc.algorithm == "jacobi"
        status, error, termination = "ok", None, None
        done = filled = 0
        t_step = t_io = 0.0
        w0 = pc()
        loop_start = w0
        hooks, hooked = self.options.loop_hooks, False
        try:
            self.initialize()
            copyto(rows[0], y)
            filled = 1
            if self._int_rows is not None:
                self._record_ints(0)
                for pl in self._plans:
                    pl.gets = 0
            if hooks is not None:
                hooks[0]()
                hooked = True
            loop_start = pc()
            for i in range(n):
                t = start + i * h
                for wr, idx, u, g, o, scaled, step, rd, slow_in, slow_out, p in gs:
                    if wr is not None:
                        if idx is not None:
                            take(idx, None, u)  # y[idx] into u
                            if scaled:
                                mul(u, g, out=u)
                                add(u, o, out=u)
                        if prof:
                            t1 = pc()
                            st = wr()
                            t_io += pc() - t1
                        else:
                            st = wr()
                        if st > 1:
                            p.inst.check(st, "setReal")
                    if slow_in:
                        self._set_inputs(p)
                    if jacobi:
                        continue
                    t1 = pc()
                    st = step(t, h, 1)
                    t2 = pc()
                    t_step += t2 - t1
                    if st > 1:
                        p.inst.check_step(st, t, h)
                    if rd is not None:
                        st = rd()
                        if prof:
                            t_io += pc() - t2
                        if st > 1:
                            p.inst.check(st, "getReal")
                    if slow_out:
                        self._get_outputs(p)
                if jacobi:
                    for wr, idx, u, g, o, scaled, step, rd, slow_in, slow_out, p in gs:
                        t1 = pc()
                        st = step(t, h, 1)
                        t_step += pc() - t1
                        if st > 1:
                            p.inst.check_step(st, t, h)
                    for wr, idx, u, g, o, scaled, step, rd, slow_in, slow_out, p in gs:
                        if rd is not None:
                            if prof:
                                t1 = pc()
                                st = rd()
                                t_io += pc() - t1
                            else:
                                st = rd()
                            if st > 1:
                                p.inst.check(st, "getReal")
                        if slow_out:
                            self._get_outputs(p)
                done = i + 1
                if done % every == 0:
                    copyto(rows[filled], y)
                    filled += 1
                if progress is not None and done % pevery == 0:
                    progress(start + done * h, sc.stop, pc() - w0)
        except TerminationRequest as req:
            status, termination = "terminated", req
            try:
                if req.completed:  # finish the communication step for every FMU, then keep its row
                    self._complete_step(req.instance, jacobi, start + done * h, h)
                    done += 1
                    copyto(rows[filled], y)
                    self._record_ints(filled)
                    rec_t[filled] = start + done * h
                    filled += 1
            except FMUError as exc:
                status, error = "failed", f"{req}; then {exc}"
        except FMUError as exc:
            status, error = "failed", str(exc)
        finally:
            w1 = pc()
            if hooked:
                hooks[1]()
            final = self.final_discrete_outputs()
            self.close(failed=status != "ok")
        warnings: list[str] = []
        if status != "failed" and filled:
            bad = self.first_non_finite(full[:filled], rec_t[:filled])
            if bad is not None and bad[1]:
                status, error = "failed", bad[0]
            elif bad is not None:
                warnings.append(bad[0])
        loop = max(w1 - loop_start, 1e-12)
        sim = done * h
        if termination is not None and not termination.completed:
            sim = max(0.0, termination.time - start)
        if progress is not None:
            progress(start + sim, sc.stop, w1 - w0)
        return RunResult(
            scenario=sc, time=rec_t[:filled].copy(), names=self.record_names,
            data=full[:filled][:, self.record_index], status=status, error=error,
            wall_time_s=w1 - w0, simulated_time_s=sim, real_time_factor=sim / loop if done else 0.0,
            steps=done, do_step_time_s=t_step, io_time_s=t_io if prof else None,
            loop_time_s=loop if done else 0.0,
            metrics={"final_outputs": final} if final else {},
            exact={n: self._int_rows[:filled, j].copy() for j, n in enumerate(self.exact_names)}
            if self._int_rows is not None else {},
            terminated_by=termination.instance.name if termination is not None else None,
            termination=str(termination) if termination is not None else None,
            warnings=tuple(warnings),
        )

    def first_non_finite(self, rows: np.ndarray, times: np.ndarray) -> tuple[str, bool] | None:
        """The FMU and variable that first produced a non-finite value in ``rows``: (one line, fatal), or None.

        Every routed and recorded signal is in each row. A NaN or infinity in a
        signal that is routed to another FMU or enters the metrics is fatal
        (the first such in time, then the first FMU in sweep order); one in a
        signal that is only recorded is reported as a warning.
        """
        ok = np.isfinite(rows[:, :-1])
        if ok.all():
            return None
        names = {j: n for n, j in self.index.items()}
        sc = self.scenario
        vital = {c.src for c in sc.connections}
        if sc.metrics is not None:
            vital.update(sc.metrics.reference)
            vital.update(sc.metrics.actual)
        order = {s.name: i for i, s in enumerate(sc.fmus)}
        for fatal in (True, False):
            cols = np.array([j for j in range(ok.shape[1]) if j in names and (names[j] in vital) == fatal],
                             dtype=np.intp)
            if cols.size == 0:
                continue
            sub = ok[:, cols]
            if sub.all():
                continue
            r = int(np.argmin(sub.all(axis=1)))
            bad = [names[int(j)] for j in cols[~sub[r]]]
            first = min(bad, key=lambda n: order.get(n.partition(".")[0], 0))
            fmu, _, var = first.partition(".")
            others = f" (and {len(bad) - 1} more)" if len(bad) > 1 else ""
            role = "routed or in the metrics" if fatal else "recorded"
            return (f"FMU '{fmu}' ({self.models[fmu].path.name}): output '{var}' is "
                    f"{float(rows[r, self.index[first]])!r} at t={times[r]:.9g} s, a non-finite value {role}{others}",
                    fatal)
        return None

    def _complete_step(self, instance, jacobi: bool, t: float, h: float) -> None:
        """After ``instance`` asked to terminate in the step from ``t``: finish that step for the other FMUs.

        Gauss-Seidel: read the asking FMU's outputs, then set, step and read the
        FMUs after it in the sweep. Jacobi: step the FMUs after it, then read
        every FMU. A further request to terminate in the same step is the same end.
        """
        plans = self._plans
        k = next(i for i, pl in enumerate(plans) if pl.inst is instance)
        if not jacobi:
            self._get_outputs(plans[k])
        for pl in plans[k + 1:]:
            if not jacobi:
                self._set_inputs(pl)
            try:
                pl.inst.check_step(pl.step(t, h, 1), t, h)
            except TerminationRequest:
                pass
            if not jacobi:
                self._get_outputs(pl)
        if jacobi:
            for pl in plans:
                self._get_outputs(pl)

    def final_discrete_outputs(self) -> dict[str, dict[str, Any]]:
        """Current values of every FMU's discrete real, integer and boolean outputs (reports such as gains used).

        Read once at the end of a run; an FMU that cannot answer is left out.
        """
        out: dict[str, dict[str, Any]] = {}
        for name, inst in self.instances.items():
            vals: dict[str, Any] = {}
            for v in self.models[name].outputs():
                if v.variability != "discrete" or v.kind not in ("real", "integer", "boolean"):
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
        """Terminate and free every instance (errors while closing are ignored)."""
        if self.watch is not None:
            self.watch.mark(0, "terminate")
        for inst in self.instances.values():
            try:
                inst.terminate()
            except FMUError:
                pass
            inst.free()
        self.instances = {}
        self._plans = []
        if self._tmp is not None:
            shutil.rmtree(self._tmp, ignore_errors=True)
            self._tmp = None


#: Value ranges of the FMI integer types (FMI 2 Integer and enumerations are Int32; FMI 3 enumerations Int64).
_INT_RANGES = {"Int8": 8, "Int16": 16, "Int32": 32, "Int64": 64, "Integer": 32, "Enumeration": 64}


def integer_range(type_name: str) -> tuple[int, int]:
    """(lowest, highest) value of an FMI integer type (``Int8`` .. ``UInt64``, ``Integer``, ``Enumeration``)."""
    if type_name.startswith("UInt"):
        return 0, 2 ** int(type_name[4:]) - 1
    bits = _INT_RANGES.get(type_name, 64)
    return -(2 ** (bits - 1)), 2 ** (bits - 1) - 1


def _process_alive(pid: int) -> bool:
    """Whether process ``pid`` exists and is not a zombie (a dead process not yet reaped)."""
    import os

    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:
        return True
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rpartition(")")[2].split()[0] != "Z"
    except OSError:
        return True


def extraction_dir() -> str:
    """A new temporary folder for a run's extracted FMUs, ``wb_cosim_<pid>_*``.

    Folders of processes that no longer exist (a run killed with SIGKILL cannot
    remove its own) are removed first, so the temporary folder holds at most
    the folders of the runs alive.
    """
    import os
    import re

    root = Path(tempfile.gettempdir())
    try:
        entries = list(root.glob("wb_cosim_*"))
    except OSError:
        entries = []
    for e in entries:
        m = re.match(r"wb_cosim_(\d+)_", e.name)
        if m is None or int(m.group(1)) == os.getpid():
            continue
        if not _process_alive(int(m.group(1))):
            shutil.rmtree(e, ignore_errors=True)
    return tempfile.mkdtemp(prefix=f"wb_cosim_{os.getpid()}_")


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


def run_scenario(scenario: Scenario, options: MasterOptions = MasterOptions()) -> RunResult:
    """Run a scenario end to end: build, read, check, instantiate, initialise, step, free.

    Parameters
    ----------
    scenario : Scenario
        From :func:`~workbench.cosim.scenario.load_scenario`.
    options : MasterOptions

    Returns
    -------
    RunResult
        ``status="failed"`` (with ``error``) when an FMU failed during
        instantiation, initialisation or a step (with ``options.isolate``, also
        when it crashed, called ``exit()`` or ran past ``options.timeout``;
        ``"interrupted"`` for Ctrl-C); the samples up to then are kept.

    Raises
    ------
    ScenarioError
        When the scenario does not fit its FMUs (checked before instantiating).
    """
    if options.isolate:
        from workbench.cosim.isolate import isolation_available, run_isolated

        if isolation_available():
            return run_isolated(scenario, options, options.timeout)
    paths = resolve_fmu_paths(scenario, options)
    system = System(scenario, paths, options)
    w0 = _time.perf_counter()
    try:
        system.instantiate()
    except FMUError as exc:
        system.close(failed=True)
        return RunResult(scenario=scenario, time=np.zeros(0), names=system.record_names,
                         data=np.zeros((0, len(system.record_names))), status="failed", error=str(exc),
                         wall_time_s=_time.perf_counter() - w0)
    return system.run()
