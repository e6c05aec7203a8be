"""Master algorithm tests: analytic answers from FMUs the workbench did not build.

A Dahlquist FMU (``dx/dt = k x + u``, each step integrated exactly for an input held
over the step) is fed back through a gain FMU (``u = c * g * x + d`` with ``c``, ``d``
the connection's gain and offset). With ``a = e^{kh}`` and ``b = (e^{kh} - 1)/k``:

* Gauss-Seidel (Dahlquist first, gain second; the gain is direct feedthrough, so the
  order does not matter): ``x[n+1] = a x[n] + b (c g x[n] + d)``.
* Jacobi (every input from the outputs at ``t``): the gain's output lags one step,
  ``x[n+1] = a x[n] + b (c g x[n-1] + d)`` with ``x[-1] = x[0]`` (initialisation sets
  the gain's input to ``x0``).

These are exact discrete-time sequences; the FMUs evaluate the same double-precision
operations, so the only differences are libm's ``exp`` against Python's (at most an
ulp or so) growing at most linearly over the steps: rtol 1e-12 over 1000 steps is
about 100 times that bound and far below any algorithmic mistake (a one-step lag
changes the answer by ~1e-4 relative).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from cosim_testfmus import build_test_fmus, run_cli, write
from workbench.cosim.master import MasterOptions
from workbench.cosim.execution import simulate_scenario
from workbench.cosim.scenario_file import load_scenario

K, G, X0, H, STOP = -1.0, -2.0, 1.5, 1e-3, 1.0


@pytest.fixture(scope="session")
def fmus(tmp_path_factory):
    return build_test_fmus(tmp_path_factory.mktemp("cosim_fmus"))


def loop_scenario(path: Path, fmus: dict, impl: tuple[str, str], algorithm: str, *,
                  c: float = 1.0, d: float = 0.0, order: tuple[int, int] = (1, 2), every: int = 1) -> Path:
    dahl, gain = fmus[f"{impl[0]}Dahlquist"], fmus[f"{impl[1]}Gain"]
    return write(path, f"""
        name = "loop"
        stop = {STOP}
        step = {H}
        algorithm = "{algorithm}"
        record = ["dahl.x", "gain.y"]
        record_every = {every}

        [fmus.dahl]
        fmu = "{dahl}"
        order = {order[0]}
        parameters = {{ k = {K}, x0 = {X0} }}

        [fmus.gain]
        fmu = "{gain}"
        order = {order[1]}
        parameters = {{ g = {G} }}

        [[connections]]
        from = "dahl.x"
        to = "gain.u"

        [[connections]]
        from = "gain.y"
        to = "dahl.u"
        gain = {c}
        offset = {d}
    """)


def expected(algorithm: str, n: int, c: float = 1.0, d: float = 0.0) -> np.ndarray:
    a = math.exp(K * H)
    b = (a - 1.0) / K
    x = np.empty(n + 1)
    x[0] = X0
    prev = X0
    for i in range(n):
        fb = x[i] if algorithm == "gauss-seidel" else prev
        prev = x[i]
        x[i + 1] = a * x[i] + b * (c * (G * fb) + d)
    return x


IMPLS = [("Py", "Py"), ("C", "C"), ("C", "Py"), ("Py", "C")]


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("impl", IMPLS, ids=["-".join(i) for i in IMPLS])
def test_feedback_loop_matches_exact_sequence(tmp_path, fmus, impl, algorithm):
    sc = load_scenario(loop_scenario(tmp_path / "loop.toml", fmus, impl, algorithm))
    r = simulate_scenario(sc, MasterOptions(build_missing=False))
    assert r.status == "ok", r.error
    n = round(STOP / H)
    assert r.steps == n and len(r.time) == n + 1
    np.testing.assert_allclose(r.time, np.arange(n + 1) * H, rtol=0, atol=1e-12)
    np.testing.assert_allclose(r["dahl.x"], expected(algorithm, n), rtol=1e-12, atol=0)
    # Against the continuous closed loop x0 e^{(k+g)t}: expanding the per-step factor,
    # Gauss-Seidel's rate is (k+g) - g(k+g)h/2 + O(h^2) and Jacobi's (root of
    # l^2 = a l + b g) is (k+g) - 3g(k+g)h/2 + O(h^2). So the relative error at t is
    # exp(-m g (k+g) h t / 2) - 1 with m = 1 (GS) or 3 (Jacobi): 3e-3 and 9e-3 at 1 s.
    # 2 % checks the first-order term itself; atol 2e-5 covers the O(h^2) terms and
    # Jacobi's start-up (x[-1] = x[0] rather than the growing mode's value: up to 6e-6).
    m = 1.0 if algorithm == "gauss-seidel" else 3.0
    x_true = X0 * np.exp((K + G) * r.time)
    predicted = np.expm1(-m * G * (K + G) * H * r.time / 2)
    np.testing.assert_allclose((r["dahl.x"] - x_true) / x_true, predicted, rtol=2e-2, atol=2e-5)


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_connection_gain_offset_and_order(tmp_path, fmus, algorithm):
    c, d = 0.5, 0.25
    sc = load_scenario(loop_scenario(tmp_path / "loop.toml", fmus, ("C", "Py"), algorithm, c=c, d=d, order=(2, 1)))
    assert [f.name for f in sc.fmus] == ["gain", "dahl"]
    r = simulate_scenario(sc, MasterOptions(build_missing=False))
    assert r.status == "ok", r.error
    # gain first then Dahlquist: the gain is direct feedthrough and reads x[n] in both
    # algorithms, so the sequences are those above (same 1e-12 argument).
    np.testing.assert_allclose(r["dahl.x"], expected(algorithm, r.steps, c, d), rtol=1e-12)


def test_decimated_recording(tmp_path, fmus):
    sc = load_scenario(loop_scenario(tmp_path / "loop.toml", fmus, ("C", "C"), "gauss-seidel", every=10))
    r = simulate_scenario(sc, MasterOptions(build_missing=False))
    n = round(STOP / H)
    assert len(r.time) == n // 10 + 1
    np.testing.assert_allclose(r.time, np.arange(0, n + 1, 10) * H, atol=1e-12)
    np.testing.assert_allclose(r["dahl.x"], expected("gauss-seidel", n)[::10], rtol=1e-12)


def test_loop_hooks_bracket_the_step_loop(tmp_path, fmus):
    """loop_hooks run once each: after initialisation (no step taken yet) and after the last step."""
    sc = load_scenario(loop_scenario(tmp_path / "loop.toml", fmus, ("C", "C"), "gauss-seidel"))
    seen = []
    r = simulate_scenario(sc, MasterOptions(build_missing=False, loop_hooks=(lambda: seen.append("before"),
                                                                        lambda: seen.append("after"))))
    assert r.status == "ok" and seen == ["before", "after"]
    # the hooks change nothing in the run
    np.testing.assert_allclose(r["dahl.x"], expected("gauss-seidel", r.steps), rtol=1e-12)
    # a run that fails in the loop still gets its "after"
    fail = write(tmp_path / "fail.toml", f"""
        name = "fail"
        stop = 1.0
        step = 0.01
        [fmus.fail]
        fmu = "{fmus['PyFail']}"
        parameters = {{ t_fail = 0.5 }}
    """)
    seen.clear()
    r = simulate_scenario(load_scenario(fail), MasterOptions(build_missing=False, loop_hooks=(
        lambda: seen.append("before"), lambda: seen.append("after"))))
    assert r.status == "failed" and seen == ["before", "after"]


def test_cli_run_writes_results_and_summary(tmp_path, fmus):
    from fmpy.util import read_csv

    scen = loop_scenario(tmp_path / "loop.toml", fmus, ("C", "Py"), "gauss-seidel")
    p = run_cli("run", str(scen), "-o", str(tmp_path / "out"), "--no-plots")
    assert p.returncode == 0, p.stderr
    assert "Traceback" not in p.stderr
    out = tmp_path / "out"
    lines = (out / "results.csv").read_text().splitlines()
    assert lines[0] == "time,dahl.x,gain.y"
    res = read_csv(str(out / "results.csv"))
    np.testing.assert_allclose(res["dahl.x"], expected("gauss-seidel", round(STOP / H)), rtol=1e-12)
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "ok" and s["scenario"] == "loop" and s["seed"] == 0
    for key in ("wall_time_s", "real_time_factor", "versions"):
        assert key in s
    assert set(s["versions"]) >= {"workbench", "fmpy", "numpy"}


def test_failing_fmu_stops_cleanly_and_keeps_results(tmp_path, fmus):
    scen = write(tmp_path / "fail.toml", f"""
        name = "fail"
        stop = 1.0
        step = 0.01
        record = ["fail.y", "dahl.x"]
        [fmus.dahl]
        fmu = "{fmus['CDahlquist']}"
        [fmus.fail]
        fmu = "{fmus['PyFail']}"
        parameters = {{ t_fail = 0.5 }}
    """)
    out = tmp_path / "out"
    p = run_cli("run", str(scen), "-o", str(out))
    assert p.returncode != 0
    assert "Traceback" not in p.stderr
    err = p.stderr.strip().splitlines()
    assert len(err) == 1, p.stderr
    assert "failure injected at t=0.5" in err[0]
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "failed"
    assert "failure injected at t=0.5" in s["error"] and "fail" in s["error"]
    data = np.loadtxt(out / "results.csv", delimiter=",", skiprows=1)
    # communication points 0, 0.01, ..., 0.5 completed: 51 rows, the last at t = 0.5
    assert data.shape[0] == 51
    assert data[-1, 0] == pytest.approx(0.5, abs=1e-12)
    np.testing.assert_allclose(data[1:, 1], data[1:, 0], atol=1e-12)  # fail.y = t
    np.testing.assert_allclose(data[:, 2], np.exp(-data[:, 0]), rtol=1e-12)  # free decay, x0 = 1


def test_same_seed_gives_bit_identical_results(tmp_path, fmus):
    traj = write(tmp_path / "traj.toml", """
        f = 1.0
        nH = 2
        q0 = [0.3, 0.3, 0.3]
        a = [[0.01, 0.0], [0.0, 0.01], [0.005, 0.005]]
        b = [[0.0, 0.01], [0.01, 0.0], [0.0, 0.0]]
    """)

    def scenario(seed: int) -> Path:
        return write(tmp_path / f"noisy{seed}.toml", f"""
            name = "noisy"
            stop = 0.5
            step = 0.001
            seed = {seed}
            record = ["sens.*", "dahl.x"]
            [fmus.traj]
            fmu = "trajectory"
            parameters = {{ trajectory_file = "file:{traj.name}" }}
            [fmus.sens]
            fmu = "sensor"
            parameters = {{ sigma1 = 1e-3, sigma2 = 1e-3, resolution2 = 1e-4 }}
            [fmus.dahl]
            fmu = "{fmus['CDahlquist']}"
            [[connections]]
            from = "traj.qd1"
            to = "sens.u1"
            [[connections]]
            from = "traj.qd2"
            to = "sens.u2"
            [[connections]]
            from = "sens.y1"
            to = "dahl.u"
        """)

    fmu_dir = tmp_path / "wbfmus"
    outs = []
    for i, seed in enumerate((7, 7, 8)):
        out = tmp_path / f"out{i}"
        p = run_cli("run", str(scenario(seed)), "-o", str(out), "--no-plots", fmu_dir=fmu_dir)
        assert p.returncode == 0, p.stderr
        outs.append((out / "results.csv").read_bytes())
    assert outs[0] == outs[1]
    assert outs[0] != outs[2]
