"""Benchmark of the paper's study: identification per seed and the runs, with 2 (or N) local workers.

Prints figures; asserts nothing. Run: ``python bench/batch.py [--workers 2] [--only seed=0,1] [--sweep] [-o DIR]``
(``--sweep``: the identification noise sweep, scenarios/paper/noise_sweep.toml, instead of the default study).
Each worker count runs the whole study into a fresh folder (nothing reused:
the identification runs are simulated, every seed identified and every run
executed); the FMUs are built before the clock starts. Each phase (the
identifications, the matrix, the report) is printed with its wall and CPU
time (this process, and its worker processes as they end). The reference
workloads of ``bench/calibrate.py`` are printed first: the machine is shared,
and its speed changes over minutes.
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


def _cpu() -> tuple[float, float]:
    """CPU seconds of this process and of its ended child processes."""
    import resource

    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime, kids.ru_utime + kids.ru_stime


def main(argv: list[str] | None = None) -> int:
    os.environ.setdefault("WORKBENCH_NATIVE", "1")  # native kernels on, as the command line has them
    from calibrate import calibration_line

    from workbench.cli.batch import parse_only
    from workbench.fmu.builder import build_fmu
    from workbench.study.study_run import StudyOptions, default_matrix, noise_sweep_matrix, run_study

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, nargs="+", default=[2])
    ap.add_argument("--only", action="append", default=[], metavar="AXIS=V1,V2", help="a selection of the matrix")
    ap.add_argument("--sweep", action="store_true", help="the noise sweep instead of the default study")
    ap.add_argument("-o", "--output", default=None, help="keep the studies here (default: a temporary folder)")
    args = ap.parse_args(argv)
    print(calibration_line())
    for name in ("controller", "plant", "trajectory", "sensor"):
        build_fmu(name)
    root = Path(args.output) if args.output else Path(tempfile.mkdtemp(prefix="wb_bench_study_"))
    only = parse_only(args.only)
    matrix = noise_sweep_matrix() if args.sweep else default_matrix()
    print(f"study matrix {matrix.parent.name}/{matrix.name} with {only or 'every run'}")
    for n in args.workers:
        out = root / f"workers{n}"
        shutil.rmtree(out, ignore_errors=True)
        t0 = time.perf_counter()
        marks = [(t0, _cpu(), "start")]

        def phase(msg: str) -> None:
            if msg.startswith("phase "):
                marks.append((time.perf_counter(), _cpu(), msg.split(":")[1].strip().split(" (")[0]))

        # the robustness section left out: bench/robustness.py times it
        res = run_study(StudyOptions(output=out, matrix=matrix, workers=n, force=True, progress="off", only=only,
                                     robustness_draws=0), progress=phase)
        wall = time.perf_counter() - t0
        marks.append((t0 + wall, _cpu(), "end"))
        for (w0, c0, name), (w1, c1, _) in zip(marks[1:], marks[2:]):
            print(f"    {name:<28s} {w1 - w0:7.1f} s wall, CPU {c1[0] - c0[0]:6.1f} s this process, "
                  f"{c1[1] - c0[1]:6.1f} s its workers (counted when they end)")
        runs = [o for o in res.batch.outcomes if o.wall_time_s]
        rtf = [o.real_time_factor for o in runs if o.real_time_factor]
        print(f"  {n} worker(s): {len(res.identifications)} identifications in {res.identification_time_s:.1f} s, "
              f"{len(res.batch.outcomes)} runs ({res.batch.n_failed} failed); whole study {wall:.1f} s wall; "
              f"mean real-time factor per run {(sum(rtf) / len(rtf)) if rtf else float('nan'):.3f}")
    print(calibration_line())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
