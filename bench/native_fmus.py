"""Benchmark of the workbench's signal and controller FMUs, Python against native: microseconds per step.

Prints, for the trajectory FMU (test trajectory 1), the sensor FMU (the
study's noise and encoder settings) and the controller FMU (PD+ with
Prototype 3's Model 1, ``models/identified/prototype3/complete.toml``), the
wall time of one communication step as the workbench's master makes it (set
the inputs, ``doStep``, get the outputs, through the master's raw ctypes calls,
:mod:`workbench.fmi.raw`), for the Python FMU
and for its native form (:mod:`workbench.cosim.implementation`), best of a
few repeats, with the reference workload beside it. Asserts nothing.

Usage::

    python bench/native_fmus.py [--steps N] [--repeat R]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

__all__ = ["step_cost", "main"]


def step_cost(path: Path, parameters: dict, inputs: list[str], outputs: list[str], steps: int, repeat: int) -> float:
    """Best microseconds per set + doStep + get of one FMU over ``steps`` steps."""
    import numpy as np
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    from workbench.fmi.raw import RawCalls2

    md = read_model_description(str(path))
    vr = {v.name: v for v in md.modelVariables}
    folder = extract(str(path))
    best = float("inf")
    for _ in range(repeat):
        s = FMU2Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName="bench")
        s.instantiate()
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        for name, value in parameters.items():
            v = vr[name]
            if v.type == "String":
                s.setString([v.valueReference], [value])
            elif v.type == "Boolean":
                s.setBoolean([v.valueReference], [bool(value)])
            elif v.type == "Integer":
                s.setInteger([v.valueReference], [int(value)])
            else:
                s.setReal([v.valueReference], [float(value)])
        ins = [vr[n].valueReference for n in inputs]
        outs = [vr[n].valueReference for n in outputs]
        values = [float(vr[n].start or 0.0) for n in inputs]
        if ins:
            s.setReal(ins, values)
        s.exitInitializationMode()
        raw = RawCalls2(s)
        write = raw.real_writer(ins, np.array(values, dtype=float)) if ins else None
        read = raw.real_reader(outs, np.zeros(len(outs)))
        step = raw.stepper()
        t, h = 0.0, 1e-3
        t0 = time.perf_counter()
        for _ in range(steps):
            if write is not None:
                write()
            step(t, h, 1)
            read()
            t += h
        best = min(best, (time.perf_counter() - t0) / steps * 1e6)
        s.terminate()
        s.freeInstance()
    return best


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and print its figures."""
    os.environ.setdefault("WORKBENCH_NATIVE", "1")  # the Python controller's native kernels, as the CLI has them
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from calibrate import calibration_line

    from workbench.cosim.implementation import apply_implementations
    from workbench.cosim.scenario_file import load_scenario
    from workbench.fmu.builder import build_fmu

    print(calibration_line())
    with tempfile.TemporaryDirectory(prefix="wb_bench_native_") as tmp:
        tmp = Path(tmp)
        scenario = tmp / "s.toml"
        model = ROOT / "models" / "identified" / "prototype3" / "complete.toml"
        scenario.write_text(f'extends = "{ROOT / "scenarios" / "paper" / "base.toml"}"\n'
                            f'[fmus.ctrl.parameters]\nprototype = "3"\nmodel = "{model}"\n')
        sc = load_scenario(scenario)
        native = apply_implementations(sc)
        j = (1, 2, 3)
        cases = {
            "traj": ([], [f"{p}{i}" for p in ("qd", "dqd", "ddqd") for i in j]),
            "sens": ([f"u{k}" for k in range(1, 7)], [f"y{k}" for k in range(1, 7)]),
            "ctrl": ([f"{p}{i}" for p in ("q", "dq", "qd", "dqd", "ddqd") for i in j], [f"tau{i}" for i in j]),
        }
        print(f"us per step (set inputs + doStep + get outputs, the master's raw FMI 2 calls), best of {args.repeat} x {args.steps} steps")
        for name, (ins, outs) in cases.items():
            py = sc.fmu(name)
            nat = native.scenario.fmu(name)
            cost_py = step_cost(build_fmu(py.source, tmp), dict(py.parameters), ins, outs, args.steps, args.repeat)
            cost_c = step_cost(Path(nat.source), dict(nat.parameters), ins, outs, args.steps, args.repeat)
            print(f"  {name:5s} ({py.source:10s}) python {cost_py:8.2f}   native {cost_c:8.2f}   ratio {cost_py / cost_c:6.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
