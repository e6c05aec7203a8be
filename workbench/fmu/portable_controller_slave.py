"""The portable controller FMU's slave: PD / PD+ / computed torque with the model baked in as parameters.

This script is copied into an exported FMU by :mod:`workbench.fmu.export`
(under a name carrying the bundle's hash) beside ``controller_spec.json`` and
the bundled law package; it does not import the workbench. It reads the spec
(variant, the law's module, parameter names, units, descriptions and default
values) from its resources folder, so the variables it declares follow the
exported model.

Inputs ``qd1..3`` (m), ``dqd1..3`` (m/s), ``ddqd1..3`` (m/s2), ``q1..3`` (m),
``dq1..3`` (m/s); output ``tau1..3`` (N), computed from the inputs held at
the start of each step (and at the end of initialisation). A fault (forward
kinematics that does not converge, a non-finite input, a bad parameter) is
logged with status error and the step returns discard.
"""

import importlib
import json
import math
import os

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real, String
from pythonfmu.enums import Fmi2Initial, Fmi2Status

__all__ = ["WorkbenchController"]

_INPUTS = ("qd", "dqd", "ddqd", "q", "dq")


class WorkbenchController(Fmi2Slave):
    """3-PRS controller exported by the workbench (PD, PD+ of eq. 13, computed torque)."""

    author = "3-PRS workbench"
    description = "3-PRS controller exported by the workbench (numpy only at run time)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        res = self.resources or os.path.dirname(os.path.abspath(__file__))
        with open(os.path.join(res, "controller_spec.json")) as fh:
            self._spec = json.load(fh)
        self._law_module = importlib.import_module(self._spec["law_module"])
        self._core = None
        self._failed = None
        self.variant = self._spec["variant"]
        self.register_variable(String("variant", causality=Fmi2Causality.parameter,
                                      variability=Fmi2Variability.fixed,
                                      description="control law: " + " | ".join(self._spec["variants"])))
        for p in self._spec["parameters"]:
            setattr(self, p["name"], float(p["value"]))
            self.register_variable(Real(p["name"], causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.fixed, start=float(p["value"]),
                                        description=p["description"]))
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
                                        variability=Fmi2Variability.continuous, initial=Fmi2Initial.exact,
                                        description=f"actuator force on slider {i} (N)",
                                        getter=(lambda k=i - 1: self._tau[k])))

    def _build(self):
        s = self._spec
        values = tuple(float(getattr(self, n)) for n in s["model_parameters"])
        kp = tuple(float(getattr(self, f"Kp{i}")) for i in (1, 2, 3))
        kd = tuple(float(getattr(self, f"Kd{i}")) for i in (1, 2, 3))
        for name, v in zip(("Kp1", "Kp2", "Kp3", "Kd1", "Kd2", "Kd3"), kp + kd):
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name}: a positive gain, got {v!r}")
        if self.variant not in s["variants"]:
            raise ValueError(f"variant: one of {', '.join(s['variants'])}, got {self.variant!r}")
        return self._law_module.ControllerCore(
            self.variant, float(self.lb), float(self.lm), float(self.lr), float(self.gravity),
            tuple(s["column_index"]), values, float(self.smoothing_velocity), kp, kd)

    def _compute(self):
        x = [[float(getattr(self, f"{p}{i}")) for i in (1, 2, 3)] for p in _INPUTS]
        if not all(math.isfinite(v) for row in x for v in row):
            raise ValueError("inputs: finite numbers")
        qd, dqd, ddqd, q, dq = x
        self._tau = list(self._core.step(q, dq, qd, dqd, ddqd))

    def exit_initialization_mode(self):
        try:
            self._core = self._build()
            self._compute()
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
