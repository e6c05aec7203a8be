"""Benchmark of the identification: time of the data simulation and of the full identification of one prototype.

Usage: ``python bench/identification.py [--prototype N] [--data DIR] [--workers 2]``. The
target of the whole (simulation in 2 processes, fit and reduction) is 5 s on a quiet host. With
``--data`` pointing at a folder of runs already simulated
(``workbench identify ... -o X`` leaves them in ``X/data``) only the
identification is timed; otherwise the seven runs are simulated first into a
temporary folder, by default through the co-simulation engine with PD+
(``--engine direct`` drives the plant from Python, ``--controller pd`` uses
the cheaper PD loop; ``--prototype rig --engine rig``: the rig's loop and
measurement chain). With 2 or more workers the runs go to a pool while this
process prepares the identification and computes each record's equations as it
arrives (:func:`workbench.experiments.job.simulate_and_identify`, what
``workbench identify`` runs). The machine is shared: the reference workloads of
``bench/calibrate.py`` are printed before and after, and the CPU times beside
the wall times (the workers, this process, each stage), and when each record came in.
"""

from __future__ import annotations

import os
import argparse
import resource
import sys
import time
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from calibrate import calibration_line  # noqa: E402

# light at the top (the spawned simulation workers import this module again): the rest in main()
from workbench.experiments.runs import CONTROLLERS, ENGINES, FMUS, RIG_FMUS

__all__ = ["main"]


def main() -> None:
    """Print the simulation and identification times."""
    from workbench.experiments.data import load_data, simulate_data
    from workbench.experiments.job import simulate_and_identify
    from workbench.experiments.pipeline import IdentificationOptions, identify_records
    from workbench.robot.prototype import load_prototype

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
    stages: dict[str, list[float]] = {}
    last = [time.perf_counter(), time.process_time(), "start"]

    def mark(msg):
        now, cnow = time.perf_counter(), time.process_time()
        key = last[2].split(":")[0]
        wall_cpu = stages.setdefault(key, [0.0, 0.0])
        wall_cpu[0] += now - last[0]
        wall_cpu[1] += cnow - last[1]
        last[:] = [now, cnow, msg]

    arrived: dict[str, float] = {}
    if args.data:
        t0 = time.perf_counter()
        records = load_data(proto, opts, args.data)
        print(f"loading the data: {time.perf_counter() - t0:.2f} s")
        t0, c0 = time.perf_counter(), time.process_time()
        last[:2] = [t0, c0]
        res = identify_records(proto, records, opts, progress=mark)
        mark("end")
        total, total_cpu = time.perf_counter() - t0, time.process_time() - c0
        print(f"identification of {proto.name} (data loaded): {total:.2f} s ({total_cpu:.2f} s CPU)")
    else:
        t0, c0 = time.perf_counter(), time.process_time()

        def arrive(name: str, fraction: float) -> None:
            if fraction >= 1.0:
                arrived[name] = time.perf_counter() - t0

        import workbench.experiments.job as job

        split = {"preparation": 0.0, "records' equations": 0.0, "fit beside the held-out run": 0.0}

        def timed(fn, key):  # this process's CPU time in each part (the thread's own, not the workers')
            def call(*a, **k):
                c = time.thread_time()
                try:
                    return fn(*a, **k)
                finally:
                    split[key] += time.thread_time() - c
            return call

        job.prepare_identification = timed(job.prepare_identification, "preparation")
        job.record_equations = timed(job.record_equations, "records' equations")
        job.fit_equations = timed(job.fit_equations, "fit beside the held-out run")
        if args.workers > 1:  # as `workbench identify` does it
            run = simulate_and_identify(proto, opts, None, args.workers, on_simulation=arrive, on_step=mark)
            records, res, sim = run.records, run.identification, run.simulation_time_s
            total = run.identification_time_s
        else:
            records = simulate_data(proto, opts, None, progress=arrive, workers=1)
            sim = time.perf_counter() - t0
            last[:2] = [time.perf_counter(), time.process_time()]
            res = identify_records(proto, records, opts, progress=mark)
            total = time.perf_counter() - t0 - sim
        mark("end")
        main_cpu = time.process_time() - c0
        kids = resource.getrusage(resource.RUSAGE_CHILDREN)
        steps = sum(r.t.shape[0] for r in records.values())
        how = {"cosim": f"engine, {args.controller}", "rig": f"the rig's loop and measurement chain, {args.controller}",
               "direct": "direct Plant, PD + feed-forward"}[args.engine]
        print(f"data simulation ({how}; {len(records)} runs, {steps} steps, {args.workers} processes): {sim:.2f} s "
              f"({1e6 * sim / steps:.0f} us/step, real-time factor {steps * opts.experiment.step / sim:.2f}), "
              "each record's equations computed as it arrived")
        print("  records in at " + ", ".join(f"{n} {t:.2f}" for n, t in arrived.items()) + " s")
        if args.workers > 1:
            print(f"  CPU time: the workers {kids.ru_utime + kids.ru_stime:.2f} s (start-up and runs; "
                  f"{1e6 * (kids.ru_utime + kids.ru_stime) / steps:.0f} us/step), this process {main_cpu:.2f} s ("
                  + ", ".join(f"{k} {v:.2f} s" for k, v in split.items()) + ", the rest and the pool's traffic)")
        print(f"identification of {proto.name} after the last record: {total:.2f} s")
        print(f"simulation, fit and reduction: {sim + total:.2f} s (target: at most 5 s on a quiet host)")
    for k, (v, c) in stages.items():
        if k != "start":
            print(f"  {k:<26s} {v:6.2f} s ({c:5.2f} s CPU)")
    print(f"Model 1: {res.complete.size} parameters, held-out error {100 * res.validation_error[0]:.3f} %; "
          f"Model 2: {res.reduced.size if res.reduced is not None else 0} parameters, "
          f"{100 * res.validation_error[res.reduction.reduced_index or 0]:.3f} %")
    print(calibration_line())


if __name__ == "__main__":
    main()
