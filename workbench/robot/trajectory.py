"""Fourier-series joint trajectories of eq. (15): evaluation and trajectory files.

Per actuated joint ``i`` (slider positions, m) the paper's eq. (15) reads::

    qd_i(t) = q0_i + sum_{j=1..nH} [ a_ij / (2 pi f j) sin(2 pi f j t)
                                   - b_ij / (2 pi f j) cos(2 pi f j t) ]

so that ``dqd_i = sum_j a_ij cos(w_j t) + b_ij sin(w_j t)`` with ``w_j = 2 pi f j``:
``a`` and ``b`` are velocity amplitudes (m/s).

A trajectory file is TOML in SI units::

    f = 0.1                        # fundamental frequency, Hz
    nH = 11                        # number of harmonics
    q0 = [0.30, 0.30, 0.30]        # offsets, m (one per joint)
    a = [[...nH values...], [...], [...]]   # m/s, 3 rows of nH
    b = [[...], [...], [...]]               # m/s
    description = "optional text"

numpy only; errors are :class:`~workbench.errors.ModelFileError` naming the
file, the key and what was expected.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from workbench.errors import ModelFileError

__all__ = ["FourierTrajectory", "FourierSampler", "load_trajectory", "parse_trajectory", "trajectory_to_toml", "N_JOINTS"]

#: Number of actuated joints of the 3-PRS.
N_JOINTS = 3


@dataclass(frozen=True)
class FourierTrajectory:
    """The coefficients of eq. (15) for every joint.

    Attributes
    ----------
    f : float
        Fundamental frequency, Hz (> 0).
    q0 : numpy.ndarray
        Offsets, shape (n_joints,), m.
    a, b : numpy.ndarray
        Velocity amplitudes, shape (n_joints, nH), m/s.
    description : str
    """

    f: float
    q0: np.ndarray
    a: np.ndarray
    b: np.ndarray
    description: str = ""

    def __post_init__(self) -> None:
        for name in ("q0", "a", "b"):
            arr = np.array(getattr(self, name), dtype=float)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        # one stacked matrix for :meth:`sample`: rows q, dq, ddq of every joint,
        # columns the sines then the cosines of the harmonics
        if self.a.ndim == 2 and self.a.shape == self.b.shape and self.f > 0:
            w = 2.0 * math.pi * self.f * np.arange(1, self.a.shape[1] + 1)
            coef = np.vstack([np.hstack([self.a / w, -self.b / w]), np.hstack([self.b, self.a]),
                              np.hstack([-self.a * w, self.b * w])])
            object.__setattr__(self, "_w", w)
            object.__setattr__(self, "_coef", coef)
            object.__setattr__(self, "_offset", np.concatenate([self.q0, np.zeros(2 * self.q0.size)]))

    @property
    def n_harmonics(self) -> int:
        """nH, the number of harmonics."""
        return self.a.shape[1]

    @property
    def n_joints(self) -> int:
        """Number of joints (rows)."""
        return self.q0.shape[0]

    @property
    def period(self) -> float:
        """1 / f, s: the trajectory repeats with this period."""
        return 1.0 / self.f

    def evaluate(self, t: float | np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Reference position, velocity and acceleration at time(s) ``t``.

        Parameters
        ----------
        t : float or array_like
            Time(s), s.

        Returns
        -------
        q, dq, ddq : numpy.ndarray
            Shape (n_joints,) for scalar ``t``, else (n_joints, len(t)); m, m/s, m/s^2.
        """
        scalar = np.ndim(t) == 0
        tt = np.atleast_1d(np.asarray(t, dtype=float))
        w = 2.0 * math.pi * self.f * np.arange(1, self.n_harmonics + 1)  # (nH,)
        wt = np.outer(w, tt)  # (nH, nt)
        s, c = np.sin(wt), np.cos(wt)
        a_w, b_w = self.a / w, self.b / w
        q = self.q0[:, None] + a_w @ s - b_w @ c
        dq = self.a @ c + self.b @ s
        ddq = (self.b * w) @ c - (self.a * w) @ s
        if scalar:
            return q[:, 0], dq[:, 0], ddq[:, 0]
        return q, dq, ddq

    def sample(self, t: float) -> list[float]:
        """Position, velocity and acceleration of every joint at one time, as 3 x n_joints floats.

        The series evaluated as :meth:`program` defines it (the order of every
        operation fixed, no BLAS), the values the trajectory FMUs output: the
        same as :meth:`evaluate` within its round-off. For many calls use
        :meth:`sampler`, which compiles the program once.
        """
        return list(self.sampler()(t))

    def program(self):
        """The series of eq. (15) at one time ``t`` as a traced :class:`~workbench.robot.tracer.Program`.

        The one definition the Python and the native trajectory FMUs are
        generated from (:meth:`sampler` compiles it to Python; the native FMU
        renders it as C), so both give the same floats on every machine with
        the same C math library. Input ``t`` (s); outputs ``qd``, ``dqd``,
        ``ddqd`` of every joint (3 x n_joints). Per output row ``k`` of the
        stacked coefficients (sines, then cosines of the harmonics ``w_j t``)
        the products are summed left to right, the offset ``q0`` last.
        """
        if self.__dict__.get("_program") is None:
            from workbench.robot.tracer import Tape

            tape = Tape()
            t = tape.input("t")
            wt = [float(w) * t for w in self._w]
            sc = [tape.sin(x) for x in wt] + [tape.cos(x) for x in wt]
            outputs = []
            for row, off in zip(self._coef, self._offset):
                acc = float(row[0]) * sc[0]
                for c, v in zip(row[1:], sc[1:]):
                    acc = acc + float(c) * v
                outputs.append(acc + float(off))
            object.__setattr__(self, "_program", tape.program(outputs, [t]))
        return self._program

    def sampler(self) -> "FourierSampler":
        """A :class:`FourierSampler` of this trajectory: :meth:`program` compiled to Python once."""
        return FourierSampler(self)

    def peak_speed(self, samples: int = 4000) -> np.ndarray:
        """Largest |dq| per joint over one period, m/s (sampled)."""
        t = np.linspace(0.0, self.period, samples, endpoint=False)
        return np.abs(self.evaluate(t)[1]).max(axis=1)


class FourierSampler:
    """:meth:`FourierTrajectory.program` compiled to a Python function, for one sample per call.

    The running counterpart of the immutable trajectory, for a co-simulation
    step: the values of :meth:`FourierTrajectory.sample`, bit for bit, and of
    the native trajectory FMU generated from the same program.
    """

    __slots__ = ("_f",)

    def __init__(self, trajectory: FourierTrajectory):
        self._f = trajectory.program().compile("fourier_series")

    def __call__(self, t: float) -> tuple[float, ...]:
        """Position, velocity and acceleration of every joint at ``t`` (3 x n_joints floats)."""
        return self._f(float(t))


_TRAJECTORY_KEYS = ("f", "nH", "q0", "a", "b", "description")


def parse_trajectory(data: Mapping[str, Any], path: str | Path = "<trajectory>") -> FourierTrajectory:
    """Build a :class:`FourierTrajectory` from a parsed trajectory table.

    Raises
    ------
    ModelFileError
        Naming the key and what was expected.
    """
    for key in data:
        if key not in _TRAJECTORY_KEYS:
            raise ModelFileError(path, key, f"a known key ({', '.join(_TRAJECTORY_KEYS)}); is it misspelt?")
    for key in ("f", "nH", "q0", "a", "b"):
        if key not in data:
            raise ModelFileError(path, key, "a value (required key is missing)")
    f = data["f"]
    if isinstance(f, bool) or not isinstance(f, (int, float)) or not f > 0 or not math.isfinite(f):
        raise ModelFileError(path, "f", f"a fundamental frequency > 0 Hz, got {f!r}")
    nh = data["nH"]
    if isinstance(nh, bool) or not isinstance(nh, int) or nh < 1:
        raise ModelFileError(path, "nH", f"an integer >= 1, got {nh!r}")
    try:
        q0 = np.array(data["q0"], dtype=float)
    except (TypeError, ValueError):
        raise ModelFileError(path, "q0", "a list of numbers (m)") from None
    if q0.ndim != 1 or q0.size < 1 or not np.all(np.isfinite(q0)):
        raise ModelFileError(path, "q0", f"a list of {N_JOINTS} finite numbers (m)")
    n = q0.size
    coeffs = {}
    for key in ("a", "b"):
        try:
            arr = np.array(data[key], dtype=float)
        except (TypeError, ValueError):
            raise ModelFileError(path, key, f"{n} lists of {nh} numbers (m/s)") from None
        if arr.shape != (n, nh) or not np.all(np.isfinite(arr)):
            raise ModelFileError(path, key, f"{n} lists of {nh} finite numbers (m/s), got shape {arr.shape}")
        coeffs[key] = arr
    desc = data.get("description", "")
    return FourierTrajectory(float(f), q0, coeffs["a"], coeffs["b"], str(desc))


def load_trajectory(path: str | Path) -> FourierTrajectory:
    """Read a trajectory TOML file (format in the module docstring)."""
    from workbench.inputs import read_toml

    path = Path(path)
    data = read_toml(path, "trajectory file", ModelFileError)
    return parse_trajectory(data, path)


def trajectory_to_toml(traj: FourierTrajectory) -> str:
    """Return the TOML text of a trajectory file holding ``traj``."""

    def row(v: np.ndarray) -> str:
        return "[" + ", ".join(repr(float(x)) for x in v) + "]"

    lines = []
    if traj.description:
        lines.append(f"description = {traj.description!r}".replace("'", '"'))
    lines += [
        f"f = {traj.f!r}",
        f"nH = {traj.n_harmonics}",
        f"q0 = {row(traj.q0)}",
        "a = [" + ", ".join(row(r) for r in traj.a) + "]",
        "b = [" + ", ".join(row(r) for r in traj.b) + "]",
    ]
    return "\n".join(lines) + "\n"
