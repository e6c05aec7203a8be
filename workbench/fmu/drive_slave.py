"""The drive FMU: the rig's servo drives between the controller's force command and the actuator force.

A pythonfmu co-simulation slave for the three drives of a rig file
(:class:`workbench.robot.rig.DriveSpec`), per drive in this order:

1. the digital controller's computation delay: the command ``u`` read at
   sample ``k`` is written at sample ``k + delay_samples``;
2. the current limit: the command saturates at the peak force
   ``force_limit``, or at ``continuous_force`` while the drive's i^2 t state
   is at or above 1 (:func:`~workbench.robot.rig.drive_limit`; the state
   starts cold at 0 and follows the written command,
   :func:`~workbench.robot.rig.thermal_step`), then is quantised to the
   analogue output's ``command_bits`` over ``[-force_limit, force_limit]``
   (:func:`~workbench.robot.rig.quantise`);
3. the current loop, a first-order lag ``T ds/dt = c - s`` of the *sensed*
   force ``s`` with ``T = 1 / (2 pi bandwidth)``, advanced exactly over the
   step with the command held (:func:`~workbench.robot.rig.lag_step`);
4. the current sensor's offset: the loop regulates the sensed current, so
   the force produced is ``s`` less the drive's offset (one chain: the same
   offset shifts the logged and the produced force, workbench/plant/drives.py).

Inputs ``u1..u3`` (N): the force commands. Outputs ``f1..f3`` (N): the
actuator force over the coming step, the lag's *mean* over ``[t, t + h]``
less the offset (a plant holds its input constant over a step: the mean
gives it the lagged force's impulse exactly); ``fm1..fm3`` (N): the force
"measured" from the motor current at ``t + h``, the lag's state (the
sensed force, which includes the offset) plus white noise (levels of the
rig file's ``[measurement]`` table, as fractions of the rated force; the
offsets drawn per drive, seeded by ``seed``). The offsets
are drawn from ``seed`` alone; ``stream`` (default 0) selects the white
noise's sequence: 0 continues the offsets' generator, another value draws
it from ``(seed, stream)``, so the runs of one experiment series share
their drives' offsets and have independent noise.

Parameters: ``rig`` (the rig file: "rig" or a path), Booleans ``lag``,
``saturation``, ``quantisation``, ``delay`` (which effects are on; all
true by default, all false: ``f = u``) and ``seed``. Before the first
command the drives held the robot: the delay line and the lag start at the
first command received (no start-up transient of their own).

Placed between the controller and the plant in a Gauss-Seidel sweep (order
between theirs), its output at the end of ``doStep(t, h)`` is the force the
plant applies over the same step.
"""

import math

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, String
from pythonfmu.enums import Fmi2Initial, Fmi2Status

from workbench.errors import WorkbenchError
from workbench.fmu.fast_io import FastRealMixin
from workbench.fmu.structure import InitialOutputsMixin, StructureMixin
from workbench.fmu.units import UnitReal, UnitsMixin

__all__ = ["Drive"]

_LEGS = (1, 2, 3)


class Drive(InitialOutputsMixin, FastRealMixin, StructureMixin, UnitsMixin, Fmi2Slave):
    """Three servo drives: computation delay, saturation, command quantisation, current-loop lag."""

    author = "3-PRS workbench"
    description = "Servo drives of a rig: computation delay, saturation, command quantisation, current-loop lag"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.rig = "rig"
        self.lag = True
        self.saturation = True
        self.quantisation = True
        self.delay = True
        self.seed = 0
        self.stream = 0
        self._u = [0.0, 0.0, 0.0]
        self._y = [0.0] * 6  # f(3), fm(3)
        self._state = None  # per drive: lag state, delay line
        self._failed = None
        par, fixed = Fmi2Causality.parameter, Fmi2Variability.fixed
        self.register_variable(String("rig", causality=par, variability=fixed,
                                      description='the rig file: "rig" or the path of a rig .toml'))
        for name, text in (("lag", "current-loop lag"), ("saturation", "current limit: peak force, i^2 t fold-back to the continuous force"),
                           ("quantisation", "quantisation of the command"), ("delay", "computation delay")):
            self.register_variable(Boolean(name, causality=par, variability=fixed, description=text))
        self.register_variable(Integer("seed", causality=par, variability=fixed,
                                       description="seed of the current-measurement noise and offsets"))
        self.register_variable(Integer("stream", causality=par, variability=fixed,
                                       description="0: noise from the seed's generator; else from (seed, stream)"))
        for j, i in enumerate(_LEGS):
            self.register_variable(UnitReal(f"u{i}", "N", causality=Fmi2Causality.input, variability=Fmi2Variability.continuous,
                                            start=0.0, description=f"force command of drive {i} (N)",
                                            getter=(lambda j=j: self._u[j]),
                                            setter=(lambda v, j=j: self._u.__setitem__(j, v))))
        names = ([(f"f{i}", f"actuator force of drive {i}, mean over the step (N)") for i in _LEGS]
                 + [(f"fm{i}", f"force of drive {i} measured from its current (N)") for i in _LEGS])
        for k, (name, text) in enumerate(names):
            self.register_variable(UnitReal(name, "N", causality=Fmi2Causality.output, variability=Fmi2Variability.continuous,
                                            initial=Fmi2Initial.calculated, description=text,
                                            getter=(lambda k=k: self._y[k])))
        # in initialisation the drives hold the robot at the first command (see _compute_initial_outputs)
        switches = ("rig", "saturation", "quantisation", "seed", "stream")
        self._initial_dependencies = {**{f"f{i}": (f"u{i}", *switches) for i in _LEGS},
                                      **{f"fm{i}": (f"u{i}", *switches) for i in _LEGS}}
        outputs = [v for v in self.vars.values() if v.causality == Fmi2Causality.output]
        self._real_outputs = (self._y, {v.value_reference: k for k, v in enumerate(outputs)})
        inputs = [v for v in self.vars.values() if v.causality == Fmi2Causality.input]
        self._real_store = (self._u, {v.value_reference: j for j, v in enumerate(inputs)})

    def _configure(self) -> None:
        import numpy as np

        from workbench.robot.rig import drive_limit, lag_step, load_rig, quantise, thermal_step

        # bound once: called every step
        self._lag_step, self._quantise, self._thermal_step, self._drive_limit = lag_step, quantise, thermal_step, drive_limit
        try:
            rig = load_rig(str(self.rig).strip())
        except WorkbenchError as exc:
            self._failed = f"drive FMU initialisation: {exc}"
            self.log(self._failed, Fmi2Status.error)
            raise RuntimeError(self._failed) from None
        d, m = rig.drive, rig.measurement
        self._T = d.time_constant if self.lag else 0.0
        self._drive = d
        self._qstep = d.command_step if self.quantisation else 0.0
        self._delay = d.delay_samples if self.delay else 0
        rated = m.rated_force
        rng = np.random.Generator(np.random.PCG64(int(self.seed)))
        self._offsets = [float(x) for x in rated * m.current_offset * rng.standard_normal(3)]
        self._sigma = rated * m.current_noise
        self._rng = rng if int(self.stream) == 0 else np.random.default_rng([int(self.seed), int(self.stream)])
        self._state = None

    def _compute_initial_outputs(self):
        """Before the first step the drives hold the robot at the first command: its force, and that force measured."""
        self._configure()
        sensed = [self._command(x) for x in self._u]
        self._y[0:3] = [a - b for a, b in zip(sensed, self._offsets)]
        self._y[3:6] = sensed

    def exit_initialization_mode(self):
        self._initial_stale = True
        self._refresh_initial(final=True)


    def _command(self, u: float, theta: float = 0.0) -> float:
        """What the analogue output writes for command ``u`` at i^2 t state ``theta``: limited, then quantised."""
        limit = self._drive_limit(theta, self._drive) if self.saturation else math.inf
        return self._quantise(max(-limit, min(limit, u)), self._qstep)

    def do_step(self, current_time, step_size):
        lag_step = self._lag_step
        u = self._u
        if not all(math.isfinite(x) for x in u):
            self.log(f"drive FMU at t = {current_time:.6g} s: inputs u1..u3 must be finite, got {list(u)}", Fmi2Status.error)
            return False
        if self._state is None:  # the drives held the robot at the first command before t0, from cold
            self._state = [[self._command(x), [x] * self._delay, 0.0] for x in u]
        noise = self._rng.standard_normal(3)
        for j in range(3):
            state = self._state[j]
            line = state[1]
            if line:
                line.append(u[j])
                c = line.pop(0)
            else:
                c = u[j]
            written = self._command(c, state[2])
            if self.saturation:
                state[2] = self._thermal_step(state[2], written, step_size, self._drive)
            end, mean = lag_step(state[0], written, step_size, self._T)
            state[0] = end
            self._y[j] = mean - self._offsets[j]
            self._y[3 + j] = end + self._sigma * float(noise[j])
        return True
