"""The ``workbench robustness`` subcommand: an identified model's uncertainty carried into the PD+ loop.

``workbench robustness MODEL [-o DIR] [--draws N] [--seed S] [--threshold MM]``
draws ``N`` parameter sets (default 50) from the model file's estimate and
covariance, runs the study's PD+ loop (``scenarios/paper/base.toml``, or
``--scenario``) with each as the controller's model through the batch
executors (``--workers``, ``--scheduler``; a second call reruns only what
changed), and writes ``DIR/index.html`` (RMS distribution, exceedance of the
threshold, envelope, consistency, sensitivity, failed draws),
``DIR/robustness.json``, ``DIR/draws.csv`` and ``DIR/sensitivity.csv``
(:func:`workbench.study.robustness_study.run_robustness`). ``MODEL`` is a model file,
or ``complete``, ``reduced`` or ``consistent`` for
``models/identified/prototypeN/<name>.toml`` of ``--prototype N``. Exit status:
0 when every draw ran, 1 when some failed (the report lists them), 2 for a
user's mistake (a model file without a covariance, a bad option).
"""

from __future__ import annotations

import sys
from pathlib import Path

__all__ = ["add_subcommand", "robustness_main"]

#: Names of the committed identified models, as MODEL.
MODEL_NAMES = ("complete", "reduced", "consistent")


def _positive_int(text: str) -> int:
    import argparse

    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"a whole number >= 1, got {text!r}") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"a whole number >= 1, got {n}")
    return n


def _positive_float(text: str) -> float:
    import argparse
    import math

    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"a positive number, got {text!r}") from None
    if not (math.isfinite(x) and x > 0):
        raise argparse.ArgumentTypeError(f"a positive number, got {text}")
    return x


def add_subcommand(subparsers) -> None:
    """Add ``robustness``."""
    from workbench.cli.batch import timeout_option, workers_option

    p = subparsers.add_parser("robustness", help="draw an identified model from its covariance and run PD+ with each draw",
                              description="Carry an identified model's uncertainty into the co-simulation: draw "
                                          "parameter sets from its estimate and covariance, run the PD+ loop with "
                                          "each as the controller's model, and report the RMS distribution, the "
                                          "probability of exceeding a threshold, the error envelope, the physically "
                                          "inconsistent draws and which parameters matter.")
    p.add_argument("model", help="an identified model file with a covariance, or complete / reduced / consistent "
                                 "(models/identified/prototypeN/ of --prototype)")
    p.add_argument("--prototype", default=None, help="the plant's prototype: 1, 2, 3 or a file (default: the model's)")
    p.add_argument("-o", "--output", default=None, help="output folder (default: runs/robustness/<model name>)")
    p.add_argument("--draws", type=_positive_int, default=50, help="parameter sets drawn (default 50)")
    p.add_argument("--seed", type=int, default=0, help="seed of the draws (default 0)")
    p.add_argument("--threshold", type=_positive_float, default=None, metavar="MM",
                   help="RMS error (mm) whose exceedance probability is reported (default: twice the true model's)")
    p.add_argument("--scenario", default=None, help="the loop (default: scenarios/paper/base.toml, the study's)")
    p.add_argument("--trajectory", default=None, help="a trajectory file for the scenario's trajectory FMU")
    p.add_argument("--stop", type=_positive_float, default=None, metavar="S", help="end time of the runs (s)")
    p.add_argument("--inconsistent", choices=("run", "project"), default="run",
                   help="physically inconsistent draws: run as drawn (default) or projected to the nearest "
                        "consistent point")
    p.add_argument("--no-sensitivity", action="store_true",
                   help="skip the one-standard-deviation steps (two runs per parameter)")
    p.add_argument("--workers", type=workers_option, default=2, help="local worker processes (default 2, at least 1)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run on a Dask distributed cluster at ADDRESS (tcp://host:8786) instead")
    p.add_argument("--force", action="store_true", help="rerun runs that already have results")
    p.add_argument("--fmu-dir", default=None, help="where the workbench's FMUs are built (default: fmus/)")
    p.add_argument("--progress", choices=("auto", "on", "off"), default="auto", help="progress bar")
    p.add_argument("--timeout", type=timeout_option, default=None, metavar="SECONDS",
                   help="wall-clock limit per run: a run past it fails and the others go on")
    p.add_argument("--in-process", action="store_true",
                   help="run each run in its worker process, not in a child of it (no crash isolation)")
    p.set_defaults(func=robustness_main)


def _model_path(model: str, prototype: str | None) -> Path:
    from workbench.errors import ModelFileError

    path = Path(model)
    if path.exists() or model not in MODEL_NAMES:
        return path
    if not prototype:
        raise ModelFileError(model, None, f"a model file, or {model} with --prototype N "
                                          f"(models/identified/prototypeN/{model}.toml)")
    from workbench.robot.prototype import prototype_path

    name = prototype_path(prototype).stem
    return Path(__file__).resolve().parents[2] / "models" / "identified" / name / f"{model}.toml"


def robustness_main(args) -> int:
    """``workbench robustness``."""
    from rich.console import Console

    from workbench.batch.execute import BatchOptions
    from workbench.study.robustness_study import RobustnessOptions, run_robustness

    path = _model_path(args.model, args.prototype)
    out = Path(args.output) if args.output else Path("runs") / "robustness" / path.stem
    opts = RobustnessOptions(
        draws=args.draws, seed=args.seed, prototype=args.prototype,
        scenario=Path(args.scenario) if args.scenario else None,
        trajectory=Path(args.trajectory) if args.trajectory else None, stop=args.stop,
        threshold_mm=args.threshold, inconsistent=args.inconsistent, sensitivity=not args.no_sensitivity,
        run=BatchOptions(workers=args.workers, scheduler=args.scheduler,
                         fmu_dir=Path(args.fmu_dir) if args.fmu_dir else None, force=args.force,
                         progress=args.progress, timeout=args.timeout, isolate=not args.in_process))
    console = Console(stderr=True)
    res = run_robustness(path, out, opts, progress=lambda msg: console.print(f"[dim]{msg}[/dim]"))
    q = res.quantiles()
    p, lo, hi = res.exceedance()
    print(f"{res.model.name}: {res.n_ok} of {len(res.draws)} draws ok, {res.n_failed} failed; "
          f"{res.n_inconsistent} physically inconsistent ({'projected' if opts.inconsistent == 'project' else 'run as drawn'}); "
          f"{res.wall_time_s:.1f} s")
    print(f"RMS error (mm): median {q['median']:.4g}, 5-95 % {q['p5']:.4g} - {q['p95']:.4g}, worst {q['worst']:.4g}; "
          f"nominal {res.nominal_rms_mm:.4g}, true model {res.true_rms_mm:.4g}")
    print(f"P(RMS > {res.threshold_mm:.4g} mm) = {p:.3g} (95 % interval {lo:.2g} - {hi:.2g})")
    top = res.most_sensitive()
    if top:
        print("most sensitive (one-std step): " + ", ".join(f"{r.key} ({r.step_effect_mm:.3g} mm)" for r in top))
    corr = res.most_sensitive(by="correlation")
    if corr:
        print("most correlated with the RMS (draws): "
              + ", ".join(f"{r.key} (rho {r.rank_correlation:+.2f})" for r in corr))
    for d in res.draws:
        if not d.ok:
            print(f"  failed: draw {d.index}: {d.error}", file=sys.stderr)
    print(f"report: {res.report}")
    return 1 if res.n_failed else 0
