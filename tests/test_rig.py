"""The rig prototype: its file, its plant options (elastic transmission, ripple, payload), its drive and encoder FMUs.

Checks of issue 16 (each tolerance explained where it is used):

* with every effect off, the rig's loop equals Prototype 3's (1e-9; in fact exact);
* the rigid plant of Prototypes 1-3 is bit for bit what it was before the rig's options;
* the frictionless, undamped elastic transmission conserves energy;
* the transmission's natural frequencies from free responses equal the analytic ones;
* the drive's lag, saturation, quantisation and delay, and the encoder, against their definitions.
"""

from __future__ import annotations

import importlib.util
import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from cosim_testfmus import run_cli, write
from workbench.errors import ModelFileError
from workbench.plant import Plant, PlantOptions
from workbench.robot import load_prototype
from workbench.robot.dynamics import gravity_vector, mass_matrix, parameter_vector
from workbench.robot.rig import (
    RigEffects,
    Transmission,
    backward_difference,
    drive_limit,
    lag_step,
    load_rig,
    quantise,
    ripple_force,
    thermal_step,
    with_payload,
)

ROOT = Path(__file__).resolve().parents[1]
RIG_FILE = ROOT / "models" / "prototypes" / "rig.toml"
RIG_SCENARIO = ROOT / "scenarios" / "rig" / "base.toml"


@pytest.fixture(scope="module")
def rig():
    return load_rig()


@pytest.fixture(scope="module")
def fmu_dir(tmp_path_factory):
    from workbench.fmu.builder import build_fmu

    d = tmp_path_factory.mktemp("rigfmus")
    for name in ("rig_plant", "drive", "encoder", "plant", "controller", "trajectory", "sensor"):
        build_fmu(name, d)
    return d


# -- the file ------------------------------------------------------------------------


def test_rig_file_is_prototype3_plus_its_tables(rig):
    p3 = load_prototype(3)
    # the nominal data are Prototype 3's, value for value (only the name and description differ)
    assert replace(rig.nominal, name=p3.name, description=p3.description) == p3
    assert load_prototype("rig") == rig.nominal


def test_rig_values_follow_from_the_measurement_table(rig):
    m = rig.measurement
    # the derived magnitudes stated in the file's comments (exact arithmetic of the stated values)
    assert rig.encoder.position_step == pytest.approx(0.005 / 4000, rel=1e-15)
    assert rig.ripple.period == m.screw_lead  # one ripple period per screw revolution
    assert rig.drive.continuous_force == pytest.approx(2 * math.pi * 0.9 * 1.2 / 0.005, rel=1e-15)
    assert rig.drive.force_limit == pytest.approx(2 * 2 * math.pi * 0.9 * 1.2 / 0.005, rel=1e-15)  # peak: 2 x
    assert rig.drive.thermal_time_constant == pytest.approx(2.0 / math.log(4 / 3), rel=1e-15)
    assert rig.drive.command_step == pytest.approx(2 * rig.drive.force_limit / 4096, rel=1e-15)
    assert rig.drive.time_constant == pytest.approx(1 / (2 * math.pi * 2000), rel=1e-15)
    # the mode the damping was sized on: 387 Hz from k and the reduced mass of J and the slider side
    ms = 7.46 + 1.45 + (12.56 + 4.0) / 3
    mr = 222.75 * ms / (222.75 + ms)
    assert math.sqrt(rig.transmission.stiffness / mr) / (2 * math.pi) == pytest.approx(387, abs=1)
    assert rig.transmission.damping == pytest.approx(2 * 0.05 * math.sqrt(rig.transmission.stiffness * mr), rel=0.01)


@pytest.mark.parametrize("edit, key", [
    (("stiffness = 8.0e7", "stiffness = -8.0e7"), "rig.transmission.stiffness"),
    (("amplitude = [43.0, 43.0, 43.0]", "amplitude = [43.0, 400.0, 43.0]"), "rig.ripple.amplitude"),
    (("command_bits = 12", "command_bits = 12.5"), "rig.drive.command_bits"),
    (("peak_ratio = 2.0", "peak_ratio = 1.0"), "rig.drive.peak_ratio"),
    (("peak_time = 2.0", "peak_time = 0.0"), "rig.drive.peak_time"),
    (("[rig.payload]\n", "[rig.tool]\n"), "rig.payload"),
])
def test_a_bad_rig_file_names_file_and_key(tmp_path, edit, key):
    text = RIG_FILE.read_text()
    assert edit[0] in text
    bad = write(tmp_path / "bad_rig.toml", text.replace(edit[0], edit[1]))
    with pytest.raises(ModelFileError) as info:
        load_rig(bad)
    assert str(info.value).startswith(f"{bad}: {key}: expected") or str(info.value).startswith(f"{bad}: {key}: missing")


def test_a_bad_rig_file_in_a_run_is_one_line(tmp_path, fmu_dir):
    bad = write(tmp_path / "bad_rig.toml", RIG_FILE.read_text().replace("stiffness = 8.0e7", "stiffness = -8.0e7"))
    scen = write(tmp_path / "s.toml", f"""
        extends = "{RIG_SCENARIO}"
        stop = 0.01
        fmus.plant.parameters.prototype = "file:{bad.name}"
    """)
    r = run_cli("run", str(scen), "-o", str(tmp_path / "out"), fmu_dir=fmu_dir)
    assert r.returncode != 0
    assert "Traceback" not in r.stderr
    assert f"{bad}: rig.transmission.stiffness: expected a positive number" in r.stderr


# -- payload -------------------------------------------------------------------------


def test_payload_adds_its_standard_parameters(rig):
    # standard parameters about the platform frame's origin are linear in the bodies: the combined
    # body's are the sum (the parallel-axis shifts in with_payload must cancel); rounding only
    p = rig.nominal.platform
    combined = with_payload(rig.nominal, rig.payload).platform
    np.testing.assert_allclose(combined.standard_parameters(),
                               p.standard_parameters() + rig.payload.standard_parameters(), rtol=0, atol=1e-12)


# -- the plant -----------------------------------------------------------------------


def _load_reference_module():
    spec = importlib.util.spec_from_file_location("plant_reference", ROOT / "tests" / "data" / "plant_reference.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


#: Runs the reference module's PD-driven runs for Prototypes 1-3 with the EXUdense linear solver and prints
#: them as JSON: in a process of its own, because which Exudyn module a process uses is fixed at its first import.
_REFERENCE_RUNS = """
import functools, importlib.util, json, sys
from workbench.plant import Plant, PlantOptions
from workbench.plant.exudyn_import import exudyn_module
from workbench.robot import load_prototype
spec = importlib.util.spec_from_file_location("plant_reference", sys.argv[1])
mod = importlib.util.module_from_spec(spec)
spec.loader.exec_module(mod)
recorded = functools.partial(Plant, options=PlantOptions(linear_solver="EXUdense"))
runs = {str(n): mod.run(recorded, load_prototype(n)) for n in (1, 2, 3)}
print(json.dumps({"module": exudyn_module(), "runs": runs}))
"""


@pytest.fixture(scope="module")
def reference_runs():
    """The reference runs of today's rigid plant on each of Exudyn's modules: {"checked": ..., "fast": ...}."""
    import os
    import subprocess
    import sys

    out = {}
    for choice in ("checked", "fast"):
        env = {**os.environ, "WORKBENCH_EXUDYN": choice}
        env.pop("EXUDYN_MODULE", None)
        proc = subprocess.run([sys.executable, "-c", _REFERENCE_RUNS, str(ROOT / "tests" / "data" / "plant_reference.py")],
                              capture_output=True, text=True, env=env, cwd=ROOT, timeout=300)
        assert proc.returncode == 0, proc.stderr
        out[choice] = json.loads(proc.stdout.strip().splitlines()[-1])
    return out


@pytest.mark.parametrize("n", [1, 2, 3])
def test_rigid_plant_is_bit_identical_to_before_the_rig_options(n, reference_runs):
    # tests/data/plant_reference.json was recorded with the plant of commit 79242ce (before the
    # elastic transmission and the ripple existed): without those options the model has the same
    # objects in the same order, so the same Exudyn build with the same solver settings must give the same
    # floats, bit for bit. That plant solved its Newton steps with Exudyn's EXUdense in Exudyn's checked
    # module (exudynCPP); today's default linear solver (Eigen's dense LU) converges to the same solution
    # to the Newton tolerance (~3e-13 here), not bit for bit, and the plant's default module
    # (exudynCPPfast, AVX2) rounds its vectorised sums differently; so the comparison runs with the solver
    # and the module the file was recorded with (a process of its own, WORKBENCH_EXUDYN=checked)
    ref = json.loads(_load_reference_module().FILE.read_text())
    assert ref["commit"] == "79242ce"
    assert reference_runs["checked"]["module"] == "exudynCPP"
    assert reference_runs["checked"]["runs"][str(n)] == ref["runs"][str(n)]


@pytest.mark.parametrize("n", [1, 2, 3])
def test_fast_exudyn_module_agrees_with_the_checked_one_to_rounding(n, reference_runs):
    # the same model and algorithms without range checks and with AVX2 (where the CPU reports it, as
    # Exudyn decides; elsewhere both runs load exudynCPP and are equal): the 300 PD-driven steps agree to
    # rounding that the feedback carries along, far below the Newton tolerance of the step (1e-8 relative
    # on states of ~0.25 m and ~0.1 m/s); measured at most 1.1e-15 m in the sliders, 3.1e-13 m/s in their
    # rates, 3e-15 in the pose
    fast = reference_runs["fast"]
    assert fast["module"] in ("exudynCPPfast", "exudynCPP")
    a = np.array([[float.fromhex(x) for x in row] for row in fast["runs"][str(n)]])
    b = np.array([[float.fromhex(x) for x in row] for row in reference_runs["checked"]["runs"][str(n)]])
    np.testing.assert_allclose(a[:, 0:3], b[:, 0:3], rtol=0, atol=1e-12)  # q (m)
    np.testing.assert_allclose(a[:, 3:6], b[:, 3:6], rtol=0, atol=1e-10)  # dq (m/s)
    np.testing.assert_allclose(a[:, 6:], b[:, 6:], rtol=0, atol=1e-12)  # pose (m, rad)


def test_elastic_rig_starts_at_rest_in_equilibrium(rig):
    proto = rig.plant_prototype()
    plant = Plant(proto, PlantOptions(transmission=rig.transmission, ripple=rig.ripple))
    out = plant.reset()
    assert plant.degrees_of_freedom()["degreeOfFreedom"] == 6  # 3 of the mechanism, 3 motor sides
    g = gravity_vector(proto.geometry, parameter_vector(proto, friction=False), out.q[None])[0]
    # the forces that hold it sum to its weight, the payload's included (rounding of the regressor)
    assert g.sum() == pytest.approx((proto.total_mass) * 9.81, rel=1e-12)
    assert proto.total_mass == pytest.approx(load_prototype(3).total_mass + 4.0, rel=1e-15)
    q0, xm0 = out.q.copy(), np.array(plant.motor_states()[:3])
    # the springs carry G: x_m - q = G / k (a few um), to the rounding of two numbers near 0.25 m (5.6e-17)
    np.testing.assert_allclose(xm0 - q0, g / rig.transmission.stiffness, rtol=0, atol=1e-16)
    for _ in range(500):
        out = plant.step(g, 1e-3)
    # held by exactly G, it stays: the drift is Newton's tolerance on a state of ~0.25 m, not motion
    assert np.max(np.abs(out.q - q0)) < 1e-10
    assert np.max(np.abs(np.array(plant.motor_states()[:3]) - xm0)) < 1e-10


def test_ripple_in_the_plant_is_the_law(rig):
    # the ripple law's properties, and the force function the plant gives Exudyn against that law
    proto = rig.nominal.without_friction()
    x = np.array([0.2511, 0.2493, 0.2502])
    v = np.array([0.02, -0.03, 0.01])
    f = ripple_force(rig.ripple, x, v)
    assert f.shape == (3,)
    assert np.all(np.abs(f) <= np.asarray(rig.ripple.amplitude))
    np.testing.assert_allclose(ripple_force(rig.ripple, x + rig.ripple.period, v), f, rtol=0, atol=1e-9)  # periodic
    np.testing.assert_allclose(ripple_force(rig.ripple, x, -v), -f, rtol=0, atol=0)  # opposes the motion
    # in the plant: the generalized force on the motor coordinates is -ripple_force (Exudyn's residual)
    plant = Plant(proto, PlantOptions(transmission=rig.transmission, ripple=rig.ripple))
    plant.reset(q0=x)
    model = plant.exudyn_model
    got = model.ripple_function(model.mbs, 0.0, model.ripple_object, list(x), list(v))
    # the scalar code against the numpy law: the same operations, rounding only
    np.testing.assert_allclose(got, -f, rtol=1e-14, atol=1e-12)
    # rigid: the same law on the rod nodes' q_i (entries 2, 8, 14 of 18)
    rigid = Plant(proto, PlantOptions(ripple=rig.ripple))
    rigid.reset(q0=x)
    m = rigid.exudyn_model
    qq, vv = np.zeros(18), np.zeros(18)
    qq[[2, 8, 14]], vv[[2, 8, 14]] = x, v
    got = np.asarray(m.ripple_function(m.mbs, 0.0, m.ripple_object, list(qq), list(vv)))
    np.testing.assert_allclose(got[[2, 8, 14]], -f, rtol=1e-14, atol=1e-12)
    assert np.all(np.delete(got, [2, 8, 14]) == 0.0)


def _frictionless_elastic_rig(rig):
    proto = rig.plant_prototype().without_friction()
    return replace(proto, geometry=replace(proto.geometry, gravity=0.0))


def _energy_function(plant, tr):
    """Kinetic energy 0.5 v' M v (Exudyn's mass matrix of all 27 coordinates) plus the springs' energy."""
    model = plant.exudyn_model
    o, ro = model.motor_offset, model.rod_offsets

    def energy():
        m = plant.mass_matrix()
        v = np.asarray(model.mbs.systemData.GetODE2Coordinates_t())
        c = np.asarray(model.mbs.systemData.GetODE2Coordinates())
        spring = sum(0.5 * tr.stiffness * (c[o + i] - c[ro[i] + 2]) ** 2 for i in range(3))
        return 0.5 * v @ m @ v + spring

    return energy


def test_undamped_frictionless_transmission_conserves_energy(rig):
    # No friction, no damping, no gravity (the rods' weight acts at their centres of mass, whose
    # potential this test would have to rebuild; the transmission is what is tested), spectral
    # radius 1 (generalized-alpha without numerical damping: the trapezoidal rule, which conserves the
    # energy of a linear system exactly). Kinetic energy 0.5 v' M v with Exudyn's own mass matrix of
    # all 27 coordinates, plus the springs' 0.5 k (x_m - q)^2. Forces push for 20 ms, then none.
    proto = _frictionless_elastic_rig(rig)
    tr = Transmission(rig.transmission.stiffness, 0.0)
    h = 1e-4
    plant = Plant(proto, PlantOptions(internal_step=h, spectral_radius=1.0, transmission=tr, jacobian_max_age=1))
    plant.reset()
    energy = _energy_function(plant, tr)
    for k in range(200):
        plant.step([60.0, -40.0, 25.0], h)
    energies = []
    for k in range(3000):
        plant.step([0.0, 0.0, 0.0], h)
        if k % 10 == 0:
            energies.append(energy())
    energies = np.array(energies)
    drift = (energies.max() - energies.min()) / energies.mean()
    # Measured: 4.5e-10 over 0.3 s (the mechanism's geometric nonlinearity, to which the trapezoidal
    # rule's conservation does not extend exactly, and the Newton tolerance; 5e-9 with seven times
    # the push). Bound 1e-7: twenty times the largest drift measured, while a coupling that
    # dissipates or produces energy (a damping left on, forces that do not act and react equally
    # on the two sides) moves it by orders of magnitude more (the transmission's own damping, off
    # here, takes the elastic modes' energy with a time constant 1 / (2 zeta omega) of 4 ms).
    assert drift < 1e-7, drift


def test_ripple_does_the_work_of_its_law_in_the_plant(rig):
    # The same frictionless, undamped, weightless rig with the ripple on: over 0.3 s of free motion
    # (after a push), the change of the mechanical energy equals minus the work of the ripple force
    # of rig.ripple_force at the motor-side states (trapezoid over the 1e-4 s steps). Energy is
    # taken from the first free step on: over the step where the push ends, the integrator still
    # applies part of it. Measured: 5e-9 of the energy (the ripple's work is 3 % of it); a wrong
    # sign or a wrong coordinate would miss by 100 % of the work.
    proto = _frictionless_elastic_rig(rig)
    tr = Transmission(rig.transmission.stiffness, 0.0)
    h = 1e-4
    plant = Plant(proto, PlantOptions(internal_step=h, spectral_radius=1.0, transmission=tr, ripple=rig.ripple,
                                      jacobian_max_age=1))
    plant.reset()
    energy = _energy_function(plant, tr)
    for _ in range(300):
        plant.step([400.0, -300.0, 240.0], h)
    plant.step([0.0, 0.0, 0.0], h)
    e0, work = energy(), 0.0
    s = np.array(plant.motor_states())
    power = ripple_force(rig.ripple, s[:3], s[3:]) @ s[3:]
    for _ in range(3000):
        plant.step([0.0, 0.0, 0.0], h)
        s = np.array(plant.motor_states())
        p = ripple_force(rig.ripple, s[:3], s[3:]) @ s[3:]
        work += 0.5 * h * (p + power)
        power = p
    assert abs(work) > 0.01 * e0  # the ripple did work worth measuring
    assert abs(energy() - e0 + work) < 1e-7 * e0


def test_free_response_frequencies_match_the_analytic_modes(rig):
    # Linearised at rest at the home pose (no gravity, no friction, no damping): motor sides diag(J),
    # the mechanism's rigid-body mass matrix M(q) - diag(J) from the robot model (payload included),
    # springs k between x_m,i and q_i. Three zero modes (the mechanism's free motion) and three
    # elastic ones. Each elastic mode is started alone (the springs stretched along its shape) and
    # its modal coordinate phi' M x, measured in the plant, is timed by its zero crossings.
    proto = _frictionless_elastic_rig(rig)
    k = rig.transmission.stiffness
    tr = Transmission(k, 0.0)
    q0 = np.full(3, proto.geometry.home)
    j = np.asarray(proto.J)
    mr = mass_matrix(proto.geometry, parameter_vector(proto, friction=False), q0[None])[0] - np.diag(j)
    mf = np.zeros((6, 6))
    mf[:3, :3], mf[3:, 3:] = np.diag(j), mr
    eye = np.eye(3)
    kf = k * np.block([[eye, -eye], [-eye, eye]])
    li = np.linalg.inv(np.linalg.cholesky(mf))
    w2, vecs = np.linalg.eigh(li @ kf @ li.T)
    shapes = li.T @ vecs
    assert np.all(np.abs(w2[:3]) < 1e-6 * w2[3])  # the three free modes
    h = 1e-5
    for mode in (3, 4, 5):
        phi = shapes[:, mode]
        stretch = phi[:3] - phi[3:]
        plant = Plant(proto, PlantOptions(internal_step=h, spectral_radius=1.0, transmission=tr, jacobian_max_age=1))
        plant.reset(deflection=2e-6 * stretch / np.abs(stretch).max())
        t, eta = [], []
        for _ in range(int(0.03 / h)):
            out = plant.step([0.0, 0.0, 0.0], h)
            x = np.r_[np.array(plant.motor_states()[:3]) - q0, out.q - q0]
            t.append(out.t)
            eta.append(phi @ mf @ x)
        t, eta = np.array(t), np.array(eta)
        i = np.where(np.sign(eta[:-1]) * np.sign(eta[1:]) < 0)[0]
        tz = t[i] - eta[i] * (t[i + 1] - t[i]) / (eta[i + 1] - eta[i])
        measured = (len(tz) - 1) / (2 * (tz[-1] - tz[0]))
        omega = math.sqrt(w2[mode])
        analytic = omega / (2 * math.pi)
        # The trapezoidal rule (spectral radius 1) turns omega into (2 / h) atan(omega h / 2): 2-5e-5
        # lower at this step, which is what the plain comparison shows (measured -2.1e-5, -2.2e-5,
        # -4.9e-5). Against that, what is left (measured 7e-7, 2e-7, -1e-8) is the zero-crossing
        # interpolation and the started mode's small share of its neighbour 1.2 Hz away (a 1e-5
        # beat in the crossings of the two tilting modes): bound 2e-6. A stiffness or an inertia off
        # by 1e-5 would show; the mode shapes are the robot model's, independent of Exudyn.
        discrete = 2 / h * math.atan(omega * h / 2) / (2 * math.pi)
        assert measured == pytest.approx(discrete, rel=2e-6), (mode, measured, discrete, analytic)
        assert measured == pytest.approx(analytic, rel=1e-4)


# -- the drive and encoder laws --------------------------------------------------------


def test_lag_step_is_the_first_order_response():
    tau, h, u = 8e-5, 1e-3 / 7, 100.0
    y, ys, means = 0.0, [], []
    for _ in range(20):
        y, mean = lag_step(y, u, h, tau)
        ys.append(y)
        means.append(mean)
    t = h * np.arange(1, 21)
    # y(t) = u (1 - exp(-t / T)) at the step ends: exact up to rounding of the repeated product
    np.testing.assert_allclose(ys, u * (1 - np.exp(-t / tau)), rtol=1e-13, atol=0)
    # the mean over each step is the integral of that response over the step divided by h
    # (1e5-point trapezoid of the exact solution: its error is 1e-10 of the value)
    for k in range(3):
        s = np.linspace(k * h, (k + 1) * h, 100001)
        exact = np.trapezoid(u * (1 - np.exp(-s / tau)), s) / h
        assert means[k] == pytest.approx(exact, rel=1e-9)
    assert lag_step(3.0, 5.0, 1e-3, 0.0) == (5.0, 5.0)


def test_quantise_and_backward_difference():
    step = 0.662679700366597
    x = np.random.default_rng(0).uniform(-1400, 1400, 1000)
    qx = np.array([quantise(v, step) for v in x])
    np.testing.assert_allclose(qx / step, np.round(qx / step), rtol=0, atol=1e-9)  # on the grid
    assert np.max(np.abs(qx - x)) <= step / 2 * (1 + 1e-12)  # the nearest grid point
    assert quantise(0.123, 0.0) == 0.123
    assert backward_difference(2.5e-6, 1.25e-6, 1e-3) == pytest.approx(1.25e-3, rel=1e-12)


# -- the drive and encoder FMUs ------------------------------------------------------


def _instance(path, name, params):
    from workbench.fmi import open_instance, read_model

    model = read_model(path)
    inst = open_instance(model, name)
    inst.load()
    inst.instantiate()
    inst.setup_experiment(0.0)
    inst.enter_initialization_mode()
    for key, value in params.items():
        v = model.variable(key)
        if isinstance(value, bool):
            inst.set_boolean([v.value_reference], [value])
        elif isinstance(value, int):
            inst.set_integer([v.value_reference], [value])
        else:
            inst.set_string([v.value_reference], [value])
    inst.exit_initialization_mode()
    return model, inst


def _run_drive(fmu_dir, commands, h=1e-3, **switches):
    model, inst = _instance(fmu_dir / "drive.fmu", "drive", {"rig": str(RIG_FILE), **switches})
    u = [model.variable(f"u{i}").value_reference for i in (1, 2, 3)]
    f = [model.variable(f"f{i}").value_reference for i in (1, 2, 3)]
    fm = [model.variable(f"fm{i}").value_reference for i in (1, 2, 3)]
    out, measured = [], []
    for k, c in enumerate(commands):
        inst.set_real(u, list(c))
        inst.do_step(k * h, h)
        out.append(inst.get_real(f))
        measured.append(inst.get_real(fm))
    inst.terminate()
    inst.free()
    return np.array(out), np.array(measured)


def _drive_offsets(rig, seed=0):
    """The drives' current-sensor offsets of a seed (N), as the drive FMU draws them."""
    m = rig.measurement
    return m.rated_force * m.current_offset * np.random.Generator(np.random.PCG64(seed)).standard_normal(3)


def test_drive_fmu_against_its_definition(rig, fmu_dir):
    d = rig.drive
    h = 1e-3
    rng = np.random.default_rng(3)
    # beyond the peak force now and then: the limit acts, and the i^2 t state moves (it stays below 1
    # in 41 steps: the fold-back is tested on its own below)
    commands = np.vstack([np.full((1, 3), 200.0), rng.uniform(-3500.0, 3500.0, (40, 3))])
    assert np.any(np.abs(commands) > d.force_limit)
    got, _ = _run_drive(fmu_dir, commands, h)
    # the definition, step by step: delay one sample (starting from the first command), limit at the
    # peak force (continuous force while theta >= 1), quantise to the 12-bit step, advance theta with
    # the written command, lag over the step; the output is the lag's mean
    y = [quantise(200.0, d.command_step)] * 3
    theta = [0.0] * 3
    line = [commands[0].tolist()]
    expected = []
    for c in commands:
        line.append(c.tolist())
        applied = line.pop(0)
        row = []
        for i in range(3):
            limit = drive_limit(theta[i], d)
            cmd = quantise(max(-limit, min(limit, applied[i])), d.command_step)
            theta[i] = thermal_step(theta[i], cmd, h, d)
            y[i], mean = lag_step(y[i], cmd, h, d.time_constant)
            row.append(mean)
        expected.append(row)
    off = _drive_offsets(rig)
    np.testing.assert_allclose(got, np.array(expected) - off, rtol=0, atol=1e-9)  # same arithmetic: rounding only
    assert np.max(np.abs(got + off)) <= d.force_limit
    # every effect off: the force is the command less the offset (to the subtraction's rounding)
    plain, _ = _run_drive(fmu_dir, commands, h, lag=False, saturation=False, quantisation=False, delay=False)
    np.testing.assert_allclose(plain, commands - off, rtol=0, atol=1e-9)
    # lag only: after one 1 ms step the lag (T = 80 us) has settled to exp(-12.6) = 3e-6 of a jump
    lag_only, _ = _run_drive(fmu_dir, commands, h, saturation=False, quantisation=False, delay=False)
    np.testing.assert_allclose(lag_only[2:] + off, commands[2:], rtol=0,
                               atol=2 * np.max(np.abs(np.diff(commands, axis=0))) * d.time_constant / h)


def test_drive_folds_back_to_its_continuous_force_after_the_peak_time(rig, fmu_dir):
    """The i^2 t limit against its definition: the peak force from cold for ``peak_time``, then the continuous one on average."""
    d = rig.drive
    h = 1e-3
    hold, after = 3.0, 27.0  # s: past the peak time, then long against the thermal time constant (6.95 s)
    commands = np.full((int(round((hold + after) / h)), 3), 2.0 * d.force_limit)  # asks twice the peak
    got, _ = _run_drive(fmu_dir, commands, h, lag=False, quantisation=False, delay=False)
    f = got[:, 0] + _drive_offsets(rig)[0]  # the sensed force, which the limit bounds
    first_fold = int(np.argmax(f < d.force_limit))
    # theta = 4 (1 - exp(-t / tau)) reaches 1 at peak_time; theta moves once per step, so the limit
    # folds back within one step of it
    assert abs(first_fold * h - d.peak_time) <= 1.5 * h
    np.testing.assert_array_equal(f[:first_fold], d.force_limit)
    assert set(np.unique(f[first_fold:])) <= {d.force_limit, d.continuous_force}
    # held at theta = 1, the force's mean square settles at the continuous force's square: the last
    # 20 s (3 thermal time constants after the fold-back) within the state's one-step overshoot, 0.2 %
    tail = f[-int(20.0 / h):]
    assert np.sqrt(np.mean(tail ** 2)) == pytest.approx(d.continuous_force, rel=2e-3)
    # with the saturation off, no limit at all
    free, _ = _run_drive(fmu_dir, commands[:10], h, lag=False, quantisation=False, delay=False, saturation=False)
    np.testing.assert_allclose(free + _drive_offsets(rig), commands[:10], rtol=0, atol=1e-9)


def test_drive_force_from_current_has_the_stated_noise(rig, fmu_dir):
    n = 4000
    commands = np.full((n, 3), 300.0)
    f, fm = _run_drive(fmu_dir, commands, lag=False, saturation=False, quantisation=False, delay=False)
    m = rig.measurement
    err = fm - f
    sigma = m.current_noise * m.rated_force
    # 4000 samples: the sample std is within 5 % of sigma (relative standard error 1.1 %)
    assert np.all(np.abs(err.std(axis=0) / sigma - 1) < 0.05)
    # each drive's constant offset: the mean error, known to sigma / sqrt(n) = 0.1 N; its size is
    # a draw of N(0, (0.01 rated)^2) = 13.6 N: below 5 of those; and it is the offset the produced
    # force lacks (one chain): the command less the produced force, within 5 sigma / sqrt(n)
    offsets = err.mean(axis=0)
    np.testing.assert_allclose(offsets, commands[0] - f[0], rtol=0, atol=5 * sigma / np.sqrt(n))
    assert np.all(np.abs(offsets) < 5 * m.current_offset * m.rated_force)
    assert np.ptp(offsets) > 10 * sigma / np.sqrt(n)  # three different offsets, not one


def test_encoder_fmu_counts_and_differentiates(rig, fmu_dir):
    model, inst = _instance(fmu_dir / "encoder.fmu", "enc", {"rig": str(RIG_FILE)})
    u = [model.variable(f"u{i}").value_reference for i in (1, 2, 3)]
    y = [model.variable(n).value_reference for n in ("q1", "q2", "q3", "dq1", "dq2", "dq3")]
    h, step = 1e-3, rig.encoder.position_step
    t = h * np.arange(200)
    x = 0.25 + np.stack([0.01 * np.sin(7 * t), 0.2 * t, -3e-7 * np.ones_like(t)], axis=1)
    rows = []
    for k in range(len(t)):
        inst.set_real(u, x[k].tolist())
        inst.do_step(t[k], h)
        rows.append(inst.get_real(y))
    inst.terminate()
    inst.free()
    rows = np.array(rows)
    q, dq = rows[:, :3], rows[:, 3:]
    np.testing.assert_allclose(q / step, np.round(q / step), rtol=0, atol=1e-6)  # whole counts (0.25 m = 2e5 counts)
    assert np.max(np.abs(q - x)) <= step / 2 * (1 + 1e-9)
    np.testing.assert_array_equal(dq[0], 0.0)  # the first reading has no previous one
    np.testing.assert_allclose(dq[1:], np.diff(q, axis=0) / h, rtol=1e-12, atol=1e-12)
    assert np.all(dq[:, 2] == 0.0)  # a constant position reads a constant count


# -- the rig in the loop -------------------------------------------------------------


def _off_switches():
    return """
        fmus.plant.parameters.elasticity = false
        fmus.plant.parameters.ripple = false
        fmus.plant.parameters.payload = false
        fmus.enc.parameters.quantisation = false
        fmus.enc.parameters.differentiate = false
        fmus.drive.parameters.lag = false
        fmus.drive.parameters.saturation = false
        fmus.drive.parameters.quantisation = false
        fmus.drive.parameters.delay = false
    """


def test_rig_with_every_effect_off_is_prototype3(tmp_path, fmu_dir):
    from workbench.cosim.master import MasterOptions
    from workbench.cosim.execution import simulate_scenario
    from workbench.cosim.scenario_file import load_scenario

    assert set(RigEffects.none().__dict__.values()) == {False}
    traj = ROOT / "scenarios" / "trajectories" / "test_2.toml"
    p3 = write(tmp_path / "p3.toml", f"""
        extends = "{ROOT / 'scenarios' / 'examples' / 'pdplus_prototype3.toml'}"
        stop = 1.5
        record_every = 5
        record = ["plant.q1", "plant.q2", "plant.q3", "plant.dq1", "plant.dq2", "plant.dq3", "ctrl.tau1", "ctrl.tau2", "ctrl.tau3"]
        fmus.traj.parameters.trajectory_file = "{traj}"
    """)
    from workbench.plant.drives import save_drive_offsets

    # the same drives on both sides: Prototype 3's plant gets the rig drive's current-sensor offsets (seed 5)
    drives = save_drive_offsets(tmp_path / "drives.toml", _drive_offsets(load_rig("rig"), 5))
    p3 = write(tmp_path / "p3_drives.toml", f"""
        extends = "{p3}"
        fmus.plant.parameters.drives = "{drives}"
    """)
    off = write(tmp_path / "rig_off.toml", f"""
        extends = "{RIG_SCENARIO}"
        fmus.drive.parameters.seed = 5
        stop = 1.5
        record = ["plant.q1", "plant.q2", "plant.q3", "plant.dq1", "plant.dq2", "plant.dq3", "ctrl.tau1", "ctrl.tau2", "ctrl.tau3"]
        fmus.traj.parameters.trajectory_file = "{traj}"
    """ + _off_switches())
    a = simulate_scenario(load_scenario(p3), MasterOptions(fmu_dir=fmu_dir))
    b = simulate_scenario(load_scenario(off), MasterOptions(fmu_dir=fmu_dir))
    assert a.status == "ok" and b.status == "ok", (a.error, b.error)
    # the same physics and the same floats through a pass-through encoder and drive: 1e-9 m (and N)
    # is what the issue asks; the runs agree exactly
    for name in ("plant.q1", "plant.q2", "plant.q3", "plant.dq1", "plant.dq2", "plant.dq3"):
        np.testing.assert_allclose(b[name], a[name], rtol=0, atol=1e-9)
    for name in ("ctrl.tau1", "ctrl.tau2", "ctrl.tau3"):
        np.testing.assert_allclose(b[name], a[name], rtol=0, atol=1e-9)
    # and in fact bit for bit: the pass-throughs (clip at inf, quantise at 0, no lag, no delay) copy floats
    assert all(np.array_equal(b[n], a[n]) for n in ("plant.q1", "plant.q2", "plant.q3", "ctrl.tau1", "ctrl.tau2", "ctrl.tau3"))


def test_workbench_run_on_the_rig(tmp_path, fmu_dir):
    scen = write(tmp_path / "rig_short.toml", f"""
        extends = "{RIG_SCENARIO}"
        stop = 1.0
    """)
    r = run_cli("run", str(scen), "-o", str(tmp_path / "out"), fmu_dir=fmu_dir)
    assert r.returncode == 0, r.stderr
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["status"] == "ok"
    # PD+ with the nominal model keeps tracking on the rig (the rig errs more than Prototype 3 but
    # stays well inside the paper's millimetre range): a loose sanity bound, not a result
    assert 0.0 < summary["rms_error_mm"] < 2.0


@pytest.mark.parametrize("name", ["rig_plant", "drive", "encoder"])
def test_rig_fmus_validate_clean(name, fmu_dir):
    # fmpy's checks, units on every real variable, start values, one step with the default parameters
    from workbench.fmu.builder import registry_names
    from workbench.fmu.validation import validate

    assert name in registry_names()
    report = validate(fmu_dir / f"{name}.fmu")
    assert report.problems == [], report.problems


def test_rig_file_refuses_misspelt_keys(tmp_path):
    """Unknown keys in the rig's own tables are refused like those of a prototype file."""
    from workbench.errors import ModelFileError
    from workbench.robot.prototype import models_dir
    from workbench.robot.rig import load_rig

    text = (models_dir() / "prototypes" / "rig.toml").read_text()
    bad = tmp_path / "rig.toml"
    bad.write_text(text.replace("[rig.transmission]", "[rig.transmission]\nstiffnes = 1.0", 1))
    with pytest.raises(ModelFileError, match="stiffnes"):
        load_rig(str(bad))
