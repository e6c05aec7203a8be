"""Native kernels of generated programs: same results as the Python functions, bit for bit; clean fallback."""

import random
import shutil

import numpy as np
import pytest

from workbench.robot import codegen as cg
from workbench.robot import load_prototype
from workbench.robot import native
from workbench.robot.model import true_model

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
    monkeypatch.delenv("WORKBENCH_NATIVE", raising=False)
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
    monkeypatch.delenv("WORKBENCH_NATIVE")
    monkeypatch.setenv("CC", "no-such-compiler-xyz")
    assert native.native_kernel(programs["fk_step"], "fk_step") is None
    assert not (cache / "kernels").exists() or not list((cache / "kernels").glob("*.so"))


@needs_cc
def test_sample_model_same_forces_native_and_python(monkeypatch, cache):
    """The controller's evaluation path gives identical forces with and without native kernels."""
    p = load_prototype(3)
    phi = true_model(p).equivalent_vector()
    cols = [i for i in range(73) if phi[i] != 0.0]
    vals = [float(phi[i]) for i in cols]
    native_model = cg.SampleModel(p.geometry, cols, vals)
    assert hasattr(native_model._tau, "kernel")
    python_model = cg.SampleModel(p.geometry, cols, vals)
    python_model._tau = cg.regressor_program(p.geometry, cols, vals).compile("forces")
    python_model._step = cg.fk_step_program(p.geometry).compile("fk")
    rng = np.random.default_rng(3)
    for _ in range(50):
        q = tuple(float(v) for v in rng.uniform(0.22, 0.28, 3))
        dq = tuple(float(v) for v in rng.normal(0.0, 0.05, 3))
        ddq = tuple(float(v) for v in rng.normal(0.0, 1.0, 3))
        assert native_model.forces(q, dq, ddq) == python_model.forces(q, dq, ddq)
        assert native_model.phi == python_model.phi
