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


#: Random workspace poses and their configurations, per (geometry, number, seed): drawn once per process.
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
        q, _, _ = random_samples(geometry, BaseOptions(n_samples=n_poses, seed=seed))
        _POSES[key] = _unit_acceleration_regressor(geometry, q, kin.forward_kinematics(geometry, q))
    w = _POSES[key]
    # M(q) as dyn.mass_matrix computes it (the same operations on the same regressor, computed once per
    # pose set: a robustness study checks every draw at the same poses)
    phi = model.equivalent_vector() * _RIGID_BODY
    tau = (w @ phi[:73]).reshape(-1, 4, 3)
    m = np.swapaxes(tau[:, :3] - tau[:, 3:], 1, 2)
    return float(np.min(np.linalg.eigvalsh(m)))


def _unit_acceleration_regressor(geometry, q, config) -> np.ndarray:
    """The rigid-body and actuator columns of the regressor at rest with unit accelerations, then gravity
    alone, per pose (shape (4 N, 3, 73)): the samples of :func:`workbench.robot.dynamics.mass_matrix`."""
    n = q.shape[0]
    qq = np.repeat(q, 4, axis=0)
    ddq = np.tile(np.vstack([np.eye(3), np.zeros(3)]), (n, 1))
    def rep(a: np.ndarray) -> np.ndarray:
        return np.repeat(a, 4, axis=0)

    big = kin.Configuration(q=rep(config.q), phi=rep(config.phi), joints=rep(config.joints),
                            centroid=rep(config.centroid), rotation=rep(config.rotation), rpy=rep(config.rpy))
    return dyn.regressor(geometry, qq, np.zeros_like(qq), ddq, big)[..., :73]
