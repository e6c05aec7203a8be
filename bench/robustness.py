"""Benchmark of ``workbench robustness``: 50 draws of one model on one 10 s trajectory with 2 local workers.

Prints figures; asserts nothing. Run: ``python bench/robustness.py [--model FILE] [--draws 50] [--workers 2]``.
Without ``--model`` the committed Prototype 2 Model 1
(``models/identified/prototype2/complete.toml``, which carries its
identification's covariance) is drawn from. The study's scenario
(``scenarios/paper/base.toml``: test trajectory 1, 10 s at 1 ms) runs each
draw, without the sensitivity steps, into a fresh folder (nothing reused,
the report written); the workbench's Python FMUs are built before the clock
starts, the native controller is not (``--cold``: its cache emptied first,
so its one compile is timed too). The target is 2 minutes on a quiet host.

Besides the wall time it prints where it went: the stages (draws and their
consistency check, the batch's preparation and runs, the report) and the CPU
seconds of this process and of the workers and their run children, whose
sum over the 2 cores is what a quiet host would take at least. The reference
workloads of ``bench/calibrate.py`` are printed before and after: the
machine is shared, and its speed changes over minutes.
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))


def main(argv: list[str] | None = None) -> int:
    os.environ.setdefault("WORKBENCH_NATIVE", "1")  # native kernels on, as the command line has them
    from calibrate import calibration_line

    from workbench.batch.execute import BatchOptions
    from workbench.fmu.builder import build_fmu
    from workbench.study.robustness_study import RobustnessOptions, run_robustness

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default=str(Path(__file__).resolve().parents[1] / "models" / "identified" / "prototype2"
                                           / "complete.toml"),
                    help="a model file with a covariance (default: the committed Prototype 2 Model 1)")
    ap.add_argument("--cold", action="store_true", help="empty the native controller cache first")
    ap.add_argument("--draws", type=int, default=50)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("-o", "--output", default=None, help="keep the study here (default: a temporary folder)")
    args = ap.parse_args(argv)
    print(calibration_line())
    root = Path(args.output) if args.output else Path(tempfile.mkdtemp(prefix="wb_bench_robustness_"))
    model = args.model
    for name in ("controller", "plant", "trajectory", "sensor"):
        build_fmu(name)
    if args.cold:
        from workbench.fmu.native_signals import native_cache_dir

        for f in native_cache_dir().glob("controller-*.fmu"):
            f.unlink()
    out = root / "robustness"
    shutil.rmtree(out, ignore_errors=True)
    stages: list[tuple[float, str]] = []
    cpu0, kids0 = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    res = run_robustness(model, out, RobustnessOptions(draws=args.draws, sensitivity=False, run=BatchOptions(
        workers=args.workers, force=True, progress="off")),
        progress=lambda msg: stages.append((time.perf_counter() - t0, msg)))
    wall = time.perf_counter() - t0
    cpu1, kids1 = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    runs = [o for o in res.batch.outcomes if o.wall_time_s]
    per_run = sum(o.wall_time_s for o in runs) / len(runs) if runs else float("nan")
    rtf = [o.real_time_factor for o in runs if o.real_time_factor]
    q = res.quantiles()
    print(f"  {args.draws} draws of {res.model.name} ({res.model.size} parameters) + nominal + true, "
          f"{res.batch.matrix.name} on a 10 s trajectory, {args.workers} workers: {wall:.1f} s wall "
          f"(target <= 120 s on a quiet host); {len(runs)} runs, {per_run:.2f} s each on average "
          f"(real-time factor {(sum(rtf) / len(rtf)) if rtf else float('nan'):.3f}); {res.n_failed} failed; "
          f"RMS median {q['median']:.4g} mm")
    for t, msg in stages:
        print(f"  {t:7.1f} s  {msg}")
    own = cpu1.ru_utime + cpu1.ru_stime - cpu0.ru_utime - cpu0.ru_stime
    kids = kids1.ru_utime + kids1.ru_stime - kids0.ru_utime - kids0.ru_stime
    loop = sum(o.wall_time_s for o in runs)
    print(f"  CPU: this process {own:.1f} s, workers and their run children {kids:.1f} s "
          f"({kids / max(len(runs), 1):.2f} s per run, against a co-simulation loop's wall time of "
          f"{per_run:.2f} s: the runs had {kids / max(len(runs), 1) / per_run:.2f} of a core each); "
          f"({own:.1f} + {kids:.1f}) / {args.workers} cores = "
          f"{(own + kids) / args.workers:.1f} s at full use of the cores; loops alone {loop / args.workers:.1f} s")
    print(calibration_line())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
