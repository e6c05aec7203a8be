"""What a controller export asks for, and that request checked and loaded.

:class:`ControllerExport` is the request (variant, model file, gains,
prototype, friction compensation); :func:`resolve_export` checks it and
loads the model and the prototype into the workbench's
:class:`~workbench.control.spec.ControllerSpec`, the one configuration both
exports (:mod:`workbench.fmu.portable_export`, :mod:`workbench.fmu.native_export`)
and the workbench's own controller (:func:`workbench_controller`) run.
:func:`writable_output` checks an output file before anything is built.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

from workbench.errors import ModelFileError, WorkbenchError

__all__ = ["DEFAULT_GAINS", "ControllerExport", "ResolvedExport", "resolve_export", "workbench_controller",
           "writable_output"]

#: Default gains (Kp, Kd) per variant: the paper's 250 N/mm and 25 N s/mm for PD and PD+;
#: per unit mass (1/s^2, 1/s) for computed torque (a critically damped 50 rad/s).
DEFAULT_GAINS = {"pd": (2.5e5, 2.5e4), "pdplus": (2.5e5, 2.5e4), "computed_torque": (2500.0, 100.0)}


@dataclass(frozen=True)
class ControllerExport:
    """What to export.

    Attributes
    ----------
    variant : str
        ``pd``, ``pdplus`` or ``computed_torque``.
    model : Path or None
        Dynamic model file (required except for ``pd``, which uses none).
    kp, kd : tuple of 3 floats or None
        Gains per joint; None: :data:`DEFAULT_GAINS`.
    prototype : str or None
        Prototype whose geometry the controller uses; default: the model's ``prototype``
        (``pd``: prototype 1's geometry, unused by the law but exposed).
    friction : str
        Friction compensation: ``"model"`` (the model's ``Fc, Fv`` columns) or ``"none"``;
        the prototype's own law (``"prototype"``) is not exported.
    """

    variant: str
    model: Path | None = None
    kp: tuple[float, float, float] | None = None
    kd: tuple[float, float, float] | None = None
    prototype: str | None = None
    friction: str = "model"


def _positive_gains(values, name: str, n: int = 3) -> tuple[float, ...]:
    vals = tuple(float(v) for v in values)
    if len(vals) == 1:
        vals = vals * n
    if len(vals) != n:
        raise WorkbenchError(f"--{name}: {n} gains (one per joint) or one for all, got {len(vals)}")
    for v in vals:
        if not (math.isfinite(v) and v > 0):
            raise WorkbenchError(f"--{name}: positive finite gains, got {v!r}")
    return vals


@dataclass(frozen=True)
class ResolvedExport:
    """An export request checked and loaded: the workbench's controller spec and the prototype.

    Attributes
    ----------
    spec : ControllerSpec
        Variant, gains, the loaded model and the friction compensation.
    prototype : Prototype
        The prototype whose geometry the controller uses.
    """

    spec: object
    prototype: object


def resolve_export(export: ControllerExport) -> ResolvedExport:
    """Check an export request and load its model and prototype.

    Raises
    ------
    WorkbenchError
        For a model that does not fit the variant, gains that are not positive, or a friction
        compensation that cannot be exported; one line each.
    """
    from workbench.control.spec import VARIANTS, ControllerSpec
    from workbench.robot import load_prototype
    from workbench.robot.dynamic_model import load_model

    v = export.variant
    if v not in VARIANTS:
        raise WorkbenchError(f"--variant: one of {', '.join(VARIANTS)}, got {v!r}")
    if export.friction not in ("model", "none"):
        raise WorkbenchError(f"--friction: 'model' (the model's Fc, Fv columns) or 'none', got {export.friction!r} "
                             "(the prototype's own friction law is not exported)")
    model = None
    if v == "pd":
        if export.model is not None:
            raise WorkbenchError(f"{export.model}: --model: no model for variant pd (PD uses none); "
                                 "leave --model out or choose pdplus or computed_torque")
    else:
        if export.model is None:
            raise WorkbenchError(f"--model: a dynamic model file (models/identified/...) for variant {v}")
        # one parameter per regressor column: a simplified model (tied legs) multiplies weighted sums of
        # columns, which both exports (and their theta_<key> parameters) express column by column
        model = load_model(export.model).expanded()
        if not model.prototype and export.prototype is None:
            raise ModelFileError(export.model, "prototype", "the prototype whose geometry the model is for "
                                 "(or give --prototype)")
    dk, dd = DEFAULT_GAINS[v]
    kp = _positive_gains(export.kp if export.kp is not None else (dk,), "kp")
    kd = _positive_gains(export.kd if export.kd is not None else (dd,), "kd")
    proto_name = export.prototype or (model.prototype if model is not None else "1")
    try:
        proto = load_prototype(proto_name)
    except WorkbenchError as exc:
        where = f"{export.model}: prototype" if model is not None and export.prototype is None else "--prototype"
        raise WorkbenchError(f"{where}: a prototype whose geometry the controller uses ({exc})") from None
    if model is not None:  # a model that cannot be physical is refused where it enters
        from workbench.robot.physical import physical_problem

        problem, _ = physical_problem(model, proto.geometry)
        if problem:
            raise ModelFileError(export.model, None, problem)
    return ResolvedExport(ControllerSpec(v, kp, kd, model, export.friction), proto)


def workbench_controller(export: ControllerExport):
    """The workbench's own :class:`~workbench.control.controller.Controller` an export runs (for comparisons)."""
    from workbench.control.controller import Controller

    r = resolve_export(export)
    return Controller(r.spec, r.prototype.geometry)


def writable_output(path: Path) -> Path:
    """``path`` if it names a ``.fmu`` file that can be written (one-line error otherwise)."""
    path = Path(path)
    if "\0" in str(path):
        raise WorkbenchError(f"{str(path)!r}: -o: an output file path without NUL characters")
    if path.suffix != ".fmu":
        raise WorkbenchError(f"{path}: -o: an output file name ending in .fmu")
    parent = path.resolve().parent
    if not parent.is_dir():
        raise WorkbenchError(f"{path}: -o: an output path in an existing folder ({parent} does not exist)")
    if path.is_dir() or not os.access(parent, os.W_OK) or (path.exists() and not os.access(path, os.W_OK)):
        raise WorkbenchError(f"{path}: -o: a writable output file")
    from workbench.output_dirs import check_output_file

    check_output_file(path, "-o output file")  # a read-only mount, a device: found before the export
    return path
