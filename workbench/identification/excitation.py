"""Excitation trajectories for identification: eq. (15) with coefficients chosen by optimisation.

Each trajectory is a :class:`~workbench.robot.trajectory.FourierTrajectory`
that starts and ends (it is periodic) at rest at the home pose: for each joint

* velocity zero at ``t = 0``: ``sum_j a_ij = 0`` (fixes ``a_i,nH``),
* acceleration zero at ``t = 0``: ``sum_j b_ij w_j = 0`` (fixes ``b_i,nH``),
* position home at ``t = 0``: ``q0_i = home + sum_j b_ij / w_j``,

so the free variables are ``a_ij, b_ij`` for ``j < nH``. The criterion is the
logarithm of the condition number of the stacked base regressor along the
trajectory, columns normalised (so that it measures how independent the
columns are, not their units). The constraints enter as quadratic penalties
on the sampled trajectory: strokes with a margin, the speed limit, the
difference of slider positions between legs (a smooth proxy of the tilt, which
keeps the forward kinematics solvable) and the singularity measure (condition
number of the constraint matrix, about 3 at the level pose). After the
optimiser (``scipy.optimize.minimize``, L-BFGS-B, numerical gradients) the
hard constraints are checked on a fine grid; :func:`check_trajectory` raises
:class:`~workbench.errors.IdentificationError` when one fails.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from workbench.errors import IdentificationError, WorkspaceError
from workbench.identification.base import BaseParameters
from workbench.robot import dynamics as dyn
from workbench.robot import kinematics as kin
from workbench.robot.prototype import Geometry
from workbench.robot.trajectory import FourierTrajectory

__all__ = ["IDENT_SEEDS", "VALIDATION_SEED", "write_trajectories", "ExcitationOptions", "ExcitationResult", "trajectory_from_free",
           "check_trajectory", "criterion", "design_excitation"]


@dataclass(frozen=True)
class ExcitationOptions:
    """Design options of an excitation trajectory.

    Attributes
    ----------
    f : float
        Fundamental frequency (Hz); the trajectory lasts one period ``1/f``.
    n_harmonics : int
    margin : float
        Distance kept from the stroke ends (m).
    max_speed : float
        Speed limit of every slider (m/s).
    max_leg_difference : float
        Largest difference of two slider positions (m), a proxy of the tilt.
    max_singularity : float
        Largest singularity measure allowed (level pose: about 3).
    n_samples : int
        Samples per period in the criterion.
    check_samples : int
        Samples per period of the final check.
    max_iterations : int
        Iterations of L-BFGS-B.
    penalty : float
        Weight of the constraint penalties.
    """

    f: float = 0.1
    n_harmonics: int = 5
    margin: float = 0.04
    max_speed: float = 0.4
    max_leg_difference: float = 0.22
    max_singularity: float = 8.0
    n_samples: int = 80
    check_samples: int = 2000
    max_iterations: int = 30
    penalty: float = 1e3


@dataclass(frozen=True)
class ExcitationResult:
    """A designed trajectory and its figures.

    Attributes
    ----------
    trajectory : FourierTrajectory
    log10_condition : float
        ``log10`` of the condition number of its normalised base regressor.
    peak_speed : float
        Largest slider speed (m/s).
    q_range : tuple of float
        Smallest and largest slider position (m).
    max_singularity : float
    iterations : int
    """

    trajectory: FourierTrajectory
    log10_condition: float
    peak_speed: float
    q_range: tuple[float, float]
    max_singularity: float
    iterations: int


#: Seeds of the six identification trajectories and of the held-out one.
IDENT_SEEDS = (1, 2, 3, 4, 5, 6)
VALIDATION_SEED = 101


def _omegas(options: ExcitationOptions) -> np.ndarray:
    return 2.0 * math.pi * options.f * np.arange(1, options.n_harmonics + 1)


def trajectory_from_free(x: np.ndarray, geometry: Geometry, options: ExcitationOptions, description: str = "") -> FourierTrajectory:
    """The trajectory of the free coefficients ``x`` (``a_ij, b_ij``, ``j < nH``), at rest at home at ``t = 0``."""
    nh = options.n_harmonics
    w = _omegas(options)
    x = np.asarray(x, dtype=float).reshape(2, 3, nh - 1)
    a = np.zeros((3, nh))
    b = np.zeros((3, nh))
    a[:, :-1], b[:, :-1] = x[0], x[1]
    a[:, -1] = -a[:, :-1].sum(axis=1)
    b[:, -1] = -(b[:, :-1] * w[:-1]).sum(axis=1) / w[-1]
    q0 = geometry.home + (b / w).sum(axis=1)
    return FourierTrajectory(options.f, q0, a, b, description)


def _sample(traj: FourierTrajectory, n: int):
    t = np.linspace(0.0, traj.period, n, endpoint=False)
    q, dq, ddq = traj.evaluate(t)
    return q.T, dq.T, ddq.T


def _violations(q, dq, geometry: Geometry, options: ExcitationOptions) -> np.ndarray:
    lo, hi = geometry.stroke
    v = [
        np.maximum(lo + options.margin - q, 0.0).ravel(),
        np.maximum(q - (hi - options.margin), 0.0).ravel(),
        np.maximum(np.abs(dq) - options.max_speed, 0.0).ravel(),
    ]
    diffs = q[:, [0, 1, 2]] - q[:, [1, 2, 0]]
    v.append(np.maximum(np.abs(diffs) - options.max_leg_difference, 0.0).ravel())
    return np.concatenate(v)


def criterion(traj: FourierTrajectory, geometry: Geometry, base: BaseParameters, n_samples: int) -> tuple[float, float]:
    """``log10`` condition number of the normalised base regressor along ``traj`` and the worst singularity measure.

    Raises
    ------
    WorkspaceError
        When the forward kinematics fails along the trajectory.
    """
    q, dq, ddq = _sample(traj, n_samples)
    cfg = kin.forward_kinematics(geometry, q, check_stroke=False)
    w = base.regressor(dyn.regressor(geometry, q, dq, ddq, cfg)).reshape(-1, base.rank)
    norms = np.linalg.norm(w, axis=0)
    s = np.linalg.svd(w / np.where(norms > 0, norms, 1.0), compute_uv=False)
    cond = s[0] / max(s[-1], 1e-300)
    return float(np.log10(cond)), float(kin.singularity_measure(geometry, cfg).max())


def check_trajectory(traj: FourierTrajectory, geometry: Geometry, options: ExcitationOptions = ExcitationOptions(),
                     name: str = "trajectory") -> ExcitationResult:
    """Check a trajectory against the strokes, the speed limit, the workspace and singularities.

    Raises
    ------
    IdentificationError
        Naming the trajectory and the constraint it violates.
    """
    q, dq, _ = _sample(traj, options.check_samples)
    lo, hi = geometry.stroke
    if q.min() < lo or q.max() > hi:
        raise IdentificationError(f"{name}: slider positions span [{q.min():.4g}, {q.max():.4g}] m, outside the stroke [{lo:g}, {hi:g}] m")
    peak = float(np.abs(dq).max())
    if peak > options.max_speed * (1 + 1e-6):
        raise IdentificationError(f"{name}: peak slider speed {peak:.4g} m/s exceeds the limit {options.max_speed:g} m/s")
    try:
        cfg = kin.forward_kinematics(geometry, q)
    except WorkspaceError as exc:
        raise IdentificationError(f"{name}: the trajectory leaves the workspace ({exc})") from None
    sing = float(kin.singularity_measure(geometry, cfg).max())
    if sing > options.max_singularity:
        raise IdentificationError(f"{name}: singularity measure reaches {sing:.3g} (limit {options.max_singularity:g}): too close to a singular pose")
    return ExcitationResult(traj, math.nan, peak, (float(q.min()), float(q.max())), sing, 0)


def design_excitation(
    geometry: Geometry, base: BaseParameters, seed: int, options: ExcitationOptions = ExcitationOptions(), description: str = ""
) -> ExcitationResult:
    """Optimise one excitation trajectory from a seeded random start.

    Raises
    ------
    IdentificationError
        When the optimised trajectory violates a hard constraint.
    """
    from scipy.optimize import minimize

    rng = np.random.default_rng(seed)
    nfree = 2 * 3 * (options.n_harmonics - 1)
    bound = options.max_speed / 2

    def cost(x):
        traj = trajectory_from_free(x, geometry, options)
        q, dq, _ = _sample(traj, options.n_samples)
        pen = options.penalty * float(np.sum((_violations(q, dq, geometry, options) / 0.01) ** 2))
        try:
            lc, sing = criterion(traj, geometry, base, options.n_samples)
        except WorkspaceError:
            return 100.0 + pen
        pen += options.penalty * max(sing - 0.9 * options.max_singularity, 0.0) ** 2
        return lc + pen

    # a feasible random start: small amplitudes, grown until the cost is finite and low
    x0 = rng.uniform(-1.0, 1.0, nfree) * 0.05
    best = None
    for _ in range(8):
        res = minimize(cost, x0, method="L-BFGS-B", bounds=[(-bound, bound)] * nfree,
                       options={"maxiter": options.max_iterations, "eps": 1e-6})
        if best is None or res.fun < best.fun:
            best = res
        traj = trajectory_from_free(best.x, geometry, options, description)
        try:
            checked = check_trajectory(traj, geometry, options, name=f"excitation trajectory (seed {seed})")
            break
        except IdentificationError:
            x0 = best.x * 0.7
    else:
        raise IdentificationError(f"excitation trajectory (seed {seed}): no feasible trajectory found; relax the constraints")
    lc, _ = criterion(traj, geometry, base, options.n_samples)
    return ExcitationResult(traj, lc, checked.peak_speed, checked.q_range, checked.max_singularity, int(best.nit))


def write_trajectories(geometry: Geometry, base: BaseParameters, out_dir, options: ExcitationOptions = ExcitationOptions(), progress=None) -> list:
    """Design and write ``ident_1..6.toml`` and ``ident_validation.toml`` (held out) into ``out_dir``.

    Returns the list of :class:`ExcitationResult` in that order.
    """
    from pathlib import Path

    from workbench.robot.trajectory import trajectory_to_toml

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    results = []
    jobs = [(f"ident_{k}", s) for k, s in enumerate(IDENT_SEEDS, start=1)] + [("ident_validation", VALIDATION_SEED)]
    for name, seed in jobs:
        role = "held-out validation" if name.endswith("validation") else "identification"
        desc = (f"{role} excitation trajectory, seed {seed}: eq. (15), f = {options.f:g} Hz, nH = {options.n_harmonics}, "
                f"at rest at home at t = 0; coefficients minimise the condition number of the base regressor "
                f"(workbench.identification.excitation)")
        res = design_excitation(geometry, base, seed, options, description=desc)
        text = trajectory_to_toml(res.trajectory)
        text = (f"# log10 condition number of the normalised base regressor: {res.log10_condition:.4f}\n"
                f"# peak speed {res.peak_speed:.4f} m/s, q in [{res.q_range[0]:.4f}, {res.q_range[1]:.4f}] m, "
                f"max singularity measure {res.max_singularity:.3f}\n") + text
        (out / f"{name}.toml").write_text(text)
        results.append(res)
        if progress is not None:
            progress(name, res)
    return results
