"""Every physical law, one definition, every backend: numpy, generated Python, native kernel, native FMU.

Each law is written once in Python, generic in its number type
(:mod:`workbench.robot.friction`, :mod:`workbench.robot.closed_form` with
:func:`workbench.robot.codegen.fk_newton_loop`, :mod:`workbench.control.laws`).
The reference here is that definition run on Python floats; every backend
is evaluated on the same inputs and compared with ``assert_allclose``.

Backends that run the traced program (generated Python, native kernel,
native FMU) do the reference's operations in its order: they agree exactly
(``rtol=0``, ``atol=0``). numpy runs the same definition on arrays, exact
too, except where it is a different algorithm: the batched forward
kinematics (its own Newton iteration from the level pose: measured
2.8e-16 rad, asserted at 1e-15 rad) and the batched model forces (another
summation order: measured 3.6e-12 N on forces of up to 2.7e3 N, that is
2.5e-15 of the largest force; asserted at 1e-14 of the largest force).

The native FMU evaluates what a controller needs: the regularised sign and
the linear friction (the model's ``Fc, Fv`` columns), forward kinematics
(through the PD+ forces at the pose it solved) and the three control laws.
The Stribeck and revolute Coulomb laws are not among its inputs' laws (it
refuses the prototype's own friction law), so those pairs are not cases.
"""

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from numpy.testing import assert_allclose

from workbench.control.laws import control_forces, pd_forces
from workbench.control.spec import ControllerSpec
from workbench.fmu.native_build import law_program, write_native_controller
from workbench.robot import closed_form as cf
from workbench.robot import dynamics as dyn
from workbench.robot import friction as fr
from workbench.robot import kernels as native
from workbench.robot.codegen import fk_newton_loop, fk_step_program, regressor_program
from workbench.robot.kinematics import forward_kinematics
from workbench.robot.dynamic_model import DynamicModel, true_model
from workbench.robot.newton import NewtonLoop
from workbench.robot.numbers import FLOAT, NUMPY
from workbench.robot.prototype import load_prototype
from workbench.robot.tracer import Tape

SPEEDS = (-0.3, -1e-2, -5e-4, 0.0, 2e-4, 1e-3, 5e-3, 0.3)  # inside and beyond the regularisation zone
P1, P3 = load_prototype(1), load_prototype(3)
GEOMETRY = P1.geometry
# a jump between two steps inside the stroke where Newton from the first pose's angles does not
# converge and the retry from the level pose does (test_fk_fallback_case_is_one checks both)
Q_FROM = (0.49816146105041215, 0.05765536289658996, 0.38316982077644424)
Q_TO = (0.48913294710439564, 0.12940252275034292, 0.35680206253302493)
POSES = ((0.25, 0.25, 0.25), (0.27, 0.22, 0.26), (0.3, 0.31, 0.2), Q_TO)
GAINS = {"pd": (2.5e5, 2.5e4), "pdplus": (2.5e5, 2.5e4), "computed_torque": (900.0, 60.0)}


def _friction_laws():
    f, r, e = P3.friction, P3.revolute_friction, P3.friction.smoothing_velocity
    lin = P1.friction
    return {
        "smooth_sign": (lambda v, ops, j: fr.smooth_sign(v, e, ops)),
        "linear_friction": (lambda v, ops, j: fr.linear_friction(v, lin.Fc[j], lin.Fv[j], lin.smoothing_velocity, ops)),
        "stribeck_friction": (lambda v, ops, j: fr.stribeck_friction(v, f.Fc[j], f.Fv[j], f.Fs[j], f.vs[j], f.ds[j], e, ops)),
        "revolute_coulomb": (lambda v, ops, j: fr.revolute_coulomb(v, r.Fr[j], r.smoothing_velocity, ops)),
    }


FRICTION = _friction_laws()
LAWS = (*FRICTION, "fk", "fk_fallback", "pd", "pdplus", "computed_torque")
NO_FMU_FORM = {"stribeck_friction", "revolute_coulomb"}
CASES = [(law, b) for law in LAWS for b in ("numpy", "python", "kernel", "fmu")
         if not (b == "fmu" and law in NO_FMU_FORM)]


@pytest.fixture(autouse=True)
def _native_on(tmp_path, monkeypatch):
    monkeypatch.setenv("WORKBENCH_CACHE", str(tmp_path))
    native.set_native(True)
    yield
    native.set_native(None)


# -- the native FMU -----------------------------------------------------------------------------------


class _FMU:
    """One native controller FMU instance, stepped with the 15 inputs."""

    def __init__(self, path, params=None, strings=None):
        md = read_model_description(str(path))
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)),
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName="law")
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.fmu.instantiate()
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        for name, value in (params or {}).items():
            self.fmu.setReal([self.vr[name]], [value])
        for name, value in (strings or {}).items():
            self.fmu.setString([self.vr[name]], [value])
        self.fmu.exitInitializationMode()
        self.t = 0.0

    def step(self, q, dq, qd, dqd, ddqd):
        names = [f"{n}{i}" for n in ("q", "dq", "qd", "dqd", "ddqd") for i in (1, 2, 3)]
        self.fmu.setReal([self.vr[n] for n in names], [*q, *dq, *qd, *dqd, *ddqd])
        self.fmu.doStep(currentCommunicationPoint=self.t, communicationStepSize=1e-3)  # raises unless OK
        self.t += 1e-3
        return tuple(self.fmu.getReal([self.vr["tau1"], self.vr["tau2"], self.vr["tau3"]]))

    def close(self):
        self.fmu.terminate()
        self.fmu.freeInstance()


def _friction_model():
    names = dyn.PARAMETER_NAMES[73:79]
    f = P1.friction
    values = np.array([v for j in range(3) for v in (f.Fc[j], f.Fv[j])])
    return DynamicModel(name="friction", kind="test", keys=tuple(names), columns=tuple(names), values=values,
                        std=None, combinations=tuple({n: 1.0} for n in names),
                        smoothing_velocity=f.smoothing_velocity)


@pytest.fixture(scope="module")
def friction_fmu(tmp_path_factory):
    spec = ControllerSpec("pdplus", 1.0, 1.0, _friction_model(), "model")
    return write_native_controller(spec, GEOMETRY, tmp_path_factory.mktemp("fmu") / "friction.fmu")


@pytest.fixture(scope="module")
def model_fmu(tmp_path_factory):
    spec = ControllerSpec("pdplus", *GAINS["pdplus"], true_model(P1), "model")
    return write_native_controller(spec, GEOMETRY, tmp_path_factory.mktemp("fmu") / "model.fmu")


# -- evaluation of each law ---------------------------------------------------------------------------


def _traced_friction(law):
    """One program per joint's parameters: input ``v``, output the law."""
    programs = []
    for j in range(3):
        tape = Tape()
        v = tape.input("v")
        programs.append(tape.program([FRICTION[law](v, tape, j)], [v]))
    return programs


def _friction(law, backend, request):
    v = np.array([SPEEDS] * 3).T  # (n, 3): every speed at every joint
    if backend == "numpy":
        return np.column_stack([FRICTION[law](v[:, j], NUMPY, j) for j in range(3)])
    if backend in ("python", "kernel"):
        programs = _traced_friction(law)
        if backend == "python":
            fns = [p.compile(f"law{j}") for j, p in enumerate(programs)]
        else:
            fns = [native.native_kernel(p, f"law{j}").caller() for j, p in enumerate(programs)]
        return np.array([[fns[j](x[j])[0] for j in range(3)] for x in v])
    # the FMU: PD+ of a model of only the friction columns at q = qd, dq = dqd, ddqd = 0 is F(dq)
    params = {}
    if law == "smooth_sign":  # Fc = 1, Fv = 0: the sign itself
        params = {f"theta_{k}": (1.0 if k.startswith("Fc") else 0.0) for k in dyn.PARAMETER_NAMES[73:79]}
        params["smoothing_velocity"] = P3.friction.smoothing_velocity
    fmu = _FMU(request.getfixturevalue("friction_fmu"), params)
    q = (0.25, 0.25, 0.25)
    out = np.array([fmu.step(q, tuple(x), q, tuple(x), (0.0, 0.0, 0.0)) for x in v])
    fmu.close()
    return out


def _reference_friction(law):
    v = np.array([SPEEDS] * 3).T
    return np.array([[FRICTION[law](float(x[j]), FLOAT, j) for j in range(3)] for x in v])


def _float_step(c):
    def step(q0, q1, q2, x0, x1, x2):
        new, res = cf.fk_newton_step(c, (q0, q1, q2), (x0, x1, x2))
        return (*new, *res)
    return step


def _fk_reference(q, start):
    loop = fk_newton_loop(GEOMETRY)
    return loop.compile(_float_step(cf.constants(GEOMETRY)), "fk_float")(*q, *start)


def _fk_case(law):
    home = fk_newton_loop(GEOMETRY).fallback
    if law == "fk":
        return [(q, home) for q in POSES]
    return [(Q_TO, _fk_reference(Q_FROM, home)[:3])]


def _pdplus_gravity(phi, q):
    """PD+ at rest on the reference (q = qd, zero velocities and acceleration): the model's G(q) at ``phi``."""
    values = [float(v) for v in true_model(P1).values]
    program = law_program(GEOMETRY, "pdplus", list(true_model(P1).column_indices))
    zero = (0.0, 0.0, 0.0)
    return program.compile("law")(*q, *zero, *q, *zero, *zero, *GAINS["pdplus"][:1] * 3, *GAINS["pdplus"][1:] * 3,
                                  P1.friction.smoothing_velocity, *phi, *values)


def _fk(law, backend, request):
    loop = fk_newton_loop(GEOMETRY)
    cases = _fk_case(law)
    if backend == "numpy":  # the batched solver from the level pose (where the fallback starts)
        return np.array([forward_kinematics(GEOMETRY, np.array(q)).phi[0] for q, _ in cases])
    if backend == "python":
        solve = loop.compile(fk_step_program(GEOMETRY).compile("step"), "fk")
        return np.array([solve(*q, *s)[:3] for q, s in cases])
    if backend == "kernel":
        source = "#include <math.h>\n" + loop.c_source("fk") + "void fk_solve(const double *i, double *o) { fk(i, o); }\n"
        solve = native.compile_kernel(source, "fk_solve", 6, 4).caller()
        return np.array([solve(*q, *s)[:3] for q, s in cases])
    # the FMU solves FK inside PD+; compared through the forces at the angles it found
    fmu = _FMU(request.getfixturevalue("model_fmu"), strings={"friction_compensation": "none"})
    zero = (0.0, 0.0, 0.0)
    out = []
    if law == "fk_fallback":
        fmu.step(Q_FROM, zero, Q_FROM, zero, zero)  # the warm start: the first pose's angles
    for q, _ in cases:
        out.append(fmu.step(q, zero, q, zero, zero))
    fmu.close()
    return np.array(out)


def _controller_inputs():
    rng = np.random.default_rng(4)
    rows = []
    for q in POSES[:3]:
        qd = tuple(float(v) for v in np.add(q, rng.normal(0.0, 1e-4, 3)))
        rows.append((q, tuple(rng.normal(0.0, 0.05, 3)), qd, tuple(rng.normal(0.0, 0.05, 3)),
                     tuple(rng.normal(0.0, 1.0, 3))))
    return [tuple(tuple(float(x) for x in a) for a in row) for row in rows]


def _control(law, backend, request):
    kp, kd = ((GAINS[law][0],) * 3, (GAINS[law][1],) * 3)
    model = true_model(P1)
    rows = _controller_inputs()
    if backend == "numpy":
        out = []
        for q, dq, qd, dqd, ddqd in rows:
            pd = pd_forces(np.array(kp), np.array(kd), np.array(q), np.array(dq), np.array(qd), np.array(dqd))
            out.append(control_forces(law, pd, np.array(ddqd),
                                      lambda ddq: model.forces(GEOMETRY, np.array(q), np.array(dq), np.array(ddq))[0]))
        return np.array(out, dtype=float)
    if backend == "fmu":
        fmu = _FMU(request.getfixturevalue("model_fmu"), {**{f"Kp{i}": kp[0] for i in (1, 2, 3)},
                                                         **{f"Kd{i}": kd[0] for i in (1, 2, 3)}}, {"variant": law})
        out = np.array([fmu.step(*row) for row in rows])
        fmu.close()
        return out
    program = law_program(GEOMETRY, law, list(model.column_indices))
    fn = program.compile("law") if backend == "python" else native.native_kernel(program, f"law_{law}").caller()
    values = [float(v) for v in model.values]
    return np.array([fn(*q, *dq, *qd, *dqd, *ddqd, *kp, *kd, model.smoothing_velocity, *phi, *values)
                     for (q, dq, qd, dqd, ddqd), phi in zip(rows, _phi_chain([r[0] for r in rows]))])


def _phi_chain(qs):
    """Rod angles as the FMU finds them: from the level pose at its start inputs, then warm-started step to step."""
    home = fk_newton_loop(GEOMETRY).fallback
    prev = _fk_reference((GEOMETRY.home,) * 3, home)[:3]
    out = []
    for q in qs:
        prev = _fk_reference(q, prev)[:3]
        out.append(prev)
    return out


def _control_reference(law):
    """The laws on floats: pd_forces, control_forces, and the model's forces with its values as inputs."""
    model = true_model(P1)
    kp, kd = ((GAINS[law][0],) * 3, (GAINS[law][1],) * 3)
    forces = regressor_program(GEOMETRY, list(model.column_indices)).compile("forces")
    values = [float(v) for v in model.values]
    rows = _controller_inputs()
    out = []
    for (q, dq, qd, dqd, ddqd), phi in zip(rows, _phi_chain([r[0] for r in rows])):
        sg = [fr.smooth_sign(v, model.smoothing_velocity, FLOAT) for v in dq]
        pd = pd_forces(kp, kd, q, dq, qd, dqd)
        out.append(control_forces(law, pd, ddqd, lambda ddq: forces(*q, *phi, *dq, *ddq, *sg, *values)))
    return np.array(out)


@pytest.mark.parametrize("law, backend", CASES)
def test_law_backends_agree(law, backend, request):
    if law in FRICTION:
        got, want = _friction(law, backend, request), _reference_friction(law)
        assert_allclose(got, want, rtol=0, atol=0)
    elif law in ("fk", "fk_fallback"):
        cases = _fk_case(law)
        ref = [_fk_reference(q, s) for q, s in cases]
        assert all(r[3] > 0 for r in ref)
        want = np.array([r[:3] for r in ref])
        got = _fk(law, backend, request)
        if backend == "fmu":  # the FMU's warm starts: from its start pose, then step to step
            chain = _phi_chain([q for q, _ in cases]) if law == "fk" else [r[:3] for r in ref]
            want = np.array([_pdplus_gravity(phi, q) for phi, (q, _) in zip(chain, cases)])
            assert_allclose(got, want, rtol=0, atol=0)
        elif backend == "numpy":  # another Newton iteration: round-off apart (see the module docstring)
            assert_allclose(got, want, rtol=0, atol=1e-15)
        else:
            assert_allclose(got, want, rtol=0, atol=0)
    else:
        got, want = _control(law, backend, request), _control_reference(law)
        if backend == "numpy" and law != "pd":  # batched model forces: another summation order
            assert_allclose(got, want, rtol=0, atol=1e-14 * np.abs(want).max())
        else:
            assert_allclose(got, want, rtol=0, atol=0)


def test_fk_fallback_case_is_one():
    """From the first pose's angles Newton does not converge at the second pose; from the level pose it does."""
    loop = fk_newton_loop(GEOMETRY)
    step = _float_step(cf.constants(GEOMETRY))
    start = _fk_reference(Q_FROM, loop.fallback)
    assert start[3] > 0
    without_retry = NewtonLoop(loop.step, loop.threshold, loop.max_iter, loop.bound, None).compile(step, "once")
    assert without_retry(*Q_TO, *start[:3])[3] == 0.0
    assert _fk_reference(Q_TO, start[:3])[3] > 0
