"""Weighted least squares of the identification model ``W beta = tau``, with covariance and relative standard deviations.

Two passes: ordinary least squares gives each joint's residual variance
``sigma_j^2 = |r_j|^2 / (n_j - p / 3)``; the rows of joint ``j`` are then
weighted by ``1 / sigma_j`` and the weighted problem solved again. The
covariance is ``s^2 (A^T A)^-1`` with ``A`` the weighted regressor and ``s^2``
the weighted residual variance (about 1 after the second pass). Columns are
scaled to unit norm for the solve, which leaves the estimate unchanged and
keeps the normal matrix well conditioned.

Low-pass filtering before decimation leaves the residuals correlated over a
few samples, which the textbook covariance ignores (it then understates the
spread: with the 15 Hz filter and 100 Hz samples of :mod:`workbench.experiments.measurement`, by
a factor of about 1.7 in standard deviation). With
``WLSOptions.correlated_residuals`` the covariance is multiplied by the
variance inflation factor of the weighted residuals,
``1 + 2 sum_k rho_k``, their autocorrelation summed over the lags up to the
first one where it is no longer positive (at most ``max_lag``): the long-run
variance of a mean, which is what a slowly varying regressor averages.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from workbench.errors import IdentificationError

__all__ = ["WLSOptions", "WLSResult", "weighted_least_squares"]


@dataclass(frozen=True)
class WLSOptions:
    """Options of :func:`weighted_least_squares`.

    Attributes
    ----------
    passes : int
        1 for ordinary least squares, 2 for the weighted second pass.
    rank_tolerance : float
        Smallest singular value of the column-normalised regressor, relative
        to the largest, below which the regressor counts as rank-deficient.
    sigma_floor : float
        Lower bound of a joint's residual standard deviation (N), so that
        noise-free data give finite weights.
    correlated_residuals : bool
        Inflate the covariance by the residuals' autocorrelation (see the
        module docstring).
    max_lag : int
        Largest lag of that sum.
    """

    passes: int = 2
    rank_tolerance: float = 1e-9
    sigma_floor: float = 1e-9
    correlated_residuals: bool = True
    max_lag: int = 50


@dataclass(frozen=True)
class WLSResult:
    """An estimate and its statistics.

    Attributes
    ----------
    values, std : ndarray, shape (p,)
    rel_std : ndarray, shape (p,)
        ``100 * std / |value|`` (%).
    covariance : ndarray, shape (p, p)
    joint_sigma : ndarray, shape (n_joints,)
        Residual standard deviation per joint (N) from the pass before the last.
    residual_rms : ndarray, shape (n_joints,)
        RMS residual per joint of the final estimate (N).
    condition : float
        Condition number of the column-normalised regressor.
    n_rows : int
    inflation : float
        Variance inflation factor applied to the covariance (1: none).
    """

    values: np.ndarray
    std: np.ndarray
    rel_std: np.ndarray
    covariance: np.ndarray
    joint_sigma: np.ndarray
    residual_rms: np.ndarray
    condition: float
    n_rows: int
    inflation: float = 1.0


def weighted_least_squares(
    w: np.ndarray, tau: np.ndarray, options: WLSOptions = WLSOptions(), names=None, mask: np.ndarray | None = None
) -> WLSResult:
    """Solve ``W beta = tau`` by (weighted) least squares.

    Parameters
    ----------
    w : ndarray, shape (N, n_joints, p)
        Regressor per sample and joint.
    tau : ndarray, shape (N, n_joints)
        Measured forces.
    options : WLSOptions
    names : sequence of str, optional
        Parameter names, for error messages.
    mask : ndarray of bool, shape (N, n_joints), optional
        Equations to use (default: all).

    Raises
    ------
    IdentificationError
        Too few samples for the parameter count, non-finite data, or a
        rank-deficient regressor (naming the worst-determined parameter).
    """
    w = np.asarray(w, dtype=float)
    tau = np.asarray(tau, dtype=float)
    if w.ndim != 3 or tau.shape != w.shape[:2]:
        raise IdentificationError(f"least squares: regressor of shape {w.shape} does not match forces of shape {tau.shape}")
    n, nj, p = w.shape
    mask = np.ones((n, nj), bool) if mask is None else np.asarray(mask, bool)
    if mask.shape != (n, nj):
        raise IdentificationError(f"least squares: mask of shape {mask.shape}, expected {(n, nj)}")
    joint = np.broadcast_to(np.arange(nj), (n, nj))[mask]
    a_all = w[mask]
    y_all = tau[mask]
    m = a_all.shape[0]
    if m < 2 * p:
        raise IdentificationError(
            f"least squares: {m} equations ({n} samples) for {p} parameters; need at least {2 * p} equations"
        )
    if not (np.all(np.isfinite(a_all)) and np.all(np.isfinite(y_all))):
        raise IdentificationError("least squares: the regressor or the forces contain non-finite values")
    norms = np.linalg.norm(a_all, axis=0)
    if np.any(norms == 0):
        j = int(np.argmin(norms))
        name = names[j] if names is not None else f"#{j}"
        raise IdentificationError(f"least squares: rank-deficient regressor: parameter {name} has a zero column (not excited)")
    counts = np.bincount(joint, minlength=nj).astype(float)
    sigma = np.ones(nj)
    last_sigma = sigma
    values = np.zeros(p)
    s: np.ndarray = np.ones(1)
    for _ in range(max(1, options.passes)):
        a = a_all / sigma[joint][:, None] / norms
        y = y_all / sigma[joint]
        # SVD of the triangular factor of [a | y] (p x p) instead of a itself (m x p, m ~ 10^4): the same
        # singular values and right vectors, Q^T y from the last column, about 5 times cheaper
        r_aug = np.asarray(np.linalg.qr(np.column_stack([a, y]), mode="r"))
        u, s, vt = np.linalg.svd(r_aug[:p, :p])
        qty = r_aug[:p, p]
        if s[-1] <= options.rank_tolerance * s[0]:
            j = int(np.argmax(np.abs(vt[-1])))
            name = names[j] if names is not None else f"#{j}"
            raise IdentificationError(
                f"least squares: rank-deficient regressor (condition {s[0] / max(s[-1], 1e-300):.3g}); "
                f"parameter {name} is not identifiable from these data"
            )
        values = (vt.T @ ((u.T @ qty) / s)) / norms
        res = y_all - a_all @ values
        dof = np.maximum(counts - p / nj, 1.0)
        last_sigma = sigma
        sigma = np.maximum(np.sqrt(np.bincount(joint, res**2, minlength=nj) / dof), options.sigma_floor)
    weights = last_sigma if options.passes > 1 else np.ones(nj)
    res_w = (y_all - a_all @ values) / weights[joint]
    s2 = float(np.sum(res_w**2) / max(m - p, 1))
    inflation = _inflation(res_w, joint, nj, options.max_lag) if options.correlated_residuals else 1.0
    s2 *= inflation
    cov_n = (vt.T / s**2) @ vt
    cov = s2 * cov_n / np.outer(norms, norms)
    std = np.sqrt(np.diag(cov))
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = np.where(values != 0, 100.0 * std / np.abs(values), np.inf)
    res = y_all - a_all @ values
    rms = np.sqrt(np.bincount(joint, res**2, minlength=nj) / np.maximum(counts, 1))
    return WLSResult(
        values=values,
        std=std,
        rel_std=rel,
        covariance=cov,
        joint_sigma=sigma,
        residual_rms=rms,
        condition=float(s[0] / s[-1]),
        n_rows=m,
        inflation=inflation,
    )


def _inflation(res: np.ndarray, joint: np.ndarray, n_joints: int, max_lag: int) -> float:
    """``1 + 2 sum_k rho_k`` of the residuals, each joint's sequence in sample order, lags summed while positive."""
    num = np.zeros(max_lag + 1)
    for j in range(n_joints):
        r = res[joint == j]
        r = r - r.mean()
        n = r.size
        for k in range(min(max_lag, n - 1) + 1):
            num[k] += float(r[: n - k] @ r[k:])
    if not num[0] > 0:
        return 1.0
    rho = num / num[0]
    total = 0.0
    for k in range(1, max_lag + 1):
        if rho[k] <= 0:
            break
        total += rho[k]
    return 1.0 + 2.0 * total
