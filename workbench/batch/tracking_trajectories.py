"""Design of the paper's four test trajectories (eq. 15, nH = 11) by optimisation over the workspace.

The paper (section IV-B) designs its test trajectories "by an optimization
process in which the tilt angles reach the maximum values", subject to the
joint strokes, singular configurations and the reachable workspace, two
with actuator speeds within 200 mm/s and two within 500 mm/s. Its Fig. 6
shows the pattern: one actuator at its maximum stroke and the other two at
their minimum (the largest roll) between 2 and 4 s, then the smallest and the
largest pitch between 6 and 10 s.

Here each trajectory is a :class:`TrajectoryGoal`: a speed limit and a few
*key times* at which the platform's roll or pitch is pushed to an extreme
(sign +1: as large as possible, -1: as small as possible). The design
variables are the 2 x 3 x nH Fourier coefficients ``a_ij, b_ij``; the offsets
``q0_i`` follow from starting at the home pose, so every trajectory starts
at rest at home (``q(0) = home``, ``dq(0) = 0``, ``ddq(0) = 0``: two linear
equalities per joint) and, being periodic, ends there too. Positions,
speeds and accelerations are linear in the coefficients, so the stroke
(with a margin), speed and acceleration limits are linear inequalities on a
time grid; the objective (the tilt reached at the key times, through forward
kinematics) and the distance to singular poses (condition number of the
constraint matrix, :func:`~workbench.robot.kinematics.singularity_measure`)
are nonlinear. SciPy's SLSQP solves it from a seeded random start; the
result is checked on a grid 20 times finer.

Run ``python -m workbench.batch.tracking_trajectories`` to rewrite
``scenarios/trajectories/test_{1,2,3,4}.toml``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from workbench.robot.kinematics import forward_kinematics, singularity_measure
from workbench.robot.prototype import Geometry, load_prototype
from workbench.robot.trajectory import FourierTrajectory, trajectory_to_toml

__all__ = ["TrajectoryGoal", "DesignOptions", "DesignResult", "PAPER_GOALS", "fk_path", "design_test_trajectory",
           "trajectory_report", "write_paper_trajectories"]


@dataclass(frozen=True)
class TrajectoryGoal:
    """What one test trajectory should do.

    Attributes
    ----------
    name : str
    max_speed : float
        Limit on every actuator's speed, m/s.
    key_times : tuple of (float, str, int)
        ``(t, "roll" | "pitch", sign)``: at time ``t`` (s) push that tilt angle
        to an extreme of that sign.
    seed : int
        Seed of the random start.
    """

    name: str
    max_speed: float
    key_times: tuple[tuple[float, str, int], ...]
    seed: int = 0


@dataclass(frozen=True)
class DesignOptions:
    """Settings of the trajectory design.

    Attributes
    ----------
    period : float
        Duration of one period, s (fundamental frequency ``1 / period``).
    n_harmonics : int
        nH of eq. (15).
    stroke_margin : float
        Distance kept from either end of the stroke, m.
    max_acceleration : float
        Limit on every actuator's acceleration, m/s^2 (not in the paper: it keeps
        the actuator forces of the 222.75 kg reflected rotor inertia moderate).
    max_condition : float
        Limit on the condition number of the constraint matrix (about 5.5 at
        the level home pose; it grows without bound at a parallel singularity).
    max_leg_difference : float
        Limit on ``|q_i - q_j|``, m: a linear stand-in for the edge of the
        reachable workspace (beyond about 0.4 m forward kinematics has no
        assembled solution for some leg combinations), which keeps every
        iterate assembled; the condition-number limit is the real constraint.
    grid : int
        Time samples per period for the constraints during optimisation.
    speed_safety : float
        The optimiser sees ``speed_safety * max_speed`` so that the finer check
        grid stays within the limit.
    max_iter : int
    """

    period: float = 10.0
    n_harmonics: int = 11
    stroke_margin: float = 0.02
    max_acceleration: float = 3.0
    max_condition: float = 8.0
    max_leg_difference: float = 0.35
    grid: int = 201
    speed_safety: float = 0.97
    max_iter: int = 200


@dataclass(frozen=True)
class DesignResult:
    """A designed trajectory and what it reaches.

    Attributes
    ----------
    trajectory : FourierTrajectory
    goal : TrajectoryGoal
    roll_range, pitch_range : tuple of float
        Smallest and largest roll and pitch over the period, rad.
    max_speed, max_acceleration : float
        Over every joint, m/s and m/s^2 (on the fine grid).
    q_range : tuple of float
        Smallest and largest slider position, m.
    max_condition : float
        Largest condition number of the constraint matrix.
    success : bool
        The optimiser converged and the fine-grid check passed.
    message : str
    """

    trajectory: FourierTrajectory
    goal: TrajectoryGoal
    roll_range: tuple[float, float]
    pitch_range: tuple[float, float]
    max_speed: float
    max_acceleration: float
    q_range: tuple[float, float]
    max_condition: float
    success: bool
    message: str = ""


_FIG6 = ((3.0, "roll", +1), (7.0, "pitch", -1), (9.0, "pitch", +1))

#: The four test trajectories: 1 and 2 within 200 mm/s, 3 and 4 within 500 mm/s.
#: Trajectories 1 and 3 follow the pattern of the paper's Fig. 6; 2 and 4 tilt
#: the other way round (roll both ways, then pitch).
PAPER_GOALS = (
    TrajectoryGoal("test_1", 0.200, _FIG6, seed=1),
    TrajectoryGoal("test_2", 0.200, ((2.5, "roll", -1), (5.0, "roll", +1), (8.0, "pitch", +1)), seed=2),
    TrajectoryGoal("test_3", 0.500, _FIG6, seed=3),
    TrajectoryGoal("test_4", 0.500, ((2.5, "pitch", +1), (5.0, "roll", -1), (7.5, "pitch", -1), (9.0, "roll", +1)),
                   seed=4),
)


class _Basis:
    """Linear maps from the coefficients to q, dq, ddq on a time grid (start at rest at home)."""

    def __init__(self, t: np.ndarray, f: float, nh: int):
        w = 2.0 * math.pi * f * np.arange(1, nh + 1)
        wt = np.outer(t, w)
        s, c = np.sin(wt), np.cos(wt)
        self.w = w
        # q_i(t) - home = Pa a_i + Pb b_i  with q0_i = home + sum_j b_ij / w_j
        self.pa, self.pb = s / w, (1.0 - c) / w
        self.va, self.vb = c, s
        self.aa, self.ab = -s * w, c * w


def _split(x: np.ndarray, nh: int) -> tuple[np.ndarray, np.ndarray]:
    return x[: 3 * nh].reshape(3, nh), x[3 * nh:].reshape(3, nh)


def _trajectory(x: np.ndarray, geometry: Geometry, options: DesignOptions, description: str) -> FourierTrajectory:
    nh = options.n_harmonics
    a, b = _split(x, nh)
    w = 2.0 * math.pi / options.period * np.arange(1, nh + 1)
    q0 = geometry.home + (b / w).sum(axis=1)
    return FourierTrajectory(1.0 / options.period, q0, a, b, description)


def fk_path(geometry: Geometry, q: np.ndarray, chunk: int = 50):
    """Forward kinematics along a path, shape (N, 3), warm-started chunk by chunk from the previous pose."""
    from workbench.robot.kinematics import Configuration

    q = np.asarray(q, dtype=float)
    parts = []
    guess = None
    for k in range(0, len(q), chunk):
        c = forward_kinematics(geometry, q[k:k + chunk], guess=guess, check_stroke=False)
        parts.append(c)
        guess = c.phi[-1]
    return Configuration(*(np.concatenate([getattr(c, n) for c in parts]) for n in
                           ("q", "phi", "joints", "centroid", "rotation", "rpy")), 0)


def _angle(config, which: str) -> np.ndarray:
    return config.rpy[:, 0] if which == "roll" else config.rpy[:, 1]


def design_test_trajectory(goal: TrajectoryGoal, geometry: Geometry, options: DesignOptions = DesignOptions()) -> DesignResult:
    """Design one test trajectory by SLSQP (see the module docstring).

    Parameters
    ----------
    goal : TrajectoryGoal
    geometry : Geometry
        The robot's geometry (strokes, home).
    options : DesignOptions

    Returns
    -------
    DesignResult
    """
    from scipy.optimize import minimize

    nh = options.n_harmonics
    f = 1.0 / options.period
    t = np.linspace(0.0, options.period, options.grid, endpoint=False)
    basis = _Basis(t, f, nh)
    n = 6 * nh
    home = geometry.home
    lo, hi = geometry.stroke[0] + options.stroke_margin, geometry.stroke[1] - options.stroke_margin
    vmax = goal.max_speed * options.speed_safety
    amax = options.max_acceleration * options.speed_safety

    # linear inequalities G x <= h per joint block
    rows, rhs = [], []
    for i in range(3):
        for (ma, mb), bound_lo, bound_hi in (((basis.pa, basis.pb), lo - home, hi - home),
                                             ((basis.va, basis.vb), -vmax, vmax),
                                             ((basis.aa, basis.ab), -amax, amax)):
            blk = np.zeros((len(t), n))
            blk[:, i * nh:(i + 1) * nh] = ma
            blk[:, 3 * nh + i * nh: 3 * nh + (i + 1) * nh] = mb
            rows += [blk, -blk]
            rhs += [np.full(len(t), bound_hi), np.full(len(t), -bound_lo)]
    for i, j in ((0, 1), (1, 2), (2, 0)):
        blk = np.zeros((len(t), n))
        for k, sgn in ((i, 1.0), (j, -1.0)):
            blk[:, k * nh:(k + 1) * nh] = sgn * basis.pa
            blk[:, 3 * nh + k * nh: 3 * nh + (k + 1) * nh] = sgn * basis.pb
        rows += [blk, -blk]
        rhs += [np.full(len(t), options.max_leg_difference)] * 2
    g_mat, h_vec = np.vstack(rows), np.concatenate(rhs)
    eq = np.zeros((6, n))
    for i in range(3):
        eq[i, i * nh:(i + 1) * nh] = 1.0                       # dq_i(0) = sum_j a_ij = 0
        eq[3 + i, 3 * nh + i * nh: 3 * nh + (i + 1) * nh] = basis.w  # ddq_i(0) = sum_j b_ij w_j = 0

    key_t = np.array([k[0] for k in goal.key_times])
    kb = _Basis(key_t, f, nh)
    t_sing = t[::2]
    sb = _Basis(t_sing, f, nh)

    def q_of(bs: _Basis, x: np.ndarray) -> np.ndarray:
        a, b = _split(x, nh)
        return home + bs.pa @ a.T + bs.pb @ b.T

    def objective(x: np.ndarray) -> float:
        try:
            cfg = forward_kinematics(geometry, np.clip(q_of(kb, x), *geometry.stroke), check_stroke=False)
        except Exception:
            return 10.0
        return -float(sum(sign * _angle(cfg, which)[k] for k, (_, which, sign) in enumerate(goal.key_times)))

    def singular_margin(x: np.ndarray) -> np.ndarray:
        try:
            cfg = forward_kinematics(geometry, np.clip(q_of(sb, x), *geometry.stroke), check_stroke=False)
        except Exception:
            return -np.ones(len(t_sing))
        return options.max_condition - singularity_measure(geometry, cfg)

    rng = np.random.default_rng(goal.seed)
    x0 = rng.normal(scale=0.2 * goal.max_speed / math.sqrt(nh), size=n)
    # make the start feasible for the equalities (least-squares projection) and scale it inside the box
    x0 = x0 - eq.T @ np.linalg.solve(eq @ eq.T, eq @ x0)
    viol = (g_mat @ x0) / np.maximum(h_vec, 1e-12)
    if viol.max() > 0.5:
        x0 *= 0.5 / viol.max()
    cons = [
        {"type": "ineq", "fun": lambda x: h_vec - g_mat @ x, "jac": lambda x: -g_mat},
        {"type": "eq", "fun": lambda x: eq @ x, "jac": lambda x: eq},
        {"type": "ineq", "fun": singular_margin},
    ]
    res = minimize(objective, x0, method="SLSQP", constraints=cons,
                   options={"maxiter": options.max_iter, "ftol": 1e-9})
    desc = (f"paper test trajectory {goal.name}: eq. (15), nH = {nh}, f = {f:g} Hz, "
            f"|dq| <= {goal.max_speed * 1000:g} mm/s, designed by workbench.batch.tracking_trajectories "
            f"(seed {goal.seed})")
    traj = _trajectory(res.x, geometry, options, desc)
    return _check(traj, goal, geometry, options, res.success, str(res.message))


def _check(traj: FourierTrajectory, goal: TrajectoryGoal, geometry: Geometry, options: DesignOptions,
           converged: bool, message: str) -> DesignResult:
    tf = np.linspace(0.0, traj.period, 20 * options.grid, endpoint=False)
    q, dq, ddq = traj.evaluate(tf)
    cfg = fk_path(geometry, q.T)
    cond = singularity_measure(geometry, cfg)
    lo, hi = geometry.stroke
    q0, dq0, ddq0 = traj.evaluate(0.0)
    problems = []
    if q.min() < lo or q.max() > hi:
        problems.append("stroke")
    if np.abs(dq).max() > goal.max_speed * (1 + 1e-9):
        problems.append("speed")
    if cond.max() > options.max_condition * 1.05:  # the limit is enforced on a coarser grid
        problems.append("singularity")
    if not np.allclose(q0, geometry.home, atol=1e-12) or np.abs(dq0).max() > 1e-12 or np.abs(ddq0).max() > 1e-9:
        problems.append("start at rest at home")
    ok = converged and not problems
    return DesignResult(
        trajectory=traj, goal=goal,
        roll_range=(float(cfg.rpy[:, 0].min()), float(cfg.rpy[:, 0].max())),
        pitch_range=(float(cfg.rpy[:, 1].min()), float(cfg.rpy[:, 1].max())),
        max_speed=float(np.abs(dq).max()), max_acceleration=float(np.abs(ddq).max()),
        q_range=(float(q.min()), float(q.max())), max_condition=float(cond.max()),
        success=ok, message=message + (f"; fails: {', '.join(problems)}" if problems else ""),
    )


def trajectory_report(result: DesignResult) -> str:
    """One line saying what a designed trajectory reaches."""
    r = result
    return (f"{r.goal.name}: roll [{math.degrees(r.roll_range[0]):.1f}, {math.degrees(r.roll_range[1]):.1f}] deg, "
            f"pitch [{math.degrees(r.pitch_range[0]):.1f}, {math.degrees(r.pitch_range[1]):.1f}] deg, "
            f"|dq| <= {r.max_speed * 1000:.1f} mm/s (limit {r.goal.max_speed * 1000:g}), "
            f"|ddq| <= {r.max_acceleration:.2f} m/s^2, q in [{r.q_range[0]:.3f}, {r.q_range[1]:.3f}] m, "
            f"cond <= {r.max_condition:.2f}, {'ok' if r.success else 'NOT OK: ' + r.message}")


def write_paper_trajectories(out_dir: str | Path, prototype: int = 1, options: DesignOptions = DesignOptions(),
                             goals=PAPER_GOALS) -> list[DesignResult]:
    """Design the four test trajectories and write ``out_dir/<name>.toml``; return the results."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    geometry = load_prototype(prototype).geometry
    results = []
    for goal in goals:
        r = design_test_trajectory(goal, geometry, options)
        header = "# " + trajectory_report(r) + "\n"
        (out / f"{goal.name}.toml").write_text(header + trajectory_to_toml(r.trajectory))
        results.append(r)
    return results

