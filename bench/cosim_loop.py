"""Benchmark of the co-simulation master: real-time factor, master overhead, and libcosim side by side.

Prints, for each scenario, the workbench master's real-time factor, wall time
per communication step, the share of the step loop spent outside the FMUs'
doStep (the master's overhead: input gathering, get/set, recording, loop), and
the same FMUs run by libcosim (libcosimpy, the Open Simulation Platform's
master) when it is installed. Asserts nothing.

Usage::

    python bench/cosim_loop.py                         # the test FMUs (C and pythonfmu loops)
    python bench/cosim_loop.py --scenario FILE [...]   # any scenario, e.g. the robot loop
    python bench/cosim_loop.py --stop 10 --repeat 3
    python bench/cosim_loop.py --robot-only --stop 2   # only the full robot loop

The full robot loop (trajectory + PD+ controller + plant, Prototype 3, 1 kHz)
is ``scenarios/examples/pdplus_prototype3.toml``; it runs by default after the
test loops: Gauss-Seidel (the scenario as written) and Jacobi (the scheme
libcosim uses, so the two masters run the same FMUs the same way), plus the
cost of the control law alone (``Controller.torque``, in-process, no FMU).
Its trajectory and controller run as the native (C) FMUs, as the study's
runs have them (``scenarios/paper/base.toml``; the Python FMUs where no C
compiler is there), and a third case runs the controller with Model 1;
``--python-fmus`` runs the Python FMUs instead.
"""

from __future__ import annotations

import os
import argparse
import statistics
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))  # the independent test FMUs live with the tests

__all__ = ["run_workbench", "run_libcosim", "robot_cases", "control_law_cost", "main"]

ROBOT_SCENARIO = ROOT / "scenarios" / "examples" / "pdplus_prototype3.toml"


MODEL_1 = ROOT / "models" / "identified" / "prototype3" / "complete.toml"


def robot_cases(tmp: Path, stop: float, native: bool = True) -> list[tuple[str, Path]]:
    """The full robot loop as written (Gauss-Seidel) and as a Jacobi variant, ``stop`` s each.

    With ``native``, the trajectory and controller FMUs run in C (``implementation = "native"``),
    and a third case runs the controller with Model 1.
    """
    cases = []
    ask = 'implementation = "native"\n' if native else ""
    variants = [("gauss-seidel", "true model", ""), ("jacobi", "true model", "")]
    if native:
        variants.append(("gauss-seidel", "Model 1", f'parameters.model = "{MODEL_1}"\n'))
    for k, (algo, model, line) in enumerate(variants):
        p = tmp / f"robot_{algo}_{k}.toml"
        p.write_text(f'extends = "{ROBOT_SCENARIO}"\nname = "robot-loop-{algo}"\n'
                     f'algorithm = "{algo}"\nstop = {stop}\n[fmus.traj]\n{ask}[fmus.ctrl]\n{ask}{line}')
        what = ", native FMUs" if native else ""
        cases.append((f"robot loop: trajectory + PD+ ({model}) + plant, Prototype 3, 1 kHz, {algo}{what}, {stop:g} s", p))
    return cases


def control_law_cost(n: int = 2000) -> dict:
    """Microseconds per call of the PD+ law alone (FK warm start + one scalar regressor), Prototype 3."""
    from workbench.control.controller import Controller
    from workbench.control.spec import ControllerSpec
    from workbench.robot.trajectory import load_trajectory

    ctrl = Controller(ControllerSpec("pdplus", 2.5e5, 2.5e4, "true", prototype="3"), q0=(0.25,) * 3)
    ev = ctrl.evaluator
    tr = load_trajectory(ROOT / "scenarios" / "trajectories" / "demo_slow.toml")
    q, dq, ddq = (np.asarray(x).T.tolist() for x in tr.evaluate(np.arange(n) * 1e-3))
    best = {"law": np.inf, "fk": np.inf, "regressor": np.inf}
    for _ in range(3):
        t0 = time.perf_counter()
        for k in range(n):
            ctrl.torque(q[k], dq[k], q[k], dq[k], ddq[k])
        best["law"] = min(best["law"], (time.perf_counter() - t0) / n * 1e6)
        t0 = time.perf_counter()
        for k in range(n):
            ev.solve_fk(q[k])
        best["fk"] = min(best["fk"], (time.perf_counter() - t0) / n * 1e6)
        phi = ev.phi
        t0 = time.perf_counter()
        for k in range(n):
            ev.forces(q[k], dq[k], ddq[k], phi)
        best["regressor"] = min(best["regressor"], (time.perf_counter() - t0) / n * 1e6)
    return best


def _loop_scenario(tmp: Path, dahl: Path, gain: Path, name: str, stop: float, algorithm: str) -> Path:
    text = f"""
name = "{name}"
stop = {stop}
step = 0.001
algorithm = "{algorithm}"
record = ["dahl.x", "gain.y"]
[fmus.dahl]
fmu = "{dahl}"
parameters = {{ k = -1.0, x0 = 1.0 }}
[fmus.gain]
fmu = "{gain}"
parameters = {{ g = -0.5 }}
[[connections]]
from = "dahl.x"
to = "gain.u"
[[connections]]
from = "gain.y"
to = "dahl.u"
"""
    p = tmp / f"{name}.toml"
    p.write_text(text)
    return p


def run_workbench(scenario_path: Path, stop: float | None, repeat: int) -> dict:
    """Run a scenario ``repeat`` times with the workbench master; return the best figures."""
    from workbench.cosim.master import MasterOptions
    from workbench.cosim.execution import simulate_scenario
    from workbench.cosim.scenario_file import load_scenario

    sc = load_scenario(scenario_path)
    if stop is not None:
        sc = replace(sc, stop=sc.start + stop)
    runs, cpu = [], []
    for _ in range(repeat):
        # the loop's CPU time as well (this process's, the FMUs run in it): other processes on the shared
        # host stretch the wall time more than the CPU time, so this is the closer figure to a quiet host
        marks = []
        hooks = (lambda: marks.append(time.process_time()), lambda: marks.append(time.process_time()))
        r = simulate_scenario(sc, MasterOptions(loop_hooks=hooks))
        if r.status != "ok":
            raise SystemExit(f"{scenario_path}: run failed: {r.error}")
        runs.append(r)
        cpu.append((marks[-1] - marks[0]) / max(r.steps, 1))
    best = max(runs, key=lambda r: r.real_time_factor)
    prof = simulate_scenario(sc, MasterOptions(profile=True))  # one more run timing get/set as well
    return {
        "master_share": prof.master_share,
        "io_us_per_step": prof.io_time_s / prof.steps * 1e6,
        "rtf": best.real_time_factor,
        "cpu_us_per_step": min(cpu) * 1e6,
        "cpu_rtf": (sc.step / min(cpu)) if min(cpu) > 0 else float("inf"),
        "rtf_median": statistics.median(r.real_time_factor for r in runs),
        "us_per_step": best.loop_time_s / best.steps * 1e6,
        "overhead": best.overhead_share,
        "overhead_us_per_step": (best.loop_time_s - best.do_step_time_s) / best.steps * 1e6,
        "final": {n: float(best[n][-1]) for n in best.names[:4]},
        "rms_error_mm": _rms_mm(best),
        "implementations": (best.metrics or {}).get("implementations") or {},
        "loop": best.loop,
        "scenario": sc,
    }


def _rms_mm(result) -> float:
    """RMS tracking error of eq. (16) when the scenario has [metrics], else nan."""
    m = result.scenario.metrics
    if m is None or not len(result.time):
        return float("nan")
    from workbench.cosim.result_files import tracking_error_metrics

    act = np.column_stack([result[n] for n in m.actual])
    ref = np.column_stack([result[n] for n in m.reference])
    return tracking_error_metrics(act, ref)["rms_error_mm"]


def run_libcosim(sc, repeat: int) -> dict | None:
    """Run the same FMUs, parameters and connections in libcosim; None if unavailable.

    libcosim's fixed-step algorithm transfers outputs after all FMUs stepped (a
    Jacobi scheme); connection gains and offsets other than 1 and 0 are not
    expressible with its plain connections, so such scenarios are skipped.
    """
    try:
        from libcosimpy.CosimExecution import CosimExecution
        from libcosimpy.CosimObserver import CosimObserver
        from libcosimpy.CosimSlave import CosimLocalSlave
    except ImportError:
        return None
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

    log_output_level(CosimLogLevel.ERROR)
    from workbench.cosim.check import read_models
    from workbench.cosim.prepare import resolve_fmu_paths

    if any(c.gain != 1.0 or c.offset != 0.0 for c in sc.connections):
        return {"skipped": "connection gain/offset"}
    paths = resolve_fmu_paths(sc)
    models = read_models(sc, paths)
    ns = 1e9
    best = None
    for _ in range(repeat):
        ex = CosimExecution.from_step_size(step_size=int(round(sc.step * ns)))
        obs = CosimObserver.create_last_value()
        ex.add_observer(obs)
        idx = {}
        for spec in sc.fmus:
            slave = CosimLocalSlave(fmu_path=str(paths[spec.name]), instance_name=spec.name)
            idx[spec.name] = ex.add_local_slave(local_slave=slave)
            for pname, value in spec.parameters:
                v = models[spec.name].variable(pname)
                setter = {"real": ex.real_initial_value, "integer": ex.integer_initial_value,
                          "boolean": ex.boolean_initial_value, "string": ex.string_initial_value}[v.kind]
                setter(idx[spec.name], v.value_reference, value)
        for c in sc.connections:
            s = models[c.src_fmu].variable(c.src_var)
            d = models[c.dst_fmu].variable(c.dst_var)
            connect = {"real": ex.connect_real_variables, "integer": ex.connect_integer_variables,
                       "boolean": ex.connect_boolean_variables}[s.kind]
            connect(idx[c.src_fmu], s.value_reference, idx[c.dst_fmu], d.value_reference)
        t0 = time.perf_counter()
        ok = ex.simulate_until(target_time=int(round((sc.stop - sc.start) * ns)))
        wall = time.perf_counter() - t0
        if not ok:
            return {"skipped": "libcosim run failed"}
        final = {}
        for ref in (sc.record or ())[:4]:
            f, _, v = ref.partition(".")
            var = models[f].variable(v)
            if var is not None and var.kind == "real":
                final[ref] = obs.last_real_values(slave_index=idx[f], variable_references=[var.value_reference])[0]
        res = {"rtf": (sc.stop - sc.start) / wall, "us_per_step": wall / round((sc.stop - sc.start) / sc.step) * 1e6,
               "final": final}
        if best is None or res["rtf"] > best["rtf"]:
            best = res
        del ex
    return best


def _print(label: str, wb: dict, lc: dict | None) -> None:
    print(f"\n== {label}")
    print(f"  workbench : real-time factor {wb['rtf']:8.1f} (median {wb['rtf_median']:.1f}), "
          f"{wb['us_per_step']:7.2f} us/step, master overhead {100 * wb['overhead']:5.1f} % "
          f"({wb['overhead_us_per_step']:.2f} us/step outside doStep)")
    print(f"              loop CPU time {wb['cpu_us_per_step']:.2f} us/step (real-time factor {wb['cpu_rtf']:.1f} in CPU "
          f"time, best run: less stretched by the host's other processes than the wall time)")
    print(f"              of which FMU get/set calls {wb['io_us_per_step']:.2f} us/step; "
          f"outside every FMU call (the master's own work) {100 * wb['master_share']:5.1f} %")
    if lc is None:
        print("  libcosim  : not installed (pip install libcosimpy)")
    elif "skipped" in lc:
        print(f"  libcosim  : skipped ({lc['skipped']})")
    else:
        print(f"  libcosim  : real-time factor {lc['rtf']:8.1f}, {lc['us_per_step']:7.2f} us/step "
              f"-> workbench/libcosim speed ratio {wb['rtf'] / lc['rtf']:.2f}")
        for k, v in lc["final"].items():
            if k in wb["final"]:
                print(f"    final {k}: workbench {wb['final'][k]:.12g}, libcosim {v:.12g}")


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and print its figures."""
    os.environ.setdefault("WORKBENCH_NATIVE", "1")  # native kernels on, as the command line has them
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", nargs="*", default=[], help="scenario files to benchmark instead of the test loops")
    ap.add_argument("--stop", type=float, default=None, help="override the simulated duration, s")
    ap.add_argument("--repeat", type=int, default=3, help="runs per case (the best is reported)")
    ap.add_argument("--no-libcosim", action="store_true")
    ap.add_argument("--no-robot", action="store_true", help="skip the full robot loop")
    ap.add_argument("--robot-only", action="store_true", help="only the full robot loop")
    ap.add_argument("--python-fmus", action="store_true",
                    help="the robot loop with the Python trajectory and controller FMUs (default: the native ones, as in "
                         "the study)")
    args = ap.parse_args(argv)

    from calibrate import calibration_line

    print(calibration_line())
    cases: list[tuple[str, Path]] = []
    with tempfile.TemporaryDirectory(prefix="wb_bench_") as tmp:
        tmp = Path(tmp)
        if args.scenario:
            cases = [(p, Path(p)) for p in args.scenario]
        elif args.robot_only:
            cases = []
        else:
            from cosim_testfmus import build_test_fmus

            f = build_test_fmus(tmp / "fmus")
            stop = args.stop or 10.0
            for impl in ("C", "Py"):
                for algo in ("jacobi", "gauss-seidel"):
                    name = f"{impl}-loop-{algo}"
                    cases.append((f"Dahlquist + gain, {impl} FMUs, {algo}, 1 kHz, {stop:g} s",
                                  _loop_scenario(tmp, f[f"{impl}Dahlquist"], f[f"{impl}Gain"], name, stop, algo)))
        robot_stop = args.stop or 2.0
        if not args.scenario:
            args.stop = None
            if not args.no_robot:
                cases += robot_cases(tmp, robot_stop, not args.python_fmus)
        for label, path in cases:
            wb = run_workbench(path, args.stop, args.repeat)
            lc = None
            if not args.no_libcosim and wb["scenario"].algorithm == "jacobi":
                lc = run_libcosim(wb["scenario"], args.repeat)
            elif not args.no_libcosim:
                lc = {"skipped": "libcosim runs a Jacobi-type scheme; compare the jacobi cases"}
            _print(label, wb, lc)
            if label.startswith("robot loop"):
                print(f"    tracking RMS error (eq. 16): {wb['rms_error_mm']:.4g} mm")
                ran = ", ".join(f"{k} {v}" for k, v in sorted(wb["implementations"].items()))
                if ran:
                    print(f"    FMUs that ran: {ran}; the master's step loop: {wb['loop']} (workbench/cosim/native_sweep.py)")
                else:
                    print(f"    the master's step loop: {wb['loop']} (workbench/cosim/native_sweep.py)")
        if not args.scenario and not args.no_robot:
            c = control_law_cost()
            print("\n== PD+ control law alone (in-process, no FMU), Prototype 3, one sample per call")
            print(f"  whole law {c['law']:.1f} us/step (FK, forces and friction in one native call when a C "
                  f"compiler is there); the parts called one by one: forward kinematics (warm start) "
                  f"{c['fk']:.1f} us, model forces at given angles (regressor + friction) {c['regressor']:.1f} us")
    return 0


if __name__ == "__main__":
    sys.exit(main())
