"""What the plant reports: its outputs at a time (:class:`PlantOutputs`) and the bodies' states (:class:`BodyStates`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["PlantOutputs", "BodyStates"]


@dataclass(frozen=True)
class PlantOutputs:
    """The plant's state and outputs at time ``t``.

    Attributes
    ----------
    t : float
        Simulation time (s).
    q, dq, ddq : ndarray, shape (3,)
        Slider positions (m), velocities (m/s) and accelerations (m/s^2).
    phi, dphi : ndarray, shape (3,)
        Revolute angles of the rods from the vertical (rad) and their rates.
    pose : ndarray, shape (6,)
        Platform pose ``x, y, z, roll, pitch, yaw`` (m, rad), conventions of
        :mod:`workbench.robot.geometry`.
    tau : ndarray, shape (3,)
        Actuator forces applied over the last step (N), along ``+z``.
    """

    t: float
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    phi: np.ndarray
    dphi: np.ndarray
    pose: np.ndarray
    tau: np.ndarray

    @classmethod
    def _make(cls, t, q, dq, ddq, phi, dphi, pose, tau) -> "PlantOutputs":
        """Build without the frozen dataclass ``__init__`` (one ``object.__setattr__`` per field);
        the plant makes one of these every communication step."""
        obj = object.__new__(cls)
        obj.__dict__.update(t=t, q=q, dq=dq, ddq=ddq, phi=phi, dphi=dphi, pose=pose, tau=tau)
        return obj


@dataclass(frozen=True)
class BodyStates:
    """Position and motion of the 7 bodies as Exudyn computes them (world frame).

    Body order is the paper's numbering minus one
    (:data:`workbench.robot.geometry.BODY_NAMES`); positions and velocities are
    of each body frame's origin.

    Attributes
    ----------
    origins, velocities, angular_velocities : ndarray, shape (7, 3)
    rotations : ndarray, shape (7, 3, 3)
        Columns are the body axes in world coordinates.
    """

    origins: np.ndarray
    rotations: np.ndarray
    velocities: np.ndarray
    angular_velocities: np.ndarray
