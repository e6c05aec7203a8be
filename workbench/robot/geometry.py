"""Frames and fixed geometric quantities of the 3-PRS: where every joint sits.

Conventions (SI units):

* World frame: origin at the centroid of the triangle of rails, in the plane of
  slider position ``q = 0``; ``z`` up, gravity along ``-z``.
* Leg ``i`` (1, 2, 3) has its rail at azimuth ``theta_i`` = 210, 330, 90 degrees,
  radial unit vector ``u_i`` and tangential unit vector ``w_i = e_z x u_i``. The
  rail is the vertical line through ``rb * u_i``.
* Slider ``i`` (bodies 1, 4, 6): origin at the revolute joint ``B_i = rb*u_i + q_i*e_z``,
  axes parallel to world. It only translates.
* Rod ``i`` (bodies 2, 5, 7): origin at ``B_i``, ``x`` along the rod towards the
  spherical joint ``S_i``, ``z`` along the revolute axis ``w_i``, ``y = z x x``. Its
  revolute angle ``phi_i`` is measured about ``w_i`` from the vertical:
  ``S_i - B_i = lr * (sin(phi_i) u_i + cos(phi_i) e_z)``; it is negative when the
  spherical joint lies inside the rail's radius, as at the level pose.
* Platform (body 3): origin at the spherical joint of leg 1, ``x`` along the edge
  to joint 2, ``z`` normal to the plane of the joints, ``y = z x x``. Its joints
  sit at ``(0, 0, 0)``, ``(lm, 0, 0)``, ``(lm/2, lm*sqrt(3)/2, 0)`` in this frame.
* Platform pose: the centroid ``C`` of the joint triangle at ``(x, y, z)`` and the
  orientation ``R = Rz(yaw) Ry(pitch) Rx(roll)`` of the platform frame. At the
  level pose ``R = I`` and the joint triangle is the rail triangle shrunk to ``rm``.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "LEG_AZIMUTH",
    "BODY_NAMES",
    "SLIDER_BODIES",
    "ROD_BODIES",
    "PLATFORM_BODY",
    "radial_axes",
    "tangential_axes",
    "platform_joints",
    "platform_centroid",
    "rpy_matrix",
    "rpy_from_matrix",
]

#: Azimuth of each leg's rail in the base (rad).
LEG_AZIMUTH = np.radians([210.0, 330.0, 90.0])

#: Body names in the paper's numbering, index 0 is body 1.
BODY_NAMES = ("slider1", "rod1", "platform", "slider2", "rod2", "slider3", "rod3")
#: Zero-based body indices of the sliders, rods and platform, leg by leg.
SLIDER_BODIES = (0, 3, 5)
ROD_BODIES = (1, 4, 6)
PLATFORM_BODY = 2


def radial_axes() -> np.ndarray:
    """Radial unit vectors ``u_i`` of the three rails, shape (3, 3), one row per leg."""
    return np.stack([np.cos(LEG_AZIMUTH), np.sin(LEG_AZIMUTH), np.zeros(3)], axis=1)


def tangential_axes() -> np.ndarray:
    """Revolute axes ``w_i = e_z x u_i``, shape (3, 3), one row per leg."""
    return np.stack([-np.sin(LEG_AZIMUTH), np.cos(LEG_AZIMUTH), np.zeros(3)], axis=1)


def platform_joints(lm: float) -> np.ndarray:
    """Spherical joint positions in the platform frame, shape (3, 3), one row per leg."""
    h = lm * math.sqrt(3.0) / 2.0
    return np.array([[0.0, 0.0, 0.0], [lm, 0.0, 0.0], [lm / 2.0, h, 0.0]])


def platform_centroid(lm: float) -> np.ndarray:
    """Centroid of the joint triangle in the platform frame."""
    return platform_joints(lm).mean(axis=0)


def rpy_matrix(roll, pitch, yaw) -> np.ndarray:
    """Rotation ``Rz(yaw) Ry(pitch) Rx(roll)``; broadcasts, shape (..., 3, 3)."""
    roll, pitch, yaw = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (roll, pitch, yaw)))
    cr, sr, cp, sp, cy, sy = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
    r = np.empty(roll.shape + (3, 3))
    r[..., 0, 0] = cy * cp
    r[..., 0, 1] = cy * sp * sr - sy * cr
    r[..., 0, 2] = cy * sp * cr + sy * sr
    r[..., 1, 0] = sy * cp
    r[..., 1, 1] = sy * sp * sr + cy * cr
    r[..., 1, 2] = sy * sp * cr - cy * sr
    r[..., 2, 0] = -sp
    r[..., 2, 1] = cp * sr
    r[..., 2, 2] = cp * cr
    return r


def rpy_from_matrix(r: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Roll, pitch, yaw of ``R = Rz(yaw) Ry(pitch) Rx(roll)`` (pitch within +-90 deg)."""
    roll = np.arctan2(r[..., 2, 1], r[..., 2, 2])
    pitch = np.arcsin(np.clip(-r[..., 2, 0], -1.0, 1.0))
    yaw = np.arctan2(r[..., 1, 0], r[..., 0, 0])
    return roll, pitch, yaw
