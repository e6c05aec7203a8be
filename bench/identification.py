"""Benchmark of the identification: time of the data simulation and of the full identification of one prototype.

Usage: ``python bench/identification.py [--prototype N] [--data DIR] [--workers 2]``. The
target of the whole (simulation in 2 processes, fit and reduction) is 10 s. With
``--data`` pointing at a folder of runs already simulated
(``workbench identify ... -o X`` leaves them in ``X/data``) only the
identification is timed; otherwise the seven runs are simulated first into a
temporary folder, by default through the co-simulation engine with PD+
(``--engine direct`` drives the plant from Python, ``--controller pd`` uses
the cheaper PD loop; ``--prototype rig --engine rig``: the rig's loop and
measurement chain). The machine is shared: the reference workloads of
``bench/calibrate.py`` are printed before and after.
"""

from __future__ import annotations

import os
import argparse
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from calibrate import calibration_line  # noqa: E402

from workbench.experiments.runs import CONTROLLERS, ENGINES, FMUS, RIG_FMUS
from workbench.experiments.data import load_data, simulate_data
from workbench.experiments.pipeline import IdentificationOptions, identify_records
from workbench.robot.prototype import load_prototype

__all__ = ["main"]


def main() -> None:
    """Print the simulation and identification times."""
    os.environ.setdefault("WORKBENCH_NATIVE", "1")  # native kernels on, as the command line has them
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--prototype", default="1")
    ap.add_argument("--data", default=None, help="folder of simulated runs (skips the simulation)")
    ap.add_argument("--engine", choices=ENGINES, default="cosim")
    ap.add_argument("--controller", choices=CONTROLLERS, default="pdplus", help="engine mode: PD+ (true model) or PD")
    ap.add_argument("--workers", type=int, default=2, help="processes for the simulated runs")
    args = ap.parse_args()
    print(calibration_line())
    from workbench.fmu.builder import build_fmu

    for name in (RIG_FMUS if args.engine == "rig" else FMUS):
        build_fmu(name)  # outside the timing
    proto = load_prototype(args.prototype)
    opts = IdentificationOptions()
    opts = replace(opts, experiment=replace(opts.experiment, engine=args.engine, controller=args.controller))
    with tempfile.TemporaryDirectory() as tmp:
        if args.data:
            t0 = time.perf_counter()
            records = load_data(proto, opts, args.data)
            print(f"loading the data: {time.perf_counter() - t0:.2f} s")
        else:
            t0 = time.perf_counter()
            records = simulate_data(proto, opts, tmp, workers=args.workers)
            sim = time.perf_counter() - t0
            steps = sum(r.t.shape[0] for r in records.values())
            how = {"cosim": f"engine, {args.controller}", "rig": f"the rig's loop and measurement chain, {args.controller}",
                   "direct": "direct Plant, PD + feed-forward"}[args.engine]
            print(f"data simulation ({how}; {len(records)} runs, {steps} steps, {args.workers} processes): {sim:.1f} s "
                  f"({1e6 * sim / steps:.0f} us/step, real-time factor {steps * opts.experiment.step / sim:.2f})")
        stages = {}
        last = [time.perf_counter(), "start"]

        def mark(msg):
            now = time.perf_counter()
            key = last[1].split(":")[0]
            stages[key] = stages.get(key, 0.0) + now - last[0]
            last[:] = [now, msg]

        t0 = time.perf_counter()
        res = identify_records(proto, records, opts, progress=mark)
        mark("end")
        total = time.perf_counter() - t0
    print(f"identification of {proto.name} (data simulated): {total:.1f} s")
    if not args.data:
        print(f"simulation, fit and reduction: {sim + total:.1f} s (target: at most 10 s)")
    for k, v in stages.items():
        if k != "start":
            print(f"  {k:<16s} {v:6.2f} s")
    print(f"Model 1: {res.complete.size} parameters, held-out error {100 * res.validation_error[0]:.3f} %; "
          f"Model 2: {res.reduced.size} parameters, {100 * res.validation_error[res.reduction.reduced_index]:.3f} %")
    print(calibration_line())


if __name__ == "__main__":
    main()
