"""Straight-line scalar form of the robot model: fast single samples and code generation.

The numpy functions of :mod:`workbench.robot.kinematics` and
:mod:`workbench.robot.dynamics` serve batches; for one sample per control step
their per-call overhead dominates. This module writes the same model as
straight-line scalar arithmetic on a different, explicit parametrisation: the
three rod angles ``phi`` are the dependent coordinates, the three edges of the
platform's joint triangle the constraints (``|S_i - S_j| = lm``), so every
linear solve is a 3x3 one done by cofactors, and the platform's angular
velocity follows from its frame axes as ``w = 1/2 sum_k a_k x da_k``.

The functions are generic in the number type: called with floats (and the
:mod:`math` module as ``fn``) they are the fast path; called with the
tracer variables of :mod:`workbench.robot.tracer` they record the
straight-line program from which fast Python, C code and operation counts
are generated. Tests hold them equal to the numpy
model to round-off.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import ModuleType

from workbench.errors import WorkspaceError
from workbench.robot import geometry as geo
from workbench.robot.prototype import Geometry

__all__ = ["Constants", "constants", "fk_newton_step", "fk_failure", "rod_angle_jacobian",
           "regressor_scalar"]

_PAIRS = ((0, 1), (1, 2), (2, 0))
_HALF_SQRT3 = math.sqrt(3.0) / 2.0


@dataclass(frozen=True)
class Constants:
    """Geometric constants the scalar model needs (floats or symbols)."""

    rb: object
    lr: object
    lm: object
    gravity: object
    ux: tuple
    uy: tuple


def constants(geometry: Geometry) -> Constants:
    """Float constants of a geometry."""
    u = geo.radial_axes()
    return Constants(
        geometry.rb, geometry.lr, geometry.lm, geometry.gravity,
        tuple(float(v) for v in u[:, 0]), tuple(float(v) for v in u[:, 1]),
    )


def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def _solve3(a, rhs):
    """Solve a 3x3 system by cofactors; ``a`` is a tuple of rows, ``rhs`` a list of columns."""
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = a
    c00 = a11 * a22 - a12 * a21
    c01 = a12 * a20 - a10 * a22
    c02 = a10 * a21 - a11 * a20
    det = a00 * c00 + a01 * c01 + a02 * c02
    inv = 1 / det
    i00, i10, i20 = c00 * inv, c01 * inv, c02 * inv
    i01 = (a02 * a21 - a01 * a22) * inv
    i11 = (a00 * a22 - a02 * a20) * inv
    i21 = (a01 * a20 - a00 * a21) * inv
    i02 = (a01 * a12 - a02 * a11) * inv
    i12 = (a02 * a10 - a00 * a12) * inv
    i22 = (a00 * a11 - a01 * a10) * inv
    out = []
    for b0, b1, b2 in rhs:
        out.append((i00 * b0 + i01 * b1 + i02 * b2, i10 * b0 + i11 * b1 + i12 * b2, i20 * b0 + i21 * b1 + i22 * b2))
    return out, det


def _legs(c: Constants, q, phi, fn):
    """Joint positions S_i, their derivatives t_i by phi_i, and rod vectors d_i."""
    s, t, d = [], [], []
    for i in range(3):
        sp, cp = fn.sin(phi[i]), fn.cos(phi[i])
        rho = c.rb + c.lr * sp
        s.append((rho * c.ux[i], rho * c.uy[i], q[i] + c.lr * cp))
        t.append((c.lr * cp * c.ux[i], c.lr * cp * c.uy[i], -c.lr * sp))
        d.append((c.lr * sp * c.ux[i], c.lr * sp * c.uy[i], c.lr * cp))
    return s, t, d


def _constraint_rows(s, t):
    """Edges e_k = S_i - S_j and the 3x3 matrix of d(e_k . e_k)/2 by phi."""
    edges, rows = [], []
    for i, j in _PAIRS:
        e = _sub(s[i], s[j])
        row = [0, 0, 0]
        row[i] = _dot(e, t[i])
        row[j] = -_dot(e, t[j])
        edges.append(e)
        rows.append(tuple(row))
    return edges, tuple(rows)


def fk_newton_step(c: Constants, q, phi, fn: ModuleType = math):
    """One Newton-Raphson step of forward kinematics on the rod angles.

    Returns
    -------
    phi_new : tuple
        Updated rod angles.
    residuals : tuple
        ``(|S_i - S_j|^2 - lm^2) / 2`` for the three edges, before the step.
    """
    s, t, _ = _legs(c, q, phi, fn)
    edges, rows = _constraint_rows(s, t)
    f = tuple((_dot(e, e) - c.lm * c.lm) / 2 for e in edges)
    (step,), _ = _solve3(rows, [f])
    return (phi[0] - step[0], phi[1] - step[1], phi[2] - step[2]), f


def fk_failure(q) -> WorkspaceError:
    """The error of forward kinematics that did not converge at slider positions ``q``."""
    return WorkspaceError(
        f"forward kinematics did not converge for q = {[round(float(v), 6) for v in q]} m: "
        "the slider positions are outside the workspace"
    )


def _rod_jacobian(edges, rows):
    """``d phi_i / d q_m`` from ``A dphi = -Bq dq``, ``Bq[k, i] = e_k.z``, ``Bq[k, j] = -e_k.z``."""
    bq = [[0, 0, 0] for _ in range(3)]
    for k, (i, j) in enumerate(_PAIRS):
        bq[k][i] = edges[k][2]
        bq[k][j] = -edges[k][2]
    cols, _ = _solve3(rows, [tuple(-bq[k][m] for k in range(3)) for m in range(3)])
    return [[cols[m][i] for m in range(3)] for i in range(3)], bq


def rod_angle_jacobian(c: Constants, q, phi, fn: ModuleType = math) -> list[list]:
    """``d phi / d q``: rows are the rods, columns the sliders (3 x 3 nested lists)."""
    s, t, _ = _legs(c, q, phi, fn)
    edges, rows = _constraint_rows(s, t)
    return _rod_jacobian(edges, rows)[0]


def _platform_axes(ea, eb, lm, kappa):
    x = tuple(v / lm for v in ea)
    n = _cross(ea, eb)
    z = tuple(v / kappa for v in n)
    y = _cross(z, x)
    return x, y, z


def regressor_scalar(c: Constants, q, phi, dq, ddq, v_eps=1e-3, fn: ModuleType = math, sign=None) -> list:
    """Regressor ``W(q, dq, ddq)`` as 3 rows of 79 scalars (see ``dynamics.PARAMETER_NAMES``).

    Parameters
    ----------
    c : Constants
    q, phi : sequences of 3
        Slider positions and the rod angles from forward kinematics.
    dq, ddq : sequences of 3
        Slider velocities and accelerations.
    v_eps : float
        Regularisation of ``sign(dq)`` in the Coulomb columns.
    fn : module
        Provides ``sin`` and ``cos`` (:mod:`math`, or a tracer's functions).
    sign : callable, optional
        Regularised sign for the Coulomb columns; ``clip(v / v_eps, -1, 1)`` by default.

    Returns
    -------
    list of 3 lists of 79
    """
    if sign is None:
        def sign(v):
            return max(-1.0, min(1.0, v / v_eps))
    s, t, d = _legs(c, q, phi, fn)
    edges, rows = _constraint_rows(s, t)
    ez = (0, 0, 1)
    jphi, bq = _rod_jacobian(edges, rows)
    dphi = [sum(jphi[i][m] * dq[m] for m in range(3)) for i in range(3)]

    def point_velocity(i, dqv, dphiv):
        return (dphiv[i] * t[i][0], dphiv[i] * t[i][1], dqv[i] + dphiv[i] * t[i][2])

    ds = [point_velocity(i, dq, dphi) for i in range(3)]
    # accelerations: A ddphi = -Bq ddq - c, c_k = |de_k|^2 - e_k.(dphi_i^2 d_i - dphi_j^2 d_j)
    rhs = []
    for k, (i, j) in enumerate(_PAIRS):
        de = _sub(ds[i], ds[j])
        ck = _dot(de, de) - _dot(edges[k], _sub(tuple(dphi[i] ** 2 * v for v in d[i]), tuple(dphi[j] ** 2 * v for v in d[j])))
        rhs.append(-(bq[k][0] * ddq[0] + bq[k][1] * ddq[1] + bq[k][2] * ddq[2]) - ck)
    (ddphi,), _ = _solve3(rows, [tuple(rhs)])
    dds = [
        (ddphi[i] * t[i][0] - dphi[i] ** 2 * d[i][0],
         ddphi[i] * t[i][1] - dphi[i] ** 2 * d[i][1],
         ddq[i] + ddphi[i] * t[i][2] - dphi[i] ** 2 * d[i][2])
        for i in range(3)
    ]
    # platform frame and its rates
    lm = c.lm
    kappa = lm * lm * _HALF_SQRT3
    ea, eb = _sub(s[1], s[0]), _sub(s[2], s[0])
    x, y, z = _platform_axes(ea, eb, lm, kappa)

    def axes_rate(dea, deb):
        dx = tuple(v / lm for v in dea)
        dz = tuple((u + w) / kappa for u, w in zip(_cross(dea, eb), _cross(ea, deb)))
        dy = tuple(u + w for u, w in zip(_cross(dz, x), _cross(z, dx)))
        return dx, dy, dz

    def omega(dx, dy, dz):
        a1, a2, a3 = _cross(x, dx), _cross(y, dy), _cross(z, dz)
        return tuple((a1[k] + a2[k] + a3[k]) / 2 for k in range(3))

    dx, dy, dz = axes_rate(_sub(ds[1], ds[0]), _sub(ds[2], ds[0]))
    w_p = omega(dx, dy, dz)
    ddea, ddeb = _sub(dds[1], dds[0]), _sub(dds[2], dds[0])
    dea, deb = _sub(ds[1], ds[0]), _sub(ds[2], ds[0])
    ddx = tuple(v / lm for v in ddea)
    ddz = tuple((u + 2 * v + w) / kappa for u, v, w in zip(_cross(ddea, eb), _cross(dea, deb), _cross(ea, ddeb)))
    ddy = tuple(u + 2 * v + w for u, v, w in zip(_cross(ddz, x), _cross(dz, dx), _cross(z, ddx)))
    al_p = omega(ddx, ddy, ddz)

    # virtual velocities for dq = e_m
    unit = ((1, 0, 0), (0, 1, 0), (0, 0, 1))
    pv_s, pw_p = [], []
    for m in range(3):
        dphim = [jphi[i][m] for i in range(3)]
        dsm = [point_velocity(i, unit[m], dphim) for i in range(3)]
        pv_s.append(dsm)
        pw_p.append(omega(*axes_rate(_sub(dsm[1], dsm[0]), _sub(dsm[2], dsm[0]))))

    g = c.gravity
    w_rows = [[0] * 79 for _ in range(3)]

    def body(col0, rot, w_b, al_b, ahat_b, pv, pw):
        # rot: rows are the body axes in world (R^T); pv, pw: world virtual velocities
        wx, wy, wz = w_b
        ax, ay, az = al_b
        # K = [alpha]x + [w]x[w]x: columns for mx, my, mz of the force
        kmat = (
            (-(wy * wy + wz * wz), -az + wx * wy, ay + wx * wz),
            (az + wx * wy, -(wx * wx + wz * wz), -ax + wy * wz),
            (-ay + wx * wz, ax + wy * wz, -(wx * wx + wy * wy)),
        )
        hx, hy, hz = ahat_b
        # -[ahat]x : columns for mx, my, mz of the moment
        nmat = ((0, hz, -hy), (-hz, 0, hx), (hy, -hx, 0))
        # L(alpha) + [w]x L(w): columns for Ixx, Ixy, Ixz, Iyy, Iyz, Izz
        lmat = (
            (ax, ay - wx * wz, az + wx * wy, -wy * wz, wy * wy - wz * wz, wy * wz),
            (wx * wz, ax + wy * wz, wz * wz - wx * wx, ay, az - wx * wy, -wx * wz),
            (-wx * wy, wx * wx - wy * wy, ax - wy * wz, wx * wy, ay + wx * wz, az),
        )
        for m in range(3):
            pvb = tuple(_dot(rot[k], pv[m]) for k in range(3))
            pwb = tuple(_dot(rot[k], pw[m]) for k in range(3))
            row = w_rows[m]
            row[col0] = _dot(pvb, ahat_b)
            for j in range(3):
                row[col0 + 1 + j] = (pvb[0] * kmat[0][j] + pvb[1] * kmat[1][j] + pvb[2] * kmat[2][j]
                                     + pwb[0] * nmat[0][j] + pwb[1] * nmat[1][j] + pwb[2] * nmat[2][j])
            for j in range(6):
                row[col0 + 4 + j] = pwb[0] * lmat[0][j] + pwb[1] * lmat[1][j] + pwb[2] * lmat[2][j]

    for i, (sb, rb) in enumerate(zip(geo.SLIDER_BODIES, geo.ROD_BODIES)):
        # slider: translation only, world axes; only its mass column is non-zero
        w_rows[i][10 * sb] = ddq[i] + g
        # rod: axes x = d/lr, y = w x x, z = w (w = e_z x u)
        wv = (-c.uy[i], c.ux[i], 0)
        xr = tuple(v / c.lr for v in d[i])
        rot = (xr, _cross(wv, xr), wv)
        ahat = tuple(_dot(rot[k], (0, 0, ddq[i] + g)) for k in range(3))
        pv = [tuple(e * unit[m][i] for e in ez) for m in range(3)]
        pw = [tuple(jphi[i][m] * e for e in wv) for m in range(3)]
        body(10 * rb, rot, (0, 0, dphi[i]), (0, 0, ddphi[i]), ahat, pv, pw)
    rot = (x, y, z)
    a_hat = (dds[0][0], dds[0][1], dds[0][2] + g)
    body(
        10 * geo.PLATFORM_BODY, rot,
        tuple(_dot(rot[k], w_p) for k in range(3)),
        tuple(_dot(rot[k], al_p) for k in range(3)),
        tuple(_dot(rot[k], a_hat) for k in range(3)),
        [pv_s[m][0] for m in range(3)], pw_p,
    )
    for i in range(3):
        w_rows[i][70 + i] = ddq[i]
        w_rows[i][73 + 2 * i] = sign(dq[i])
        w_rows[i][74 + 2 * i] = dq[i]
    return w_rows
