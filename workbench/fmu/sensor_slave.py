"""The sensor FMU: seeded Gaussian noise and encoder quantisation on measured signals.

A pythonfmu co-simulation slave with ``N_CHANNELS`` channels: inputs
``u1..uN``, outputs ``yk = res_k * round((u_k + n_k) / res_k)`` where ``n_k`` is
drawn from N(0, sigma_k^2) once per communication step (from a numpy PCG64
generator seeded with parameter ``seed``), and quantisation is skipped when
``resolution_k`` is 0. Parameters ``sigma_k`` and ``resolution_k`` are in the
signal's units: channels 1-3 are slider positions (m), 4-6 slider velocities
(m/s). The output is computed from the inputs set before the step, at the end of ``doStep``, so in a Gauss-Seidel sweep
placed after the plant it adds no delay. The outputs are ``initial="calculated"``: in
initialisation mode each read after a ``set`` measures the inputs then set with
the first noise sample of the seed, the value the outputs keep at the end of
initialisation; no output depends directly on an input in a step.
"""

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer
from pythonfmu.enums import Fmi2Initial

from workbench.fmu.fast_io import FastRealMixin
from workbench.fmu.structure import InitialOutputsMixin, StructureMixin
from workbench.fmu.units import UnitReal, UnitsMixin

__all__ = ["Sensor", "N_CHANNELS", "CHANNEL_UNITS"]

#: Number of measured channels (three slider positions and three velocities).
N_CHANNELS = 6

#: Unit of each channel (and of its sigma and resolution).
CHANNEL_UNITS = ("m", "m", "m", "m/s", "m/s", "m/s")


class Sensor(InitialOutputsMixin, FastRealMixin, StructureMixin, UnitsMixin, Fmi2Slave):
    """Gaussian noise plus encoder quantisation on N_CHANNELS real signals."""

    author = "3-PRS workbench"
    description = "Seeded Gaussian noise and encoder quantisation on measured signals"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.seed = 0
        self._rng = None
        self.register_variable(Integer("seed", causality=Fmi2Causality.parameter,
                                       variability=Fmi2Variability.fixed,
                                       description="seed of the noise generator"))
        for k in range(1, N_CHANNELS + 1):
            unit = CHANNEL_UNITS[k - 1]
            setattr(self, f"u{k}", 0.0)
            setattr(self, f"y{k}", 0.0)
            setattr(self, f"sigma{k}", 0.0)
            setattr(self, f"resolution{k}", 0.0)
            self.register_variable(UnitReal(f"u{k}", unit, causality=Fmi2Causality.input,
                                        variability=Fmi2Variability.continuous,
                                        description=f"true signal {k}"))
            self.register_variable(UnitReal(f"y{k}", unit, causality=Fmi2Causality.output,
                                        variability=Fmi2Variability.continuous,
                                        initial=Fmi2Initial.calculated,
                                        description=f"measured signal {k}"))
            self.register_variable(UnitReal(f"sigma{k}", unit, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.tunable,
                                        description=f"noise standard deviation of channel {k}"))
            self.register_variable(UnitReal(f"resolution{k}", unit, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.tunable,
                                        description=f"quantisation step of channel {k} (0: none)"))
        self._initial_dependencies = {f"y{k}": (f"u{k}", f"sigma{k}", f"resolution{k}", "seed")
                                      for k in range(1, N_CHANNELS + 1)}

    def _measure(self):
        if self._rng is None:
            import numpy as np

            self._rng = np.random.Generator(np.random.PCG64(int(self.seed)))
        noise = self._rng.standard_normal(N_CHANNELS)
        for k in range(1, N_CHANNELS + 1):
            value = getattr(self, f"u{k}") + getattr(self, f"sigma{k}") * float(noise[k - 1])
            res = getattr(self, f"resolution{k}")
            if res > 0.0:
                value = res * round(value / res)
            setattr(self, f"y{k}", value)

    def _compute_initial_outputs(self):
        self._rng = None  # the first sample of the seed, as at the end of initialisation
        self._measure()

    def exit_initialization_mode(self):
        self._initial_stale = True  # always the first sample of the seed
        self._refresh_initial(final=True)

    def do_step(self, current_time, step_size):
        self._measure()
        return True
