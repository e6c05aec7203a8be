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
    s.add_argument("--robustness-draws", type=int, default=0, metavar="N",
                   help="draws per model of the robustness section (Models 1-3 of the first seed; "
                        "default 0: no section, 50 is the robustness command's default)")
    add_run_options(s)
    s.set_defaults(func=study_main)


class _Heartbeat:
    """The study's phase lines, and in the identification phase a line at least every 30 s.

    The matrix phase has its own lines (the batch's progress); ``--progress off`` prints none.
    """

    def __init__(self, console, quiet: bool, every: float = 30.0):
        import threading
        import time

        self._console, self._quiet, self._every = console, quiet, every
        self._t0 = self._last_t = time.perf_counter()
        self._last, self._beating = "", False
        self._done, self._total = 0, 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="study-heartbeat", daemon=True)
        if not quiet:
            self._thread.start()

    def say(self, msg: str) -> None:
        import time

        if msg.startswith("phase 1"):
            self._beating = True
        elif msg.startswith("phase "):
            self._beating = False
        if msg.startswith("identifying ") and msg.split()[1].isdigit():
            self._total = int(msg.split()[1])
        elif msg.startswith("identified "):
            self._done += 1
        self._last, self._last_t = msg, time.perf_counter()
        if not self._quiet:
            self._console.print(f"[dim]{msg}[/dim]")

    def _run(self) -> None:
        import time

        while not self._stop.wait(1.0):
            now = time.perf_counter()
            if self._beating and now - self._last_t >= self._every:
                s = int(now - self._t0)
                count = f"{self._done}/{self._total} model pairs identified, " if self._total else ""
                self._console.print(f"[dim]study: {count}elapsed {s // 60}m{s % 60:02d}s; "
                                    f"still: {self._last}[/dim]")
                self._last_t = now

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)


def study_main(args) -> int:
    """``workbench study``."""
    from rich.console import Console

    from workbench.cli.batch import parse_only
    from workbench.errors import ScenarioError
    from workbench.study.study_run import StudyOptions, default_matrix, noise_sweep_matrix, rig_matrix, run_study

    rig = args.rig
    if sum(map(bool, (args.sweep, args.matrix, rig))) > 1:
        raise ScenarioError("--sweep, --rig and --matrix: give one of them")
    from workbench.robot.prototype import data_path

    matrix = (data_path(args.matrix) if args.matrix else noise_sweep_matrix() if args.sweep else rig_matrix() if rig
              else default_matrix())
    out = Path(args.output) if args.output else Path("runs/noise_sweep" if args.sweep else "runs/rig" if rig
                                                     else "runs/paper")
    console = Console(stderr=True, soft_wrap=True)  # a log line is one line, off a terminal too
    opts = StudyOptions(matrix=matrix, output=out, workers=args.workers, scheduler=args.scheduler,
                        fmu_dir=Path(args.fmu_dir) if args.fmu_dir else None, force=args.force,
                        progress=args.progress, only=parse_only(args.only), report_only=args.report_only,
                        timeout=args.timeout, isolate=not args.in_process,
                        robustness_draws=max(0, args.robustness_draws))
    beat = _Heartbeat(console, quiet=args.progress == "off")
    try:
        res = run_study(opts, progress=beat.say)
    finally:
        beat.close()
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
