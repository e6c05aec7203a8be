"""Tests of ``workbench export controller``: the portable FMU in a clean venv, its description, bad input."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from workbench.control.controller import Controller
from workbench.control.spec import ControllerSpec
from workbench.errors import WorkbenchError
from workbench.fmu.bundle import bundle_modules
from workbench.fmu.export_request import DEFAULT_GAINS, ControllerExport
from workbench.fmu.portable_export import export_controller
from workbench.robot import load_prototype
from workbench.robot.dynamic_model import load_model, save_model, true_model

ROOT = Path(__file__).resolve().parents[1]

# Runs in the clean venv: numpy and fmpy only. Steps the FMU over recorded inputs, writes tau.
RUNNER = textwrap.dedent('''
    import importlib.util, sys
    import numpy as np
    for banned in ("workbench", "pythonfmu", "exudyn"):
        assert importlib.util.find_spec(banned) is None, f"{banned} importable in the clean venv"
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    fmu, inputs, out = sys.argv[1:4]
    md = read_model_description(fmu)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    names = [f"{p}{i}" for p in ("qd", "dqd", "ddqd", "q", "dq") for i in (1, 2, 3)]
    u = np.load(inputs)
    s = FMU2Slave(guid=md.guid, unzipDirectory=extract(fmu), modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName="ctrl")
    s.instantiate()
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.setReal([vr[n] for n in names], list(u[0]))
    s.exitInitializationMode()
    taus = [s.getReal([vr["tau1"], vr["tau2"], vr["tau3"]])]
    for k in range(len(u)):
        s.setReal([vr[n] for n in names], list(u[k]))
        s.doStep(k * 1e-3, 1e-3)
        taus.append(s.getReal([vr["tau1"], vr["tau2"], vr["tau3"]]))
    s.terminate()
    s.freeInstance()
    np.save(out, np.array(taus))
''')


@pytest.fixture(scope="session")
def clean_venv(tmp_path_factory) -> Path:
    """A venv with only numpy and fmpy, cached across sessions beside pytest's temporary folders."""
    base = tmp_path_factory.getbasetemp().parent / f"wb-clean-venv-py{sys.version_info[0]}{sys.version_info[1]}"
    py = base / "bin" / "python"
    ok = py.is_file() and subprocess.run([str(py), "-c", "import numpy, fmpy"], capture_output=True).returncode == 0
    if not ok:
        subprocess.run([sys.executable, "-m", "venv", "--clear", str(base)], check=True)
        r = subprocess.run([str(py), "-m", "pip", "install", "-q", "numpy", "fmpy"], capture_output=True, text=True)
        if r.returncode != 0:
            pytest.skip(f"cannot install numpy and fmpy into a clean venv: {r.stderr.strip().splitlines()[-1:]}")
    return py


@pytest.fixture(scope="module")
def model_file(tmp_path_factory) -> Path:
    """Model 2 of Prototype 2 (models/identified/), or its true model while none is identified."""
    reduced = ROOT / "models" / "identified" / "prototype2" / "reduced.toml"
    if reduced.is_file():
        return reduced
    return save_model(true_model(load_prototype(2)), tmp_path_factory.mktemp("model") / "prototype2-true.toml")


def recorded_inputs(n: int = 60, seed: int = 3) -> np.ndarray:
    """Reference and measured signals near the home pose: rows (qd, dqd, ddqd, q, dq) x 3 joints."""
    g = load_prototype(2).geometry
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 1e-3
    w = np.array([3.0, 4.0, 5.0])
    qd = g.home + 0.02 * np.sin(w * t[:, None])
    dqd = 0.02 * w * np.cos(w * t[:, None])
    ddqd = -0.02 * w**2 * np.sin(w * t[:, None])
    q = qd + rng.normal(0, 2e-4, qd.shape)
    dq = dqd + rng.normal(0, 2e-3, qd.shape)
    return np.hstack([qd, dqd, ddqd, q, dq])


def in_process(variant: str, model_file: Path | None, u: np.ndarray) -> np.ndarray:
    """workbench.control.Controller on the same inputs, in the same order as the FMU sees them.

    Built here from the files (not through the exporter), so the comparison checks the export too.
    """
    kp, kd = DEFAULT_GAINS[variant]
    model = load_model(model_file) if model_file is not None else None
    ctrl = Controller(ControllerSpec(variant, kp, kd, model, "model"), load_prototype(2).geometry)

    def step(row):
        qd, dqd, ddqd, q, dq = row.reshape(5, 3)
        return ctrl.torque(list(q), list(dq), list(qd), list(dqd), list(ddqd))

    return np.array([step(u[0])] + [step(r) for r in u])  # the first: at the end of initialisation


@pytest.mark.parametrize("variant", ["pdplus", "pd"])
def test_portable_fmu_in_clean_venv_matches_workbench(variant, clean_venv, model_file, tmp_path):
    exp = ControllerExport(variant, model_file if variant != "pd" else None)
    fmu = export_controller(exp, tmp_path / "ctrl.fmu")
    u = recorded_inputs()
    np.save(tmp_path / "u.npy", u)
    (tmp_path / "runner.py").write_text(RUNNER)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    r = subprocess.run([str(clean_venv), str(tmp_path / "runner.py"), str(fmu), str(tmp_path / "u.npy"),
                        str(tmp_path / "tau.npy")], cwd=tmp_path, env=env, capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    tau_fmu = np.load(tmp_path / "tau.npy")
    tau_wb = in_process(variant, model_file if variant != "pd" else None, u)
    assert tau_fmu.shape == tau_wb.shape == (len(u) + 1, 3)
    assert np.abs(tau_wb).max() > 10.0 and np.ptp(tau_wb) > 10.0  # tens to hundreds of N: not 0 == 0
    # the same code (a bundled copy of workbench.control and workbench.robot) runs on the same doubles
    # (parameters written with 17 digits); only numpy builds may differ in the last bit of a few
    # operations, so 1e-12 relative (forces ~1e2 N: ~1e-10 N) holds with a wide margin
    assert_allclose(tau_fmu, tau_wb, rtol=1e-12, atol=1e-12 * np.abs(tau_wb).max())


def test_portable_fmu_runs_no_compiler_and_writes_nothing_outside(clean_venv, model_file, tmp_path):
    """Even asked for native kernels, with a compiler on the PATH: no compiler runs, no file is written outside."""
    fmu = export_controller(ControllerExport("pdplus", model_file), tmp_path / "ctrl.fmu")
    u = recorded_inputs(20)
    work = tmp_path / "work"
    work.mkdir()
    np.save(work / "u.npy", u)
    (work / "runner.py").write_text(RUNNER)
    spy = tmp_path / "bin"
    spy.mkdir()
    marker = tmp_path / "compiler-ran"
    for name in ("cc", "gcc", "spy-cc"):  # a compiler that tells when it is run
        (spy / name).write_text(f"#!/bin/sh\necho \"$@\" >> {marker}\nexit 1\n")
        (spy / name).chmod(0o755)
    home, xdg, cache = tmp_path / "home", tmp_path / "xdg", tmp_path / "wbcache"
    for d in (home, xdg, cache):
        d.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    env.update(WORKBENCH_NATIVE="1", CC=str(spy / "spy-cc"), PATH=f"{spy}:{env.get('PATH', '')}", HOME=str(home),
               XDG_CACHE_HOME=str(xdg), WORKBENCH_CACHE=str(cache))
    before = sorted(p.name for p in work.iterdir())
    r = subprocess.run([str(clean_venv), str(work / "runner.py"), str(fmu), str(work / "u.npy"), str(work / "tau.npy")],
                       cwd=work, env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    assert not marker.exists(), marker.read_text()  # no compiler was run
    for d in (home, xdg, cache):
        assert list(d.rglob("*")) == [], (d, list(d.rglob("*")))  # nothing in the user's folders
    assert sorted(p.name for p in work.iterdir()) == sorted(before + ["tau.npy"])  # only the host's own output
    tau_wb = in_process("pdplus", model_file, u)
    # the Python path of the same law (no native kernels here, the bundled Python code): see the clean-venv test
    assert_allclose(np.load(work / "tau.npy"), tau_wb, rtol=1e-12, atol=1e-12 * np.abs(tau_wb).max())


def test_bundle_is_the_workbench_law_and_its_imports_only():
    mods = bundle_modules("workbench.control.controller", "workbench.robot.dynamic_model")
    assert {"workbench.control.controller", "workbench.control.evaluation", "workbench.control.spec",
            "workbench.robot.closed_form", "workbench.robot.dynamic_model", "workbench.errors"} <= set(mods)
    # nothing heavy and nothing that is not imported: no FMU, plant, co-simulation or batch code
    assert not [m for m in mods if m.split(".")[1:2] in (["fmu"], ["plant"], ["cosim"], ["batch"])]
    # the gain design is bundled with the controller it prepares, but importing the law loads no python-control
    loaded = subprocess.run([sys.executable, "-c", "import sys, workbench.control.controller, workbench.robot.dynamic_model; "
                             "print(sorted(m for m in ('control', 'fmpy', 'exudyn', 'pythonfmu') if m in sys.modules))"],
                            capture_output=True, text=True, check=True)
    assert loaded.stdout.strip() == "[]"


def test_model_description_units_and_exact_starts(model_file, tmp_path):
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    fmu = export_controller(ControllerExport("pdplus", model_file, (1e5, 2e5, 3e5), (1e4,)), tmp_path / "c.fmu")
    assert validate_fmu(str(fmu)) == []
    md = read_model_description(str(fmu))
    by = {v.name: v for v in md.modelVariables}
    assert by["Kp2"].unit == "N/m" and float(by["Kp2"].start) == 2e5 and float(by["Kd3"].start) == 1e4
    assert by["tau1"].unit == "N" and by["dq2"].unit == "m/s" and by["lr"].unit == "m"
    model = load_model(model_file).expanded()  # the exports take one parameter per regressor column
    for key, col, val in zip(model.keys, model.columns, model.values):
        v = by[f"theta_{key}"]
        assert float(v.start) == val  # bit-exact: written with 17 significant digits
        assert v.unit and col in v.description and v.description
    units = {col: by[f"theta_{key}"].unit for key, col in zip(model.keys, model.columns)}
    assert all(u == "N.s/m" for c, u in units.items() if c.startswith("Fv"))
    assert all(u == "kg" for c, u in units.items() if c.startswith("m") and c[1:].isdigit())


def test_validate_command_passes_on_exported_fmu(model_file, tmp_path):
    from workbench.fmu.validation import validate

    fmu = export_controller(ControllerExport("pdplus", model_file), tmp_path / "c.fmu")
    report = validate(fmu)
    assert report.problems == [], report.problems


@pytest.mark.parametrize("kwargs, output, message", [
    (dict(variant="pd", model="MODEL"), "c.fmu", "no model for variant pd"),
    (dict(variant="pdplus"), "c.fmu", "--model: a dynamic model file"),
    (dict(variant="pdplus", model="PROTO"), "c.fmu", "kind"),
    (dict(variant="pdplus", model="MODEL", kp=(0.0,)), "c.fmu", "--kp: positive finite gains"),
    (dict(variant="pdplus", model="MODEL", kd=(1.0, -2.0, 3.0)), "c.fmu", "--kd: positive finite gains"),
    (dict(variant="pdplus", model="MODEL"), "missing/dir/c.fmu", "existing folder"),
    (dict(variant="pdplus", model="MODEL"), "c.zip", "ending in .fmu"),
    (dict(variant="lqr", model="MODEL"), "c.fmu", "--variant: one of"),
    (dict(variant="pdplus", model="MODEL"), "adir.fmu", "a writable output file"),
])
def test_bad_input_one_line(kwargs, output, message, model_file, tmp_path):
    model = {"MODEL": model_file, "PROTO": ROOT / "models" / "prototypes" / "prototype2.toml"}.get(kwargs.get("model"))
    kwargs = {**kwargs, "model": model}
    (tmp_path / "adir.fmu").mkdir()
    with pytest.raises(WorkbenchError) as exc:
        export_controller(ControllerExport(**kwargs), tmp_path / output)
    assert message in str(exc.value) and "\n" not in str(exc.value)


def test_unwritable_output_via_cli(model_file, tmp_path):
    out = tmp_path / "taken.fmu"
    out.mkdir()  # a folder where the FMU should go: cannot be written (also as root, unlike chmod)
    r = subprocess.run([sys.executable, "-m", "workbench", "export", "controller", "--variant", "pdplus",
                        "--model", str(model_file), "-o", str(out)], capture_output=True, text=True)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "a writable output file" in lines[0], r.stderr


def _fmpy_taus(fmu: Path, u: np.ndarray) -> np.ndarray:
    """Step an FMI 2.0 or 3.0 FMU through fmpy over rows (qd, dqd, ddqd, q, dq); forces after each step."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    from fmpy.fmi3 import FMU3Slave

    md = read_model_description(str(fmu))
    fmi3 = md.fmiVersion.startswith("3")
    vr = {v.name: v.valueReference for v in md.modelVariables}
    names = [vr[f"{p}{i}"] for p in ("qd", "dqd", "ddqd", "q", "dq") for i in (1, 2, 3)]
    s = (FMU3Slave if fmi3 else FMU2Slave)(guid=md.guid, unzipDirectory=extract(str(fmu)),
                                           modelIdentifier=md.coSimulation.modelIdentifier, instanceName="ctrl")
    s.instantiate()
    if fmi3:
        s.enterInitializationMode(startTime=0.0)
    else:
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
    s.exitInitializationMode()
    set_, get = (s.setFloat64, s.getFloat64) if fmi3 else (s.setReal, s.getReal)
    out = []
    for k, row in enumerate(u):
        set_(names, list(row))
        s.doStep(k * 1e-3, 1e-3)
        out.append(get([vr["tau1"], vr["tau2"], vr["tau3"]]))
    s.terminate()
    s.freeInstance()
    return np.array(out)


@pytest.mark.parametrize("variant", ["pdplus", "computed_torque"])
def test_native_export_cli_counts_validates_and_matches_workbench(variant, model_file, tmp_path):
    from workbench.fmu.validation import validate

    out = tmp_path / "native.fmu"
    r = subprocess.run([sys.executable, "-m", "workbench", "export", "controller", "--variant", variant,
                        "--model", str(model_file), "--native", "-o", str(out)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    m = re.search(r"model forces: (\d+) \+/-, (\d+) x/div", r.stdout)
    assert m and int(m.group(1)) > 0 and int(m.group(2)) > 0, r.stdout
    report = validate(out)
    assert report.problems == [], report.problems  # units on every parameter, incl. the model's p1..
    u = recorded_inputs()
    got = _fmpy_taus(out, u)
    want = in_process(variant, model_file, u)[1:]
    assert np.abs(want).max() > 10.0
    # generated C vs the Python evaluator: same model, different operation order; round-off only,
    # the issue asks 1e-9 relative
    assert_allclose(got, want, rtol=1e-9, atol=1e-9 * np.abs(want).max())


def test_native_export_refuses_prototype_friction_in_one_line(model_file, tmp_path):
    r = subprocess.run([sys.executable, "-m", "workbench", "export", "controller", "--variant", "pdplus",
                        "--model", str(model_file), "--native", "--friction", "prototype",
                        "-o", str(tmp_path / "n.fmu")], capture_output=True, text=True)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "no native form" in lines[0], r.stderr
    assert not (tmp_path / "n.fmu").exists()


def _export(kind: str, exp: ControllerExport, out: Path) -> Path:
    from workbench.fmu.native_export import export_native_controller

    return export_controller(exp, out) if kind == "portable" else export_native_controller(exp, out).path


@pytest.mark.parametrize("kind", ["portable", "native"])
def test_model_description_is_truthful(kind, model_file, tmp_path):
    """tau without direct feedthrough, calculated at initialisation; a default experiment; home input starts."""
    from fmpy import read_model_description

    md = read_model_description(str(_export(kind, ControllerExport("pdplus", model_file), tmp_path / "c.fmu")))
    taus = {f"tau{i}" for i in (1, 2, 3)}
    assert {u.variable.name for u in md.outputs} == taus
    assert all(u.dependencies == [] for u in md.outputs)  # tau changes only in doStep
    assert {u.variable.name for u in md.initialUnknowns} == taus
    by = {v.name: v for v in md.modelVariables}
    assert all(by[t].initial == "calculated" and by[t].start is None for t in taus)
    assert md.defaultExperiment is not None and float(md.defaultExperiment.stepSize) == 1e-3
    assert float(md.defaultExperiment.startTime) == 0.0
    home = load_prototype(2).geometry.home
    for p in ("q", "qd", "dq", "dqd", "ddqd"):
        for i in (1, 2, 3):
            assert float(by[f"{p}{i}"].start) == (home if p in ("q", "qd") else 0.0)
    assert md.generationDateAndTime is None  # a build time would make two equal exports differ


@pytest.mark.parametrize("kind", ["portable", "native"])
def test_guid_follows_the_content(kind, model_file, tmp_path):
    """Same export, same GUID; another model value, gain or smoothing velocity, another GUID."""
    import dataclasses

    from fmpy import read_model_description

    def guid(exp: ControllerExport, name: str) -> str:
        return read_model_description(str(_export(kind, exp, tmp_path / f"{name}.fmu"))).guid

    model = load_model(model_file)
    values = model.values.copy()
    values[0] *= 1.001
    other_value = save_model(dataclasses.replace(model, values=values), tmp_path / "value.toml")
    other_eps = save_model(dataclasses.replace(model, smoothing_velocity=2 * model.smoothing_velocity),
                           tmp_path / "eps.toml")
    base = guid(ControllerExport("pdplus", model_file), "a")
    assert guid(ControllerExport("pdplus", model_file), "b") == base
    others = [guid(ControllerExport("pdplus", other_value), "value"),
              guid(ControllerExport("pdplus", model_file, kp=(2.6e5,)), "gain"),
              guid(ControllerExport("pdplus", other_eps), "eps")]
    assert len({base, *others}) == 4


def test_both_exports_fault_alike_and_log_under_declared_categories(model_file, tmp_path):
    """A step fault: discard, logged (status error) under a declared category; every later step discards too."""
    from fmpy import read_model_description

    from workbench.fmi import open_instance, read_model
    from workbench.errors import FMUError

    g = load_prototype(2).geometry
    statuses = {}
    for kind in ("portable", "native"):
        path = _export(kind, ControllerExport("pdplus", model_file), tmp_path / f"{kind}.fmu")
        declared = {c.name for c in read_model_description(str(path)).logCategories}
        model = read_model(path)
        vr = {v.name: v.value_reference for v in model.variables}
        inst = open_instance(model, f"ctrl_{kind}")
        inst.load()
        inst.instantiate()
        inst.setup_experiment(0.0)
        inst.enter_initialization_mode()
        inst.exit_initialization_mode()
        seen = []
        for k, q1 in enumerate((g.home, 0.55, g.home)):  # 0.55 m: past the stroke [0, 0.5] m
            inst.set_real([vr["q1"]], [q1])
            try:
                inst.do_step(k * 1e-3, 1e-3)
                seen.append("ok")
            except FMUError as exc:
                seen.append("discard" if "discard" in str(exc) else str(exc))
                assert "stroke" in str(exc)  # the FMU's own words, also for the refused later step
        statuses[kind] = seen
        assert inst.log_categories and inst.log_categories <= declared, (inst.log_categories, declared)
        inst.free()
    assert statuses["portable"] == statuses["native"] == ["ok", "discard", "discard"]


@pytest.mark.parametrize("variant", ["pdplus", "computed_torque", "pd"])
def test_both_exports_have_one_interface(variant, model_file, tmp_path):
    """Names, value references, order, types, causality, start values, units and parameters (geometry too)."""
    from fmpy import read_model_description

    exp = ControllerExport(variant, None if variant == "pd" else model_file)

    def interface(kind):
        md = read_model_description(str(_export(kind, exp, tmp_path / f"{kind}.fmu")))
        rows = [(v.name, v.valueReference, v.type, v.causality, v.variability, v.initial, v.start, v.unit)
                for v in md.modelVariables]
        units = {u.name: (u.baseUnit.kg, u.baseUnit.m, u.baseUnit.s, u.baseUnit.rad) for u in md.unitDefinitions}
        structure = ([(u.variable.name, [d.name for d in u.dependencies]) for u in md.outputs],
                     [u.variable.name for u in md.initialUnknowns])
        de = md.defaultExperiment
        return rows, units, structure, (de.startTime, de.stepSize)

    portable, native = interface("portable"), interface("native")
    assert portable == native
    names = [r[0] for r in portable[0]]
    assert names[:18] == [f"{p}{i}" for p in ("q", "dq", "qd", "dqd", "ddqd") for i in (1, 2, 3)] + \
        ["tau1", "tau2", "tau3"]
    assert {"lb", "lm", "lr", "stroke_min", "stroke_max", "gravity", "smoothing_velocity"} <= set(names)
    assert names[-2:] == ["variant", "friction_compensation"]
    if variant != "pd":
        assert sum(n.startswith("theta_") for n in names) == len(load_model(model_file).expanded().keys)


def _loop(tmp: Path, ctrl_fmu: Path, name: str, algorithm: str = "jacobi") -> Path:
    """Trajectory, an exported controller (by path) and the plant of Prototype 2; other gains, no friction compensation."""
    conns = [("traj", f"{p}{i}", "ctrl", f"{p}{i}") for p in ("qd", "dqd", "ddqd") for i in (1, 2, 3)]
    conns += [("plant", f"{p}{i}", "ctrl", f"{p}{i}") for p in ("q", "dq") for i in (1, 2, 3)]
    conns += [("ctrl", f"tau{i}", "plant", f"tau{i}") for i in (1, 2, 3)]
    p = tmp / f"{name}.toml"
    p.write_text(f"""
name = "{name}"
stop = 0.2
step = 0.001
algorithm = "{algorithm}"
record = ["plant.q1", "plant.q2", "plant.q3", "ctrl.tau1", "ctrl.tau2", "ctrl.tau3"]
[fmus.ctrl]
fmu = "{ctrl_fmu}"
parameters = {{ Kp1 = 2.0e5, Kp2 = 2.5e5, Kp3 = 3.0e5, Kd1 = 2.5e4, Kd2 = 2.5e4, Kd3 = 2.0e4, friction_compensation = "none" }}
[fmus.plant]
fmu = "plant"
parameters = {{ prototype = "2" }}
[fmus.traj]
fmu = "trajectory"
parameters = {{ trajectory_file = "file:{ROOT / 'scenarios' / 'trajectories' / 'demo_slow.toml'}" }}
""" + "".join(f'[[connections]]\nfrom = "{a}.{x}"\nto = "{b}.{y}"\n' for a, x, b, y in conns))
    return p


def test_one_export_replaces_the_other_in_a_scenario_and_an_ssp(model_file, tmp_path):
    """The same scenario file with either export (only ``fmu =`` differs); and the native FMU dropped into the
    portable one's SSP in its place: the same runs."""
    from workbench.cosim.execution import simulate_scenario
    from workbench.cosim.scenario_file import load_scenario
    from workbench.cosim.ssp_export import export_ssp

    exp = ControllerExport("pdplus", model_file)
    portable, native = _export("portable", exp, tmp_path / "portable.fmu"), _export("native", exp, tmp_path / "native.fmu")
    a = simulate_scenario(load_scenario(_loop(tmp_path, portable, "with-portable")))
    b = simulate_scenario(load_scenario(_loop(tmp_path, native, "with-native")))
    assert a.ok and b.ok, (a.error, b.error)
    tau = np.column_stack([a[f"ctrl.tau{i}"] for i in (1, 2, 3)])
    assert np.abs(tau).max() > 50.0  # the controller carries the robot (N)
    # the same law and parameters (the friction switched off by the same string parameter) in Python and
    # in generated C: forces to round-off (1e-9 relative), and the closed loop stays within 1e-9 m
    assert_allclose(b.data[:, 3:], a.data[:, 3:], rtol=0, atol=1e-9 * np.abs(tau).max())
    assert np.abs(b.data[:, :3] - a.data[:, :3]).max() < 1e-9
    ssp = export_ssp(tmp_path / "with-portable.toml", tmp_path / "portable.ssp")
    swapped = tmp_path / "swapped.ssp"
    with zipfile.ZipFile(ssp) as zin, zipfile.ZipFile(swapped, "w") as zout:
        for item in zin.infolist():
            data = native.read_bytes() if item.filename == "resources/portable.fmu" else zin.read(item.filename)
            zout.writestr(item, data)
    c = simulate_scenario(load_scenario(swapped))  # the SSD is the portable one's: connectors and parameters fit
    assert c.ok, c.error
    assert_allclose(c.data, b.data, rtol=0, atol=0)  # the native FMU with the same parameters: bit-identical


def test_native_export_refuses_another_geometry_in_one_line(model_file, tmp_path):
    """The geometry is a parameter of both; the native code is generated for one and refuses another (documented)."""
    from workbench.fmi import open_instance, read_model
    from workbench.errors import FMUError

    path = _export("native", ControllerExport("pdplus", model_file), tmp_path / "native.fmu")
    model = read_model(path)
    inst = open_instance(model, "ctrl_geometry")
    inst.load()
    inst.instantiate()
    inst.setup_experiment(0.0)
    inst.enter_initialization_mode()
    inst.set_real([model.variable("lr").value_reference], [1.01 * float(model.variable("lr").start)])
    with pytest.raises(FMUError, match="lr = .* differs from the geometry this native FMU was generated for"):
        inst.exit_initialization_mode()
    inst.free()


@pytest.mark.parametrize("variant", ["pdplus", "computed_torque"])
def test_native_fmi3_export_validates_and_equals_the_fmi2_one(variant, model_file, tmp_path):
    """--native --fmi 3: an FMI 3.0 co-simulation FMU that passes fmpy's and the workbench's validation, steps in
    fmpy and in the workbench, and gives the FMI 2.0 native controller's forces."""
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    from workbench.cosim.execution import simulate_scenario
    from workbench.cosim.scenario_file import load_scenario
    from workbench.fmu.validation import validate

    out3, out2 = tmp_path / "native3.fmu", tmp_path / "native2.fmu"
    for out, fmi in ((out3, "3"), (out2, "2")):
        r = subprocess.run([sys.executable, "-m", "workbench", "export", "controller", "--variant", variant,
                            "--model", str(model_file), "--native", "--fmi", fmi, "-o", str(out)],
                           capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
        assert f"FMI {fmi}.0" in r.stdout
    md = read_model_description(str(out3))
    assert md.fmiVersion == "3.0" and md.coSimulation is not None
    assert validate_fmu(str(out3)) == []
    assert validate(out3).problems == []
    # the same variables and value references as the FMI 2.0 export (FMI 3 adds its independent 'time')
    vars2 = [(v.name, v.valueReference, v.causality, v.start, v.unit) for v in read_model_description(str(out2)).modelVariables]
    vars3 = [(v.name, v.valueReference, v.causality, v.start, v.unit) for v in md.modelVariables if v.name != "time"]
    assert vars3 == vars2
    u = recorded_inputs()
    got, want = _fmpy_taus(out3, u), _fmpy_taus(out2, u)
    assert np.abs(want).max() > 10.0
    # the same C core compiled the same way behind either API: the same doubles (1e-12 asked)
    assert_allclose(got, want, rtol=0, atol=1e-12 * np.abs(want).max())
    if variant != "pdplus":
        return  # the loop below sets PD+ gains (N/m); computed torque's are per unit mass
    # and in the workbench's master, in place of the FMI 2.0 one (only ``fmu =`` differs)
    a = simulate_scenario(load_scenario(_loop(tmp_path, out2, "fmi2-loop")))
    b = simulate_scenario(load_scenario(_loop(tmp_path, out3, "fmi3-loop")))
    assert a.ok and b.ok, (a.error, b.error)
    assert np.abs(a.data[:, 3:]).max() > 50.0
    assert_allclose(b.data, a.data, rtol=0, atol=1e-12 * np.abs(a.data).max())


def test_fmi3_without_native_is_refused_in_one_line(model_file, tmp_path):
    r = subprocess.run([sys.executable, "-m", "workbench", "export", "controller", "--variant", "pdplus",
                        "--model", str(model_file), "--fmi", "3", "-o", str(tmp_path / "c.fmu")],
                       capture_output=True, text=True)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "--fmi 3: only with --native" in lines[0], r.stderr
    assert not (tmp_path / "c.fmu").exists()
