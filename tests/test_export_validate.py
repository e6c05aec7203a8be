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
