"""The master in a child process: an FMU that crashes, calls exit(), hangs or is interrupted ends the run, not the workbench.

:func:`run_isolated` does what :func:`~workbench.cosim.execution.simulate_scenario`
does, with the FMUs loaded and stepped in a forked child process:

* The parent reads and checks everything first (model descriptions, the
  scenario against them, the recorder's memory), then forks.
* The child records into rows of shared memory (``mmap``), so every completed
  communication point survives the child: a written row carries the signal
  vector's sentinel element (see :class:`~workbench.cosim.master.System`).
* Before each FMI call the child writes which FMU, which call and the
  simulated time into a small shared "watch" block (a few stores per call,
  only in the child; the in-process master does not pay them).
* The parent waits on a pipe. When the child dies without a result, the
  watch block names the FMU, the call and the time, and the exit status says
  how it died (a signal such as SIGSEGV, or ``exit()`` with a status).
* ``timeout`` (wall clock, seconds) is a watchdog over the whole run: when it
  expires the child is stopped and the error names the FMI call that was
  running. ``call_timeout`` (default :data:`CALL_TIMEOUT_S`) watches each
  FMI call (each phase of the set-up): one that does not return in time is a
  hang, so a hung FMU ends its run even without ``timeout``. Ctrl-C in the parent stops the child promptly the same way
  (status ``"interrupted"``). A child in Python code stops at once on SIGTERM
  (and frees its FMUs); one stuck inside an FMU is killed after
  :data:`workbench.fmi.child.GRACE_S`.
* The child dies with its parent (``PR_SET_PDEATHSIG``), and the FMUs'
  extraction folder is the parent's, removed whatever happened.
* The child leads a process group of its own: what an FMU starts and leaves
  running is killed when the run ends, and by a
  :class:`~workbench.fmi.child.GroupGuard` when the workbench dies first
  (``kill -9``). The extraction folder names the group (a file ``group``), so
  that the next command, sweeping the folders of dead processes
  (:func:`~workbench.fmi.extract.remove_dead_folders`), kills what a guard
  killed with the workbench could not.

POSIX only (``os.fork``); elsewhere the run is in-process.
"""

from __future__ import annotations

import math
import mmap
import os
import select
import shutil
import signal
import sys
import time as _time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np

from workbench.cosim.observers import Observer, observers_from_options
from workbench.errors import FMUError
from workbench.fmi.child import GroupGuard, describe_death, die_with_parent, end_group, messages, own_group, send, stop_child
from workbench.fmi.extract import extraction_dir, name_group

__all__ = ["run_isolated", "warm_up", "enable_warm_up", "CALLS", "CALL_TIMEOUT_S", "request_stop", "stop_requested",
           "stop_raises"]

#: What the watch block can say the child is doing (index = code).
CALLS = ("starting", "load", "instantiate", "set parameters", "initialization", "set inputs", "doStep",
         "get outputs", "terminate", "recording")
_CODE = {c: float(i) for i, c in enumerate(CALLS)}

# watch block (float64): 0 call code, 1 FMU index, 2 simulated time of the call, 3 progress t, 4 progress wall,
# 5 calls begun (the per-call watchdog sees the child move on)
_N_WATCH = 6

#: Default of the per-call watchdog (wall clock, seconds): one FMI call (or one phase of the set-up, such as
#: instantiating and initialising an FMU) that does not return in this time is a hang, and its run fails
#: naming it. No call of the workbench's own FMUs takes more than a few seconds (building the plant); ten
#: minutes leaves room for any reasonable third-party FMU, and makes a batch with a hung run finish without
#: --timeout.
CALL_TIMEOUT_S = 600.0


_STOP = {"requested": False, "raise": False}


def request_stop(signum: int | None = None, frame: Any = None) -> None:
    """Ask the runs of this process to stop as after Ctrl-C (a signal handler for batch workers).

    The run in progress is stopped within 0.1 s and recorded as ``"interrupted"``; see :func:`stop_requested`.
    Inside :func:`stop_raises` (an in-process run) the request raises KeyboardInterrupt, once.
    """
    _STOP["requested"] = True
    if _STOP["raise"]:
        _STOP["raise"] = False
        raise KeyboardInterrupt


@contextmanager
def stop_raises() -> Iterator[None]:
    """While an in-process run of a batch worker runs: a stop request raises KeyboardInterrupt in it.

    The in-process master ends the run as ``"interrupted"`` with its rows
    (:meth:`~workbench.cosim.master.System.run`); outside such a run the
    request only sets the flag that :func:`stop_requested` reads.
    """
    _STOP["raise"] = True
    try:
        yield
    finally:
        _STOP["raise"] = False


def stop_requested() -> bool:
    """Whether :func:`request_stop` was called in this process."""
    return _STOP["requested"]


class _Watch(Observer):
    """The child's side of the watch block, an observer of the run: marks phases and wraps the plan's raw FMI calls.

    Each wrapper carries ``watched``: the raw call, the block and the codes of the set, doStep and get,
    from which :mod:`workbench.cosim.native_sweep` makes the same marks in its C step loop.
    """

    def __init__(self, block: memoryview):
        self.m = block

    def phase(self, k: int, call: str) -> None:
        self.mark(k, call)

    def instantiated(self, system: Any) -> None:
        for k, p in enumerate(system.signals.plans):
            self.wrap(k, p)

    def mark(self, k: int, call: str, t: float = math.nan) -> None:
        m = self.m
        m[0] = _CODE[call]
        m[1] = float(k)
        if t == t:
            m[2] = t
        m[5] += 1.0

    def wrap(self, k: int, pl: Any) -> None:
        m = self.m
        fk = float(k)
        step = pl.step
        c_step, c_set, c_get = _CODE["doStep"], _CODE["set inputs"], _CODE["get outputs"]

        def stepw(t: float, h: float, flag: int = 1, _s=step, _m=m, _k=fk, _c=c_step) -> int:
            _m[0] = _c
            _m[1] = _k
            _m[2] = t
            _m[5] += 1.0
            return _s(t, h, flag)

        stepw.watched = (step, m, (c_set, c_step, c_get))  # type: ignore[attr-defined]  # for native_sweep
        pl.step = stepw
        for attr, code in (("write", c_set), ("read", c_get)):
            fn = getattr(pl, attr)
            if fn is None:
                continue

            def callw(_f=fn, _m=m, _k=fk, _c=code) -> int:
                _m[0] = _c
                _m[1] = _k
                _m[5] += 1.0
                return _f()

            callw.watched = (fn, m, (c_set, c_step, c_get))  # type: ignore[attr-defined]
            setattr(pl, attr, callw)


def _library_roots() -> tuple[str, ...]:
    """Folders whose modules the parent may import ahead of its next run (site-packages, the workbench)."""
    import site
    import sysconfig

    roots = {sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"],
             os.path.dirname(os.path.dirname(os.path.abspath(__file__)))}
    try:
        roots.update(site.getsitepackages())
    except AttributeError:  # pragma: no cover
        pass
    return tuple(os.path.join(os.path.abspath(r), "") for r in roots)


def _new_library_modules(before: set[str]) -> list[str]:
    """Modules the child imported (the FMUs' own Python: Exudyn, the control laws...) from library folders."""
    roots = _library_roots()
    out = []
    for name, mod in list(sys.modules.items()):
        if name in before or mod is None:
            continue
        f = getattr(mod, "__file__", None)
        if f and os.path.abspath(f).startswith(roots):
            out.append(name)
    return out


_WARM = {"enabled": False}


def enable_warm_up() -> None:
    """Let this process import what its runs' children needed (see :func:`warm_up`): for processes that
    run many runs one after another, such as batch workers. A single ``workbench run`` does not."""
    _WARM["enabled"] = True


def warm_up(modules: list[str]) -> None:
    """Import, in this process, the library modules a finished child needed, so that the next child
    (forked from here) starts with them loaded: each run's child would otherwise import Exudyn and the
    control laws again (about 2 s a run). Modules that fail to import are left out."""
    import importlib

    if "exudyn" in modules and "exudyn" not in sys.modules:
        # as the plant imports it: the same compiled module as the child chose (a plain import would
        # load Exudyn's checked module, and the next children, forked from here, would run on it)
        from workbench.plant.exudyn_import import load_exudyn

        try:
            load_exudyn()
        except BaseException:  # noqa: BLE001 - not warmed; the child imports it itself
            pass
    for name in sorted(modules, key=lambda n: n.count(".")):
        if name in sys.modules:
            continue
        try:
            importlib.import_module(name)
        except BaseException:  # noqa: BLE001 - a module that cannot load here is simply not warmed
            sys.modules.pop(name, None)


def _child(system, watch_block: memoryview, fd: int, rows: np.ndarray) -> None:
    """Body of the forked child: instantiate, run, send the result; never returns."""
    code = 0
    before = set(sys.modules)
    try:
        die_with_parent()
        own_group()
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent decides what Ctrl-C does

        def stop(signum, frame):
            raise FMUError("stopped by the workbench")

        signal.signal(signal.SIGTERM, stop)
        options = system.options
        if options.progress is not None:
            from dataclasses import replace

            def progress_to_parent(t: float, stop_t: float, wall: float, _m=watch_block) -> None:
                _m[3] = t
                _m[4] = wall

            options = replace(options, progress=progress_to_parent)
        # the watchdog first: its marks wrap the raw calls inside the profile's timing, as before
        system.observers = [_Watch(watch_block), *observers_from_options(options)]
        try:
            system.instantiate()
        except FMUError as exc:
            system.close(failed=True)
            send(fd, {"status": "failed", "error": str(exc), "phase": "instantiate"})
            return
        send(fd, {"record_index": system.record_index, "index": system.index})
        result = system.run(rows)
        fields = {k: getattr(result, k) for k in (
            "status", "error", "wall_time_s", "simulated_time_s", "real_time_factor", "steps", "do_step_time_s",
            "loop_time_s", "io_time_s", "metrics", "terminated_by", "termination", "exact", "warnings", "loop")}
        fields["time"] = result.time
        if _WARM["enabled"]:
            fields["warm"] = _new_library_modules(before)
        send(fd, fields)
    except BaseException as exc:  # a bug in the child: report it as the run's error, in one line
        try:
            send(fd, {"status": "failed", "error": f"the run's process failed: {type(exc).__name__}: {exc}"})
        except OSError:
            pass
        code = 70
    finally:
        os._exit(code)


def _exited(pid: int) -> int | None:
    """The child's wait status when it has ended (reaped here), else None."""
    try:
        done, status = os.waitpid(pid, os.WNOHANG)
    except ChildProcessError:  # pragma: no cover
        return 0
    return status if done else None


def run_isolated(scenario, paths, options, timeout: float | None = None, call_timeout: float | None = CALL_TIMEOUT_S):
    """Run a scenario with its FMUs in a child process; return a RunResult whatever happens to the child.

    Parameters
    ----------
    scenario : Scenario
    paths : dict of str to Path
        The ``.fmu`` file of every FMU (see :func:`~workbench.cosim.prepare.resolve_fmu_paths`).
    options : MasterOptions
    timeout : float, optional
        Wall-clock seconds for the whole run (instantiation included); the
        run fails when they are over, naming the FMI call that was running.

    Returns
    -------
    RunResult
        ``status`` ``"ok"``, ``"terminated"``, ``"failed"`` (an FMU's error,
        a crash, an ``exit()``, the timeout) or ``"interrupted"`` (Ctrl-C);
        the samples up to the last completed communication point are kept.

    Raises
    ------
    ScenarioError
        When the scenario does not fit its FMUs (before anything is forked).
    KeyboardInterrupt
        Never: Ctrl-C gives a result with status ``"interrupted"``.
    """
    from workbench.cosim.master import System
    from workbench.cosim.run_result import RunResult

    system = System(scenario, paths, options)
    shape = system.record_shape()
    nbytes = shape[0] * shape[1] * 8
    rows_mm = mmap.mmap(-1, max(nbytes, 8))
    watch_mm = mmap.mmap(-1, 8 * _N_WATCH)
    rows = np.frombuffer(rows_mm, dtype=np.float64, count=shape[0] * shape[1]).reshape(shape)
    watch = memoryview(watch_mm).cast("d")
    watch[2] = math.nan
    tmp = extraction_dir()
    system.unzip_root = tmp
    guard = GroupGuard()
    r, w = os.pipe()
    sys.stdout.flush()
    sys.stderr.flush()
    w0 = _time.perf_counter()
    pid = os.fork()
    if pid == 0:  # pragma: no cover - the child (covered through the parent's outcomes)
        os.close(r)
        guard.drop()
        _child(system, watch, w, rows)
    os.close(w)
    guard.watch(pid)
    name_group(tmp, pid)
    buf = b""
    stopped = None  # "timeout" or "interrupted"
    at = None  # the watch block when the child was stopped
    status = None
    progress = options.progress
    deadline = None if timeout is None else _time.monotonic() + float(timeout)
    calls_seen, call_since = watch[5], _time.monotonic()  # the per-call watchdog
    try:
        while True:
            try:
                wait = 0.1 if deadline is None else max(0.0, min(0.1, deadline - _time.monotonic()))
                ready, _, _ = select.select([r], [], [], wait)
                if ready:
                    chunk = os.read(r, 1 << 16)
                    if not chunk:
                        break
                    buf += chunk
                elif (status := _exited(pid)) is not None:
                    # the child ended, but the pipe is not closed: a process an FMU started holds it open;
                    # what the child sent is in the pipe already, and the run does not wait for that process
                    break
                if progress is not None and watch[4] > 0:
                    progress(watch[3], scenario.stop, watch[4])
                if _STOP["requested"]:
                    raise KeyboardInterrupt
                now = _time.monotonic()
                if deadline is not None and now >= deadline:
                    stopped, at = "timeout", (watch[0], watch[1], watch[2])
                    status = stop_child(pid)
                    break
                if watch[5] != calls_seen:
                    calls_seen, call_since = watch[5], now
                elif call_timeout is not None and now - call_since >= call_timeout:
                    stopped, at = "call timeout", (watch[0], watch[1], watch[2])
                    status = stop_child(pid)
                    break
            except KeyboardInterrupt:
                stopped, at = "interrupted", (watch[0], watch[1], watch[2])
                status = stop_child(pid)
                break
        if stopped is not None or status is not None:  # a child stopped (or ended) may still have sent its result
            while True:
                ready, _, _ = select.select([r], [], [], 0)
                if not ready:
                    break
                chunk = os.read(r, 1 << 16)
                if not chunk:
                    break
                buf += chunk
        if status is None:
            status = os.waitpid(pid, 0)[1]
    finally:
        os.close(r)
        end_group(pid)
        guard.release()
        shutil.rmtree(tmp, ignore_errors=True)
    wall = _time.perf_counter() - w0
    msgs = messages(buf)
    plan = next((m for m in msgs if "record_index" in m), None)
    final = next((m for m in msgs if "status" in m), None)

    # the rows the child completed: each carries the signal vector's sentinel 1.0 (unwritten rows are zeros)
    written = rows[:, -1] == 1.0
    n_written = shape[0] if written.all() else int(np.argmin(written))
    times = scenario.start + np.arange(n_written) * (scenario.record_every * scenario.step)
    if plan is not None:
        data = rows[:n_written][:, plan["record_index"]].copy()
    else:  # it ended before its plan was built: nothing was recorded
        data = np.zeros((0, len(system.record_names)))
        times = times[:0]
    base = dict(scenario=scenario, names=system.record_names, wall_time_s=wall)
    if final is not None and "time" in final:  # the child's own times (the last row may be off the grid)
        t = np.asarray(final.pop("time"))
        n = min(len(t), len(data))
        times, data = t[:n], data[:n]
    if final is not None and final.get("warm"):
        warm_up(final.pop("warm"))
    final = {k: v for k, v in final.items() if k != "warm"} if final is not None else None
    if final is not None and stopped is None:  # it ended by itself: its own result
        fields = {k: v for k, v in final.items() if k not in ("phase", "wall_time_s")}
        return RunResult(time=times, data=data, **base, **fields)
    # the child did not end by itself: say who was doing what, from the watch block
    code, k, t_call = (int(at[0]), int(at[1]), at[2]) if at is not None else (int(watch[0]), int(watch[1]), watch[2])
    call = CALLS[code] if 0 <= code < len(CALLS) else "?"
    sim = (times[-1] - scenario.start) if len(times) else 0.0
    where = _where(system, k, call, t_call, times)
    if stopped == "timeout":
        error = f"{where}: no answer within the timeout of {float(timeout):g} s (wall clock); the run was stopped"
        run_status = "failed"
    elif stopped == "call timeout":
        error = (f"{where}: no answer within {float(call_timeout):g} s (wall clock), the limit of one FMI call; "
                 "the run was stopped")
        run_status = "failed"
    elif stopped == "interrupted":
        import workbench.termination as termination

        error = f"interrupted ({termination.describe()}) during {where}"
        run_status = "interrupted"
    else:
        error = f"{where}: {describe_death(status)}"
        run_status = "failed"
    return RunResult(time=times, data=data, status=run_status, error=error, simulated_time_s=float(sim),
                     steps=int(round(sim / scenario.step)) if scenario.step > 0 else 0, **base)


def _where(system, k: int, call: str, t: float, times: np.ndarray) -> str:
    fmus = system.scenario.fmus
    if call in ("starting", "recording") or not 0 <= k < len(fmus):
        return f"the master ({call})"
    name = fmus[k].name
    model = system.models[name]
    v = "fmi3" if model.fmi_version.startswith("3") else "fmi2"
    fmi = {"load": "loading its shared library", "instantiate": f"{v}Instantiate",
           "set parameters": f"{v}Set* (parameters)", "initialization": "initialization",
           "set inputs": f"{v}Set* (inputs)", "doStep": f"{v}DoStep", "get outputs": f"{v}Get* (outputs)",
           "terminate": f"{v}Terminate / {v}FreeInstance"}.get(call, call)
    if call == "initialization":
        return f"FMU '{name}' ({model.path.name}): initialization (setup, enter or exit initialization mode)"
    if call in ("doStep", "set inputs", "get outputs") and t == t:
        return f"FMU '{name}' ({model.path.name}): {fmi} at t={t:.9g} s"
    last = f" (last completed point t={times[-1]:.9g} s)" if len(times) else ""
    return f"FMU '{name}' ({model.path.name}): {fmi}{last}"
