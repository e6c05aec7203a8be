"""The ``workbench identify`` subcommand: simulate, identify Model 1 and Model 2, write models and report.

``workbench identify --prototype N -o DIR`` writes ``DIR/data/*.npz`` (the
simulated runs), ``DIR/complete.toml`` and ``DIR/reduced.toml`` (model files
of :mod:`workbench.robot.model`), ``DIR/report.md`` and ``DIR/report.html``
(self-contained, the figure embedded), ``DIR/parameters.csv`` and
``DIR/fig8.png``, and prints where the reports are. The runs go through the
co-simulation engine (:mod:`workbench.identification.experiment`).
``--reuse-data`` identifies from the runs already in ``DIR/data``;
``--install`` also writes the two models and the report to
``models/identified/prototypeN/``, where the controllers find them.
``--prototype rig`` (or another rig file) runs the experiments on the rig
through its own loop and measurement chain (engine ``"rig"``; ``--seed`` is
the drives' noise seed; the noise level must be 1).
"""

from __future__ import annotations

import argparse
import time

__all__ = ["add_subcommand", "run_identify"]


def add_subcommand(subparsers) -> None:
    """Add ``identify`` to the CLI."""
    p = subparsers.add_parser("identify", help="identify Model 1 and Model 2 of a prototype, with a report",
                              description="Simulate the identification runs on the virtual prototype, identify the base "
                                          "parameters (Model 1) and reduce them to a feasible set (Model 2).")
    p.add_argument("--prototype", required=True, help="1, 2, 3 or a prototype file")
    p.add_argument("-o", "--output", default=None, help="output folder (default: identify-<prototype>)")
    p.add_argument("--reuse-data", action="store_true", help="identify from DIR/data instead of simulating again")
    p.add_argument("--noise-free", action="store_true", help="identify from the plant's exact states and forces")
    p.add_argument("--seed", type=int, default=0, help="seed of the measurement noise and the drives' offsets (default 0)")
    p.add_argument("--noise-level", type=float, default=1.0, metavar="X",
                   help="scale of the prototype's measurement chain (encoder step, current noise and offset; default 1)")
    p.add_argument("--no-simplify", action="store_true",
                   help="skip the simplification step of Fig. 1 (symmetric legs, straight rods)")
    p.add_argument("--workers", type=int, default=2, help="processes for the simulated runs (default 2)")
    p.add_argument("--install", action="store_true", help="also write the models and the report to models/identified/<prototype>/")
    p.set_defaults(func=run_identify)


def run_identify(args: argparse.Namespace) -> int:
    """Run the command; returns the exit status."""
    from dataclasses import replace
    from pathlib import Path

    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from workbench.identification.pipeline import IdentificationOptions, identify, load_data, simulate_data
    from workbench.identification.report import html_path, write_report
    from workbench.robot.model import save_model
    from workbench.robot.prototype import load_prototype, models_dir

    proto = load_prototype(args.prototype)
    out = Path(args.output or f"identify-{proto.name}")
    data_dir = out / "data"
    from workbench.errors import IdentificationError
    from workbench.identification.simplification import SimplificationOptions

    if not args.noise_level >= 0 or args.noise_level != args.noise_level or args.noise_level == float("inf"):
        raise IdentificationError(f"--noise-level {args.noise_level}: expected a finite number >= 0")
    options = IdentificationOptions(noise_free=args.noise_free)
    options = replace(options, noise=replace(options.noise, seed=args.seed, level=args.noise_level))
    if _is_rig_file(args.prototype):
        if args.noise_level != 1.0:
            raise IdentificationError(f"--noise-level {args.noise_level:g}: the rig measures through its own chain "
                                      "(its file's levels); expected 1")
        options = replace(options, experiment=replace(options.experiment, engine="rig", drive_seed=args.seed))
    if args.no_simplify:
        options = replace(options, simplify=SimplificationOptions(symmetric_legs=False, straight_rods=False))
    console = Console(stderr=True)
    t0 = time.perf_counter()
    with Progress(TextColumn("{task.description}"), BarColumn(), TextColumn("{task.percentage:>3.0f}%"),
                  TimeElapsedColumn(), console=console, transient=False) as progress:
        if args.reuse_data:
            records = load_data(proto, options, data_dir)
        else:
            names = (*options.trajectories, options.validation)
            task = progress.add_task(f"simulating {proto.name}", total=len(names))
            done = set()

            def on_sim(name, frac):
                progress.update(task, description=f"simulating {name}", completed=len(done) + min(frac, 0.999))
                if frac >= 1.0:
                    done.add(name)
                    progress.update(task, completed=len(done))

            records = simulate_data(proto, options, data_dir, progress=on_sim, workers=args.workers)
        t_sim = time.perf_counter() - t0
        task2 = progress.add_task("identifying", total=None)
        result = identify(proto, records, options, progress=lambda msg: progress.update(task2, description=msg))
        progress.update(task2, total=1, completed=1, description="identified")
    t_id = time.perf_counter() - t0 - t_sim
    header = (f"Identified by `workbench identify --prototype {args.prototype}`"
              f"{' --noise-free' if args.noise_free else ''}{' --no-simplify' if args.no_simplify else ''}"
              f" (seed {args.seed}, noise level {args.noise_level:g}); see the report of that run.")
    save_model(result.complete, out / "complete.toml", header=header)
    save_model(result.reduced, out / "reduced.toml", header=header)
    report = write_report(result, out)
    if args.install:
        dest = models_dir() / "identified" / proto.name
        save_model(result.complete, dest / "complete.toml", header=header)
        save_model(result.reduced, dest / "reduced.toml", header=header)
        write_report(result, dest)
    red = result.reduction
    print(f"{proto.name}: Model 1 {result.complete.size} parameters, held-out force error {100 * result.validation_error[0]:.3g} %; "
          f"Model 2 {result.reduced.size} parameters ({', '.join(result.reduced.keys)}), {100 * result.validation_error[red.reduced_index]:.3g} %")
    what = "loading the data" if args.reuse_data else "simulation"
    print(f"report: {report} and {html_path(report)}   ({what} {t_sim:.1f} s, identification {t_id:.1f} s)")
    return 0


def _is_rig_file(spec: str) -> bool:
    """Whether ``--prototype`` names a rig file (a ``[rig]`` table beside the prototype's)."""
    import tomllib

    from workbench.robot.prototype import prototype_path

    try:
        return "rig" in tomllib.loads(prototype_path(spec).read_text())
    except (OSError, tomllib.TOMLDecodeError):
        return False
