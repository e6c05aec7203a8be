"""The rig plant FMU: the Exudyn 3-PRS of a rig file, with its elastic transmission, ripple and payload.

The plant FMU (:class:`workbench.fmu.plant_slave.Plant3PRS`) with the rig's
plant-side effects (:mod:`workbench.robot.rig`): its variables, plus

* parameters ``elasticity``, ``ripple``, ``payload`` (Booleans, default
  true): which of the rig file's plant-side effects are on; with all three
  off the plant is the rig file's nominal prototype (Prototype 3), the same
  model as the plant FMU's;
* outputs ``qm1..qm3`` (m), ``dqm1..dqm3`` (m/s): the motor-side position
  and velocity as slider-equivalent travel (the motor angle times lead over
  2 pi), what the motor's encoder sees; with the rigid transmission, the
  slider's.

``prototype`` is the rig file ("rig" or a path). The drive and the encoder
are FMUs of their own (``drive``, ``encoder``) around this one.
"""

from pythonfmu import Boolean, Fmi2Causality, Fmi2Variability
from pythonfmu.enums import Fmi2Initial

from workbench.errors import WorkbenchError
from workbench.fmu.plant_slave import Plant3PRS
from workbench.fmu.units import UnitReal

__all__ = ["RigPlant3PRS"]

_LEGS = (1, 2, 3)
_N_BASE = 15  # the plant FMU's outputs: q(3), dq(3), pose(6), f(3)


class RigPlant3PRS(Plant3PRS):
    """Exudyn virtual prototype of a rig file: elastic transmission, friction ripple, payload."""

    author = "3-PRS workbench"
    description = "Exudyn rig prototype of the 3-PRS: elastic transmission, friction ripple, payload (co-simulation)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.prototype = "rig"
        self.elasticity = True
        self.ripple = True
        self.payload = True
        par, fixed = Fmi2Causality.parameter, Fmi2Variability.fixed
        for name, text in (("elasticity", "elastic ball-screw transmission (false: rigid, J on the slider)"),
                           ("ripple", "friction ripple at the screw pitch"),
                           ("payload", "the tool payload on the platform")):
            self.register_variable(Boolean(name, causality=par, variability=fixed, description=text))
        self._y.extend([0.0] * 6)
        names = ([(f"qm{i}", f"motor-side position of drive {i}, slider-equivalent travel (m)", "m") for i in _LEGS]
                 + [(f"dqm{i}", f"motor-side velocity of drive {i}, slider-equivalent (m/s)", "m/s") for i in _LEGS])
        for k, (name, text, unit) in enumerate(names, start=_N_BASE):
            self.register_variable(UnitReal(name, unit, causality=Fmi2Causality.output, variability=Fmi2Variability.continuous,
                                            initial=Fmi2Initial.exact, description=text,
                                            getter=(lambda k=k: self._output(k))))
        outputs = [v for v in self.vars.values() if v.causality == Fmi2Causality.output]
        self._real_outputs = (self._y, {v.value_reference: k for k, v in enumerate(outputs)})

    def _publish(self) -> None:
        super()._publish()
        self._y[_N_BASE:_N_BASE + 6] = self._plant.motor_states()

    def exit_initialization_mode(self):
        from workbench.plant import Plant, PlantOptions
        from workbench.robot.rig import RigEffects, load_rig

        try:
            rig = load_rig(str(self.prototype).strip())
            effects = RigEffects(elasticity=bool(self.elasticity), ripple=bool(self.ripple), payload=bool(self.payload))
            options = PlantOptions(internal_step=float(self.internal_step),
                                   transmission=rig.transmission if effects.elasticity else None,
                                   ripple=rig.ripple if effects.ripple else None)
            plant = Plant(rig.plant_prototype(effects), options)
            if self.z0 > 0.0:
                plant.reset(pose=(self.z0, self.roll0, self.pitch0))
            else:
                plant.reset()
        except WorkbenchError as exc:
            self._fail(f"rig plant FMU initialisation: {exc}")
            raise RuntimeError(self._failed) from None  # pythonfmu: fmi2Fatal, the only non-OK status here
        self._plant = plant
        self._publish()
