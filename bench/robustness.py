"""Benchmark of ``workbench robustness``: 50 draws of one model on one 10 s trajectory with 2 local workers.

Prints figures; asserts nothing. Run: ``python bench/robustness.py [--model FILE] [--draws 50] [--workers 2]``.
Without ``--model`` Prototype 2 is identified first into a temporary folder
(the committed models carry no covariance); that is not timed. The study's
scenario (``scenarios/paper/base.toml``: test trajectory 1, 10 s at 1 ms)
runs each draw, without the sensitivity steps, into a fresh folder (nothing
reused); the FMUs are built before the clock starts. The target is 2 minutes
on a quiet host. The reference workloads of ``bench/calibrate.py`` are
printed before and after: the machine is shared, and its speed changes over
minutes.
"""

from __future__ import annotations

import argparse
import os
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
    ap.add_argument("--model", default=None, help="a model file with a covariance (default: identify Prototype 2)")
    ap.add_argument("--draws", type=int, default=50)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("-o", "--output", default=None, help="keep the study here (default: a temporary folder)")
    args = ap.parse_args(argv)
    print(calibration_line())
    root = Path(args.output) if args.output else Path(tempfile.mkdtemp(prefix="wb_bench_robustness_"))
    model = args.model
    if model is None:
        from workbench.experiments.job import IdentifyJob, identify_prototype

        identify_prototype(IdentifyJob(prototype="2", output=root / "identified", workers=args.workers))
        model = str(root / "identified" / "complete.toml")
    for name in ("controller", "plant", "trajectory", "sensor"):
        build_fmu(name)
    out = root / "robustness"
    shutil.rmtree(out, ignore_errors=True)
    t0 = time.perf_counter()
    res = run_robustness(model, out, RobustnessOptions(draws=args.draws, sensitivity=False, run=BatchOptions(
        workers=args.workers, force=True, progress="off")))
    wall = time.perf_counter() - t0
    runs = [o for o in res.batch.outcomes if o.wall_time_s]
    per_run = sum(o.wall_time_s for o in runs) / len(runs) if runs else float("nan")
    rtf = [o.real_time_factor for o in runs if o.real_time_factor]
    q = res.quantiles()
    print(f"  {args.draws} draws of {res.model.name} ({res.model.size} parameters) + nominal + true, "
          f"{res.batch.matrix.name} on a 10 s trajectory, {args.workers} workers: {wall:.1f} s wall "
          f"(target <= 120 s on a quiet host); {len(runs)} runs, {per_run:.2f} s each on average "
          f"(real-time factor {(sum(rtf) / len(rtf)) if rtf else float('nan'):.3f}); {res.n_failed} failed; "
          f"RMS median {q['median']:.4g} mm")
    print(calibration_line())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
