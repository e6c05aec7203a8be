"""The ``workbench identify`` subcommand: simulate, identify Models 1, 2 and 3, write models and report.

``workbench identify --prototype N -o DIR`` writes ``DIR/data/*.npz`` (the
simulated runs), ``DIR/complete.toml`` (Model 1), ``DIR/reduced.toml``
(Model 2, when the loop found a feasible set) and ``DIR/consistent.toml``
(Model 3, ours) (model files
of :mod:`workbench.robot.dynamic_model`), ``DIR/report.md`` and ``DIR/report.html``
(self-contained, the figure embedded), ``DIR/parameters.csv`` and
``DIR/fig8.png``, and prints where the reports are. The runs go through the
co-simulation engine (:mod:`workbench.experiments.runs`); the job is
:func:`workbench.experiments.job.identify_prototype`.
``--reuse-data`` identifies from the runs already in ``DIR/data``;
``--install`` also writes the models and the report to
``models/identified/prototypeN/``, where the controllers find them.
``--prototype rig`` (or another rig file) runs the experiments on the rig
through its own loop and measurement chain (engine ``"rig"``; ``--seed`` is
the drives' noise seed; the noise level must be 1).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

__all__ = ["add_subcommand", "run_identify"]


def add_subcommand(subparsers) -> None:
    """Add ``identify`` to the CLI."""
    p = subparsers.add_parser("identify", help="identify Models 1, 2 and 3 of a prototype, with a report",
                              description="Simulate the identification runs on the virtual prototype, identify the base "
                                          "parameters (Model 1), reduce them to a feasible set (Model 2, the paper's "
                                          "Fig. 1 loop) and move Model 1 to the nearest consistent point (Model 3).")
    p.add_argument("--prototype", required=True, help="1, 2, 3 or a prototype file")
    p.add_argument("-o", "--output", default=None, help="output folder (default: identify-<prototype name>, e.g. identify-prototype3 "
                                                              "for --prototype 3)")
    p.add_argument("--reuse-data", action="store_true", help="identify from DIR/data instead of simulating again")
    p.add_argument("--noise-free", action="store_true", help="identify from the plant's exact states and forces")
    p.add_argument("--seed", type=_seed, default=0, help="seed of the measurement noise and the drives' offsets (default 0)")
    p.add_argument("--noise-level", type=float, default=1.0, metavar="X",
                   help="scale of the encoder step and the current noise of the prototype's measurement chain "
                        "(default 1; the current sensors' offset stays at its level)")
    p.add_argument("--simplify", action="store_true",
                   help="apply the symmetry ties of Fig. 1's simplification step (symmetric legs, straight rods); "
                        "off by default: the paper's 28 base parameters")
    p.add_argument("--workers", type=int, default=2, help="processes for the simulated runs (default 2)")
    p.add_argument("--progress", choices=("auto", "on", "off"), default="auto",
                   help="progress: a bar on a terminal, plain lines for a log otherwise (auto), the bar (on), "
                        "nothing (off)")
    p.add_argument("--install", action="store_true", help="also write the models and the report to models/identified/<prototype>/")
    p.set_defaults(func=run_identify)


def run_identify(args: argparse.Namespace) -> int:
    """Run the command; returns the exit status."""
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from workbench.experiments.job import IdentifyJob, identify_prototype
    from workbench.experiments.pipeline import IDENT_TRAJECTORIES

    if args.output:  # checked and taken before the experiments run
        from workbench.output_dirs import claim_output_dir

        claim_output_dir(args.output, "identification folder")
    job = IdentifyJob(prototype=args.prototype, output=Path(args.output) if args.output else None, seed=args.seed,
                      noise_level=args.noise_level, noise_free=args.noise_free, simplify=args.simplify,
                      reuse_data=args.reuse_data, workers=args.workers, install=args.install)
    from workbench.robot.prototype import load_prototype

    load_prototype(job.prototype)  # a bad prototype or noise level: its one line before any progress is shown
    job.options()
    if args.progress == "off" or (args.progress == "auto" and not sys.stderr.isatty()):
        res = _identify_with_lines(job, args, quiet=args.progress == "off")
        return _report(res, args)
    console = Console(stderr=True)
    with Progress(TextColumn("{task.description}"), BarColumn(), TextColumn("{task.percentage:>3.0f}%"),
                  TimeElapsedColumn(), console=console, transient=False) as progress:
        sim = progress.add_task(f"simulating {args.prototype}", total=len(IDENT_TRAJECTORIES) + 1,
                                visible=not args.reuse_data)
        done: set[str] = set()

        def on_sim(name, frac):
            progress.update(sim, description=f"simulating {name}", completed=len(done) + min(frac, 0.999))
            if frac >= 1.0:
                done.add(name)
                progress.update(sim, completed=len(done))

        steps: list = []  # the identification's task, added at its first message (after the data are there)

        def on_step(msg):
            if not steps:
                steps.append(progress.add_task("identifying", total=None))
            progress.update(steps[0], description=msg)

        res = identify_prototype(job, on_simulation=on_sim, on_step=on_step)
        if steps:
            progress.update(steps[0], total=1, completed=1, description="identified")
    return _report(res, args)


def _identify_with_lines(job, args, quiet: bool):
    """The identification with plain progress lines on stderr (for a log), or none when ``quiet``."""
    from workbench.batch.execute import ProgressLines
    from workbench.experiments.job import identify_prototype
    from workbench.experiments.pipeline import IDENT_TRAJECTORIES

    if quiet:
        return identify_prototype(job, on_simulation=None, on_step=None)
    lines = None if args.reuse_data else ProgressLines(len(IDENT_TRAJECTORIES) + 1, f"identify {args.prototype}: "
                                                                                    "simulating")
    done: set = set()

    def on_sim(name, frac):
        if lines is not None and frac >= 1.0 and name not in done:
            done.add(name)
            lines.advance(failed=False)

    def on_step(msg):
        if lines is not None:
            lines.close()  # the simulations are done: the identification's own messages follow
        print(f"identify {args.prototype}: {msg}", file=sys.stderr, flush=True)

    try:
        return identify_prototype(job, on_simulation=on_sim, on_step=on_step)
    finally:
        if lines is not None:
            lines.close()


def _report(res, args) -> int:
    from workbench.experiments.identification_report import html_path

    result = res.identification
    red = result.reduction
    m2 = (f"Model 2 {result.reduced.size} parameters ({', '.join(result.reduced.keys)}), "
          f"{100 * result.validation_error[red.reduced_index]:.3g} %" if result.reduced is not None
          else f"Model 2: none ({red.describe()})")
    print(f"{result.prototype.name}: Model 1 {result.complete.size} parameters, held-out force error "
          f"{100 * result.validation_error[0]:.3g} %; {m2}; Model 3 (ours, Model 1 made consistent) "
          f"{100 * result.consistent_error[0]:.3g} %")
    what = "loading the data" if args.reuse_data else "simulation"
    print(f"report: {res.report} and {html_path(res.report)}   ({what} {res.simulation_time_s:.1f} s, "
          f"identification {res.identification_time_s:.1f} s)")
    return 0


def _seed(text: str) -> int:
    """``--seed``: a whole number >= 0 (numpy's generators take no negative seed)."""
    import argparse

    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"a whole number >= 0, got {text!r}") from None
    if n < 0:
        raise argparse.ArgumentTypeError(f"a seed >= 0, got {n}")
    return n
