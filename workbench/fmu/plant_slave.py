"""The plant FMU: the Exudyn virtual prototype of the 3-PRS as an FMI 2.0 co-simulation slave.

A pythonfmu slave around :class:`workbench.plant.Plant` (the physics lives
there; this file only maps it onto FMI variables).

* Inputs ``tau1..tau3`` (N): actuator forces on the sliders along ``+z``, held
  constant over each communication step.
* Outputs ``q1..q3`` (m), ``dq1..dq3`` (m/s), the platform pose ``x, y, z``
  (m) and ``roll, pitch, yaw`` (rad), and ``f1..f3`` (N), the actuator forces
  applied over the last step (0 before the first). The state outputs are
  ``initial="approx"``: their start values are the rest state at the default
  parameters' initial pose (Prototype 1 at home), and from initialisation
  mode on they are the rest state at the initial pose the parameters set (the
  model is built on the first read after a parameter changed, so a host
  reading them in initialisation mode, as a Jacobi master does before its
  first step, sees where the plant really starts). ``f1..f3`` are
  ``initial="exact"`` with start 0. No output depends directly on an input
  (``ModelStructure``: ``dependencies=""``): they change only in ``doStep``.
* Parameters: ``prototype`` ("1", "2", "3" or the path of a prototype
  .toml; a relative path is looked up in the FMU's resources first, see
  :mod:`workbench.fmu.files`), ``internal_step`` (s, the integrator step; the communication step
  is the master's), and the initial pose as ``z0`` (m), ``roll0``, ``pitch0``
  (rad) of the platform (the paper's three independent pose coordinates;
  x, y, yaw follow from the mechanism). ``z0 <= 0`` (the default) means the
  prototype's level home pose. ``drives`` (a drives file of
  :mod:`workbench.plant.drives`, default empty: ideal drives): the drives'
  current-sensor offsets; the force applied is then ``tau - offset`` per
  drive (the current loop regulates against its sensor), and ``f1..f3``
  report it.

Faults (an unknown prototype or a bad file, a pose outside the workspace, a
NaN or infinite input, a solver that does not converge, a slider driven off
its stroke) are logged with status error through the FMU's logger, with the
workbench's one-line message.

Why ``fmi2Discard`` / ``fmi2Fatal`` and not the ``fmi2Error`` the issue asks
for: pythonfmu 0.7.0 cannot return ``fmi2Error`` for a Python slave. Its C++
wrapper (``pythonfmu-export``: ``fmi2.cpp`` and ``PySlaveInstance.cpp``;
only the built ``libpythonfmu-export.so`` ships in the wheel) maps a
``do_step`` that returns False to ``fmi2Discard``; every Python exception,
in any FMI call, goes through ``handle_py_exception``, which throws
``cppfmu::FatalError``, i.e. ``fmi2Fatal`` (after logging "Fatal py
exception"). ``fmi2Error`` is returned only for C++ exceptions other than
that one, which Python code cannot raise. So a faulty step returns
``fmi2Discard`` (the instance stays alive, and every further step is refused
the same way), and a fault found in ``exitInitializationMode`` (bad
prototype, pose outside the workspace), where a return value is ignored,
raises and gives ``fmi2Fatal``. Neither hangs or crashes the host; the
workbench's master treats discard, error and fatal alike as a failed FMU and
shows the logged message (:class:`workbench.fmi.instance.FMUInstance` collects
it and raises :class:`~workbench.errors.FMUError` carrying it).

Per-step cost: pythonfmu calls ``set_real``/``get_real`` with Python lists of
value references; the default implementations look up every variable and
call a getter closure per value. Here (:class:`~workbench.fmu.fast_io.FastRealMixin`)
the inputs are set by item assignment into one list, and ``get_real`` reads
the outputs by index from one list of floats, planned once per list of
value references (anything else falls back to pythonfmu's
implementation): slider states and forces are filled after each step through
:meth:`~workbench.plant.Plant.advance`, the pose (the costliest output:
trigonometry on the platform node) only when some ``get_real`` asks for it.
"""

import math

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, String
from pythonfmu.enums import Fmi2Initial, Fmi2Status

from workbench.errors import WorkbenchError
from workbench.fmu.fast_io import FastRealMixin
from workbench.fmu.files import resolve_file
from workbench.fmu.structure import InitialOutputsMixin, StructureMixin
from workbench.fmu.units import UnitReal, UnitsMixin

__all__ = ["Plant3PRS"]

_LEGS = (1, 2, 3)
_POSE = ("x", "y", "z", "roll", "pitch", "yaw")


class Plant3PRS(InitialOutputsMixin, FastRealMixin, StructureMixin, UnitsMixin, Fmi2Slave):
    """Exudyn virtual prototype of the 3-PRS (Prototypes 1-3 of the paper)."""

    author = "3-PRS workbench"
    description = "Exudyn virtual prototype of the 3-PRS parallel robot (co-simulation)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.prototype = "1"
        self.internal_step = 1e-3
        self.z0 = 0.0
        self.roll0 = 0.0
        self.pitch0 = 0.0
        self.drives = ""
        self._offsets = (0.0, 0.0, 0.0)
        self._plant = None
        self._plant_key = None  # the parameters self._plant was built from
        self._failed = None
        self._y = [0.0] * 15  # q(3), dq(3), pose(6), f(3)
        self._pose_stale = False  # y[6:12] not yet computed for the current step
        par, fixed = Fmi2Causality.parameter, Fmi2Variability.fixed
        self.register_variable(String("prototype", causality=par, variability=fixed,
                                      description='prototype: "1", "2", "3" or the path of a prototype .toml'))
        self.register_variable(UnitReal("internal_step", "s", causality=par, variability=fixed,
                                    description="integrator step (s)"))
        self.register_variable(UnitReal("z0", "m", causality=par, variability=fixed,
                                    description="initial platform height (m); <= 0: the level home pose"))
        self.register_variable(UnitReal("roll0", "rad", causality=par, variability=fixed, description="initial roll (rad)"))
        self.register_variable(UnitReal("pitch0", "rad", causality=par, variability=fixed, description="initial pitch (rad)"))
        self.register_variable(String("drives", causality=par, variability=fixed,
                                      description="drives file of current-sensor offsets (N; applied force = tau - "
                                                  "offset); empty: ideal drives"))
        self._tau = [0.0, 0.0, 0.0]  # the inputs tau1..tau3
        for j, i in enumerate(_LEGS):
            self.register_variable(UnitReal(f"tau{i}", "N", causality=Fmi2Causality.input, variability=Fmi2Variability.continuous,
                                        start=0.0, description=f"actuator force on slider {i} along +z (N)",
                                        getter=(lambda j=j: self._tau[j]),
                                        setter=(lambda v, j=j: self._tau.__setitem__(j, v))))
        names = ([(f"q{i}", f"position of slider {i} (m)", "m") for i in _LEGS]
                 + [(f"dq{i}", f"velocity of slider {i} (m/s)", "m/s") for i in _LEGS]
                 + [(n, f"platform pose: {n} ({'m' if n in 'xyz' else 'rad'})", "m" if n in "xyz" else "rad")
                    for n in _POSE]
                 + [(f"f{i}", f"actuator force applied to slider {i} (N)", "N") for i in _LEGS])
        for k, (name, text, unit) in enumerate(names):
            self.register_variable(UnitReal(name, unit, causality=Fmi2Causality.output, variability=Fmi2Variability.continuous,
                                        initial=Fmi2Initial.approx if k < 12 else Fmi2Initial.exact, description=text,
                                        getter=(lambda k=k: self._output(k))))
        # the state outputs at initialisation follow from the prototype and the initial pose only
        self._initial_dependencies = {n: ("prototype", "z0", "roll0", "pitch0") for n, _, _ in names[:12]}
        # Fast paths (FastRealMixin): set_real of tau by item assignment, get_real of the outputs
        # by index into self._y, the pose brought up to date first when a read includes it.
        outputs = [v for v in self.vars.values() if v.causality == Fmi2Causality.output]
        self._real_outputs = (self._y, {v.value_reference: k for k, v in enumerate(outputs)})
        self._lazy_outputs = (range(6, 12), self._refresh_pose)
        inputs = [v for v in self.vars.values() if v.causality == Fmi2Causality.input]
        self._real_store = (self._tau, {v.value_reference: j for j, v in enumerate(inputs)})

    # -- helpers -------------------------------------------------------------

    def _output(self, k: int) -> float:
        """One output by index (pythonfmu's general path), with the pose brought up to date."""
        if 6 <= k < 12:
            self._refresh_pose()
        return self._y[k]

    def _refresh_pose(self) -> None:
        """Compute the pose outputs if they are stale since the last step."""
        if self._pose_stale and self._plant is not None:
            self._y[6:12] = self._plant.pose()
            self._pose_stale = False

    def _fail(self, message: str) -> None:
        self._failed = message
        self.log(message, Fmi2Status.error)

    def _publish(self) -> None:
        """Outputs after a step or the initialisation: sliders and forces now, the pose on request."""
        plant, y = self._plant, self._y
        y[0:6] = plant.slider_states()
        y[12:15] = plant.applied_forces
        self._pose_stale = True

    # -- FMI -----------------------------------------------------------------

    def _compute_initial_outputs(self) -> None:
        """Build the plant at rest at its initial pose when the parameters changed (InitialOutputsMixin)."""
        from workbench.plant import Plant, PlantOptions
        from workbench.robot import load_prototype

        key = (resolve_file(self.prototype, self.resources), float(self.internal_step), float(self.z0), float(self.roll0),
               float(self.pitch0))
        if key == self._plant_key:
            return
        prototype = load_prototype(key[0])
        plant = Plant(prototype, PlantOptions(internal_step=key[1]))
        if key[2] > 0.0:
            plant.reset(pose=key[2:])
        else:
            plant.reset()
        if self._plant is not None:
            self._plant.close()
        self._plant, self._plant_key = plant, key
        self._publish()
        self._refresh_pose()

    def exit_initialization_mode(self):
        try:
            text = str(self.drives).strip()
            if text:
                from workbench.plant.drives import load_drive_offsets

                self._offsets = tuple(float(x) for x in load_drive_offsets(resolve_file(text, self.resources)))
            self._refresh_initial(final=True)
        except (WorkbenchError, ValueError, TypeError) as exc:
            self._fail(f"plant FMU initialisation: {exc}")
            raise RuntimeError(self._failed) from None  # pythonfmu: fmi2Fatal, the only non-OK status here

    def do_step(self, current_time, step_size):
        if self._failed is not None:
            self.log(f"plant FMU: cannot step after an error: {self._failed}", Fmi2Status.error)
            return False
        o1, o2, o3 = self._offsets
        t1, t2, t3 = self._tau[0] - o1, self._tau[1] - o2, self._tau[2] - o3
        if not (math.isfinite(t1) and math.isfinite(t2) and math.isfinite(t3)):
            self._fail(f"plant FMU at t = {current_time:.6g} s: inputs tau1..tau3 must be finite, got {[t1, t2, t3]}")
            return False
        try:
            self._plant.advance(t1, t2, t3, step_size)
        except WorkbenchError as exc:
            self._fail(f"plant FMU: {exc}")
            return False
        self._publish()
        return True

    def terminate(self):
        if self._plant is not None:
            self._plant.close()
