"""FMUs that end a run on purpose: termination requests (Stair, FMI 2 and 3), crashes, exit(), hangs, NaN.

The FMUs are C sources compiled at test time (:mod:`cosim_faultfmus`). Runs go
through the real command line in a subprocess with a private temporary folder,
whose entries are counted before and after each path.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from cosim_faultfmus import STAIR_STEP, STAIR_STOP, build_fault_fmus
from cosim_testfmus import _CLI, write


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    return build_fault_fmus(tmp_path_factory.mktemp("fault_fmus"))


def cli(*args: str, tmp: Path, cwd: Path, timeout: float = 120) -> subprocess.CompletedProcess:
    """``workbench ARGS`` in a subprocess whose temporary folder is ``tmp``."""
    env = dict(os.environ, TMPDIR=str(tmp), WORKBENCH_CACHE=str(tmp.parent / "cache"))
    return subprocess.run([sys.executable, "-c", _CLI, *args], capture_output=True, text=True, env=env, cwd=cwd,
                          timeout=timeout)


@pytest.fixture
def tmpdir_count(tmp_path):
    """A private temporary folder for the subprocesses; the test asserts it is empty again afterwards."""
    d = tmp_path / "tmp"
    d.mkdir()
    return d


def read_csv(path: Path):
    from fmpy.util import read_csv as fmpy_read_csv

    return fmpy_read_csv(str(path))


# -- termination requests: the Stair model in FMI 2 and FMI 3 -------------------------------------------


@pytest.mark.parametrize("name", ["Stair2", "Stair3"])
def test_stair_terminates_normally_and_equals_fmpy(name, fmus, tmp_path, tmpdir_count):
    from fmpy import simulate_fmu

    sc = write(tmp_path / "stair.toml", f"""
        stop = {STAIR_STOP}
        step = {STAIR_STEP}
        record = ["stair.counter"]
        [fmus.stair]
        fmu = "{fmus[name]}"
    """)
    assert os.listdir(tmpdir_count) == []
    p = cli("run", str(sc), "-o", str(tmp_path / "out"), "--no-plots", tmp=tmpdir_count, cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert "terminated" in p.stdout and "'stair'" in p.stdout and "t=9 s" in p.stdout
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["status"] == "terminated" and summary["terminated_by"] == "stair"
    assert summary["simulated_time_s"] == pytest.approx(9.0, abs=1e-12)
    ours = read_csv(tmp_path / "out" / "results.csv")
    ref = simulate_fmu(str(fmus[name]), start_time=0.0, stop_time=STAIR_STOP, output_interval=STAIR_STEP,
                       output=["counter"])
    # the same rows, up to and including the t = 9 s row of the step that asked to terminate
    assert len(ours) == len(ref) == 46
    assert ref["time"][-1] == pytest.approx(9.0) and ref["counter"][-1] == 10
    # times: both are start + k * step in float64, computed the same way (exact equality)
    np.testing.assert_array_equal(ours["time"], ref["time"])
    np.testing.assert_array_equal(ours["stair.counter"], ref["counter"])
    assert os.listdir(tmpdir_count) == []


def test_discard_without_termination_request_fails(fmus, tmp_path, tmpdir_count):
    sc = write(tmp_path / "discard.toml", f"""
        stop = 1.0
        step = 0.1
        record = ["f.y"]
        [fmus.f]
        fmu = "{fmus['Fault']}"
        parameters = {{ mode = 6.0, t_fault = 0.5 }}
    """)
    p = cli("run", str(sc), "-o", str(tmp_path / "out"), "--no-plots", tmp=tmpdir_count, cwd=tmp_path)
    assert p.returncode == 1
    assert "'f'" in p.stderr and "discard" in p.stderr and len(p.stderr.strip().splitlines()) == 1
    assert json.loads((tmp_path / "out" / "summary.json").read_text())["status"] == "failed"
    assert len(read_csv(tmp_path / "out" / "results.csv")) == 6  # t = 0 .. 0.5
    assert os.listdir(tmpdir_count) == []
