"""Reduction to the relevant parameters (Fig. 1): remove the worst-determined parameter until the set is physically feasible.

The loop (:func:`reduce_parameters`) identifies the current set by weighted
least squares, sorts it by relative standard deviation, asks a feasibility
callback, and while the set is infeasible removes the parameter with the
largest relative standard deviation and identifies again. With
``full_path`` it goes on removing (without checking) down to one parameter,
which gives the Fig. 8 curve of prediction error against model size. When
no set down to the floor (``min_parameters``) is feasible, the result says
so (``feasible_found = False``, no reduced step): an outcome to report, never
a silent fallback.

Feasibility, the paper's reading (Section II, Fig. 1), judged on the kept
estimate *as identified* (no shift, no slack):

* :func:`sign_check`, first and cheap: a base parameter whose combination
  is a non-negative sum of quantities that are positive for every physical
  body (masses, diagonal inertias about a body frame's origin, actuator
  inertias) must be positive; one made only of friction coefficients and
  actuator inertias must be non-negative. A combination with a negative
  coefficient or a first moment or product of inertia has no sign of its
  own and is not checked here (the semidefinite check covers it).
* :func:`sdp_check`: a physically consistent set of standard parameters
  exists (each body's 4x4 pseudo-inertia ``[[tr(I)/2 E - I, h], [h^T, m]]``
  positive semidefinite, masses at least ``min_mass``, ``J, Fc, Fv >= 0``)
  whose image equals the kept values, the removed base parameters free.
  Why free: a parameter is removed because the data do not determine it;
  holding it at zero (where the controller sets it) inside the check would
  add a constraint at each removal, so the loop would work against itself.
  A pure feasibility programme (no objective), solved by cvxpy with the
  open solver Clarabel and verified with numpy.

:func:`consistent_point` is ours, not the paper's: the nearest physically
consistent point to the complete estimate (Model 3), whose rigid-body mass
matrix ``M - diag(J)`` is positive definite at every pose.
"""

from __future__ import annotations

import logging
import warnings
from dataclasses import dataclass, field, replace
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
    "consistent_point",
    "prepare_checks",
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
        The loop's floor: the smallest set it identifies and checks.
    allow_infeasible : bool
        When no set down to ``min_parameters`` is feasible, return the path
        with ``feasible_found = False`` (no reduced step) for the caller to
        report, instead of raising.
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
    reduced_index : int or None
        The step that is Model 2; None when the loop reached its floor
        without a feasible set.
    names : tuple of str
    floor : int
        The loop's floor (``min_parameters``).
    """

    steps: tuple[ReductionStep, ...]
    reduced_index: int | None
    names: tuple[str, ...] = field(default=())
    floor: int = 1

    @property
    def feasible_found(self) -> bool:
        """Whether the loop found a set that passes every check before its floor."""
        return self.reduced_index is not None

    @property
    def complete(self) -> ReductionStep:
        """The first step: every candidate parameter (Model 1)."""
        return self.steps[0]

    @property
    def reduced(self) -> ReductionStep | None:
        """The first feasible step (Model 2), None when there is none."""
        return None if self.reduced_index is None else self.steps[self.reduced_index]

    def describe(self) -> str:
        """One line: Model 2's size, or that the loop reached its floor without a feasible set."""
        if self.reduced is None:
            return (f"no feasible set: the loop reached its floor of {self.floor} parameter(s) without one; "
                    "there is no Model 2")
        return f"{len(self.reduced.kept)} of {len(self.complete.kept)} parameters feasible"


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
    """Options of :func:`sdp_check` and :func:`consistent_point`, each fixed on physical grounds before any data were seen.

    There is no slack: the paper judges the kept estimate as identified.
    An earlier reading let the kept values move by ``n_std = 3`` standard
    deviations to reach a consistent point; with the WLS variance factor of
    22-25 on Prototypes 2 and 3 (the unmodelled Stribeck friction) that was
    about 14 textbook standard deviations and made every set feasible, so
    the loop removed nothing. Another earlier reading held the removed base
    parameters at exactly zero inside the check (``removed = "zero"``): that
    adds one equality per removal, so the loop worked against itself and
    found no feasible set for 8 of 9 prototype-seed pairs. Both are gone
    (DESIGN.md, "The models").

    Attributes
    ----------
    min_mass : float
        Smallest mass of any body (kg): 0.1 kg. A link that carries a
        bearing or a ball joint weighs more; the bound keeps "positive mass"
        well above the solver's tolerance without using Table III.
    tolerance : float
        Relative tolerance of the verification of the solver's point (PSD
        eigenvalues, bounds, the image's match to the kept values), relative
        to the size of the values.
    solver : str
        cvxpy solver name (an open one: ``CLARABEL``, else ``SCS``).
    projection_margin : float
        How far inside every constraint :func:`consistent_point` puts its
        point (absolute: kg, kg m, kg m^2 on the pseudo-inertias' eigenvalues
        and the mass bound, N, N s/m, kg on the drive parameters). A point on
        the boundary is consistent, but its image is then the image of
        consistent sets of no interior, and the check's interior-point solver
        answers "infeasible" for it: Model 3 would fail :func:`sdp_check` by
        rounding. 1e-6: the solver's point misses a constraint by up to
        about 3e-7 on a 16 kg body (1e-8 relative, its tolerance), so a
        smaller margin does not keep the point inside; 1e-6 is far below
        any parameter's standard deviation (the smallest, a slider's J, is
        about 1e-3 kg).
    """

    min_mass: float = 0.1
    tolerance: float = 1e-6
    projection_margin: float = 1e-6
    solver: str = "CLARABEL"


@dataclass(frozen=True)
class FeasiblePoint:
    """A physically consistent parameter set found by :func:`sdp_check` or :func:`consistent_point`.

    Attributes
    ----------
    phi : ndarray, shape (79,)
        Standard parameters: every body's pseudo-inertia PSD, masses at least
        the stated minimum, ``J, Fc, Fv >= 0``.
    values : ndarray
        Its image on the kept base parameters.
    shift_std : ndarray
        ``(values - estimate) / std`` per kept parameter (zero, to the
        tolerance, for the feasibility check: the image equals the estimate).
    removed_residual : float
        Largest ``|beta_k(phi)|`` over the removed base parameters (free in
        the check; reported: what the controller's zero leaves out).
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
    """The semidefinite programmes of one mapping, compiled once; the kept set and targets are cvxpy parameters.

    Variables: the 7 bodies' pseudo-inertias and the 9 drive parameters,
    with the physical constraints (pseudo-inertias PSD, masses at least
    ``min_mass``, ``J, Fc, Fv >= 0``, the simplification's ties). Two
    problems share them:

    * ``feasibility``: no objective; the kept rows equal their targets
      (``keep_mask``), the removed rows are free. Feasibility in the
      paper's sense, cheap (a pure feasibility problem).

    Both are DPP (disciplined parametrised programmes: every product has a
    parameter-free side), so cvxpy compiles each once and a solve only
    substitutes the parameters: about 5 ms a check instead of the 70 ms a
    new compilation costs (Prototype 3's loop runs ten).
    * ``projection``: every row free, the Mahalanobis distance of the image
      from the estimate minimised (``whiten``: the estimate's precision):
      the consistent point that loses the least fit to the data (Model 3).
    """

    def __init__(self, mapping: np.ndarray, ties: np.ndarray | None, options: SDPOptions):
        import cvxpy as cp

        r = mapping.shape[0]
        self.target = cp.Parameter(r)  # keep_mask * the kept values: a product of parameters is not DPP
        self.keep_mask = cp.Parameter(r, nonneg=True)
        self.whiten = cp.Parameter((r, r))  # L^T with L L^T the estimate's precision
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
        tied = [ties @ self.phi == 0] if ties is not None and len(ties) else []
        cons = [p >> 0 for p in self.blocks] + [p[3, 3] >= options.min_mass for p in self.blocks] + [extra >= 0]
        self.feasibility = cp.Problem(cp.Minimize(0),
                                      cons + tied + [cp.multiply(self.keep_mask, beta) == self.target])
        # the projection's point a margin inside (SDPOptions.projection_margin): its image passes the check
        eps = options.projection_margin
        inner = ([p >> eps * np.eye(4) for p in self.blocks] + [p[3, 3] >= options.min_mass + eps for p in self.blocks]
                 + [extra >= eps])
        self.projection = cp.Problem(cp.Minimize(cp.sum_squares(self.whiten @ beta - self.whiten_target)),
                                     inner + tied)


_log = logging.getLogger(__name__)
_CACHE: dict = {}


def _compiled(mapping: np.ndarray, ties, options: SDPOptions) -> _SDP:
    key = (mapping.tobytes(), None if ties is None else np.asarray(ties).tobytes(), options.min_mass,
           options.projection_margin)
    if key not in _CACHE:
        if len(_CACHE) >= 8:  # a few mappings (prototypes, simplifications) per process
            _CACHE.pop(next(iter(_CACHE)))
        _CACHE[key] = _SDP(mapping, None if ties is None else np.asarray(ties, float), options)
    return _CACHE[key]


def prepare_checks(mapping: np.ndarray, options: SDPOptions = SDPOptions(), ties: np.ndarray | None = None) -> None:
    """Import cvxpy, build the semidefinite programmes of ``mapping`` and compile them for the solver now.

    Kept per process for the checks: a check then only substitutes its
    parameters (the compilation, about 0.1 s per programme, is paid here,
    where :func:`workbench.experiments.job.simulate_and_identify` runs it
    beside the simulation). Nothing is solved; the checks' answers do not
    depend on it.
    """
    mapping = np.asarray(mapping, dtype=float)
    sdp = _compiled(mapping, ties, options)
    r = mapping.shape[0]
    if sdp.target.value is None:  # the parameters' values only shape nothing: compilation needs some
        sdp.target.value, sdp.keep_mask.value = np.zeros(r), np.zeros(r)
        sdp.whiten.value, sdp.whiten_target.value = np.eye(r), np.zeros(r)
    for problem in (sdp.feasibility, sdp.projection):
        try:
            problem.get_problem_data(options.solver)
        except Exception as exc:  # noqa: BLE001  (a solver missing here is met again, and reported, by the check)
            _log.debug("compiling the semidefinite programme for %s: %s", options.solver, exc)


def _verify(phi: np.ndarray, mapping: np.ndarray, ties, kept, values, options: SDPOptions) -> list[str]:
    """What the solver's point violates, re-checked with numpy (empty: it is consistent).

    ``values`` None: the image is not required to match (the projection).
    """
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
    if values is not None and len(kept):
        beta = mapping @ phi
        miss = np.abs(beta[kept] - values) / np.maximum(np.abs(values), 1.0)
        if np.max(miss) > tol:
            bad.append(f"its image misses a kept value by {np.max(miss):.3g} (relative)")
    if ties is not None and len(ties) and np.max(np.abs(ties @ phi)) > tol * size:
        bad.append("the simplification's ties do not hold")
    return bad


def _solve(problem, options: SDPOptions) -> str:
    """Solve with Clarabel; SCS (bounded) only when Clarabel raises. Returns the cvxpy status.

    A status of "infeasible_inaccurate" is kept as Clarabel's answer, not
    handed to SCS: the set is at the margin, no consistent point was found,
    and a point counts only once verified (an unbounded SCS retry cost
    minutes for one such set and decides nothing the verification would
    accept). So a set is feasible only when a verified consistent point
    exists; "not shown feasible" is infeasible.
    """
    import cvxpy as cp

    status = "error"
    for solver, kwargs in ((options.solver, {}), ("SCS", {"max_iters": 20000})):
        try:
            with warnings.catch_warnings():  # "solution may be inaccurate": the verification decides
                warnings.simplefilter("ignore", UserWarning)
                problem.solve(solver=solver, warm_start=False, **kwargs)  # sparsity changes with the kept set
        except cp.error.SolverError:
            continue
        return problem.status
    return status


def sdp_check(
    mapping: np.ndarray,
    kept: Sequence[int],
    values: np.ndarray,
    options: SDPOptions = SDPOptions(),
    ties: np.ndarray | None = None,
) -> FeasibilityCheck:
    """Is the kept estimate, as identified, the image of a physically consistent set of standard parameters?

    Feasible (the paper's reading of Fig. 1) when a standard parameter
    vector ``phi`` exists with every body's pseudo-inertia positive
    semidefinite, every mass at least ``options.min_mass``, ``J, Fc, Fv >=
    0``, the simplification's ties (``ties @ phi = 0``) holding, and
    ``beta_k(phi)`` equal to ``values`` on the ``kept`` base parameters (to
    the verification tolerance; no shift). The removed base parameters are
    free in the check: the loop asks whether the parameters it keeps are
    physical, and a removed parameter is removed because the data do not
    determine it, so the check may not pin it (at zero, where the
    controller sets it, each removal would add a constraint and the loop
    would work against itself). A pure feasibility programme (no
    objective); its point is verified with numpy before it counts.

    Parameters
    ----------
    mapping : ndarray, shape (r, 79)
        ``beta = mapping @ phi`` for all base parameters.
    kept : sequence of int
        Base parameters in the model.
    values : ndarray, shape (len(kept),)
        Their identified values.
    ties : ndarray, shape (n, 79), optional
        Linear equalities the simplification imposes on ``phi``.
    """
    import cvxpy as cp

    mapping = np.asarray(mapping, dtype=float)
    sdp = _compiled(mapping, ties, options)
    r = mapping.shape[0]
    kept = np.asarray(list(kept), dtype=int)
    values = np.asarray(values, dtype=float)
    target = np.zeros(r)
    target[kept] = values  # keep_mask * values: zero on the removed rows
    mask = np.zeros(r)
    mask[kept] = 1.0
    sdp.target.value, sdp.keep_mask.value = target, mask
    sdp.whiten.value, sdp.whiten_target.value = np.zeros((r, r)), np.zeros(r)
    status = _solve(sdp.feasibility, options)
    if status == "error":
        return FeasibilityCheck("sdp", False, ("solver failed (Clarabel and SCS)",), "error")
    if status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):  # infeasible (inaccurate or not), or no answer
        return FeasibilityCheck("sdp", False, (f"no physical parameters map to these values ({status})",), status)
    phi = np.asarray(sdp.phi.value, dtype=float)
    bad = _verify(phi, mapping, ties, kept, values, options)
    if bad:
        return FeasibilityCheck("sdp", False, tuple(f"solver point rejected: {b}" for b in bad), status)
    beta = mapping @ phi
    removed = np.setdiff1d(np.arange(r), kept)
    point = FeasiblePoint(phi=phi, values=beta[kept], shift_std=np.zeros(len(kept)),
                          removed_residual=float(np.max(np.abs(beta[removed]))) if removed.size else 0.0)
    return FeasibilityCheck("sdp", True, (), status, point)


def consistent_point(
    mapping: np.ndarray,
    values: np.ndarray,
    covariance: np.ndarray,
    options: SDPOptions = SDPOptions(),
    ties: np.ndarray | None = None,
) -> FeasibilityCheck:
    """The physically consistent point nearest to an estimate of every base parameter (Model 3, ours).

    Minimises the Mahalanobis distance ``(beta(phi) - values)^T C^-1
    (beta(phi) - values)`` under the estimate's covariance ``C`` over the
    standard parameters with the physical constraints of :func:`sdp_check`
    (no bound on the shift): the constrained maximum-likelihood estimate.
    Its rigid-body mass matrix ``M - diag(J)`` is positive definite at every
    pose. Not the paper's Model 2: nothing is removed.

    Parameters
    ----------
    mapping : ndarray, shape (r, 79)
    values : ndarray, shape (r,)
        The estimate of every base parameter (Model 1).
    covariance : ndarray, shape (r, r)
    """
    import cvxpy as cp

    mapping = np.asarray(mapping, dtype=float)
    sdp = _compiled(mapping, ties, options)
    r = mapping.shape[0]
    values = np.asarray(values, dtype=float)
    cov = np.asarray(covariance, dtype=float)
    if values.shape != (r,) or cov.shape != (r, r):
        raise IdentificationError(f"consistent point: {values.shape} values and a {cov.shape} covariance for {r} "
                                  "base parameters")
    # an estimate that is consistent already is its own nearest point (exact, and well posed when the
    # covariance is near zero: exact data)
    own = sdp_check(mapping, range(r), values, options, ties)
    if own.feasible:
        point = replace(own.point, values=values.copy(), shift_std=np.zeros(r))
        return FeasibilityCheck("projection", True, (), own.status, point)
    # a standard deviation below the verification tolerance counts as that tolerance (conditioning)
    std = np.maximum(np.sqrt(np.maximum(np.diag(cov), 0.0)), options.tolerance * np.maximum(np.abs(values), 1.0))
    corr = cov / np.outer(std, std)
    prec = np.linalg.inv(corr + 1e-12 * np.eye(r))
    lower = np.linalg.cholesky(0.5 * (prec + prec.T))
    whiten = lower.T / std[None, :]
    sdp.target.value, sdp.keep_mask.value = values, np.zeros(r)
    sdp.whiten.value, sdp.whiten_target.value = whiten, whiten @ values
    status = _solve(sdp.projection, options)
    if status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
        return FeasibilityCheck("projection", False, (f"no consistent point found ({status})",), status)
    phi = np.asarray(sdp.phi.value, dtype=float)
    bad = _verify(phi, mapping, ties, np.arange(r), None, options)
    if bad:
        return FeasibilityCheck("projection", False, tuple(f"solver point rejected: {b}" for b in bad), status)
    beta = mapping @ phi
    point = FeasiblePoint(phi=phi, values=beta, shift_std=(beta - values) / std, removed_residual=0.0)
    return FeasibilityCheck("projection", True, (), status, point)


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
    if reduced is None and not options.allow_infeasible:
        raise IdentificationError(
            f"reduction: no feasible parameter set down to {options.min_parameters} parameter(s); "
            f"last violations: {'; '.join(v for c in steps[-1].checks for v in c.violations) or 'none'}"
        )
    return ReductionResult(tuple(steps), reduced, names, options.min_parameters)
