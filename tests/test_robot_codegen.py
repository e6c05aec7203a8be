"""Generated straight-line code equals the numpy robot model (Python and C)."""

import ctypes
import shutil
import subprocess

import numpy as np
import pytest
from numpy.testing import assert_allclose

from workbench.robot.codegen import fk_step_program, model_terms_programs, regressor_program
from workbench.robot.sample import SampleModel
from workbench.robot.dynamics import coriolis_vector, gravity_vector, mass_matrix, parameter_vector, regressor
from workbench.robot.friction import smooth_sign
from workbench.robot.kinematics import inverse_kinematics

from conftest import random_task_poses


def _samples(g, n=40, seed=7):
    rng = np.random.default_rng(seed)
    cfg = inverse_kinematics(g, *random_task_poses(n, seed))
    return cfg, rng.uniform(-0.5, 0.5, (n, 3)), rng.uniform(-5, 5, (n, 3))


def test_generated_regressor_equals_numpy(proto1):
    # Same arithmetic on a different parametrisation (rod angles and 3x3 solves
    # against the 6x6 platform-twist solve): entries up to ~1e3 agree to
    # round-off, 1e-10 absolute.
    g = proto1.geometry
    cfg, dq, ddq = _samples(g)
    f = regressor_program(g).compile("w")
    want = regressor(g, cfg.q, dq, ddq, cfg)
    sg = smooth_sign(dq, 1e-3)
    got = np.array([f(*cfg.q[n], *cfg.phi[n], *dq[n], *ddq[n], *sg[n]) for n in range(len(dq))]).reshape(-1, 3, 79)
    assert_allclose(got, want, rtol=0, atol=1e-10)


def test_model_terms_programs_equal_numpy(proto1):
    g = proto1.geometry
    phi = parameter_vector(proto1)
    cols = [i for i in range(79) if phi[i] != 0]
    progs = {k: p.compile(k) for k, p in model_terms_programs(g, cols, phi[cols]).items()}
    cfg, dq, _ = _samples(g, 10)
    for n in range(10):
        base = (*cfg.q[n], *cfg.phi[n])
        assert_allclose(np.reshape(progs["M"](*base, 0, 0, 0), (3, 3)), mass_matrix(g, phi, cfg.q[n])[0], atol=1e-10)
        assert_allclose(progs["G"](*base, 0, 0, 0), gravity_vector(g, phi, cfg.q[n])[0], atol=1e-10)
        assert_allclose(progs["C"](*base, *dq[n], 0, 0, 0), coriolis_vector(g, phi, cfg.q[n], dq[n])[0], atol=1e-10)
    # folding the model in removes work: G needs no velocities, fewer operations than C
    counts = {k: p.count() for k, p in model_terms_programs(g, cols, phi[cols]).items()}
    assert counts["G"].multiplications < counts["C"].multiplications


def test_reduced_model_is_cheaper(proto1):
    g = proto1.geometry
    phi = parameter_vector(proto1)
    full = [i for i in range(79) if phi[i] != 0]
    # Most of the work is the platform's kinematics, which any platform term
    # needs; a model of platform terms only drops the rods' Newton-Euler terms,
    # and a model of the platform's mass alone needs no angular kinematics.
    big = regressor_program(g, full, phi[full]).count()
    platform = regressor_program(g, [20, 22, 29], phi[[20, 22, 29]]).count()  # m3, my3, Izz3
    mass_only = regressor_program(g, [20], phi[[20]]).count()
    assert mass_only.multiplications < platform.multiplications / 2 < big.multiplications / 2


def test_sample_model_matches_batched_model(proto1):
    g = proto1.geometry
    phi = parameter_vector(proto1)
    cols = [i for i in range(79) if phi[i] != 0]
    model = SampleModel(g, cols, phi[cols])
    path = inverse_kinematics(g, 0.9, np.linspace(0, 0.2, 50), np.linspace(0, -0.15, 50))
    dq, ddq = np.array([0.1, -0.2, 0.15]), np.array([1.0, 0.5, -2.0])
    for k in range(0, 50, 7):
        tau = model.forces(tuple(path.q[k]), tuple(dq), tuple(ddq))
        assert_allclose(model.phi, path.phi[k], atol=1e-12)
        assert_allclose(tau, regressor(g, path.q[k], dq, ddq)[0] @ phi, rtol=1e-12, atol=1e-9)


@pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")
def test_c_source_compiles_and_matches(proto1, tmp_path):
    # The same program as C: compiled with gcc -O2 (no -ffast-math, so the
    # operation order is kept) it agrees with the Python program to round-off.
    g = proto1.geometry
    phi = parameter_vector(proto1)
    cols = [i for i in range(79) if phi[i] != 0]
    prog = regressor_program(g, cols)
    fk = fk_step_program(g)
    src = "#include <math.h>\n" + prog.c_source("tau") + fk.c_source("fk_step")
    src += "void tau_api(const double *i, double *o) { tau(i, o); }\nvoid fk_api(const double *i, double *o) { fk_step(i, o); }\n"
    (tmp_path / "gen.c").write_text(src)
    subprocess.run(["gcc", "-O2", "-shared", "-fPIC", "-o", str(tmp_path / "gen.so"), str(tmp_path / "gen.c"), "-lm"], check=True)
    lib = ctypes.CDLL(str(tmp_path / "gen.so"))
    cfg, dq, ddq = _samples(g, 5)
    for n in range(5):
        args = np.array([*cfg.q[n], *cfg.phi[n], *dq[n], *ddq[n], *smooth_sign(dq[n], 1e-3), *phi[cols]])
        out = np.zeros(3)
        lib.tau_api(args.ctypes.data_as(ctypes.c_void_p), out.ctypes.data_as(ctypes.c_void_p))
        assert_allclose(out, prog.compile("t")(*args), rtol=1e-13, atol=1e-10)
        fk_out = np.zeros(6)
        fk_in = np.array([*cfg.q[n], *cfg.phi[n]])
        lib.fk_api(fk_in.ctypes.data_as(ctypes.c_void_p), fk_out.ctypes.data_as(ctypes.c_void_p))
        assert_allclose(fk_out[:3], cfg.phi[n], atol=1e-12)  # converged: the step stays put
        assert_allclose(fk_out[3:], 0.0, atol=1e-12)


def test_reference_forward_kinematics_shares_the_definitions_constants(proto1):
    """The batched numpy FK (the reference the generated code is tested against) uses the one definition's
    tolerance, iteration limit and level-pose rod angle: read from codegen, not copied."""
    import inspect

    from workbench.robot import codegen
    from workbench.robot.kinematics import forward_kinematics

    params = inspect.signature(forward_kinematics).parameters
    assert params["tol"].default is codegen.FK_TOLERANCE
    assert params["max_iter"].default is codegen.FK_MAX_ITERATIONS
    loop = codegen.fk_newton_loop(proto1.geometry)
    assert loop.max_iter == codegen.FK_MAX_ITERATIONS
    # from the level pose with the sliders at home, no Newton step is needed: the start is the home rod angle
    g = proto1.geometry
    cfg = forward_kinematics(g, np.full(3, g.home))
    assert_allclose(cfg.phi, codegen.home_rod_angle(g), rtol=0, atol=1e-12)  # converged pose: tolerance 1e-13 lm^2
