"""Instructions per step, counted by valgrind: speed figures that do not depend on how busy the machine is.

Run ``python bench/instructions.py [--steps N] [--loop-seconds S]``.

The shared 2-core machine changes speed about twofold from one minute to the
next, so a timing alone cannot tell a 3 % gain from noise. This benchmark
runs the same workloads as ``bench/plant.py`` and ``bench/cosim_loop.py``
under valgrind's callgrind tool and prints the machine instructions executed
per 1 ms communication step, which are the same on every run (to well under
1 %). Instruction counts are not time (cache misses and the processor's
parallelism differ between code paths), but a change that lowers them by a
few percent makes the step that much cheaper, which timings on this machine
cannot show.

Rows:

* the plant used directly (Prototypes 1-3), and Prototype 3 through the
  plant FMU with the master's bound FMI calls (q and dq read back);
* the full loop (trajectory + PD+ controller + plant, Prototype 3, 1 kHz,
  Gauss-Seidel; the trajectory and controller native, as the study runs
  them): instructions per step of the whole step loop, split by callgrind's
  inclusive counts into the plant's doStep (pythonfmu's
  ``PySlaveInstance::Step``), of which Exudyn's solver and, inside it, the
  Jacobian policy's Python callback; the plant's get/set through pythonfmu;
  the native FMUs' steps; and what is left, the master's share (its step
  loop, the recording, the signal vector): once with the master's step loop
  in C (``workbench/cosim/native_sweep.c``, the default) and once with its
  Python loop (``WORKBENCH_MASTER_LOOP=python``). ``--native`` counts the loop with
  Python and with native FMUs, true model and Model 1, split the same way.

Counting starts after the set-up (a small helper library, compiled here with
``cc``, switches callgrind's counting on and off), so imports, model
building and FMU initialisation are not in the figures. Needs ``valgrind``
with its headers (Debian: the valgrind package) and a C compiler; says so and
stops otherwise. Takes a few minutes (valgrind runs code about 50 times
slower). Figures only; nothing is asserted.
"""

from __future__ import annotations

import argparse
import ctypes
import os
import re
import shutil
import subprocess
import sys
import tempfile
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ROBOT_SCENARIO = ROOT / "scenarios" / "examples" / "pdplus_prototype3.toml"

__all__ = ["toggle_library", "count_instructions", "inclusive_instructions", "split_rows", "main"]

_TOGGLE_C = r"""
#include <valgrind/callgrind.h>
/* counting on: zero the counters, instrument, collect */
void wb_count_start(void) { CALLGRIND_ZERO_STATS; CALLGRIND_START_INSTRUMENTATION; CALLGRIND_TOGGLE_COLLECT; }
void wb_count_stop(void) { CALLGRIND_TOGGLE_COLLECT; CALLGRIND_STOP_INSTRUMENTATION; }
"""


def toggle_library(directory: Path) -> Path:
    """Compile the helper that switches callgrind's counting from Python; return its path."""
    src = directory / "wb_count.c"
    lib = directory / "wb_count.so"
    src.write_text(_TOGGLE_C)
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        raise SystemExit("bench/instructions.py: no C compiler (cc) found; it compiles a small valgrind helper")
    r = subprocess.run([cc, "-O2", "-shared", "-fPIC", "-o", str(lib), str(src)], capture_output=True, text=True)
    if r.returncode != 0:
        first = (r.stderr.strip().splitlines() or ["?"])[0]
        raise SystemExit(f"bench/instructions.py: cannot compile the valgrind helper (valgrind headers missing?): {first}")
    return lib


def count_instructions(case: list[str], lib: Path, out: Path) -> int:
    """Run ``case`` (child arguments of this script) under callgrind; return the instructions counted."""
    cmd = ["valgrind", "--tool=callgrind", "--instr-atstart=no", "--collect-atstart=no",
           f"--callgrind-out-file={out}"]
    cmd += [sys.executable, str(Path(__file__).resolve()), "--child", *case, "--library", str(lib)]
    r = subprocess.run(cmd, capture_output=True, text=True)
    m = re.search(r"Collected : (\d+)", r.stderr)
    if r.returncode != 0 or m is None:
        tail = [line for line in r.stderr.strip().splitlines() if not line.startswith("==")][-1:] or ["?"]
        raise SystemExit(f"bench/instructions.py: the counted run {' '.join(case)} failed: {tail[0]}")
    return int(m.group(1))


def inclusive_instructions(callgrind_out: Path, function: str) -> int:
    """Instructions counted in ``function`` and everything it called (callgrind_annotate's inclusive cost)."""
    r = subprocess.run(["callgrind_annotate", "--inclusive=yes", "--threshold=100", str(callgrind_out)],
                       capture_output=True, text=True)
    for line in r.stdout.splitlines():
        m = re.match(r"\s*([\d,]+)\s+\(\s*[\d.]+%\)\s+(.*)", line)
        if m and function in m.group(2):
            return int(m.group(1).replace(",", ""))
    raise SystemExit(f"bench/instructions.py: {function} not found in {callgrind_out} (not pythonfmu FMUs?)")


# -- children: the workloads, run under valgrind ------------------------------------


def _child_plant(kind: str, prototype: str, steps: int, lib, fmu: str | None) -> None:
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from plant import direct_stepper, fmu_engine_stepper

    from workbench.robot import load_prototype

    p = load_prototype(prototype)
    if kind == "direct":
        once, close = direct_stepper(p), (lambda: None)
    else:
        once, close = fmu_engine_stepper(fmu, prototype, p.geometry.home)
    for _ in range(20):  # warm-up: the first steps build the Jacobian and fill caches
        once()
    lib.wb_count_start()
    for _ in range(steps):
        once()
    lib.wb_count_stop()
    close()


MODEL_1 = ROOT / "models" / "identified" / "prototype3" / "complete.toml"

#: The loops counted with --native: (label, controller model or None for the true model, native FMUs).
LOOPS = (("true model, Python FMUs", None, False), ("true model, native trajectory + controller", None, True),
         ("Model 1, Python FMUs", MODEL_1, False), ("Model 1, native trajectory + controller", MODEL_1, True))


def loop_scenario(folder: Path, model: Path | None, native: bool) -> Path:
    """The robot loop (Prototype 3, PD+) with the controller's ``model`` and, with ``native``, the native FMUs."""
    ask = 'implementation = "native"\n' if native else ""
    line = f'parameters.model = "{model}"\n' if model else ""
    p = folder / f"loop_{'m1' if model else 'true'}_{'native' if native else 'python'}.toml"
    p.write_text(f'extends = "{ROBOT_SCENARIO}"\n[fmus.traj]\n{ask}[fmus.ctrl]\n{ask}{line}')
    return p


def _child_loop(seconds: float, lib, scenario: str | None = None) -> None:
    from workbench.cosim.master import MasterOptions
    from workbench.cosim.execution import simulate_scenario
    from workbench.cosim.scenario_file import load_scenario

    sc = load_scenario(scenario or ROBOT_SCENARIO)
    sc = replace(sc, stop=sc.start + seconds)
    r = simulate_scenario(sc, MasterOptions(loop_hooks=(lib.wb_count_start, lib.wb_count_stop)))
    if r.status != "ok":
        raise SystemExit(f"loop failed: {r.error}")
    print(f"steps={r.steps}")


def _child(argv) -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("case", choices=["direct", "fmu", "loop"])
    parser.add_argument("--prototype", default="3")
    parser.add_argument("--steps", type=int, default=1000)
    parser.add_argument("--seconds", type=float, default=1.0)
    parser.add_argument("--fmu")
    parser.add_argument("--library", required=True)
    parser.add_argument("--scenario")
    a = parser.parse_args(argv)
    lib = ctypes.CDLL(a.library)
    if a.case in ("direct", "fmu"):
        _child_plant(a.case, a.prototype, a.steps, lib, a.fmu)
    else:
        _child_loop(a.seconds, lib, a.scenario)
    # The count is collected (wb_count_stop) and the FMUs are freed. Skip the interpreter's teardown:
    # in it a heap defect of a loaded extension or FMU binary sometimes aborts the process ("corrupted
    # double-linked list", depending on the memory layout), which would fail a run whose count is done.
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)


# -- parent ---------------------------------------------------------------------------


def main(argv=None) -> None:
    """Print instructions per step for the plant and the full loop."""
    os.environ.setdefault("WORKBENCH_NATIVE", "1")  # native kernels on, as the command line has them
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["--child"]:
        return _child(argv[1:])
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=1000, help="plant steps counted per case (default 1000)")
    parser.add_argument("--loop-seconds", type=float, default=1.0,
                        help="simulated seconds of the full loop (default 1.0, i.e. 1000 steps)")
    parser.add_argument("--skip-loop", action="store_true", help="only the plant rows")
    parser.add_argument("--native", action="store_true",
                        help="only the loops, Python against native FMUs, true model and Model 1 (no plant rows)")
    parser.add_argument("--skip-plant", action="store_true", help="only the full loop's rows")
    args = parser.parse_args(argv)
    if shutil.which("valgrind") is None:
        raise SystemExit("bench/instructions.py: valgrind not found (Debian: apt install valgrind)")

    from workbench.cosim.native_sweep import LOOP_VARIABLE
    from workbench.fmu.builder import build_fmu

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        lib = toggle_library(tmp)
        print(f"instructions per 1 ms step, counted by valgrind (callgrind) over {args.steps} plant steps "
              f"and {args.loop_seconds:g} s of loop; deterministic, unlike timings on this shared machine")
        if args.native:
            return _native_loops(tmp, lib, args.loop_seconds)
        for p in () if args.skip_plant else ("1", "2", "3"):
            n = count_instructions(["direct", "--prototype", p, "--steps", str(args.steps)], lib, tmp / "c.out")
            print(f"  plant, prototype {p}, direct                       {n / args.steps / 1e3:9.1f} k")
        if not args.skip_plant:
            fmu = build_fmu("plant", out_dir=tmp, force=True)
            n = count_instructions(["fmu", "--prototype", "3", "--steps", str(args.steps), "--fmu", str(fmu)], lib,
                                   tmp / "c.out")
            print(f"  plant, prototype 3, FMU (engine calls, q and dq)   {n / args.steps / 1e3:9.1f} k")
        if args.skip_loop:
            return
        from workbench.cosim.implementation import apply_implementations
        from workbench.cosim.scenario_file import load_scenario
        from workbench.fmu.builder import build_all

        build_all()  # here, not inside the counted (and 50 times slower) run
        path = loop_scenario(tmp, None, True)  # the native trajectory and controller, as the study runs them
        sc = load_scenario(path)
        apply_implementations(sc)  # the native FMUs built here too
        steps = round(args.loop_seconds / sc.step)
        for loop in ("native", "python"):  # the master's step loop in C (the default), then its Python loop
            out = tmp / f"loop-{loop}.out"
            os.environ[LOOP_VARIABLE] = loop  # the counted child inherits it
            total = count_instructions(["loop", "--seconds", str(args.loop_seconds), "--scenario", str(path)], lib, out)
            print(f"  full loop, PD+ P3 (true model), Gauss-Seidel, native trajectory + controller, the master's "
                  f"{'C' if loop == 'native' else 'Python'} step loop: whole step {total / steps / 1e3:9.1f} k")
            split_rows(out, total, steps)
        os.environ.pop(LOOP_VARIABLE)


#: Functions whose inclusive counts split a step: (label, functions summed, top level?). pythonfmu's doStep
#: and get/set (with native trajectory and controller the plant is the only pythonfmu FMU; callgrind merges
#: equal symbols of several FMU binaries into one), the plant's Exudyn solver and, inside it, the Jacobian
#: policy's Python callback; the native FMUs' steps (their fmi2DoStep is a tail call into these).
#: What the top-level rows leave is the master's share (its Python, the ctypes calls, the signal vector).
_SPLIT = (("pythonfmu doStep (the plant; + Python FMUs)", ("PySlaveInstance::Step",), True),
          ("  of which Exudyn's solver (SolveSteps)", ("MainSolverBase::SolveSteps",), False),
          ("    of which the Jacobian policy (Python)", ("CSolverImplicitSecondOrderTimeIntUserFunction::InitializeStep",),
           False),
          ("pythonfmu setReal + getReal", ("PySlaveInstance::SetReal", "PySlaveInstance::GetReal"), True),
          ("native controller's doStep", ("model_step",), True),
          ("native trajectory/sensor doStep", ("signal_step",), True))


def _inclusive_sum(callgrind_out: Path, function: str) -> int:
    """Inclusive instructions of every function whose name holds ``function`` (one per FMU binary), summed."""
    r = subprocess.run(["callgrind_annotate", "--inclusive=yes", "--threshold=100", str(callgrind_out)],
                       capture_output=True, text=True)
    total = 0
    for line in r.stdout.splitlines():
        m = re.match(r"\s*([\d,]+)\s+\(\s*[\d.]+%\)\s+(.*)", line)
        # "file:function(args) [object]": the function itself, not a function whose arguments name it
        if m and re.match(rf"[^:]*:{re.escape(function)}(\(|\s|$|\[|')", m.group(2)):
            total += int(m.group(1).replace(",", ""))
    return total


def _native_loops(tmp: Path, lib: Path, seconds: float) -> None:
    from workbench.cosim.implementation import apply_implementations
    from workbench.cosim.scenario_file import load_scenario
    from workbench.fmu.builder import build_all

    build_all()  # here, not inside the counted (and 50 times slower) run
    for label, model, native in LOOPS:
        path = loop_scenario(tmp, model, native)
        sc = load_scenario(path)
        apply_implementations(sc)  # the native FMUs built here too
        steps = round(seconds / sc.step)
        out = tmp / f"{path.stem}.out"
        total = count_instructions(["loop", "--seconds", str(seconds), "--scenario", str(path)], lib, out)
        if os.environ.get("WB_KEEP_CALLGRIND"):
            shutil.copy(out, Path(os.environ["WB_KEEP_CALLGRIND"]) / out.name)
        print(f"  full loop, PD+ P3, Gauss-Seidel, {label}: whole step {total / steps / 1e3:9.1f} k")
        split_rows(out, total, steps)


def split_rows(callgrind_out: Path, total: int, steps: int) -> None:
    """Print the split of one counted loop (see :data:`_SPLIT`), per step, with the master's share last."""
    rest = total
    for what, functions, top in _SPLIT:
        n = sum(_inclusive_sum(callgrind_out, f) for f in functions)
        if n:
            print(f"      {what:45s} {n / steps / 1e3:9.1f} k ({100 * n / total:5.1f} %)")
            rest -= n if top else 0
    print(f"      {'the master (its step loop, recording), the rest':45s} {rest / steps / 1e3:9.1f} k ({100 * rest / total:5.1f} %)")


if __name__ == "__main__":
    os.environ.setdefault("PYTHONHASHSEED", "0")  # the same dict layouts in every counted run
    main()
