"""The study's animations: per prototype, test trajectory 1 under Model 1 and Model 2 side by side, from the study's runs.

Each animation (:mod:`workbench.batch.animation`) is made from the runs the
study already made (their ``results.csv`` and ``scenario.toml``: the
plant's recorded slider positions, the poses by forward kinematics), the
first seed that has a Model 1 run of test trajectory 1, Model 2's run of the
same seed beside it on one clock and at one magnification of the platform's
error. Where Model 2 did not run (or failed), its place says so. An
animation whose runs and code did not change since the last report is
reused (``animation_prototypeP.json`` holds what it was made from).
"""

from __future__ import annotations

import base64
import hashlib
import html
import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from workbench.batch.animation import AnimationOptions, NothingToAnimate, animate, read_run
from workbench.study.paper_figures import pick_run
from workbench.study.page import MODEL_LABELS, num_key

__all__ = ["REPORT_ANIMATION", "TRAJECTORY", "AnimationsInProgress", "start_animations", "animations_section"]

#: How the report's animations are made: the defaults (20 fps, the run's 10 s, a magnification chosen per prototype).
REPORT_ANIMATION = AnimationOptions(mp4=False)

#: The test trajectory the report animates.
TRAJECTORY = "1"

#: The code an animation depends on: a change re-renders it.
_CODE = [Path(__file__).resolve(), *(Path(__file__).resolve().parents[1] / "batch" / n
                                    for n in ("animation.py", "robot_drawing.py"))]


def _key(run_dirs: list[Path], labels: list[str], title: str) -> str:
    h = hashlib.sha256(repr((asdict(REPORT_ANIMATION), labels, title)).encode())
    for f in [d / n for d in run_dirs for n in ("results.csv", "scenario.toml")] + _CODE:
        h.update(f.read_bytes())
    return h.hexdigest()


@dataclass(frozen=True)
class _Plan:
    """One prototype's animation: the runs it shows, its files and the key of what it is made from."""

    p: str
    a: Any
    b: Any
    seed: str
    dirs: tuple
    labels: tuple
    title: str
    gif: Path
    meta: Path
    key: str

    def reusable(self) -> dict | None:
        """What the last report wrote for the same runs and code, or None (it is to be rendered)."""
        old = json.loads(self.meta.read_text()) if self.meta.is_file() else {}
        return old if old.get("key") == self.key and self.gif.is_file() else None


def _plan(batch, p: str, out: Path) -> _Plan | str:
    """The plan of prototype ``p``'s animation, or the note that replaces it."""
    a = pick_run(batch, prototype=p, model="complete", trajectory=TRAJECTORY)
    if a is None:
        return f"<p class='note'>Prototype {html.escape(p)}: no ok run of Model 1 on test trajectory {TRAJECTORY}.</p>"
    seed = a.coords.get("seed", "")
    b = pick_run(batch, prototype=p, model="reduced", trajectory=TRAJECTORY, seed=seed)
    runs = out / "runs"
    pairs = [(a, MODEL_LABELS["complete"])] + ([(b, MODEL_LABELS["reduced"])] if b is not None else [])
    dirs = [runs / o.run_id for o, _ in pairs]
    labels = [f"{label}: run {o.run_id}" for o, label in pairs]
    title = f"Prototype {p}, test trajectory {TRAJECTORY}, seed {seed}"
    return _Plan(p, a, b, seed, tuple(dirs), tuple(labels), title, out / f"animation_prototype{p}.gif",
                 out / f"animation_prototype{p}.json", _key(dirs, labels, title))


def _render(plan: _Plan) -> dict:
    """Render a plan's GIF and write what it was made from beside it (``animation_prototypeP.json``)."""
    recs = [r for d, label in zip(plan.dirs, plan.labels) for r in read_run(d, label=label)]
    res = animate(recs, plan.gif, REPORT_ANIMATION, title=plan.title)
    made = {"key": plan.key, "frames": res.frames, "fps": res.fps, "duration_s": res.duration_s,
            "magnify": res.magnify, "size_bytes": res.size_bytes, "render_time_s": res.render_time_s,
            "render_cpu_s": res.render_cpu_s, "dpi": res.dpi}
    plan.meta.write_text(json.dumps(made, indent=1) + "\n")
    return made


def _html(batch, plan: _Plan, made: dict, reused: bool) -> str:
    a, b, p, seed, gif, title = plan.a, plan.b, plan.p, plan.seed, plan.gif, plan.title
    data = base64.b64encode(gif.read_bytes()).decode()
    caption = (f"{title}: {MODEL_LABELS['complete']} (run {a.run_id})"
               + (f" and {MODEL_LABELS['reduced']} (run {b.run_id})" if b is not None else "")
               + f". {made['frames']} frames at {made['fps']:g} fps ({made['duration_s']:.3g} s), the platform's "
               f"deviation from its desired path drawn x{made['magnify']:g} in the zoom; "
               f"{made['size_bytes'] / 1e6:.2f} MB, rendered in {made['render_time_s']:.1f} s "
               f"({made['render_cpu_s']:.1f} s CPU)"
               + (" (reused: its runs did not change)" if reused else "") + f" ({gif.name}).")
    img = f"<img alt='{html.escape(caption)}' src='data:image/gif;base64,{data}'>"
    if b is None:
        want = {"prototype": p, "model": "reduced", "trajectory": TRAJECTORY, "seed": seed}
        failed = next((o for o in batch.outcomes if all(o.coords.get(k) == v for k, v in want.items())), None)
        why = (f"its run {failed.run_id} failed: {failed.error}" if failed is not None and failed.status != "ok"
               else "the study has no run of it")
        img = (f"<div style='display:flex;gap:12px;align-items:center'>{img}<p class='note' style='max-width:"
               f"420px'>{MODEL_LABELS['reduced']} did not run for prototype {html.escape(p)} on test trajectory "
               f"{TRAJECTORY}, seed {html.escape(seed)}: {html.escape(why)}.</p></div>")
    return f"<h3>Prototype {html.escape(p)}</h3><figure>{img}<figcaption>{html.escape(caption)}</figcaption></figure>"


_HEAD = ["<h2>Animations: test trajectory 1, Model 1 against Model 2</h2>",
         "<p>The robot at its recorded pose (forward kinematics of the plant's slider positions, the drawing of "
         "Fig. 4), the platform centre's desired path (black) and actual path (red) in a zoom, the actual path's "
         "deviation from the desired one magnified by the factor stated, and the platform's error over the run "
         "below.</p>"]


class AnimationsInProgress:
    """The report's animations rendered in worker processes while the rest of the report is written.

    :func:`start_animations` makes it; :meth:`section` waits for the renders
    and returns the section's HTML (what :func:`animations_section` returns).
    A prototype whose animation cannot be made says why, as there.
    """

    def __init__(self, batch, protos: list[str], out: Path, workers: int):
        import concurrent.futures as cf
        import multiprocessing as mp

        self._batch, self._pool = batch, None
        self._items: list[Any] = []  # a note (str), or (plan, what it was made from / its future / None)
        for p in sorted(protos, key=num_key):
            try:
                plan = _plan(batch, p, Path(out))
            except NothingToAnimate as exc:
                self._items.append(f"<p class='note'>Prototype {html.escape(p)}: {html.escape(str(exc))}.</p>")
                continue
            if isinstance(plan, str):
                self._items.append(plan)
                continue
            made = plan.reusable()
            if made is not None:
                self._items.append((plan, made))
                continue
            if self._pool is None and workers > 0:
                self._pool = cf.ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"))
            self._items.append((plan, self._pool.submit(_render, plan) if self._pool is not None else None))

    def section(self) -> str:
        """The section's HTML, once every render has finished."""
        parts = list(_HEAD)
        try:
            for item in self._items:
                if isinstance(item, str):
                    parts.append(item)
                    continue
                plan, made = item
                reused = isinstance(made, dict)
                try:
                    if made is None:
                        made = _render(plan)
                    elif not reused:
                        made = made.result()
                except NothingToAnimate as exc:
                    parts.append(f"<p class='note'>Prototype {html.escape(plan.p)}: {html.escape(str(exc))}.</p>")
                    continue
                parts.append(_html(self._batch, plan, made, reused))
        finally:
            self.close()
        return "".join(parts)

    def close(self) -> None:
        """Stop the workers (a render not started is not started)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None


def start_animations(batch, protos: list[str], out: Path, workers: int = 2) -> AnimationsInProgress:
    """Start rendering the report's animations in ``workers`` processes (0: in this one, when asked for the section).

    An animation whose runs and code did not change since the last report is reused, and needs no worker.
    """
    return AnimationsInProgress(batch, protos, out, workers)


def animations_section(batch, protos: list[str], out: Path) -> str:
    """The report's section of animations: one per prototype (a prototype that cannot be animated says why)."""
    return start_animations(batch, protos, out, workers=0).section()
