"""A controller from FMU-style settings: load the prototype and model, pick or design the gains, report margins.

The controller FMU (and any other front end) describes a controller with
plain :class:`ControllerSettings` (strings, numbers, a flag).
:func:`prepare` validates them and loads the files (done at FMU
initialisation, so a bad setting fails before the first step);
:func:`linearise` then fixes the gains at the start pose ``q0`` (designed
from ``bandwidth_hz`` and ``damping`` when ``bandwidth_hz > 0``, else the
given ``Kp``, ``Kd``) and computes the linearised loops' stability margins
for the communication step, returning a :class:`ControllerSetup` with the
running :class:`~workbench.control.controller.Controller`.

Models: ``"true"`` is the prototype's own parameters
(:func:`workbench.robot.model.true_model`) with the prototype's own friction
law as compensation (exact, also for Stribeck and revolute friction);
anything else is the path of a model file (:func:`workbench.robot.model.load_model`),
compensated with its own ``Fc, Fv`` columns.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from workbench.control.controller import Controller
from workbench.control.gains import GainDesign, JointMargins, design_gains, loop_margins, loop_mass
from workbench.control.spec import VARIANTS, ControllerError, ControllerSpec, as_gain_vector
from workbench.errors import WorkbenchError
from workbench.robot.model import DynamicModel, load_model, true_model
from workbench.robot.prototype import Prototype, load_prototype

__all__ = ["ControllerSettings", "Prepared", "ControllerSetup", "prepare", "linearise"]


@dataclass(frozen=True)
class ControllerSettings:
    """Plain settings of a controller (as the FMU's parameters carry them).

    Attributes
    ----------
    variant : str
        ``"pd"``, ``"pdplus"`` or ``"computed_torque"``.
    kp, kd : tuple of 3 floats
        Gains (see :mod:`workbench.control.spec` for units); ignored when
        ``bandwidth_hz > 0``.
    model : str
        ``"true"`` or the path of a model TOML file.
    prototype : str
        ``"1"``, ``"2"``, ``"3"`` or the path of a prototype file (geometry, and
        the parameters of the ``"true"`` model).
    friction_compensation : bool
    bandwidth_hz, damping : float
        Designed gains when ``bandwidth_hz > 0``.
    """

    variant: str = "pdplus"
    kp: tuple[float, float, float] = (2.5e5, 2.5e5, 2.5e5)
    kd: tuple[float, float, float] = (2.5e4, 2.5e4, 2.5e4)
    model: str = "true"
    prototype: str = "1"
    friction_compensation: bool = True
    bandwidth_hz: float = 0.0
    damping: float = 1.0


@dataclass(frozen=True)
class Prepared:
    """Validated settings with the prototype and model loaded."""

    settings: ControllerSettings
    prototype: Prototype
    model: DynamicModel
    friction: str


@dataclass(frozen=True)
class ControllerSetup:
    """What :func:`linearise` decided, and the running controller.

    Attributes
    ----------
    controller : Controller
    spec : ControllerSpec
    q0 : tuple of 3 floats
        Linearisation pose (m).
    masses : tuple of 3 floats
        ``m_j`` of the linearised loops.
    design : GainDesign or None
        When the gains were designed.
    margins : tuple of JointMargins
        Of the ZOH-sampled loops at the communication step.
    margins_continuous : tuple of JointMargins
    """

    controller: Controller
    spec: ControllerSpec
    q0: tuple[float, float, float]
    masses: tuple[float, float, float]
    design: GainDesign | None
    margins: tuple[JointMargins, ...]
    margins_continuous: tuple[JointMargins, ...]


def prepare(settings: ControllerSettings) -> Prepared:
    """Validate settings and load the prototype and the model.

    Raises
    ------
    WorkbenchError
        :class:`ControllerError` for a bad setting, ``ModelFileError`` for a
        missing or invalid prototype or model file.
    """
    s = settings
    if s.variant not in VARIANTS:
        raise ControllerError(f"controller: variant: one of {', '.join(map(repr, VARIANTS))}, got {s.variant!r}")
    if not (isinstance(s.bandwidth_hz, (int, float)) and math.isfinite(s.bandwidth_hz)):
        raise ControllerError(f"controller: bandwidth_hz: a finite number (> 0 designs the gains), got {s.bandwidth_hz!r}")
    if s.bandwidth_hz > 0:
        if not (math.isfinite(s.damping) and s.damping > 0):
            raise ControllerError(f"controller: damping: a positive damping ratio, got {s.damping!r}")
    else:
        as_gain_vector(s.kp, "Kp")
        as_gain_vector(s.kd, "Kd")
    proto_text = str(s.prototype).strip()
    if not proto_text:
        raise ControllerError("controller: prototype: '1', '2', '3' or the path of a prototype file, got ''")
    prototype = load_prototype(proto_text)
    model_text = str(s.model).strip()
    if model_text in ("", "true"):
        model = true_model(prototype)
        friction = "prototype"
    else:
        model = load_model(model_text)
        friction = "model"
    if not s.friction_compensation:
        friction = "none"
    return Prepared(s, prototype, model, friction)


def linearise(prepared: Prepared, q0, step: float | None, margins: bool = True) -> ControllerSetup:
    """Fix the gains at the start pose ``q0`` and build the running controller.

    Parameters
    ----------
    prepared : Prepared
    q0 : sequence of 3 floats
        Start pose (slider positions, m) where the model is linearised.
    step : float or None
        Communication step (s) of the sampled loop's margins.
    margins : bool
        Compute the loops' stability margins (python-control); with
        False both margin tuples are empty (a caller that reports them later
        computes them with :func:`~workbench.control.gains.loop_margins`).

    Raises
    ------
    WorkbenchError
        When ``q0`` is outside the workspace or the gains are not positive.
    """
    s = prepared.settings
    g = prepared.prototype.geometry
    q0 = tuple(float(v) for v in q0)
    try:
        m = prepared.model.mass_matrix(g, np.asarray(q0))[0]
    except WorkbenchError as exc:
        raise ControllerError(f"controller: linearisation at the start pose: {exc}") from None
    masses = loop_mass(s.variant, m)
    design = None
    if s.bandwidth_hz > 0:
        design = design_gains(masses, float(s.bandwidth_hz), float(s.damping))
        kp, kd = design.kp, design.kd
    else:
        kp, kd = as_gain_vector(s.kp, "Kp"), as_gain_vector(s.kd, "Kd")
    spec = ControllerSpec(s.variant, kp, kd, prepared.model if s.variant != "pd" else None, prepared.friction)
    controller = Controller(spec, g, prepared.prototype)
    if controller.evaluator is not None:
        controller.evaluator.solve_fk(q0)  # warm start at the start pose
    return ControllerSetup(
        controller=controller, spec=spec, q0=q0, masses=masses, design=design,
        margins=loop_margins(masses, kp, kd, step) if step and margins else (),
        margins_continuous=loop_margins(masses, kp, kd, None) if margins else (),
    )
