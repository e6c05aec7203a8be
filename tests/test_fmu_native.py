"""Native controller FMUs: generated C equals the Python controller, needs no Python, fails cleanly."""

import re
import subprocess
import zipfile

import numpy as np
import pytest
from numpy.testing import assert_allclose

from workbench.control.spec import ControllerSpec
from workbench.errors import FMUError
from workbench.fmu.c_host import build_c_host
from workbench.fmu.native_build import native_controller_source, write_native_controller
from workbench.robot.kinematics import inverse_kinematics
from workbench.robot.dynamic_model import true_model
from controller_forces import fmu_forces, python_forces

GAINS = {"pd": (2.5e5, 2.5e4), "pdplus": (2.5e5, 2.5e4), "computed_torque": (900.0, 60.0)}


def _inputs(proto, n=400):
    # recorded-like inputs along a tilting path: measured q, dq near the reference
    g = proto.geometry
    t = np.arange(n) * 1e-3
    cfg = inverse_kinematics(g, 0.9 + 0.02 * np.sin(3 * t), 0.15 * np.sin(2 * t), -0.1 * np.sin(1.5 * t))
    qd = cfg.q
    dqd = np.gradient(qd, t, axis=0)
    ddqd = np.gradient(dqd, t, axis=0)
    rng = np.random.default_rng(3)
    q = qd + rng.normal(0, 2e-5, qd.shape)
    dq = dqd + rng.normal(0, 1e-3, qd.shape)
    return np.hstack([q, dq, qd, dqd, ddqd])




@pytest.mark.parametrize("variant", ["pd", "pdplus", "computed_torque"])
def test_native_equals_python_controller(proto1, tmp_path, variant):
    # Same model and law, different operation order (generated C vs the
    # Python evaluator): forces of ~1e2-1e3 N agree to round-off; the issue
    # asks 1e-9 relative.
    spec = ControllerSpec(variant, *GAINS[variant], None if variant == "pd" else true_model(proto1), "model")
    path = write_native_controller(spec, proto1.geometry, tmp_path / f"{variant}.fmu")
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(path)) == []
    u = _inputs(proto1)
    want = python_forces(spec, proto1, u)
    got = fmu_forces(path, u)
    assert_allclose(got, want, rtol=1e-9, atol=1e-9 * np.abs(want).max())


def test_native_runs_from_a_plain_c_host_without_python(proto1, tmp_path):
    spec = ControllerSpec("pdplus", *GAINS["pdplus"], true_model(proto1), "model")
    fmu = write_native_controller(spec, proto1.geometry, tmp_path / "ctrl.fmu")
    unz = tmp_path / "unz"
    zipfile.ZipFile(fmu).extractall(unz)
    guid = re.search(r'guid="([^"]+)"', (unz / "modelDescription.xml").read_text()).group(1)
    lib = unz / "binaries" / "linux64" / "NativeController.so"
    # the binary links no libpython: its dynamic dependencies are libc and libm only
    needed = subprocess.run(["ldd", str(lib)], capture_output=True, text=True).stdout
    assert "python" not in needed.lower()
    u = _inputs(proto1, 200)
    np.savetxt(tmp_path / "in.csv", u, delimiter=",", fmt="%.17g")
    host = build_c_host(tmp_path / "host")
    run = subprocess.run([str(host), str(lib), guid, (unz / "resources").as_uri(), str(tmp_path / "in.csv"),
                          str(tmp_path / "out.csv")], capture_output=True, text=True, env={})
    assert run.returncode == 0, run.stderr
    got = np.loadtxt(tmp_path / "out.csv", delimiter=",")
    want = python_forces(spec, proto1, u)
    assert_allclose(got, want, rtol=1e-9, atol=1e-9 * np.abs(want).max())


def test_native_faults_discard_and_stay_failed_with_message(proto1, tmp_path):
    # The semantics of the portable Python export (pythonfmu cannot return fmi2Error): a step
    # fault returns fmi2Discard with the FMU's own words in the log, and so does every later
    # step, even with good inputs; a fault at the end of initialisation returns fmi2Error.
    from fmpy import extract, read_model_description
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import FMU2Slave

    spec = ControllerSpec("pdplus", *GAINS["pdplus"], true_model(proto1), "model")
    path = write_native_controller(spec, proto1.geometry, tmp_path / "ctrl.fmu")
    md = read_model_description(str(path))
    assert [c.name for c in md.logCategories] == ["logStatusError"]
    unzip = extract(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    names = [f"{n}{i}" for n in ("q", "dq", "qd", "dqd", "ddqd") for i in (1, 2, 3)]

    def started(kp1=2.5e5):
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier,
                        instanceName="ctrl", fmiCallLogger=None)
        fmu.instantiate(loggingOn=True, callbacks=None)
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.setReal([vr["Kp1"]], [kp1])
        return fmu

    def step_status(fmu, row, k):
        fmu.setReal([vr[n] for n in names], list(row))
        try:
            fmu.doStep(currentCommunicationPoint=k * 1e-3, communicationStepSize=1e-3)
        except FMICallException as exc:
            return exc.status
        return 0

    good = _inputs(proto1, 3)[0]
    for bad_q, text in (((0.55, good[1], good[2]), "outside the stroke"),  # past the stroke [0, 0.5] m
                        ((0.0, 0.5, 0.5), "did not converge")):  # inside the strokes, no platform spans them
        fmu = started()
        fmu.exitInitializationMode()
        assert step_status(fmu, good, 0) == 0
        bad = good.copy()
        bad[:3] = bad_q
        assert step_status(fmu, bad, 1) == 2  # fmi2Discard
        assert step_status(fmu, good, 2) == 2  # and it stays failed
        fmu.terminate()
        fmu.freeInstance()
    # the messages, through the workbench's FMU layer (which collects the FMU's log)
    from workbench.fmi import open_instance, read_model

    model = read_model(path)
    inst = open_instance(model, "ctrl")
    inst.load()
    inst.instantiate()
    inst.setup_experiment(0.0)
    inst.enter_initialization_mode()
    inst.exit_initialization_mode()
    bad = good.copy()
    bad[0] = 0.55
    inst.set_real([vr[n] for n in names], list(bad))
    with pytest.raises(FMUError, match="discard.*outside the stroke|outside the stroke"):
        inst.do_step(0.0, 1e-3)
    inst = open_instance(model, "ctrl2")
    inst.load()
    inst.instantiate()
    inst.setup_experiment(0.0)
    inst.enter_initialization_mode()
    inst.set_real([vr["Kp1"]], [-1.0])
    with pytest.raises(FMUError, match="Kp1 must be a positive finite gain"):
        inst.exit_initialization_mode()


def test_native_refuses_prototype_friction(proto1):
    spec = ControllerSpec("pdplus", *GAINS["pdplus"], true_model(proto1), "prototype")
    with pytest.raises(FMUError, match="no native form"):
        native_controller_source(spec, proto1.geometry)


def test_reduced_model_generates_less_code(proto1):
    full = true_model(proto1)
    few = [full.keys.index(k) for k in ("m3", "my3", "Izz3", "J1", "J2", "J3")]
    from dataclasses import replace

    small = replace(full, keys=tuple(full.keys[j] for j in few), columns=tuple(full.columns[j] for j in few),
                    values=full.values[few], combinations=tuple(full.combinations[j] for j in few))
    big_ops = native_controller_source(ControllerSpec("pdplus", 1.0, 1.0, full), proto1.geometry).operations
    small_ops = native_controller_source(ControllerSpec("pdplus", 1.0, 1.0, small), proto1.geometry).operations
    assert small_ops.multiplications < big_ops.multiplications
