"""Checks of an identified model on the robot model alone: its relative force error, and whether its mass matrix is physical.

numpy only, on :mod:`workbench.robot`; the pipeline (:mod:`workbench.experiments.pipeline`)
reports both for Model 1, Model 2 and the true model.
"""

from __future__ import annotations

import numpy as np

from workbench.identification.base import BaseOptions, random_samples
from workbench.robot import dynamics as dyn
from workbench.robot import kinematics as kin
from workbench.robot.dynamic_model import DynamicModel

__all__ = ["relative_error", "least_rigid_body_eigenvalue"]


def relative_error(pred: np.ndarray, tau: np.ndarray) -> float:
    """Relative RMS error ``|pred - tau| / |tau|`` over all samples and joints."""
    return float(np.linalg.norm(pred - tau) / np.linalg.norm(tau))


#: The regressor of ``M`` at random workspace poses, per (geometry, number, seed): evaluated once per process
#: (every model checked at those poses is then one product with it).
_POSES: dict = {}
#: Keeps the 70 rigid-body parameters of a 79-vector, zeroes J and friction.
_RIGID_BODY = np.r_[np.ones(70), np.zeros(dyn.N_PARAMETERS - 70)]


def least_rigid_body_eigenvalue(model: DynamicModel, geometry, n_poses: int = 1000, seed: int = 0) -> float:
    """Least eigenvalue (kg) of a model's rigid-body mass matrix ``M - diag(J)`` over random workspace poses.

    ``J`` and the friction parameters are set to zero and ``M`` evaluated at
    ``n_poses`` poses drawn inside the stroke (5 cm from its ends, away from
    singular poses; :func:`~workbench.identification.base.random_samples`).
    A physically consistent model has a positive value at every pose.
    """
    key = (geometry, n_poses, seed)
    if key not in _POSES:
        if len(_POSES) >= 4:  # a few geometries per process, each about 8 MB at 1000 poses
            _POSES.pop(next(iter(_POSES)))
        q, _, _ = random_samples(geometry, BaseOptions(n_samples=n_poses, seed=seed))
        _POSES[key] = dyn.mass_matrix_regressor(geometry, q, kin.forward_kinematics(geometry, q))
    m = dyn.mass_matrix_from_regressor(_POSES[key], model.equivalent_vector() * _RIGID_BODY)
    return float(np.min(np.linalg.eigvalsh(m)))

