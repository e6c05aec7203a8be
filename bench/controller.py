"""Benchmark of the controller: microseconds per PD+ step (true model, Model 1, Model 2) and operation counts.

Per model (Prototype 2's geometry), one PD+ step (warm-started forward
kinematics, the model's forces, the PD terms) through:

* in-process: :meth:`workbench.control.controller.Controller.torque` (its
  FK, forces and friction as one native kernel, switched on as the command
  line has them; generated Python with ``WORKBENCH_NATIVE=0``);
* the portable pythonfmu FMU (``workbench export controller``) through fmpy's
  low-level API: set 15 inputs + doStep + get 3 forces;
* the native C FMU (``--native``) through fmpy, the same calls;
* the native C FMU from the plain C host of :mod:`workbench.fmu.c_host`
  (no Python in the process; the ``us_per_step`` it prints, set + doStep + get).

Then the operation counts of the generated code for Model 1 and Model 2
(:func:`workbench.robot.codegen.model_terms_programs`: M, C, G separately,
as the paper counts them) beside the paper's Table II, and the counts of
the single regressor evaluation the native controller actually runs.

Asserts nothing; timings on a shared 2-core machine are noisy (best of
several repeats is shown), so it prints the reference workloads of
``bench/calibrate.py`` first, as the other benchmarks do.

Usage::

    python bench/controller.py [--steps 400] [--repeat 3] [--models DIR]

Model 1 and Model 2 are read from DIR/{complete,reduced}.toml (default
models/identified/prototype2/, or the output folder of ``workbench identify --prototype 2``)
when present; otherwise those rows are skipped.
"""

from __future__ import annotations

import os
import argparse
import re
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

__all__ = ["main", "PAPER_TABLE_II"]

#: The paper's Table II: (additions, multiplications) of M, C, G and their sum, Model 1 and Model 2.
PAPER_TABLE_II = {
    "Model 1": {"M": (639, 838), "C": (1247, 2989), "G": (91, 197), "M+C+G": (1974, 4024)},
    "Model 2": {"M": (46, 140), "C": (59, 222), "G": (31, 76), "M+C+G": (136, 438)},
}


def _inputs(n: int) -> np.ndarray:
    """Rows (qd, dqd, ddqd, q, dq) along a tilting reference near the home pose, measured slightly off."""
    from workbench.robot import load_prototype

    home = load_prototype(2).geometry.home
    t = np.arange(n) * 1e-3
    w = np.array([3.0, 4.0, 5.0])
    qd = home + 0.02 * np.sin(w * t[:, None])
    dqd = 0.02 * w * np.cos(w * t[:, None])
    ddqd = -0.02 * w**2 * np.sin(w * t[:, None])
    rng = np.random.default_rng(1)
    return np.hstack([qd, dqd, ddqd, qd + rng.normal(0, 1e-4, qd.shape), dqd + rng.normal(0, 1e-3, qd.shape)])


def _best(fn, repeat: int) -> float:
    return min(fn() for _ in range(repeat))


def bench_python(model_file: Path, u: np.ndarray, repeat: int) -> float:
    """us per :meth:`Controller.torque`."""
    from workbench.fmu.export_request import ControllerExport, workbench_controller

    ctrl = workbench_controller(ControllerExport("pdplus", model_file))
    rows = [tuple(map(list, r.reshape(5, 3))) for r in u]

    def run():
        ctrl.reset()
        t0 = time.perf_counter()
        for qd, dqd, ddqd, q, dq in rows:
            ctrl.torque(q, dq, qd, dqd, ddqd)
        return (time.perf_counter() - t0) / len(rows) * 1e6

    return _best(run, repeat)


def bench_fmpy(fmu: Path, u: np.ndarray, repeat: int) -> float:
    """us per set (15 inputs) + doStep + get (3 forces) through fmpy's low-level FMU2Slave."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    ins = [vr[f"{p}{i}"] for p in ("qd", "dqd", "ddqd", "q", "dq") for i in (1, 2, 3)]
    outs = [vr[f"tau{i}"] for i in (1, 2, 3)]
    s = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu)), modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName=fmu.stem)
    s.instantiate()
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.setReal(ins, list(u[0]))
    s.exitInitializationMode()
    rows = [list(r) for r in u]
    state = {"t": 0.0}

    def run():
        t = state["t"]
        t0 = time.perf_counter()
        for r in rows:
            s.setReal(ins, r)
            s.doStep(t, 1e-3)
            s.getReal(outs)
            t += 1e-3
        state["t"] = t
        return (time.perf_counter() - t0) / len(rows) * 1e6

    try:
        return _best(run, repeat)
    finally:
        s.terminate()
        s.freeInstance()


def bench_c_host(host: Path, fmu: Path, u: np.ndarray, repeat: int, tmp: Path) -> float:
    """us per step of the native FMU's binary in the plain C host (pure C timing)."""
    unz = tmp / f"{fmu.stem}_unz"
    zipfile.ZipFile(fmu).extractall(unz)
    guid = re.search(r'guid="([^"]+)"', (unz / "modelDescription.xml").read_text()).group(1)
    lib = next((unz / "binaries").glob("*/*.so"))
    # the native FMU's inputs are ordered q, dq, qd, dqd, ddqd (value references 0..14)
    qd, dqd, ddqd, q, dq = (u[:, 3 * k:3 * k + 3] for k in range(5))
    np.savetxt(tmp / "c_in.csv", np.hstack([q, dq, qd, dqd, ddqd]), delimiter=",", fmt="%.17g")
    best = np.inf
    for _ in range(repeat):
        r = subprocess.run([str(host), str(lib), guid, (unz / "resources").as_uri(), str(tmp / "c_in.csv"),
                            str(tmp / "c_out.csv"), "50"], capture_output=True, text=True, env={})
        if r.returncode != 0:
            raise RuntimeError(f"C host failed: {r.stderr.strip()}")
        best = min(best, float(re.search(r"us_per_step ([0-9.eE+-]+)", r.stdout).group(1)))
    return best


def operation_counts(model_file: Path) -> dict:
    """(additions, multiplications) of M, C, G, M+C+G and of the native controller's single evaluation."""
    from workbench.control.spec import ControllerSpec
    from workbench.fmu.native_build import native_controller_source
    from workbench.robot import load_prototype
    from workbench.robot.codegen import model_terms_programs
    from workbench.robot.dynamic_model import load_model

    model = load_model(model_file)
    geometry = load_prototype(model.prototype or 2).geometry
    flat = model.expanded()
    progs = model_terms_programs(geometry, [int(c) for c in flat.column_indices], [float(v) for v in flat.values])
    out = {k: (p.count().additions, p.count().multiplications) for k, p in progs.items()}
    out["M+C+G"] = tuple(sum(out[k][i] for k in ("M", "C", "G")) for i in (0, 1))
    gen = native_controller_source(ControllerSpec("pdplus", 1.0, 1.0, model, "model"), geometry)
    out["native W p"] = (gen.operations.additions, gen.operations.multiplications)
    out["FK step"] = (gen.fk_operations.additions, gen.fk_operations.multiplications)
    out["parameters"] = model.size
    return out


def main(argv: list[str] | None = None) -> int:
    """Print microseconds per controller step and the operation counts beside Table II."""
    os.environ.setdefault("WORKBENCH_NATIVE", "1")  # native kernels on, as the command line has them
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--models", type=Path, default=ROOT / "models" / "identified" / "prototype2",
                    help="folder with complete.toml (Model 1) and reduced.toml (Model 2)")
    args = ap.parse_args(argv)
    from calibrate import calibration_line

    from workbench.fmu.c_host import build_c_host
    from workbench.fmu.export_request import ControllerExport
    from workbench.fmu.native_export import export_native_controller
    from workbench.fmu.portable_export import export_controller
    from workbench.robot import load_prototype
    from workbench.robot.dynamic_model import save_model, true_model

    print(calibration_line())  # the host's speed right now: compare figures only next to these
    u = _inputs(args.steps)
    with tempfile.TemporaryDirectory(prefix="wb_bench_ctrl_") as tmp:
        tmp = Path(tmp)
        host = build_c_host(tmp / "host")
        models = {"true model": save_model(true_model(load_prototype(2)), tmp / "true.toml")}
        for kind, label in (("complete", "Model 1"), ("reduced", "Model 2")):
            f = args.models / f"{kind}.toml"
            models[label] = f if f.is_file() else None
        print(f"PD+ controller step (FK warm start + model forces + PD), Prototype 2, us per step "
              f"(best of {args.repeat} x {args.steps} steps; shared 2-core machine, noisy)")
        print(f"  {'model':12s} {'params':>6s} {'object':>8s} {'pythonfmu':>10s} {'native':>8s} {'native':>8s}")
        print(f"  {'':12s} {'':6s} {'in-proc':>8s} {'via fmpy':>10s} {'via fmpy':>8s} {'C host':>8s}")
        counts = {}
        kind_of = {"Model 1": "complete", "Model 2": "reduced"}
        for label, f in models.items():
            if f is None:
                print(f"  {label:12s} (no {args.models / (kind_of[label] + '.toml')} yet)")
                continue
            exp = ControllerExport("pdplus", f)
            py = bench_python(f, u, args.repeat)
            pfmu = export_controller(exp, tmp / f"{label.replace(' ', '_')}_py.fmu")
            nfmu = export_native_controller(exp, tmp / f"{label.replace(' ', '_')}_native.fmu").path
            fm = bench_fmpy(pfmu, u, args.repeat)
            nf = bench_fmpy(nfmu, u, args.repeat)
            nc = bench_c_host(host, nfmu, u, args.repeat, tmp)
            counts[label] = operation_counts(f)
            print(f"  {label:12s} {counts[label]['parameters']:6d} {py:8.1f} {fm:10.1f} {nf:8.2f} {nc:8.3f}")
        print()
        print("Operation counts of the generated code (additions +/-, multiplications x/div) vs the paper's Table II")
        print(f"  {'term':12s}" + "".join(f" {m + ' ours':>14s} {m + ' paper':>14s}" for m in ("Model 1", "Model 2")))
        for term in ("M", "C", "G", "M+C+G", "native W p", "FK step"):
            row = f"  {term:12s}"
            for m in ("Model 1", "Model 2"):
                ours = counts.get(m, {}).get(term)
                paper = PAPER_TABLE_II[m].get(term)
                row += f" {f'{ours[0]}/{ours[1]}' if ours else '-':>14s} {f'{paper[0]}/{paper[1]}' if paper else '':>14s}"
            print(row)
        if "true model" in counts:
            t = counts["true model"]
            print("  true model (all non-zero physical parameters): "
                  + ", ".join(f"{k} {t[k][0]}/{t[k][1]}" for k in ("M", "C", "G", "M+C+G", "native W p")))
        print("  'native W p' is what the native controller evaluates: one straight-line regressor times the")
        print("  parameters (M ddqd + C + G + friction at once, common subexpressions shared), not M, C, G apart.")
    return 0


if __name__ == "__main__":
    sys.exit(main())
