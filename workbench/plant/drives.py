"""The drives' current-sensor offsets in the loop: a drive produces its force command less its sensor's offset.

Why the offset sits here, on physical grounds. A servo drive's current loop
regulates the *measured* current to the command. A current sensor with an
offset ``o`` (Hall-effect sensors keep about 1 % of rated current after the
power-up calibration, models/prototypes/*.toml) reads ``i + o``, so the loop
settles where ``i + o`` equals the command: the motor produces the command
less the offset, and the force logged from the sensor is the command, which
is the produced force plus the offset. The identification sees the logged
force (:func:`workbench.experiments.measurement.drive_readings`: applied
force plus offset); the loop sees the produced force (this module: command
less offset). One sensor, one offset, both sides, per drive and seed (the
same drives identify and control).

The other reading, estimating the offset as a parameter, is not open on
this robot: the rails are vertical, so a constant force per drive lies in
the span of that slider's gravity (``m_i g``) and inertia (``(m_i + J_i)
ddq_i``) columns, and the identification cannot tell it from them. It is
absorbed in ``m_i`` and ``J_i`` (``+o / g`` and ``-o / g``), exactly; used
through the same drives, that model commands ``o`` more, which the drive
takes off again.

A drives file (TOML, SI units) holds one offset per drive::

    current_offset = [12.1, -3.4, 7.9]   # N: produced force = command - offset

The study writes one beside each identification's models (the offsets the
measurement chain drew for that seed); the plant FMU's ``drives``
parameter reads it (empty: ideal drives).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from workbench.errors import ModelFileError
from workbench.inputs import a_value, read_toml

__all__ = ["load_drive_offsets", "save_drive_offsets"]


def load_drive_offsets(path: str | Path) -> np.ndarray:
    """The three current-sensor offsets (N) of a drives file; :class:`~workbench.errors.ModelFileError` when bad."""
    path = Path(path)
    data = read_toml(path, "drives file", ModelFileError)
    for k in data:
        if k != "current_offset":
            raise ModelFileError(path, k, "a known key (current_offset); is it misspelt?")
    v = data.get("current_offset")
    if (not isinstance(v, list) or len(v) != 3
            or not all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in v)):
        raise ModelFileError(path, "current_offset", f"expected three finite forces in N (one per drive), got {a_value(v)}")
    return np.array(v, dtype=float)


def save_drive_offsets(path: str | Path, offsets, header: str = "") -> Path:
    """Write a drives file that :func:`load_drive_offsets` reads back exactly."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    lines = [f"# {line}" for line in header.splitlines()] if header else []
    lines.append("current_offset = [" + ", ".join(repr(float(x)) for x in offsets) + "]  # N: produced = command - offset")
    path.write_text("\n".join(lines) + "\n")
    return path
