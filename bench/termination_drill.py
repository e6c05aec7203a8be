"""The termination drill: SIGTERM, SIGHUP, SIGINT and SIGKILL sent to ``workbench run`` and ``workbench batch``.

    python bench/termination_drill.py [--tree FOLDER]

Runs a C FMU that takes 0.5 ms of wall clock per step (so a signal lands mid-run on
any machine), sends each signal a few seconds in, and prints per case: the exit
status, the rows kept (results.csv of the run, or of each batch run), the temporary
folders left, the processes left, and whether the next command removed what was
left. ``--tree`` runs another tree's ``workbench`` package (put first on the path).
Nothing is timed.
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


def slow_fmu(d: Path) -> Path:
    sys.path.insert(0, str(ROOT / "tests"))
    from cosim_testfmus import C_MODELS, C_TEMPLATE, _model_description

    slow = dict(C_MODELS["CDahlquist"])
    slow["step"] = "{ extern int usleep(unsigned); usleep(500); } " + slow["step"]
    fmu = d / "CSlow.fmu"
    with zipfile.ZipFile(fmu, "w") as z:
        z.writestr("modelDescription.xml", _model_description("CSlow", slow))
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
    fmu = slow_fmu(base)
    (base / "s.toml").write_text(f'stop = 30.0\nstep = 0.001\nrecord = ["d.x"]\n[fmus.d]\nfmu = "{fmu}"\n')
    (base / "m.toml").write_text('scenario = "s.toml"\n[axes.seed]\nkey = "seed"\nvalues = [0, 1, 2, 3]\n')
    print(f"{'command':6s} {'signal':8s} {'exit':>5s}  {'rows kept':24s} {'tmp left':>8s} {'procs left':>10s}  "
          f"{'left after next command'}")
    for cmd in ("run", "batch"):
        for sig in (signal.SIGTERM, signal.SIGHUP, signal.SIGINT, signal.SIGKILL):
            tmp = base / f"tmp-{cmd}-{sig.name}"
            tmp.mkdir()
            out = base / f"out-{cmd}-{sig.name}"
            args = ["run", str(base / "s.toml"), "-o", str(out), "--no-plots", "--progress", "off"] if cmd == "run" \
                else ["batch", str(base / "m.toml"), "-o", str(out), "--workers", "2", "--progress", "off"]
            p = subprocess.Popen([sys.executable, "-c", boot, *args], cwd=base, env={**os.environ, "TMPDIR": str(tmp)},
                                 stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            time.sleep(8.0 if cmd == "run" else 14.0)
            kids = descendants(p.pid)
            p.send_signal(sig)
            try:
                p.communicate(timeout=60)
            except subprocess.TimeoutExpired:
                p.kill()
                p.communicate()
            time.sleep(2.0)
            if cmd == "run":
                kept = str(rows(out / "results.csv"))
            else:
                kept = "/".join(str(rows(out / "runs" / f"seed-{i}" / "results.csv")) for i in range(4))
            left = len(os.listdir(tmp))
            procs = sum(alive(k) for k in kids)
            subprocess.run([sys.executable, "-c", boot, "selfcheck", "--poses", "1"], cwd=base,
                           env={**os.environ, "TMPDIR": str(tmp)}, capture_output=True, text=True)
            after = len(os.listdir(tmp))
            rc = p.returncode if p.returncode >= 0 else f"-{-p.returncode}"
            print(f"{cmd:6s} {sig.name:8s} {rc!s:>5s}  {kept:24s} {left:8d} {procs:10d}  {after}")


if __name__ == "__main__":
    main()
