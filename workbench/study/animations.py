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
from dataclasses import asdict
from pathlib import Path

from workbench.batch.animation import AnimationOptions, NothingToAnimate, animate, read_run
from workbench.study.paper_figures import pick_run
from workbench.study.page import MODEL_LABELS, num_key

__all__ = ["REPORT_ANIMATION", "TRAJECTORY", "animations_section"]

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


def _one(batch, p: str, out: Path) -> str:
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
    gif, meta = out / f"animation_prototype{p}.gif", out / f"animation_prototype{p}.json"
    key = _key(dirs, labels, title)
    old = json.loads(meta.read_text()) if meta.is_file() else {}
    if old.get("key") == key and gif.is_file():
        made, reused = old, True
    else:
        recs = [r for d, label in zip(dirs, labels) for r in read_run(d, label=label)]
        res = animate(recs, gif, REPORT_ANIMATION, title=title)
        made = {"key": key, "frames": res.frames, "fps": res.fps, "duration_s": res.duration_s,
                "magnify": res.magnify, "size_bytes": res.size_bytes, "render_time_s": res.render_time_s,
                "render_cpu_s": res.render_cpu_s, "dpi": res.dpi}
        meta.write_text(json.dumps(made, indent=1) + "\n")
        reused = False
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


def animations_section(batch, protos: list[str], out: Path) -> str:
    """The report's section of animations: one per prototype (a prototype that cannot be animated says why)."""
    parts = ["<h2>Animations: test trajectory 1, Model 1 against Model 2</h2>",
             "<p>The robot at its recorded pose (forward kinematics of the plant's slider positions, the drawing of "
             "Fig. 4), the platform centre's desired path (black) and actual path (red) in a zoom, the actual path's "
             "deviation from the desired one magnified by the factor stated, and the platform's error over the run "
             "below.</p>"]
    for p in sorted(protos, key=num_key):
        try:
            parts.append(_one(batch, p, Path(out)))
        except NothingToAnimate as exc:
            parts.append(f"<p class='note'>Prototype {html.escape(p)}: {html.escape(str(exc))}.</p>")
    return "".join(parts)
