"""Reduction to the relevant parameters (Fig. 1): remove the worst-determined parameter until the set is physically feasible.

The loop (:func:`reduce_parameters`) identifies the current set by weighted
least squares, sorts it by relative standard deviation, asks a feasibility
callback, and while the set is infeasible removes the parameter with the
largest relative standard deviation and identifies again. With
``full_path`` it goes on removing (without checking) down to one parameter,
which gives the Fig. 8 curve of prediction error against model size.

Two feasibility checks for the 3-PRS:

* :func:`sign_check`, the paper's: a base parameter whose combination is a
  non-negative sum of quantities that are positive for every physical body
  (masses, diagonal inertias about a body frame's origin, actuator inertias)
  must be positive; one made only of friction coefficients and actuator
  inertias must be non-negative. A combination with a negative coefficient
  or a first moment or product of inertia has no sign of its own and is not
  checked (the semidefinite check covers it).
* :func:`sdp_check`, feasibility in the paper's sense (Fig. 1): the
  reduced vector, with its removed base parameters at exactly zero (as the
  controller uses it), must be the image of a physically consistent set of
  standard parameters: each body's 4x4 pseudo-inertia matrix
  ``[[tr(I)/2 E - I, h], [h^T, m]]`` positive semidefinite, masses at least
  ``min_mass``, ``J, Fc, Fv >= 0``, the kept values moved by at most
  ``n_std`` standard deviations. A small semidefinite programme solved by
  cvxpy with the open solver Clarabel; the nearest consistent point is
  returned and becomes the reduced model's values, so that its rigid-body
  mass matrix ``M - diag(J)`` is positive definite at every pose.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from workbench.errors import IdentificationError
from workbench.identification.wls import WLSOptions, WLSResult, weighted_least_squares

__all__ = [
    "FeasibilityCheck",
    "ReductionOptions",
    "ReductionStep",
    "ReductionResult",
    "sign_kind",
    "sign_check",
    "SDPOptions",
    "FeasiblePoint",
    "pseudo_inertia",
    "sdp_check",
    "reduce_parameters",
]


@dataclass(frozen=True)
class FeasibilityCheck:
    """The outcome of one feasibility check: ``name``, ``feasible``, the ``violations`` (text) or solver ``status``,
    and for the semidefinite check the consistent ``point`` found."""

    name: str
    feasible: bool
    violations: tuple[str, ...] = ()
    status: str = ""
    point: "FeasiblePoint | None" = None
    decides: bool = True


@dataclass(frozen=True)
class ReductionOptions:
    """Options of the reduction loop.

    Attributes
    ----------
    full_path : bool
        Go on removing after the first feasible set, down to ``min_parameters``
        (for the Fig. 8 curve); the reduced model stays the first feasible set.
    min_parameters : int
    allow_infeasible : bool
        When no set down to ``min_parameters`` is feasible, return the path
        with ``feasible_found = False`` (``reduced_index`` 0) for the caller
        to choose a fallback, instead of raising.
    """

    full_path: bool = True
    min_parameters: int = 1
    allow_infeasible: bool = False


@dataclass(frozen=True)
class ReductionStep:
    """One identification of the loop.

    Attributes
    ----------
    kept : tuple of int
        Indices (into the candidate parameters) of the identified set.
    result : WLSResult
    checks : tuple of FeasibilityCheck
        Empty for steps after the reduced set (not checked).
    removed : int or None
        The parameter removed after this step (largest relative std dev).
    """

    kept: tuple[int, ...]
    result: WLSResult
    checks: tuple[FeasibilityCheck, ...] = ()
    removed: int | None = None

    @property
    def feasible(self) -> bool:
        """Every deciding check passed (False when not checked); reported-only checks do not count."""
        deciding = [c for c in self.checks if c.decides]
        return bool(deciding) and all(c.feasible for c in deciding)


@dataclass(frozen=True)
class ReductionResult:
    """The loop's steps and which one is the reduced model.

    Attributes
    ----------
    steps : tuple of ReductionStep
    reduced_index : int
        The step that is Model 2.
    names : tuple of str
    feasible_found : bool
        Whether the loop found a set that passes every check. When it did
        not (``False``), ``reduced_index`` is the fallback the caller chose
        and :attr:`fallback` says how.
    fallback : str
        Empty, or how Model 2 was chosen when no set was feasible.
    """

    steps: tuple[ReductionStep, ...]
    reduced_index: int
    names: tuple[str, ...] = field(default=())
    feasible_found: bool = True
    fallback: str = ""

    @property
    def complete(self) -> ReductionStep:
        """The first step: every candidate parameter (Model 1)."""
        return self.steps[0]

    @property
    def reduced(self) -> ReductionStep:
        """The first feasible step (Model 2)."""
        return self.steps[self.reduced_index]


_POSITIVE = {"m", "Ixx", "Iyy", "Izz"}
_NONNEG = {"J", "Fc", "Fv"}


def _split(name: str) -> tuple[str, str]:
    i = len(name)
    while i > 0 and name[i - 1].isdigit():
        i -= 1
    return name[:i], name[i:]


def sign_kind(combination: dict) -> str:
    """``"positive"``, ``"nonnegative"`` or ``"free"``: the sign a physical robot gives this combination."""
    kinds = {_split(k)[0] for k in combination}
    if not all(c > 0 for c in combination.values()):
        return "free"
    if kinds <= _NONNEG:
        return "nonnegative"
    if kinds <= _POSITIVE | _NONNEG:
        return "positive"
    return "free"


def sign_check(values: np.ndarray, combinations: Sequence[dict], keys: Sequence[str], decides: bool = True) -> FeasibilityCheck:
    """The paper's check: positive masses and inertias, non-negative friction and actuator inertia.

    ``decides=False`` marks it as reported beside a stricter check rather than deciding feasibility.
    """
    bad = []
    for v, comb, key in zip(values, combinations, keys):
        kind = sign_kind(comb)
        if (kind == "positive" and not v > 0) or (kind == "nonnegative" and v < 0):
            bad.append(f"{key} = {v:.4g} should be {kind}")
    return FeasibilityCheck("sign", not bad, tuple(bad), decides=decides)


@dataclass(frozen=True)
class SDPOptions:
    """Options of :func:`sdp_check`, each fixed on physical or statistical grounds before any data were seen.

    Attributes
    ----------
    n_std : float
        The kept parameters may move by at most ``n_std`` of their standard
        deviations to reach a physically consistent point: 3, the two-sided
        99.7 % band of a Gaussian estimate.
    min_mass : float
        Smallest mass of any body (kg): 0.1 kg. A link that carries a
        bearing or a ball joint weighs more; the bound keeps "positive mass"
        well above the solver's tolerance without using Table III.
    removed : str
        ``"zero"`` (the paper's reading, Fig. 1): the removed base parameters
        are exactly zero, as the reduced model sets them when a controller
        uses it. ``"free"``: they may take any value (the earlier, loose
        reading; kept only to show what it wrongly accepts).
    tolerance : float
        Relative tolerance of the verification of the solver's point (PSD
        eigenvalues, bounds, the zero rows), relative to the size of the values.
    solver : str
        cvxpy solver name (an open one: ``CLARABEL``, else ``SCS``).
    """

    n_std: float = 3.0
    min_mass: float = 0.1
    removed: str = "zero"
    tolerance: float = 1e-6
    solver: str = "CLARABEL"


@dataclass(frozen=True)
class FeasiblePoint:
    """A physically consistent parameter set found by :func:`sdp_check`.

    Attributes
    ----------
    phi : ndarray, shape (79,)
        Standard parameters: every body's pseudo-inertia PSD, masses at least
        the stated minimum, ``J, Fc, Fv >= 0``.
    values : ndarray
        Its image on the kept base parameters (what the reduced model uses).
    shift_std : ndarray
        ``(values - estimate) / std`` per kept parameter.
    removed_residual : float
        Largest ``|beta_k(phi)|`` over the removed base parameters.
    """

    phi: np.ndarray
    values: np.ndarray
    shift_std: np.ndarray
    removed_residual: float


def pseudo_inertia(phi_body: np.ndarray) -> np.ndarray:
    """The 4x4 pseudo-inertia ``[[tr(I)/2 E - I, h], [h^T, m]]`` of one body's 10 standard parameters."""
    m, mx, my, mz, ixx, ixy, ixz, iyy, iyz, izz = phi_body
    inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    out = np.empty((4, 4))
    out[:3, :3] = 0.5 * np.trace(inertia) * np.eye(3) - inertia
    out[:3, 3] = out[3, :3] = (mx, my, mz)
    out[3, 3] = m
    return out


class _SDP:
    """The semidefinite programme of one mapping, compiled once; the kept set and targets are cvxpy parameters.

    Variables: the 7 bodies' pseudo-inertias and the 9 drive parameters.
    Rows of removed base parameters are equalities ``beta_k(phi) = 0``
    (``zero_mask``); kept rows are bounded by ``n_std`` in units of their
    standard deviation (``scale = 1 / std``), and the Mahalanobis distance
    of the kept values from the estimate (``whiten``: the estimate's
    covariance) is minimised: the consistent point that loses the least fit
    to the data, the constrained maximum-likelihood estimate.
    """

    def __init__(self, mapping: np.ndarray, ties: np.ndarray | None, options: SDPOptions):
        import cvxpy as cp

        r = mapping.shape[0]
        self.target = cp.Parameter(r)
        self.scale = cp.Parameter(r, nonneg=True)
        self.zero_mask = cp.Parameter(r, nonneg=True)
        self.whiten = cp.Parameter((r, r))  # L^T with L L^T the kept block's precision (zeros elsewhere)
        self.whiten_target = cp.Parameter(r)  # L^T @ target
        self.blocks = [cp.Variable((4, 4), symmetric=True) for _ in range(7)]
        extra = cp.Variable(9)  # J1..3, Fc1, Fv1, .., Fc3, Fv3
        parts = []
        for p in self.blocks:
            s = p[:3, :3]
            parts += [p[3, 3], p[0, 3], p[1, 3], p[2, 3],
                      s[1, 1] + s[2, 2], -s[0, 1], -s[0, 2], s[0, 0] + s[2, 2], -s[1, 2], s[0, 0] + s[1, 1]]
        self.phi = cp.hstack(parts + [extra])
        beta = mapping @ self.phi
        shift = cp.multiply(self.scale, beta - self.target)
        cons = [p >> 0 for p in self.blocks] + [p[3, 3] >= options.min_mass for p in self.blocks] + [extra >= 0]
        cons += [cp.multiply(self.zero_mask, beta) == 0]
        if math.isfinite(options.n_std):
            cons.append(cp.abs(shift) <= options.n_std)
        if ties is not None and len(ties):
            cons.append(ties @ self.phi == 0)
        self.problem = cp.Problem(cp.Minimize(cp.sum_squares(self.whiten @ beta - self.whiten_target)), cons)


_CACHE: dict = {}


def _verify(phi: np.ndarray, mapping: np.ndarray, ties, kept, values, std, options: SDPOptions) -> list[str]:
    """What the solver's point violates, re-checked with numpy (empty: it is consistent)."""
    bad = []
    size = max(1.0, float(np.max(np.abs(phi))))
    tol = options.tolerance
    for b in range(7):
        block = phi[10 * b: 10 * b + 10]
        low = float(np.linalg.eigvalsh(pseudo_inertia(block))[0])
        if low < -tol * max(1.0, float(np.max(np.abs(block)))):
            bad.append(f"body {b + 1}: pseudo-inertia eigenvalue {low:.3g} < 0")
        if block[0] < options.min_mass * (1 - tol):
            bad.append(f"body {b + 1}: mass {block[0]:.4g} kg < {options.min_mass:g} kg")
    if np.min(phi[70:]) < -tol * size:
        bad.append(f"a drive parameter (J, Fc, Fv) is {np.min(phi[70:]):.3g} < 0")
    beta = mapping @ phi
    removed = np.setdiff1d(np.arange(mapping.shape[0]), kept)
    if options.removed == "zero" and removed.size:
        res = float(np.max(np.abs(beta[removed])))
        if res > tol * size:
            bad.append(f"removed base parameters are {res:.3g}, not zero")
    if std is not None and len(kept):
        shift = np.abs(beta[kept] - values) / np.maximum(std, 1e-300)
        if np.max(shift) > options.n_std * (1 + tol) + tol:
            bad.append(f"a kept parameter moves by {np.max(shift):.3g} std > {options.n_std:g}")
    if ties is not None and len(ties) and np.max(np.abs(ties @ phi)) > tol * size:
        bad.append("the simplification's ties do not hold")
    return bad


def sdp_check(
    mapping: np.ndarray,
    kept: Sequence[int],
    values: np.ndarray,
    std: np.ndarray | None = None,
    options: SDPOptions = SDPOptions(),
    ties: np.ndarray | None = None,
    covariance: np.ndarray | None = None,
) -> FeasibilityCheck:
    """Is the reduced vector the image of a physically consistent set of standard parameters?

    The reduced vector is ``values`` on the ``kept`` base parameters and, in
    the paper's reading (``options.removed == "zero"``), exactly zero on
    the removed ones. It is feasible when a standard parameter vector
    ``phi`` exists with every body's pseudo-inertia positive semidefinite,
    every mass at least ``options.min_mass``, ``J, Fc, Fv >= 0``, the
    simplification's ties (``ties @ phi = 0``) holding, the removed base
    parameters zero and the kept ones within ``options.n_std`` standard
    deviations of ``values``. The nearest such point (least Mahalanobis
    distance under ``covariance``, or under ``diag(std^2)`` without it) is
    returned in ``point``; the solver's answer is verified with numpy before
    it counts.

    Parameters
    ----------
    mapping : ndarray, shape (r, 79)
        ``beta = mapping @ phi`` for all base parameters.
    kept : sequence of int
        Base parameters in the model.
    values, std : ndarray, shape (len(kept),)
        Identified values and standard deviations (``std`` None: matched
        within ``tolerance`` only).
    ties : ndarray, shape (n, 79), optional
        Linear equalities the simplification imposes on ``phi``.
    covariance : ndarray, shape (len(kept), len(kept)), optional
        Covariance of the estimate (weighted least squares), for the distance.
    """
    import cvxpy as cp

    mapping = np.asarray(mapping, dtype=float)
    if options.removed not in ("zero", "free"):
        raise IdentificationError(f"feasibility: removed = {options.removed!r}, expected 'zero' or 'free'")
    key = (mapping.tobytes(), None if ties is None else np.asarray(ties).tobytes(), options.min_mass, options.n_std)
    if key not in _CACHE:
        if len(_CACHE) >= 8:  # a few mappings (prototypes, simplifications) and bounds per process
            _CACHE.pop(next(iter(_CACHE)))
        _CACHE[key] = _SDP(mapping, None if ties is None else np.asarray(ties, float), options)
    sdp = _CACHE[key]
    r = mapping.shape[0]
    kept = np.asarray(list(kept), dtype=int)
    values = np.asarray(values, dtype=float)
    # a standard deviation below the verification tolerance counts as that tolerance (std None: an exact match)
    floor = options.tolerance * np.maximum(np.abs(values), 1.0)
    std_k = floor if std is None else np.maximum(np.asarray(std, dtype=float), floor)
    target = np.zeros(r)
    target[kept] = values
    scale = np.zeros(r)
    scale[kept] = 1.0 / std_k
    zero = np.zeros(r) if options.removed == "free" else np.ones(r)
    zero[kept] = 0.0
    whiten = np.zeros((r, r))
    if covariance is not None and len(kept):
        cov = np.asarray(covariance, dtype=float)
        d = np.sqrt(np.diag(cov))
        corr = cov / np.outer(d, d)
        # precision of the kept values, in units of their (floored) standard deviations for conditioning
        prec = np.linalg.inv(corr + 1e-12 * np.eye(len(kept)))
        lower = np.linalg.cholesky(0.5 * (prec + prec.T))
        whiten[np.ix_(kept, kept)] = lower.T / std_k[None, :]
    else:
        whiten[kept, kept] = 1.0 / std_k
    sdp.target.value, sdp.scale.value, sdp.zero_mask.value = target, scale, zero
    sdp.whiten.value, sdp.whiten_target.value = whiten, whiten @ target
    status = "error"
    for solver in dict.fromkeys((options.solver, "SCS")):  # SCS when Clarabel fails
        try:
            with warnings.catch_warnings():  # "solution may be inaccurate": the verification decides
                warnings.simplefilter("ignore", UserWarning)
                sdp.problem.solve(solver=solver, warm_start=False)  # sparsity changes with the kept set
        except cp.error.SolverError:
            continue
        status = sdp.problem.status
        if status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE, cp.INFEASIBLE):
            break
    if status == "error":
        return FeasibilityCheck("sdp", False, ("solver failed (Clarabel and SCS)",), "error")
    if status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
        return FeasibilityCheck("sdp", False, (f"no physical parameters map to these values ({status})",), status)
    phi = np.asarray(sdp.phi.value, dtype=float)
    bad = _verify(phi, mapping, ties, kept, values, std_k if std is not None else None, options)
    if bad:
        return FeasibilityCheck("sdp", False, tuple(f"solver point rejected: {b}" for b in bad), status)
    beta = mapping @ phi
    removed = np.setdiff1d(np.arange(r), kept)
    point = FeasiblePoint(phi=phi, values=beta[kept], shift_std=(beta[kept] - values) / std_k,
                          removed_residual=float(np.max(np.abs(beta[removed]))) if removed.size else 0.0)
    return FeasibilityCheck("sdp", True, (), status, point)


def reduce_parameters(
    w: np.ndarray,
    tau: np.ndarray,
    names: Sequence[str],
    check: Callable[[tuple[int, ...], WLSResult], Sequence[FeasibilityCheck]],
    options: ReductionOptions = ReductionOptions(),
    wls_options: WLSOptions = WLSOptions(),
    progress: Callable[[ReductionStep], None] | None = None,
    mask: np.ndarray | None = None,
) -> ReductionResult:
    """The Fig. 1 loop on a regressor ``w`` (N, n_joints, p) and forces ``tau`` (N, n_joints).

    Parameters
    ----------
    names : sequence of str
        Names of the ``p`` candidate parameters.
    check : callable
        ``check(kept, result)`` returns the feasibility checks of an
        identified set (``kept`` indexes the candidates).
    mask : ndarray of bool, shape (N, n_joints), optional
        Equations to use.

    Raises
    ------
    IdentificationError
        When no set down to ``min_parameters`` is feasible, or the data
        cannot be identified (too few samples, rank deficiency).
    """
    names = tuple(names)
    kept = tuple(range(w.shape[2]))
    steps: list[ReductionStep] = []
    reduced = None
    while True:
        res = weighted_least_squares(w[:, :, list(kept)], tau, wls_options, names=[names[i] for i in kept], mask=mask)
        checks = tuple(check(kept, res)) if reduced is None else ()
        step = ReductionStep(kept, res, checks)
        if reduced is None and step.feasible:
            reduced = len(steps)
        last = len(kept) <= options.min_parameters or (reduced is not None and not options.full_path)
        if not last:
            worst = int(np.argmax(np.where(np.isfinite(res.rel_std), res.rel_std, np.inf)))
            step = ReductionStep(kept, res, checks, kept[worst])
        steps.append(step)
        if progress is not None:
            progress(step)
        if last:
            break
        kept = tuple(i for i in kept if i != step.removed)
    if reduced is None and options.allow_infeasible:
        return ReductionResult(tuple(steps), 0, names, feasible_found=False)
    if reduced is None:
        raise IdentificationError(
            f"reduction: no feasible parameter set down to {options.min_parameters} parameter(s); "
            f"last violations: {'; '.join(v for c in steps[-1].checks for v in c.violations) or 'none'}"
        )
    return ReductionResult(tuple(steps), reduced, names)
