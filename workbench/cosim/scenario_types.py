"""What a scenario is: the immutable :class:`Scenario` of FMUs, connections, records and time grid.

The file formats that produce one are read elsewhere (TOML scenarios by
:mod:`workbench.cosim.scenario_file`, SSP archives by :mod:`workbench.cosim.ssp_import`);
:mod:`workbench.cosim.check` checks one against its FMUs' model descriptions.
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

__all__ = ["ALGORITHMS", "MAX_STEPS", "FILE_PARAMETERS", "CONVERSIONS", "FMUSpec", "Connection", "Metrics",
           "Scenario", "n_steps", "derived_seed", "stop_problem"]

#: Master algorithms a scenario may name.
ALGORITHMS = ("gauss-seidel", "jacobi")

#: Most communication steps a scenario may ask for (about 32 years at 1 ms); the recorder's
#: memory is checked against the machine's when the FMUs' signals are known (see the master).
MAX_STEPS = 10**12

#: Parameters of the workbench's own FMUs that name a file, and the kind of file:
#: a ``file:`` value must load as that kind.
FILE_PARAMETERS = {
    ("trajectory", "trajectory_file"): "trajectory",
    ("plant", "prototype"): "prototype",
    ("controller", "prototype"): "prototype",
    ("controller", "model"): "model",
}

#: What a connection's ``convert`` may say: ``"checked"`` connects integers of different types (width
#: or signedness), failing the run on a value outside the target's range.
CONVERSIONS = ("checked",)


@dataclass(frozen=True)
class FMUSpec:
    """One FMU of a scenario.

    Attributes
    ----------
    name : str
        Instance name (the key under ``[fmus]``).
    source : str
        A workbench FMU name when ``builtin`` is True, else an absolute ``.fmu`` path.
    builtin : bool
        Whether ``source`` names one of the workbench's own FMUs.
    parameters : tuple of (str, value)
        Start values to set before initialisation; ``file:`` strings resolved to
        absolute paths (without the prefix).
    order : float
        Position in the sweep (ties keep file order).
    file_parameters : tuple of str
        The parameters given as ``file:`` (their values are absolute paths of
        regular files; for the workbench's own FMUs, files of the expected kind).
    implementation : str
        ``"python"`` or ``"native"``: which form of a workbench FMU is asked for
        (:mod:`workbench.cosim.implementation`).
    """

    name: str
    source: str
    builtin: bool
    parameters: tuple[tuple[str, Any], ...] = ()
    order: float = math.inf
    file_parameters: tuple[str, ...] = ()
    implementation: str = "python"

    def parameter_dict(self) -> dict[str, Any]:
        """Return the parameters as a new dict."""
        return dict(self.parameters)


@dataclass(frozen=True)
class Connection:
    """``to = gain * from + offset`` between two FMU variables."""

    src_fmu: str
    src_var: str
    dst_fmu: str
    dst_var: str
    gain: float = 1.0
    offset: float = 0.0
    key: str = "connections"
    convert: str | None = None

    @property
    def src(self) -> str:
        """``"fmu.var"`` of the source."""
        return f"{self.src_fmu}.{self.src_var}"

    @property
    def dst(self) -> str:
        """``"fmu.var"`` of the destination."""
        return f"{self.dst_fmu}.{self.dst_var}"


@dataclass(frozen=True)
class Metrics:
    """Reference and actual variables whose RMS difference is reported (eq. 16)."""

    reference: tuple[str, ...]
    actual: tuple[str, ...]


@dataclass(frozen=True)
class Scenario:
    """A validated, immutable scenario spec (not yet bound to loaded FMUs).

    Attributes
    ----------
    path : Path
        The scenario file.
    name : str
    start, stop, step : float
        Time grid, s.
    algorithm : str
        One of :data:`ALGORITHMS`.
    seed : int
    fmus : tuple of FMUSpec
        In sweep order.
    connections : tuple of Connection
    record : tuple of str
        ``"fmu.var"`` or ``"fmu.*"`` patterns.
    record_every : int
    metrics : Metrics or None
    files : tuple of Path
        Every file merged into this spec, the extended ones first.
    """

    path: Path
    name: str
    start: float
    stop: float
    step: float
    algorithm: str
    seed: int
    fmus: tuple[FMUSpec, ...]
    connections: tuple[Connection, ...] = ()
    record: tuple[str, ...] = ()
    record_every: int = 1
    metrics: Metrics | None = None
    files: tuple[Path, ...] = ()

    def fmu(self, name: str) -> FMUSpec:
        """Return the FMU spec called ``name``."""
        for f in self.fmus:
            if f.name == name:
                return f
        raise KeyError(name)


def stop_problem(start: float, stop: float, step: float) -> str | None:
    """What is wrong with a stop time that is not a whole number of steps after start, else None.

    The master takes whole communication steps; a stop between two of them would end the run
    early, so such a scenario is refused at load (one line naming the two stops that fit).
    """
    r = (stop - start) / step
    n = n_steps(start, stop, step)
    if not math.isfinite(r) or abs(r - n) <= 1e-9 * max(1.0, abs(r)):
        return None
    return (f"a whole number of steps of {step:g} s after start ({start:g} s); {stop:g} s is {r:.6g} steps: "
            f"use stop = {start + n * step:.12g} or {start + (n + 1) * step:.12g}, or a step that divides "
            f"{stop - start:g} s")


def n_steps(start: float, stop: float, step: float) -> int:
    """Number of communication steps from ``start`` to ``stop``.

    ``(stop - start) / step`` rounded to the nearest integer when within 1e-9
    of it (so 1.0 / 0.001 gives 1000, not 999), else rounded down: the run
    ends at ``start + n * step <= stop``.
    """
    r = (stop - start) / step
    if not math.isfinite(r):
        return MAX_STEPS + 1 if r > 0 else 0
    n = round(r)
    return int(n) if abs(r - n) <= 1e-9 * max(1.0, abs(r)) else int(math.floor(r))


def derived_seed(seed: int, fmu_name: str) -> int:
    """Seed given to an FMU's ``seed`` parameter when the scenario does not set it.

    Deterministic in (scenario seed, FMU name), different for two FMUs of one run.
    """
    return int((seed * 1_000_003 + zlib.crc32(fmu_name.encode())) % 2**31)
