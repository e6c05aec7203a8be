"""The workbench's built FMUs run in a host Python where the workbench is not installed.

Each built FMU carries the workbench modules its slave imports (``workbench.fmu.builder.stage_self_contained``),
so a host needs only what ``HOST_NEEDS`` names. Checked here: every FMU runs in fmpy from a fresh virtual
environment with only fmpy, numpy and exudyn installed (one environment per test session), and gives the
same numbers as in the workbench's own process; the plant runs in libcosim from a fresh interpreter in
which importing the workbench fails.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
import venv
import zipfile
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from workbench.fmu.builder import HOST_NEEDS, build_fmu, host_note
from workbench.robot.prototype import scenarios_dir

#: The FMUs whose slaves import the workbench, each with parameters that make it do real work.
CASES = {
    "plant": {"prototype": "3"},
    "rig_plant": {"prototype": "rig", "elasticity": True},
    "trajectory": {"trajectory_file": str(scenarios_dir() / "trajectories" / "test_1.toml")},
    "sensor": {"sigma1": 1e-5, "resolution2": 1e-4, "seed": 3},
    "drive": {},
    "encoder": {},
}
#: The built controller too carries its modules, but needs python-control (and scipy) in the host: its
#: model-description note is checked, its run in the fresh environment is left out to keep it small.
NOTED = [*CASES, "controller"]

#: What the fresh environment gets: what HOST_NEEDS names for these FMUs (numpy, exudyn) and the host,
#: fmpy with the two packages its simulate_fmu imports (installed without the rest of its dependencies).
HOST_PACKAGES = ("numpy>=1.26,<2.3", "exudyn>=1.13.6,<1.14", "fmpy>=0.3.32,<0.4", "lxml", "attrs")

RUNNER = textwrap.dedent('''
    import json, sys
    import numpy as np
    from fmpy import read_model_description, simulate_fmu
    fmu, params, out = sys.argv[1], json.loads(sys.argv[2]), sys.argv[3]
    names = [v.name for v in read_model_description(fmu).modelVariables if v.causality == "output"]
    r = simulate_fmu(fmu, stop_time=0.05, step_size=1e-3, output_interval=1e-3, start_values=params,
                     output=names)
    np.save(out, np.column_stack([r[n] for n in r.dtype.names]).astype(float))
    print("workbench" in sys.modules, file=sys.stderr)
''')


@pytest.fixture(scope="session")
def host_python(tmp_path_factory) -> Path:
    """A fresh virtual environment without the workbench: fmpy, numpy, exudyn."""
    root = tmp_path_factory.mktemp("host") / "venv"
    venv.create(root, with_pip=True)
    py = root / "bin" / "python"
    r = subprocess.run([str(py), "-m", "pip", "install", "-q", "--disable-pip-version-check", "--no-deps",
                        *HOST_PACKAGES], capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-2000:]
    r = subprocess.run([str(py), "-c", "import workbench"], capture_output=True, text=True, cwd=root)
    assert r.returncode != 0 and "No module named 'workbench'" in r.stderr
    return py


def _run(python: Path | str, fmu: Path, params: dict, out: Path, cwd: Path) -> np.ndarray:
    script = out.with_suffix(".py")
    script.write_text(RUNNER)
    r = subprocess.run([str(python), str(script), str(fmu), json.dumps(params), str(out)], capture_output=True,
                       text=True, timeout=600, cwd=cwd)
    assert r.returncode == 0, r.stderr[-3000:]
    return np.load(out)


@pytest.mark.parametrize("name", list(CASES))
def test_fmu_runs_without_the_workbench(name, host_python, tmp_path):
    fmu = build_fmu(name)
    (tmp_path / "cwd").mkdir()
    alone = _run(host_python, fmu, CASES[name], tmp_path / "alone.npy", tmp_path / "cwd")
    # the same run in an interpreter that has the workbench: the FMU's own copy gives the same numbers
    # (same code, same floating-point operations: exact equality)
    here = _run(sys.executable, fmu, CASES[name], tmp_path / "here.npy", tmp_path / "cwd")
    assert alone.shape[0] == 51 and np.all(np.isfinite(alone))
    assert_allclose(alone, here, rtol=0, atol=0)
    if name in ("plant", "rig_plant", "trajectory"):
        assert np.ptp(alone[:, 1]) > 0  # it moved: the parameters reached the FMU's own copy


@pytest.mark.parametrize("name", NOTED)
def test_model_description_says_what_a_host_needs(name):
    with zipfile.ZipFile(build_fmu(name)) as z:
        md = z.read("modelDescription.xml").decode()
        doc = z.read("documentation/index.html").decode()
        names = z.namelist()
    assert host_note(name).split(";")[0].replace(">", "&gt;").replace("<", "&lt;") in md
    assert all(need.split(" ")[0].replace(">", "&gt;").replace("<", "&lt;") in doc for need in HOST_NEEDS[name])
    assert any(n.startswith("resources/wb3prs_") and n.endswith("/fmu/__init__.py") for n in names)
    if name in ("plant", "rig_plant"):
        assert any(n.endswith("/_data/models/prototypes/rig.toml") for n in names)


LIBCOSIM_RUNNER = textwrap.dedent('''
    import importlib.abc, sys

    class NoWorkbench(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path=None, target=None):
            if name == "workbench" or name.startswith("workbench."):
                raise ImportError(f"{name}: the workbench is not importable in this host")
            return None

    sys.meta_path.insert(0, NoWorkbench())
    import numpy as np
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    fmu, out, n = sys.argv[1], sys.argv[2], int(sys.argv[3])
    log_output_level(CosimLogLevel.ERROR)
    ex = CosimExecution.from_step_size(step_size=int(1e6))  # 1 ms, in nanoseconds
    idx = ex.add_local_slave(CosimLocalSlave(fmu_path=fmu, instance_name="plant"))
    vrs = {v.name.decode(): v.reference for v in ex.slave_variables(idx)}
    for i in (1, 2, 3):
        ex.real_initial_value(idx, vrs[f"tau{i}"], 128.0)
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    rows = []
    for k in range(n):
        assert ex.step(), f"libcosim step {k} failed"
        rows.append(obs.last_real_values(slave_index=idx, variable_references=[vrs[f"q{i}"] for i in (1, 2, 3)]))
    assert "workbench" not in sys.modules
    np.save(out, np.array(rows))
''')


def test_plant_runs_in_libcosim_without_the_workbench(tmp_path):
    import libcosimpy  # noqa: F401  (required: fails, never skips)

    fmu = build_fmu("plant")
    (tmp_path / "run.py").write_text(LIBCOSIM_RUNNER)
    r = subprocess.run([sys.executable, str(tmp_path / "run.py"), str(fmu), str(tmp_path / "q.npy"), "50"],
                       capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-3000:]
    q = np.load(tmp_path / "q.npy")
    # the same 50 steps in the workbench's own master: the same FMU, the same inputs, the same numbers
    # (1e-12 m: the same arithmetic; libcosim and the master order nothing differently for one FMU)
    from fmpy import simulate_fmu

    res = simulate_fmu(str(fmu), stop_time=0.05, step_size=1e-3, output_interval=1e-3,
                       start_values={f"tau{i}": 128.0 for i in (1, 2, 3)}, output=["q1", "q2", "q3"])
    assert_allclose(q, np.column_stack([res["q1"], res["q2"], res["q3"]])[1:], rtol=0, atol=1e-12)
