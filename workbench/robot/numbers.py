"""The number types the generic laws run on: the elementary functions of floats and of numpy arrays.

The laws of :mod:`workbench.robot.friction`, :mod:`workbench.robot.closed_form`
and :mod:`workbench.control.laws` take an ``ops`` namespace with ``sin``,
``cos``, ``sqrt``, ``abs``, ``exp``, ``pow``, ``max`` and ``clip1``:
:data:`FLOAT` for one sample of Python floats, :data:`NUMPY` for arrays, or a
:class:`~workbench.robot.tracer.Tape` to record them as generated code.
``max(a, b)`` is ``a`` unless ``b > a`` (Python's :func:`max`);
``clip1(x)`` is ``x`` clipped to ``[-1, 1]``.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np

__all__ = ["FLOAT", "NUMPY"]

#: Python floats, one sample (the C math library through :mod:`math`).
FLOAT = SimpleNamespace(
    sin=math.sin, cos=math.cos, sqrt=math.sqrt, abs=abs, exp=math.exp, pow=pow, max=max,
    clip1=lambda x: 1.0 if x > 1.0 else (-1.0 if x < -1.0 else x),
)

#: numpy arrays, element by element (broadcasting).
NUMPY = SimpleNamespace(
    sin=np.sin, cos=np.cos, sqrt=np.sqrt, abs=np.abs, exp=np.exp, pow=np.power, max=np.maximum,
    clip1=lambda x: np.clip(x, -1.0, 1.0),
)
