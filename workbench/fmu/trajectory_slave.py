"""The trajectory FMU: reference slider positions, velocities and accelerations of eq. (15).

A pythonfmu co-simulation slave. Parameter ``trajectory_file`` (string) names a
trajectory TOML file (a relative path is looked up in the FMU's resources
first, :mod:`workbench.fmu.files`) (format in :mod:`workbench.robot.trajectory`); outputs
``qd1..qd3`` (m), ``dqd1..dqd3`` (m/s), ``ddqd1..ddqd3`` (m/s^2) are the exact
values of the Fourier series at the end of each communication step (and at
the start time from initialisation mode on: ``initial="approx"``, the start
values being the default's, and recomputed on the first read after the file
changed). Without a ``trajectory_file`` the reference stands still at
Prototype 1's level home pose (``qd = home``, zero velocity and
acceleration), so the FMU initialises with its defaults. No output depends on
an input (there are none). The maths lives in
:mod:`workbench.robot.trajectory`; this file only maps it onto FMI variables.
"""

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, String
from pythonfmu.enums import Fmi2Initial

from workbench.fmu.fast_io import FastRealMixin
from workbench.fmu.files import resolve_file
from workbench.fmu.structure import InitialOutputsMixin, StructureMixin
from workbench.fmu.units import UnitReal, UnitsMixin

__all__ = ["Trajectory"]

_JOINTS = (1, 2, 3)


class Trajectory(InitialOutputsMixin, FastRealMixin, StructureMixin, UnitsMixin, Fmi2Slave):
    """Fourier-series reference of eq. (15) for the three sliders."""

    author = "3-PRS workbench"
    description = "Reference slider trajectories, Fourier series of eq. (15)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.trajectory_file = ""
        self._loaded_file = None
        self._traj = None
        self._sample = None
        self._t0 = 0.0
        self._home = None
        self.register_variable(String("trajectory_file", causality=Fmi2Causality.parameter,
                                      variability=Fmi2Variability.fixed,
                                      description="trajectory TOML file (absolute path); empty: stand still "
                                                  "at Prototype 1's home pose"))
        self._y = [0.0] * (3 * len(_JOINTS))  # qd, dqd, ddqd of every joint, updated in place
        k = 0
        for prefix, unit, what in (("qd", "m", "position"), ("dqd", "m/s", "velocity"),
                                   ("ddqd", "m/s2", "acceleration")):
            for i in _JOINTS:
                name = f"{prefix}{i}"
                self.register_variable(UnitReal(name, unit, causality=Fmi2Causality.output,
                                            variability=Fmi2Variability.continuous,
                                            initial=Fmi2Initial.approx,
                                            description=f"reference {what} of slider {i}, {unit}",
                                            getter=(lambda k=k: self._y[k])))
                k += 1
        outputs = [v for v in self.vars.values() if v.causality == Fmi2Causality.output]
        self._initial_dependencies = {v.name: ("trajectory_file",) for v in outputs}
        self._real_outputs = (self._y, {v.value_reference: j for j, v in enumerate(outputs)})

    def setup_experiment(self, start_time, stop_time, tolerance):
        self._t0 = float(start_time)
        self._initial_stale = True

    def _update(self, t):
        if self._traj is None or self._loaded_file != self.trajectory_file:
            from workbench.robot.trajectory import load_trajectory

            if not self.trajectory_file:
                if self._home is None:
                    from workbench.robot.prototype import load_prototype

                    self._home = float(load_prototype(1).geometry.home)
                n = len(_JOINTS)
                self._y[:] = [self._home] * n + [0.0] * (2 * n)
                return
            self._traj = load_trajectory(resolve_file(self.trajectory_file, self.resources))
            self._sample = self._traj.sampler()
            self._loaded_file = self.trajectory_file
            if self._traj.n_joints != len(_JOINTS):
                raise ValueError(f"{self.trajectory_file}: q0: {len(_JOINTS)} joints, "
                                 f"got {self._traj.n_joints}")
        self._y[:] = self._sample(t)

    def _compute_initial_outputs(self):
        self._update(self._t0)

    def exit_initialization_mode(self):
        self._initial_stale = True
        self._refresh_initial(final=True)

    def do_step(self, current_time, step_size):
        self._update(current_time + step_size)
        return True
