"""The master's exchange and close, seen from a spy FMU: each input set once per exchange; terminate only after a normal end.

``PySpy`` has a real input ``u`` and an integer input ``k`` (so its inputs take
both the fast real path and the slow per-value path), and outputs the number of
times ``u`` was set (``n_sets``) beside ``y = u + 1`` and ``j = k + 1``. Two spies
feed each other. Initialisation sets every input twice (one sweep in
initialisation mode, one after it), then every communication step sets it once,
so after step ``n`` the count is exactly ``2 + n`` (an integer count: compared
exactly). Before the fix, an FMU with an integer input got its real inputs
written twice per step, ``2 + 2 n``.

The spy also writes the word ``terminated`` into the file its ``terminate_file``
parameter names when the master calls its terminate function: after a run
that ends normally it must be there, after a failed run (another FMU returns
an error) it must not (:meth:`workbench.cosim.master.System.close` with
``failed=True`` frees without terminating).
"""

from __future__ import annotations

import numpy as np
import pytest

from cosim_testfmus import PY_FAIL, build_py_fmu, write
from workbench.cosim.master import MasterOptions
from workbench.cosim.execution import simulate_scenario
from workbench.cosim.scenario_file import load_scenario

PY_SPY = '''
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real, String


class PySpy(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u_value = 0.0
        self.n_sets = 0
        self.k = 0
        self.terminate_file = ""
        self.register_variable(String("terminate_file", causality=Fmi2Causality.parameter,
                                      variability=Fmi2Variability.tunable))
        self.register_variable(Real("u", causality=Fmi2Causality.input, variability=Fmi2Variability.continuous,
                                    getter=lambda: self.u_value, setter=self.set_u))
        self.register_variable(Integer("k", causality=Fmi2Causality.input, variability=Fmi2Variability.discrete))
        self.register_variable(Real("y", causality=Fmi2Causality.output, variability=Fmi2Variability.continuous,
                                    getter=lambda: self.u_value + 1.0))
        self.register_variable(Integer("j", causality=Fmi2Causality.output, variability=Fmi2Variability.discrete,
                                       getter=lambda: self.k + 1))
        self.register_variable(Integer("n_sets", causality=Fmi2Causality.output,
                                       variability=Fmi2Variability.discrete))

    def set_u(self, value):
        self.u_value = value
        self.n_sets += 1

    def do_step(self, t, h):
        return True

    def terminate(self):
        if self.terminate_file:
            with open(self.terminate_file, "a") as fh:
                fh.write("terminated")
'''

STEPS = 20


@pytest.fixture(scope="module")
def spy_fmu(tmp_path_factory):
    return build_py_fmu("PySpy", PY_SPY, tmp_path_factory.mktemp("spy"))


@pytest.fixture(scope="module")
def fail_fmu(tmp_path_factory):
    return build_py_fmu("PyFail", PY_FAIL, tmp_path_factory.mktemp("fail"))


def spy_pair(spy_fmu, tmp_path, algorithm):
    return write(tmp_path / "spy.toml", f"""
        stop = {STEPS * 0.01}
        step = 0.01
        algorithm = "{algorithm}"
        record = ["a.n_sets", "b.n_sets", "a.j", "b.y"]

        [fmus.a]
        fmu = "{spy_fmu}"

        [fmus.b]
        fmu = "{spy_fmu}"

        [[connections]]
        from = "a.y"
        to = "b.u"

        [[connections]]
        from = "a.j"
        to = "b.k"

        [[connections]]
        from = "b.y"
        to = "a.u"

        [[connections]]
        from = "b.j"
        to = "a.k"
    """)


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_each_real_input_is_written_once_per_step(spy_fmu, tmp_path, algorithm):
    res = simulate_scenario(load_scenario(spy_pair(spy_fmu, tmp_path, algorithm)), MasterOptions(isolate=False))
    assert res.ok, res.error
    expected = 2 + np.arange(STEPS + 1)
    np.testing.assert_array_equal(res["a.n_sets"], expected)
    np.testing.assert_array_equal(res["b.n_sets"], expected)
    assert res.exact["a.n_sets"].tolist() == expected.tolist()


@pytest.mark.parametrize("fails", [False, True])
def test_terminate_is_called_after_a_normal_end_only(spy_fmu, fail_fmu, tmp_path, fails):
    marker = tmp_path / "terminated.txt"
    path = write(tmp_path / "close.toml", f"""
        stop = 0.1
        step = 0.01
        record = ["spy.n_sets", "fail.y"]

        [fmus.spy]
        fmu = "{spy_fmu}"
        parameters = {{ terminate_file = "{marker}" }}

        [fmus.fail]
        fmu = "{fail_fmu}"
        parameters = {{ t_fail = {0.05 if fails else 1.0} }}

        [[connections]]
        from = "fail.y"
        to = "spy.u"
    """)
    res = simulate_scenario(load_scenario(path), MasterOptions(isolate=False))
    if fails:
        assert res.status == "failed" and "failure injected" in res.error
        assert len(res.time) == 6  # t = 0 .. 0.05: the points before the failed step are kept
        assert not marker.exists()
    else:
        assert res.ok, res.error
        assert marker.read_text() == "terminated"


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_profiling_wraps_the_calls_and_changes_no_value(spy_fmu, tmp_path, algorithm):
    """``profile=True`` times the gets and sets (a wrapper around them): the same values, bit for bit."""
    sc = load_scenario(spy_pair(spy_fmu, tmp_path, algorithm))
    plain = simulate_scenario(sc, MasterOptions(isolate=False))
    timed = simulate_scenario(sc, MasterOptions(isolate=False, profile=True))
    assert plain.ok and timed.ok
    np.testing.assert_array_equal(timed.data, plain.data)
    assert plain.io_time_s is None and plain.master_share is None
    assert timed.io_time_s > 0.0 and timed.do_step_time_s > 0.0
    assert 0.0 <= timed.master_share <= 1.0
