"""Benchmark of the plant: microseconds per 1 ms step and real-time factor, direct and through the FMU.

Run ``python bench/plant.py [--steps N]``. Each case drives the plant with a
PD loop along a sine around the home pose (the load of a real run: the
Newton iteration sees changing forces every step). "direct" is
:class:`workbench.plant.Plant`; "fmu" is the built plant FMU through fmpy's
low-level ``FMU2Slave`` (setReal + doStep + getReal of every output per step).
The friction rows compare the built-in C++ connector with the Python user
function fallback; one row shows the cost of a new Newton Jacobian every
step (Exudyn's behaviour per ``SolveSteps`` call) against the plant's
default of keeping it. Each row shows wall time and this process's CPU time
per step (CPU time is less disturbed by other load on the shared 2-core
machine); the 1-minute load average is printed first. Figures only;
nothing here is asserted.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

import numpy as np

__all__ = ["bench_direct", "bench_fmu", "main"]

H = 1e-3
OUT = ["q1", "q2", "q3", "dq1", "dq2", "dq3", "x", "y", "z", "roll", "pitch", "yaw", "f1", "f2", "f3"]


def _tau(t, q, dq, home):
    qd = home + 0.03 * np.sin(2 * np.pi * 1.0 * t + np.array([0.0, 2.1, 4.2]))
    return 2.5e5 * (qd - q) - 2.5e4 * dq + 130.0


def bench_direct(prototype, steps: int, python_friction: bool = False, jacobian_max_age: int | None = None
                 ) -> tuple[float, float]:
    """Seconds of wall and CPU time per step of the Plant used directly.

    ``jacobian_max_age=1`` gives a new Newton Jacobian every step (what
    Exudyn's ``SolveSteps`` does per communication step); None: the plant's default.
    """
    from workbench.plant import Plant, PlantOptions

    extra = {} if jacobian_max_age is None else {"jacobian_max_age": jacobian_max_age}
    plant = Plant(prototype, PlantOptions(internal_step=H, python_friction=python_friction, **extra))
    out = plant.reset()
    home = prototype.geometry.home
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(steps):
        out = plant.step(_tau(out.t, out.q, out.dq, home), H)
    return (time.perf_counter() - t0) / steps, (time.process_time() - c0) / steps


def bench_fmu(fmu_path, prototype: str, home: float, steps: int) -> tuple[float, float]:
    """Seconds of wall and CPU time per step through fmpy's FMU2Slave."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(fmu_path))
    unzip = extract(str(fmu_path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="plant")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.setString([vr["prototype"]], [prototype])
    fmu.setReal([vr["internal_step"]], [H])
    fmu.exitInitializationMode()
    tau_vr = [vr["tau1"], vr["tau2"], vr["tau3"]]
    out_vr = [vr[n] for n in OUT]
    y = fmu.getReal(out_vr)
    t = 0.0
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(steps):
        tau = _tau(t, np.array(y[0:3]), np.array(y[3:6]), home)
        fmu.setReal(tau_vr, list(tau))
        fmu.doStep(currentCommunicationPoint=t, communicationStepSize=H)
        t += H
        y = fmu.getReal(out_vr)
    wall, cpu = (time.perf_counter() - t0) / steps, (time.process_time() - c0) / steps
    fmu.terminate()
    fmu.freeInstance()
    return wall, cpu


def _row(label: str, seconds: tuple[float, float]) -> None:
    wall, cpu = seconds
    print(f"{label:<48s} wall {wall * 1e6:7.1f} us/step {H / wall:6.2f} x real time | "
          f"cpu {cpu * 1e6:7.1f} us/step {H / cpu:6.2f} x")


def main(argv=None) -> None:
    """Print the benchmark table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000, help="steps per case (default 2000)")
    args = parser.parse_args(argv)

    from workbench.fmu.build import build_fmu
    from workbench.robot import load_prototype

    print(f"1 ms communication step = 1 ms internal step, {args.steps} steps per case, "
          f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    _row("prototype 1 without friction, direct", bench_direct(load_prototype(1).without_friction(), args.steps))
    for n in (1, 2, 3):
        _row(f"prototype {n}, direct (C++ friction connector)", bench_direct(load_prototype(n), args.steps))
    _row("prototype 3, direct, new Jacobian every step", bench_direct(load_prototype(3), args.steps, jacobian_max_age=1))
    _row("prototype 3, direct (Python friction function)", bench_direct(load_prototype(3), args.steps, True))
    with tempfile.TemporaryDirectory() as tmp:
        path = build_fmu("plant", out_dir=tmp, force=True)
        for n in (1, 2, 3):
            home = load_prototype(n).geometry.home
            _row(f"prototype {n}, FMU (fmpy FMU2Slave)", bench_fmu(path, str(n), home, args.steps))


if __name__ == "__main__":
    main()
