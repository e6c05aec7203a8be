"""Batch runs: matrix expansion and validation, local vs Dask execution, failures, resume, report numbers.

The matrices run a small loop of FMUs the workbench did not build (Dahlquist
and gain, see cosim_testfmus.py) through the workbench's seeded sensor FMU,
0.1 s at 1 ms, so that a run costs well under a second and the noise seed
changes the result.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest

from cosim_testfmus import build_test_fmus, run_cli, write
from workbench.batch.execute import BatchOptions, run_matrix
from workbench.batch.matrix import load_matrix
from workbench.batch.run_figures import read_results_csv
from workbench.batch.batch_report import write_batch_report
from workbench.errors import ScenarioError, WorkbenchError

TIMING = ("wall_time_s", "real_time_factor")


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    root = tmp_path_factory.mktemp("batch")
    fmus = build_test_fmus(root / "testfmus")
    write(root / "base.toml", f"""
        name = "loop"
        stop = 0.1
        step = 0.001
        seed = 0
        record = ["dahl.x", "gain.y"]
        [fmus.dahl]
        fmu = "{fmus['PyDahlquist']}"
        parameters = {{ k = -1.0, x0 = 1.5 }}
        [fmus.sens]
        fmu = "sensor"
        parameters = {{ sigma1 = 0.01 }}
        [fmus.gain]
        fmu = "{fmus['PyGain']}"
        parameters = {{ g = -2.0 }}
        [fmus.fail]
        fmu = "{fmus['PyFail']}"
        parameters = {{ t_fail = 100.0 }}
        [[connections]]
        from = "dahl.x"
        to = "sens.u1"
        [[connections]]
        from = "sens.y1"
        to = "gain.u"
        [[connections]]
        from = "gain.y"
        to = "dahl.u"
        [metrics]
        reference = ["dahl.x"]
        actual = ["gain.y"]
    """)
    write(root / "matrix.toml", """
        name = "small"
        scenario = "base.toml"
        [axes.model.values.complete]
        "fmus.dahl.parameters.k" = -1.0
        [axes.model.values.reduced]
        "fmus.dahl.parameters.k" = -3.0
        [axes.seed]
        key = "seed"
        values = [0, 1]
    """)
    write(root / "broken.toml", """
        name = "broken"
        scenario = "base.toml"
        [axes.trajectory]
        key = "fmus.fail.parameters.t_fail"
        values = { 1 = 100.0, 2 = 0.05, 3 = 100.0 }
    """)
    return root, root / "wbfmus"


def _rows(path: Path) -> list[dict]:
    with open(path) as fh:
        return list(csv.DictReader(fh))


def test_expansion_is_the_cartesian_product_in_file_order(setup):
    root, _ = setup
    m = load_matrix(root / "matrix.toml")
    assert [r.run_id for r in m.runs] == ["model-complete_seed-0", "model-complete_seed-1",
                                          "model-reduced_seed-0", "model-reduced_seed-1"]
    assert dict(m.runs[3].overrides) == {"fmus.dahl.parameters.k": -3.0, "seed": 1}
    one = load_matrix(root / "matrix.toml", only={"seed": ["1"]})
    assert [r.run_id for r in one.runs] == ["model-complete_seed-1", "model-reduced_seed-1"]


@pytest.mark.parametrize("body, key", [
    ('[axes.x]\nkey = "fmus.dahl.parameters.nope"\nvalues = [1.0]', "axes.x.key"),
    ('[axes.x]\nkey = "seed"\nvalues = []', "axes.x.values"),
    ('[axes.x.values.a]\n"fmus.ghost.parameters.k" = 1.0', "axes.x.values.a.fmus.ghost.parameters.k"),
    ('[axes.x]\nkey = "fmus.dahl.parameters"\nvalues = [1]', "axes.x.key"),
])
def test_bad_axes_are_refused_with_file_and_key(setup, body, key):
    root, _ = setup
    f = write(root / "bad.toml", 'scenario = "base.toml"\n' + body)
    with pytest.raises(ScenarioError) as exc:
        load_matrix(f)
    msg = str(exc.value)
    assert msg.startswith(f"{f}: {key}:") and "\n" not in msg


def test_a_run_whose_scenario_fails_validation_is_refused_before_anything_runs(setup, tmp_path):
    root, fmu_dir = setup
    # step = -1 is a scenario error (step > 0); "stop" is a top-level scalar key, always addressable
    f = write(root / "badrun.toml", 'scenario = "base.toml"\n[axes.seed]\nkey = "step"\nvalues = [0.001, -1.0]')
    with pytest.raises(ScenarioError) as exc:
        run_matrix(f, tmp_path / "out", BatchOptions(workers=1, fmu_dir=fmu_dir, progress="off"))
    assert str(exc.value).startswith(f"{f}: run seed--1.0:") and "step" in str(exc.value)
    assert not list((tmp_path / "out" / "runs").rglob("results.csv"))


def test_local_and_dask_give_identical_summaries_and_resume_skips(setup, tmp_path):
    root, fmu_dir = setup
    local = run_matrix(root / "matrix.toml", tmp_path / "local", BatchOptions(workers=2, fmu_dir=fmu_dir, progress="off"))
    assert local.n_failed == 0
    write_batch_report(local)

    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        dask = run_matrix(root / "matrix.toml", tmp_path / "dask",
                         BatchOptions(scheduler=cluster.scheduler_address, fmu_dir=fmu_dir, progress="off"))
    write_batch_report(dask)
    a, b = _rows(tmp_path / "local" / "summary.csv"), _rows(tmp_path / "dask" / "summary.csv")
    assert len(a) == 4
    strip = [{k: v for k, v in r.items() if k not in TIMING} for r in a]
    assert strip == [{k: v for k, v in r.items() if k not in TIMING} for r in b]
    # the seed changes the noise, the model axis changes the loop: the four RMS values all differ
    assert len({r["rms_error_mm"] for r in a}) == 4

    # a second call finds every result (same scenario content) and runs nothing
    again = run_matrix(root / "matrix.toml", tmp_path / "local", BatchOptions(workers=2, fmu_dir=fmu_dir, progress="off"))
    assert again.n_skipped == 4
    assert [o.rms_error_mm for o in again.outcomes] == [o.rms_error_mm for o in local.outcomes]
    # changing the content of one run (its k) reruns just that run
    write(root / "matrix2.toml", (root / "matrix.toml").read_text().replace("-3.0", "-4.0"))
    changed = run_matrix(root / "matrix2.toml", tmp_path / "local", BatchOptions(workers=2, fmu_dir=fmu_dir, progress="off"))
    assert changed.n_skipped == 2


def test_report_cell_is_recomputed_from_results_csv(setup, tmp_path):
    root, fmu_dir = setup
    res = run_matrix(root / "matrix.toml", tmp_path / "b", BatchOptions(workers=2, fmu_dir=fmu_dir, progress="off"))
    write_batch_report(res)
    rows = _rows(tmp_path / "b" / "table_rms.csv")
    cell = next(r for r in rows if r["model"] == "reduced")
    values = []
    for seed in ("0", "1"):
        _, cols = read_results_csv(tmp_path / "b" / "runs" / f"model-reduced_seed-{seed}" / "results.csv")
        values.append(1000 * math.sqrt(np.mean((cols["gain.y"] - cols["dahl.x"]) ** 2)))
    # the table prints 5 significant digits; results.csv holds 17, so rtol 1e-4 covers the rounding only
    np.testing.assert_allclose(float(cell["rms_mean_mm"]), np.mean(values), rtol=1e-4)
    half = 12.706 * np.std(values, ddof=1) / math.sqrt(2)  # t_{0.975, 1} = 12.706
    np.testing.assert_allclose(float(cell["ci95_high_mm"]), np.mean(values) + half, rtol=1e-4)
    # summary.csv holds the runs' own numbers to full precision
    s = {r["run_id"]: r for r in _rows(tmp_path / "b" / "summary.csv")}
    np.testing.assert_allclose(float(s["model-reduced_seed-0"]["rms_error_mm"]), values[0], rtol=1e-12)
    assert "Tracking error over seeds" in (tmp_path / "b" / "index.html").read_text()
    # the same outcomes as a table and a figure
    frame = res.to_pandas()
    assert list(frame["run_id"]) == [o.run_id for o in res.outcomes]
    assert list(frame["rms_error_mm"]) == [o.rms_error_mm for o in res.outcomes]
    assert list(frame.columns[:2]) == list(res.matrix.axis_names)
    assert [p.get_height() for p in res.plot().patches] == [o.rms_error_mm for o in res.outcomes]
    # a report from the recorded results alone (nothing run) has the same numbers
    from workbench.batch.execute import collect_batch

    again = collect_batch(root / "matrix.toml", tmp_path / "b")
    assert [o.rms_error_mm for o in again.outcomes] == [o.rms_error_mm for o in res.outcomes]


def test_a_broken_run_is_recorded_and_the_others_complete(setup, tmp_path):
    root, fmu_dir = setup
    res = run_matrix(root / "broken.toml", tmp_path / "br", BatchOptions(workers=2, fmu_dir=fmu_dir, progress="off"))
    status = {o.coords["trajectory"]: o for o in res.outcomes}
    assert status["1"].status == "ok" and status["3"].status == "ok"
    assert status["2"].status == "failed" and "failure injected at t=0.05" in status["2"].error
    write_batch_report(res)
    rows = {r["trajectory"]: r for r in _rows(tmp_path / "br" / "summary.csv")}
    assert rows["2"]["status"] == "failed" and "failure injected" in rows["2"]["error"]
    assert "Failed runs" in (tmp_path / "br" / "index.html").read_text()
    # the failed run is tried again on the next call, the finished ones are not
    again = run_matrix(root / "broken.toml", tmp_path / "br", BatchOptions(workers=2, fmu_dir=fmu_dir, progress="off"))
    assert again.n_skipped == 2 and again.n_failed == 1


def test_unreachable_scheduler_is_one_line_quickly(setup, tmp_path):
    import time

    root, fmu_dir = setup
    t0 = time.perf_counter()
    with pytest.raises(WorkbenchError) as exc:
        run_matrix(root / "matrix.toml", tmp_path / "x",
                  BatchOptions(scheduler="tcp://127.0.0.1:9", fmu_dir=fmu_dir, connect_timeout=2.0, progress="off"))
    assert "--scheduler tcp://127.0.0.1:9" in str(exc.value) and "\n" not in str(exc.value)
    assert time.perf_counter() - t0 < 30  # a generous bound: it must not hang (the timeout is 2 s)


def test_cli_bad_matrix_exits_2_with_one_line(setup, tmp_path):
    root, fmu_dir = setup
    f = write(root / "bad_cli.toml", 'scenario = "base.toml"\n[axes.x]\nkey = "nope.key"\nvalues = [1]')
    r = run_cli("batch", str(f), "-o", str(tmp_path / "o"), fmu_dir=fmu_dir)
    assert r.returncode == 2
    assert r.stderr.strip().count("\n") == 0 and "axes.x.key" in r.stderr and "Traceback" not in r.stderr


def test_a_report_says_what_it_could_not_compute(setup, tmp_path, caplog):
    """A run whose results.csv is gone: the report is written, and says so in the page and in a logged warning."""
    root, fmu_dir = setup
    res = run_matrix(root / "matrix.toml", tmp_path / "g", BatchOptions(workers=2, fmu_dir=fmu_dir, progress="off"))
    lost = res.outcomes[0].run_id
    (tmp_path / "g" / "runs" / lost / "results.csv").unlink()
    caplog.clear()
    with caplog.at_level("WARNING", logger="workbench"):
        page = write_batch_report(res).read_text()
    assert any(f"settled RMS of run {lost} not computed (FileNotFoundError" in r.getMessage() for r in caplog.records)
    assert "Settled RMS not computed for" in page and lost in page
    # the data come first and are complete
    assert len(_rows(tmp_path / "g" / "summary.csv")) == len(res.outcomes)


def test_a_figure_that_fails_is_a_note_and_a_logged_warning(caplog):
    from workbench.batch.run_figures import drawn

    def broken():
        raise KeyError("plant.q1")

    with caplog.at_level("WARNING", logger="workbench"):
        fig = drawn("Fig. 9", broken)
    assert fig.png is None and fig.failed
    assert fig.caption == "Not drawn: KeyError: 'plant.q1'."
    assert [(r.levelname, r.getMessage()) for r in caplog.records] == [
        ("WARNING", "report: Fig. 9: not drawn (KeyError: 'plant.q1')")]
    ok = drawn("Fig. 1", lambda: (b"png", "caption"))
    assert (ok.png, ok.caption, ok.failed) == (b"png", "caption", False)
