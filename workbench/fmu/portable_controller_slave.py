"""The portable controller FMU's slave: the workbench's own control law, bundled, with the model as parameters.

This script is copied into an exported FMU by :mod:`workbench.fmu.portable_export`
(under a name carrying the bundle's hash) beside ``controller_spec.json`` and
a copy of the workbench modules the law needs (``workbench.control.*``, the
robot model, the errors), renamed to a package ``wb3prs_<hash>``; it does not
import an installed workbench. It reads the spec (variant, friction
compensation, the bundled package's name, parameter names, units,
descriptions and default values) from its resources folder, so the variables
it declares follow the exported model.

At the end of initialisation it builds, from its parameter values, the
geometry (:class:`~workbench.robot.prototype.Geometry`), the dynamic model
(:class:`~workbench.robot.dynamic_model.DynamicModel`), the
:class:`~workbench.control.spec.ControllerSpec` and the running
:class:`~workbench.control.controller.Controller`; each step is one
:meth:`~workbench.control.controller.Controller.torque`.

Inputs ``q1..3`` (m), ``dq1..3`` (m/s), ``qd1..3`` (m), ``dqd1..3`` (m/s),
``ddqd1..3`` (m/s2), their start values the level home pose at rest; output
``tau1..3`` (N, ``initial="calculated"``), computed from the inputs held at
the start of each step. In initialisation mode every read after a ``set``
computes it from the parameters and inputs then set (what a Jacobi master
applies over its first step), and the end of initialisation fixes it. It
never depends directly on an input in a step (the model description says
``dependencies=""``).

The variables (names, value references, order, start values, units) are
those of :func:`workbench.fmu.controller_interface.controller_interface`, shared with the
native export, so either replaces the other in a scenario or an SSP.

Faults: a bad parameter (or inputs outside the workspace) at the end of
initialisation is logged with status error and raises, which pythonfmu
turns into ``fmi2Fatal``; a fault in a step (forward kinematics that does
not converge, a non-finite input) is logged with status error (category
``logStatusError``) and the step returns ``fmi2Discard``, as does every
later step (pythonfmu 0.7 cannot return ``fmi2Error`` from Python).
"""

import importlib
import json
import os

from pythonfmu import DefaultExperiment, Fmi2Causality, Fmi2Slave, Fmi2Variability, Real, String
from pythonfmu.enums import Fmi2Initial, Fmi2Status

__all__ = ["WorkbenchController"]

_INPUTS = ("q", "dq", "qd", "dqd", "ddqd")  # the order of their value references


class WorkbenchController(Fmi2Slave):
    """3-PRS controller exported by the workbench (PD, PD+ of eq. 13, computed torque)."""

    author = "3-PRS workbench"
    description = "3-PRS controller exported by the workbench (numpy only at run time)"
    default_experiment = DefaultExperiment(start_time=0.0, step_size=1e-3)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        res = self.resources or os.path.dirname(os.path.abspath(__file__))
        with open(os.path.join(res, "controller_spec.json")) as fh:
            self._spec = json.load(fh)
        pkg = self._spec["package"]
        # numpy only at run time: never a compiler, never a file outside the FMU (the bundled
        # copy's native kernels stay off whatever the host's environment says)
        importlib.import_module(pkg + ".robot.kernels").set_native(False)
        self._m_controller = importlib.import_module(pkg + ".control.controller")
        self._m_spec = importlib.import_module(pkg + ".control.spec")
        self._m_model = importlib.import_module(pkg + ".robot.dynamic_model")
        self._m_proto = importlib.import_module(pkg + ".robot.prototype")
        self._controller = None
        self._built_from = None  # the parameter values self._controller was built from
        self._failed = None
        self._initialising = True  # until exit_initialization_mode: tau follows every set
        self._stale = True
        # the one interface of both exports (workbench.fmu.controller_interface.controller_interface): inputs q, dq,
        # qd, dqd, ddqd (value references 0..14), tau1..3 (15..17), the Real parameters in the spec's
        # order, then the String parameters variant and friction_compensation
        for prefix in _INPUTS:
            for i in (1, 2, 3):
                x0 = float(self._spec["input_starts"][prefix])
                setattr(self, f"{prefix}{i}", x0)
                self.register_variable(Real(f"{prefix}{i}", causality=Fmi2Causality.input,
                                            variability=Fmi2Variability.continuous, start=x0,
                                            description=self._spec["input_descriptions"][prefix].format(i=i)))
        self._tau = [0.0, 0.0, 0.0]
        for i in (1, 2, 3):
            self.register_variable(Real(f"tau{i}", causality=Fmi2Causality.output,
                                        variability=Fmi2Variability.continuous, initial=Fmi2Initial.calculated,
                                        description=f"actuator force on slider {i} (N)",
                                        getter=(lambda k=i - 1: self._tau[k])))
        for p in self._spec["parameters"]:
            setattr(self, p["name"], float(p["value"]))
            self.register_variable(Real(p["name"], causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.fixed, start=float(p["value"]),
                                        description=p["description"]))
        self.variant = self._spec["variant"]
        self.friction_compensation = self._spec["friction"]
        self.register_variable(String("variant", causality=Fmi2Causality.parameter,
                                      variability=Fmi2Variability.fixed,
                                      description="control law (dimensionless): " + " | ".join(self._spec["variants"])))
        self.register_variable(String("friction_compensation", causality=Fmi2Causality.parameter,
                                      variability=Fmi2Variability.fixed,
                                      description="friction compensation: model (the model's Fc, Fv columns) | none"))

    def _build(self):
        """The workbench's Controller from the current parameter values (raises the workbench's errors)."""
        import numpy as np

        s = self._spec
        if self.variant not in s["variants"]:
            raise ValueError(f"variant: one of {', '.join(s['variants'])}, got {self.variant!r}")
        if self.friction_compensation not in ("model", "none"):
            raise ValueError(f"friction_compensation: model or none, got {self.friction_compensation!r}")
        geometry = self._m_proto.Geometry(
            lm=float(self.lm), lb=float(self.lb), lr=float(self.lr),
            stroke=(float(self.stroke_min), float(self.stroke_max)), home=float(s["home"]),
            gravity=float(self.gravity))
        model = None
        m = s["model"]
        if m is not None:
            values = np.array([float(getattr(self, f"theta_{k}")) for k in m["keys"]])
            model = self._m_model.DynamicModel(
                name=m["name"], kind=m["kind"], keys=tuple(m["keys"]), columns=tuple(m["columns"]),
                values=values, std=None, combinations=tuple({c: 1.0} for c in m["columns"]),
                smoothing_velocity=float(self.smoothing_velocity), prototype=m["prototype"])
        kp = tuple(float(getattr(self, f"Kp{i}")) for i in (1, 2, 3))
        kd = tuple(float(getattr(self, f"Kd{i}")) for i in (1, 2, 3))
        spec = self._m_spec.ControllerSpec(self.variant, kp, kd, model, self.friction_compensation)
        return self._m_controller.Controller(spec, geometry)

    def _compute(self):
        q, dq, qd, dqd, ddqd = ([float(getattr(self, f"{p}{i}")) for i in (1, 2, 3)] for p in _INPUTS)
        self._tau = self._controller.torque(q, dq, qd, dqd, ddqd)

    def _initial(self):
        """tau from the parameters and inputs set now (initialisation mode); rebuilt when a parameter changed."""
        params = tuple(getattr(self, v.name) for v in self.vars.values() if v.causality == Fmi2Causality.parameter)
        if params != self._built_from:
            self._controller, self._built_from = self._build(), params
        else:
            self._controller.reset()  # the same law from the same state: forget the warm start of a previous read
        self._compute()
        self._stale = False

    def get_real(self, vrs):
        if self._initialising and self._stale:
            try:
                self._initial()
            except Exception:  # an intermediate state of the host's sets: judged at exit_initialization_mode
                self._stale = False
        return super().get_real(vrs)

    def set_real(self, vrs, values):
        self._stale = True
        return super().set_real(vrs, values)

    def set_string(self, vrs, values):
        self._stale = True
        return super().set_string(vrs, values)

    def exit_initialization_mode(self):
        self._initialising = False
        try:
            self._initial()
        except Exception as exc:  # log the cause: pythonfmu only says "Fatal py exception"
            self.log(f"controller initialisation: {exc}", Fmi2Status.error)
            raise

    def do_step(self, current_time, step_size):
        if self._failed is not None:
            self.log(self._failed, Fmi2Status.error)
            return False
        try:
            self._compute()
        except Exception as exc:  # report the cause through the FMU's logger
            self._failed = f"controller at t={current_time:.9g}: {exc}"
            self.log(self._failed, Fmi2Status.error)
            return False
        return True
