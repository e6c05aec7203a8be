"""The rig prototype's file and laws: Prototype 3 plus the effects no identification model contains.

A rig file (``models/prototypes/rig.toml``) is a prototype file (read by
:func:`~workbench.robot.prototype.load_prototype`, which gives the rig's
*nominal* data, Prototype 3) with ``[rig.*]`` tables for what makes it a
rig: the elastic ball-screw transmission, a tool payload on the platform, a
friction ripple at the screw pitch, the drive (current-loop lag, saturation,
quantisation of the command, the controller's computation delay) and the
motor-side encoder. :func:`load_rig` reads both into a :class:`Rig`.

The laws of the drive and the encoder (:func:`lag_step`, :func:`quantise`,
:func:`backward_difference`) and of the ripple (:func:`ripple_force`) are
written here once; the plant (:mod:`workbench.plant`) and the drive and
encoder FMUs (:mod:`workbench.fmu.drive_slave`, :mod:`workbench.fmu.encoder_slave`)
call them. Which effects are on travels as :class:`RigEffects`. numpy only.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, fields, replace
from pathlib import Path

import numpy as np

from workbench.errors import ModelFileError
from workbench.robot.prototype import BodyInertia, MeasurementChain, Prototype, _Reader, parse_prototype, prototype_path

__all__ = [
    "Transmission",
    "Ripple",
    "DriveSpec",
    "drive_limit",
    "thermal_step",
    "EncoderSpec",
    "Rig",
    "RigEffects",
    "EFFECT_NAMES",
    "load_rig",
    "parse_rig",
    "with_payload",
    "ripple_force",
    "lag_step",
    "quantise",
    "backward_difference",
]


@dataclass(frozen=True)
class Transmission:
    """The elastic ball-screw transmission: the motor-side inertia ``J`` joined to the slider by a spring.

    Attributes
    ----------
    stiffness : float
        Axial stiffness between the motor side and the slider (N/m).
    damping : float
        Axial damping (N s/m).
    """

    stiffness: float
    damping: float


@dataclass(frozen=True)
class Ripple:
    """Friction ripple at the screw pitch, on the motor-side position ``x_m``.

    ``F = amplitude sin(2 pi x_m / period + phase) sign(v_m)`` along the
    motion (the force an actuator must add), ``sign`` regularised as
    :func:`workbench.robot.friction.smooth_sign` with ``smoothing_velocity``.

    Attributes
    ----------
    amplitude : tuple of float
        Per leg (N).
    period : float
        Travel per ripple period (m): the screw lead.
    phase : tuple of float
        Per leg (rad).
    smoothing_velocity : float
        Regularisation velocity of ``sign`` (m/s).
    """

    amplitude: tuple[float, float, float]
    period: float
    phase: tuple[float, float, float]
    smoothing_velocity: float = 1e-3


@dataclass(frozen=True)
class DriveSpec:
    """The drive between the controller's force command and the actuator force.

    Attributes
    ----------
    bandwidth : float
        -3 dB bandwidth of the current loop as a first-order lag (Hz).
    continuous_force : float
        The force at the drive's continuous current (N): the rated force of the
        [measurement] table.
    peak_ratio : float
        Peak current over continuous current: the command saturates at
        ``force_limit = peak_ratio continuous_force``.
    peak_time : float
        How long the drive gives its peak current from cold before its thermal
        (i^2 t) protection folds the limit back to ``continuous_force`` (s).
    command_bits : int
        Resolution of the command's analogue output over ``[-force_limit, force_limit]``.
    delay_samples : int
        Computation delay of the digital controller, in samples.
    """

    bandwidth: float
    continuous_force: float
    peak_ratio: float
    peak_time: float
    command_bits: int
    delay_samples: int

    @property
    def time_constant(self) -> float:
        """``1 / (2 pi bandwidth)`` (s)."""
        return 1.0 / (2.0 * math.pi * self.bandwidth)

    @property
    def force_limit(self) -> float:
        """The peak force, ``peak_ratio continuous_force`` (N): where the command saturates."""
        return self.peak_ratio * self.continuous_force

    @property
    def thermal_time_constant(self) -> float:
        """Time constant of the i^2 t state (s), from ``peak_time``.

        The state ``theta`` follows ``tau dtheta/dt = (f / continuous_force)^2 - theta``
        and the limit folds back while ``theta >= 1``. At the peak force from cold,
        ``theta = peak_ratio^2 (1 - exp(-t / tau))`` reaches 1 at ``peak_time``, so
        ``tau = peak_time / ln(peak_ratio^2 / (peak_ratio^2 - 1))``.
        """
        r2 = self.peak_ratio ** 2
        return self.peak_time / math.log(r2 / (r2 - 1.0))

    @property
    def command_step(self) -> float:
        """Force per step of the command's analogue output, ``2 force_limit / 2^bits`` (N)."""
        return 2.0 * self.force_limit / 2.0 ** self.command_bits


@dataclass(frozen=True)
class EncoderSpec:
    """The motor-side encoder, read at every sample.

    Attributes
    ----------
    position_step : float
        Motor-side travel per count (m): the screw lead over the counts per revolution.
    velocity : str
        How velocity is obtained: ``"backward-difference"`` of two successive readings.
    """

    position_step: float
    velocity: str = "backward-difference"


#: The rig's effects, as :class:`RigEffects` names them.
EFFECT_NAMES = ("elasticity", "payload", "ripple", "lag", "saturation", "quantisation", "delay", "differentiation")


@dataclass(frozen=True)
class RigEffects:
    """Which of the rig's effects are on (all by default); with all off the rig is Prototype 3.

    ``quantisation`` covers both the command's and the encoder's;
    ``differentiation`` is the encoder's velocity by backward difference
    (off: the motor-side velocity itself).
    """

    elasticity: bool = True
    payload: bool = True
    ripple: bool = True
    lag: bool = True
    saturation: bool = True
    quantisation: bool = True
    delay: bool = True
    differentiation: bool = True

    @classmethod
    def none(cls) -> "RigEffects":
        """Every effect off."""
        return cls(**{f.name: False for f in fields(cls)})


@dataclass(frozen=True)
class Rig:
    """A rig file: the nominal prototype and the rig's effects.

    Attributes
    ----------
    nominal : Prototype
        The prototype data of the file (Prototype 3 for the committed rig): what a
        controller or an identification model may know.
    transmission : Transmission
    payload : BodyInertia
        The tool: mass, centre of mass and inertia in the platform frame.
    ripple : Ripple
    drive : DriveSpec
    encoder : EncoderSpec
    measurement : MeasurementChain
    source : str
    """

    nominal: Prototype
    transmission: Transmission
    payload: BodyInertia
    ripple: Ripple
    drive: DriveSpec
    encoder: EncoderSpec
    measurement: MeasurementChain
    source: str = ""

    def plant_prototype(self, effects: RigEffects | None = None) -> Prototype:
        """The prototype the plant simulates: the nominal one, with the payload when it is on."""
        effects = effects if effects is not None else RigEffects()
        return with_payload(self.nominal, self.payload) if effects.payload else self.nominal


def with_payload(prototype: Prototype, payload: BodyInertia) -> Prototype:
    """The prototype with a rigid payload added to its platform (one body: mass, centre of mass, inertia).

    Parameters
    ----------
    prototype : Prototype
    payload : BodyInertia
        Mass, centre of mass and inertia about it, in the platform frame.

    Returns
    -------
    Prototype
        ``platform`` replaced by the combined body (inertia about the combined
        centre of mass, by the parallel-axis theorem).
    """
    p = prototype.platform
    mp, mt = p.mass, payload.mass
    cp, ct = np.asarray(p.com, float), np.asarray(payload.com, float)
    m = mp + mt
    c = (mp * cp + mt * ct) / m

    def shifted(inertia: np.ndarray, mass: float, d: np.ndarray) -> np.ndarray:
        return inertia + mass * (d @ d * np.eye(3) - np.outer(d, d))

    i = shifted(p.inertia_matrix, mp, cp - c) + shifted(payload.inertia_matrix, mt, ct - c)
    body = BodyInertia(float(m), tuple(float(x) for x in c),
                       (float(i[0, 0]), float(i[1, 1]), float(i[2, 2]), float(i[0, 1]), float(i[0, 2]), float(i[1, 2])))
    return replace(prototype, platform=body)


# ---------------------------------------------------------------------------
# laws


def ripple_force(ripple: Ripple, x, v) -> np.ndarray:
    """Ripple friction along the motion at motor-side positions ``x`` and velocities ``v`` (N, shape of ``x``).

    ``amplitude sin(2 pi x / period + phase) clip(v / smoothing_velocity, -1, 1)``,
    per leg on the last axis.
    """
    x, v = np.asarray(x, dtype=float), np.asarray(v, dtype=float)
    angle = 2.0 * math.pi * x / ripple.period + np.asarray(ripple.phase)
    return np.asarray(ripple.amplitude) * np.sin(angle) * np.clip(v / ripple.smoothing_velocity, -1.0, 1.0)


def lag_step(y: float, u: float, h: float, time_constant: float) -> tuple[float, float]:
    """Advance the first-order lag ``T dy/dt = u - y`` over ``h`` with ``u`` held.

    Returns
    -------
    (y_end, y_mean)
        ``y`` at the end of the interval, ``u + (y - u) exp(-h / T)``, and its
        mean over the interval, ``u + (y - u) (T / h) (1 - exp(-h / T))`` (the
        force whose impulse over ``h`` equals the lagged force's). ``T = 0``:
        both are ``u``.
    """
    if time_constant <= 0.0:
        return u, u
    a = math.exp(-h / time_constant)
    e = y - u
    return u + e * a, u + e * (time_constant / h) * (1.0 - a)


def thermal_step(theta: float, force: float, h: float, drive: DriveSpec) -> float:
    """Advance the drive's i^2 t state over ``h`` with ``force`` held.

    ``theta`` is the low-pass of ``(force / continuous_force)^2`` with the time
    constant :attr:`DriveSpec.thermal_time_constant`, advanced exactly:
    ``s + (theta - s) exp(-h / tau)``, ``s = (force / continuous_force)^2``. The
    drive limits its command to ``continuous_force`` while ``theta >= 1`` and to
    ``force_limit`` otherwise (:func:`drive_limit`).
    """
    s = (force / drive.continuous_force) ** 2
    return s + (theta - s) * math.exp(-h / drive.thermal_time_constant)


def drive_limit(theta: float, drive: DriveSpec) -> float:
    """The command's saturation for i^2 t state ``theta``: the peak force, or the continuous one while ``theta >= 1``."""
    return drive.continuous_force if theta >= 1.0 else drive.force_limit


def quantise(x: float, step: float) -> float:
    """``step round(x / step)`` (``step <= 0``: ``x``)."""
    return step * round(x / step) if step > 0.0 else x


def backward_difference(x: float, x_previous: float, h: float) -> float:
    """Velocity from two successive readings ``h`` apart, ``(x - x_previous) / h``."""
    return (x - x_previous) / h


# ---------------------------------------------------------------------------
# parsing


def parse_rig(data: dict, source: str = "<rig>") -> Rig:
    """Validate a parsed rig file and build a :class:`Rig`.

    Raises
    ------
    ModelFileError
        When a key is missing or a value is not what a rig needs (the message
        names the file, the key and what was expected).
    """
    # the prototype's tables (its parser leaves [rig] to this one), then the rig's own
    nominal = parse_prototype(data, source)
    top = _Reader(source, {k: v for k, v in data.items() if k == "rig"})
    if nominal.measurement is None:
        top.fail("measurement", "missing table; a rig needs the drives' [measurement] chain (screw lead, encoder, rated torque)")
    meas = nominal.measurement
    rig = top.table("rig")
    t = rig.table("transmission")
    transmission = Transmission(stiffness=t.number("stiffness", positive=True), damping=t.number("damping", nonnegative=True))
    p = rig.table("payload")
    mass = p.number("mass", positive=True)
    inertia = p.vector("inertia", 6)
    payload = BodyInertia(mass, p.vector("com", 3), inertia)
    eig = np.linalg.eigvalsh(payload.inertia_matrix)
    if not eig[0] >= 0:
        p.fail("inertia", f"expected a positive semidefinite inertia tensor, eigenvalues are {eig.round(6).tolist()}")
    r = rig.table("ripple")
    amplitude = r.vector("amplitude", 3, nonnegative=True)
    ripple = Ripple(amplitude=amplitude, period=r.number("period", positive=True), phase=r.vector("phase", 3),
                    smoothing_velocity=r.number("smoothing_velocity", 1e-3, positive=True))
    fc = nominal.friction.Fc
    if nominal.friction.model != "none" and any(a >= c for a, c in zip(amplitude, fc)):
        r.fail("amplitude", f"expected ripple amplitudes below the Coulomb levels Fc = {list(fc)} N (friction must stay "
               f"dissipative), got {list(amplitude)}")
    d = rig.table("drive")
    bits = d.number("command_bits", positive=True)
    delay = d.number("delay_samples", nonnegative=True)
    for key, value in (("command_bits", bits), ("delay_samples", delay)):
        if value != int(value):
            d.fail(key, f"expected a whole number, got {value!r}")
    peak_ratio = d.number("peak_ratio", positive=True)
    if not peak_ratio > 1.0:
        d.fail("peak_ratio", f"expected the peak current over the continuous one, above 1, got {peak_ratio!r}")
    drive = DriveSpec(bandwidth=d.number("bandwidth", positive=True), continuous_force=meas.rated_force,
                      peak_ratio=peak_ratio, peak_time=d.number("peak_time", positive=True),
                      command_bits=int(bits), delay_samples=int(delay))
    e = rig.table("encoder")
    encoder = EncoderSpec(position_step=meas.position_step,
                          velocity=e.string("velocity", "backward-difference", choices=("backward-difference",)))
    top.check_unknown()
    return Rig(nominal, transmission, payload, ripple, drive, encoder, meas, str(source))


def load_rig(spec: str | Path = "rig") -> Rig:
    """Load and validate a rig file.

    Parameters
    ----------
    spec : str or Path
        ``"rig"`` (``models/prototypes/rig.toml``), another name in
        ``models/prototypes``, or a path.

    Raises
    ------
    ModelFileError
        When the file is missing, not TOML, or a key is invalid.
    """
    path = prototype_path(spec)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise ModelFileError(path, None, "rig file not found; expected \"rig\" or the path of a rig .toml file") from None
    except OSError as exc:
        raise ModelFileError(path, None, f"cannot read the file ({exc.strerror})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ModelFileError(path, None, f"not valid TOML ({exc})") from None
    return parse_rig(data, str(path))
