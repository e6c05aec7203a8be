"""The pieces of the study's HTML report: labels, number formats, tables, embedded figures, the style and the footer.

Paths are shown relative to the repository (:func:`relative`), never as the
machine's absolute paths.
"""

from __future__ import annotations

import base64
import csv
import datetime
import html
import math
from pathlib import Path

__all__ = ["MODEL_LABELS", "MODEL_ORDER", "REPO", "num_key", "fmt", "relative", "img", "table", "write_table_csv", "CSS",
           "footer"]

MODEL_LABELS = {"complete": "Model 1 (complete)", "reduced": "Model 2 (relevant)",
                "consistent": "Model 3 (ours: Model 1 made consistent)",
                "complete-simp": "Model 1, symmetry ties", "reduced-simp": "Model 2, symmetry ties",
                "consistent-simp": "Model 3, symmetry ties",
                "true": "PD+ true model", "true-linear": "PD+ true parameters, linear friction", "pd": "PD",
                "complete-reid": "Model 1 identified without the effect",
                "reduced-reid": "Model 2 identified without the effect"}

MODEL_ORDER = ("complete", "reduced", "consistent", "complete-simp", "reduced-simp", "consistent-simp", "true",
               "true-linear", "pd", "complete-reid", "reduced-reid")

REPO = Path(__file__).resolve().parents[2]


def num_key(text: str):
    try:
        return (0, float(text), "")
    except ValueError:
        return (1, 0.0, text)


def fmt(v, digits: int = 4) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return f"{v:.{digits}g}"


def relative(path: Path) -> str:
    """A path as the report may show it: relative to the repository, else its name."""
    try:
        return str(Path(path).resolve().relative_to(REPO))
    except ValueError:
        return Path(path).name


def img(png: bytes | None, caption: str, name: str, out: Path, scale: float = 1.0) -> str:
    """A figure embedded in the page (and written as ``out/name``).

    The image is shown at its own size divided by ``scale`` (2 for a figure
    rendered at twice the resolution it is shown at), never wider than the page.
    """
    if png is None:
        return f"<p class='note'>{html.escape(caption)}</p>"
    (out / name).write_bytes(png)
    width = int.from_bytes(png[16:20], "big") if png[12:16] == b"IHDR" else 0  # the PNG header's pixel width
    style = f" style='width: {width / scale:.0f}px'" if width and scale != 1.0 else ""
    return (f"<figure><img alt='{html.escape(caption)}'{style} "
            f"src='data:image/png;base64,{base64.b64encode(png).decode()}'>"
            f"<figcaption>{html.escape(caption)} ({html.escape(name)})</figcaption></figure>")


def table(header: list[str], rows: list[list[str]], left: int = 1) -> str:
    h = "".join(f"<th class='{'l' if k < left else ''}'>{html.escape(x)}</th>" for k, x in enumerate(header))
    body = "".join("<tr>" + "".join(f"<td class='{'l' if k < left else ''}'>{html.escape(x)}</td>"
                                    for k, x in enumerate(r)) + "</tr>" for r in rows)
    return f"<div class='wrap'><table><tr>{h}</tr>{body}</table></div>"


def write_table_csv(path: Path, header: list[str], rows: list[list[str]]) -> None:
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(header)
        w.writerows(rows)


CSS = """
body { font-family: system-ui, -apple-system, 'Segoe UI', sans-serif; margin: 24px auto; max-width: 1240px;
       color: #222; line-height: 1.45; padding: 0 16px; }
h1 { font-size: 1.6em; margin-bottom: 0.2em; } h2 { font-size: 1.25em; margin-top: 1.8em;
       border-bottom: 1px solid #ddd; padding-bottom: 4px; } h3 { font-size: 1.05em; }
table { border-collapse: collapse; margin: 8px 0 12px 0; font-size: 0.8em; }
.wrap { overflow-x: auto; max-width: 100%; }
th, td { border: 1px solid #ccc; padding: 3px 7px; text-align: right; vertical-align: top; }
th { background: #f0f3f7; } td.l, th.l { text-align: left; }
.note { color: #555; font-size: 0.9em; } figure { margin: 10px 0 18px 0; }
img { max-width: 100%; height: auto; border: 1px solid #eee; }
figcaption { color: #555; font-size: 0.85em; }
@media (max-width: 900px) { body { padding: 0 8px; } table { font-size: 0.72em; } th, td { padding: 2px 4px; } }
ul.keeps { font-size: 0.8em; padding-left: 1.4em; } ul.keeps li { overflow-wrap: anywhere; }
.verdicts { display: flex; gap: 12px; flex-wrap: wrap; }
.verdict { flex: 1 1 340px; border: 2px solid #999; border-radius: 6px; padding: 4px 14px; }
.verdict h3 span { text-transform: uppercase; letter-spacing: 0.05em; }
.confirmed { border-color: #17702a; } .confirmed h3 span { color: #17702a; }
.refuted { border-color: #b00020; } .refuted h3 span { color: #b00020; }
.inconclusive { border-color: #b36b00; } .inconclusive h3 span { color: #b36b00; }
.why { background: #fbf6ec; padding: 4px 8px; } footer { margin-top: 2.5em; color: #666; font-size: 0.85em;
       border-top: 1px solid #ddd; padding-top: 8px; }
"""


def footer() -> str:
    import importlib.metadata as md
    import subprocess

    try:
        commit = subprocess.run(["git", "-C", str(REPO), "rev-parse", "--short", "HEAD"], capture_output=True,
                                text=True, timeout=5).stdout.strip() or "unknown"
        dirty = subprocess.run(["git", "-C", str(REPO), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=5).stdout.strip()
        commit += " (with local changes)" if dirty else ""
    except (OSError, subprocess.SubprocessError):
        commit = "unknown"
    vers = []
    for pkg in ("workbench", "numpy", "scipy", "exudyn", "fmpy", "pythonfmu", "cvxpy", "clarabel", "matplotlib"):
        try:
            vers.append(f"{pkg} {md.version(pkg)}")
        except md.PackageNotFoundError:
            vers.append(f"{pkg} absent")
    date = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    return (f"<footer>Commit {html.escape(commit)}; {html.escape(', '.join(vers))}; written {date}.</footer>")
