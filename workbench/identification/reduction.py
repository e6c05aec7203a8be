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
* :func:`sdp_check`, beyond the paper: does a full set of physical
  parameters exist, each body's 4x4 pseudo-inertia matrix
  ``[[tr(I)/2 E - I, h], [h^T, m]]`` positive semidefinite, masses at least
  ``min_mass``, ``J, Fc, Fv >= 0``, that maps to the identified base values
  (exactly, or within ``n_std`` standard deviations) and to zero for the
  removed ones (the model as it is used sets them to zero)? A small
  semidefinite programme solved by cvxpy with the open solver Clarabel.
"""

from __future__ import annotations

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
    "sdp_check",
    "reduce_parameters",
]


@dataclass(frozen=True)
class FeasibilityCheck:
    """The outcome of one feasibility check: ``name``, ``feasible`` and the ``violations`` (text) or solver ``status``."""

    name: str
    feasible: bool
    violations: tuple[str, ...] = ()
    status: str = ""


@dataclass(frozen=True)
class ReductionOptions:
    """Options of the reduction loop.

    Attributes
    ----------
    full_path : bool
        Go on removing after the first feasible set, down to ``min_parameters``
        (for the Fig. 8 curve); the reduced model stays the first feasible set.
    min_parameters : int
    """

    full_path: bool = True
    min_parameters: int = 1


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
        """All checks passed (False when not checked)."""
        return bool(self.checks) and all(c.feasible for c in self.checks)


@dataclass(frozen=True)
class ReductionResult:
    """The loop's steps and which one is the reduced model (``reduced_index``)."""

    steps: tuple[ReductionStep, ...]
    reduced_index: int
    names: tuple[str, ...] = field(default=())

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


def sign_check(values: np.ndarray, combinations: Sequence[dict], keys: Sequence[str]) -> FeasibilityCheck:
    """The paper's check: positive masses and inertias, non-negative friction and actuator inertia."""
    bad = []
    for v, comb, key in zip(values, combinations, keys):
        kind = sign_kind(comb)
        if (kind == "positive" and not v > 0) or (kind == "nonnegative" and v < 0):
            bad.append(f"{key} = {v:.4g} should be {kind}")
    return FeasibilityCheck("sign", not bad, tuple(bad))


@dataclass(frozen=True)
class SDPOptions:
    """Options of :func:`sdp_check`.

    Attributes
    ----------
    n_std : float
        Kept parameters must be matched within ``n_std`` standard deviations
        (0: exactly, up to ``rel_tol``).
    rel_tol : float
        Relative tolerance of an "exact" match (numerical slack of the solver).
    min_mass : float
        Smallest mass of a body (kg): masses must be positive.
    solver : str
        cvxpy solver name (an open one: ``CLARABEL`` or ``SCS``).
    """

    n_std: float = 0.0
    rel_tol: float = 1e-6
    min_mass: float = 1e-3
    solver: str = "CLARABEL"


class _SDP:
    """The semidefinite programme of one mapping, compiled once (cvxpy parameters for targets and slacks)."""

    def __init__(self, mapping: np.ndarray, options: SDPOptions):
        import cvxpy as cp

        self.mapping = mapping
        r = mapping.shape[0]
        self.target = cp.Parameter(r)
        self.slack = cp.Parameter(r, nonneg=True)
        blocks = [cp.Variable((4, 4), symmetric=True) for _ in range(7)]
        extra = cp.Variable(9)  # J1..3, Fc1, Fv1, .., Fc3, Fv3
        parts = []
        for p in blocks:
            s = p[:3, :3]
            parts += [p[3, 3], p[0, 3], p[1, 3], p[2, 3],
                      s[1, 1] + s[2, 2], -s[0, 1], -s[0, 2], s[0, 0] + s[2, 2], -s[1, 2], s[0, 0] + s[1, 1]]
        self.phi = cp.hstack(parts + [extra])
        cons = [p >> 0 for p in blocks] + [p[3, 3] >= options.min_mass for p in blocks] + [extra >= 0]
        cons += [cp.abs(mapping @ self.phi - self.target) <= self.slack]
        self.problem = cp.Problem(cp.Minimize(0), cons)


_CACHE: dict = {}


def sdp_check(
    mapping: np.ndarray,
    kept: Sequence[int],
    values: np.ndarray,
    std: np.ndarray | None = None,
    options: SDPOptions = SDPOptions(),
) -> FeasibilityCheck:
    """Is there a physical parameter vector with the identified base values?

    Parameters
    ----------
    mapping : ndarray, shape (r, 79)
        ``beta = mapping @ phi`` for all base parameters.
    kept : sequence of int
        Base parameters in the model; the removed ones are left free (the
        kept ones absorb their contribution, as in the paper).
    values, std : ndarray, shape (len(kept),)
        Identified values and standard deviations.
    """
    import cvxpy as cp

    mapping = np.asarray(mapping, dtype=float)
    key = (mapping.tobytes(), options.min_mass)
    if key not in _CACHE:
        _CACHE.clear()
        _CACHE[key] = _SDP(mapping, options)
    sdp = _CACHE[key]
    r = mapping.shape[0]
    kept = list(kept)
    target = np.zeros(r)
    target[kept] = values
    slack = np.full(r, 1e9)  # removed: free
    slack[kept] = options.rel_tol * np.maximum(np.abs(target[kept]), 1.0)
    if options.n_std > 0 and std is not None:
        slack[kept] += options.n_std * np.asarray(std)
    sdp.target.value = target
    sdp.slack.value = slack
    status = "error"
    for solver in dict.fromkeys((options.solver, "SCS")):  # SCS when Clarabel stalls
        try:
            with warnings.catch_warnings():  # "solution may be inaccurate": the status says so
                warnings.simplefilter("ignore", UserWarning)
                sdp.problem.solve(solver=solver)
        except cp.error.SolverError:
            continue
        status = sdp.problem.status
        if status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE, cp.INFEASIBLE):
            break
    if status == "error":
        return FeasibilityCheck("sdp", False, ("solver failed (Clarabel and SCS)",), "error")
    ok = status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE)
    return FeasibilityCheck("sdp", ok, () if ok else (f"no physical parameters map to these values ({status})",), status)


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
    if reduced is None:
        raise IdentificationError(
            f"reduction: no feasible parameter set down to {options.min_parameters} parameter(s); "
            f"last violations: {'; '.join(v for c in steps[-1].checks for v in c.violations) or 'none'}"
        )
    return ReductionResult(tuple(steps), reduced, names)
