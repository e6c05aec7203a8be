"""The controller FMU: PD, PD+ (eq. 13) or computed torque as an FMI 2.0 co-simulation slave.

A pythonfmu slave around :mod:`workbench.control` (the laws, the model
evaluation and the gain design live there; this file maps them onto FMI
variables).

* Inputs ``q1..q3``, ``dq1..dq3`` (measured slider positions, m, and
  velocities, m/s) and ``qd1..qd3``, ``dqd1..dqd3``, ``ddqd1..ddqd3`` (the
  reference).
* Outputs ``tau1..tau3`` (N, ``initial="calculated"``): in initialisation
  mode (and at its end) the law of the inputs then set, the gains fixed at
  the measured pose (so the force a Jacobi master applies over the first
  step follows from the initial state, not from a start value); each
  ``doStep(t, h)`` computes the law from the inputs set before it (the
  samples at ``t``) and holds the force over ``[t, t + h]``. No output
  depends directly on an input (``ModelStructure``: ``dependencies=""``).
  Place the controller before the plant in a Gauss-Seidel sweep, and the
  trajectory after both so that its outputs are the samples at ``t`` too.
  Input start values are the level home pose of Prototype 1 at rest
  (``q = qd = home``), so the law is defined before any input is set.
* Parameters: ``variant`` ("pd", "pdplus", "computed_torque"), ``Kp1..Kp3``,
  ``Kd1..Kd3`` (N/m and N s/m; 1/s^2 and 1/s for computed torque), ``model``
  ("true" or the path of a model TOML file), ``prototype`` ("1", "2", "3" or a
  path: geometry and the true model), ``friction_compensation``,
  ``bandwidth_hz`` and ``damping`` (when ``bandwidth_hz > 0`` the gains are
  designed for that closed-loop bandwidth and damping, overriding Kp, Kd).
  Relative file paths are looked up in the FMU's resources first
  (:mod:`workbench.fmu.files`).
* Report outputs (discrete; the gains and loop masses ``initial="calculated"``,
  fixed with the law at the measured start pose in initialisation; the
  margins, which need the communication step, 0 until the first step): ``Kp_used1..3``, ``Kd_used1..3``,
  ``loop_mass1..3``, ``gain_margin1..3``, ``phase_margin_deg1..3``,
  ``crossover_hz1..3``, ``loop_stable`` and the counters ``steps`` and
  ``fk_iterations`` (these two count on). The workbench's master reads the
  final values of discrete outputs into summary.json (``final_outputs``).

Faults (unknown variant, non-positive gains, a missing prototype or model
file) found at ``exitInitializationMode`` are logged with the workbench's
one-line message and raise (pythonfmu then returns ``fmi2Fatal``; it cannot
return ``fmi2Error`` from Python); faults in a step (forward kinematics
fails, non-finite inputs) are logged and the step returns ``fmi2Discard``,
as are all later steps.
"""

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, String
from pythonfmu.enums import Fmi2Initial, Fmi2Status

from workbench.errors import WorkbenchError
from workbench.fmu.fast_io import FastRealMixin
from workbench.fmu.files import resolve_file
from workbench.fmu.structure import InitialOutputsMixin, StructureMixin
from workbench.fmu.units import UnitReal, UnitsMixin

__all__ = ["Controller3PRS"]

_J = (1, 2, 3)


class Controller3PRS(InitialOutputsMixin, FastRealMixin, StructureMixin, UnitsMixin, Fmi2Slave):
    """PD / PD+ / computed-torque controller of the 3-PRS."""

    author = "3-PRS workbench"
    description = "PD, passivity-based PD+ (eq. 13) and computed-torque control of the 3-PRS"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        par, fixed = Fmi2Causality.parameter, Fmi2Variability.fixed
        self.variant = "pdplus"
        self.model = "true"
        self.prototype = "1"
        self.friction_compensation = True
        self.bandwidth_hz = 0.0
        self.damping = 1.0
        self.register_variable(String("variant", causality=par, variability=fixed,
                                      description='control law: "pd", "pdplus" or "computed_torque"'))
        self.register_variable(String("model", causality=par, variability=fixed,
                                      description='dynamic model: "true" or the path of a model TOML file'))
        self.register_variable(String("prototype", causality=par, variability=fixed,
                                      description='prototype: "1", "2", "3" or the path of a prototype TOML file'))
        self.register_variable(Boolean("friction_compensation", causality=par, variability=fixed,
                                       description="compensate friction (the model's Fc, Fv; the prototype's law for 'true')"))
        self.register_variable(UnitReal("bandwidth_hz", "Hz", causality=par, variability=fixed,
                                    description="> 0: design Kp, Kd for this closed-loop bandwidth (Hz)"))
        self.register_variable(UnitReal("damping", "1", causality=par, variability=fixed,
                                        description="damping ratio of the designed gains (dimensionless)"))
        for i in _J:
            setattr(self, f"Kp{i}", 2.5e5)
            setattr(self, f"Kd{i}", 2.5e4)
            # one declared unit: the default variant's (pd, pdplus); computed_torque reads them per unit mass
            self.register_variable(UnitReal(f"Kp{i}", "N/m", causality=par, variability=fixed,
                                        description=f"proportional gain of joint {i} (N/m; 1/s2 for computed_torque)"))
            self.register_variable(UnitReal(f"Kd{i}", "N.s/m", causality=par, variability=fixed,
                                        description=f"derivative gain of joint {i} (N s/m; 1/s for computed_torque)"))
        from workbench.robot.prototype import load_prototype

        home = float(load_prototype(1).geometry.home)
        self._u = [home] * 3 + [0.0] * 3 + [home] * 3 + [0.0] * 6  # q, dq, qd, dqd, ddqd: at rest at home
        k = 0
        for prefix, what, unit in (("q", "measured position (m)", "m"), ("dq", "measured velocity (m/s)", "m/s"),
                                   ("qd", "reference position (m)", "m"), ("dqd", "reference velocity (m/s)", "m/s"),
                                   ("ddqd", "reference acceleration (m/s2)", "m/s2")):
            for i in _J:
                self.register_variable(UnitReal(f"{prefix}{i}", unit, causality=Fmi2Causality.input,
                                            variability=Fmi2Variability.continuous, start=self._u[k],
                                            description=f"slider {i}: {what}",
                                            getter=(lambda k=k: self._u[k]),
                                            setter=(lambda v, k=k: self._u.__setitem__(k, v))))
                k += 1
        # set_real of the inputs as item assignment into self._u (see FastRealMixin); the
        # inputs are registered in the order of self._u
        inputs = [v for v in self.vars.values() if v.causality == Fmi2Causality.input]
        self._real_store = (self._u, {v.value_reference: j for j, v in enumerate(inputs)})
        self._tau = [0.0, 0.0, 0.0]
        for j, i in enumerate(_J):
            self.register_variable(UnitReal(f"tau{i}", "N", causality=Fmi2Causality.output,
                                        variability=Fmi2Variability.continuous, initial=Fmi2Initial.calculated,
                                        description=f"actuator force on slider {i} (N)",
                                        getter=(lambda j=j: self._tau[j])))
        # get_real of the forces by index into self._tau, which do_step updates in place (FastRealMixin)
        by_name = {v.name: v.value_reference for v in self.vars.values()}
        self._real_outputs = (self._tau, {by_name[f"tau{i}"]: j for j, i in enumerate(_J)})
        self._calc = {}
        # report values: discrete outputs (pythonfmu leaves calculatedParameters out of
        # InitialUnknowns, which fmpy validate rejects), set at the first step
        out, disc, exact = Fmi2Causality.output, Fmi2Variability.discrete, Fmi2Initial.exact
        for name, text, unit in (
                ("Kp_used", "proportional gain used (N/m; 1/s2 for computed_torque)", "N/m"),
                ("Kd_used", "derivative gain used (N s/m; 1/s for computed_torque)", "N.s/m"),
                ("loop_mass", "mass of the linearised joint loop (kg; 1 for computed_torque)", "kg"),
                ("gain_margin", "gain margin (factor, dimensionless) of the sampled joint loop", "1"),
                ("phase_margin_deg", "phase margin (deg) of the sampled joint loop", "deg"),
                ("crossover_hz", "gain crossover frequency (Hz) of the joint loop", "Hz")):
            at_init = name in ("Kp_used", "Kd_used", "loop_mass")
            for i in _J:
                key = f"{name}{i}"
                self._calc[key] = 0.0
                self.register_variable(UnitReal(key, unit, causality=out, variability=disc,
                                                initial=Fmi2Initial.calculated if at_init else exact,
                                                start=None if at_init else 0.0,
                                                description=f"joint {i}: {text}",
                                                getter=(lambda key=key: self._report(key))))
        self._stable = False
        self._margins_pending = None  # the communication step until the margins are first read
        self._margins_done = False  # the margins were asked for (at the first step)
        self.register_variable(Boolean("loop_stable", causality=out, variability=disc, initial=exact, start=False,
                                       description="every sampled linearised joint loop is stable",
                                       getter=lambda: self._report("loop_stable")))
        self._steps = 0
        self._fk_iter = 0
        self.register_variable(Integer("steps", causality=out, variability=disc, initial=exact, start=0,
                                       description="control steps computed", getter=lambda: self._steps))
        self.register_variable(Integer("fk_iterations", causality=out, variability=disc, initial=exact, start=0,
                                       description="Newton iterations of forward kinematics, all steps",
                                       getter=lambda: self._fk_iter))
        self._spec_key = None
        self._setup_key = None
        self._controller = None
        self._failed = None

    # -- helpers -------------------------------------------------------------

    def _fail(self, message: str) -> None:
        self._failed = message
        self.log(message, Fmi2Status.error)

    def _spec(self):
        """The controller's description from the parameters set now."""
        from workbench.control.spec import ControllerSpec

        return ControllerSpec(
            variant=str(self.variant).strip(),
            kp=tuple(float(getattr(self, f"Kp{i}")) for i in _J),
            kd=tuple(float(getattr(self, f"Kd{i}")) for i in _J),
            model=resolve_file(self.model, self.resources),
            friction=None if bool(self.friction_compensation) else "none",
            prototype=resolve_file(self.prototype, self.resources),
            bandwidth_hz=float(self.bandwidth_hz), damping=float(self.damping),
        )

    def _compute_initial_outputs(self) -> None:
        """The law at the inputs set now, the gains fixed at the measured pose (InitialOutputsMixin)."""
        from workbench.control.controller import Controller

        spec = self._spec()
        if spec != self._spec_key:
            self._spec_key, self._setup_key = spec, None
            # python-control (for the loop's stability margins at the first step)
            # is slow to import: do it here, outside the stepping loop
            import control  # noqa: F401
        u = self._u
        q0 = tuple(u[0:3])
        if q0 != self._setup_key:
            # the model's kernels are built here (generated code; cached per process), not in
            # the first step; the margins (python-control) only when first read
            self._controller, self._setup_key = Controller(spec, q0=q0), q0
            for j, i in enumerate(_J):
                self._calc[f"Kp_used{i}"] = self._controller.kp[j]
                self._calc[f"Kd_used{i}"] = self._controller.kd[j]
                self._calc[f"loop_mass{i}"] = self._controller.masses[j]
        self._tau[:] = self._controller.torque(u[0:3], u[3:6], u[6:9], u[9:12], u[12:15])
        self._controller.steps = 0  # the count is of control steps; FK stays warm-started here

    def _report(self, key: str):
        """A report output, computing the sampled loops' margins on the first read after the first step."""
        if self._margins_pending is not None:
            margins = self._controller.margins(self._margins_pending)
            self._margins_pending = None
            for j, i in enumerate(_J):
                m = margins[j]
                self._calc[f"gain_margin{i}"] = m.gain_margin
                self._calc[f"phase_margin_deg{i}"] = m.phase_margin_deg
                self._calc[f"crossover_hz{i}"] = m.crossover_hz
            self._stable = all(m.stable for m in margins)
        return self._stable if key == "loop_stable" else self._calc[key]

    # -- FMI -----------------------------------------------------------------

    def exit_initialization_mode(self):
        try:
            self._refresh_initial(final=True)
        except (WorkbenchError, ValueError, TypeError) as exc:
            self._fail(f"controller FMU initialisation: {exc}")
            raise RuntimeError(self._failed) from None  # pythonfmu: fmi2Fatal, the only non-OK status here

    def do_step(self, current_time, step_size):
        if self._failed is not None:
            self.log(f"controller FMU: cannot step after an error: {self._failed}", Fmi2Status.error)
            return False
        u = self._u
        if self._steps == 0 and self._margins_pending is None and not self._margins_done:
            self._margins_pending = step_size  # margins of the loop sampled at this step
            self._margins_done = True
        try:
            self._tau[:] = self._controller.torque(u[0:3], u[3:6], u[6:9], u[9:12], u[12:15])
        except WorkbenchError as exc:
            self._fail(f"controller FMU at t = {current_time:.6g} s: {exc}")
            return False
        self._steps = self._controller.steps
        ev = self._controller.evaluator
        if ev is not None:
            self._fk_iter = ev.stats.fk_iterations
        return True
