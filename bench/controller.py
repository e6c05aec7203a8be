"""Benchmark of the exported controller: microseconds per controller step, true / complete / reduced model.

Rows: the portable law in-process (Python, :class:`workbench.fmu.controller_core.ControllerCore`),
and the exported pythonfmu FMU stepped through fmpy (set inputs + doStep + get tau).
The native C FMU row comes when the C code generator's export exists. Asserts nothing;
timings on a shared 2-core machine are noisy (best of several repeats is shown).

Usage::

    python bench/controller.py [--steps 300] [--repeat 3]

Complete and reduced models are read from models/identified/prototype2/ when present;
otherwise those rows are skipped.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

__all__ = ["main"]


def _inputs(n: int) -> np.ndarray:
    from workbench.robot import load_prototype

    home = load_prototype(2).geometry.home
    t = np.arange(n) * 1e-3
    qd = home + 0.02 * np.sin(np.array([3.0, 4.0, 5.0]) * t[:, None])
    return np.hstack([qd, 0.05 + 0 * qd, 0.1 + 0 * qd, qd + 1e-4, 0.05 + 0 * qd])


def _best(fn, repeat: int) -> float:
    best = np.inf
    for _ in range(repeat):
        best = min(best, fn())
    return best


def bench_python(model_file: Path, u: np.ndarray, repeat: int) -> float:
    from workbench.fmu.controller_core import ControllerCore
    from workbench.fmu.export import ControllerExport, controller_spec

    spec = controller_spec(ControllerExport("pdplus", model_file), "unused")
    v = {p["name"]: p["value"] for p in spec["parameters"]}
    core = ControllerCore("pdplus", v["lb"], v["lm"], v["lr"], v["gravity"], tuple(spec["column_index"]),
                          tuple(v[n] for n in spec["model_parameters"]), v["smoothing_velocity"],
                          (v["Kp1"],) * 3, (v["Kd1"],) * 3)
    rows = [tuple(map(list, r.reshape(5, 3))) for r in u]

    def run():
        core.reset()
        t0 = time.perf_counter()
        for qd, dqd, ddqd, q, dq in rows:
            core.step(q, dq, qd, dqd, ddqd)
        return (time.perf_counter() - t0) / len(rows) * 1e6

    return _best(run, repeat)


def bench_fmu(model_file: Path, u: np.ndarray, repeat: int, tmp: Path) -> float:
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    from workbench.fmu.export import ControllerExport, export_controller

    fmu = export_controller(ControllerExport("pdplus", model_file), tmp / f"{model_file.stem}.fmu")
    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    ins = [vr[f"{p}{i}"] for p in ("qd", "dqd", "ddqd", "q", "dq") for i in (1, 2, 3)]
    outs = [vr[f"tau{i}"] for i in (1, 2, 3)]
    s = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu)), modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName=model_file.stem)
    s.instantiate()
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    rows = [list(r) for r in u]
    state = {"t": 0.0}

    def run():
        t0 = time.perf_counter()
        t = state["t"]
        for r in rows:
            s.setReal(ins, r)
            s.doStep(t, 1e-3)
            s.getReal(outs)
            t += 1e-3
        state["t"] = t
        return (time.perf_counter() - t0) / len(rows) * 1e6

    try:
        return _best(run, repeat)
    finally:
        s.terminate()
        s.freeInstance()


def main(argv: list[str] | None = None) -> int:
    """Print microseconds per controller step for each model and implementation."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    from workbench.robot import load_prototype
    from workbench.robot.model import save_model, true_model

    u = _inputs(args.steps)
    with tempfile.TemporaryDirectory(prefix="wb_bench_ctrl_") as tmp:
        tmp = Path(tmp)
        models = {"true (all 79 columns)": save_model(true_model(load_prototype(2)), tmp / "true.toml")}
        for kind, label in (("complete", "complete (Model 1)"), ("reduced", "reduced (Model 2)")):
            f = ROOT / "models" / "identified" / "prototype2" / f"{kind}.toml"
            models[label] = f if f.is_file() else None
        print("PD+ controller step (FK warm start + model + PD), Prototype 2, us per step (best of "
              f"{args.repeat} x {args.steps} steps; shared machine, noisy)")
        print(f"  {'model':24s} {'Python in-process':>18s} {'pythonfmu via fmpy':>19s} {'native C FMU':>13s}")
        for label, f in models.items():
            if f is None:
                print(f"  {label:24s} {'(no model file yet)':>18s}")
                continue
            py = bench_python(f, u, args.repeat)
            fm = bench_fmu(f, u, args.repeat, tmp)
            print(f"  {label:24s} {py:18.1f} {fm:19.1f} {'(not yet)':>13s}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
