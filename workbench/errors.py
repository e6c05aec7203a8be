"""The workbench's exception types: one family for every error a user can cause."""

from __future__ import annotations

__all__ = [
    "WorkbenchError",
    "ModelFileError",
    "WorkspaceError",
    "ScenarioError",
    "FMUError",
    "IdentificationError",
]


class WorkbenchError(Exception):
    """An error the user can act on; the CLI prints its message as one line.

    Parameters
    ----------
    message : str
        What went wrong, naming the file, the key and what was expected.
    """


class ModelFileError(WorkbenchError):
    """A model file (prototype, identified model, trajectory) is missing or invalid."""

    def __init__(self, path, key: str | None, expected: str):
        self.path = str(path)
        self.key = key
        self.expected = expected
        where = f"{self.path}: {key}" if key else self.path
        super().__init__(f"{where}: {expected}")


class WorkspaceError(WorkbenchError):
    """A pose or joint position lies outside the robot's workspace or strokes."""


class ScenarioError(WorkbenchError):
    """A scenario or matrix file is invalid."""


class FMUError(WorkbenchError):
    """An FMU failed to load, instantiate or step."""


class IdentificationError(WorkbenchError):
    """Identification data or settings cannot give a trustworthy model."""
