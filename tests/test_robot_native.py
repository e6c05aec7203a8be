"""Native kernels of generated programs: same results as the Python functions, bit for bit; clean fallback."""

import contextlib
import os
import random
import shutil

import numpy as np
import pytest

from workbench.robot import codegen as cg
from workbench.robot import load_prototype
from workbench.robot import kernels as native
from workbench.robot.dynamic_model import true_model
from workbench.robot.sample import SampleModel, fk_solver

needs_cc = pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler on PATH")


def _programs():
    p = load_prototype(3)
    phi = true_model(p).equivalent_vector()
    cols = [i for i in range(73) if phi[i] != 0.0]
    return {
        "model_forces": cg.regressor_program(p.geometry, cols, [float(phi[i]) for i in cols]),
        "fk_step": cg.fk_step_program(p.geometry),
        "rod_jacobian": cg.rod_jacobian_program(p.geometry),
    }


@pytest.fixture(scope="module")
def programs():
    return _programs()


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("WORKBENCH_CACHE", str(tmp_path))
    monkeypatch.setenv("WORKBENCH_NATIVE", "1")  # switched on explicitly
    return tmp_path


@needs_cc
@pytest.mark.parametrize("name", ["model_forces", "fk_step", "rod_jacobian"])
def test_native_kernel_equals_python_bit_for_bit(programs, cache, name):
    program = programs[name]
    kernel = native.native_kernel(program, name)
    assert kernel is not None
    assert kernel.path.parent == cache / "kernels"
    fast, python = kernel.caller(), program.compile(name)
    rng = random.Random(7)  # seeded: the same samples every run
    n = len(program.input_names)
    for _ in range(500):
        x = [rng.uniform(-1.0, 1.0) for _ in range(n)]
        # Exact equality, not a tolerance: the C code performs the same IEEE
        # operations in the same order (no contraction into FMA, no fast-math).
        assert fast(*x) == python(*x)


@needs_cc
def test_native_kernel_is_compiled_once(programs, cache):
    program = programs["rod_jacobian"]
    first = native.native_kernel(program, "rod_jacobian")
    mtime = first.path.stat().st_mtime_ns
    again = native.native_kernel(program, "rod_jacobian")
    assert again.path == first.path and again.path.stat().st_mtime_ns == mtime
    assert len(list((cache / "kernels").glob("*.so"))) == 1


def test_switched_off_or_no_compiler_gives_none(programs, cache, monkeypatch):
    monkeypatch.setenv("WORKBENCH_NATIVE", "0")
    assert not native.native_enabled()
    assert native.native_kernel(programs["fk_step"], "fk_step") is None
    monkeypatch.delenv("WORKBENCH_NATIVE")  # not asked for: off, compiler or not
    assert not native.native_enabled()
    assert native.native_kernel(programs["fk_step"], "fk_step") is None
    try:
        native.set_native(False)  # off for the process, whatever the environment says
        monkeypatch.setenv("WORKBENCH_NATIVE", "1")
        assert not native.native_enabled()
        native.set_native(True)
        monkeypatch.setenv("WORKBENCH_NATIVE", "0")
        assert native.native_enabled() == (shutil.which(os.environ.get("CC", "cc")) is not None)
    finally:
        native.set_native(None)
    monkeypatch.setenv("WORKBENCH_NATIVE", "1")
    monkeypatch.setenv("CC", "no-such-compiler-xyz")
    assert native.native_kernel(programs["fk_step"], "fk_step") is None
    assert not (cache / "kernels").exists() or not list((cache / "kernels").glob("*.so"))


@contextlib.contextmanager
def _python_only():
    """Native kernels off for what is built inside (the Python forms of the generated code)."""
    native.set_native(False)
    try:
        yield
    finally:
        native.set_native(None)


@needs_cc
def test_sample_model_same_forces_native_and_python(cache):
    """The controller's evaluation path gives identical forces with and without native kernels."""
    p = load_prototype(3)
    phi = true_model(p).equivalent_vector()
    cols = [i for i in range(73) if phi[i] != 0.0]
    vals = [float(phi[i]) for i in cols]
    native_model = SampleModel(p.geometry, cols, vals)
    with _python_only():
        python_model = SampleModel(p.geometry, cols, vals)
    rng = np.random.default_rng(3)
    for _ in range(50):
        q = tuple(float(v) for v in rng.uniform(0.22, 0.28, 3))
        dq = tuple(float(v) for v in rng.normal(0.0, 0.05, 3))
        ddq = tuple(float(v) for v in rng.normal(0.0, 1.0, 3))
        assert native_model.forces(q, dq, ddq) == python_model.forces(q, dq, ddq)
        assert native_model.phi == python_model.phi
        assert native_model.iterations == python_model.iterations


@needs_cc
def test_native_fk_solver_equals_python_loop(cache):
    """The C Newton loop of forward kinematics gives the Python loop's angles and iteration counts exactly."""
    from workbench.errors import WorkspaceError

    g = load_prototype(1).geometry
    solve = fk_solver(g)
    assert hasattr(solve, "kernel")
    with _python_only():
        python_solve = fk_solver(g)
    assert not hasattr(python_solve, "kernel")
    rng = np.random.default_rng(11)  # seeded samples inside the stroke, warm starts near and far
    home = SampleModel(g).home_phi
    converged = 0
    for _ in range(200):
        q = tuple(float(v) for v in rng.uniform(0.15, 0.45, 3))
        guess = tuple(float(h + d) for h, d in zip(home, rng.normal(0.0, 0.05, 3)))
        want = python_solve(*q, *guess)
        converged += want[3] != 0.0
        assert solve(*q, *guess) == want
    assert converged > 100
    # out of reach: both fail, and the sample model raises the Python path's error
    with pytest.raises(WorkspaceError, match="did not converge"):
        SampleModel(g).forward((0.0, 5.0, 0.0))


@needs_cc
@pytest.mark.parametrize("n, friction", [(1, "model"), (2, "prototype"), (3, "prototype"), (3, "none")])
def test_native_model_step_equals_python_path(n, friction, cache):
    """ModelEvaluator.forces in one native call (FK + forces + friction) == its Python path, step by step."""
    from workbench.control.evaluation import ModelEvaluator

    p = load_prototype(n)
    model = true_model(p)
    fast = ModelEvaluator(p.geometry, model, friction, p)
    with _python_only():
        slow = ModelEvaluator(p.geometry, model, friction, p)
    rng = np.random.default_rng(9)  # a seeded random walk: warm starts carried from step to step
    q = np.full(3, 0.25)
    for _ in range(300):
        q = np.clip(q + rng.normal(0.0, 2e-3, 3), 0.1, 0.4)
        dq = rng.choice([2e-4, 5e-3, 0.2], 3) * rng.choice([-1.0, 1.0], 3)
        ddq = rng.normal(0.0, 2.0, 3)
        args = (tuple(q.tolist()), tuple(dq.tolist()), tuple(ddq.tolist()))
        assert fast.forces(*args) == slow.forces(*args)
        assert fast.phi == slow.phi
    assert fast.stats == slow.stats


@pytest.mark.parametrize("native_on", [True, False])
def test_model_forces_recover_from_a_bad_warm_start_and_fail_cleanly(native_on, cache):
    """A warm start far from the answer is retried from the level pose; out of reach is a ControllerError."""
    from workbench.control.evaluation import ModelEvaluator
    from workbench.control.spec import ControllerError

    p = load_prototype(3)
    native.set_native(native_on)
    try:
        ev = ModelEvaluator(p.geometry, true_model(p), "prototype", p)
    finally:
        native.set_native(None)
    ref = ModelEvaluator(p.geometry, true_model(p), "prototype", p)
    q, dq, ddq = (0.25, 0.26, 0.24), (0.01, 0.0, -0.01), (0.0, 0.0, 0.0)
    want = ref.forces(q, dq, ddq)
    ev.reset(phi=(1.4, -1.4, 1.4))  # nonsense angles: Newton from here does not reach the assembly
    assert ev.forces(q, dq, ddq) == want
    with pytest.raises(ControllerError, match="outside the stroke"):
        ev.forces((0.25, 0.9, 0.25), dq, ddq)
