"""Gain design and stability margins of the linearised joint loops, with python-control.

Linearised at a pose ``q0``, each joint of the PD / PD+ loop is a double
integrator ``1 / (m_j s^2)`` with ``m_j = M_jj(q0)`` (about 250 kg here, the
222.75 kg actuator inertia included) under the PD law ``Kp + Kd s`` (PD+
cancels the rest of the dynamics; for plain PD gravity and friction are
disturbances of this loop). For computed torque the model's ``M`` is
cancelled, so ``m_j = 1`` and the gains are in 1/s^2 and 1/s.

Design (:func:`design_gains`): for a damping ratio ``zeta`` the closed loop
``T = (2 zeta wn s + wn^2) / (s^2 + 2 zeta wn s + wn^2)`` has poles of
damping ``zeta`` and a -3 dB bandwidth ``beta(zeta) wn``; ``beta`` is taken
from ``control.bandwidth`` on the ``wn = 1`` loop, then
``wn = 2 pi f_bw / beta``, ``Kp = m wn^2``, ``Kd = 2 zeta wn m``.

Margins (:func:`loop_margins`): ``control.stability_margins`` of the loop
transfer function ``L = (Kd s + Kp) / (m s^2)``, continuous, and sampled with
a zero-order hold at the communication step ``h`` (the co-simulation holds
the force over each step and the controller reads position and velocity at
the sample: ``L_d = c2d(L, h, 'zoh')``). The continuous loop has an infinite
gain margin; the sampled one a finite gain margin, the honest figure.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from workbench.control.spec import ControllerError, as_gain_vector

__all__ = ["GainDesign", "JointMargins", "loop_mass", "design_gains", "loop_transfer", "loop_margins",
           "closed_loop_bandwidth_hz"]


@dataclass(frozen=True)
class GainDesign:
    """Gains designed for a bandwidth and damping.

    Attributes
    ----------
    kp, kd : tuple of 3 floats
    bandwidth_hz : float
        Requested -3 dB bandwidth of each joint's closed loop.
    damping : float
        Requested damping ratio of its poles.
    natural_frequency : float
        ``wn`` (rad/s) giving that bandwidth.
    masses : tuple of 3 floats
        ``m_j`` of the linearised loops (kg, or 1 for computed torque).
    """

    kp: tuple[float, float, float]
    kd: tuple[float, float, float]
    bandwidth_hz: float
    damping: float
    natural_frequency: float
    masses: tuple[float, float, float]


@dataclass(frozen=True)
class JointMargins:
    """Stability margins of one joint's loop transfer function.

    Attributes
    ----------
    gain_margin : float
        Factor (inf when the phase never crosses -180 degrees).
    phase_margin_deg : float
    crossover_hz : float
        Gain crossover frequency.
    phase_crossover_hz : float
        Frequency of the gain margin (nan when there is none).
    stable : bool
        Whether the closed loop's poles are stable.
    sampled : bool
        True for the ZOH-sampled loop.
    """

    gain_margin: float
    phase_margin_deg: float
    crossover_hz: float
    phase_crossover_hz: float
    stable: bool
    sampled: bool

    @property
    def gain_margin_db(self) -> float:
        """Gain margin in dB (inf when infinite)."""
        return 20.0 * math.log10(self.gain_margin) if math.isfinite(self.gain_margin) else math.inf

    def as_dict(self) -> dict:
        """JSON-ready fields (inf and nan kept as floats)."""
        return {"gain_margin": self.gain_margin, "gain_margin_db": self.gain_margin_db,
                "phase_margin_deg": self.phase_margin_deg, "crossover_hz": self.crossover_hz,
                "phase_crossover_hz": self.phase_crossover_hz, "stable": self.stable, "sampled": self.sampled}


def loop_mass(variant: str, mass_matrix: np.ndarray) -> tuple[float, float, float]:
    """``m_j`` of the linearised loops: ``M_jj(q0)`` for pd/pdplus, 1 for computed torque."""
    if variant == "computed_torque":
        return (1.0, 1.0, 1.0)
    m = np.asarray(mass_matrix, dtype=float).reshape(3, 3)
    return tuple(float(m[j, j]) for j in range(3))  # type: ignore[return-value]


def _bandwidth_ratio(damping: float) -> float:
    import control

    t = control.tf([2.0 * damping, 1.0], [1.0, 2.0 * damping, 1.0])
    return float(control.bandwidth(t))


def design_gains(masses, bandwidth_hz: float, damping: float) -> GainDesign:
    """PD gains per joint for a closed-loop bandwidth (Hz) and damping ratio.

    Raises
    ------
    ControllerError
        When the bandwidth or damping is not positive, or a mass is not positive.
    """
    if not (math.isfinite(bandwidth_hz) and bandwidth_hz > 0):
        raise ControllerError(f"controller: bandwidth_hz: a positive bandwidth in Hz, got {bandwidth_hz!r}")
    if not (math.isfinite(damping) and damping > 0):
        raise ControllerError(f"controller: damping: a positive damping ratio, got {damping!r}")
    m = as_gain_vector(masses, "mass")
    wn = 2.0 * math.pi * bandwidth_hz / _bandwidth_ratio(damping)
    kp = tuple(mj * wn * wn for mj in m)
    kd = tuple(2.0 * damping * wn * mj for mj in m)
    return GainDesign(kp, kd, float(bandwidth_hz), float(damping), wn, m)  # type: ignore[arg-type]


def loop_transfer(mass: float, kp: float, kd: float, step: float | None = None):
    """``L = (Kd s + Kp) / (m s^2)``; ZOH-discretised at ``step`` when given (python-control TF)."""
    import control

    loop = control.tf([kd, kp], [mass, 0.0, 0.0])
    return control.c2d(loop, step, method="zoh") if step else loop


def _margins(loop) -> JointMargins:
    import control

    gms, pms, _sms, wpcs, wgcs, _wms = control.stability_margins(loop, returnall=True)
    sampled = bool(loop.isdtime(strict=True))
    # the gain margin is the factor by which the loop gain may *grow*: the smallest
    # crossing gain above 1 (a sampled double integrator also crosses -180 degrees at
    # w -> 0, a lower margin of a conditionally stable loop, which is not reported)
    cands = [(float(g), float(w)) for g, w in zip(np.atleast_1d(gms), np.atleast_1d(wpcs)) if np.isfinite(g) and g > 1.0]
    if sampled:
        # python-control does not report the crossing at the Nyquist frequency z = -1,
        # where a ZOH-sampled loop is real: L(-1) < 0 is a -180 degree crossing
        at_nyquist = complex(loop(-1.0))
        if at_nyquist.real < 0.0 and abs(at_nyquist.imag) <= 1e-9 * abs(at_nyquist.real):
            cands.append((-1.0 / at_nyquist.real, math.pi / loop.dt))
    gm, wpc = min(cands) if cands else (math.inf, math.nan)
    pm_all = np.atleast_1d(pms)
    wgc_all = np.atleast_1d(wgcs)
    if pm_all.size:
        k = int(np.argmin(pm_all))
        pm, wgc = float(pm_all[k]), float(wgc_all[k])
    else:
        pm, wgc = math.inf, math.nan
    poles = np.asarray(control.poles(control.feedback(loop, 1)))
    stable = bool(np.all(np.abs(poles) < 1.0)) if sampled else bool(np.all(poles.real < 0.0))
    return JointMargins(gm, pm, wgc / (2 * math.pi), wpc / (2 * math.pi), stable, sampled)


def loop_margins(masses, kp, kd, step: float | None = None) -> tuple[JointMargins, ...]:
    """Margins of each joint's loop, continuous (``step=None``) or ZOH-sampled at ``step`` s."""
    m = as_gain_vector(masses, "mass")
    kp, kd = as_gain_vector(kp, "Kp"), as_gain_vector(kd, "Kd")
    return tuple(_margins(loop_transfer(m[j], kp[j], kd[j], step)) for j in range(3))


def closed_loop_bandwidth_hz(mass: float, kp: float, kd: float) -> float:
    """-3 dB bandwidth of the continuous closed loop ``L / (1 + L)`` (Hz)."""
    import control

    return float(control.bandwidth(control.feedback(loop_transfer(mass, kp, kd), 1))) / (2 * math.pi)
