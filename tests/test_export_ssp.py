"""Tests of SSP export/import: round trip, libcosim runs the exported archive, broken archives."""

from __future__ import annotations

import io
import shutil
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from cosim_testfmus import build_test_fmus
from workbench.cosim.execution import simulate_scenario
from workbench.cosim.scenario_file import load_scenario
from workbench.errors import ScenarioError
from workbench.fmi import read_model
from workbench.cosim.ssp_export import export_ssp
from workbench.cosim.ssp_import import extract_ssp, load_ssp

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def test_fmus(tmp_path_factory):
    return build_test_fmus(tmp_path_factory.mktemp("fmus"))


def loop_scenario(tmp: Path, fmus: dict, impl: str = "C") -> Path:
    p = tmp / "loop.toml"
    p.write_text(f"""
name = "dahl-loop"
stop = 0.5
step = 0.001
algorithm = "jacobi"
record = ["dahl.x", "gain.y"]
[fmus.dahl]
fmu = "{fmus[impl + 'Dahlquist']}"
parameters = {{ k = -2.0, x0 = 1.0 }}
[fmus.gain]
fmu = "{fmus[impl + 'Gain']}"
parameters = {{ g = -0.5 }}
[[connections]]
from = "dahl.x"
to = "gain.u"
gain = 3.0
offset = 0.25
[[connections]]
from = "gain.y"
to = "dahl.u"
""")
    return p


def robot_scenario(tmp: Path) -> Path:
    """Plant (Prototype 2) driven open loop by the trajectory FMU: tau = 400 kg * ddqd + weight share."""
    from workbench.robot.prototype import load_prototype
    from workbench.robot.trajectory import FourierTrajectory, trajectory_to_toml

    home = load_prototype(2).geometry.home
    a = np.zeros((3, 2))
    a[:, 0] = [0.02, -0.015, 0.01]
    traj = FourierTrajectory(f=2.0, q0=np.full(3, home), a=a, b=np.zeros((3, 2)), description="test")
    (tmp / "traj.toml").write_text(trajectory_to_toml(traj))
    conns = "".join(f"""
[[connections]]
from = "traj.ddqd{i}"
to = "plant.tau{i}"
gain = 400.0
offset = 128.478
""" for i in (1, 2, 3))
    p = tmp / "robot.toml"
    p.write_text(f"""
name = "robot-open-loop"
stop = 0.1
step = 0.001
algorithm = "jacobi"
record = ["plant.q1", "plant.q2", "plant.q3", "traj.ddqd1"]
[fmus.traj]
fmu = "trajectory"
parameters = {{ trajectory_file = "file:traj.toml" }}
[fmus.plant]
fmu = "plant"
parameters = {{ prototype = "file:{ROOT / 'models' / 'prototypes' / 'prototype2.toml'}" }}
{conns}
""")
    return p


# libcosim runs in a child process: tearing down its pythonfmu instances can corrupt the heap at
# interpreter exit ("corrupted double-linked list", SIGABRT after every test passed, seen about
# once in five runs of this file in one process); in a child the parent only reads its results.
LIBCOSIM_RUNNER = textwrap.dedent('''
    import os, sys
    import numpy as np
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    root, n, out, names = sys.argv[1], int(sys.argv[2]), sys.argv[3], sys.argv[4:]
    # a fresh interpreter that never imports Exudyn itself: libcosim's worker threads instantiate
    # and step the plant FMU, whose first import of Exudyn happens there (workbench.plant.exudyn_import.load_exudyn)
    assert "exudyn" not in sys.modules
    log_output_level(CosimLogLevel.ERROR)
    ex = CosimExecution.from_ssp_file(root)  # an .ssp zip or an extracted folder, from any working directory
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    infos = {s.name.decode(): s.index for s in ex.slave_infos()}
    vrs = {(inst, v.name.decode()): v.reference for inst, idx in infos.items() for v in ex.slave_variables(idx)}
    rows = []
    for k in range(n):
        if not ex.step():
            sys.exit(f"libcosim step {k} failed")
        rows.append([obs.last_real_values(slave_index=infos[f], variable_references=[vrs[(f, v)]])[0]
                     for f, _, v in (nm.partition(".") for nm in names)])
    np.save(out, np.array(rows))
    sys.stdout.flush()
    os._exit(0)  # skip libcosim's teardown at exit: the results are written
''')


def run_libcosim(ssp: Path, names: list[str], tmp: Path, where: str = "elsewhere") -> np.ndarray:
    """Run the exported archive in libcosim (in a child process); values at every step.

    ``where``: ``"root"`` (extracted, run from its folder), ``"elsewhere"`` (extracted, run from
    another folder) or ``"zip"`` (the .ssp itself, from another folder).
    """
    import libcosimpy  # noqa: F401  (required: fails, never skips)
    root = tmp / f"extracted_{where}"
    with zipfile.ZipFile(ssp) as z:
        z.extractall(root)
    cwd = root if where == "root" else tmp / "elsewhere"
    cwd.mkdir(exist_ok=True)
    sc = load_ssp(ssp)
    n = round((sc.stop - sc.start) / sc.step)
    (tmp / "libcosim_runner.py").write_text(LIBCOSIM_RUNNER)
    out = tmp / f"libcosim_{where}.npy"
    target = ssp.resolve() if where == "zip" else root
    r = subprocess.run([sys.executable, str(tmp / "libcosim_runner.py"), str(target), str(n), str(out), *names],
                       capture_output=True, text=True, timeout=600, cwd=cwd)
    assert r.returncode == 0, f"libcosim run failed ({r.returncode}): {r.stderr[-2000:]}"
    return np.load(out)


def test_round_trip_keeps_the_scenario(test_fmus, tmp_path):
    sc = load_scenario(loop_scenario(tmp_path, test_fmus))
    ssp = export_ssp(sc.path, tmp_path / "loop.ssp")
    back = load_scenario(ssp)  # load_scenario hands .ssp files to load_ssp
    assert (back.start, back.stop, back.step, back.algorithm, back.seed) == (sc.start, sc.stop, sc.step, sc.algorithm, sc.seed)
    assert [f.name for f in back.fmus] == [f.name for f in sc.fmus]
    assert [dict(f.parameters) for f in back.fmus] == [dict(f.parameters) for f in sc.fmus]
    assert [(c.src, c.dst, c.gain, c.offset) for c in back.connections] == \
           [(c.src, c.dst, c.gain, c.offset) for c in sc.connections]
    assert back.record == sc.record
    a, b = simulate_scenario(sc), simulate_scenario(back)
    assert a.ok and b.ok
    assert_allclose(b.data, a.data, rtol=0, atol=0)  # same FMUs, same schedule: bit-identical


@pytest.mark.parametrize("impl", ["C", "Py"])
def test_libcosim_runs_exported_loop_like_the_workbench(impl, test_fmus, tmp_path):
    sc = load_scenario(loop_scenario(tmp_path, test_fmus, impl))
    ssp = export_ssp(sc.path, tmp_path / "loop.ssp")
    wb = simulate_scenario(sc)
    assert wb.ok
    names = list(sc.record)
    lc = run_libcosim(ssp, names, tmp_path)
    ours = np.column_stack([wb[n][1:] for n in names])
    assert np.ptp(ours[:, 0]) > 0.1  # the loop moves: not comparing constants
    # both are Jacobi schemes on exact (ZOH) steps with the gain/offset as ssc:LinearTransformation:
    # they differ only by round-off (measured 1.4e-16); 1e-12 leaves four orders for other hosts' libm
    print(f"RMS libcosim - workbench ({impl} loop):", np.sqrt(np.mean((lc - ours) ** 2)))
    assert np.sqrt(np.mean((lc - ours) ** 2)) < 1e-12


@pytest.mark.parametrize("where", ["root", "elsewhere", "zip"])
def test_libcosim_runs_exported_robot_loop_like_the_workbench(where, tmp_path):
    """The files the plant and trajectory need travel inside their FMUs: the archive runs from anywhere."""
    sc = load_scenario(robot_scenario(tmp_path))
    ssp = export_ssp(sc.path, tmp_path / "robot.ssp")
    with zipfile.ZipFile(ssp) as z:
        names = z.namelist()
        assert sorted(names) == ["SystemStructure.ssd", "resources/plant.fmu", "resources/trajectory.fmu"]
        with zipfile.ZipFile(io.BytesIO(z.read("resources/trajectory.fmu"))) as f:
            assert "resources/files/0_traj.toml" in f.namelist()
        with zipfile.ZipFile(io.BytesIO(z.read("resources/plant.fmu"))) as f:
            assert "resources/files/0_prototype2.toml" in f.namelist()
    wb = simulate_scenario(sc)
    assert wb.ok, wb.error
    q = ["plant.q1", "plant.q2", "plant.q3"]
    lc = run_libcosim(ssp, q, tmp_path, where)
    ours = np.column_stack([wb[n][1:] for n in q])
    assert np.ptp(ours) > 1e-4  # the sliders move (m)
    print(f"RMS libcosim ({where}) - workbench, m:", np.sqrt(np.mean((lc - ours) ** 2)))
    # same FMUs, same Jacobi schedule, same parameters (applied by libcosim from the SSD):
    # the slider positions agree to the solver's round-off (measured 2.8e-16 m); 1e-12 m: four orders of margin
    assert np.sqrt(np.mean((lc - ours) ** 2)) < 1e-12


def test_reimported_robot_archive_gives_the_same_run(tmp_path):
    """Re-importing the self-contained archive (files inside the FMUs) reproduces the run bit for bit."""
    sc = load_scenario(robot_scenario(tmp_path))
    ssp = export_ssp(sc.path, tmp_path / "robot.ssp")
    back = load_scenario(ssp)
    assert dict(back.fmu("traj").parameters)["trajectory_file"] == "files/0_traj.toml"  # resolved by the FMU
    a, b = simulate_scenario(sc), simulate_scenario(back)
    assert a.ok and b.ok, (a.error, b.error)
    assert np.ptp(a.data) > 1e-4
    assert_allclose(b.data, a.data, rtol=0, atol=0)  # the same FMUs and files: bit-identical


def test_every_unit_is_defined_with_si_exponents(tmp_path):
    import xml.etree.ElementTree as ET

    from workbench.cosim.ssp_format import NS

    sc = load_scenario(robot_scenario(tmp_path))
    ssp = export_ssp(sc.path, tmp_path / "robot.ssp")
    with zipfile.ZipFile(ssp) as z:
        root = ET.fromstring(z.read("SystemStructure.ssd"))
    used = {e.get("unit") for e in root.iter() if e.get("unit") and e.tag.endswith("}Real")}
    defined = {u.get("name"): u.find("ssc:BaseUnit", NS).attrib for u in root.findall("ssd:Units/ssc:Unit", NS)}
    assert used and used <= set(defined), used - set(defined)
    assert defined["N"] == {"kg": "1", "m": "1", "s": "-2"} and defined["m/s2"] == {"m": "1", "s": "-2"}
    assert defined["rad"] == {"rad": "1"}
    # SSP 1.0 order: System, Enumerations, Units, DefaultExperiment, Annotations
    tags = [c.tag.rpartition("}")[2] for c in root]
    assert tags == ["System", "Units", "DefaultExperiment", "Annotations"]


@pytest.fixture(scope="module")
def ball_fmu(tmp_path_factory):
    from validate_testfmus import build_validate_fmus

    return build_validate_fmus(tmp_path_factory.mktemp("ball"))["C2Ball"]


def ball_scenario(tmp: Path, fmu: Path, mode: int) -> Path:
    p = tmp / "ball.toml"
    p.write_text(f"""
name = "ball"
stop = 2.0
step = 0.01
record = ["ball.h", "ball.bounces"]
[fmus.ball]
fmu = "{fmu}"
parameters = {{ mode = {mode}, e = 0.5 }}
""")
    return p


def test_enumerations_are_exported_as_integers_with_their_items(ball_fmu, tmp_path):
    import xml.etree.ElementTree as ET

    from workbench.cosim.ssp_format import NS

    sc = load_scenario(ball_scenario(tmp_path, ball_fmu, 1))  # 1: "elastic"
    ssp = export_ssp(sc.path, tmp_path / "ball.ssp")
    with zipfile.ZipFile(ssp) as z:
        root = ET.fromstring(z.read("SystemStructure.ssd"))
    items = {i.get("name"): i.get("value") for i in root.findall("ssd:Enumerations/ssc:Enumeration[@name='BallMode']/ssc:Item", NS)}
    assert items == {"elastic": "1", "damped": "2"}
    # an Integer connector and an Integer value, as FMI accesses an enumeration (libcosim aborts on
    # ssc:Enumeration connectors and ssv:Enumeration values)
    conn = root.find(".//ssd:Connector[@name='mode']", NS)
    assert [c.tag.rpartition("}")[2] for c in conn] == ["Integer"]
    assert root.find(".//ssv:Parameter[@name='mode']/ssv:Integer", NS).get("value") == "1"
    assert root.find(".//ssd:Connector/ssc:Enumeration", NS) is None
    # the connectors are what a host needs: the inputs, outputs and parameters, not every variable
    needed = {v.name for v in read_model(ball_fmu).variables if v.causality in ("input", "output", "parameter")}
    assert {c.get("name") for c in root.findall(".//ssd:Connector", NS)} == needed
    back = load_scenario(ssp)
    assert dict(back.fmu("ball").parameters)["mode"] == 1
    a, b = simulate_scenario(sc), simulate_scenario(back)
    assert a.ok and b.ok
    assert a["ball.bounces"][-1] >= 2  # it bounces (the elastic mode keeps the speed)
    assert_allclose(b.data, a.data, rtol=0, atol=0)


@pytest.mark.parametrize("mode", [1, 2])
def test_libcosim_loads_and_runs_an_exported_ssp_with_an_enumeration(ball_fmu, mode, tmp_path):
    """An FMU with an enumeration variable: the exported archive loads and runs in libcosim (in a child
    process: libcosim aborts with SIGABRT on what it cannot load, which an Enumeration connector was).

    libcosim ignores FMI 2 enumeration variables altogether (it logs "FMI 2.0 Enumeration variable type
    not supported, variable with name mode will be ignored"), so the parameter ``mode`` reaches the FMU
    only in the workbench: with ``mode`` at its start value (2) both give the same heights (atol 1e-12:
    libcosim counts time in integer nanoseconds, so its step is 0.01 s to an ulp); with mode 1 libcosim
    runs the start value's mode, which the test shows too, so that a libcosim that learns enumerations
    is noticed.
    """
    sc = load_scenario(ball_scenario(tmp_path, ball_fmu, mode))
    ssp = export_ssp(sc.path, tmp_path / "ball.ssp")
    lc = run_libcosim(ssp, ["ball.h", "ball.v"], tmp_path)
    ours = simulate_scenario(sc)
    assert ours.ok
    n = round((sc.stop - sc.start) / sc.step)
    assert lc.shape == (n, 2) and np.all(np.isfinite(lc))
    assert np.ptp(lc[:, 0]) > 0.5  # it ran: the ball fell and bounced
    (tmp_path / "start").mkdir()
    start_mode = simulate_scenario(load_scenario(ball_scenario(tmp_path / "start", ball_fmu, 2)))
    assert_allclose(lc[:, 0], start_mode["ball.h"][1:], rtol=0, atol=1e-12)
    if mode == 1:  # the elastic mode in the workbench differs from libcosim's (start value) run
        assert np.abs(lc[:, 0] - ours["ball.h"][1:]).max() > 0.1


def test_an_enumeration_value_outside_its_items_is_refused_in_one_line(ball_fmu, tmp_path):
    r = subprocess.run([sys.executable, "-m", "workbench", "export", "ssp", str(ball_scenario(tmp_path, ball_fmu, 7)),
                        "-o", str(tmp_path / "ball.ssp")], capture_output=True, text=True)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "an item of enumeration 'BallMode' (1 elastic, 2 damped), got 7" in lines[0], r.stderr


def test_run_cli_accepts_ssp(test_fmus, tmp_path):
    ssp = export_ssp(loop_scenario(tmp_path, test_fmus), tmp_path / "loop.ssp")
    r = subprocess.run([sys.executable, "-m", "workbench", "run", str(ssp), "-o", str(tmp_path / "out"),
                        "--no-plots", "--progress", "off"], capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "out" / "results.csv").is_file()


def _broken(ssp: Path, tmp: Path, edit) -> Path:
    root = tmp / "broken"
    shutil.copytree(extract_ssp(ssp), root)
    edit(root)
    return root


@pytest.mark.parametrize("edit, message", [
    (lambda r: (r / "resources" / "CGain.fmu").unlink(), "an FMU inside the archive, resources/CGain.fmu is missing"),
    (lambda r: (r / "SystemStructure.ssd").write_text(
        (r / "SystemStructure.ssd").read_text().replace('startElement="gain"', 'startElement="gian"')),
     "Connections.Connection[1].startElement: a declared component"),
    (lambda r: (r / "SystemStructure.ssd").write_text(
        (r / "SystemStructure.ssd").read_text().replace('endConnector="u"', 'endConnector="nope"', 1)),
     "Connections.Connection[0].endConnector: a connector of component 'gain'"),
    (lambda r: (r / "SystemStructure.ssd").write_text("<not-xml"), "valid XML"),
])
def test_broken_ssp_gives_one_clear_error(edit, message, test_fmus, tmp_path):
    ssp = export_ssp(loop_scenario(tmp_path, test_fmus), tmp_path / "loop.ssp")
    root = _broken(ssp, tmp_path, edit)
    with pytest.raises(ScenarioError) as exc:
        load_scenario(root)
    assert message in str(exc.value) and "\n" not in str(exc.value)


def test_broken_ssp_cli_one_line(test_fmus, tmp_path):
    ssp = export_ssp(loop_scenario(tmp_path, test_fmus), tmp_path / "loop.ssp")
    bad = tmp_path / "bad.ssp"
    with zipfile.ZipFile(ssp) as zin, zipfile.ZipFile(bad, "w") as zout:
        for item in zin.infolist():
            if not item.filename.endswith("CDahlquist.fmu"):
                zout.writestr(item, zin.read(item.filename))
    r = subprocess.run([sys.executable, "-m", "workbench", "run", str(bad), "-o", str(tmp_path / "o")],
                       capture_output=True, text=True)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "resources/CDahlquist.fmu is missing" in lines[0], r.stderr


def test_libcosim_runs_exported_paper_loop_like_the_workbench(tmp_path):
    """The paper's loop (trajectory, PD+ controller FMU, plant; Prototype 2), short and Jacobi for libcosim."""
    base = ROOT / "scenarios" / "examples" / "pdplus_prototype2.toml"
    if not base.is_file():
        pytest.skip("the paper's loop scenario is not there")
    p = tmp_path / "paper.toml"
    p.write_text(f'extends = "{base}"\nname = "paper-loop-short"\nstop = 0.05\nalgorithm = "jacobi"\n')
    sc = load_scenario(p)
    ssp = export_ssp(sc.path, tmp_path / "paper.ssp")
    wb = simulate_scenario(sc)
    assert wb.ok, wb.error
    q = ["plant.q1", "plant.q2", "plant.q3"]
    lc = run_libcosim(ssp, q, tmp_path)
    ours = np.column_stack([wb[n][1:] for n in q])
    assert np.all(np.isfinite(lc))
    print("RMS libcosim - workbench (paper loop, workbench controller FMU), m:", np.sqrt(np.mean((lc - ours) ** 2)))
    # same FMUs, Jacobi schedule and parameters in both masters: slider positions to round-off
    # (measured 9.9e-17 m); 1e-12 m: four orders of margin
    assert np.sqrt(np.mean((lc - ours) ** 2)) < 1e-12


def native_loop_scenario(tmp: Path) -> tuple[Path, Path]:
    """The paper's loop on Prototype 2 with the NATIVE PD+ controller FMU (Model 2 when identified), by path."""
    from workbench.fmu.export_request import ControllerExport
    from workbench.fmu.native_export import export_native_controller
    from workbench.robot import load_prototype
    from workbench.robot.dynamic_model import save_model, true_model

    model = ROOT / "models" / "identified" / "prototype2" / "reduced.toml"
    if not model.is_file():
        model = save_model(true_model(load_prototype(2)), tmp / "prototype2-true.toml")
    fmu = export_native_controller(ControllerExport("pdplus", model), tmp / "ctrl_native.fmu").path
    conns = [("traj", f"{p}{i}", "ctrl", f"{p}{i}") for p in ("qd", "dqd", "ddqd") for i in (1, 2, 3)]
    conns += [("plant", f"{p}{i}", "ctrl", f"{p}{i}") for p in ("q", "dq") for i in (1, 2, 3)]
    conns += [("ctrl", f"tau{i}", "plant", f"tau{i}") for i in (1, 2, 3)]
    text = f"""
name = "paper-loop-native"
stop = 0.05
step = 0.001
algorithm = "jacobi"
record = ["plant.q1", "plant.q2", "plant.q3", "ctrl.tau1"]
[fmus.ctrl]
fmu = "{fmu}"
parameters = {{ Kp1 = 2.5e5, Kp2 = 2.5e5, Kp3 = 2.5e5, Kd1 = 2.5e4, Kd2 = 2.5e4, Kd3 = 2.5e4 }}
[fmus.plant]
fmu = "plant"
parameters = {{ prototype = "2", internal_step = 0.001, z0 = 0.0 }}
[fmus.traj]
fmu = "trajectory"
parameters = {{ trajectory_file = "file:{ROOT / 'scenarios' / 'trajectories' / 'demo_slow.toml'}" }}
""" + "".join(f'[[connections]]\nfrom = "{a}.{x}"\nto = "{b}.{y}"\n' for a, x, b, y in conns)
    p = tmp / "native_loop.toml"
    p.write_text(text)
    return p, fmu


def test_libcosim_runs_exported_paper_loop_with_native_controller(tmp_path):
    """Trajectory, native C PD+ controller (a .fmu by path), plant of Prototype 2: libcosim vs the workbench."""
    sc = load_scenario(native_loop_scenario(tmp_path)[0])
    ssp = export_ssp(sc.path, tmp_path / "native.ssp")
    with zipfile.ZipFile(ssp) as z:
        assert "resources/ctrl_native.fmu" in z.namelist()
    wb = simulate_scenario(sc)
    assert wb.ok, wb.error
    assert np.abs(wb["ctrl.tau1"]).max() > 50.0  # the controller carries the robot (~130 N per slider)
    assert np.ptp(np.column_stack([wb[n] for n in ("plant.q1", "plant.q2", "plant.q3")])) > 1e-4  # sliders move (m)
    q = ["plant.q1", "plant.q2", "plant.q3"]
    lc = run_libcosim(ssp, q, tmp_path)
    ours = np.column_stack([wb[n][1:] for n in q])
    assert np.all(np.isfinite(lc))
    print("RMS libcosim - workbench (native controller), m:", np.sqrt(np.mean((lc - ours) ** 2)))
    # same FMUs (the C controller is deterministic), Jacobi schedule and parameters in both masters:
    # slider positions agree to round-off (measured 1.0e-16 m); 1e-12 m: four orders of margin
    assert np.sqrt(np.mean((lc - ours) ** 2)) < 1e-12


def test_scenario_without_connections_exports_a_valid_ssd(test_fmus, tmp_path):
    """No empty ``<ssd:Connections/>`` (SSP 1.0 wants one or more Connection in it); the archive validates."""
    from ssp_schema import assert_valid_ssp, ssd_errors

    p = tmp_path / "alone.toml"
    p.write_text(f"""
name = "alone"
stop = 0.1
step = 0.01
[fmus.dahl]
fmu = "{test_fmus['CDahlquist']}"
parameters = {{ k = -2.0, x0 = 1.0 }}
""")
    ssp = export_ssp(p, tmp_path / "alone.ssp")
    assert_valid_ssp(ssp)
    ssd = zipfile.ZipFile(ssp).read("SystemStructure.ssd")
    assert b"Connections" not in ssd
    # the validator can fail: the same document with the empty element the export used to write
    bad = ssd.replace(b"</ssd:Elements>", b"</ssd:Elements><ssd:Connections/>")
    assert any("Connections" in e for e in ssd_errors(bad))


def test_exported_archive_keeps_the_users_umask(test_fmus, tmp_path):
    import os

    old = os.umask(0o022)
    try:
        ssp = export_ssp(loop_scenario(tmp_path, test_fmus), tmp_path / "m.ssp")
    finally:
        os.umask(old)
    assert (ssp.stat().st_mode & 0o777) == 0o644
