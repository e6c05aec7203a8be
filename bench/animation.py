"""Benchmark of run animations: render time and size of 10 s of a run at 20 frames per second.

Run ``python bench/animation.py [--run DIR] [--panels N]``. The reference
workload of the issue is one panel, 10 s of a run recorded at 200 Hz (the
study's runs), 20 fps: 200 frames of 512 x 416 pixels (80 dpi). With
``--run DIR`` the recording is that run's folder (``results.csv`` and
``scenario.toml``, e.g. ``runs/paper/runs/<id>``); without it, test
trajectory 1 on Prototype 1 with a deterministic sub-millimetre error added
(the drawing's cost does not depend on the values).

Rows: the whole :func:`workbench.batch.animation.animate` (wall and CPU time,
the GIF's size), then where the time goes (the figure and its still
background once; per frame: the moving artists drawn over the restored
background, the frame taken from the canvas and mapped to the palette; the
GIF written), and, for comparison, one frame drawn the way matplotlib's
``Animation.save`` does it (the whole figure redrawn). The 1-minute load
average and the reference workloads (bench/calibrate.py) are printed first:
figures from a loaded host are slower than a quiet one's. Nothing is
asserted.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np

__all__ = ["synthetic_recording", "main"]

ROOT = Path(__file__).resolve().parents[1]


def synthetic_recording():
    """Test trajectory 1 on Prototype 1 over 10 s at 200 Hz, with a smooth error of 0.1 mm per joint."""
    from workbench.batch.animation import RobotRecording
    from workbench.robot import load_prototype
    from workbench.robot.trajectory import load_trajectory

    tr = load_trajectory(ROOT / "scenarios" / "trajectories" / "test_1.toml")
    t = np.arange(2001) * 0.005
    qd = tr.evaluate(t)[0].T
    q = qd + 1e-4 * np.sin(np.outer(t, [3.0, 5.0, 7.0]))
    return RobotRecording("test trajectory 1 (synthetic error)", load_prototype(1).geometry, t, q, qd)


def _timed(fn):
    w, c = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - w, time.process_time() - c


def main(argv: list[str] | None = None) -> None:
    """Print the figures."""
    from calibrate import calibration_line

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", default=None, help="a run's folder (results.csv, scenario.toml)")
    ap.add_argument("--panels", type=int, default=1, help="the recording side by side this many times")
    ap.add_argument("--fps", type=float, default=20.0)
    args = ap.parse_args(argv)

    print(f"load average (1 min): {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    print(calibration_line())
    from workbench.batch import animation as an

    recs = an.read_run(args.run) if args.run else [synthetic_recording()]
    recs = recs[:1] * args.panels
    opts = an.AnimationOptions(fps=args.fps, duration=min(10.0, float(recs[0].time[-1] - recs[0].time[0])),
                               mp4=False)
    with tempfile.TemporaryDirectory() as tmp:
        r, wall, cpu = _timed(lambda: an.animate(recs, Path(tmp) / "a.gif", opts))
        print(f"animate: {r.frames} frames at {r.fps:g} fps, {args.panels} panel(s), {r.dpi:g} dpi: "
              f"{wall:.2f} s wall, {cpu:.2f} s CPU; GIF {r.size_bytes / 1e6:.3f} MB "
              f"(platform error drawn x{r.magnify:g})")

        # where the time goes
        pillow, _ = an._writer_classes()
        scene = an.AnimationScene(recs, opts)
        _, t_build, _ = _timed(lambda: scene.build(opts.dpi))
        writer = pillow(fps=opts.fps)
        writer.setup(scene.fig, Path(tmp) / "b.gif", dpi=opts.dpi)
        canvas = scene.fig.canvas
        bg, t_bg, _ = _timed(lambda: (canvas.draw(), canvas.copy_from_bbox(scene.fig.bbox))[1])
        scene.draw_frame(scene.n_frames - 1, bg)
        writer.set_palette_from_canvas()
        t_draw = t_grab = 0.0
        for j in range(scene.n_frames):
            _, w, _ = _timed(lambda: scene.draw_frame(j, bg))
            t_draw += w
            _, w, _ = _timed(writer.grab_frame)
            t_grab += w
        _, t_save, _ = _timed(writer.finish)
        n = scene.n_frames
        print(f"  figure and panels {t_build:.2f} s, still background {t_bg:.2f} s; per frame: moving artists "
              f"{1000 * t_draw / n:.1f} ms, frame to palette {1000 * t_grab / n:.1f} ms; GIF written {t_save:.2f} s")
        reps = 5
        _, w, _ = _timed(lambda: [canvas.draw() for _ in range(reps)])
        print(f"  for comparison, the whole figure redrawn (as Animation.save does per frame): "
              f"{1000 * w / reps:.1f} ms per frame")
        scene.close()


if __name__ == "__main__":
    main()
