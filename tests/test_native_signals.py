"""Native trajectory, sensor and controller FMUs: equal to the Python FMUs bit for bit, and the fallback without a compiler."""

from __future__ import annotations

import csv
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

ROOT = Path(__file__).resolve().parents[1]
TRAJECTORIES = sorted((ROOT / "scenarios" / "trajectories").glob("*.toml"))

pytestmark = pytest.mark.skipif(shutil.which(os.environ.get("CC", "cc")) is None, reason="needs a C compiler")


@pytest.fixture(scope="module")
def fmu_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("fmus")


class _Slave:
    """One FMU instance stepped through fmpy's plain FMI 2 calls (no workbench code between)."""

    def __init__(self, path: Path, name: str):
        self.md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.s = FMU2Slave(guid=self.md.guid, unzipDirectory=extract(str(path)),
                           modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        self.s.instantiate()
        self.s.setupExperiment(startTime=0.0)
        self.s.enterInitializationMode()

    def refs(self, names):
        return [self.vr[n] for n in names]

    def close(self):
        self.s.terminate()
        self.s.freeInstance()


def _trajectory_rows(path: Path, file: str, steps: int, h: float) -> np.ndarray:
    f = _Slave(path, "traj")
    f.s.setString(f.refs(["trajectory_file"]), [file])
    f.s.exitInitializationMode()
    outs = f.refs([f"{p}{i}" for p in ("qd", "dqd", "ddqd") for i in (1, 2, 3)])
    rows, t = [f.s.getReal(outs)], 0.0
    for _ in range(steps):
        f.s.doStep(t, h)
        t += h
        rows.append(f.s.getReal(outs))
    f.close()
    return np.array(rows)


@pytest.mark.parametrize("trajectory", TRAJECTORIES, ids=lambda p: p.stem)
def test_native_trajectory_equals_python(trajectory, fmu_dir):
    from workbench.fmu.builder import build_fmu
    from workbench.fmu.native_signals import build_native_trajectory

    native = build_native_trajectory(trajectory, fmu_dir / "native")
    python = build_fmu("trajectory", fmu_dir)
    # one period and a half at the study's 1 kHz step (15000 samples at f = 0.1 Hz), the FMI start value included
    steps = int(round(1.5 / load_f(trajectory) / 1e-3))
    a = _trajectory_rows(python, str(trajectory), steps, 1e-3)
    b = _trajectory_rows(native, str(trajectory), steps, 1e-3)
    # the same traced program, rendered as Python and as C: the same floats
    assert_allclose(b, a, rtol=0, atol=0)
    assert np.array_equal(a, b)


def load_f(path: Path) -> float:
    from workbench.robot.trajectory import load_trajectory

    return load_trajectory(path).f


def test_native_trajectory_refuses_another_file(fmu_dir, tmp_path):
    from workbench.fmu.native_signals import build_native_trajectory

    native = build_native_trajectory(TRAJECTORIES[0], fmu_dir / "native")
    other = tmp_path / "other.toml"
    other.write_bytes(TRAJECTORIES[0].read_bytes() + b"\n# changed\n")
    f = _Slave(native, "traj")
    f.s.setString(f.refs(["trajectory_file"]), [str(other)])
    with pytest.raises(Exception):
        f.s.exitInitializationMode()


def _sensor_rows(path: Path, seed: int, steps: int) -> np.ndarray:
    f = _Slave(path, "sens")
    f.s.setInteger(f.refs(["seed"]), [seed])
    f.s.setReal(f.refs([f"sigma{k}" for k in range(1, 7)]), [0.0, 1e-6, 0.0, 5e-4, 5e-4, 1.0])
    f.s.setReal(f.refs([f"resolution{k}" for k in range(1, 7)]), [1e-6, 1e-6, 0.0, 0.0, 1e-3, 0.0])
    ins, outs = f.refs([f"u{k}" for k in range(1, 7)]), f.refs([f"y{k}" for k in range(1, 7)])
    rng = np.random.default_rng(7)
    f.s.setReal(ins, list(rng.normal(size=6)))
    rows = [f.s.getReal(outs)]  # initialisation mode: the first sample of the seed
    f.s.exitInitializationMode()
    rows.append(f.s.getReal(outs))
    t = 0.0
    for _ in range(steps):
        f.s.setReal(ins, list(0.3 * rng.normal(size=6)))
        f.s.doStep(t, 1e-3)
        t += 1e-3
        rows.append(f.s.getReal(outs))
    f.close()
    return np.array(rows)


@pytest.mark.parametrize("seed", [0, 1, 2**31 - 1])
def test_native_sensor_equals_python(seed, fmu_dir):
    from workbench.fmu.builder import build_fmu
    from workbench.fmu.native_signals import build_native_sensor, sensor_library

    if sensor_library() is None:
        pytest.skip("numpy has no libnpyrandom.a")
    a = _sensor_rows(build_fmu("sensor", fmu_dir), seed, 5000)
    b = _sensor_rows(build_native_sensor(fmu_dir / "native"), seed, 5000)
    # numpy's PCG64 stream and normal sampler, the same arithmetic: the same floats
    assert_allclose(b, a, rtol=0, atol=0)
    assert np.array_equal(a, b)


def test_without_a_compiler_the_python_fmus_run(monkeypatch, caplog):
    import logging

    from workbench.cosim import implementation
    from workbench.cosim.scenario_file import load_scenario

    monkeypatch.setenv("CC", "/nonexistent/cc")
    monkeypatch.delenv("WORKBENCH_FMUS_SAID", raising=False)
    monkeypatch.setattr(implementation, "_SAID", set())
    sc = load_scenario(ROOT / "scenarios" / "paper" / "base.toml")
    with caplog.at_level(logging.WARNING, logger="workbench.cosim.implementation"):
        first = implementation.apply_implementations(sc)
        second = implementation.apply_implementations(sc)
    assert first.used == second.used == {"sens": "python", "ctrl": "python", "plant": "python", "traj": "python"}
    assert all(s.builtin for s in first.scenario.fmus)
    assert first.notes and "no C compiler" in first.notes[0]
    assert sum("no C compiler" in r.getMessage() for r in caplog.records) == 1  # said once


MATRIX = """
name = "native-check"
scenario = "{base}"
[axes.prototype.values.3]
"fmus.plant.parameters.prototype" = "3"
"fmus.ctrl.parameters.prototype" = "3"
[axes.model.values.complete]
"fmus.ctrl.parameters.variant" = "pdplus"
"fmus.ctrl.parameters.model" = "file:{root}/models/identified/prototype3/complete.toml"
[axes.model.values.reduced]
"fmus.ctrl.parameters.variant" = "pdplus"
"fmus.ctrl.parameters.model" = "file:{root}/models/identified/prototype3/reduced.toml"
[axes.model.values.true]
"fmus.ctrl.parameters.variant" = "pdplus"
"fmus.ctrl.parameters.model" = "true"
[axes.seed]
key = "seed"
values = [0, 1]
"""


def _summary(path: Path) -> list[dict]:
    with open(path) as fh:
        rows = list(csv.DictReader(fh))
    for r in rows:  # timings are not results
        del r["wall_time_s"], r["real_time_factor"]
    return rows


def test_short_study_matrix_same_summary_native_or_python(tmp_path, monkeypatch):
    from workbench.batch.execute import BatchOptions, run_matrix
    from workbench.batch.batch_report import write_summary_csv
    from workbench.study.implementations import implementation_counts

    base = tmp_path / "base.toml"
    base.write_text(f'extends = "{ROOT / "scenarios" / "paper" / "base.toml"}"\nstop = 1.0\n')
    matrix = tmp_path / "matrix.toml"
    matrix.write_text(MATRIX.format(base=base, root=ROOT))
    fmus = tmp_path / "fmus"
    out = {}
    for impl in ("native", "python"):
        monkeypatch.setenv("WORKBENCH_FMUS", impl)
        batch = run_matrix(matrix, tmp_path / impl, BatchOptions(workers=1, fmu_dir=fmus))
        out[impl] = _summary(write_summary_csv(batch, tmp_path / f"{impl}.csv"))
        used = {o.run_id: o for o in batch.outcomes}
        assert len(used) == 6 and all(o.status == "ok" for o in batch.outcomes)
        counts = implementation_counts(batch)  # what the study's report says ran
        assert counts["traj"] == {impl: 6} and counts["ctrl"] == {impl: 6}
    import json

    ran = json.loads((tmp_path / "native" / "runs" / "prototype-3_model-complete_seed-0" / "summary.json").read_text())
    assert ran["implementations"] == {"sens": "native", "ctrl": "native", "plant": "python", "traj": "native"}
    ran = json.loads((tmp_path / "native" / "runs" / "prototype-3_model-true_seed-1" / "summary.json").read_text())
    assert ran["implementations"]["ctrl"] == "native"  # the prototype's own friction law, folded in too
    ran = json.loads((tmp_path / "python" / "runs" / "prototype-3_model-complete_seed-0" / "summary.json").read_text())
    assert set(ran["implementations"].values()) == {"python"}
    # every result column, to the last digit written (17 significant digits)
    assert out["native"] == out["python"]


def test_native_build_without_a_compiler_builds_nothing(monkeypatch, capsys, tmp_path):
    from workbench.cli.build import build_main
    from workbench.fmu.native_signals import build_native_all

    monkeypatch.setenv("CC", "/nonexistent/cc")
    assert build_native_all() == {}

    class Args:
        names = ["trajectory"]
        output = str(tmp_path)
        force = False

    assert build_main(Args()) == 0  # named FMUs: only those, nothing said about native ones
    assert "C compiler" not in capsys.readouterr().err


def _fmi3(path: Path, name: str):
    from fmpy.fmi3 import FMU3Slave

    md = read_model_description(str(path))
    s = FMU3Slave(guid=md.guid, unzipDirectory=extract(str(path)), modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName=name)
    s.instantiate()
    s.enterInitializationMode(startTime=0.0)
    return s, {v.name: v.valueReference for v in md.modelVariables}


def test_fmi3_natives_validate_and_equal_the_python_fmus(fmu_dir):
    from fmpy.validation import validate_fmu

    from workbench.fmu.builder import build_fmu
    from workbench.fmu.native_signals import build_native_sensor, build_native_trajectory, sensor_library

    file = TRAJECTORIES[-1]
    t3 = build_native_trajectory(file, fmu_dir / "native", fmi_version=3)
    assert validate_fmu(str(t3)) == []
    s, vr = _fmi3(t3, "traj")
    s.setString([vr["trajectory_file"]], [str(file)])
    s.exitInitializationMode()
    outs = [vr[f"{p}{i}"] for p in ("qd", "dqd", "ddqd") for i in (1, 2, 3)]
    rows, t = [s.getFloat64(outs)], 0.0
    for _ in range(3000):
        s.doStep(t, 1e-3)
        t += 1e-3
        rows.append(s.getFloat64(outs))
    assert s.getFloat64([vr["time"]])[0] == t
    s.terminate()
    s.freeInstance()
    # FMI 3 is the same C behind another API: the Python FMU's floats
    assert np.array_equal(np.array(rows), _trajectory_rows(build_fmu("trajectory", fmu_dir), str(file), 3000, 1e-3))
    if sensor_library() is not None:
        assert validate_fmu(str(build_native_sensor(fmu_dir / "native", fmi_version=3))) == []


@pytest.mark.parametrize("record, native", [('["ctrl.tau1", "plant.q1"]', True), ('["ctrl.loop_stable"]', False),
                                            ('["ctrl.*"]', False)])
def test_controller_stays_python_when_its_report_outputs_are_used(tmp_path, record, native):
    from workbench.cosim.implementation import apply_implementations
    from workbench.cosim.scenario_file import load_scenario

    f = tmp_path / "s.toml"
    f.write_text(f'extends = "{ROOT / "scenarios" / "paper" / "base.toml"}"\nrecord = {record}\n'
                 f'[fmus.ctrl.parameters]\nprototype = "3"\nmodel = "{ROOT / "models/identified/prototype3/complete.toml"}"\n')
    chosen = apply_implementations(load_scenario(f))
    assert chosen.used["ctrl"] == ("native" if native else "python")
    assert native or "report output" in chosen.notes[0]


def test_native_controller_found_again_by_its_index_in_another_process(tmp_path, monkeypatch):
    """A process that generated a native controller leaves an index entry; a process that finds it takes
    the FMU without tracing the laws again, and an edited workbench source misses it (the key holds the
    digest of the sources)."""
    import workbench.fmu.native_build as nb
    from workbench.cosim import implementation as impl
    from workbench.cosim.scenario_file import load_scenario
    monkeypatch.setenv("WORKBENCH_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr(impl, "_CONTROLLERS", {})
    f = tmp_path / "s.toml"
    f.write_text(f'extends = "{ROOT / "scenarios" / "paper" / "base.toml"}"\n'
                 '[fmus.ctrl]\nimplementation = "native"\n[fmus.ctrl.parameters]\nprototype = "3"\n'
                 f'model = "{ROOT / "models/identified/prototype3/complete.toml"}"\n')
    first = impl.apply_implementations(load_scenario(f))
    assert first.used["ctrl"] == "native"
    target = Path(next(s.source for s in first.scenario.fmus if s.name == "ctrl"))
    entries = list((tmp_path / "cache" / "native-fmus" / "index").iterdir())
    assert len(entries) == 1 and entries[0].read_text().strip() == target.name

    calls = []
    real = nb.native_controller_source
    monkeypatch.setattr(nb, "native_controller_source", lambda *a, **k: calls.append(1) or real(*a, **k))
    monkeypatch.setattr(impl, "_CONTROLLERS", {})  # as a new process: nothing generated here yet
    again = impl.apply_implementations(load_scenario(f))
    assert Path(next(s.source for s in again.scenario.fmus if s.name == "ctrl")) == target and calls == []

    monkeypatch.setattr(impl, "_CONTROLLERS", {})
    monkeypatch.setattr(impl, "_sources_digest", lambda: b"an edited workbench")
    impl.apply_implementations(load_scenario(f))
    assert calls == [1]  # generated again (the same source: the same FMU file, a second index entry)
    assert len(list((tmp_path / "cache" / "native-fmus" / "index").iterdir())) == 2


def test_the_python_fmus_carry_their_bytecode(fmu_dir):
    """Every Python source in a built FMU's resources has its bytecode beside it, hash-checked (valid however
    the FMU is unpacked; recompiled when the source is edited), so a process loading the FMU compiles nothing."""
    import importlib.util
    import sys
    import zipfile

    from workbench.fmu.builder import build_fmu

    path = build_fmu("plant", fmu_dir)
    with zipfile.ZipFile(path) as z:
        names = set(z.namelist())
        sources = sorted(n for n in names if n.startswith("resources/") and n.endswith(".py"))
        assert len(sources) > 20  # the slave, the bundled workbench modules, pythonfmu's own
        for src in sources:
            pyc = importlib.util.cache_from_source(src)
            assert pyc in names and sys.implementation.cache_tag in pyc, src
            data = z.read(pyc)
            assert data[:4] == importlib.util.MAGIC_NUMBER
            assert int.from_bytes(data[4:8], "little") == 0b11, src  # hash-based, checked (PEP 552)
            assert data[8:16] == importlib.util.source_hash(z.read(src)), src
