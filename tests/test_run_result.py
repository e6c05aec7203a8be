"""One result object per run: RunResult, its status one of RunStatus (every path of the master returns one)."""

import numpy as np
import pytest

from workbench.cosim.run_result import RunResult, RunStatus
from workbench.cosim.scenario_file import load_scenario
from workbench.fmi.status import FMIStatus, status_label

SCENARIO = "scenarios/examples/pdplus_prototype3.toml"


@pytest.fixture(scope="module")
def scenario():
    from pathlib import Path

    return load_scenario(Path(__file__).resolve().parents[1] / SCENARIO)


@pytest.mark.parametrize("word", ["ok", "terminated", "failed", "interrupted"])
def test_status_is_one_of_the_closed_set(scenario, word):
    r = RunResult(scenario=scenario, time=np.zeros(0), names=(), data=np.zeros((0, 0)), status=word)
    assert r.status is RunStatus(word) and r.status == word  # a member is its word (files and tables)


def test_an_unknown_status_is_refused(scenario):
    with pytest.raises(ValueError):
        RunResult(scenario=scenario, time=np.zeros(0), names=(), data=np.zeros((0, 0)), status="done")


def test_result_table_and_summary(scenario):
    t = np.array([0.0, 0.5, 1.0])
    r = RunResult(scenario=scenario, time=t, names=("a.x", "b.y"), data=np.column_stack([t, 2 * t]))
    table = r.to_pandas()
    assert list(table.columns) == ["a.x", "b.y"] and table.index.name == "time"
    np.testing.assert_allclose(table["b.y"].to_numpy(), 2 * t, rtol=0, atol=0)  # the same floats
    assert r.summary["status"] == "ok" and r.summary["samples"] == 3
    assert r.output is None


@pytest.mark.parametrize("code, label", [(0, "ok"), (1, "warning"), (2, "discard"), (3, "error"), (4, "fatal"),
                                         (5, "pending"), (16, "terminate"), (7, "status 7")])
def test_fmi_status_names(code, label):
    assert status_label(code) == label
    if label != "status 7":
        assert int(FMIStatus[label.upper()]) == code
