"""Benchmark of a batch: wall time of the paper's matrix (one seed) with 1 and 2 local workers.

Prints figures; asserts nothing. Run: ``python bench/batch.py [--workers 1 2] [--seed 0] [-o DIR]``.
Each worker count runs into a fresh folder (nothing reused) and ``--force``
is implied; the FMUs are built before the clock starts. The machine's 2
cores are shared with other work, so the figures are noisy.
"""

from __future__ import annotations

import os
import argparse
import shutil
import tempfile
import time
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    os.environ.setdefault("WORKBENCH_NATIVE", "1")  # native kernels on, as the command line has them
    from workbench.batch.command import paper_matrix
    from workbench.batch.execute import BatchOptions, prepare_batch, run_batch
    from workbench.batch.report import write_report

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--seed", default="0")
    ap.add_argument("--only", action="append", default=[], metavar="AXIS=V1,V2", help="further selection")
    ap.add_argument("-o", "--output", default=None, help="keep the batches here (default: a temporary folder)")
    args = ap.parse_args(argv)
    only = {"seed": [args.seed]}
    for item in args.only:
        k, _, v = item.partition("=")
        only[k] = v.split(",")
    root = Path(args.output) if args.output else Path(tempfile.mkdtemp(prefix="wb_bench_batch_"))
    prepare_batch(paper_matrix(), root / "prepare", only=only)  # builds the FMUs outside the timing
    print(f"paper matrix {paper_matrix()} with {only}")
    for n in args.workers:
        out = root / f"workers{n}"
        shutil.rmtree(out, ignore_errors=True)
        t0 = time.perf_counter()
        res = run_batch(paper_matrix(), out, BatchOptions(workers=n, force=True, progress="auto"), only=only)
        wall = time.perf_counter() - t0
        runs = [o for o in res.outcomes if o.wall_time_s]
        sim = sum(o.wall_time_s for o in runs)
        rtf = [o.real_time_factor for o in runs if o.real_time_factor]
        print(f"  {n} worker(s): {len(res.outcomes)} runs ({res.n_failed} failed) in {wall:7.1f} s wall; "
              f"sum of run wall times {sim:7.1f} s; mean real-time factor per run "
              f"{(sum(rtf) / len(rtf)) if rtf else float('nan'):.3f}")
        t1 = time.perf_counter()
        index = write_report(res)
        print(f"    report {index} in {time.perf_counter() - t1:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
