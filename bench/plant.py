"""Benchmark of the plant: microseconds per 1 ms step and real-time factor, direct and through the FMU.

Run ``python bench/plant.py [--steps N] [--chunks K]``. Each case drives the
plant with a PD loop along a sine around the home pose (the load of a real
run: the Newton iteration sees changing forces every step); the driving law
is a few float operations, so that the figures are the plant's.

Rows:

* "direct": :class:`workbench.plant.Plant` used from Python (``step``,
  which builds all outputs), per prototype; one row with a new Newton
  Jacobian every step (Exudyn's behaviour per ``SolveSteps`` call) against
  the plant's default of keeping it; one with the Python friction function
  instead of the built-in C++ connector.
* "FMU, engine calls": the built plant FMU through the FMI functions bound
  once, as the workbench's co-simulation master calls them
  (:meth:`workbench.fmi.raw.RawCalls.real_writer` / ``real_reader`` /
  ``stepper``: setReal of tau, doStep, getReal), reading q and dq (what a
  controller needs) or all 15 outputs.
* "FMU, fmpy FMU2Slave": the same through fmpy's ``FMU2Slave`` convenience
  methods (which build ctypes arrays on every call), all 15 outputs.
* "rig": the rig prototype (``models/prototypes/rig.toml``: elastic
  transmission, friction ripple, payload) used directly, with each of its
  two costly plant options alone, at the 1 ms internal step and at the
  finer steps that resolve its axial modes (257-387 Hz); and the rig plant
  FMU through engine calls reading the motor side (what the encoders read).
  ``--rig`` prints only the calibration line and these rows.

The machine is shared and timings are noisy: each case runs ``--chunks``
chunks of ``steps / chunks`` steps after a warm-up, and the row shows the
best chunk (the least disturbed, as :mod:`timeit` reports) and the median,
in CPU time of this process (less disturbed than wall time), and the
1-minute load average is printed first. Figures only; nothing is asserted.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import tempfile
import time

import numpy as np

__all__ = ["direct_stepper", "rig_stepper", "fmu_engine_stepper", "bench_direct", "bench_rig", "bench_fmu_engine",
           "bench_fmu_slave", "main"]

H = 1e-3
OUT = ["q1", "q2", "q3", "dq1", "dq2", "dq3", "x", "y", "z", "roll", "pitch", "yaw", "f1", "f2", "f3"]
_PHASE = (0.0, 2.1, 4.2)


def _tau(t: float, y, home: float) -> list[float]:
    """The driving PD law on Python floats: y holds q1..3, dq1..3 first."""
    out = []
    for i in range(3):
        qd = home + 0.03 * math.sin(2.0 * math.pi * t + _PHASE[i])
        out.append(2.5e5 * (qd - y[i]) - 2.5e4 * y[3 + i] + 130.0)
    return out


def _chunked(step_once, steps: int, chunks: int) -> tuple[float, float]:
    """Best and median CPU seconds per step over ``chunks`` chunks (after one warm-up chunk)."""
    per = max(1, steps // chunks)
    for _ in range(per // 4):
        step_once()
    times = []
    for _ in range(chunks):
        c0 = time.process_time()
        for _ in range(per):
            step_once()
        times.append((time.process_time() - c0) / per)
    return min(times), statistics.median(times)


def direct_stepper(prototype, python_friction: bool = False, jacobian_max_age: int | None = None):
    """One PD-driven 1 ms step of the Plant used directly, as a no-argument call."""
    from workbench.plant import Plant, PlantOptions

    extra = {} if jacobian_max_age is None else {"jacobian_max_age": jacobian_max_age}
    plant = Plant(prototype, PlantOptions(internal_step=H, python_friction=python_friction, **extra))
    plant.reset()
    home = prototype.geometry.home
    state = {"y": plant.slider_states()}

    def once():
        out = plant.step(_tau(plant.time, state["y"], home), H)
        state["y"] = (*out.q.tolist(), *out.dq.tolist())

    return once


def rig_stepper(internal_step: float = H, elasticity: bool = True, ripple: bool = True, payload: bool = True):
    """One PD-driven 1 ms step of the rig's plant (its plant-side effects as chosen), as a no-argument call."""
    from workbench.plant import Plant, PlantOptions
    from workbench.robot.rig import RigEffects, load_rig

    rig = load_rig()
    effects = RigEffects(elasticity=elasticity, ripple=ripple, payload=payload)
    options = PlantOptions(internal_step=internal_step, transmission=rig.transmission if elasticity else None,
                           ripple=rig.ripple if ripple else None)
    plant = Plant(rig.plant_prototype(effects), options)
    plant.reset()
    home = rig.nominal.geometry.home
    state = {"y": plant.motor_states()}

    def once():
        plant.advance(*_tau(plant.time, state["y"], home), H)
        state["y"] = plant.motor_states()

    return once


def bench_rig(steps: int, chunks: int, **kwargs) -> tuple[float, float]:
    """Best and median CPU seconds per 1 ms step of the rig's plant (see :func:`rig_stepper`)."""
    return _chunked(rig_stepper(**kwargs), steps, chunks)


def bench_direct(prototype, steps: int, chunks: int, python_friction: bool = False,
                 jacobian_max_age: int | None = None) -> tuple[float, float]:
    """Best and median CPU seconds per step of the Plant used directly.

    ``jacobian_max_age=1`` gives a new Newton Jacobian every step (what
    Exudyn's ``SolveSteps`` does per communication step); None: the plant's default.
    """
    return _chunked(direct_stepper(prototype, python_friction, jacobian_max_age), steps, chunks)


def _instance(fmu_path, prototype: str, internal_step: float = H):
    from workbench.fmi import open_instance, read_model

    model = read_model(fmu_path)
    inst = open_instance(model, "plant")
    inst.load()
    inst.instantiate()
    inst.setup_experiment(0.0)
    inst.enter_initialization_mode()
    inst.set_string([model.variable("prototype").value_reference], [prototype])
    inst.set_real([model.variable("internal_step").value_reference], [internal_step])
    inst.exit_initialization_mode()
    return model, inst


def fmu_engine_stepper(fmu_path, prototype: str, home: float, outputs=OUT[:6], internal_step: float = H):
    """One PD-driven step of the plant FMU through FMI calls bound once (the master's way).

    Returns ``(once, close)``: the step as a no-argument call, and what ends the instance.
    """
    model, inst = _instance(fmu_path, prototype, internal_step)
    tau = np.zeros(3)
    y = np.zeros(len(outputs))
    write = inst.fast_path().real_writer([model.variable(f"tau{i}").value_reference for i in (1, 2, 3)], tau)
    read = inst.fast_path().real_reader([model.variable(n).value_reference for n in outputs], y)
    step = inst.fast_path().stepper()
    read()
    clock = {"t": 0.0}

    def once():
        t = clock["t"]
        tau[:] = _tau(t, y, home)
        write()
        if step(t, H, 1) > 1:
            raise SystemExit("plant FMU step failed")
        clock["t"] = t + H
        read()

    def close():
        inst.terminate()
        inst.free()

    return once, close


def bench_fmu_engine(fmu_path, prototype: str, home: float, steps: int, chunks: int,
                     outputs=OUT[:6], internal_step: float = H) -> tuple[float, float]:
    """Best and median CPU seconds per step through FMI calls bound once (the master's way)."""
    once, close = fmu_engine_stepper(fmu_path, prototype, home, outputs, internal_step)
    try:
        return _chunked(once, steps, chunks)
    finally:
        close()


def bench_fmu_slave(fmu_path, prototype: str, home: float, steps: int, chunks: int) -> tuple[float, float]:
    """Best and median CPU seconds per step through fmpy's FMU2Slave convenience methods."""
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
    state = {"y": fmu.getReal(out_vr), "t": 0.0}

    def once():
        t = state["t"]
        fmu.setReal(tau_vr, _tau(t, state["y"], home))
        fmu.doStep(currentCommunicationPoint=t, communicationStepSize=H)
        state["t"] = t + H
        state["y"] = fmu.getReal(out_vr)

    try:
        return _chunked(once, steps, chunks)
    finally:
        fmu.terminate()
        fmu.freeInstance()


def _row(label: str, seconds: tuple[float, float]) -> None:
    best, median = seconds
    print(f"{label:<52s} {best * 1e6:7.1f} us/step {H / best:6.2f} x real time | median {median * 1e6:7.1f} us "
          f"{H / median:6.2f} x")


def main(argv=None) -> None:
    """Print the benchmark table."""
    os.environ.setdefault("WORKBENCH_NATIVE", "1")  # native kernels on, as the command line has them
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=3000, help="steps per case (default 3000)")
    parser.add_argument("--chunks", type=int, default=6, help="chunks per case (default 6)")
    parser.add_argument("--rig", action="store_true", help="only the rig's rows")
    args = parser.parse_args(argv)

    from workbench.fmu.builder import build_fmu
    from workbench.robot import load_prototype

    from calibrate import calibration_line

    n, k = args.steps, args.chunks
    print(calibration_line())
    print(f"1 ms communication step = 1 ms internal step, {n} steps per case in {k} chunks, CPU time; "
          f"best chunk and median; load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    if args.rig:
        _rig_rows(n, k)
        return
    _row("prototype 1 without friction, direct", bench_direct(load_prototype(1).without_friction(), n, k))
    for p in (1, 2, 3):
        _row(f"prototype {p}, direct (C++ friction connector)", bench_direct(load_prototype(p), n, k))
    _row("prototype 3, direct, new Jacobian every step", bench_direct(load_prototype(3), n, k, jacobian_max_age=1))
    _row("prototype 3, direct (Python friction function)", bench_direct(load_prototype(3), n // 3, k, True))
    with tempfile.TemporaryDirectory() as tmp:
        path = build_fmu("plant", out_dir=tmp, force=True)
        for p in (1, 2, 3):
            home = load_prototype(p).geometry.home
            _row(f"prototype {p}, FMU, engine calls, q and dq", bench_fmu_engine(path, str(p), home, n, k))
        home = load_prototype(3).geometry.home
        _row("prototype 3, FMU, engine calls, all 15 outputs", bench_fmu_engine(path, "3", home, n, k, OUT))
        _row("prototype 3, FMU, fmpy FMU2Slave, all 15 outputs", bench_fmu_slave(path, "3", home, n, k))
    _rig_rows(n, k)


def _rig_rows(n: int, k: int) -> None:
    from workbench.fmu.builder import build_fmu
    from workbench.robot.rig import load_rig

    _row("prototype 3, direct (for comparison)", bench_direct(load_rig().nominal, n, k))
    _row("rig: elastic + ripple + payload, direct", bench_rig(n, k))
    _row("rig: elastic + payload (no ripple), direct", bench_rig(n, k, ripple=False))
    _row("rig: rigid + ripple + payload, direct", bench_rig(n, k, elasticity=False))
    for h in (5e-4, 2.5e-4):
        _row(f"rig: all plant effects, internal step {h * 1e3:g} ms, direct", bench_rig(n // 2, k, internal_step=h))
    home = load_rig().nominal.geometry.home
    with tempfile.TemporaryDirectory() as tmp:
        path = build_fmu("rig_plant", out_dir=tmp, force=True)
        motor = ["qm1", "qm2", "qm3", "dqm1", "dqm2", "dqm3"]
        _row("rig: FMU, engine calls, qm and dqm", bench_fmu_engine(path, "rig", home, n, k, motor))
        _row("rig: FMU, engine calls, qm and dqm, internal 0.25 ms",
             bench_fmu_engine(path, "rig", home, n // 2, k, motor, internal_step=2.5e-4))


if __name__ == "__main__":
    main()
