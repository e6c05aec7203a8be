"""Which implementation of the workbench's FMUs the study's runs used (native C or Python), for its report."""

from __future__ import annotations

import html
import json
from pathlib import Path

__all__ = ["implementation_counts", "implementation_paragraph"]


def implementation_counts(batch) -> dict[str, dict[str, int]]:
    """FMU name -> {"native": runs, "python": runs}, from each run's ``summary.json`` (``implementations``)."""
    counts: dict[str, dict[str, int]] = {}
    for o in batch.outcomes:
        path = Path(batch.out_dir) / "runs" / o.run_id / "summary.json"
        try:
            used = json.loads(path.read_text()).get("implementations") or {}
        except (OSError, ValueError):
            continue
        for name, impl in used.items():
            counts.setdefault(name, {}).setdefault(impl, 0)
            counts[name][impl] += 1
    return counts


def implementation_paragraph(batch) -> str:
    """One HTML paragraph: per FMU, in how many runs its native (C) or its Python form ran."""
    counts = implementation_counts(batch)
    if not counts:
        return ""
    parts = []
    for name in sorted(counts):
        c = counts[name]
        parts.append(f"<code>{html.escape(name)}</code> " + ", ".join(f"{k} in {v}" for k, v in sorted(c.items())))
    return ("<p>FMUs (native C where a compiler was there, bit for bit the Python FMUs' floats; "
            "<code>WORKBENCH_FMUS=python</code> runs the Python ones): " + "; ".join(parts) + " runs.</p>")
