"""The workbench's own FMUs: pythonfmu slave scripts and the code that builds them (:mod:`workbench.fmu.builder`)."""

__all__: list[str] = []
