"""File parameters of the workbench's FMUs: a relative path names a file in the FMU's own resources first.

An exported SSP archive (:mod:`workbench.cosim.ssp_export`) puts each file a scenario
passes to one of the workbench's FMUs (a prototype, a trajectory, a model)
into that FMU's own ``resources/files/`` and sets the parameter to the path
relative to the resources folder. The FMU then finds it wherever the host
extracts the FMU and whatever its working directory, which is what makes
the archive self-contained. Absolute paths, and relative paths with no such
file in the resources, are used as they are (relative to the working
directory, as before).
"""

from __future__ import annotations

import os

__all__ = ["resolve_file"]


def resolve_file(value: str, resources: str | os.PathLike | None) -> str:
    """The path an FMU opens for a file parameter ``value``.

    Parameters
    ----------
    value : str
        The parameter's value (a path; or a name such as ``"2"`` that is no file).
    resources : path-like or None
        The FMU's extracted resources folder (pythonfmu's ``resources``).

    Returns
    -------
    str
        ``resources/value`` when ``value`` is relative and that file exists, else ``value``.
    """
    text = str(value).strip()
    if text and resources and not os.path.isabs(text):
        candidate = os.path.join(os.fspath(resources), text)
        if os.path.exists(candidate):
            return candidate
    return text
