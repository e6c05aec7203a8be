"""The plant FMU: builds, validates, equals direct use of the Plant, and reports faults."""

import math

import numpy as np
import pytest

import pythonfmu  # noqa: F401  (a required dependency: a broken install fails, it does not skip)
import fmpy  # noqa: F401  (a required dependency: a broken install fails, it does not skip)

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from workbench.plant import Plant, PlantOptions
from workbench.robot import load_prototype
from workbench.plant.exudyn_import import load_exudyn

# a required dependency: a broken install fails, it does not skip; imported as the plant imports it
# (its fast module where the CPU has AVX2), so that this process runs the plant's default module
load_exudyn()


@pytest.fixture(scope="module")
def plant_fmu(tmp_path_factory):
    from workbench.fmu.builder import build_fmu

    path = build_fmu("plant", out_dir=tmp_path_factory.mktemp("fmus"), force=True)
    md = read_model_description(str(path))
    return path, md, extract(str(path))


class _Instance:
    """One FMU2Slave instance with a message-collecting logger."""

    def __init__(self, plant_fmu, params):
        path, md, unzip = plant_fmu
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.messages = []
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier,
                             instanceName="plant")
        self.fmu.instantiate(loggingOn=True)
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        for k, v in params.items():
            if isinstance(v, str):
                self.fmu.setString([self.vr[k]], [v])
            else:
                self.fmu.setReal([self.vr[k]], [float(v)])
        self.t = 0.0

    def outputs(self, names):
        return np.array(self.fmu.getReal([self.vr[n] for n in names]))


OUT = ["q1", "q2", "q3", "dq1", "dq2", "dq3", "x", "y", "z", "roll", "pitch", "yaw", "f1", "f2", "f3"]


def test_fmu_validates(plant_fmu):
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(plant_fmu[0])) == []


def test_fmu_interface(plant_fmu):
    md = plant_fmu[1]
    by = {v.name: v for v in md.modelVariables}
    for n in ("tau1", "tau2", "tau3"):
        assert by[n].causality == "input"
    for n in OUT:
        assert by[n].causality == "output" and by[n].initial == ("exact" if n.startswith("f") else "approx")
    for n in ("prototype", "internal_step", "z0", "roll0", "pitch0"):
        assert by[n].causality == "parameter"
    # outputs change only in doStep: no direct feedthrough from tau
    assert {u.variable.name for u in md.outputs} == set(OUT)
    assert all(u.dependencies == [] for u in md.outputs)
    init = {u.variable.name: {d.name for d in u.dependencies} for u in md.initialUnknowns}
    assert set(init) == set(OUT[:12])
    assert all(d == {"prototype", "z0", "roll0", "pitch0"} for d in init.values())


def test_start_values_are_the_initial_state(plant_fmu):
    """The declared start values are the default initial state; init mode shows the state the parameters set."""
    md = plant_fmu[1]
    by = {v.name: v for v in md.modelVariables}
    start = np.array([float(by[n].start) for n in OUT])
    direct = Plant(load_prototype(1))
    direct.reset()
    expected = np.array([*direct.slider_states(), *direct.pose(), 0.0, 0.0, 0.0])
    direct.close()
    # the start values are written with repr (17 digits) from the same Plant at the same pose, in the
    # build's process: equal up to the last bit of the pose's trigonometry (1e-15 m or rad)
    np.testing.assert_allclose(start, expected, rtol=0, atol=1e-15)
    assert start[0] == load_prototype(1).geometry.home  # sliders at 0.25 m, not 0

    inst = _Instance(plant_fmu, {})
    try:  # in initialisation mode, before exit: already the state at the initial pose
        np.testing.assert_allclose(inst.outputs(OUT), expected, rtol=0, atol=1e-15)  # as above
        vr = inst.vr
        inst.fmu.setString([vr["prototype"]], ["2"])
        inst.fmu.setReal([vr["z0"], vr["roll0"]], [0.92, 0.03])
        other = Plant(load_prototype(2))
        other.reset(pose=(0.92, 0.03, 0.0))
        want = np.array([*other.slider_states(), *other.pose(), 0.0, 0.0, 0.0])
        other.close()
        got = inst.outputs(OUT)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-15)  # as above
        assert abs(got[8] - 0.92) < 1e-12 and abs(got[9] - 0.03) < 1e-12  # z and roll as set
        inst.fmu.exitInitializationMode()
        np.testing.assert_array_equal(inst.outputs(OUT), got)  # unchanged by the end of initialisation
    finally:
        inst.fmu.terminate()
        inst.fmu.freeInstance()


@pytest.mark.parametrize("n", [1, 3])
def test_fmu_equals_direct_use(plant_fmu, n):
    """Same code, same inputs, same floating-point operations: equal to 1e-12 (measured: exactly equal)."""
    params = {"prototype": str(n), "internal_step": 5e-4, "z0": 0.93, "roll0": 0.03, "pitch0": -0.02}
    inst = _Instance(plant_fmu, params)
    inst.fmu.exitInitializationMode()
    plant = Plant(load_prototype(n), PlantOptions(internal_step=5e-4))
    out = plant.reset(pose=(0.93, 0.03, -0.02))
    y0 = inst.outputs(OUT)
    assert np.abs(y0[:3] - out.q).max() < 1e-12 and np.all(y0[3:6] == 0.0)
    h = 1e-3
    worst = 0.0
    for k in range(300):
        tau = 130.0 + 300.0 * np.sin(2 * np.pi * 2.0 * k * h + np.array([0.0, 2.0, 4.0]))
        inst.fmu.setReal([inst.vr[f"tau{i}"] for i in (1, 2, 3)], list(tau))
        inst.fmu.doStep(currentCommunicationPoint=k * h, communicationStepSize=h)
        out = plant.step(tau, h)
        y = inst.outputs(OUT)
        want = np.concatenate([out.q, out.dq, out.pose, out.tau])
        worst = max(worst, np.abs(y - want).max())
    inst.fmu.terminate()
    inst.fmu.freeInstance()
    assert worst < 1e-12


# Fault tests go through the workbench's own FMU layer (workbench.fmi):
# it installs a logger callback per instance, collects the FMU's messages and
# raises FMUError carrying them, so the check does not depend on what fmpy's
# default logger printed to stdout (which other tests in the same process
# change). pythonfmu 0.7.0 cannot return fmi2Error (see the slave's
# docstring): a refused step is fmi2Discard, a failed initialisation
# fmi2Fatal; FMUInstance raises FMUError for both.

def _wb_instance(plant_fmu, params, name):
    from workbench.fmi import open_instance, read_model

    path, _, unzip = plant_fmu
    model = read_model(path)
    inst = open_instance(model, name, unzip_dir=unzip)
    inst.load()
    inst.instantiate(logging_on=True)
    inst.setup_experiment(0.0)
    inst.enter_initialization_mode()
    for k, v in params.items():
        inst.set(model.variable(k), v if isinstance(v, str) else float(v))
    return inst, model


def test_fmu_nan_input_is_refused_with_a_message(plant_fmu):
    from workbench.errors import FMUError

    inst, model = _wb_instance(plant_fmu, {"prototype": "2"}, "plant_nan")
    try:
        inst.exit_initialization_mode()
        inst.set(model.variable("tau1"), math.nan)
        with pytest.raises(FMUError, match="returned discard") as err:
            inst.do_step(0.0, 1e-3)
        assert "tau1..tau3 must be finite" in str(err.value)
        # The instance stays alive and refuses every further step the same way.
        with pytest.raises(FMUError, match="cannot step after an error"):
            inst.do_step(0.0, 1e-3)
    finally:
        inst.free()


@pytest.mark.parametrize("params, text", [
    ({"prototype": "7"}, "prototype file not found"),
    ({"prototype": "1", "z0": 1.6}, "outside the stroke"),
])
def test_fmu_bad_parameters_fail_initialisation(plant_fmu, params, text):
    from workbench.errors import FMUError

    inst, _ = _wb_instance(plant_fmu, params, "plant_bad_params")
    try:
        with pytest.raises(FMUError, match="exitInitializationMode: returned fatal") as err:
            inst.exit_initialization_mode()
        assert text in str(err.value)  # the workbench's message, carried by the FMU's logger
    finally:
        inst.free()


def test_fmu_absurd_forces_fail_cleanly(plant_fmu):
    from workbench.errors import FMUError

    inst, model = _wb_instance(plant_fmu, {"prototype": "1"}, "plant_absurd")
    try:
        inst.exit_initialization_mode()
        for i, f in zip((1, 2, 3), (1e12, -1e12, 1e12)):
            inst.set(model.variable(f"tau{i}"), f)
        with pytest.raises(FMUError, match="returned discard") as err:
            for k in range(10):
                inst.do_step(k * 1e-3, 1e-3)
        assert "stroke" in str(err.value) or "converge" in str(err.value)
    finally:
        inst.free()


@pytest.mark.parametrize("params, text", [
    ('prototype = "7"', "prototype file not found"),
    ('prototype = "1"\nz0 = 1.6', "outside the stroke"),
])
def test_workbench_run_shows_the_plant_message(plant_fmu, tmp_path, capsys, params, text):
    """`workbench run` with a plant that cannot start: exit 1 and one line on stderr with the FMU's message."""
    from workbench.cli import main

    scenario = tmp_path / "bad_plant.toml"
    scenario.write_text(
        "stop = 0.01\nstep = 0.001\nrecord = [\"plant.q1\"]\n"
        "[fmus.plant]\nfmu = \"plant\"\n[fmus.plant.parameters]\n" + params + "\n"
    )
    fmu_dir = plant_fmu[0].parent  # the module's freshly built plant.fmu
    code = main(["run", str(scenario), "-o", str(tmp_path / "out"), "--fmu-dir", str(fmu_dir),
                 "--no-build", "--no-plots", "--progress", "off"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code != 0
    assert len(err) == 1 and err[0].startswith("workbench run: error:")
    assert text in err[0]


THREAD_RUNNER = '''
import os, sys, threading
import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

path, out = sys.argv[1], sys.argv[2]
md = read_model_description(path)
vr = {v.name: v.valueReference for v in md.modelVariables}
unzip = extract(path)
taus = [[140.0, 120.0, 130.0], [125.0, 135.0, 128.0]]
fmus = [None, None]

def create(k):  # instantiate and initialise on a worker thread: the process's first import of Exudyn
    f = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName=f"plant{k}")
    f.instantiate()
    f.setupExperiment(startTime=0.0)
    f.enterInitializationMode()
    f.setString([vr["prototype"]], ["2"])
    f.exitInitializationMode()
    fmus[k] = f

workers = [threading.Thread(target=create, args=(k,)) for k in (0, 1)]
for w in workers:
    w.start()
for w in workers:
    w.join()
assert all(f is not None for f in fmus)
q = [[], []]

def step(k, i):
    f = fmus[k]
    f.setReal([vr["tau1"], vr["tau2"], vr["tau3"]], taus[k])
    f.doStep(currentCommunicationPoint=i * 1e-3, communicationStepSize=1e-3)
    q[k].append(f.getReal([vr["q1"], vr["q2"], vr["q3"]]))

for i in range(40):  # step each instance alternately from the main thread and a new thread
    if i % 2:
        t = threading.Thread(target=lambda: (step(0, i), step(1, i)))
        t.start()
        t.join()
    else:
        step(0, i)
        step(1, i)
for f in fmus:
    f.terminate()
    f.freeInstance()
np.save(out, np.array(q))
# skip the process's exit handlers: pythonfmu 0.7's binary reads freed memory at exit (valgrind:
# finalizePythonInterpreter, run by _dl_fini, reads a block its createInstance allocated and an
# exit handler freed), which aborts about one run in ten, threads or not; the results are saved
os._exit(0)
'''


def test_instances_created_and_stepped_on_any_thread(plant_fmu, tmp_path):
    """A fresh interpreter (no Exudyn imported): two instances created on worker threads, stepped from others."""
    import subprocess
    import sys

    (tmp_path / "runner.py").write_text(THREAD_RUNNER)
    r = subprocess.run([sys.executable, str(tmp_path / "runner.py"), str(plant_fmu[0]), str(tmp_path / "q.npy")],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    q = np.load(tmp_path / "q.npy")
    for k, tau in enumerate(([140.0, 120.0, 130.0], [125.0, 135.0, 128.0])):
        plant = Plant(load_prototype(2))
        plant.reset()
        want = []
        for _ in range(40):
            plant.advance(*tau, 1e-3)
            want.append(plant.slider_states()[:3])
        plant.close()
        # the same model and solver on the same forces, whichever thread steps it: identical doubles
        np.testing.assert_array_equal(q[k], np.array(want))
    assert np.ptp(q[0]) > 1e-6  # the sliders move (m): not comparing a standstill
