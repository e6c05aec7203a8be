"""Tests of ``workbench validate FMU``: a clean FMU passes (see test_export_controller), faults are named."""

from __future__ import annotations

import subprocess
import sys

import pytest

from cosim_testfmus import build_test_fmus
from workbench.errors import FMUError
from workbench.fmu.validate import validate


@pytest.fixture(scope="module")
def test_fmus(tmp_path_factory):
    return build_test_fmus(tmp_path_factory.mktemp("fmus"))


def test_problems_are_named(test_fmus):
    report = validate(test_fmus["PyDahlquist"])
    assert not report.ok
    assert any("output 'x' declares no unit" in p for p in report.problems)
    assert any("parameter 'k' declares no unit" in p for p in report.problems)
    assert not any("does not" in p for p in report.problems)  # it instantiates, initialises and steps


def test_cli_one_line_per_problem_and_exit_status(test_fmus, tmp_path):
    r = subprocess.run([sys.executable, "-m", "workbench", "validate", str(test_fmus["PyDahlquist"])],
                       capture_output=True, text=True)
    assert r.returncode == 1
    n = len(validate(test_fmus["PyDahlquist"]).problems)
    assert len(r.stdout.strip().splitlines()) == n
    r = subprocess.run([sys.executable, "-m", "workbench", "validate", str(tmp_path / "none.fmu")],
                       capture_output=True, text=True)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1


def test_missing_file_raises():
    with pytest.raises(FMUError):
        validate("/nonexistent/x.fmu")


@pytest.fixture(scope="module")
def built_fmus(tmp_path_factory):
    """Every FMU ``workbench build`` makes, built fresh into a temporary folder."""
    from workbench.fmu.build import build_all

    d = tmp_path_factory.mktemp("built")
    build_all(d)
    return d


@pytest.mark.parametrize("name", ["trajectory", "sensor", "controller", "plant"])
def test_every_built_fmu_validates_clean(name, built_fmus):
    # fmpy's checks, a unit on every real input/output/parameter, start values, and one step with the
    # FMU's default parameters (the trajectory FMU stands at the home pose without a trajectory file)
    from workbench.fmu.build import registry_names

    assert name in registry_names()
    report = validate(built_fmus / f"{name}.fmu")
    assert report.problems == [], report.problems


def test_trajectory_fmu_without_file_stands_at_home(built_fmus):
    from workbench.cosim.fmi import FMUInstance, read_model
    from workbench.robot import load_prototype

    model = read_model(built_fmus / "trajectory.fmu")
    inst = FMUInstance(model, "traj")
    inst.load()
    inst.instantiate()
    inst.setup_experiment(0.0)
    inst.enter_initialization_mode()
    inst.exit_initialization_mode()
    inst.do_step(0.0, 1e-3)
    by = {v.name: v for v in model.variables}
    home = load_prototype(1).geometry.home
    assert [inst.get(by[f"qd{i}"]) for i in (1, 2, 3)] == [home] * 3  # exact: the file's value, copied
    assert [inst.get(by[f"{p}{i}"]) for p in ("dqd", "ddqd") for i in (1, 2, 3)] == [0.0] * 6
    inst.terminate()
    inst.free()
