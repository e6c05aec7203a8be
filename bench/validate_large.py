"""``workbench validate`` on model descriptions of 10^4 .. 10^6 variables: seconds per size (linear is the aim).

    python bench/validate_large.py [--sizes 10000 100000 1000000]

Each FMU is a model description only (parameters with a Real start value), so
the figure is the model description's checks: fmpy's validation (schema,
names, model structure) on one parse and the workbench's own. Prints wall and
CPU seconds and microseconds per variable, after the reference workloads of
``bench/calibrate.py`` (the machine is shared: compare figures next to those).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
import zipfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from calibrate import calibration_line  # noqa: E402


def write_fmu(path: Path, n: int) -> Path:
    rows = "\n".join(f'<ScalarVariable name="p{i}" valueReference="{i}" causality="parameter" variability="fixed">'
                     f'<Real start="0.5"/></ScalarVariable>' for i in range(n))
    md = (f'<?xml version="1.0" encoding="UTF-8"?>\n<fmiModelDescription fmiVersion="2.0" modelName="m" '
          f'guid="{{x}}" numberOfEventIndicators="0">\n<CoSimulation modelIdentifier="m"/>\n<ModelVariables>\n'
          f'{rows}\n</ModelVariables>\n<ModelStructure/>\n</fmiModelDescription>\n')
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("modelDescription.xml", md)
    return path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[10_000, 100_000, 1_000_000])
    a = ap.parse_args()
    from workbench.fmu.validation import validate

    print(calibration_line())
    with tempfile.TemporaryDirectory(prefix="wb_bench_0_") as tmp:
        for n in a.sizes:
            fmu = write_fmu(Path(tmp) / f"v{n}.fmu", n)
            w0, c0 = time.perf_counter(), time.process_time()
            report = validate(fmu, run=False)
            wall, cpu = time.perf_counter() - w0, time.process_time() - c0
            print(f"{n:>9d} variables: {wall:7.2f} s wall, {cpu:7.2f} s CPU, {1e6 * cpu / n:6.1f} us CPU per variable, "
                  f"{len(report.problems)} problem(s)")


if __name__ == "__main__":
    main()
