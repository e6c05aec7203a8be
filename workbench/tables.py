"""Results as tables and figures: the optional pandas behind every ``to_pandas()`` and the axes of ``plot()``.

pandas is not a dependency of the workbench: :func:`require_pandas` imports it
when a ``to_pandas()`` is called and otherwise says how to install it.
"""

from __future__ import annotations

__all__ = ["require_pandas", "axes"]


def require_pandas():
    """The :mod:`pandas` module; :class:`ImportError` naming the missing package if it is not installed."""
    try:
        import pandas
    except ImportError as exc:
        raise ImportError("to_pandas() needs pandas, which the workbench does not install: "
                          "pip install pandas") from exc
    return pandas


def axes(ax=None, figsize: tuple[float, float] = (6.4, 4.0)):
    """``ax``, or the axes of a new matplotlib figure of ``figsize`` (inches)."""
    if ax is not None:
        return ax
    import matplotlib.pyplot as plt

    return plt.figure(figsize=figsize).add_subplot()
