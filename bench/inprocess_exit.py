"""Exit check of in-process runs: the README's library example with its FMUs in the caller's process, N times.

Each run is a fresh interpreter that loads the README's scenario, runs it with
``MasterOptions(isolate=False)`` (the pythonfmu FMUs load into that interpreter)
and exits; the script counts the exit statuses (0 is a clean exit; -6 or 134 is
the abort at interpreter exit, "corrupted double-linked list"). Asserts nothing.

Usage::

    python bench/inprocess_exit.py                 # 200 runs of 0.05 s simulated
    python bench/inprocess_exit.py --runs 40 --stop 2.0
    python bench/inprocess_exit.py --cli           # `workbench run --in-process` instead of the library call
"""

from __future__ import annotations

import argparse
import collections
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))

__all__ = ["SCRIPT", "run_once", "main"]

#: The README's example, in-process, with the stop time as its argument.
SCRIPT = '''
import sys
from workbench import MasterOptions, load_scenario, run_scenario

scenario = load_scenario(sys.argv[1], overrides={"stop": float(sys.argv[2])})
run = run_scenario(scenario, options=MasterOptions(isolate=False))
print(run.status, run.summary["rms_error_mm"])
'''


def run_once(stop: float, cli: bool, folder: Path) -> tuple[int, str]:
    """One fresh interpreter: (exit status, the last line of its standard error)."""
    scenario = ROOT / "scenarios" / "examples" / "pdplus_prototype3.toml"
    if cli:
        short = folder / "short.toml"
        short.write_text(f'extends = "{scenario}"\nstop = {stop!r}\n')
        cmd = [sys.executable, "-m", "workbench", "run", str(short), "--in-process", "--no-plots", "--progress",
               "off", "-o", str(folder / "out")]
    else:
        (folder / "example.py").write_text(SCRIPT)
        cmd = [sys.executable, str(folder / "example.py"), str(scenario), repr(stop)]
    p = subprocess.run(cmd, capture_output=True, text=True, cwd=folder)
    tail = (p.stderr.strip().splitlines() or [""])[-1]
    return p.returncode, tail


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=200)
    ap.add_argument("--stop", type=float, default=0.05, help="simulated time per run, s")
    ap.add_argument("--cli", action="store_true", help="run `workbench run --in-process` instead")
    args = ap.parse_args(argv)
    from calibrate import calibration_line

    print(calibration_line())
    codes: collections.Counter[int] = collections.Counter()
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="wb_exit_") as tmp:
        for k in range(args.runs):
            code, tail = run_once(args.stop, args.cli, Path(tmp))
            codes[code] += 1
            if code != 0:
                print(f"run {k + 1}: exit {code}: {tail}", flush=True)
    wall = time.perf_counter() - t0
    what = "workbench run --in-process" if args.cli else "the README example with isolate=False"
    print(f"{args.runs} runs of {what} ({args.stop:g} s simulated each) in {wall:.0f} s: "
          + ", ".join(f"exit {c}: {n}" for c, n in sorted(codes.items())))
    return 0


if __name__ == "__main__":
    sys.exit(main())
