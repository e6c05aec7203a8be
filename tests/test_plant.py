"""Tests of the Exudyn plant: structure, kinematics, statics, energy and faults."""

import math

import numpy as np
import pytest

from workbench.errors import WorkbenchError, WorkspaceError
from workbench.plant import Plant, PlantError, PlantInputError, PlantOptions
from workbench.robot import dynamics as dyn
from workbench.robot import friction as fr
from workbench.robot import kinematics as kin
from workbench.robot import load_prototype
from workbench.plant.exudyn_import import exudyn_module, load_exudyn

# a required dependency: a broken install fails, it does not skip; imported as the plant imports it (the
# fast module where the CPU has AVX2), so that the tests in this process run on the plant's default module
load_exudyn()


@pytest.fixture(scope="module")
def p1():
    return load_prototype(1)


@pytest.mark.parametrize("n", [1, 2, 3])
def test_three_dof_no_redundant_constraints(n):
    plant = Plant(load_prototype(n))
    plant.reset()
    dof = plant.degrees_of_freedom()
    assert dof["degreeOfFreedom"] == 3
    assert dof["redundantConstraints"] == 0
    assert plant.friction_mechanism == "builtin"


def test_starts_at_rest_at_its_pose(p1):
    plant = Plant(p1)
    out = plant.reset(pose=(0.92, 0.05, -0.04))
    ik = kin.inverse_kinematics(p1.geometry, 0.92, 0.05, -0.04)
    # The initial coordinates come straight from the IK (solved to 1e-14).
    assert np.allclose(out.q, ik.q[0], atol=1e-12)
    assert np.allclose(out.pose, ik.pose[0], atol=1e-12)
    assert np.all(out.dq == 0.0) and out.t == 0.0


def test_bodies_follow_geometry_frames(p1):
    """Every Exudyn body frame equals geometry.py's frame of the same body (exact construction)."""
    plant = Plant(p1.without_friction())
    plant.reset(q0=[0.22, 0.27, 0.25])
    for _ in range(50):
        out = plant.step([150.0, 110.0, 130.0], 2e-3)
    fk = kin.forward_kinematics(p1.geometry, out.q)
    origins, rotations = fk.body_frames(p1.geometry)
    states = plant.body_states()
    # FK is solved to 1e-13 relative; the plant's constraints hold to Newton's tolerance.
    assert np.abs(states.origins - origins[0]).max() < 1e-9
    assert np.abs(states.rotations - rotations[0]).max() < 1e-9


def test_platform_pose_equals_forward_kinematics(p1):
    """Plant pose vs FK of the plant's own q to 1e-9 along a driven motion.

    The spherical-joint constraints are solved by Newton to ~1e-12 m, FK to
    1e-13 relative: 1e-9 leaves room for neither to matter.
    """
    plant = Plant(p1)
    out = plant.reset()
    g = p1.geometry
    worst = 0.0
    for k in range(400):
        t = out.t
        qd = g.home + 0.05 * np.sin(2 * np.pi * 1.5 * t + np.array([0.0, 2.0, 4.0]))
        tau = 2.5e5 * (qd - out.q) - 2.5e3 * out.dq + 130.0
        out = plant.step(tau, 1e-3)
        if k % 20 == 19:
            fk = kin.forward_kinematics(g, out.q)
            worst = max(worst, np.abs(fk.pose[0] - out.pose).max())
    assert worst < 1e-9


@pytest.mark.parametrize("q0", [[0.25, 0.25, 0.25], [0.2, 0.3, 0.26], [0.33, 0.21, 0.18], [0.15, 0.15, 0.35]])
def test_statics_equal_gravity_vector(p1, q0):
    """Holding the sliders still, the forces equal G(q) and sum to the weight, to 1e-6 relative.

    A stiff PD with gravity feedforward holds the pose until the motion has
    died out; the held force is then the plant's own static force. Both
    models are exact; what is left is the Newton tolerance (1e-8 relative on
    the residual) and the PD's settling, both far below 1e-6.
    """
    p = p1.without_friction()
    q0 = np.array(q0)
    plant = Plant(p)
    out = plant.reset(q0=q0)
    g_model = dyn.gravity_vector(p.geometry, dyn.parameter_vector(p), q0)[0]
    for _ in range(1500):
        tau = g_model + 2.5e5 * (q0 - out.q) - 2.5e4 * out.dq
        out = plant.step(tau, 1e-3)
    assert np.abs(out.q - q0).max() < 1e-12
    assert np.abs(tau - g_model).max() < 1e-6 * np.abs(g_model).max()
    assert abs(tau.sum() - 385.435) < 1e-6 * 385.435 + 5e-4  # 385.435 is Table III's weight rounded to 1 mN
    assert abs(tau.sum() - p.total_weight) < 1e-6 * p.total_weight


def _energy(plant: Plant, p, q0, tau):
    """Kinetic + potential energy of the bodies and actuators, minus the work of constant forces."""
    s = plant.body_states()
    out = plant.outputs()
    bodies = [p.slider, p.rod, p.platform, p.slider, p.rod, p.slider, p.rod]
    e = 0.0
    for b, body in enumerate(bodies):
        r = s.rotations[b]
        c = r @ np.asarray(body.com)
        v_c = s.velocities[b] + np.cross(s.angular_velocities[b], c)
        w = s.angular_velocities[b]
        i_world = r @ body.inertia_matrix @ r.T
        e += 0.5 * body.mass * v_c @ v_c + 0.5 * w @ i_world @ w
        e += body.mass * p.geometry.gravity * (s.origins[b, 2] + c[2])
    e += 0.5 * np.sum(np.asarray(p.J) * out.dq**2)
    return e - np.dot(tau, out.q - q0)


def test_energy_is_conserved_without_friction(p1):
    """Frictionless, constant forces, 2 s: total energy constant to 1e-6 of the kinetic energy reached.

    With spectral radius 1 generalized-alpha is the trapezoidal rule, which
    conserves energy up to the Newton tolerance (here 1e-10) and an O(h^2)
    error in the work of the constraint forces. Measured: |dE| / KE_max about
    5e-8 for this run (and shrinking 16-fold for a 4 times smaller step, so it
    is the integrator's O(h^2), not a modelling error); the bound 1e-6 leaves a
    factor 20. A wrong inertia or weight anywhere would show as a drift of the
    order of KE itself.
    """
    p = p1.without_friction()
    q0 = np.array([0.25, 0.25, 0.25])
    plant = Plant(p, PlantOptions(spectral_radius=1.0, newton_relative_tolerance=1e-10))
    out = plant.reset(q0=q0)
    tau = dyn.gravity_vector(p.geometry, dyn.parameter_vector(p), q0)[0] + np.array([8.0, -5.0, 3.0])
    e0 = _energy(plant, p, q0, tau)
    drift, kinetic = 0.0, 0.0
    for k in range(2000):
        out = plant.step(tau, 1e-3)
        if k % 50 == 49:
            drift = max(drift, abs(_energy(plant, p, q0, tau) - e0))
            kinetic = max(kinetic, 0.5 * np.sum(np.asarray(p.J) * out.dq**2))
    assert np.abs(out.q - q0).max() > 0.05  # it really moved
    assert kinetic > 1.0  # J
    assert drift < 1e-6 * kinetic, (drift, kinetic)


def test_friction_connector_reproduces_friction_module():
    """Exudyn's built-in connector law equals friction.py to rounding, for every prototype.

    The connector force is read from Exudyn at given joint speeds around and
    far from the regularisation zone; the two laws are algebraically equal, so
    the tolerance is a few ulps of forces of ~1e3 N.
    """
    import exudyn as exu

    speeds = [-0.3, -0.02, -1.2e-3, -1e-3, -4e-4, 0.0, 3e-4, 9.9e-4, 1e-3, 2e-3, 0.0213, 0.4]
    for n in (1, 2, 3):
        p = load_prototype(n)
        plant = Plant(p)
        plant.reset()
        model = plant.exudyn_model
        mbs = model.mbs
        for v in speeds:
            vel = np.zeros(mbs.systemData.GetODE2Coordinates_t().size)
            vel[model.friction_coordinates] = v  # every slider and revolute coordinate at speed v
            mbs.systemData.SetODE2Coordinates_t(vel, exu.ConfigurationType.Current)
            got = [mbs.GetObjectOutput(c, exu.OutputVariableType.Force) for c in model.friction_connectors]
            want = list(fr.prismatic_friction(p.friction, np.full(3, v)))
            if p.revolute_friction is not None:
                want += list(fr.revolute_friction(p.revolute_friction, np.full(3, v)))
            assert np.allclose(got, want, rtol=1e-12, atol=1e-9), (n, v, got, want)


def test_python_friction_gives_the_same_motion():
    """The Python user-function fallback and the built-in law give the same trajectory (to 1e-10 m)."""
    p = load_prototype(3)
    outs = []
    for python in (False, True):
        plant = Plant(p, PlantOptions(python_friction=python))
        out = plant.reset()
        assert plant.friction_mechanism == ("python" if python else "builtin")
        for k in range(200):
            out = plant.step(400.0 * np.sin(2 * np.pi * 3 * out.t + np.array([0.0, 1.0, 2.0])) + 130.0, 1e-3)
        outs.append(out)
    assert np.abs(outs[0].q - outs[1].q).max() < 1e-10


def test_communication_step_and_internal_step(p1):
    """h = 4 internal steps in one call equals 4 calls of one internal step (same solver steps)."""
    a, b = Plant(p1), Plant(p1)
    oa, ob = a.reset(), b.reset()
    for _ in range(25):
        oa = a.step([200.0, 100.0, 150.0], 4e-3)
        for _ in range(4):
            ob = b.step([200.0, 100.0, 150.0], 1e-3)
    assert abs(oa.t - ob.t) < 1e-12
    assert np.abs(oa.q - ob.q).max() < 1e-10


def test_bad_inputs_raise_workbench_errors(p1):
    plant = Plant(p1)
    with pytest.raises(WorkbenchError, match="reset"):
        plant.step([0.0, 0.0, 0.0], 1e-3)
    plant.reset()
    with pytest.raises(PlantError, match="after the first step"):
        plant.mass_matrix()  # the solver starts with the first forces
    with pytest.raises(PlantInputError, match="finite"):
        plant.step([math.nan, 0.0, 0.0], 1e-3)
    with pytest.raises(PlantInputError, match="finite"):
        plant.step([math.inf, 0.0, 0.0], 1e-3)
    with pytest.raises(PlantInputError, match="step"):
        plant.step([0.0, 0.0, 0.0], -1e-3)  # a step of zero is allowed (tests/test_plant_steps.py)
    with pytest.raises(PlantInputError, match="step"):
        plant.step([0.0, 0.0, 0.0], math.nan)
    with pytest.raises(WorkspaceError):
        plant.reset(pose=(1.5, 0.0, 0.0))  # rods are too short for that height
    with pytest.raises(WorkspaceError):
        plant.reset(q0=[0.25, 0.25, 0.7])  # past the stroke
    with pytest.raises(WorkbenchError):
        PlantOptions(internal_step=-1.0)


def test_absurd_forces_fail_cleanly(p1):
    """Absurd forces end in a WorkbenchError (stroke left or no convergence), and the plant refuses to go on."""
    plant = Plant(p1)
    plant.reset()
    with pytest.raises(WorkbenchError, match="stroke|converge|non-finite"):
        for _ in range(10):
            plant.step([1e12, -1e12, 1e12], 1e-3)
    with pytest.raises(WorkbenchError, match="reset"):
        plant.step([0.0, 0.0, 0.0], 1e-3)
    plant.reset()  # and it can start again
    assert plant.step([130.0, 130.0, 130.0], 1e-3).t == pytest.approx(1e-3)


def _stiff_pd_final_output(prototype, options: PlantOptions, steps: int = 300):
    """The plant's output after ``steps`` 1 ms steps of a stiff PD loop around a 2 Hz motion of the legs."""
    plant = Plant(prototype, options)
    out = plant.reset()
    g = prototype.geometry
    for _ in range(steps):
        qd = g.home + 0.04 * np.sin(2 * np.pi * 2.0 * out.t + np.array([0.0, 2.1, 4.2]))
        out = plant.step(2.5e5 * (qd - out.q) - 2.5e4 * out.dq + 130.0, 1e-3)
    return out


@pytest.mark.parametrize("n", [1, 3])
def test_kept_jacobian_gives_the_same_motion(n):
    """Keeping the Newton Jacobian across steps (the default) vs a new one every step: same motion.

    Both iterate to the same Newton tolerance, so they differ only by that
    tolerance's effect on the state: measured 3e-12 m in q and 2-4e-7 m/s^2
    in ddq (accelerations of several m/s^2, i.e. the relative Newton tolerance
    1e-8 on forces of ~1e3 N) after 300 steps of a stiff PD loop; the bounds
    leave a factor of ~30.
    """
    p = load_prototype(n)
    outs = [_stiff_pd_final_output(p, PlantOptions(jacobian_max_age=age)) for age in (1, 20)]
    dq_err = np.abs(outs[0].q - outs[1].q).max()
    ddq_err = np.abs(outs[0].ddq - outs[1].ddq).max()
    print(f"\nprototype {n}: |dq| {dq_err:.2e} m, |dddq| {ddq_err:.2e} m/s^2")
    assert dq_err < 1e-10
    assert ddq_err < 1e-5


@pytest.mark.parametrize("solver", ["EigenSparse", "EXUdense"])
def test_linear_solvers_give_the_same_motion(solver):
    """Another linear solver of the Newton iteration than the default (Eigen's dense LU): same motion.

    Each solve is exact to rounding and Newton iterates to the same tolerance, so the states differ
    by that tolerance's effect (as with a kept Jacobian above): measured 2-6e-16 m in q and 3e-13 m/s
    in dq after 300 steps of a stiff PD loop (Prototype 3); the bounds leave a factor of ~30.
    """
    p = load_prototype(3)
    outs = [_stiff_pd_final_output(p, PlantOptions(linear_solver=name)) for name in ("EigenDense", solver)]
    q_err = np.abs(outs[0].q - outs[1].q).max()
    dq_err = np.abs(outs[0].dq - outs[1].dq).max()
    print(f"\n{solver}: |q| {q_err:.2e} m, |dq| {dq_err:.2e} m/s")
    assert q_err < 2e-14
    assert dq_err < 1e-11


def test_unknown_linear_solver_is_refused():
    with pytest.raises(PlantInputError, match="linear_solver: expected one of EigenDense, EXUdense, EigenSparse"):
        PlantOptions(linear_solver="LAPACK")


def test_advance_and_lean_reads_equal_step_outputs():
    """Plant.advance + slider_states/pose (the plant FMU's path) give step()'s outputs exactly."""
    p = load_prototype(3)
    a, b = Plant(p), Plant(p)
    a.reset(pose=(0.95, 0.02, -0.03))
    b.reset(pose=(0.95, 0.02, -0.03))
    for k in range(40):
        tau = [130.0 + 20.0 * k, 140.0 - 5.0 * k, 125.0]
        out = a.step(tau, 1e-3)
        b.advance(*tau, 1e-3)
        q1, q2, q3, dq1, dq2, dq3 = b.slider_states()
        # the same floats: both read the same solver state through the same arithmetic
        assert out.q.tolist() == [q1, q2, q3] and out.dq.tolist() == [dq1, dq2, dq3]
        assert out.pose.tolist() == list(b.pose())
        assert out.tau.tolist() == list(b.applied_forces)


def test_leaving_the_stroke_names_the_slider(p1):
    """A slider pushed up past the stroke end stops the plant with an error naming it."""
    plant = Plant(p1.without_friction())
    plant.reset()
    with pytest.raises(WorkspaceError, match=r"slider position q2 = .* is outside the stroke \[0, 0.5\] m"):
        for _ in range(3000):
            plant.step([130.0, 2000.0, 130.0], 1e-3)  # slider 2 accelerates up; the others roughly hold
    with pytest.raises(WorkbenchError, match="slider 2 left its stroke"):
        plant.step([130.0, 130.0, 130.0], 1e-3)


_WHICH_MODULE = ("from workbench.plant import Plant; from workbench.robot import load_prototype; "
                 "from workbench.plant.exudyn_import import exudyn_module; "
                 "Plant(load_prototype(1)).reset(); print(exudyn_module())")


def _cpu_has_avx2() -> bool:
    with open("/proc/cpuinfo") as f:
        return any("avx2" in line.split() for line in f if line.startswith("flags"))


@pytest.mark.parametrize("choice, expected", [("checked", "exudynCPP"), ("fast", None), ("", None)])
def test_exudyn_module_choice(choice, expected):
    # WORKBENCH_EXUDYN chooses Exudyn's compiled module in a process that has not imported it yet; the
    # default is the fast one, which Exudyn itself loads only where the CPU reports AVX2
    import os
    import subprocess
    import sys

    env = {**os.environ, "WORKBENCH_EXUDYN": choice}
    env.pop("EXUDYN_MODULE", None)
    proc = subprocess.run([sys.executable, "-c", _WHICH_MODULE], capture_output=True, text=True, env=env, timeout=120)
    assert proc.returncode == 0, proc.stderr
    if expected is None:
        expected = "exudynCPPfast" if _cpu_has_avx2() else "exudynCPP"
    # the module's name is the only line: what Exudyn prints on import is not the caller's output
    assert proc.stdout.splitlines() == [expected]


def test_exudyn_module_of_this_process_and_a_bad_choice():
    import os
    import subprocess
    import sys

    # this process loaded Exudyn through load_exudyn at the top of this file, as its environment chose
    checked = os.environ.get("WORKBENCH_EXUDYN", "").strip().lower() == "checked" or not _cpu_has_avx2()
    assert exudyn_module() == ("exudynCPP" if checked else "exudynCPPfast")
    env = {**os.environ, "WORKBENCH_EXUDYN": "quick"}
    env.pop("EXUDYN_MODULE", None)
    proc = subprocess.run([sys.executable, "-c", _WHICH_MODULE], capture_output=True, text=True, env=env, timeout=120)
    assert proc.returncode != 0
    assert "environment variable WORKBENCH_EXUDYN='quick': expected one of fast, checked" in proc.stderr


_IMPORTED_FIRST = """
import os, subprocess, sys
import exudyn  # the caller's own import, before the plant: Exudyn's checked module
from workbench.plant import Plant
from workbench.robot import load_prototype
Plant(load_prototype(1)).reset()
child = subprocess.run([sys.executable, "-c", sys.argv[1]], capture_output=True, text=True)
print(exudyn._compiledModuleName, os.environ.get("WORKBENCH_EXUDYN"), child.stdout.strip())
"""


def test_child_processes_load_the_module_this_process_runs():
    # a program that imported Exudyn itself runs the checked module; its workers and isolated FMUs
    # must too, or the same run would differ in the last bits between in-process and isolated modes
    import os
    import subprocess
    import sys

    env = dict(os.environ)
    env.pop("WORKBENCH_EXUDYN", None)
    env.pop("EXUDYN_MODULE", None)
    proc = subprocess.run([sys.executable, "-c", _IMPORTED_FIRST, _WHICH_MODULE], capture_output=True, text=True,
                          env=env, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["exudynCPP", "checked", "exudynCPP"]
