"""The workbench's own FMUs (trajectory, sensor): fmpy validation, behaviour, and the build cache."""

from __future__ import annotations

import numpy as np
import pytest

from cosim_testfmus import run_cli, write
from workbench.cosim.master import MasterOptions
from workbench.cosim.execution import simulate_scenario
from workbench.cosim.scenario_file import load_scenario
from workbench.fmu.builder import build_fmu, source_hash
from workbench.robot.trajectory import load_trajectory

TRAJ = """
    f = 0.5
    nH = 3
    q0 = [0.30, 0.31, 0.32]
    a = [[0.02, 0.0, 0.004], [0.0, 0.01, 0.0], [0.01, 0.002, 0.001]]
    b = [[0.0, 0.01, 0.0], [0.02, 0.0, 0.003], [0.0, 0.0, 0.005]]
"""


@pytest.fixture(scope="module")
def fmu_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("wbfmus")
    build_fmu("trajectory", d)
    build_fmu("sensor", d)
    return d


@pytest.mark.parametrize("name", ["trajectory", "sensor"])
def test_fmpy_validate_finds_no_problems(fmu_dir, name):
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(fmu_dir / f"{name}.fmu")) == []


def test_build_is_cached_by_source_hash(fmu_dir):
    p = fmu_dir / "trajectory.fmu"
    mtime = p.stat().st_mtime_ns
    assert build_fmu("trajectory", fmu_dir) == p
    assert p.stat().st_mtime_ns == mtime  # up to date: not rebuilt
    assert (fmu_dir / "trajectory.fmu.hash").read_text().strip() == source_hash("trajectory")
    (fmu_dir / "trajectory.fmu.hash").write_text("stale\n")
    build_fmu("trajectory", fmu_dir)
    assert (fmu_dir / "trajectory.fmu.hash").read_text().strip() == source_hash("trajectory")


# The script ends with os._exit: a process that ran a pythonfmu FMU can corrupt the heap when the
# interpreter tears down ("corrupted double-linked list", SIGABRT after the last line was printed;
# the same defect as in test_export_ssp's libcosim runner). What is checked here is the build,
# which is complete by then.
_LOAD_THEN_BUILD = """
import os, sys, zipfile
from pathlib import Path
from workbench.fmi import open_instance, read_model
assert "pythonfmu" not in sys.modules
m = read_model(sys.argv[1])
inst = open_instance(m, "t")
inst.load(); inst.instantiate(); inst.setup_experiment(0.0)
inst.enter_initialization_mode(); inst.exit_initialization_mode(); inst.terminate(); inst.free()
import pythonfmu
print("embedded" if "resources" in Path(pythonfmu.__file__).parts else "installed")
from workbench.fmu.builder import build_fmu
q = build_fmu("trajectory", sys.argv[2], force=True)
print(sum(n.startswith("binaries/") for n in zipfile.ZipFile(q).namelist()))
sys.stdout.flush()
os._exit(0)
"""


def test_build_after_an_fmu_was_loaded_in_the_same_process(fmu_dir, tmp_path):
    """A process that ran a pythonfmu FMU first holds the FMU's embedded pythonfmu; a build there stays complete.

    (That embedded copy has no FMI binaries: building with it gave an FMU without them.)
    """
    import subprocess
    import sys

    script = tmp_path / "load_then_build.py"
    script.write_text(_LOAD_THEN_BUILD)
    r = subprocess.run([sys.executable, str(script), str(fmu_dir / "trajectory.fmu"), str(tmp_path / "out")],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    which, n_binaries = r.stdout.split()
    assert which == "embedded"  # the situation this test is about
    assert int(n_binaries) >= 1
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(tmp_path / "out" / "trajectory.fmu")) == []


def test_an_incomplete_build_is_refused_and_nothing_installed(tmp_path, monkeypatch):
    import zipfile

    from pythonfmu import FmuBuilder

    from workbench.errors import FMUError

    def half_build(script, dest, project_files=()):
        with zipfile.ZipFile(dest, "w") as z:
            z.writestr("modelDescription.xml", "<fmiModelDescription/>")
        return dest

    import re

    from fmpy import platform

    monkeypatch.setattr(FmuBuilder, "build_FMU", staticmethod(half_build))
    with pytest.raises(FMUError, match=re.escape(f"incomplete FMU, without binaries/{platform}/*, resources/pythonfmu/")):
        build_fmu("trajectory", tmp_path)
    assert not (tmp_path / "trajectory.fmu").exists() and not (tmp_path / "trajectory.fmu.hash").exists()


def test_trajectory_derivatives_are_consistent():
    # eq. (15) and its analytic derivatives: compare dq, ddq with central differences;
    # with dt = 1e-5 s the truncation error is ~dt^2 |q'''| ~ 1e-10 * (2 pi f nH)^3 a ~ 1e-8.
    from workbench.robot.trajectory import parse_trajectory
    import textwrap
    import tomllib

    tr = parse_trajectory(tomllib.loads(textwrap.dedent(TRAJ)))
    t = np.linspace(0.1, 3.0, 50)
    dt = 1e-5
    q_p, dq_p, _ = tr.evaluate(t + dt)
    q_m, dq_m, _ = tr.evaluate(t - dt)
    _, dq, ddq = tr.evaluate(t)
    np.testing.assert_allclose((q_p - q_m) / (2 * dt), dq, atol=1e-8)
    np.testing.assert_allclose((dq_p - dq_m) / (2 * dt), ddq, atol=1e-7)
    # periodic with period 1/f
    np.testing.assert_allclose(tr.evaluate(t + tr.period)[0], tr.evaluate(t)[0], atol=1e-12)


def test_trajectory_fmu_and_sensor_fmu_in_a_run(tmp_path, fmu_dir):
    traj = write(tmp_path / "traj.toml", TRAJ)
    sigma, res = 2e-4, 1e-3
    scen = write(tmp_path / "s.toml", f"""
        stop = 4.0
        step = 0.001
        seed = 11
        record = ["traj.*", "sens.*"]
        [fmus.traj]
        fmu = "trajectory"
        parameters = {{ trajectory_file = "file:traj.toml" }}
        [fmus.sens]
        fmu = "sensor"
        parameters = {{ sigma1 = {sigma}, resolution2 = {res} }}
        [[connections]]
        from = "traj.qd1"
        to = "sens.u1"
        [[connections]]
        from = "traj.qd2"
        to = "sens.u2"
        [[connections]]
        from = "traj.dqd3"
        to = "sens.u3"
    """)
    r = simulate_scenario(load_scenario(scen), MasterOptions(fmu_dir=fmu_dir))
    assert r.status == "ok", r.error
    q, dq, ddq = load_trajectory(traj).evaluate(r.time)
    for i in range(3):
        # the FMU evaluates the same numpy expression at t + h: equal to rounding
        np.testing.assert_allclose(r[f"traj.qd{i + 1}"], q[i], rtol=0, atol=1e-14)
        np.testing.assert_allclose(r[f"traj.dqd{i + 1}"], dq[i], rtol=0, atol=1e-14)
        np.testing.assert_allclose(r[f"traj.ddqd{i + 1}"], ddq[i], rtol=0, atol=1e-13)
    noise = r["sens.y1"] - q[0]
    # 4001 samples of N(0, sigma^2): the sample std is within 5 % of sigma with
    # overwhelming probability (its relative standard error is 1/sqrt(2n) = 1.1 %)
    assert abs(noise.std() / sigma - 1) < 0.05
    assert abs(noise.mean()) < 5 * sigma / np.sqrt(len(noise))
    y2 = r["sens.y2"]
    np.testing.assert_allclose(y2 / res, np.round(y2 / res), atol=1e-9)  # on the encoder grid
    assert np.max(np.abs(y2 - q[1])) <= res / 2 + 1e-12  # nearest grid point
    np.testing.assert_array_equal(r["sens.y3"], r["traj.dqd3"])  # sigma 0, resolution 0: exact copy
    np.testing.assert_array_equal(r["sens.y4"], 0.0)  # unconnected channel


def test_trajectory_fmu_with_missing_file_fails_with_its_message(tmp_path, fmu_dir):
    # (without a trajectory_file the FMU stands at the home pose: tests/test_export_validate.py)
    scen = write(tmp_path / "s.toml", """
        stop = 0.1
        step = 0.01
        [fmus.traj]
        fmu = "trajectory"
        parameters = { trajectory_file = "/nonexistent/traj.toml" }
    """)
    r = simulate_scenario(load_scenario(scen), MasterOptions(fmu_dir=fmu_dir))
    assert r.status == "failed"
    assert "/nonexistent/traj.toml" in r.error


def test_build_subcommand(tmp_path):
    p = run_cli("build", "-o", str(tmp_path), "trajectory", "sensor")
    assert p.returncode == 0, p.stderr
    assert (tmp_path / "trajectory.fmu").is_file() and (tmp_path / "sensor.fmu").is_file()
    p = run_cli("build", "-o", str(tmp_path), "nonesuch")
    assert p.returncode != 0 and "Traceback" not in p.stderr
