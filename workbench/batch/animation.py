"""Animations of recorded runs: the prototype in 3D at each frame's recorded instant, its desired and actual path, as a GIF (and MP4).

A run of a scenario with a robot plant (the paper's prototypes, FMU
``plant``, or the rig, FMU ``rig_plant``) records the plant's slider
positions ``q1..q3``; the forward kinematics of the prototype's geometry
(:mod:`workbench.robot.kinematics`) gives every body's pose from them, and
:class:`~workbench.batch.robot_drawing.RobotDrawing` (the drawing of the
study's Fig. 4) draws rails, sliders, rods and platform. When the scenario's
``[metrics]`` compare the plant's ``q`` with a reference, the desired
platform path (the forward kinematics of the reference) is traced beside the
actual one, whose deviation from it is magnified by a stated factor so that a
sub-millimetre error can be seen; the frame shows the time and the error.

Each frame shows one recorded sample (the one nearest the frame's instant;
the first and the last frames show the first and last samples), the paths
traced through every recorded sample up to it. Rendering
draws the still parts (axes, rails, full desired path, error curve) once and
per frame only what moves, into the canvas' buffer (blitting), which
matplotlib's Pillow writer (and its ffmpeg writer, for ``animation.mp4``
when ffmpeg is on the machine) takes as the frame; frames are mapped to one
palette, and the GIF stores each frame as its change from the last
(Pillow's ``optimize``: unchanged pixels transparent), about eight times
smaller than whole frames.
"""

from __future__ import annotations

import functools
import math
import time as _time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from workbench.batch.robot_drawing import CENTRE_COLOUR, RobotDrawing
from workbench.errors import WorkbenchError

__all__ = ["ROBOT_PLANTS", "MAX_DURATION_S", "AnimationOptions", "RobotRecording", "AnimationResult",
           "NothingToAnimate", "AnimationScene", "robot_recordings", "read_run", "animate", "animate_run",
           "magnification", "ffmpeg_available"]

#: The workbench FMUs that are a 3-PRS plant, and how their ``prototype`` parameter reads when unset.
ROBOT_PLANTS = {"plant": "1", "rig_plant": "rig"}

#: Longest animation (s): a run longer than this plays faster.
MAX_DURATION_S = 15.0

#: Smallest path extent the automatic magnification scales the error to (m).
_MIN_EXTENT_M = 0.02


class NothingToAnimate(WorkbenchError):
    """The run has no robot plant, or does not record what an animation needs."""


@dataclass(frozen=True)
class AnimationOptions:
    """How an animation is made.

    Attributes
    ----------
    fps : float
        Frames per second (0 < fps <= 50).
    duration : float or None
        Length of the animation (s, at most :data:`MAX_DURATION_S`); None: the run's recorded span at real
        time, capped at :data:`MAX_DURATION_S` (a longer run plays faster, the speed-up is shown).
    magnify : float or None
        Factor by which the platform's deviation from its desired path is drawn; None: a round factor
        (1, 2 or 5 times a power of ten) that draws the largest error at a quarter of the path's size.
    dpi : float
        Pixels per inch of the frames (a panel is 6.4 x 5.2 inches).
    max_bytes : int
        Largest GIF (bytes); a larger one is rendered again at a lower resolution.
    mp4 : bool or None
        Also write an MP4 through ffmpeg; None: when ffmpeg is on the machine.
    """

    fps: float = 20.0
    duration: float | None = None
    magnify: float | None = None
    dpi: float = 80.0
    max_bytes: int = 5_000_000
    mp4: bool | None = None

    def __post_init__(self):
        if not (isinstance(self.fps, (int, float)) and 0 < self.fps <= 50):
            raise WorkbenchError(f"animation fps: expected a number in (0, 50], got {self.fps!r}")
        if self.duration is not None and not (0 < self.duration <= MAX_DURATION_S):
            raise WorkbenchError(f"animation duration: expected seconds in (0, {MAX_DURATION_S:g}], "
                                 f"got {self.duration!r}")
        if self.magnify is not None and not (math.isfinite(self.magnify) and self.magnify >= 1):
            raise WorkbenchError(f"animation magnification: expected a factor >= 1, got {self.magnify!r}")
        if not (20 <= self.dpi <= 300):
            raise WorkbenchError(f"animation dpi: expected 20 to 300, got {self.dpi!r}")
        if self.max_bytes < 10_000:
            raise WorkbenchError(f"animation size limit: expected at least 10000 bytes, got {self.max_bytes!r}")


@dataclass(frozen=True)
class RobotRecording:
    """What one panel of an animation shows: a robot plant's recorded slider positions and their reference.

    Attributes
    ----------
    label : str
        The panel's title.
    geometry : Geometry
        The prototype's geometry.
    time : ndarray, shape (N,)
        Recorded instants (s).
    q : ndarray, shape (N, 3)
        Recorded slider positions (m).
    qd : ndarray, shape (N, 3) or None
        Their reference (the desired slider positions), when the scenario compares them.
    """

    label: str
    geometry: object
    time: np.ndarray
    q: np.ndarray
    qd: np.ndarray | None = None


@dataclass(frozen=True)
class AnimationResult:
    """What an animation wrote and how long it took.

    Attributes
    ----------
    gif : Path
    mp4 : Path or None
        None when no MP4 was asked for or ffmpeg is not on the machine.
    frames : int
    fps : float
    duration_s : float
        Length of the animation (s).
    speed : float
        Recorded seconds per second of animation.
    magnify : float
        The factor the platform's deviation from its desired path is drawn with (1: no reference).
    dpi : float
        The resolution the frames were rendered at (lower than asked when the size limit required it).
    size_bytes : int
        The GIF's size.
    render_time_s : float
        Wall time of drawing and writing (all attempts).
    render_cpu_s : float
        CPU time of this process over the same (on a loaded machine, the wall time's share that was ours).
    samples : ndarray of int
        The recorded sample each frame shows.
    """

    gif: Path
    mp4: Path | None
    frames: int
    fps: float
    duration_s: float
    speed: float
    magnify: float
    dpi: float
    size_bytes: int
    render_time_s: float
    render_cpu_s: float
    samples: np.ndarray = field(repr=False)


def ffmpeg_available() -> bool:
    """Whether matplotlib finds an ffmpeg to write MP4 with."""
    from matplotlib import animation

    return animation.writers.is_available("ffmpeg")


def _nice_floor(x: float) -> float:
    """The largest of 1, 2, 5 times a power of ten that is <= x (x > 0)."""
    e = math.floor(math.log10(x))
    m = x / 10**e
    return float((5 if m >= 5 else 2 if m >= 2 else 1) * 10**e)


def magnification(configs: list[tuple], errors: list[np.ndarray | None]) -> float:
    """The automatic factor: a round number (at least 1) that draws the largest platform error at a quarter of the path.

    ``configs`` holds ``(actual, desired)`` configurations per recording (``desired`` None: no reference),
    ``errors`` the platform errors (mm) at every sample. The path's size is the largest extent of the
    desired centre's path, at least 2 cm.
    """
    worst = max([float(np.max(e)) / 1000.0 for e in errors if e is not None] or [0.0])
    extent = max([_MIN_EXTENT_M] + [float(np.max(np.ptp(d.centroid, axis=0))) for _, d in configs if d is not None])
    if not worst > 0:
        return 1.0
    return max(1.0, _nice_floor(extent / 4.0 / worst))


def _plant_prototype(spec) -> tuple[str, object]:
    """The name and geometry of a robot plant's prototype (for the rig, of the rig file's nominal prototype)."""
    value = str(spec.parameter_dict().get("prototype", ROBOT_PLANTS[spec.source])).strip()
    if spec.source == "rig_plant":
        from workbench.robot.rig import load_rig

        return Path(value).stem, load_rig(value).nominal.geometry
    from workbench.robot.prototype import load_prototype

    p = load_prototype(value)
    return p.name, p.geometry


def robot_recordings(scenario, time: np.ndarray, columns: dict[str, np.ndarray],
                     label: str | None = None) -> list[RobotRecording]:
    """The robot plants of a scenario and what the run recorded of them, one :class:`RobotRecording` each.

    Parameters
    ----------
    scenario : Scenario
    time : ndarray
        The run's recorded instants.
    columns : dict
        ``"fmu.var"`` -> recorded values (a results.csv read back).
    label : str, optional
        The panels' title (default: the scenario's name and the plant's FMU).

    Raises
    ------
    NothingToAnimate
        When the scenario has no robot plant, or its slider positions are not recorded.
    """
    plants = [s for s in scenario.fmus if s.builtin and s.source in ROBOT_PLANTS]
    where = Path(scenario.path).name
    if not plants:
        raise NothingToAnimate(f"nothing to animate: scenario {where} has no robot plant "
                               f"(an FMU {' or '.join(repr(k) for k in ROBOT_PLANTS)})")
    if len(time) < 2:
        raise NothingToAnimate(f"nothing to animate: the run of {where} recorded {len(time)} sample(s)")
    out = []
    for spec in plants:
        names = [f"{spec.name}.q{i}" for i in (1, 2, 3)]
        missing = [n for n in names if n not in columns]
        if missing:
            raise NothingToAnimate(f"nothing to animate: scenario {where} does not record {', '.join(missing)} "
                                   "(key record)")
        q = np.column_stack([columns[n] for n in names])
        qd = None
        m = scenario.metrics
        if m is not None and tuple(m.actual) == tuple(names) and all(r in columns for r in m.reference):
            qd = np.column_stack([columns[r] for r in m.reference])
        name, geometry = _plant_prototype(spec)
        text = label if label is not None else f"{scenario.name} ({spec.name}: {name})"
        out.append(RobotRecording(text, geometry, np.asarray(time, float), q, qd))
    return out


def read_run(run_dir: str | Path, scenario_file: str | Path | None = None, label: str | None = None,
             ) -> list[RobotRecording]:
    """The robot recordings of a run's folder: its ``results.csv`` and its scenario (``scenario.toml`` there by default)."""
    from workbench.batch.run_figures import read_results_csv
    from workbench.cosim.scenario_file import load_scenario

    run_dir = Path(run_dir)
    results = run_dir / "results.csv"
    if not results.is_file():
        raise NothingToAnimate(f"nothing to animate: {results} does not exist")
    scenario = load_scenario(scenario_file if scenario_file is not None else run_dir / "scenario.toml")
    t, cols = read_results_csv(results)
    return robot_recordings(scenario, t, cols, label)


def _fk(geometry, q: np.ndarray, what: str):
    from workbench.errors import WorkspaceError
    from workbench.robot.kinematics import forward_kinematics

    try:
        return forward_kinematics(geometry, q, check_stroke=False)
    except WorkspaceError as exc:
        raise NothingToAnimate(f"cannot animate the {what} slider positions: {exc}") from None


def _take(config, index: np.ndarray):
    """The poses ``index`` of a :class:`~workbench.robot.kinematics.Configuration`."""
    from workbench.robot.kinematics import Configuration

    return Configuration(*(getattr(config, n)[index] for n in ("q", "phi", "joints", "centroid", "rotation", "rpy")),
                         config.iterations)


def _frame_samples(time: np.ndarray, n: int) -> np.ndarray:
    """The recorded sample nearest each of ``n`` evenly spaced instants from the first to the last sample."""
    want = np.linspace(time[0], time[-1], n)
    k = np.clip(np.searchsorted(time, want), 1, len(time) - 1)
    return np.where(want - time[k - 1] <= time[k] - want, k - 1, k)


#: The readout above the error curve: per quantity its name, where the name starts and where its number ends
#: (points from the left), and its unit.
_READOUT = (("t =", 0.0, 42.0, "s"), ("platform error", 70.0, 160.0, "mm"), ("joint error", 195.0, 272.0, "mm"))
_READOUT_PT = 7.0


class _Panel:
    """One recording's part of the figure: the robot in 3D, a zoom on the platform's path, the error over time.

    The robot is drawn at its recorded pose. The zoom shows the platform centre's desired path and the actual
    one with its deviation from the desired drawn ``magnify`` times, in mm about the path's middle.
    """

    def __init__(self, fig, cell, rec: RobotRecording, configs: tuple, samples: np.ndarray, centres: tuple,
                 error: np.ndarray | None, magnify: float, err_top: float, zoom: tuple, others: list[tuple] = ()):
        from matplotlib.ticker import MaxNLocator

        actual, desired = configs
        self.config = actual
        self.t = t = rec.time[samples]
        gs = cell.subgridspec(2, 2, height_ratios=[4.0, 1.0], width_ratios=[1.45, 1.0], hspace=0.22, wspace=0.05)
        self.ax = ax = fig.add_subplot(gs[0, 0], projection="3d", computed_zorder=False)
        ax.set_title(rec.label, fontsize=9, loc="left")
        self.robot = RobotDrawing(ax, rec.geometry, labels=False)
        self.robot.set_view(float(np.max(actual.joints[..., 2])))
        for name, axis in (("x", ax.xaxis), ("y", ax.yaxis), ("z", ax.zaxis)):
            axis.set_label_text(f"{name} (m)", fontsize=7)
            axis.labelpad = -6
        ax.tick_params(labelsize=6, pad=-2)
        # the paths at every recorded sample (a frame shows them up to its sample)
        self.samples = samples
        c, d = centres
        self.err = self.joint_err = None
        shown = c
        if desired is not None:
            self.err = np.linalg.norm(actual.centroid - desired.centroid, axis=1) * 1000.0
            self.joint_err = np.max(np.abs(actual.q - desired.q), axis=1) * 1000.0
            shown = d + magnify * (c - d)
        # the zoom: mm about the middle of the paths (one box for every panel)
        mid, half = zoom
        self.zoom = z = fig.add_subplot(gs[0, 1], projection="3d", computed_zorder=False)
        z.set_title("platform centre (mm)", fontsize=8, pad=22)
        for k, setter in enumerate((z.set_xlim, z.set_ylim, z.set_zlim)):
            setter(-half[k], half[k])
        z.set_box_aspect((1, 1, 1.4))
        z.tick_params(labelsize=5, pad=-3)
        for axis in (z.xaxis, z.yaxis, z.zaxis):
            axis.set_major_locator(MaxNLocator(4))
        self.shown = (shown - mid) * 1000.0
        self.desired = (d - mid) * 1000.0 if d is not None else None
        moving = []
        if self.desired is not None:
            z.plot(*self.desired.T, color="0.6", lw=0.7, ls=":")  # the whole desired path, still
            (self.desired_trace,) = z.plot(*self.desired[:1].T, color="k", lw=1.1, label="desired")
            (self.desired_head,) = z.plot(*self.desired[:1].T, ls="none", marker="o", ms=4, color="k")
            moving += [self.desired_trace, self.desired_head]
        label = f"actual, error x{magnify:g}" if self.desired is not None else "actual"
        (self.actual_trace,) = z.plot(*self.shown[:1].T, color="tab:red", lw=1.1, label=label)
        (self.actual_head,) = z.plot(*self.shown[:1].T, ls="none", marker="o", ms=4, color="tab:red")
        moving += [self.actual_trace, self.actual_head]
        z.legend(fontsize=6, loc="lower center", bbox_to_anchor=(0.5, 0.93), frameon=False, ncol=1)
        self.strip = s = fig.add_subplot(gs[1, :])
        self.cursor = None
        if self.err is not None:
            for other_time, other, other_label in others:
                s.plot(other_time, other, color="0.65", lw=0.6, label=other_label)
            s.plot(rec.time, error, color="tab:red", lw=0.8, label="this panel" if others else None)
            if others:
                s.legend(fontsize=5, loc="upper right", frameon=False, ncol=len(others) + 1)
            s.set_xlim(t[0], t[-1] if t[-1] > t[0] else t[0] + 1e-3)
            s.set_ylim(0, err_top)
            s.tick_params(labelsize=6)
            s.set_ylabel("error (mm)", fontsize=6)
            s.set_xlabel("time (s)", fontsize=6, labelpad=1)
            s.grid(alpha=0.3)
            (self.cursor,) = s.plot([t[0], t[0]], [0, err_top], color="k", lw=0.8)
        else:
            s.axis("off")
        # the line above the error curve: the words are still (drawn once), only the numbers are drawn per frame
        # (glyphs are what a frame's drawing costs most), each ending where its unit begins
        self.numbers = []
        for name, x_pt, end, unit in _READOUT[: 3 if self.err is not None else 1]:
            for words, x in ((name, x_pt), (unit, end + 2)):
                s.annotate(words, (0.0, 1.06), xycoords="axes fraction", xytext=(x, 0), textcoords="offset points",
                           fontsize=_READOUT_PT)
            self.numbers.append(s.annotate("", (0.0, 1.06), xycoords="axes fraction", xytext=(end, 0),
                                           textcoords="offset points", fontsize=_READOUT_PT, ha="right"))
        self.in_robot = list(self.robot.moving)  # the centre marker last: on top of everything (the tests find it)
        self.in_zoom = moving
        self.in_strip = self.numbers + ([self.cursor] if self.cursor is not None else [])
        for a in self.in_robot + self.in_zoom + self.in_strip:
            a.set_animated(True)

    def update(self, j: int) -> None:
        """Move every moving artist to frame ``j``."""
        self.robot.set_pose(self.config, j)
        k = self.samples[j]
        self.actual_trace.set_data_3d(*self.shown[: k + 1].T)
        self.actual_head.set_data_3d(*self.shown[k:k + 1].T)
        self.numbers[0].set_text(f"{self.t[j]:.2f}")
        if self.desired is not None:
            self.desired_trace.set_data_3d(*self.desired[: k + 1].T)
            self.desired_head.set_data_3d(*self.desired[k:k + 1].T)
            self.numbers[1].set_text(f"{self.err[j]:.3f}")
            self.numbers[2].set_text(f"{self.joint_err[j]:.3f}")
            self.cursor.set_xdata([self.t[j], self.t[j]])

    def draw(self) -> None:
        """Draw the moving artists over the restored background, in a fixed order."""
        from mpl_toolkits.mplot3d.art3d import Poly3DCollection

        for ax, artists in ((self.ax, self.in_robot), (self.zoom, self.in_zoom), (self.strip, self.in_strip)):
            for a in artists:
                if isinstance(a, Poly3DCollection):
                    a.do_3d_projection()
                ax.draw_artist(a)


class AnimationScene:
    """The figure of an animation, its panels and their frames; :meth:`write` renders it to a GIF (and MP4).

    Parameters
    ----------
    recordings : list of RobotRecording
        One panel each, side by side, on one clock (the first recording's span).
    options : AnimationOptions
    title : str, optional
        A line above the panels (the magnification and the playback speed are added to it).
    """

    def __init__(self, recordings: list[RobotRecording], options: AnimationOptions | None = None,
                 title: str | None = None):
        if not recordings:
            raise NothingToAnimate("nothing to animate: no recordings")
        self.recordings = recordings
        self.options = options or AnimationOptions()
        self.title = title
        t = recordings[0].time
        span = float(t[-1] - t[0])
        self.duration = self.options.duration if self.options.duration is not None else min(
            max(span, 1.0 / self.options.fps), MAX_DURATION_S)
        self.n_frames = max(2, int(round(self.duration * self.options.fps)))
        self.speed = span / self.duration if self.duration > 0 else 1.0
        self.samples = [_frame_samples(r.time, self.n_frames) for r in recordings]
        full = [(_fk(r.geometry, r.q, "recorded"), _fk(r.geometry, r.qd, "reference") if r.qd is not None else None)
                for r in recordings]
        # the poses the frames show; the platform centre's paths and error (mm) at every recorded sample
        self.configs = [tuple(_take(c, s) if c is not None else None for c in pair)
                        for pair, s in zip(full, self.samples)]
        self.centres = [tuple(c.centroid if c is not None else None for c in pair) for pair in full]
        self.errors = [np.linalg.norm(c - d, axis=1) * 1000.0 if d is not None else None for c, d in self.centres]
        self.magnify = (self.options.magnify if self.options.magnify is not None
                        else magnification(self.configs, self.errors))
        self.fig = None
        self.panels: list[_Panel] = []

    def build(self, dpi: float) -> None:
        """Make the figure and its panels at ``dpi`` (the still parts drawn on the first frame)."""
        from workbench.batch.run_figures import pyplot

        plt = pyplot()
        if self.fig is not None:
            plt.close(self.fig)
        n = len(self.recordings)
        self.fig = fig = plt.figure(figsize=(6.4 * n, 5.2), dpi=dpi)
        grid = fig.add_gridspec(1, n, left=0.45 / (6.4 * n), right=1 - 0.15 / (6.4 * n), bottom=0.08, top=0.9,
                                wspace=0.12)
        errs = [float(np.max(e)) for e in self.errors if e is not None]
        err_top = 1.1 * max(errs) if errs and max(errs) > 0 else 1.0

        def others(k: int) -> list[tuple]:  # the other panels' error curves, in grey beside each panel's own
            return [(r.time, e, r.label.split(":")[0]) for i, (r, e) in enumerate(zip(self.recordings, self.errors))
                    if i != k and e is not None]

        # the zoom's box: the paths of every panel (desired, and actual with the error magnified), 10 % margin
        paths = [p for c, d in self.centres for p in ((d, d + self.magnify * (c - d)) if d is not None else (c,))]
        lo = np.min([p.min(axis=0) for p in paths], axis=0)
        hi = np.max([p.max(axis=0) for p in paths], axis=0)
        zoom = (0.5 * (lo + hi), np.maximum(0.55 * (hi - lo) * 1000.0, 2.0))
        self.panels = [_Panel(fig, grid[k], r, c, s, m, e, self.magnify, err_top, zoom, others(k))
                       for k, (r, s, c, m, e) in enumerate(zip(self.recordings, self.samples, self.configs,
                                                               self.centres, self.errors))]
        head = [self.title] if self.title else []
        if any(r.qd is not None for r in self.recordings):
            head.append(f"platform error drawn x{self.magnify:g}")
        if abs(self.speed - 1.0) > 1e-6:
            head.append(f"played at {self.speed:.3g}x")
        if head:
            fig.suptitle(" | ".join(head), fontsize=9)

    def draw_frame(self, j: int, background) -> None:
        """Restore the still background and draw frame ``j``'s moving artists into the canvas."""
        canvas = self.fig.canvas
        canvas.restore_region(background)
        for p in self.panels:
            p.update(j)
            p.draw()

    def project(self, panel: int, points) -> np.ndarray:
        """Pixels (x right, y down from the top-left of the frame) of 3D points in a panel, by its axes' projection."""
        from mpl_toolkits.mplot3d import proj3d

        ax = self.panels[panel].ax
        p = np.atleast_2d(np.asarray(points, float))
        x, y, _ = proj3d.proj_transform(p[:, 0], p[:, 1], p[:, 2], ax.get_proj())
        xy = ax.transData.transform(np.column_stack([x, y]))
        height = self.fig.canvas.get_width_height()[1]
        return np.column_stack([xy[:, 0], height - xy[:, 1]])

    def _render(self, gif: Path, mp4: Path | None, dpi: float) -> None:
        pillow, ffmpeg = _writer_classes()
        self.build(dpi)
        writers = []
        try:
            if mp4 is not None:  # first: for H.264 it rounds the figure to even pixels before anything is drawn
                writers.append(ffmpeg(fps=self.options.fps))
                writers[-1].setup(self.fig, mp4, dpi=dpi)
            gw = pillow(fps=self.options.fps)
            gw.setup(self.fig, gif, dpi=dpi)
            writers.append(gw)
            canvas = self.fig.canvas
            canvas.draw()
            background = canvas.copy_from_bbox(self.fig.bbox)
            self.draw_frame(self.n_frames - 1, background)  # the last frame has every colour: the palette
            gw.set_palette_from_canvas()
            for j in range(self.n_frames):
                self.draw_frame(j, background)
                for w in writers:
                    w.grab_frame()
        except BaseException:
            for w in writers:
                w.abort()
            raise
        for w in writers:
            w.finish()

    def write(self, gif: str | Path, mp4: str | Path | None = None) -> AnimationResult:
        """Render every frame into ``gif`` (and ``mp4``), within the size limit; return what was written.

        A GIF over ``options.max_bytes`` is rendered again at a resolution lowered by the ratio (twice at most).
        """
        gif = Path(gif)
        w0, c0 = _time.perf_counter(), _time.process_time()
        dpi = self.options.dpi
        for attempt in range(3):
            self._render(gif, Path(mp4) if mp4 is not None else None, dpi)
            size = gif.stat().st_size
            if size <= self.options.max_bytes:
                break
            dpi = max(20.0, dpi * math.sqrt(self.options.max_bytes / size) * 0.92)
        else:
            gif.unlink()
            raise WorkbenchError(f"animation: {gif.name} stays above {self.options.max_bytes} bytes "
                                 f"({size} at {dpi:.0f} dpi); ask for fewer frames (fps, duration)")
        return AnimationResult(gif, Path(mp4) if mp4 is not None else None, self.n_frames, self.options.fps,
                               self.duration, self.speed, self.magnify, dpi, size,
                               _time.perf_counter() - w0, _time.process_time() - c0, self.samples[0])

    def close(self) -> None:
        """Close the figure."""
        if self.fig is not None:
            from workbench.batch.run_figures import pyplot

            pyplot().close(self.fig)
            self.fig = None


def _canvas_rgba(fig) -> np.ndarray:
    return np.asarray(fig.canvas.buffer_rgba())


@functools.cache
def _writer_classes():
    """matplotlib's Pillow and ffmpeg writers, fed from the canvas as drawn (no redraw per frame)."""
    from matplotlib.animation import FFMpegWriter, PillowWriter
    from PIL import Image

    class BlitPillowWriter(PillowWriter):
        """matplotlib's Pillow writer taking the canvas' buffer as the frame; frames mapped to one palette."""

        palette = None

        def set_palette_from_canvas(self) -> None:
            """The frames' palette: 120 colours of the canvas as it is (median cut), and the markers' own colours.

            The markers are a few pixels of the frame: a median cut could merge their colours into others.
            """
            from matplotlib.colors import to_rgb

            im = Image.fromarray(_canvas_rgba(self.fig)[..., :3])
            adaptive = im.quantize(colors=120, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
            colours = adaptive.getpalette()[: 3 * 120]
            for c in (CENTRE_COLOUR, "tab:red", "black", "white"):
                colours += [round(255 * x) for x in to_rgb(c)]
            self.palette = Image.new("P", (1, 1))
            self.palette.putpalette(colours)

        def grab_frame(self, **savefig_kwargs):
            im = Image.frombuffer("RGBA", self.fig.canvas.get_width_height(), self.fig.canvas.buffer_rgba(),
                                  "raw", "RGBA", 0, 1).convert("RGB")
            self._frames.append(im.quantize(palette=self.palette, dither=Image.Dither.NONE))

        def finish(self):
            # a GIF counts time in hundredths of a second: frame k ends at round(100 (k + 1) / fps) cs, so
            # that 15 fps alternates 70 and 60 ms and keeps its clock
            ends = np.round(np.arange(1, len(self._frames) + 1) * 100.0 / self.fps).astype(int) * 10
            durations = np.diff(ends, prepend=0).tolist()
            self._frames[0].save(self.outfile, save_all=True, append_images=self._frames[1:],
                                 duration=durations, loop=0, optimize=True)
            self._frames = []

        def abort(self) -> None:
            self._frames = []

    class BlitFFMpegWriter(FFMpegWriter):
        """matplotlib's ffmpeg writer taking the canvas' buffer (RGBA) as the frame."""

        def grab_frame(self, **savefig_kwargs):
            self._proc.stdin.write(self.fig.canvas.buffer_rgba())

        def abort(self) -> None:
            self._proc.kill()
            self._proc.communicate()
            Path(self.outfile).unlink(missing_ok=True)

    return BlitPillowWriter, BlitFFMpegWriter


def animate(recordings: list[RobotRecording], gif: str | Path, options: AnimationOptions | None = None,
            title: str | None = None) -> AnimationResult:
    """Render recordings side by side into ``gif`` (and ``animation.mp4`` beside it when asked and ffmpeg is there).

    Parameters
    ----------
    recordings : list of RobotRecording
    gif : path
    options : AnimationOptions, optional
    title : str, optional

    Returns
    -------
    AnimationResult
    """
    options = options or AnimationOptions()
    gif = Path(gif)
    want_mp4 = options.mp4 if options.mp4 is not None else ffmpeg_available()
    if want_mp4 and not ffmpeg_available():
        raise WorkbenchError("animation: an MP4 was asked for, but matplotlib finds no ffmpeg "
                             "(rcParams['animation.ffmpeg_path'])")
    scene = AnimationScene(recordings, options, title)
    try:
        return scene.write(gif, gif.with_suffix(".mp4") if want_mp4 else None)
    finally:
        scene.close()


def animate_run(run_dir: str | Path, scenario_file: str | Path | None = None,
                options: AnimationOptions | None = None) -> AnimationResult:
    """``run_dir/animation.gif`` (and ``.mp4``) of the run whose ``results.csv`` is in ``run_dir``.

    Raises
    ------
    NothingToAnimate
        When the scenario has no robot plant or does not record its slider positions (one line saying so).
    """
    run_dir = Path(run_dir)
    recs = read_run(run_dir, scenario_file)
    return animate(recs, run_dir / "animation.gif", options)
