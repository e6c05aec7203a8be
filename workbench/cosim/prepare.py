"""A scenario's FMUs as files: the workbench's own FMUs named in a scenario resolved to built ``.fmu`` files.

The one place of the engine that calls the builder (:mod:`workbench.fmu.builder`);
the master (:mod:`workbench.cosim.master`) is given the paths and builds nothing.
"""

from __future__ import annotations

from pathlib import Path

from workbench.cosim.scenario_types import Scenario
from workbench.errors import FMUError, ScenarioError

__all__ = ["resolve_fmu_paths"]


def resolve_fmu_paths(scenario: Scenario, *, fmu_dir: Path | None = None, build: bool = True) -> dict[str, Path]:
    """Return FMU name -> ``.fmu`` path, building the workbench's own FMUs as needed.

    Parameters
    ----------
    scenario : Scenario
    fmu_dir : Path, optional
        Where the workbench's own FMUs are built; default
        :func:`workbench.fmu.builder.default_fmu_dir`.
    build : bool
        Build the workbench's FMUs that are missing or outdated; when False, a
        missing one is an error.

    Raises
    ------
    ScenarioError
        Naming the FMU's key, when a workbench FMU does not build or (``build=False``) is not built.
    """
    from workbench.fmu import builder as builder

    if fmu_dir is not None and any(s.builtin for s in scenario.fmus):
        d = Path(fmu_dir)
        if d.exists() and not d.is_dir():
            raise ScenarioError(f"{d}: --fmu-dir: a folder for the workbench's FMUs, this is a file")
    out: dict[str, Path] = {}
    for spec in scenario.fmus:
        if not spec.builtin:
            out[spec.name] = Path(spec.source)
            continue
        if build:
            try:
                out[spec.name] = builder.build_fmu(spec.source, fmu_dir)
            except FMUError as exc:
                raise ScenarioError(f"{scenario.path}: fmus.{spec.name}.fmu: a workbench FMU that builds ({exc})") from None
        else:
            p = builder.fmu_path(spec.source, fmu_dir)
            if not p.is_file():
                raise ScenarioError(f"{scenario.path}: fmus.{spec.name}.fmu: a built FMU at {p} (run 'workbench build')")
            out[spec.name] = p
    return out
