"""Kinematics of the 3-PRS: inverse and forward position, velocity and acceleration.

All functions take a :class:`~workbench.robot.prototype.Geometry` and broadcast
over a leading batch dimension: ``q`` of shape ``(3,)`` or ``(N, 3)``. Results
always carry the batch dimension ``N`` (1 for a single pose). The frame
conventions are those of :mod:`workbench.robot.geometry`.

The constraint equations per leg ``i`` are

* ``w_i . S_i = 0``: the spherical joint stays in the plane of its leg, and
* ``|S_i - B_i|^2 = lr^2``: the rod keeps its length,

six equations that fix the platform's six pose coordinates given the three
slider positions ``q``.

This module is the batched numpy *reference implementation*: it is not
generated from the one definition of the laws (:mod:`workbench.robot.closed_form`
traced by :mod:`workbench.robot.codegen`), and the generated single-sample code
and C kernels are tested against it (``tests/test_robot_codegen.py``,
``tests/test_robot_native.py``). Its forward kinematics shares the definition's
constants: :data:`~workbench.robot.codegen.FK_TOLERANCE`,
:data:`~workbench.robot.codegen.FK_MAX_ITERATIONS` and the level pose's rod
angle :func:`~workbench.robot.codegen.home_rod_angle`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from workbench.errors import WorkspaceError
from workbench.robot import geometry as geo
from workbench.robot.codegen import FK_MAX_ITERATIONS, FK_TOLERANCE, home_rod_angle
from workbench.robot.prototype import Geometry

__all__ = [
    "Configuration",
    "BodyMotion",
    "inverse_kinematics",
    "forward_kinematics",
    "assembles",
    "home_configuration",
    "body_motion",
    "constraint_matrix",
    "singularity_measure",
    "check_strokes",
]

_EZ = np.array([0.0, 0.0, 1.0])
_U = geo.radial_axes()
_W = geo.tangential_axes()
_PAIRS = ((0, 1), (1, 2), (2, 0))


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product over the last axis, broadcasting (cheaper than np.cross for these small batches)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


@dataclass(frozen=True)
class Configuration:
    """Position of every body for a batch of ``N`` poses.

    Attributes
    ----------
    q : ndarray, shape (N, 3)
        Slider positions along the rails (m).
    phi : ndarray, shape (N, 3)
        Revolute angles of the rods from the vertical (rad).
    joints : ndarray, shape (N, 3, 3)
        World positions of the spherical joints ``S_i`` (leg, xyz).
    centroid : ndarray, shape (N, 3)
        World position of the joint triangle's centroid: the platform's x, y, z.
    rotation : ndarray, shape (N, 3, 3)
        Platform orientation (columns are the platform frame's axes in world).
    rpy : ndarray, shape (N, 3)
        Roll, pitch, yaw of the platform (rad).
    iterations : int
        Newton iterations used (0 for closed-form results).
    """

    q: np.ndarray
    phi: np.ndarray
    joints: np.ndarray
    centroid: np.ndarray
    rotation: np.ndarray
    rpy: np.ndarray
    iterations: int = 0

    @property
    def pose(self) -> np.ndarray:
        """Platform pose ``(x, y, z, roll, pitch, yaw)``, shape (N, 6)."""
        return np.concatenate([self.centroid, self.rpy], axis=1)

    @property
    def rails(self) -> np.ndarray:
        """World positions of the revolute joints ``B_i``, shape (N, 3, 3)."""
        return self._rails

    def __post_init__(self):
        object.__setattr__(self, "_rails", None)

    def body_frames(self, geometry: Geometry) -> tuple[np.ndarray, np.ndarray]:
        """Origins and orientations of the 7 bodies.

        Returns
        -------
        origins : ndarray, shape (N, 7, 3)
        rotations : ndarray, shape (N, 7, 3, 3)
            Columns are the body axes in world coordinates.
        """
        n = self.q.shape[0]
        b = geometry.rb * _U[None] + self.q[:, :, None] * _EZ
        origins = np.empty((n, 7, 3))
        rotations = np.empty((n, 7, 3, 3))
        d = (self.joints - b) / geometry.lr
        for leg, (s, r) in enumerate(zip(geo.SLIDER_BODIES, geo.ROD_BODIES)):
            origins[:, s] = b[:, leg]
            origins[:, r] = b[:, leg]
            rotations[:, s] = np.eye(3)
            rotations[:, r, :, 0] = d[:, leg]
            rotations[:, r, :, 1] = _cross(_W[leg], d[:, leg])
            rotations[:, r, :, 2] = _W[leg]
        origins[:, geo.PLATFORM_BODY] = self.joints[:, 0]
        rotations[:, geo.PLATFORM_BODY] = self.rotation
        return origins, rotations


def _batch(x, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.ndim == 1:
        a = a[None]
    if a.ndim != 2 or a.shape[1] != 3:
        raise ValueError(f"{name} must have shape (3,) or (N, 3), got {np.shape(x)}")
    return a


def check_strokes(geometry: Geometry, q: np.ndarray, tol: float = 1e-9) -> None:
    """Raise :class:`WorkspaceError` when a slider position lies past its stroke."""
    q = _batch(q, "q")
    lo, hi = geometry.stroke
    bad = (q < lo - tol) | (q > hi + tol) | ~np.isfinite(q)
    if bad.any():
        n, leg = np.argwhere(bad)[0]
        raise WorkspaceError(
            f"slider position q{leg + 1} = {q[n, leg]:.6g} m (sample {n}) is outside the stroke "
            f"[{lo:g}, {hi:g}] m"
        )


def _platform_from_joints(s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Platform rotation and centroid from the three joint positions (N, 3, 3)."""
    ex = s[:, 1] - s[:, 0]
    ex /= np.linalg.norm(ex, axis=1, keepdims=True)
    ez = _cross(s[:, 1] - s[:, 0], s[:, 2] - s[:, 0])
    ez /= np.linalg.norm(ez, axis=1, keepdims=True)
    ey = _cross(ez, ex)
    rot = np.stack([ex, ey, ez], axis=2)
    return rot, s.mean(axis=1)


def _joints_from_phi(geometry: Geometry, q: np.ndarray, phi: np.ndarray) -> np.ndarray:
    radial = geometry.rb + geometry.lr * np.sin(phi)
    return radial[:, :, None] * _U[None] + (q + geometry.lr * np.cos(phi))[:, :, None] * _EZ


def home_configuration(geometry: Geometry) -> Configuration:
    """The level pose with every slider at ``geometry.home``."""
    return forward_kinematics(geometry, np.full(3, geometry.home))


def forward_kinematics(
    geometry: Geometry,
    q,
    guess: Configuration | np.ndarray | None = None,
    tol: float = FK_TOLERANCE,
    max_iter: int = FK_MAX_ITERATIONS,
    check_stroke: bool = True,
) -> Configuration:
    """Pose of every body from the slider positions, by Newton-Raphson.

    The unknowns are the three rod angles ``phi``; the equations are the three
    edge lengths of the platform's joint triangle, ``|S_i - S_j| = lm``.

    Parameters
    ----------
    geometry : Geometry
    q : array_like, shape (3,) or (N, 3)
        Slider positions (m).
    guess : Configuration or array_like, optional
        Previous solution (or rod angles, shape (N, 3)) to start from; the level
        pose's rod angle by default. From the previous control step Newton
        converges in two or three iterations.
    tol : float
        Convergence threshold on the edge-length residual, relative to ``lm**2``.
    max_iter : int
        Iterations before giving up.
    check_stroke : bool
        Refuse slider positions outside the stroke.

    Returns
    -------
    Configuration

    Raises
    ------
    WorkspaceError
        When a slider is past its stroke, or Newton does not converge to an
        assembled pose (the slider positions are outside the workspace).
    """
    q = _batch(q, "q")
    if check_stroke:
        check_strokes(geometry, q)
    n = q.shape[0]
    if guess is None:
        phi = np.full((n, 3), home_rod_angle(geometry))
    else:
        g = guess.phi if isinstance(guess, Configuration) else np.asarray(guess, dtype=float)
        phi = np.array(np.broadcast_to(g, (n, 3)), dtype=float)
    lr, lm2 = geometry.lr, geometry.lm**2
    iterations = 0
    for iterations in range(1, max_iter + 1):
        s = _joints_from_phi(geometry, q, phi)
        t = lr * (np.cos(phi)[:, :, None] * _U[None] - np.sin(phi)[:, :, None] * _EZ)
        f = np.empty((n, 3))
        jac = np.zeros((n, 3, 3))
        for k, (i, j) in enumerate(_PAIRS):
            e = s[:, i] - s[:, j]
            f[:, k] = np.einsum("nk,nk->n", e, e) - lm2
            jac[:, k, i] = 2.0 * np.einsum("nk,nk->n", e, t[:, i])
            jac[:, k, j] = -2.0 * np.einsum("nk,nk->n", e, t[:, j])
        if np.all(np.abs(f) < tol * lm2):
            break
        try:
            step = np.linalg.solve(jac, -f[:, :, None])[:, :, 0]
        except np.linalg.LinAlgError:
            raise WorkspaceError(
                f"forward kinematics: singular pose at q = {q[0].round(6).tolist()} m"
            ) from None
        phi = phi + step
        if not np.all(np.isfinite(phi)):
            break
    else:
        iterations = max_iter + 1
    ok = np.all(np.abs(f) < tol * lm2, axis=1) & np.all(np.abs(phi) < np.pi / 2, axis=1) if iterations <= max_iter else np.zeros(n, bool)
    s = _joints_from_phi(geometry, q, phi)
    rot, centroid = _platform_from_joints(s)
    ok &= rot[:, 2, 2] > 0.0
    if not ok.all():
        bad = int(np.argmin(ok))
        raise WorkspaceError(
            f"forward kinematics did not converge for q = {q[bad].round(6).tolist()} m "
            f"(sample {bad}): the slider positions are outside the workspace"
        )
    roll, pitch, yaw = geo.rpy_from_matrix(rot)
    return Configuration(q, phi, s, centroid, rot, np.stack([roll, pitch, yaw], axis=1), iterations)


def assembles(geometry: Geometry, q, tol: float = 1e-13, max_iter: int = 25) -> np.ndarray:
    """Which rows of ``q`` :func:`forward_kinematics` assembles when given alone, from the level pose.

    One batched Newton iteration in which each row stops where it would
    stop alone (converged, diverged to a non-finite angle, or out of
    iterations), so a bad row neither stops nor fails the others, and the
    verdict per row is that of ``forward_kinematics(geometry, q[i])`` (which
    raises for a row that is ``False`` here). Rows past the stroke are ``False``.

    Raises
    ------
    numpy.linalg.LinAlgError
        When a Newton matrix is exactly singular (the caller decides row by row).
    """
    q = _batch(q, "q")
    lo, hi = geometry.stroke
    n = q.shape[0]
    ok = np.all((q >= lo - 1e-9) & (q <= hi + 1e-9) & np.isfinite(q), axis=1)
    phi = np.full((n, 3), np.arcsin((geometry.rm - geometry.rb) / geometry.lr))
    lr, lm2 = geometry.lr, geometry.lm**2
    active = ok.copy()
    converged = np.zeros(n, bool)
    for _ in range(max_iter):
        idx = np.flatnonzero(active)
        if not idx.size:
            break
        qa, pa = q[idx], phi[idx]
        s = _joints_from_phi(geometry, qa, pa)
        t = lr * (np.cos(pa)[:, :, None] * _U[None] - np.sin(pa)[:, :, None] * _EZ)
        f = np.empty((idx.size, 3))
        jac = np.zeros((idx.size, 3, 3))
        for k, (i, j) in enumerate(_PAIRS):
            e = s[:, i] - s[:, j]
            f[:, k] = np.einsum("nk,nk->n", e, e) - lm2
            jac[:, k, i] = 2.0 * np.einsum("nk,nk->n", e, t[:, i])
            jac[:, k, j] = -2.0 * np.einsum("nk,nk->n", e, t[:, j])
        done = np.all(np.abs(f) < tol * lm2, axis=1)
        converged[idx[done]] = True
        active[idx[done]] = False
        go = ~done
        if not go.any():
            break
        step = np.linalg.solve(jac[go], -f[go][:, :, None])[:, :, 0]
        moved = pa[go] + step
        phi[idx[go]] = moved
        active[idx[go][~np.all(np.isfinite(moved), axis=1)]] = False  # diverged: stops, fails
    ok &= converged & np.all(np.abs(phi) < np.pi / 2, axis=1)
    if ok.any():
        rot, _ = _platform_from_joints(_joints_from_phi(geometry, q[ok], phi[ok]))
        ok[np.flatnonzero(ok)] = rot[:, 2, 2] > 0.0
    return ok


def inverse_kinematics(
    geometry: Geometry, z, roll, pitch, tol: float = 1e-14, max_iter: int = 25, check_stroke: bool = True
) -> Configuration:
    """Slider positions and the pose of every body from the platform's z, roll, pitch.

    The parasitic coordinates (x, y, yaw) follow from the three in-plane
    constraints ``w_i . S_i = 0``, solved by Newton-Raphson (they are small, so
    it converges from zero in a few iterations); the slider positions then
    follow in closed form from the rod lengths.

    Parameters
    ----------
    geometry : Geometry
    z, roll, pitch : array_like
        Height of the joint triangle's centroid (m) and platform tilt (rad);
        scalars or arrays of one shape ``(N,)``.

    Returns
    -------
    Configuration

    Raises
    ------
    WorkspaceError
        When the pose cannot be reached: a rod would have to be longer than
        ``lr``, or a slider would leave its stroke.
    """
    z, roll, pitch = (np.atleast_1d(np.asarray(a, dtype=float)) for a in (z, roll, pitch))
    z, roll, pitch = np.broadcast_arrays(z, roll, pitch)
    n = z.shape[0]
    r_c = geometry.rm * _U  # joints relative to the centroid at the level pose
    x = np.zeros(n)
    y = np.zeros(n)
    yaw = np.zeros(n)
    for _ in range(max_iter):
        rot = geo.rpy_matrix(roll, pitch, yaw)
        rr = np.einsum("nij,lj->nli", rot, r_c)  # (n, leg, 3)
        s = np.stack([x, y, z], axis=1)[:, None] + rr
        f = np.einsum("li,nli->nl", _W, s)
        if np.all(np.abs(f) < tol):
            break
        jac = np.empty((n, 3, 3))
        jac[:, :, 0] = _W[:, 0]
        jac[:, :, 1] = _W[:, 1]
        jac[:, :, 2] = np.einsum("li,nli->nl", _W, _cross(_EZ, rr))
        step = np.linalg.solve(jac, -f[:, :, None])[:, :, 0]
        x, y, yaw = x + step[:, 0], y + step[:, 1], yaw + step[:, 2]
    else:
        raise WorkspaceError("inverse kinematics: parasitic motion did not converge")
    radial = np.einsum("li,nli->nl", _U, s) - geometry.rb
    if np.any(np.abs(radial) >= geometry.lr) or not np.all(np.isfinite(radial)):
        bad = int(np.argmax(np.abs(radial).max(axis=1)))
        raise WorkspaceError(
            f"pose z = {z[bad]:.6g} m, roll = {roll[bad]:.6g} rad, pitch = {pitch[bad]:.6g} rad "
            "is out of reach of the rods"
        )
    height = np.sqrt(geometry.lr**2 - radial**2)
    q = s[:, :, 2] - height
    if check_stroke:
        check_strokes(geometry, q)
    phi = np.arctan2(radial, height)
    centroid = np.stack([x, y, z], axis=1)
    return Configuration(q, phi, s, centroid, rot, np.stack([roll, pitch, yaw], axis=1), 0)


def constraint_matrix(geometry: Geometry, config: Configuration) -> tuple[np.ndarray, np.ndarray]:
    """Velocity constraint ``A t = B dq`` on the platform twist ``t = (v, w)``.

    ``v`` is the velocity of the platform frame's origin (joint 1), ``w`` the
    angular velocity, both in world coordinates.

    Returns
    -------
    A : ndarray, shape (N, 6, 6)
        Rows 0-2: leg i stays in its plane; rows 3-5: rod i keeps its length.
    B : ndarray, shape (N, 6, 3)
    """
    n = config.q.shape[0]
    s = config.joints
    r = s - s[:, :1]
    b = geometry.rb * _U[None] + config.q[:, :, None] * _EZ
    d = s - b
    a = np.empty((n, 6, 6))
    a[:, :3, :3] = _W[None]
    a[:, :3, 3:] = _cross(r, _W[None])
    a[:, 3:, :3] = d
    a[:, 3:, 3:] = _cross(r, d)
    bmat = np.zeros((n, 6, 3))
    idx = np.arange(3)
    bmat[:, 3 + idx, idx] = d[:, :, 2]
    return a, bmat


def singularity_measure(geometry: Geometry, config: Configuration) -> np.ndarray:
    """Condition number of the constraint matrix ``A`` per pose, shape (N,).

    It grows without bound at a parallel singularity, where the legs no longer
    hold the platform; about 3 at the level pose of the paper's geometry.
    """
    a, _ = constraint_matrix(geometry, config)
    return np.linalg.cond(a)


@dataclass(frozen=True)
class BodyMotion:
    """Velocities, accelerations and Jacobians of the 7 bodies (world frame).

    Body index ``b`` follows the paper's numbering minus one (see
    :data:`workbench.robot.geometry.BODY_NAMES`). Velocities refer to each body
    frame's origin.

    Attributes
    ----------
    origins, rotations : ndarray, shapes (N, 7, 3) and (N, 7, 3, 3)
        Body frames (columns of ``rotations`` are the body axes).
    jac_v, jac_w : ndarray, shape (N, 7, 3, 3)
        ``v_b = jac_v[b] @ dq`` and ``w_b = jac_w[b] @ dq``.
    v, w, a, alpha : ndarray, shape (N, 7, 3)
        Linear velocity, angular velocity, linear and angular acceleration.
    dphi, ddphi : ndarray, shape (N, 3)
        Rates of the revolute angles (rod relative to slider).
    jac_phi : ndarray, shape (N, 3, 3)
        ``dphi = jac_phi @ dq``.
    """

    origins: np.ndarray
    rotations: np.ndarray
    jac_v: np.ndarray
    jac_w: np.ndarray
    v: np.ndarray
    w: np.ndarray
    a: np.ndarray
    alpha: np.ndarray
    dphi: np.ndarray
    ddphi: np.ndarray
    jac_phi: np.ndarray


def body_motion(geometry: Geometry, config: Configuration, dq, ddq) -> BodyMotion:
    """Twists, accelerations and Jacobians of every body from ``(q, dq, ddq)``.

    Parameters
    ----------
    geometry : Geometry
    config : Configuration
        Positions, from :func:`forward_kinematics` or :func:`inverse_kinematics`.
    dq, ddq : array_like, shape (3,) or (N, 3)
        Slider velocities and accelerations.

    Returns
    -------
    BodyMotion
    """
    n = config.q.shape[0]
    dq = np.broadcast_to(_batch(dq, "dq"), (n, 3))
    ddq = np.broadcast_to(_batch(ddq, "ddq"), (n, 3))
    a_mat, b_mat = constraint_matrix(geometry, config)
    s = config.joints
    r = s - s[:, :1]
    d = a_mat[:, 3:, :3]
    # platform Jacobian, then twist
    jp = np.linalg.solve(a_mat, b_mat)  # (n, 6, 3)
    t = np.einsum("nij,nj->ni", jp, dq)
    v_p, w_p = t[:, :3], t[:, 3:]
    # acceleration bias from the velocity-squared terms
    wwr = _cross(w_p[:, None], _cross(w_p[:, None], r))  # (n, leg, 3)
    ds = v_p[:, None] + _cross(w_p[:, None], r)
    dd = ds - dq[:, :, None] * _EZ
    c = np.empty((n, 6))
    c[:, :3] = np.einsum("li,nli->nl", _W, wwr)
    c[:, 3:] = np.einsum("nli,nli->nl", d, wwr) + np.einsum("nli,nli->nl", dd, dd)
    acc = np.einsum("nij,nj->ni", jp, ddq) - np.linalg.solve(a_mat, c[:, :, None])[:, :, 0]
    a_p, al_p = acc[:, :3], acc[:, 3:]
    # rods: phi rate from the spherical joint's velocity relative to the slider
    wxd = _cross(_W[None], d)  # (n, leg, 3)
    lr2 = geometry.lr**2
    jv_p, jw_p = jp[:, :3], jp[:, 3:]
    # velocity Jacobian of each joint S_i: jv_p - [r_i]x jw_p
    js = jv_p[:, None] - np.swapaxes(_cross(r[:, :, None, :], np.swapaxes(jw_p, 1, 2)[:, None]), 2, 3)  # (n, leg, 3, 3)
    eye = np.eye(3)
    jdd = js - _EZ[None, None, :, None] * eye[None, :, None, :]  # d(d_i)/d(dq)
    jphi = np.einsum("nli,nlij->nlj", wxd, jdd) / lr2
    dphi = np.einsum("nlj,nj->nl", jphi, dq)
    dds = a_p[:, None] + _cross(al_p[:, None], r) + wwr
    ddd = dds - ddq[:, :, None] * _EZ
    ddphi = np.einsum("nli,nli->nl", wxd, ddd) / lr2

    origins, rotations = config.body_frames(geometry)
    jac_v = np.zeros((n, 7, 3, 3))
    jac_w = np.zeros((n, 7, 3, 3))
    v = np.zeros((n, 7, 3))
    w = np.zeros((n, 7, 3))
    a = np.zeros((n, 7, 3))
    alpha = np.zeros((n, 7, 3))
    for leg, (sb, rb) in enumerate(zip(geo.SLIDER_BODIES, geo.ROD_BODIES)):
        for body in (sb, rb):
            jac_v[:, body, 2, leg] = 1.0
            v[:, body, 2] = dq[:, leg]
            a[:, body, 2] = ddq[:, leg]
        jac_w[:, rb] = _W[leg][None, :, None] * jphi[:, leg][:, None, :]
        w[:, rb] = dphi[:, leg, None] * _W[leg]
        alpha[:, rb] = ddphi[:, leg, None] * _W[leg]
    pb = geo.PLATFORM_BODY
    jac_v[:, pb] = jv_p
    jac_w[:, pb] = jw_p
    v[:, pb], w[:, pb], a[:, pb], alpha[:, pb] = v_p, w_p, a_p, al_p
    return BodyMotion(origins, rotations, jac_v, jac_w, v, w, a, alpha, dphi, ddphi, jphi)
