"""Start-up in any host: the first communication step of the paper's loop under Gauss-Seidel and Jacobi.

Before this was fixed, a Jacobi master (libcosim, or ``algorithm = "jacobi"``)
applied over the first step whatever the controller computed from the
plant's declared start values (q = 0: 62.6 kN per slider with the portable
PD+ export, 0 N with the native one). Now the plant's outputs are its initial
state from initialisation mode on and every controller's first force follows
from its first inputs, so the first step applies the law at the initial
state: for a plant at rest at home and a reference standing still there,
exactly the holding force G(q0), whose sum is the robot's weight.
"""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

import pythonfmu  # noqa: F401  (a required dependency: a broken install fails, it does not skip)
import fmpy  # noqa: F401  (a required dependency: a broken install fails, it does not skip)

from workbench.cosim.execution import simulate_scenario
from workbench.cosim.scenario_file import load_scenario
from workbench.fmu.export_request import ControllerExport
from workbench.fmu.native_export import export_native_controller
from workbench.fmu.portable_export import export_controller
from workbench.robot import load_prototype
from workbench.robot.dynamic_model import load_model, save_model, true_model
from workbench.plant.exudyn_import import load_exudyn

# a required dependency: a broken install fails, it does not skip; imported as the plant imports it
# (its fast module where the CPU has AVX2), so that this process runs the plant's default module
load_exudyn()

ROOT = Path(__file__).resolve().parents[1]
TRAJECTORY = ROOT / "scenarios" / "trajectories" / "demo_slow.toml"
WEIGHT = 385.435  # N: the Table III masses' total weight (models/prototypes/prototype1.toml), carried by the three sliders at rest
GAINS = "Kp1 = 2.5e5\nKp2 = 2.5e5\nKp3 = 2.5e5\nKd1 = 2.5e4\nKd2 = 2.5e4\nKd3 = 2.5e4\n"


@pytest.fixture(scope="module")
def controllers(tmp_path_factory) -> dict:
    """The three PD+ controllers of Prototype 2's true model: the workbench's FMU, the portable and the native export."""
    tmp = tmp_path_factory.mktemp("startup")
    model = save_model(true_model(load_prototype(2)), tmp / "prototype2-true.toml")
    exp = ControllerExport("pdplus", model)
    return {
        "workbench": None,
        "portable": export_controller(exp, tmp / "portable.fmu"),
        "native": export_native_controller(exp, tmp / "native.fmu").path,
        "model": model,
    }


def scenario(tmp: Path, controllers: dict, which: str, algorithm: str, trajectory: bool, stop: float = 0.05) -> Path:
    """Trajectory, a PD+ controller and the plant of Prototype 2 (at rest at home), connected as in the paper."""
    if controllers[which] is None:
        ctrl = ('fmu = "controller"\n[fmus.ctrl.parameters]\nvariant = "pdplus"\n'
                f'model = "file:{controllers["model"]}"\nprototype = "2"\nfriction_compensation = true\n' + GAINS)
    else:
        ctrl = f'fmu = "{controllers[which]}"\n[fmus.ctrl.parameters]\n' + GAINS
    traj = f'parameters = {{ trajectory_file = "file:{TRAJECTORY}" }}\n' if trajectory else ""
    conns = [("traj", f"{p}{i}", "ctrl", f"{p}{i}") for p in ("qd", "dqd", "ddqd") for i in (1, 2, 3)]
    conns += [("plant", f"{p}{i}", "ctrl", f"{p}{i}") for p in ("q", "dq") for i in (1, 2, 3)]
    conns += [("ctrl", f"tau{i}", "plant", f"tau{i}") for i in (1, 2, 3)]
    record = [f"plant.{p}{i}" for p in ("q", "f") for i in (1, 2, 3)] + [f"ctrl.tau{i}" for i in (1, 2, 3)]
    text = f"""
name = "startup-{which}-{algorithm}"
stop = {stop}
step = 0.001
algorithm = "{algorithm}"
record = {record!r}
[fmus.ctrl]
{ctrl}
[fmus.plant]
fmu = "plant"
parameters = {{ prototype = "2", internal_step = 0.001, z0 = 0.0 }}
[fmus.traj]
fmu = "trajectory"
{traj}""" + "".join(f'[[connections]]\nfrom = "{a}.{x}"\nto = "{b}.{y}"\n' for a, x, b, y in conns)
    p = tmp / f"{which}_{algorithm}_{int(trajectory)}.toml"
    p.write_text(text)
    return p


def first_forces(result) -> np.ndarray:
    """The actuator forces the plant applied over the first communication step (N)."""
    return np.array([result[f"plant.f{i}"][1] for i in (1, 2, 3)])


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("which", ["workbench", "portable", "native"])
def test_first_step_holds_the_robot_at_rest(which, algorithm, controllers, tmp_path):
    """Reference standing still at home, plant at rest there: the first step applies the holding force."""
    r = simulate_scenario(load_scenario(scenario(tmp_path, controllers, which, algorithm, trajectory=False)))
    assert r.ok, r.error
    proto = load_prototype(2)
    g = proto.geometry
    holding = true_model(proto).gravity_vector(g, np.full((1, 3), g.home))[0]
    f = first_forces(r)
    # PD+ at the initial state: no error, no velocity, no acceleration, so tau = G(q0) of the
    # controller's (true) model, evaluated by generated code in another operation order than
    # gravity_vector: equal to round-off (measured 5.7e-14 N, one ulp at ~300 N; 1e-12 N: about 20 ulp)
    assert_allclose(f, holding, rtol=0, atol=1e-12)
    assert abs(f.sum() - WEIGHT) < 1e-3  # the three sliders carry the weight (385.435 N to 6 digits)
    # held: the sliders stay at home (to the solver's tolerance: measured 7.2e-8 m with Gauss-Seidel,
    # 8.7e-11 m with Jacobi; far below a micrometre)
    q = np.column_stack([r[f"plant.q{i}"] for i in (1, 2, 3)])
    assert np.abs(q - g.home).max() < 1e-7


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("which", ["workbench", "portable", "native"])
def test_first_step_follows_the_law_at_the_initial_state(which, algorithm, controllers, tmp_path):
    """The demo trajectory (at rest at home, accelerating): first forces = G(q0) + M(q0) ddqd(0), within 0.8 kN."""
    from workbench.robot.trajectory import load_trajectory

    r = simulate_scenario(load_scenario(scenario(tmp_path, controllers, which, algorithm, trajectory=True)))
    assert r.ok, r.error
    proto = load_prototype(2)
    g = proto.geometry
    model = load_model(controllers["model"])
    q0 = np.full((1, 3), g.home)
    ddqd0 = np.asarray(load_trajectory(TRAJECTORY).sampler()(0.0))[6:9]
    assert np.abs(ddqd0).max() > 0.1  # m/s2: the reference accelerates at t = 0, so this is not the rest case
    want = model.forces(g, q0, np.zeros((1, 3)), ddqd0[None, :])[0]
    f = first_forces(r)
    # the law at the initial state (the PD terms vanish: q = qd, dq = dqd = 0 at t = 0); model
    # forces of ~1e2 N by generated code vs the regressor: round-off (measured 5.7e-14 N, one ulp at
    # ~300 N; 1e-12 N: about 20 ulp)
    assert_allclose(f, want, rtol=0, atol=1e-12)
    # the stated bound: within |M(q0) ddqd(0)| of the holding force (here under 0.2 kN per slider);
    # before, a Jacobi master applied 62.6 kN (portable export) or 0 N (native) over this step
    holding = model.gravity_vector(g, q0)[0]
    inertial = np.abs(model.mass_matrix(g, q0)[0] @ ddqd0)
    assert np.all(np.abs(f - holding) <= inertial + 1e-8)
    assert np.abs(f).max() < 800.0


def test_libcosim_first_step_and_run_match_the_workbench(controllers, tmp_path):
    """libcosim (Jacobi, from the SSP) applies the same first forces and runs the same loop as the workbench."""
    from test_export_ssp import run_libcosim
    from workbench.cosim.ssp_export import export_ssp

    sc = load_scenario(scenario(tmp_path, controllers, "portable", "jacobi", trajectory=True, stop=0.1))
    wb = simulate_scenario(sc)
    assert wb.ok, wb.error
    ssp = export_ssp(sc.path, tmp_path / "startup.ssp")
    with zipfile.ZipFile(ssp) as z:
        assert "resources/portable.fmu" in z.namelist()
    names = [f"plant.{p}{i}" for p in ("f", "q") for i in (1, 2, 3)]
    lc = run_libcosim(ssp, names, tmp_path)  # values after each step
    ours = np.column_stack([wb[n][1:] for n in names])
    # same FMUs and the same Jacobi schedule: the first step's forces are the same doubles (measured
    # difference 0 N: compared exactly), the slider positions agree to the solver's round-off
    # (measured 1.3e-16 m RMS; 1e-12 m leaves four orders for other hosts' libm, as in test_export_ssp)
    assert_allclose(lc[0, :3], ours[0, :3], rtol=0, atol=0)
    assert np.abs(lc[0, :3]).max() < 800.0
    rms = np.sqrt(np.mean((lc[:, 3:] - ours[:, 3:]) ** 2))
    print(f"libcosim first-step forces {lc[0, :3]} N; RMS q libcosim - workbench {rms:.3g} m; "
          f"max first-step force difference {np.abs(lc[0, :3] - ours[0, :3]).max():.3g} N")
    assert rms < 1e-12
