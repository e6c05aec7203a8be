"""The ``workbench run SCENARIO -o DIR`` subcommand: one co-simulation with results, summary and plots.

Calls :func:`workbench.cosim.execution.run_file`: it builds the workbench FMUs the
scenario names (when missing or outdated), runs the master, writes
``DIR/results.csv``, ``DIR/summary.json`` and PNG plots. A progress bar
(simulated time, real-time factor) shows when stderr is a terminal. The FMUs
run in a child process (:mod:`workbench.cosim.isolate`; ``--in-process``
turns that off): a crash, an ``exit()`` or a hang past ``--timeout`` inside
an FMU fails the run, it does not end the command.

Exit status: 0 when the run reached its stop time or an FMU asked to
terminate (status ``terminated``); 2 with one line on stderr when the
scenario is invalid (nothing runs); 1 when the run failed (one line naming
the FMU, the FMI call and the time; results up to the failure are kept);
130 after Ctrl-C, 143 after SIGTERM, 129 after SIGHUP (results kept, status
``interrupted``).

``--animate`` then writes ``DIR/animation.gif`` of the robot plant
(:mod:`workbench.batch.animation`; ``--fps``, ``--duration``, ``--magnify``),
also for a failed run (what it recorded), or says in one line that there is
nothing to animate.
"""

from __future__ import annotations

import argparse
import logging
import math
import sys

__all__ = ["add_subcommand", "run_main", "timeout_seconds", "ProgressBar"]


def add_subcommand(subparsers) -> None:
    """Add the ``run`` subcommand."""
    p = subparsers.add_parser("run", help="run one co-simulation scenario",
                              description="Run a scenario file: DIR/results.csv, DIR/summary.json and plots.")
    p.add_argument("scenario", help="scenario TOML file")
    p.add_argument("-o", "--output", default=None, help="output folder (default: runs/<scenario name>)")
    p.add_argument("--fmu-dir", default=None,
                   help="where the workbench's FMUs are built (default: $WORKBENCH_FMU_DIR; in a source "
                        "checkout its fmus/, else ~/.cache/workbench-3prs/fmus)")
    p.add_argument("--no-build", action="store_true", help="do not build missing workbench FMUs")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--progress", choices=("auto", "on", "off"), default="auto",
                   help="progress bar (auto: only on a terminal)")
    p.add_argument("--timeout", type=timeout_seconds, default=None, metavar="SECONDS",
                   help="wall-clock limit of the run; a hung FMU then ends it as failed, with its name")
    p.add_argument("--in-process", action="store_true",
                   help="run the FMUs in this process (no crash isolation; for debugging)")
    p.add_argument("--animate", action="store_true",
                   help="also write DIR/animation.gif of the robot (and animation.mp4 when ffmpeg is there)")
    p.add_argument("--fps", type=float, default=20.0, help="animation frames per second (default 20)")
    p.add_argument("--duration", type=float, default=None, metavar="SECONDS",
                   help="animation length (default: the run's, at most 15 s; a longer run plays faster)")
    p.add_argument("--magnify", type=float, default=None, metavar="FACTOR",
                   help="draw the platform's path error this many times (default: a round factor that shows it)")
    p.set_defaults(func=run_main)


def timeout_seconds(text: str) -> float:
    """``--timeout`` argument: a number of seconds > 0."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"a number of seconds > 0, got {text!r}") from None
    if not (v > 0 and math.isfinite(v)):
        raise argparse.ArgumentTypeError(f"a number of seconds > 0, got {text!r}")
    return v


def run_main(args) -> int:
    """Run the scenario of ``args``; print its outcome; return the exit status."""
    from workbench.cosim.execution import run_file
    from workbench.robot.prototype import data_path

    animation = None
    if args.animate:  # options checked before the run (a bad value: one line, exit 2)
        from workbench.batch.animation import AnimationOptions

        animation = AnimationOptions(fps=args.fps, duration=args.duration, magnify=args.magnify)
    bar = ProgressBar(args.progress)
    announce = _BuildNotice()
    try:
        summary = run_file(data_path(args.scenario), args.output, fmu_dir=args.fmu_dir, build=not args.no_build,
                           plots=not args.no_plots, progress=bar.update if bar.enabled else None,
                           isolate=not args.in_process, timeout=args.timeout)
    finally:
        bar.close()
        announce.close()
    out = summary["output_dir"]
    if summary["status"] == "interrupted":
        import workbench.termination as termination

        print(f"workbench run: {summary.get('error', 'interrupted')}; results up to "
              f"t={summary['simulated_time_s'] + summary['start']:.6g} s in {out}", file=sys.stderr)
        return termination.exit_status()  # 128 + the signal: 130 Ctrl-C, 143 SIGTERM, 129 SIGHUP
    if summary["status"] not in ("ok", "terminated"):
        print(f"workbench run: error: run failed at t={summary['simulated_time_s'] + summary['start']:.6g} s: "
              f"{summary.get('error', 'unknown error')} (partial results in {out})", file=sys.stderr)
        if animation is not None:
            _write_animation(args.scenario, out, animation)
        return 1
    for w in summary.get("warnings", []):
        print(f"workbench run: warning: {w}", file=sys.stderr)
    how = "ok" if summary["status"] == "ok" else f"terminated ({summary['termination']})"
    line = (f"{summary['scenario']}: {how}, {summary['simulated_time_s']:.6g} s simulated in "
            f"{summary['wall_time_s']:.3g} s (real-time factor {summary['real_time_factor'] or 0:.3g}; "
            f"the step loop alone {summary.get('loop_real_time_factor') or 0:.3g})")
    if summary.get("rms_error_mm") is not None:
        line += f", RMS error {summary['rms_error_mm']:.4g} mm, max {summary['max_error_mm']:.4g} mm"
    print(line)
    written = ["results.csv", "summary.json", *summary.get("plots", [])]
    print(f"files written in {out}/: {', '.join(written)}")
    if summary.get("plots_error"):
        print(f"workbench run: warning: no plots: {summary['plots_error']}", file=sys.stderr)
    if animation is not None:
        _write_animation(args.scenario, out, animation)
    return 0


def _write_animation(scenario, out, options) -> None:
    """``--animate``: write ``out/animation.gif`` of the run and print what it is (or that there is nothing to animate)."""
    from workbench.batch.animation import NothingToAnimate, animate_run

    try:
        r = animate_run(out, scenario, options)
    except NothingToAnimate as exc:
        print(f"workbench run: {exc}")
        return
    mp4 = f" and {r.mp4}" if r.mp4 is not None else " (no MP4: ffmpeg is not on this machine)"
    speed = f", played at {r.speed:.3g}x" if abs(r.speed - 1) > 1e-6 else ""
    print(f"animation: {r.gif}{mp4}: {r.frames} frames at {r.fps:g} fps ({r.duration_s:.3g} s{speed}), "
          f"platform error drawn x{r.magnify:g}, {r.size_bytes / 1e6:.2f} MB, rendered in {r.render_time_s:.1f} s "
          f"({r.render_cpu_s:.1f} s CPU)")


class _BuildNotice(logging.Handler):
    """Prints, on stderr, the builder's one line when a run has to build a workbench FMU first."""

    def __init__(self):
        super().__init__(logging.INFO)
        self._logger = logging.getLogger("workbench.fmu.builder")
        self._level, self._propagate = self._logger.level, self._logger.propagate
        self._logger.setLevel(logging.INFO)
        self._logger.propagate = False  # printed here once, not also by the root handler the command line sets up
        self._logger.addHandler(self)

    def emit(self, record: logging.LogRecord) -> None:
        print(f"workbench run: {record.getMessage()}", file=sys.stderr, flush=True)

    def close(self) -> None:
        self._logger.removeHandler(self)
        self._logger.setLevel(self._level)
        self._logger.propagate = self._propagate
        super().close()


class ProgressBar:
    """A rich progress bar with simulated time and real-time factor; a no-op when off.

    Parameters
    ----------
    mode : str
        ``"on"``, ``"off"`` or ``"auto"`` (on when stderr is a terminal).
    """

    def __init__(self, mode: str):
        self.enabled = mode == "on" or (mode == "auto" and sys.stderr.isatty())
        self._progress = None
        self._task = None

    def update(self, t: float, stop: float, wall: float) -> None:
        """Show simulated time ``t`` of ``stop`` after ``wall`` seconds."""
        if self._progress is None:
            from rich.console import Console
            from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

            self._progress = Progress(
                TextColumn("[bold]cosim"), BarColumn(),
                TextColumn("t = {task.fields[t]:.3f} / {task.fields[stop]:.3f} s"),
                TextColumn("RTF {task.fields[rtf]:.2f}"), TimeElapsedColumn(),
                console=Console(stderr=True), transient=True,
            )
            self._progress.start()
            self._t0 = t
            self._task = self._progress.add_task("run", total=1.0, t=t, stop=stop, rtf=0.0)
        span = max(stop - self._t0, 1e-12)
        rtf = (t - self._t0) / wall if wall > 0 else 0.0
        self._progress.update(self._task, completed=(t - self._t0) / span, t=t, stop=stop, rtf=rtf)

    def close(self) -> None:
        """Stop the bar (if it ever showed)."""
        if self._progress is not None:
            self._progress.stop()
            self._progress = None
