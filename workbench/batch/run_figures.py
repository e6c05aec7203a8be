"""Figures of a batch's runs for its reports: PNG bytes, the run to show, the joint-error plot, and figures that fail loudly.

Both the generic batch report (:mod:`.report`) and the paper's study
(:mod:`workbench.study.study_report`) draw through these. :func:`drawn` runs one
figure's function: a figure that cannot be made becomes a note naming the
reason, in the report and on stderr, and the rest of the report (its data
first) is still written.
"""

from __future__ import annotations

import io
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

__all__ = ["Drawn", "pyplot", "png_bytes", "first_ok_run", "joint_error_png", "drawn", "read_results_csv"]

log = logging.getLogger(__name__)


def pyplot():
    """:mod:`matplotlib.pyplot` on the non-interactive Agg backend (reports are written without a display)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def png_bytes(fig, dpi: int = 110) -> bytes:
    """The figure as PNG bytes (tight bounding box); the figure is closed."""
    plt = pyplot()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
    plt.close(fig)
    return buf.getvalue()


def read_results_csv(path: str | Path) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Read a run's ``results.csv``: time and a dict of columns."""
    with open(path) as fh:
        header = fh.readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    cols = {n: data[:, k] for k, n in enumerate(header)}
    return cols.pop("time"), cols


def first_ok_run(outcomes, defaults: dict[str, str] | None = None, **want: str) -> Any:
    """The first run with status ok whose coordinates equal ``want`` (an axis it lacks reads as ``defaults``'), or None."""
    defaults = defaults or {}
    for o in outcomes:
        if o.status == "ok" and all(o.coords.get(k, defaults.get(k, "")) == v for k, v in want.items()):
            return o
    return None


def joint_error_png(out_dir: Path, runs: list[tuple[Any, str, str | None]], title: str,
                    joint: int = 1) -> bytes:
    """Fig. 9's plot: ``|q - qd|`` of one joint over time (mm) for each ``(run, label, colour)``, from its results.csv."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(13, 4))
    for o, label, color in runs:
        t, cols = read_results_csv(Path(out_dir) / "runs" / o.run_id / "results.csv")
        ax.plot(t, np.abs(cols[f"plant.q{joint}"] - cols[f"traj.qd{joint}"]) * 1000, lw=1, color=color, label=label)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(f"|q{joint} - qd{joint}| (mm)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title, fontsize=10)
    return png_bytes(fig)


@dataclass(frozen=True)
class Drawn:
    """A figure for a report, or why there is none.

    Attributes
    ----------
    png : bytes, list of bytes or None
        The image(s); None when there is nothing to show or the figure failed.
    caption : str
        The caption, or the reason there is no figure.
    failed : bool
        The figure's code raised (the caption names the exception).
    """

    png: bytes | list[bytes] | None
    caption: str
    failed: bool = False


def drawn(title: str, make: Callable[[], tuple[bytes | list[bytes] | None, str]]) -> Drawn:
    """Run ``make()`` (returning ``(png or None, caption)``); an exception becomes a failed :class:`Drawn`, logged as a warning."""
    try:
        png, caption = make()
    except Exception as exc:  # one figure must not cost the report: say why, keep going
        reason = f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}".rstrip(": ")
        log.warning("report: %s: not drawn (%s)", title, reason)
        return Drawn(None, f"Not drawn: {reason}.", failed=True)
    return Drawn(png, caption)
