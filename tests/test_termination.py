"""Termination and ownership as a real process sees them: SIGTERM and SIGHUP as Ctrl-C, kill -9's leftovers,
one writer per output folder, and an FMU whose child process outlives its step.

Each case runs the ``workbench`` command as a process (signals and locks are about processes); the runs are a
C FMU that takes 0.5 ms of wall clock per step, so that a signal lands mid-run on any machine.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest

from cosim_testfmus import C_MODELS, C_TEMPLATE, _model_description, build_c_fmu

_CMD = [sys.executable, "-c", "import sys; from workbench.cli import main; sys.exit(main())"]

#: The FMU's child process runs this (a marker found in /proc afterwards).
_MARKER = "987.6543"
#: The same for the slow FMU that starts a child (kill -9 of the workbench mid-run).
_SLOW_MARKER = "987.6544"


def _c_fmu(d: Path, name: str, spec: dict) -> Path:
    fmu = d / f"{name}.fmu"
    with zipfile.ZipFile(fmu, "w") as z:
        z.writestr("modelDescription.xml", _model_description(name, spec))
        z.writestr("sources/model.c", C_TEMPLATE % {k: spec[k] for k in ("nr", "start", "init", "calc", "step")})
    subprocess.run([str(Path(sys.executable).with_name("fmpy")), "compile", str(fmu)], check=True,
                   capture_output=True, cwd=d)
    return fmu


def _forking(spec: dict, marker: str) -> dict:
    """``spec`` whose first step starts a process that never ends and holds every descriptor it inherited."""
    out = dict(spec)
    out["step"] = ("{ extern int fork(void); extern int execlp(const char *, const char *, ...); "
                   "extern void _exit(int); static int started = 0; if (!started) { started = 1; "
                   f'if (fork() == 0) {{ execlp("sleep", "sleep", "{marker}", (char *)0); _exit(1); }} }} }} '
                   + spec["step"])
    return out


@pytest.fixture(scope="module")
def fmus(tmp_path_factory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("term_fmus")
    out = {"dahl": build_c_fmu("CDahlquist", d)}
    # CDahlquist whose first step starts a process that never ends and holds every descriptor it inherited
    spec = dict(C_MODELS["CDahlquist"])
    spec["step"] = ("{ extern int fork(void); extern int execlp(const char *, const char *, ...); "
                    "extern void _exit(int); static int started = 0; if (!started) { started = 1; "
                    f'if (fork() == 0) {{ execlp("sleep", "sleep", "{_MARKER}", (char *)0); _exit(1); }} }} }} '
                    + spec["step"])
    fmu = d / "CForker.fmu"
    with zipfile.ZipFile(fmu, "w") as z:
        z.writestr("modelDescription.xml", _model_description("CForker", spec))
        z.writestr("sources/model.c", C_TEMPLATE % {k: spec[k] for k in ("nr", "start", "init", "calc", "step")})
    subprocess.run([str(Path(sys.executable).with_name("fmpy")), "compile", str(fmu)], check=True,
                   capture_output=True, cwd=d)
    out["forker"] = fmu
    # CDahlquist that takes 0.5 ms of wall clock per step: a signal lands mid-run on any machine
    slow = dict(C_MODELS["CDahlquist"])
    slow["step"] = "{ extern int usleep(unsigned); usleep(500); } " + slow["step"]
    fmu = d / "CSlow.fmu"
    with zipfile.ZipFile(fmu, "w") as z:
        z.writestr("modelDescription.xml", _model_description("CSlow", slow))
        z.writestr("sources/model.c", C_TEMPLATE % {k: slow[k] for k in ("nr", "start", "init", "calc", "step")})
    subprocess.run([str(Path(sys.executable).with_name("fmpy")), "compile", str(fmu)], check=True,
                   capture_output=True, cwd=d)
    out["slow"] = fmu
    # the slow one whose first step starts a process that never ends
    out["slow_forker"] = _c_fmu(d, "CSlowForker", _forking(slow, _SLOW_MARKER))
    return out


def _scenario(d: Path, fmu: Path, stop: float, name: str = "s.toml") -> Path:
    p = d / name
    p.write_text(f'stop = {stop}\nstep = 0.001\nrecord = ["dahl.x"]\n[fmus.dahl]\nfmu = "{fmu}"\n')
    return p


def _default_signals() -> None:
    """In the command's process before it starts: the signals the tests send at their default dispositions.

    The workbench leaves a signal alone that whoever started it ignores (nohup ignores SIGHUP; a
    non-interactive shell starts its background jobs with SIGINT ignored), as Python does; a suite run
    from such a shell or under nohup would otherwise hand the commands those ignored signals.
    """
    for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(s, signal.SIG_DFL)


def _start(args: list[str], tmp: Path, cwd: Path) -> subprocess.Popen:
    env = {**os.environ, "TMPDIR": str(tmp)}
    return subprocess.Popen([*_CMD, *args], cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, preexec_fn=_default_signals)


def _wait_for_rows(tmp: Path, proc: subprocess.Popen, timeout: float = 60.0) -> None:
    """Until the run is stepping: its child extracted the FMU into the run's temporary folder, and 3 s more."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        assert proc.poll() is None, proc.communicate()
        if any(any(p.iterdir()) for p in tmp.glob("wb_cosim_*")):
            time.sleep(3.0)
            return
        time.sleep(0.05)
    raise AssertionError("the run did not start")


def _rows(csv: Path) -> int:
    return sum(1 for _ in open(csv)) - 1


@pytest.mark.parametrize("mode", ["isolated", "in-process"])
@pytest.mark.parametrize("sig, status", [(signal.SIGTERM, 143), (signal.SIGHUP, 129), (signal.SIGINT, 130)])
def test_a_signal_stops_a_run_as_ctrl_c(sig, status, mode, fmus, tmp_path):
    """The results so far are written and said, the temporary folder removed, the exit status 128 + signal;
    in a child process (the default) and in the workbench's own (``--in-process``: the master's loop ends the run)."""
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    out = tmp_path / "out"
    proc = _start(["run", str(_scenario(tmp_path, fmus["slow"], 60.0)), "-o", str(out), "--no-plots",
                   "--progress", "off", *(["--in-process"] if mode == "in-process" else [])], tmp, tmp_path)
    _wait_for_rows(tmp, proc)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == status, err
    name = {signal.SIGINT: "Ctrl-C"}.get(sig, signal.Signals(sig).name)
    assert f"interrupted ({name})" in err and "Traceback" not in err, err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted", err
    assert _rows(out / "results.csv") == summary["samples"] > 0, err
    assert os.listdir(tmp) == []


@pytest.mark.parametrize("mode, sig, status", [("isolated", signal.SIGTERM, 143), ("in-process", signal.SIGTERM, 143),
                                               ("in-process", signal.SIGHUP, 129)])
def test_a_signal_stops_a_batch_and_keeps_its_runs_rows(mode, sig, status, fmus, tmp_path):
    """Both runs in progress stop, each records "interrupted" with its rows so far; the batch says so, removes
    its temporary folders and exits 128 + signal."""
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    _scenario(tmp_path, fmus["slow"], 60.0)
    (tmp_path / "m.toml").write_text('scenario = "s.toml"\n[axes.seed]\nkey = "seed"\nvalues = [0, 1]\n')
    out = tmp_path / "out"
    proc = _start(["batch", str(tmp_path / "m.toml"), "-o", str(out), "--workers", "2", "--progress", "off",
                   *(["--in-process"] if mode == "in-process" else [])], tmp, tmp_path)
    _wait_for_rows(tmp, proc)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == status, err
    assert f"workbench batch: interrupted ({signal.Signals(sig).name})" in err and "Traceback" not in err, err
    for seed in (0, 1):
        run = out / "runs" / f"seed-{seed}"
        outcome = json.loads((run / "run.json").read_text())
        assert outcome["status"] == "interrupted", outcome
        assert _rows(run / "results.csv") > 0, outcome
    assert os.listdir(tmp) == []


def test_kill_9_leftovers_are_removed_by_the_next_command(fmus, tmp_path):
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    out = tmp_path / "out"
    proc = _start(["run", str(_scenario(tmp_path, fmus["slow"], 60.0)), "-o", str(out), "--no-plots",
                   "--progress", "off"], tmp, tmp_path)
    _wait_for_rows(tmp, proc)
    proc.kill()
    proc.communicate()
    time.sleep(0.5)
    left = os.listdir(tmp)
    assert [n for n in left if n.startswith(f"wb_cosim_{proc.pid}_")] == left and left, left  # it names its process
    p = _start(["selfcheck", "--poses", "1"], tmp, tmp_path)  # any command
    p.communicate(timeout=120)
    assert p.returncode == 0
    assert os.listdir(tmp) == []
    # the dead run's lock is not held: the folder can be written again
    p = _start(["run", str(_scenario(tmp_path, fmus["dahl"], 1.0)), "-o", str(out), "--no-plots",
                "--progress", "off"], tmp, tmp_path)
    o, e = p.communicate(timeout=120)
    assert p.returncode == 0, e


def test_one_writer_per_output_folder(fmus, tmp_path):
    """A second run into a folder in use is refused in one line; the first one's results are its own."""
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    out = tmp_path / "same"
    first = _start(["run", str(_scenario(tmp_path, fmus["slow"], 8.0)), "-o", str(out), "--no-plots",
                    "--progress", "off"], tmp, tmp_path)
    _wait_for_rows(tmp, first)
    second = _start(["run", str(_scenario(tmp_path, fmus["dahl"], 1.0, "t.toml")), "-o", str(out), "--no-plots",
                     "--progress", "off"], tmp, tmp_path)
    _, err = second.communicate(timeout=120)
    assert second.returncode == 2
    assert len(err.strip().splitlines()) == 1 and "another workbench command is writing it" in err, err
    assert f"pid {first.pid}" in err
    first.communicate(timeout=300)
    assert first.returncode == 0
    assert _rows(out / "results.csv") == 8001  # every row the first run's (8 s at 1 ms, and t = 0)


def _processes_with(marker: str) -> list[int]:
    found = []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            if marker.encode() in Path(f"/proc/{pid}/cmdline").read_bytes():
                found.append(int(pid))
        except OSError:
            pass
    return found


def test_an_fmus_child_process_ends_with_its_run(fmus, tmp_path):
    """The FMU's child holds the run's result pipe open and never ends: the run ends anyway, and so does it."""
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    sc = tmp_path / "f.toml"
    sc.write_text(f'stop = 1.0\nstep = 0.01\nrecord = ["dahl.x"]\n[fmus.dahl]\nfmu = "{fmus["forker"]}"\n')
    t0 = time.monotonic()
    p = _start(["run", str(sc), "-o", str(tmp_path / "out"), "--no-plots", "--progress", "off"], tmp, tmp_path)
    o, e = p.communicate(timeout=120)
    wall = time.monotonic() - t0
    assert p.returncode == 0, e
    assert _rows(tmp_path / "out" / "results.csv") == 101
    time.sleep(0.3)
    left = _processes_with(_MARKER)
    for pid in left:  # do not leave them on the machine whatever the outcome
        os.kill(pid, signal.SIGKILL)
    assert left == []
    assert wall < 60, wall  # not the per-call watchdog: the run did not wait on the pipe (generous: a loaded host)


def _group_of(pid: int) -> int | None:
    try:
        return int(Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()[2])
    except (OSError, ValueError, IndexError):
        return None


def _group_members(pgid: int) -> list[int]:
    return [int(p) for p in filter(str.isdigit, os.listdir("/proc")) if _group_of(int(p)) == pgid]


@pytest.mark.parametrize("command", ["run", "batch"])
def test_kill_9_of_the_workbench_ends_the_processes_its_fmus_started(command, fmus, tmp_path):
    """kill -9 of ``workbench run`` or ``batch``: within a few seconds no process of a run's group is left (the
    FMU's child included), and the next command leaves no temporary folder."""
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    sc = _scenario(tmp_path, fmus["slow_forker"], 60.0)
    if command == "run":
        args = ["run", str(sc), "-o", str(tmp_path / "out"), "--no-plots", "--progress", "off"]
    else:
        (tmp_path / "m.toml").write_text('scenario = "s.toml"\n[axes.seed]\nkey = "seed"\nvalues = [0, 1]\n')
        args = ["batch", str(tmp_path / "m.toml"), "-o", str(tmp_path / "out"), "--workers", "2", "--progress", "off"]
    proc = _start(args, tmp, tmp_path)
    try:
        t0 = time.monotonic()
        while not (sleepers := _processes_with(_SLOW_MARKER)):
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() - t0 < 120, "the FMU's child did not start"
            time.sleep(0.1)
        groups = {g for g in map(_group_of, sleepers) if g is not None}
        assert groups and os.getpgid(proc.pid) not in groups  # the FMU's child is in its run's group
        proc.kill()
        proc.wait(timeout=30)  # not communicate(): a process left over would hold its pipes open
        proc.stdout.close()
        proc.stderr.close()
        t0 = time.monotonic()
        while (left := [p for g in groups for p in _group_members(g)] + _processes_with(_SLOW_MARKER)) \
                and time.monotonic() - t0 < 5.0:
            time.sleep(0.05)
        assert left == [], left
        p = _start(["selfcheck", "--poses", "1"], tmp, tmp_path)  # any command
        p.communicate(timeout=120)
        assert p.returncode == 0
        assert os.listdir(tmp) == []
    finally:
        for pid in _processes_with(_SLOW_MARKER):  # do not leave them on the machine whatever the outcome
            os.kill(pid, signal.SIGKILL)
        if proc.poll() is None:
            proc.kill()


def test_the_next_command_ends_the_group_a_dead_runs_folder_names(tmp_path):
    """The guard's backstop: a dead process's run folder names a process group whose leader is dead too; the
    sweep every command starts with kills what is left of it, and leaves a group with a live leader alone."""
    from workbench.fmi.extract import GROUP_FILE, remove_dead_folders

    marker = "987.6545"
    shell = subprocess.Popen(["sh", "-c", f"sleep {marker} & exit 0"], process_group=0)
    shell.wait()  # the group's leader is dead; its sleep lives on in the group
    live = subprocess.Popen(["sleep", "987.6546"], process_group=0)  # a group whose leader lives
    dead_owner = subprocess.Popen(["true"])
    dead_owner.wait()
    try:
        for pgid, tag in ((shell.pid, "a"), (live.pid, "b")):
            d = tmp_path / f"wb_cosim_{dead_owner.pid}_{tag}"
            d.mkdir()
            (d / GROUP_FILE).write_text(f"{pgid}\n")
        assert _processes_with(marker)
        removed = remove_dead_folders(tmp_path)
        assert len(removed) == 2 and os.listdir(tmp_path) == []
        t0 = time.monotonic()
        while _processes_with(marker) and time.monotonic() - t0 < 5.0:
            time.sleep(0.05)
        assert _processes_with(marker) == []
        assert live.poll() is None  # not a dead run's group
    finally:
        for pid in _processes_with(marker):
            os.kill(pid, signal.SIGKILL)
        live.kill()
        live.wait()
