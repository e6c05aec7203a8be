"""The master runs FMI 3.0 co-simulation FMUs: an FMI 3 Dahlquist FMU against FMI 2 gains.

``C3Dahlquist`` (:mod:`cosim_testfmus3`, C source against fmpy's FMI 3 headers) is fed back
through an FMI 2 gain FMU (:mod:`cosim_testfmus`, C source and pythonfmu), the loop of
``test_cosim_master``: its exact discrete sequences (Gauss-Seidel ``x[n+1] = a x[n] +
b (c g x[n] + d)``, Jacobi with the gain's output one step late) are reused from there,
with the same 1e-12 relative tolerance and the same argument: both sides evaluate the
same double-precision operations, only libm's ``exp`` against Python's may differ by an
ulp, growing at most linearly over the 1000 steps (~1e-13), while a one-step lag or a
dropped input changes the answer by ~1e-4 relative. The FMU's Float32 output ``xf`` is
compared exactly with ``float32(x)`` and its Float32 input ``uf`` with a sequence that
rounds the fed-back value to float32 as the FMI 3 call does.
"""

from __future__ import annotations

from pathlib import Path

import math

import numpy as np
import pytest

from cosim_testfmus import build_c_fmu, build_py_fmu, PY_GAIN, write
from cosim_testfmus3 import build_fmi3_fmu
from test_cosim_master import G, H, K, STOP, X0, expected
from workbench.fmi import read_model
from workbench.cosim.master import MasterOptions
from workbench.cosim.execution import simulate_scenario
from workbench.cosim.scenario_file import load_scenario


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    d = tmp_path_factory.mktemp("cosim_fmi3")
    return {"C3Dahlquist": build_fmi3_fmu(d), "CGain": build_c_fmu("CGain", d),
            "PyGain": build_py_fmu("PyGain", PY_GAIN, d)}


def loop_scenario(path: Path, fmus: dict, gain: str, algorithm: str, *, c: float = 1.0, d: float = 0.0,
                  t_fail: float = 1e300, t_terminate: float = 1e300, extra: str = "") -> Path:
    return write(path, f"""
        name = "loop3"
        stop = {STOP}
        step = {H}
        algorithm = "{algorithm}"
        record = ["dahl.x", "dahl.xf", "dahl.steps", "gain.y"]

        [fmus.dahl]
        fmu = "{fmus['C3Dahlquist']}"
        parameters = {{ k = {K}, x0 = {X0}, t_fail = {t_fail}, t_terminate = {t_terminate} }}

        [fmus.gain]
        fmu = "{fmus[gain]}"
        parameters = {{ g = {G} }}

        [[connections]]
        from = "dahl.x"
        to = "gain.u"

        [[connections]]
        from = "gain.y"
        to = "dahl.u"
        gain = {c}
        offset = {d}
        {extra}
    """)


def test_fmi3_model_description_is_read(fmus):
    m = read_model(fmus["C3Dahlquist"])
    assert m.fmi_version == "3.0"
    kinds = {v.name: (v.type, v.kind, v.causality) for v in m.variables}
    assert kinds["x"] == ("Float64", "real", "output")
    assert kinds["u"] == ("Float64", "real", "input")
    assert kinds["steps"] == ("UInt64", "integer", "output")
    assert kinds["xf"] == ("Float32", "real", "output")
    assert kinds["time"][2] == "independent"


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("gain", ["CGain", "PyGain"])
def test_fmi3_feedback_loop_matches_exact_sequence(tmp_path, fmus, gain, algorithm):
    c, d = 0.5, 0.25  # a connection gain and offset into the FMI 3 input
    sc = load_scenario(loop_scenario(tmp_path / "loop.toml", fmus, gain, algorithm, c=c, d=d))
    r = simulate_scenario(sc, MasterOptions(build_missing=False))
    assert r.status == "ok", r.error
    n = round(STOP / H)
    assert r.steps == n and len(r.time) == n + 1
    x = expected(algorithm, n, c, d)
    np.testing.assert_allclose(r["dahl.x"], x, rtol=1e-12, atol=0)
    # the gain FMU's output is g times the FMI 3 output it was last given: x[n] after a
    # Gauss-Seidel sweep, x[n-1] in Jacobi (the gain stepped before the new x arrived)
    y = G * (x if algorithm == "gauss-seidel" else np.concatenate(([X0], x[:-1])))
    np.testing.assert_allclose(r["gain.y"], y, rtol=1e-12, atol=0)
    # Float32 output read in the same call set as the Float64 one: float32(x), exactly
    np.testing.assert_array_equal(r["dahl.xf"], x.astype(np.float32).astype(np.float64))
    # the UInt64 output (FMI 3 integer type other than Int32) counts completed steps exactly
    np.testing.assert_array_equal(r["dahl.steps"], np.arange(n + 1))


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_fmi3_step_error_fails_run_with_fmu_message(tmp_path, fmus, algorithm):
    sc = load_scenario(loop_scenario(tmp_path / "fail.toml", fmus, "CGain", algorithm, t_fail=0.5))
    r = simulate_scenario(sc, MasterOptions(build_missing=False))
    assert r.status == "failed"
    assert "C3Dahlquist: failure injected at t=0.5" in r.error
    assert "'dahl'" in r.error and "doStep at t=0.5" in r.error and "error" in r.error
    # the communication points 0 .. 0.5 completed and are kept, with the right values
    n_ok = round(0.5 / H)
    assert r.steps == n_ok and len(r.time) == n_ok + 1
    assert r.time[-1] == pytest.approx(0.5, abs=1e-12)
    np.testing.assert_allclose(r["dahl.x"], expected(algorithm, n_ok), rtol=1e-12, atol=0)


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_fmi3_float32_input(tmp_path, fmus, algorithm):
    # gain.y feeds both the Float64 input u (gain c1) and the Float32 input uf (gain c2,
    # offset d2): the FMU integrates u + uf, with uf rounded to float32 on the way in
    c1, c2, d2 = 0.5, 0.25, 0.125
    extra = f"""
        [[connections]]
        from = "gain.y"
        to = "dahl.uf"
        gain = {c2}
        offset = {d2}
    """
    sc = load_scenario(loop_scenario(tmp_path / "loop.toml", fmus, "CGain", algorithm, c=c1, extra=extra))
    r = simulate_scenario(sc, MasterOptions(build_missing=False))
    assert r.status == "ok", r.error
    n = round(STOP / H)
    a = math.exp(K * H)
    b = (a - 1.0) / K
    x = np.empty(n + 1)
    x[0] = prev = X0
    for i in range(n):
        fb = x[i] if algorithm == "gauss-seidel" else prev
        prev = x[i]
        y = G * fb
        x[i + 1] = a * x[i] + b * (c1 * y + float(np.float32(c2 * y + d2)))
    # same 1e-12 argument as above; dropping uf or not rounding it would be off by
    # ~1e-2 and ~1e-9 relative respectively
    np.testing.assert_allclose(r["dahl.x"], x, rtol=1e-12, atol=0)


def test_fmi3_terminate_request_stops_run(tmp_path, fmus):
    sc = load_scenario(loop_scenario(tmp_path / "term.toml", fmus, "CGain", "gauss-seidel", t_terminate=0.3))
    r = simulate_scenario(sc, MasterOptions(build_missing=False))
    # a request to terminate is a normal end, not a failure
    assert r.status == "terminated" and r.error is None and r.succeeded
    assert r.terminated_by == "dahl" and "requested termination" in r.termination
    # the step from t = 0.3 completed and then asked to terminate: the points 0 .. 0.4 are kept,
    # the last one with every FMU stepped to 0.4
    n_ok = round(0.3 / H) + 1
    assert r.steps == n_ok and len(r.time) == n_ok + 1
    np.testing.assert_allclose(r.time[-1], n_ok * H, rtol=1e-12)
    np.testing.assert_allclose(r["dahl.x"], expected("gauss-seidel", n_ok), rtol=1e-12, atol=0)
