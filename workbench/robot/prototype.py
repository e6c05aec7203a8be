"""Prototype files: load and validate the description of one 3-PRS virtual prototype.

A prototype file (``models/prototypes/prototypeN.toml``) holds the geometry and
inertial data of the paper's Table III and the friction and actuator data of
Table IV, in SI units. :func:`load_prototype` turns it into an immutable
:class:`Prototype`; every error names the file, the key and what was expected.
"""

from __future__ import annotations

import math
import sys
from importlib import resources
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from workbench.errors import ModelFileError
from workbench.inputs import a_value

__all__ = [
    "Geometry",
    "BodyInertia",
    "PrismaticFriction",
    "RevoluteFriction",
    "MeasurementChain",
    "Prototype",
    "FRICTION_MODELS",
    "load_prototype",
    "parse_prototype",
    "prototype_path",
    "models_dir",
    "scenarios_dir",
    "data_dir",
    "data_path",
]

#: Largest magnitude of a number in a prototype file (SI units; the largest the workbench's own files hold,
#: a ball screw's axial stiffness, is about 2e8 N/m).
MAX_MAGNITUDE = 1e12

#: This package's top-level name: ``workbench``, or the name of the copy a built FMU carries
#: (:mod:`workbench.fmu.builder`), whose data (the prototype files) travel with it.
_PACKAGE = __name__.partition(".")[0]

#: Friction models a prototype file may name for its prismatic joints.
FRICTION_MODELS = ("none", "linear", "stribeck")


def data_dir(name: str) -> Path:
    """Return one of the workbench's data folders, ``"models"`` or ``"scenarios"``.

    Installed from a wheel, the folder is package data (``workbench/_data/<name>``, mapped in from
    the top-level folder at build time, see ``setup.py``), found through ``importlib.resources``.
    In a source checkout (an editable install) it is the repository's top-level folder.
    """
    if name not in ("models", "scenarios"):
        raise ValueError(f"data_dir: 'models' or 'scenarios', not {name!r}")
    packaged = Path(str(resources.files(_PACKAGE).joinpath("_data", name)))
    if packaged.is_dir():
        return packaged
    if _PACKAGE != "workbench":
        # the copy a built FMU carries, imported from an extraction of the FMU that has since been
        # deleted (the modules stay imported): the data of a later extraction on sys.path
        for entry in reversed(sys.path):
            candidate = Path(entry) / _PACKAGE / "_data" / name
            if candidate.is_dir():
                return candidate
    return Path(__file__).resolve().parents[2] / name


def data_path(path: str | Path) -> Path:
    """A file the user names: ``path`` itself if it exists, else the packaged file it names.

    A path that exists (relative to the working directory, or absolute) is the user's own file and is
    taken as it is. A relative path starting with ``models/`` or ``scenarios/`` that does not exist
    names the workbench's packaged copy (``scenarios/examples/pdplus_prototype3.toml`` works from
    any folder after a wheel install); anything else is returned unchanged (to be reported as not found).
    """
    p = Path(path)
    if p.exists() or p.is_absolute() or not p.parts or p.parts[0] not in ("models", "scenarios"):
        return p
    packaged = data_dir(p.parts[0]).joinpath(*p.parts[1:])
    return packaged if packaged.exists() else p


def models_dir() -> Path:
    """Return the workbench's ``models/`` folder (prototypes, identified models): see :func:`data_dir`."""
    return data_dir("models")


def scenarios_dir() -> Path:
    """Return the workbench's ``scenarios/`` folder (examples, trajectories, matrices): see :func:`data_dir`."""
    return data_dir("scenarios")


def prototype_path(spec: int | str | Path) -> Path:
    """Resolve a prototype given as 1, 2, 3, ``"prototype2"`` or a file path."""
    if isinstance(spec, (int, np.integer)) or (isinstance(spec, str) and spec.isdigit()):
        return models_dir() / "prototypes" / f"prototype{int(spec)}.toml"
    p = Path(spec)
    if p.suffix == "" and not p.exists():
        return models_dir() / "prototypes" / f"{p.name}.toml"
    return p


@dataclass(frozen=True)
class Geometry:
    """Kinematic parameters of the 3-PRS (Table III) and our workspace choices.

    Attributes
    ----------
    lm, lb, lr : float
        Side of the platform's joint triangle, side of the base triangle of rails,
        rod length (m).
    stroke : tuple of float
        Lower and upper slider position along each rail (m).
    home : float
        Slider position of the three legs at the level home pose (m).
    gravity : float
        Magnitude of gravity (m/s^2), acting along -z.
    """

    lm: float
    lb: float
    lr: float
    stroke: tuple[float, float]
    home: float
    gravity: float = 9.81

    @property
    def rb(self) -> float:
        """Circumradius of the triangle of rails (m)."""
        return self.lb / math.sqrt(3.0)

    @property
    def rm(self) -> float:
        """Circumradius of the platform's triangle of spherical joints (m)."""
        return self.lm / math.sqrt(3.0)


@dataclass(frozen=True)
class BodyInertia:
    """Mass, centre of mass and inertia of one body, in its body frame.

    Attributes
    ----------
    mass : float
        Mass (kg).
    com : tuple of float
        Centre of mass in the body frame (m).
    inertia : tuple of float
        Inertia tensor about the centre of mass, axes of the body frame,
        as ``(Ixx, Iyy, Izz, Ixy, Ixz, Iyz)`` (kg m^2).
    """

    mass: float
    com: tuple[float, float, float]
    inertia: tuple[float, float, float, float, float, float]

    @property
    def inertia_matrix(self) -> np.ndarray:
        """Inertia tensor about the centre of mass as a 3x3 array."""
        ixx, iyy, izz, ixy, ixz, iyz = self.inertia
        return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])

    def standard_parameters(self) -> np.ndarray:
        """The 10 standard inertial parameters about the body frame's origin.

        Returns
        -------
        ndarray, shape (10,)
            ``[m, mx, my, mz, Ixx, Ixy, Ixz, Iyy, Iyz, Izz]`` with the inertia
            taken about the origin of the body frame (parallel-axis theorem).
        """
        m = self.mass
        c = np.asarray(self.com, dtype=float)
        i_o = self.inertia_matrix + m * (c @ c * np.eye(3) - np.outer(c, c))
        return np.array([m, *(m * c), i_o[0, 0], i_o[0, 1], i_o[0, 2], i_o[1, 1], i_o[1, 2], i_o[2, 2]])


@dataclass(frozen=True)
class PrismaticFriction:
    """Friction at the three prismatic joints.

    ``model`` is ``"none"``, ``"linear"`` (``Fc*sign(v) + Fv*v``) or
    ``"stribeck"`` (``(Fc + (Fs - Fc) exp(-|v/vs|^ds)) sign(v) + Fv*v``);
    ``sign`` is regularised as ``clip(v / smoothing_velocity, -1, 1)``.
    """

    model: str
    Fc: tuple[float, float, float] = (0.0, 0.0, 0.0)
    Fv: tuple[float, float, float] = (0.0, 0.0, 0.0)
    Fs: tuple[float, float, float] | None = None
    vs: tuple[float, float, float] | None = None
    ds: tuple[float, float, float] | None = None
    smoothing_velocity: float = 1e-3


@dataclass(frozen=True)
class RevoluteFriction:
    """Coulomb friction torque ``Fr*sign(w)`` at the three revolute joints."""

    Fr: tuple[float, float, float]
    smoothing_velocity: float = 1e-3


@dataclass(frozen=True)
class MeasurementChain:
    """How the robot's drives measure, for identification experiments (a prototype file's ``[measurement]``).

    The position comes from an incremental encoder on the motor, turned into
    slider travel by the screw lead, so it is quantised to
    :attr:`position_step`; the force comes from the motor current, with white
    noise and a constant offset per drive, both given as fractions of the
    rated force. Velocities and accelerations are not measured: the
    identification differentiates the filtered, quantised position.

    Attributes
    ----------
    screw_lead : float
        Slider travel per motor revolution (m).
    encoder_counts : int
        Encoder counts per motor revolution (after quadrature decoding).
    rated_torque : float
        The motor's continuous (rated) torque (N m).
    screw_efficiency : float
        Ball-screw efficiency, torque to force.
    current_noise : float
        Standard deviation of the white noise on the force from current, as a fraction of the rated force.
    current_offset : float
        Standard deviation of each drive's constant offset, as a fraction of the rated force.
    """

    screw_lead: float
    encoder_counts: int
    rated_torque: float
    screw_efficiency: float
    current_noise: float
    current_offset: float

    @property
    def position_step(self) -> float:
        """Slider travel per encoder count (m)."""
        return self.screw_lead / self.encoder_counts

    @property
    def rated_force(self) -> float:
        """Rated force on the slider, ``2 pi eta T / lead`` (N)."""
        return 2.0 * math.pi * self.screw_efficiency * self.rated_torque / self.screw_lead


@dataclass(frozen=True)
class Prototype:
    """One virtual prototype of the 3-PRS: geometry, bodies, actuators, friction.

    Bodies are numbered as in the paper: 1, 4, 6 sliders; 2, 5, 7 rods; 3 the
    platform. The three legs share the slider and rod data.
    """

    name: str
    geometry: Geometry
    slider: BodyInertia
    rod: BodyInertia
    platform: BodyInertia
    J: tuple[float, float, float]
    friction: PrismaticFriction
    revolute_friction: RevoluteFriction | None = None
    description: str = ""
    source: str = field(default="", compare=False)
    measurement: MeasurementChain | None = None

    @property
    def total_mass(self) -> float:
        """Mass of all moving bodies (kg), without the actuators' equivalent mass."""
        return 3 * self.slider.mass + 3 * self.rod.mass + self.platform.mass

    @property
    def total_weight(self) -> float:
        """Weight of all moving bodies (N)."""
        return self.total_mass * self.geometry.gravity

    def without_friction(self) -> "Prototype":
        """The same prototype with every friction term removed."""
        from dataclasses import replace

        return replace(self, friction=PrismaticFriction("none"), revolute_friction=None)


# ---------------------------------------------------------------------------
# parsing


class _Reader:
    """Typed access to a parsed TOML table with errors naming file and key."""

    def __init__(self, path: str, data: dict, prefix: str = "", readers: list | None = None):
        self.path, self.data, self.prefix = path, data, prefix
        self.used: set[str] = set()
        self.readers = readers if readers is not None else []
        self.readers.append(self)

    def check_unknown(self) -> None:
        """Refuse keys that no part of the parser read (misspelt or meaningless here), in every table read."""
        for r in self.readers:
            for k in r.data:
                if k not in r.used:
                    known = ", ".join(sorted(r.used)) or "none"
                    r.fail(k, f"a known key of this table ({known}); is it misspelt?")

    def _key(self, key: str) -> str:
        return f"{self.prefix}{key}"

    def fail(self, key: str, expected: str):
        raise ModelFileError(self.path, self._key(key), expected)

    def has(self, key: str) -> bool:
        self.used.add(key)
        return key in self.data

    def table(self, key: str, required: bool = True) -> "_Reader | None":
        self.used.add(key)
        if key not in self.data:
            if required:
                self.fail(key, "missing table; expected a [" + self._key(key) + "] section")
            return None
        value = self.data[key]
        if not isinstance(value, dict):
            self.fail(key, f"expected a table, got {a_value(value)}")
        return _Reader(self.path, value, self._key(key) + ".", self.readers)

    def number(self, key: str, default: Any = ..., positive=False, nonnegative=False) -> float:
        self.used.add(key)
        if key not in self.data:
            if default is ...:
                self.fail(key, "missing key; expected a number")
            return default
        value = self.data[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            self.fail(key, f"expected a finite number, got {value!r}")
        if abs(value) > MAX_MAGNITUDE:  # products of such numbers overflow or lose every digit
            self.fail(key, f"expected a number of magnitude at most {MAX_MAGNITUDE:g} (SI units), got {value!r}")
        if positive and not value > 0:
            self.fail(key, f"expected a positive number, got {value!r}")
        if nonnegative and value < 0:
            self.fail(key, f"expected a non-negative number, got {value!r}")
        return float(value)

    def vector(self, key: str, n: int, default: Any = ..., positive=False, nonnegative=False):
        self.used.add(key)
        if key not in self.data:
            if default is ...:
                self.fail(key, f"missing key; expected a list of {n} numbers")
            return default
        value = self.data[key]
        if not isinstance(value, list) or len(value) != n or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value
        ):
            self.fail(key, f"expected a list of {n} finite numbers, got {value!r}")
        if any(abs(v) > MAX_MAGNITUDE for v in value):
            self.fail(key, f"expected numbers of magnitude at most {MAX_MAGNITUDE:g} (SI units), got {value!r}")
        if positive and not all(v > 0 for v in value):
            self.fail(key, f"expected {n} positive numbers, got {value!r}")
        if nonnegative and not all(v >= 0 for v in value):
            self.fail(key, f"expected {n} non-negative numbers, got {value!r}")
        return tuple(float(v) for v in value)

    def string(self, key: str, default: Any = ..., choices=None) -> str:
        self.used.add(key)
        if key not in self.data:
            if default is ...:
                self.fail(key, "missing key; expected a string")
            return default
        value = self.data[key]
        if not isinstance(value, str):
            self.fail(key, f"expected a string, got {value!r}")
        if choices is not None and value not in choices:
            self.fail(key, f"expected one of {', '.join(map(repr, choices))}, got {value!r}")
        return value


def _body(reader: _Reader) -> BodyInertia:
    mass = reader.number("mass", positive=True)
    com = reader.vector("com", 3)
    inertia = reader.vector("inertia", 6)
    body = BodyInertia(mass, com, inertia)
    eig = np.linalg.eigvalsh(body.inertia_matrix)
    if not eig[0] > 0:
        reader.fail("inertia", f"expected a positive definite inertia tensor, eigenvalues are {eig.round(6).tolist()}")
    if eig[2] > eig[0] + eig[1] + 1e-12 * eig[2]:
        reader.fail("inertia", "expected principal moments that satisfy the triangle inequality "
                    f"(each at most the sum of the other two), got {eig.round(6).tolist()}")
    return body


def parse_prototype(data: dict, source: str = "<prototype>") -> Prototype:
    """Validate a parsed prototype table and build a :class:`Prototype`.

    Parameters
    ----------
    data : dict
        The TOML document as parsed by :mod:`tomllib`.
    source : str
        File name used in error messages.

    Raises
    ------
    ModelFileError
        When a key is missing or a value is not what a prototype needs.
    """
    top = _Reader(source, data)
    g = top.table("geometry")
    stroke = g.vector("stroke", 2)
    if not stroke[0] < stroke[1]:
        g.fail("stroke", f"expected [lower, upper] with lower < upper, got {list(stroke)}")
    geometry = Geometry(
        lm=g.number("lm", positive=True),
        lb=g.number("lb", positive=True),
        lr=g.number("lr", positive=True),
        stroke=stroke,
        home=g.number("home"),
        gravity=g.number("gravity", 9.81, nonnegative=True),
    )
    if not stroke[0] <= geometry.home <= stroke[1]:
        g.fail("home", f"expected a slider position inside the stroke {list(stroke)}, got {geometry.home}")
    if geometry.lr <= abs(geometry.rb - geometry.rm):
        g.fail("lr", "expected a rod longer than the radial offset between rails and platform joints")

    b = top.table("bodies")
    slider = _body(b.table("slider"))
    rod = _body(b.table("rod"))
    platform = _body(b.table("platform"))

    act = top.table("actuators")
    J = act.vector("J", 3, nonnegative=True)

    f = top.table("friction")
    model = f.string("model", choices=FRICTION_MODELS)
    smoothing = f.number("smoothing_velocity", 1e-3, positive=True)
    if model == "none":
        friction = PrismaticFriction("none", smoothing_velocity=smoothing)
    elif model == "linear":
        friction = PrismaticFriction(
            "linear", Fc=f.vector("Fc", 3, nonnegative=True), Fv=f.vector("Fv", 3, nonnegative=True),
            smoothing_velocity=smoothing,
        )
    else:
        friction = PrismaticFriction(
            "stribeck",
            Fc=f.vector("Fc", 3, nonnegative=True),
            Fv=f.vector("Fv", 3, nonnegative=True),
            Fs=f.vector("Fs", 3, nonnegative=True),
            vs=f.vector("vs", 3, positive=True),
            ds=f.vector("ds", 3, positive=True),
            smoothing_velocity=smoothing,
        )
    revolute = None
    r = f.table("revolute", required=False)
    if r is not None:
        revolute = RevoluteFriction(
            Fr=r.vector("Fr", 3, nonnegative=True),
            smoothing_velocity=r.number("smoothing_velocity", 1e-3, positive=True),
        )
    measurement = None
    mt = top.table("measurement", required=False)
    if mt is not None:
        counts = mt.number("encoder_counts", positive=True)
        if counts != int(counts):
            mt.fail("encoder_counts", f"expected a whole number of counts per revolution, got {counts!r}")
        eff = mt.number("screw_efficiency", positive=True)
        if eff > 1:
            mt.fail("screw_efficiency", f"expected a fraction in (0, 1], got {eff!r}")
        measurement = MeasurementChain(
            screw_lead=mt.number("screw_lead", positive=True),
            encoder_counts=int(counts),
            rated_torque=mt.number("rated_torque", positive=True),
            screw_efficiency=eff,
            current_noise=mt.number("current_noise", nonnegative=True),
            current_offset=mt.number("current_offset", nonnegative=True),
        )
    name = top.string("name", Path(source).stem)
    description = top.string("description", "")
    top.has("rig")  # a rig file's own tables: read and checked by workbench.robot.rig
    top.check_unknown()
    return Prototype(
        name=name,
        geometry=geometry,
        slider=slider,
        rod=rod,
        platform=platform,
        J=J,
        friction=friction,
        revolute_friction=revolute,
        description=description,
        source=str(source),
        measurement=measurement,
    )


def load_prototype(spec: int | str | Path) -> Prototype:
    """Load and validate a prototype file.

    Parameters
    ----------
    spec : int, str or Path
        ``1``, ``2``, ``3`` (the paper's prototypes in ``models/prototypes``),
        a name such as ``"prototype2"``, or the path of a prototype file.

    Returns
    -------
    Prototype

    Raises
    ------
    ModelFileError
        When the file is missing, is not valid TOML, or a key is invalid.
    """
    from workbench.inputs import read_toml

    path = prototype_path(spec)
    data = read_toml(path, "prototype file", ModelFileError, hint="1, 2, 3 or the path of a .toml file")
    return parse_prototype(data, str(path))
