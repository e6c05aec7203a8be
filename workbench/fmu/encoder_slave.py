"""The encoder FMU: the rig's motor-side encoders, read once per sample, velocity by differentiation.

A pythonfmu co-simulation slave for the three encoders of a rig file
(:class:`workbench.robot.rig.EncoderSpec`): inputs ``u1..u3`` (m), the
motor-side positions as slider-equivalent travel (the rig plant's
``qm1..qm3``); outputs ``q1..q3`` (m), the reading ``step round(u / step)``
with ``step`` the travel per count (screw lead over counts per revolution,
from the rig file's ``[measurement]``; :func:`~workbench.robot.rig.quantise`),
and ``dq1..dq3`` (m/s), the backward difference of two successive readings
over the step (:func:`~workbench.robot.rig.backward_difference`; zero at
the first step's reading, which has no previous one: the initialisation's
reading may predate the plant's, whose initial state is set last).
Parameters: ``rig`` (the rig file), ``quantisation`` (Boolean, default
true; false: the exact position, still differentiated) and
``differentiate`` (Boolean, default true; false: ``dq`` is the input
``v1..v3``, the motor-side velocity itself, as with every effect of the rig
off).

Like the sensor FMU, the reading is taken from the inputs set before
``doStep`` and published at its end (and at initialisation), so placed
just after the plant in a Gauss-Seidel sweep it reads the state at ``t``
and adds no delay; the controller's computation delay is the drive FMU's.
"""

import math

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, String
from pythonfmu.enums import Fmi2Initial, Fmi2Status

from workbench.errors import WorkbenchError
from workbench.fmu.fast_io import FastRealMixin
from workbench.fmu.structure import InitialOutputsMixin, StructureMixin
from workbench.fmu.units import UnitReal, UnitsMixin

__all__ = ["Encoder"]

_LEGS = (1, 2, 3)


class Encoder(InitialOutputsMixin, FastRealMixin, StructureMixin, UnitsMixin, Fmi2Slave):
    """Three motor-side encoders: quantised positions, velocities by backward difference."""

    author = "3-PRS workbench"
    description = "Motor-side encoders of a rig: counts, velocity by backward difference"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.rig = "rig"
        self.quantisation = True
        self.differentiate = True
        self._u = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]  # u(3), v(3)
        self._y = [0.0] * 6  # q(3), dq(3)
        self._previous = None
        self._step = 0.0
        par, fixed = Fmi2Causality.parameter, Fmi2Variability.fixed
        self.register_variable(String("rig", causality=par, variability=fixed,
                                      description='the rig file: "rig" or the path of a rig .toml'))
        self.register_variable(Boolean("quantisation", causality=par, variability=fixed,
                                       description="quantise the positions to encoder counts"))
        self.register_variable(Boolean("differentiate", causality=par, variability=fixed,
                                       description="velocity by backward difference (false: the input v)"))
        for j, i in enumerate(_LEGS):
            self.register_variable(UnitReal(f"u{i}", "m", causality=Fmi2Causality.input, variability=Fmi2Variability.continuous,
                                            start=0.0, description=f"motor-side position of drive {i} (m)",
                                            getter=(lambda j=j: self._u[j]),
                                            setter=(lambda v, j=j: self._u.__setitem__(j, v))))
        for j, i in enumerate(_LEGS, start=3):
            self.register_variable(UnitReal(f"v{i}", "m/s", causality=Fmi2Causality.input,
                                            variability=Fmi2Variability.continuous, start=0.0,
                                            description=f"motor-side velocity of drive {i} (m/s), used without differentiate",
                                            getter=(lambda j=j: self._u[j]),
                                            setter=(lambda v, j=j: self._u.__setitem__(j, v))))
        names = ([(f"q{i}", f"encoder reading of drive {i} (m)", "m") for i in _LEGS]
                 + [(f"dq{i}", f"velocity of drive {i} by backward difference (m/s)", "m/s") for i in _LEGS])
        for k, (name, text, unit) in enumerate(names):
            self.register_variable(UnitReal(name, unit, causality=Fmi2Causality.output, variability=Fmi2Variability.continuous,
                                            initial=Fmi2Initial.calculated, description=text,
                                            getter=(lambda k=k: self._y[k])))
        # in initialisation the readings follow the inputs and parameters set (see the module's text)
        self._initial_dependencies = {**{f"q{i}": (f"u{i}", "rig", "quantisation") for i in _LEGS},
                                      **{f"dq{i}": (f"v{i}", "differentiate") for i in _LEGS}}
        outputs = [v for v in self.vars.values() if v.causality == Fmi2Causality.output]
        self._real_outputs = (self._y, {v.value_reference: k for k, v in enumerate(outputs)})
        inputs = [v for v in self.vars.values() if v.causality == Fmi2Causality.input]
        self._real_store = (self._u, {v.value_reference: j for j, v in enumerate(inputs)})

    def _read(self) -> list:
        quantise, u, step = self._quantise, self._u, self._step
        return [quantise(u[0], step), quantise(u[1], step), quantise(u[2], step)]

    def _configure(self) -> None:
        from workbench.robot.rig import backward_difference, load_rig, quantise

        self._quantise, self._difference = quantise, backward_difference  # bound once: called every step
        key = (str(self.rig).strip(), bool(self.quantisation))
        if getattr(self, "_configured", None) != key:
            try:
                rig = load_rig(key[0])
            except WorkbenchError as exc:
                message = f"encoder FMU initialisation: {exc}"
                self.log(message, Fmi2Status.error)
                raise RuntimeError(message) from None
            self._step = rig.encoder.position_step if self.quantisation else 0.0
            self._configured = key

    def _compute_initial_outputs(self):
        self._configure()
        self._previous = None
        self._y[0:3] = self._read()
        self._y[3:6] = [0.0, 0.0, 0.0] if self.differentiate else self._u[3:6]

    def exit_initialization_mode(self):
        self._initial_stale = True
        self._refresh_initial(final=True)

    def do_step(self, current_time, step_size):
        backward_difference = self._difference
        if not all(math.isfinite(v) for v in self._u):
            self.log(f"encoder FMU at t = {current_time:.6g} s: inputs u1..u3 must be finite, got {list(self._u)}",
                     Fmi2Status.error)
            return False
        x, p = self._read(), self._previous
        if p is None:
            p = x
        self._y[0:3] = x
        if self.differentiate:
            self._y[3:6] = [backward_difference(a, b, step_size) for a, b in zip(x, p)]
        else:
            self._y[3:6] = self._u[3:6]
        self._previous = x
        return True
