"""Whether a model can be physical: its mass matrix, as the controller uses it (J included), at workspace poses.

A PD+ or computed-torque controller multiplies the reference acceleration by
``M(q)`` of its model. A model whose ``M(q)`` (the actuators' equivalent
inertia ``J`` included, eqs. 8-11) has a negative eigenvalue somewhere in the
workspace pushes the robot the wrong way there: no physical robot has such a
mass matrix. :func:`mass_matrix_check` samples workspace poses (seeded,
within the poses of the robot's self-check: platform height +-0.15 m about
the home pose, roll and pitch within +-0.25 rad) and returns the least
eigenvalue and the pose where it occurs; :func:`physical_problem` says, in one
line, why a model file is refused (or None).

A model file may say ``allow_nonphysical = true``: it is then accepted, and
the run's summary carries the finding as a warning. A rigid-body mass matrix
``M - diag(J)`` that is indefinite (Model 1 of an identification may be) is
no reason by itself: the controller uses ``M`` with ``J``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["N_POSES", "MassMatrixCheck", "mass_matrix_check", "physical_problem", "allow_if_nonphysical", "model_geometry",
           "nonphysical_note"]

#: Workspace poses sampled (seeded), beside the home pose.
N_POSES = 64


@dataclass(frozen=True)
class MassMatrixCheck:
    """The least eigenvalue of a model's ``M(q)`` over sampled workspace poses.

    Attributes
    ----------
    least_eigenvalue : float
        kg (M maps slider accelerations in m/s^2 to forces in N).
    pose : tuple of float
        ``(z, roll, pitch)`` of the platform where it occurs (m, rad, rad).
    q : tuple of float
        The slider positions there (m).
    n_poses : int
    """

    least_eigenvalue: float
    pose: tuple[float, float, float]
    q: tuple[float, float, float]
    n_poses: int

    @property
    def positive_definite(self) -> bool:
        """True when ``M(q)`` is positive definite at every sampled pose."""
        return self.least_eigenvalue > 0.0

    def describe(self) -> str:
        """``least eigenvalue -812.3 kg at z=0.512 m, roll=0.11 rad, pitch=-0.2 rad``."""
        z, r, p = self.pose
        return (f"least eigenvalue {self.least_eigenvalue:.6g} kg at the pose z={z:.4g} m, roll={r:.4g} rad, "
                f"pitch={p:.4g} rad (of {self.n_poses} workspace poses)")


def mass_matrix_check(model, geometry, n_poses: int = N_POSES, seed: int = 0) -> MassMatrixCheck:
    """The least eigenvalue of ``model.mass_matrix`` (J included) over the home pose and ``n_poses`` seeded poses."""
    from workbench.robot.kinematics import home_configuration, inverse_kinematics

    rng = np.random.default_rng(seed)
    z0 = float(home_configuration(geometry).centroid[0, 2])
    z = np.concatenate([[z0], z0 + rng.uniform(-0.15, 0.15, n_poses)])
    roll = np.concatenate([[0.0], rng.uniform(-0.25, 0.25, n_poses)])
    pitch = np.concatenate([[0.0], rng.uniform(-0.25, 0.25, n_poses)])
    ik = inverse_kinematics(geometry, z, roll, pitch)
    m = model.mass_matrix(geometry, ik.q)
    m = 0.5 * (m + np.swapaxes(m, 1, 2))
    eig = np.linalg.eigvalsh(m)[:, 0]
    eig = np.where(np.isfinite(eig), eig, -np.inf)
    k = int(np.argmin(eig))
    return MassMatrixCheck(float(eig[k]), (float(z[k]), float(roll[k]), float(pitch[k])),
                           tuple(float(x) for x in np.atleast_2d(ik.q)[k]), len(z))


def physical_problem(model, geometry) -> tuple[str | None, MassMatrixCheck]:
    """(Why ``model`` is refused, or None; the check). Refused: ``M(q)`` not positive definite at a sampled pose,
    unless the model file says ``allow_nonphysical = true``."""
    check = mass_matrix_check(model, geometry)
    if check.positive_definite or getattr(model, "allow_nonphysical", False):
        return None, check
    return (f"a model whose mass matrix M(q), J included, is positive definite in the workspace; its "
            f"{check.describe()} (set allow_nonphysical = true in the file to run it anyway)"), check


def allow_if_nonphysical(model, geometry):
    """``model`` itself, or a copy with ``allow_nonphysical=True`` when its ``M(q)`` (J included) is indefinite.

    For the workbench's own identifications (``workbench study``): an
    identified model is the finding, and the study runs it whatever it is; the
    file then says so, and the run's summary carries the warning.
    """
    from dataclasses import replace

    check = mass_matrix_check(model, geometry)
    if check.positive_definite or model.allow_nonphysical:
        return model
    return replace(model, allow_nonphysical=True)


def model_geometry(model):
    """The geometry a model is checked in: its prototype's, else Prototype 1's (the three share one geometry)."""
    from workbench.errors import WorkbenchError
    from workbench.robot.prototype import load_prototype

    name = str(getattr(model, "prototype", "") or "")
    for spec in ((name.removeprefix("prototype") if name.removeprefix("prototype").isdigit() else name), 1):
        if spec == "":
            continue
        try:
            return load_prototype(spec).geometry
        except (WorkbenchError, OSError, ValueError):
            continue
    raise WorkbenchError("no prototype geometry to check the model in")  # pragma: no cover


def nonphysical_note(path) -> str | None:
    """For a model file that says ``allow_nonphysical = true`` and is indefinite: the warning a run's summary
    carries (one line naming the file and the least eigenvalue); None otherwise."""
    from workbench.errors import WorkbenchError
    from workbench.robot.dynamic_model import load_model

    try:
        model = load_model(path)
        if not model.allow_nonphysical:
            return None
        check = mass_matrix_check(model, model_geometry(model))
    except WorkbenchError:
        return None
    if check.positive_definite:
        return None
    return (f"model file {path}: M(q), J included, is not positive definite ({check.describe()}); "
            "run because the file says allow_nonphysical = true")
