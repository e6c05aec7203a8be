"""The termination drill: SIGTERM, SIGHUP, SIGINT and SIGKILL sent to ``workbench run`` and ``workbench batch``.

    python bench/termination_drill.py [--tree FOLDER]

Runs a C FMU that takes 0.5 ms of wall clock per step (so a signal lands mid-run on
any machine), sends each signal a few seconds in, and prints per case: the exit
status, the rows kept (results.csv of the run, or of each batch run), the temporary
folders left, the processes left, the processes the FMU started that are left, and
what the next command left. Each case runs isolated (the default) and ``--in-process``.
The last cases are kill -9 with an FMU whose first step starts a process that never
ends (``sleep``). ``--tree`` runs another tree's ``workbench`` package (put first on
the path). Nothing is timed.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


#: What the forking FMU's child runs (found in /proc afterwards).
MARKER = "876.5432"


def slow_fmu(d: Path, fork: bool = False) -> Path:
    sys.path.insert(0, str(ROOT / "tests"))
    from cosim_testfmus import C_MODELS, C_TEMPLATE, _model_description

    slow = dict(C_MODELS["CDahlquist"])
    slow["step"] = "{ extern int usleep(unsigned); usleep(500); } " + slow["step"]
    name = "CSlow"
    if fork:
        name = "CSlowForker"
        slow["step"] = ("{ extern int fork(void); extern int execlp(const char *, const char *, ...); "
                        "extern void _exit(int); static int started = 0; if (!started) { started = 1; "
                        f'if (fork() == 0) {{ execlp("sleep", "sleep", "{MARKER}", (char *)0); _exit(1); }} }} }} '
                        + slow["step"])
    fmu = d / f"{name}.fmu"
    with zipfile.ZipFile(fmu, "w") as z:
        z.writestr("modelDescription.xml", _model_description(name, slow))
        z.writestr("sources/model.c", C_TEMPLATE % {k: slow[k] for k in ("nr", "start", "init", "calc", "step")})
    subprocess.run([str(Path(sys.executable).with_name("fmpy")), "compile", str(fmu)], check=True,
                   capture_output=True, cwd=d)
    return fmu


def rows(csv: Path) -> int:
    try:
        return sum(1 for _ in open(csv)) - 1
    except OSError:
        return 0


def descendants(pid: int) -> set[int]:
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


def with_marker() -> list[int]:
    out = []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            if MARKER.encode() in Path(f"/proc/{pid}/cmdline").read_bytes():
                out.append(int(pid))
        except OSError:
            pass
    return out


def alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    except OSError:
        return False


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tree", default=None)
    a = ap.parse_args()
    boot = "import sys; from workbench.cli import main; sys.exit(main())"
    if a.tree:
        boot = f"import sys; sys.path.insert(0, {str(Path(a.tree).resolve())!r}); " + boot.partition("; ")[2]
    base = Path(tempfile.mkdtemp(prefix="wb_drill_"))
    for fork in (False, True):
        fmu = slow_fmu(base, fork)
        (base / f"s{int(fork)}.toml").write_text(f'stop = 60.0\nstep = 0.001\nrecord = ["d.x"]\n[fmus.d]\nfmu = "{fmu}"\n')
        (base / f"m{int(fork)}.toml").write_text(f'scenario = "s{int(fork)}.toml"\n[axes.seed]\nkey = "seed"\n'
                                                 'values = [0, 1, 2, 3]\n')
    print(f"{'fmu':7s} {'command':6s} {'mode':10s} {'signal':8s} {'exit':>5s}  {'rows kept':24s} {'tmp left':>8s} "
          f"{'procs left':>10s} {'fmu procs':>9s}  {'tmp left after next command'}")
    cases = [(False, cmd, mode, sig) for cmd in ("run", "batch") for mode in ("isolated", "in-process")
             for sig in (signal.SIGTERM, signal.SIGHUP, signal.SIGINT, signal.SIGKILL)]
    cases += [(True, cmd, mode, signal.SIGKILL) for cmd in ("run", "batch") for mode in ("isolated", "in-process")]
    for fork, cmd, mode, sig in cases:
        label = f"{cmd}-{mode}-{sig.name}-{int(fork)}"
        tmp = base / f"tmp-{label}"
        tmp.mkdir()
        out = base / f"out-{label}"
        extra = ["--in-process"] if mode == "in-process" else []
        args = ["run", str(base / f"s{int(fork)}.toml"), "-o", str(out), "--no-plots", "--progress", "off"] \
            if cmd == "run" else ["batch", str(base / f"m{int(fork)}.toml"), "-o", str(out), "--workers", "2",
                                  "--progress", "off"]
        p = subprocess.Popen([sys.executable, "-c", boot, *args, *extra], cwd=base,
                             env={**os.environ, "TMPDIR": str(tmp)},
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, text=True)
        time.sleep(8.0 if cmd == "run" else 24.0)  # a batch starts its workers and their children first
        kids = descendants(p.pid)
        p.send_signal(sig)
        try:
            p.wait(timeout=60)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()
        time.sleep(2.0)
        if cmd == "run":
            kept = str(rows(out / "results.csv"))
        else:
            kept = "/".join(str(rows(out / "runs" / f"seed-{i}" / "results.csv")) for i in range(4))
        left = len(os.listdir(tmp))
        procs = sum(alive(k) for k in kids)
        fmu_procs = len(with_marker())
        subprocess.run([sys.executable, "-c", boot, "selfcheck", "--poses", "1"], cwd=base,
                       env={**os.environ, "TMPDIR": str(tmp)}, capture_output=True, text=True)
        after = len(os.listdir(tmp))
        for pid in with_marker():  # not left on the machine
            os.kill(pid, signal.SIGKILL)
        rc = p.returncode if p.returncode >= 0 else f"-{-p.returncode}"
        print(f"{'forking' if fork else 'slow':7s} {cmd:6s} {mode:10s} {sig.name:8s} {rc!s:>5s}  {kept:24s} "
              f"{left:8d} {procs:10d} {fmu_procs:9d}  {after}", flush=True)

if __name__ == "__main__":
    main()
