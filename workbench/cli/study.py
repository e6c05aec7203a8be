"""The ``workbench study`` subcommand: the paper's study end to end, or its noise sweep.

``workbench study [-o DIR]`` identifies Model 1 and Model 2 of every
prototype once per seed (five by default), runs ``scenarios/paper/matrix.toml``
with them and writes ``DIR/index.html`` (the verdicts first) and
``DIR/summary.csv``. ``--sweep`` runs ``scenarios/paper/noise_sweep.toml``
instead (identification noise levels x prototypes x test trajectories x
seeds; default output ``runs/noise_sweep``); ``--rig`` runs the paper's
Section V on the rig, ``scenarios/rig/matrix.toml`` (Model 1 and Model 2
identified on the rig through its own measurement chain per seed, the test
trajectories, the references and the effect ablation; default output
``runs/rig``); ``--matrix FILE`` any study matrix. A second call reuses the identifications and runs whose inputs did
not change. Exit status: 0 when every run succeeded, 1 when some failed
(the report lists them), 2 for a bad matrix or a failed identification.
"""

from __future__ import annotations

import sys
from pathlib import Path

__all__ = ["add_subcommand", "study_main"]


def add_subcommand(subparsers) -> None:
    """Add ``study``."""
    from workbench.cli.batch import add_run_options

    s = subparsers.add_parser("study", help="run the paper's study end to end and write its report",
                              description="Identify Model 1 and Model 2 per prototype and seed, run Prototypes 1-3 x "
                                          "test trajectories 1-4 x {Model 1, Model 2, references} x seeds, and "
                                          "write a report that gives the verdict on the paper's claim first.")
    s.add_argument("-o", "--output", default=None,
                   help="output folder (default: runs/paper, runs/noise_sweep with --sweep, runs/rig with --rig)")
    s.add_argument("--matrix", default=None, help="a study matrix file (default: scenarios/paper/matrix.toml)")
    s.add_argument("--sweep", action="store_true",
                   help="run the identification noise sweep (scenarios/paper/noise_sweep.toml)")
    s.add_argument("--rig", action="store_true",
                   help="run the paper's Section V on the rig prototype, with the effect ablation "
                        "(scenarios/rig/matrix.toml; default output runs/rig)")
    add_run_options(s)
    s.set_defaults(func=study_main)


def study_main(args) -> int:
    """``workbench study``."""
    from rich.console import Console

    from workbench.cli.batch import parse_only
    from workbench.errors import ScenarioError
    from workbench.study.run import StudyOptions, default_matrix, noise_sweep_matrix, rig_matrix, run_study

    rig = args.rig
    if sum(map(bool, (args.sweep, args.matrix, rig))) > 1:
        raise ScenarioError("--sweep, --rig and --matrix: give one of them")
    matrix = (Path(args.matrix) if args.matrix else noise_sweep_matrix() if args.sweep else rig_matrix() if rig
              else default_matrix())
    out = Path(args.output) if args.output else Path("runs/noise_sweep" if args.sweep else "runs/rig" if rig
                                                     else "runs/paper")
    console = Console(stderr=True)
    opts = StudyOptions(matrix=matrix, output=out, workers=args.workers, scheduler=args.scheduler,
                        fmu_dir=Path(args.fmu_dir) if args.fmu_dir else None, force=args.force,
                        progress=args.progress, only=parse_only(args.only), report_only=args.report_only,
                        timeout=args.timeout, isolate=not args.in_process)
    res = run_study(opts, progress=lambda msg: console.print(f"[dim]{msg}[/dim]"))
    b = res.batch
    n = len(b.outcomes)
    print(f"{b.matrix.name}: {n - b.n_failed} of {n} runs ok, {b.n_failed} failed, {b.n_skipped} reused; "
          f"identification {res.identification_time_s:.1f} s, total {res.wall_time_s:.1f} s")
    for line in _verdict_lines(res.index.parent / "verdict.csv"):
        print(line)
    for o in b.outcomes:
        if o.status not in ("ok", "terminated"):
            print(f"  failed: {o.run_id}: {o.error}", file=sys.stderr)
    print(f"report: {res.index}")
    print(f"summary: {res.index.parent / 'summary.csv'}")
    return 1 if b.n_failed else 0


def _verdict_lines(path: Path) -> list[str]:
    import csv

    try:
        with open(path) as fh:
            rows = list(csv.DictReader(fh))
    except OSError:
        return []
    names = {"reduced vs complete": "Model 2 vs Model 1", "consistent vs complete": "Model 3 (ours) vs Model 1",
             "consistent vs reduced": "Model 3 vs Model 2"}
    out = []
    for r in rows:
        what = names.get(r.get("comparison", "reduced vs complete"), r.get("comparison", ""))
        if r.get("mean_percent") in ("", "-", None):
            out.append(f"prototype {r['prototype']}: {what}: no seeds to compare")
            continue
        ci = (f" [{float(r['ci95_low']):+.2f}, {float(r['ci95_high']):+.2f}]" if r.get("ci95_low") not in ("", "-", None)
              else "")
        paper = (f", paper {float(r['paper_percent']):+.1f} %" + (f": {r['size']}" if r.get("size") else "")
                 if r.get("paper_percent") not in ("", "-", None) else "")
        out.append(f"prototype {r['prototype']}: {what} {float(r['mean_percent']):+.2f} %{ci} over {r['n_seeds']} "
                   f"seeds: {r['verdict']}{paper}")
    return out
