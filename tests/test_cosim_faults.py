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


# -- crashes, exit(), hangs, NaN: one line naming the FMU, the FMI call and the time; results kept ---------

FAULTS = {
    # mode: (what the line must say, rows kept: t = 0 .. 0.5)
    1: ("fmi2DoStep at t=0.5 s: the process crashed (SIGSEGV: segmentation fault)", 6),
    2: ("fmi2DoStep at t=0.5 s: the process ended with exit(3)", 6),
    3: ("fmi2DoStep at t=0.5 s: no answer within the timeout of 2 s (wall clock)", 6),
    5: ("fmi2DoStep at t=0.5 s: the process crashed (SIGABRT: abort())", 6),
    # NaN: the run goes on to the stop time and then fails, naming the FMU, the output and the first time
    4: ("output 'y' is nan at t=0.6 s, a non-finite value routed or in the metrics", 11),
}


def fault_scenario(path: Path, fmus, mode: float, t_fault: float = 0.5, route: bool = True) -> Path:
    # y is routed back to the FMU's own input u (echoed as yu): a NaN in it is fatal
    conn = '[[connections]]\nfrom = "f.y"\nto = "f.u"' if route else ""
    return write(path, f"""
        stop = 1.0
        step = 0.1
        record = ["f.y"]
        [fmus.f]
        fmu = "{fmus['Fault']}"
        parameters = {{ mode = {float(mode)}, t_fault = {t_fault} }}
        {conn}
    """)


def test_nan_only_recorded_is_a_visible_warning(fmus, tmp_path, tmpdir_count):
    sc = fault_scenario(tmp_path / "nan.toml", fmus, 4, route=False)
    p = cli("run", str(sc), "-o", str(tmp_path / "out"), "--no-plots", tmp=tmpdir_count, cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert "warning: FMU 'f' (Fault.fmu): output 'y' is nan at t=0.6 s, a non-finite value recorded" in p.stderr
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["status"] == "ok" and "output 'y' is nan" in summary["warnings"][0]


@pytest.mark.parametrize("mode", sorted(FAULTS), ids=["segfault", "exit", "hang", "nan", "abort"])
def test_fault_reported_in_one_line_with_results_kept(mode, fmus, tmp_path, tmpdir_count):
    expected, rows = FAULTS[mode]
    sc = fault_scenario(tmp_path / "fault.toml", fmus, mode)
    t0 = time.monotonic()
    p = cli("run", str(sc), "-o", str(tmp_path / "out"), "--no-plots", "--timeout", "2", tmp=tmpdir_count, cwd=tmp_path)
    assert time.monotonic() - t0 < 30
    assert p.returncode == 1, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in p.stderr, p.stderr
    assert "FMU 'f' (Fault.fmu)" in lines[0] and expected in lines[0], lines[0]
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["status"] == "failed" and expected in summary["error"]
    res = read_csv(tmp_path / "out" / "results.csv")
    assert len(res) == rows
    # every kept row is a completed step: y is the time reached (exact: the FMU copies t + h)
    good = res["time"] <= 0.5 + 1e-12
    np.testing.assert_array_equal(res["f.y"][good], res["time"][good])
    assert os.listdir(tmpdir_count) == []  # the child's FMU extraction is removed whatever happened


def test_ctrl_c_ends_a_hung_run_promptly_and_keeps_results(fmus, tmp_path, tmpdir_count):
    sc = fault_scenario(tmp_path / "hang.toml", fmus, 3)
    env = dict(os.environ, TMPDIR=str(tmpdir_count))
    p = subprocess.Popen([sys.executable, "-c", _CLI, "run", str(sc), "-o", str(tmp_path / "out"), "--no-plots"],
                         stderr=subprocess.PIPE, text=True, cwd=tmp_path, env=env,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    out = tmp_path / "out"
    deadline = time.monotonic() + 60  # until the child has extracted the FMU (then it reaches t = 0.5 s at once)
    while time.monotonic() < deadline and p.poll() is None and not list(tmpdir_count.glob("wb_cosim_*/fmu0/*.xml")):
        time.sleep(0.1)
    time.sleep(1.0)  # well inside the hung doStep from t = 0.5 s
    t0 = time.monotonic()
    p.send_signal(signal.SIGINT)
    err = p.communicate(timeout=30)[1]
    assert time.monotonic() - t0 < 5  # the child is killed after a 1 s grace
    assert p.returncode == 130, err
    assert "interrupted" in err and "FMU 'f'" in err and len(err.strip().splitlines()) == 1
    assert json.loads((out / "summary.json").read_text())["status"] == "interrupted"
    assert len(read_csv(out / "results.csv")) == 6
    assert os.listdir(tmpdir_count) == []


def test_isolated_run_equals_in_process_run(fmus, tmp_path):
    """The child-process path records the same numbers as the in-process master (NaN aside, exact)."""
    from workbench.cosim.master import MasterOptions
    from workbench.cosim.execution import simulate_scenario
    from workbench.cosim.scenario_file import load_scenario

    sc = load_scenario(fault_scenario(tmp_path / "ok.toml", fmus, 0))
    a = simulate_scenario(sc, MasterOptions(build_missing=False))
    b = simulate_scenario(sc, MasterOptions(build_missing=False, isolate=True))
    assert a.status == b.status == "ok" and a.names == b.names
    np.testing.assert_array_equal(a.time, b.time)
    np.testing.assert_array_equal(a.data, b.data)


# -- batches: a crash or a hang fails its run only; the report is written --------------------------------


def test_batch_with_crashing_and_hanging_runs_finishes(fmus, tmp_path, tmpdir_count):
    import csv

    fault_scenario(tmp_path / "base.toml", fmus, 0)
    m = write(tmp_path / "faults.toml", """
        scenario = "base.toml"
        [axes.mode]
        key = "fmus.f.parameters.mode"
        values = [0.0, 1.0, 2.0, 3.0]
    """)
    p = cli("batch", str(m), "-o", str(tmp_path / "out"), "--workers", "2", "--timeout", "3", "--progress", "off",
            tmp=tmpdir_count, cwd=tmp_path, timeout=180)
    assert p.returncode == 1, p.stderr
    assert "Traceback" not in p.stderr
    assert (tmp_path / "out" / "index.html").is_file()
    rows = {r["run_id"]: r for r in csv.DictReader(open(tmp_path / "out" / "summary.csv"))}
    assert rows["mode-0.0"]["status"] == "ok"
    for mode, what in (("1.0", "SIGSEGV"), ("2.0", "exit(3)"), ("3.0", "timeout of 3 s")):
        r = rows[f"mode-{mode}"]
        assert r["status"] == "failed"
        # the FMU, the FMI call and the simulated time are in summary.csv
        assert "FMU 'f' (Fault.fmu): fmi2DoStep at t=0.5 s" in r["error"] and what in r["error"], r["error"]
    assert os.listdir(tmpdir_count) == []


def _descendants(pid: int) -> set[int]:
    out, todo = set(), [pid]
    while todo:
        p = todo.pop()
        try:
            kids = Path(f"/proc/{p}/task/{p}/children").read_text().split()
        except OSError:
            continue
        for k in map(int, kids):
            if k not in out:
                out.add(k)
                todo.append(k)
    return out


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    except OSError:
        return False


@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="needs Linux /proc")
def test_kill_9_of_batch_leaves_no_worker_behind(fmus, tmp_path, tmpdir_count):
    fault_scenario(tmp_path / "base.toml", fmus, 3)  # every run hangs
    m = write(tmp_path / "hang.toml", """
        scenario = "base.toml"
        [axes.seed]
        key = "seed"
        values = [0, 1, 2, 3]
    """)
    env = dict(os.environ, TMPDIR=str(tmpdir_count))
    p = subprocess.Popen([sys.executable, "-c", _CLI, "batch", str(m), "-o", str(tmp_path / "out"), "--workers", "2",
                          "--progress", "off"], cwd=tmp_path, env=env, stdout=subprocess.DEVNULL,
                         stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 90
    kids: set[int] = set()
    while time.monotonic() < deadline:  # two workers, each with its run's child process
        kids = _descendants(p.pid)
        if len(list(tmpdir_count.glob("wb_cosim_*"))) >= 2 and len(kids) >= 4:
            break
        time.sleep(0.2)
    assert len(kids) >= 4, kids
    p.kill()
    p.wait()
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and any(_alive(k) for k in kids):
        time.sleep(0.1)
    assert not [k for k in kids if _alive(k)], "processes of the killed batch still run"
    # the killed runs could not remove their FMU folders; the next run removes those of dead processes
    assert len(list(tmpdir_count.glob("wb_cosim_*"))) >= 2
    ok = fault_scenario(tmp_path / "ok.toml", fmus, 0)
    r = cli("run", str(ok), "-o", str(tmp_path / "ok"), "--no-plots", tmp=tmpdir_count, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert os.listdir(tmpdir_count) == []


# -- nothing left in the temporary folder: validate, SSP runs (valid and refused) ---------------------------


def test_validate_and_ssp_leave_nothing_in_the_temporary_folder(fmus, tmp_path, tmpdir_count):
    sc = fault_scenario(tmp_path / "ok.toml", fmus, 0)
    cache = tmp_path / "cache" / "ssp"
    for _ in range(2):  # a second call finds nothing left by the first
        p = cli("validate", str(fmus["Fault"]), tmp=tmpdir_count, cwd=tmp_path)
        assert "Traceback" not in p.stderr
        assert os.listdir(tmpdir_count) == []
    ssp = tmp_path / "ok.ssp"
    p = cli("export", "ssp", str(sc), "-o", str(ssp), tmp=tmpdir_count, cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert os.listdir(tmpdir_count) == []
    p = cli("run", str(ssp), "-o", str(tmp_path / "out"), "--no-plots", tmp=tmpdir_count, cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert os.listdir(tmpdir_count) == []
    assert len(list(cache.glob("wb_ssp_*"))) == 1  # the extraction is kept in the bounded cache, not in the temp folder
    # a refused archive leaves no extraction behind
    import zipfile

    bad = tmp_path / "bad.ssp"
    with zipfile.ZipFile(ssp) as zin, zipfile.ZipFile(bad, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item)
            if item.filename == "SystemStructure.ssd":
                data = data.replace(b'.fmu"', b'_nope.fmu"', 1)  # a component whose FMU is not in the archive
            zout.writestr(item, data)
    p = cli("run", str(bad), "-o", str(tmp_path / "bad"), "--no-plots", tmp=tmpdir_count, cwd=tmp_path)
    assert p.returncode == 2 and "nope" in p.stderr and len(p.stderr.strip().splitlines()) == 1, p.stderr
    assert os.listdir(tmpdir_count) == []
    assert len(list(cache.glob("wb_ssp_*"))) == 1


@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="needs Linux /proc")
def test_ctrl_c_of_batch_ends_promptly(fmus, tmp_path, tmpdir_count):
    fault_scenario(tmp_path / "base.toml", fmus, 3)  # every run hangs
    m = write(tmp_path / "hang.toml", """
        scenario = "base.toml"
        [axes.seed]
        key = "seed"
        values = [0, 1, 2, 3]
    """)

    def session():  # a terminal's Ctrl-C goes to the whole foreground process group
        os.setsid()
        signal.signal(signal.SIGINT, signal.SIG_DFL)

    env = dict(os.environ, TMPDIR=str(tmpdir_count))
    p = subprocess.Popen([sys.executable, "-c", _CLI, "batch", str(m), "-o", str(tmp_path / "out"), "--workers", "2",
                          "--progress", "off"], cwd=tmp_path, env=env, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, preexec_fn=session)
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline and len(list(tmpdir_count.glob("wb_cosim_*"))) < 2:
        time.sleep(0.2)
    time.sleep(1.0)
    kids = _descendants(p.pid)
    t0 = time.monotonic()
    os.killpg(p.pid, signal.SIGINT)
    out, err = p.communicate(timeout=60)
    assert time.monotonic() - t0 < 15, "Ctrl-C must not wait for the runs not started"
    assert p.returncode == 130 and "Traceback" not in err, err
    states = [json.loads(f.read_text())["status"] for f in (tmp_path / "out" / "runs").glob("*/run.json")]
    assert states.count("interrupted") == 2 and len(states) == 2, states  # the two runs in progress
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and any(_alive(k) for k in kids):
        time.sleep(0.1)
    assert not [k for k in kids if _alive(k)]
    assert os.listdir(tmpdir_count) == []


def test_nan_in_a_metric_variable_fails_the_run(fmus, tmp_path, tmpdir_count):
    sc = fault_scenario(tmp_path / "m.toml", fmus, 4, route=False)
    sc.write_text(sc.read_text() + '\n[metrics]\nreference = ["f.y"]\nactual = ["f.yu"]\n')
    p = cli("run", str(sc), "-o", str(tmp_path / "out"), "--no-plots", tmp=tmpdir_count, cwd=tmp_path)
    assert p.returncode == 1 and "output 'y' is nan at t=0.6 s, a non-finite value routed or in the metrics" in p.stderr
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["status"] == "failed" and summary["rms_error_mm"] is None  # never "ok" with a null RMS


def test_ssp_export_never_packs_arbitrary_files(fmus, tmp_path, tmpdir_count):
    import zipfile

    def export(label: str) -> tuple[subprocess.CompletedProcess, Path]:
        sc = write(tmp_path / "s.toml", f"""
            stop = 1.0
            step = 0.1
            [fmus.f]
            fmu = "{fmus['Fault']}"
            parameters = {{ label = "{label}" }}
        """)
        out = tmp_path / "x.ssp"
        out.unlink(missing_ok=True)
        return cli("export", "ssp", str(sc), "-o", str(out), tmp=tmpdir_count, cwd=tmp_path), out

    # a file: parameter of another tool's FMU outside the scenario's folder is refused, nothing written
    p, out = export("file:/etc/passwd")
    assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1, p.stderr
    assert "fmus.f.parameters.label: a file inside the scenario's folder" in p.stderr and "/etc/passwd" in p.stderr
    assert not out.exists()
    # a plain string that happens to name a file is a string: never packed
    p, out = export("/etc/passwd")
    assert p.returncode == 0, p.stderr
    assert not [n for n in zipfile.ZipFile(out).namelist() if "passwd" in n]
    # a file: parameter inside the scenario's folder is packed
    (tmp_path / "data.txt").write_text("1 2 3\n")
    p, out = export("file:data.txt")
    assert p.returncode == 0, p.stderr
    assert [n for n in zipfile.ZipFile(out).namelist() if n.endswith("data.txt")]
    assert os.listdir(tmpdir_count) == []


def test_validate_survives_an_fmu_that_crashes(fmus, tmp_path, tmpdir_count):
    p = cli("validate", str(fmus["Crash"]), tmp=tmpdir_count, cwd=tmp_path)
    assert "Traceback" not in p.stderr
    assert p.returncode != 0
    text = p.stdout + p.stderr
    assert "the FMU ended the process while it was stepped with default parameters: the process crashed (SIGSEGV" in text
    assert os.listdir(tmpdir_count) == []


def test_per_call_watchdog_ends_a_hung_run_without_a_timeout(fmus, tmp_path, tmpdir_count):
    """No --timeout: the watchdog of one FMI call stops a hung doStep, names it and keeps the rows.

    The limit is set to 1.5 s here (the default, CALL_TIMEOUT_S, is ten minutes); the Fault FMU
    hangs in doStep from t = 0.5 s, and every step before it returns at once.
    """
    from workbench.cosim.isolate import CALL_TIMEOUT_S, run_isolated
    from workbench.cosim.master import MasterOptions
    from workbench.cosim.prepare import resolve_fmu_paths
    from workbench.cosim.scenario_file import load_scenario

    assert CALL_TIMEOUT_S >= 60.0  # a default no legitimate call of the workbench's FMUs comes near
    sc = load_scenario(fault_scenario(tmp_path / "hang.toml", fmus, 3))
    t0 = time.monotonic()
    res = run_isolated(sc, resolve_fmu_paths(sc, build=False), MasterOptions(), timeout=None, call_timeout=1.5)
    assert time.monotonic() - t0 < 20
    assert res.status == "failed"
    assert "FMU 'f' (Fault.fmu): fmi2DoStep at t=0.5 s: no answer within 1.5 s" in res.error
    assert "the limit of one FMI call" in res.error
    assert len(res.time) == 6  # t = 0 .. 0.5, the completed points
