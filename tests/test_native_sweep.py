"""The master's step loop in C (workbench.cosim.native_sweep) against the Python one (workbench.cosim.steps).

Both loops make the same FMI calls in the same order with the same arguments, and the C loop gathers
and scales the inputs with the same two roundings as numpy (``y * gain``, then ``+ offset``, no fused
multiply-add): so every comparison here is exact (rtol = atol = 0), on results, statuses, errors,
the steps completed and the observers' calls. ``WORKBENCH_MASTER_LOOP=python`` selects the Python loop.
"""

from __future__ import annotations

import numpy as np
import pytest

from cosim_faultfmus import STAIR_STEP, build_fault_fmus
from cosim_testfmus import build_test_fmus, write
from workbench.cosim.execution import simulate_scenario
from workbench.cosim.master import MasterOptions
from workbench.cosim.native_sweep import CHUNK, LOOP_VARIABLE
from workbench.cosim.scenario_file import load_scenario


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    return build_test_fmus(tmp_path_factory.mktemp("sweep_fmus"))


@pytest.fixture(scope="module")
def fault_fmus(tmp_path_factory):
    return build_fault_fmus(tmp_path_factory.mktemp("sweep_fault_fmus"))


def both_loops(monkeypatch, path, options_for=lambda loop: MasterOptions()):
    """The scenario run by the C loop and by the Python loop: (native result, python result)."""
    out = []
    for loop in ("native", "python"):
        monkeypatch.setenv(LOOP_VARIABLE, loop)
        out.append(simulate_scenario(load_scenario(path), options_for(loop)))
    native, python = out
    assert native.loop == "native" and python.loop == "python"
    return native, python


def assert_same(a, b):
    assert a.status == b.status and a.error == b.error and a.steps == b.steps and a.names == b.names
    assert a.termination == b.termination and a.terminated_by == b.terminated_by
    np.testing.assert_array_equal(a.time, b.time)
    np.testing.assert_array_equal(a.data, b.data)  # exact, NaN rows included


def loop_file(tmp_path, fmus, impl, algorithm, c, d, every, stop=0.5):
    return write(tmp_path / "loop.toml", f"""
        name = "loop"
        stop = {stop}
        step = 0.001
        algorithm = "{algorithm}"
        record = ["dahl.x", "gain.y", "dahl.u"]
        record_every = {every}
        [fmus.dahl]
        fmu = "{fmus[impl[0] + 'Dahlquist']}"
        parameters = {{ k = -1.0, x0 = 1.5 }}
        [fmus.gain]
        fmu = "{fmus[impl[1] + 'Gain']}"
        parameters = {{ g = -2.0 }}
        [[connections]]
        from = "dahl.x"
        to = "gain.u"
        [[connections]]
        from = "gain.y"
        to = "dahl.u"
        gain = {c}
        offset = {d}
    """)


def fault_file(tmp_path, fmus, fault_fmus, mode: int, t_fault: float):
    """A Dahlquist FMU feeding the fault FMU, which from ``t_fault`` does what ``mode`` says (tests/cosim_faultfmus.py)."""
    return write(tmp_path / f"fault{mode}.toml", f"""
        name = "fault"
        stop = 0.5
        step = 0.01
        record = ["dahl.x", "f.y"]
        [fmus.dahl]
        fmu = "{fmus['CDahlquist']}"
        [fmus.f]
        fmu = "{fault_fmus['Fault']}"
        parameters = {{ mode = {mode}, t_fault = {t_fault} }}
        [[connections]]
        from = "dahl.x"
        to = "f.u"
    """)


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("impl", [("C", "C"), ("Py", "C"), ("C", "Py")], ids=["C-C", "Py-C", "C-Py"])
@pytest.mark.parametrize("c, d, every", [(1.0, 0.0, 1), (0.37, 0.011, 3), (-1.3, 2.5e-3, 7)])
def test_the_c_loop_gives_the_python_loops_floats(tmp_path, monkeypatch, fmus, algorithm, impl, c, d, every):
    # a feedback loop through a scaled connection (gain and offset), recorded on a decimated grid; the
    # scaled input itself is recorded (read back from the FMU), since a last-bit change of it would not
    # show in the state (x' = a x + b u with b ~ 1e-3)
    native, python = both_loops(monkeypatch, loop_file(tmp_path, fmus, impl, algorithm, c, d, every))
    assert native.status == "ok" and native.steps == 500
    assert_same(native, python)


def test_observers_are_called_at_the_same_steps(tmp_path, monkeypatch, fmus):
    # the C loop returns to Python at every step count an observer asks for (here every 7 steps,
    # not a divisor of the chunk of 64), so the progress callback sees the same (t, stop) sequence
    calls: dict[str, list] = {"native": [], "python": []}

    def options(loop):
        return MasterOptions(progress=lambda t, stop, wall: calls[loop].append((t, stop)), progress_every=7)

    native, python = both_loops(monkeypatch, loop_file(tmp_path, fmus, ("C", "C"), "gauss-seidel", 1.0, 0.0, 1), options)
    assert_same(native, python)
    assert calls["native"] == calls["python"] and len(calls["native"]) >= 500 // 7
    assert 500 % CHUNK != 0  # the last chunk is a short one


def test_a_failing_fmu_fails_both_loops_at_the_same_call(tmp_path, monkeypatch, fault_fmus, fmus):
    # the fault FMU's doStep returns fmi2Discard from t = 0.2 s without asking to end: a failed run
    # that keeps the rows before, with the same message
    path = fault_file(tmp_path, fmus, fault_fmus, mode=6, t_fault=0.2)
    native, python = both_loops(monkeypatch, path)
    assert native.status == "failed" and "doStep" in native.error
    assert_same(native, python)


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_a_termination_request_ends_both_loops_alike(tmp_path, monkeypatch, fault_fmus, fmus, algorithm):
    # the Stair FMU asks to end at t = 9 s (fmi2Discard with fmi2Terminated): the step is completed for
    # the FMUs after it and its row kept, as the Python loop does
    path = write(tmp_path / "stair.toml", f"""
        name = "stair"
        stop = 12.0
        step = {STAIR_STEP}
        algorithm = "{algorithm}"
        record = ["dahl.x"]
        [fmus.stair]
        fmu = "{fault_fmus['Stair2']}"
        [fmus.dahl]
        fmu = "{fmus['CDahlquist']}"
        parameters = {{ k = -0.5, x0 = 1.0 }}
    """)
    native, python = both_loops(monkeypatch, path)
    assert native.status == "terminated" and native.terminated_by == "stair"
    assert_same(native, python)


def test_a_plan_off_the_raw_path_runs_the_python_loop(tmp_path, monkeypatch, fault_fmus, fmus):
    # an integer signal takes the per-value path, which only the Python loop has
    path = write(tmp_path / "ints.toml", f"""
        name = "ints"
        stop = 2.0
        step = {STAIR_STEP}
        record = ["stair.counter", "dahl.x"]
        [fmus.stair]
        fmu = "{fault_fmus['Stair2']}"
        [fmus.dahl]
        fmu = "{fmus['CDahlquist']}"
    """)
    monkeypatch.delenv(LOOP_VARIABLE, raising=False)
    result = simulate_scenario(load_scenario(path), MasterOptions())
    assert result.status == "ok" and result.loop == "python"


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_an_isolated_run_takes_the_c_loop_with_its_watch_marks(tmp_path, monkeypatch, fmus, algorithm):
    # in an isolated run's child the watch wrappers are taken apart and the C loop makes their marks;
    # the results are those of the Python loop in the child
    native, python = both_loops(monkeypatch, loop_file(tmp_path, fmus, ("C", "Py"), algorithm, 0.37, 0.011, 3),
                                lambda loop: MasterOptions(isolate=True))
    assert native.status == "ok" and native.steps == 500
    assert_same(native, python)


def test_a_hung_call_is_named_from_the_c_loops_marks(tmp_path, monkeypatch, fault_fmus, fmus):
    # the fault FMU hangs in doStep from t = 0.1 s; the parent names the call from the watch block,
    # which the C loop wrote before the call
    path = fault_file(tmp_path, fmus, fault_fmus, mode=3, t_fault=0.1)
    out = {}
    for loop in ("native", "python"):
        monkeypatch.setenv(LOOP_VARIABLE, loop)
        out[loop] = simulate_scenario(load_scenario(path), MasterOptions(isolate=True, timeout=3.0))
    for r in out.values():
        assert r.status == "failed" and "FMU 'f' (Fault.fmu): fmi2DoStep at t=0.1 s: no answer" in r.error, r.error
    np.testing.assert_array_equal(out["native"].data, out["python"].data)
    assert out["native"].error == out["python"].error
