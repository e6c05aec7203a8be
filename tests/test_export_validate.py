"""Tests of ``workbench validate FMU``: FMUs the workbench did not write pass, real violations are named."""

from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from cosim_testfmus import build_test_fmus
from validate_testfmus import build_validate_fmus
from workbench.errors import FMUError
from workbench.fmu.validation import validate


@pytest.fixture(scope="module")
def test_fmus(tmp_path_factory):
    return build_test_fmus(tmp_path_factory.mktemp("fmus"))


@pytest.fixture(scope="module")
def third_party(tmp_path_factory):
    """FMI 2.0 and 3.0 FMUs the workbench did not write (tests/validate_testfmus.py), compiled from C."""
    return build_validate_fmus(tmp_path_factory.mktemp("third_party"))


def _edited(fmu: Path, tmp: Path, edit_xml=None, drop: str | None = None) -> Path:
    """A copy of a compiled FMU with its model description edited and/or one file left out."""
    out = tmp / f"edited_{fmu.name}"
    with zipfile.ZipFile(fmu) as zin, zipfile.ZipFile(out, "w") as zout:
        for item in zin.infolist():
            if item.filename == drop:
                continue
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml" and edit_xml is not None:
                data = edit_xml(data.decode()).encode()
            zout.writestr(item, data)
    return out


def test_missing_units_are_notes_not_problems(test_fmus):
    # FMI does not require units: the pythonfmu test FMU declares none and still passes
    report = validate(test_fmus["PyDahlquist"])
    assert report.ok, report.problems
    assert any("declare no unit (FMI does not require one): x, u, k, x0" in n for n in report.notes)


@pytest.mark.parametrize("name", ["C2Ball", "C3Stair"])
def test_third_party_fmus_raise_no_false_alarm(name, third_party):
    """Events in a step, integer, boolean and string variables, a resource file, approx outputs, aliases,
    arrays and a structural parameter: all legal, so no problem; the legal peculiarities are notes."""
    r = subprocess.run([sys.executable, "-m", "workbench", "validate", "-v", str(third_party[name])],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    assert r.stdout.strip().splitlines()[-1] == f"{name}.fmu: no problems found"
    notes = validate(third_party[name]).notes
    assert any("stepped once" in n for n in notes)  # it ran: the resource file was found
    if name == "C2Ball":
        assert any("declare no unit (FMI does not require one): v, e" in n for n in notes)
        assert any("value reference 0 (Real) is shared by h, height: aliases, legal in FMI 2.0" in n for n in notes)
    else:
        assert any("declare no unit (FMI does not require one): gains, y, level" in n for n in notes)
        assert any("structural parameter 'n'" in n for n in notes)
        assert any("array variable 'gains' ['n']" in n for n in notes)
        assert any("array variable 'y' ['n']" in n for n in notes)


def test_third_party_fmus_step_through_their_events(third_party, tmp_path):
    """The workbench runs both, and their events happen inside the steps (so validate's step crossed one)."""
    from workbench.cosim.execution import simulate_scenario
    from workbench.cosim.scenario_file import load_scenario

    p = tmp_path / "both.toml"
    p.write_text(f"""
name = "third-party"
stop = 1.0
step = 0.25
record = ["ball.h", "ball.bounces", "ball.contact", "stair.counter", "stair.tick", "stair.level"]
[fmus.ball]
fmu = "{third_party['C2Ball']}"
[fmus.stair]
fmu = "{third_party['C3Stair']}"
""")
    r = simulate_scenario(load_scenario(p))
    assert r.ok, r.error
    assert r["ball.bounces"][-1] >= 1 and r["ball.contact"].max() == 1.0  # impacts at 0.45 s, ...
    assert list(r["stair.counter"]) == [0, 1, 2, 3, 5]  # floor(t / 0.2) at t = 0, 0.25, ..., 1
    assert r["stair.level"][-1] == 5.5  # counter + the offset read from resources/offset.txt


@pytest.mark.parametrize("edit, drop, problem", [
    # FMI 3.0: value references are unique
    (lambda x: x.replace('name="level" valueReference="4"', 'name="level" valueReference="5"')
     .replace('<Output valueReference="4" dependencies=""/>', "").replace('<InitialUnknown valueReference="4" dependencies=""/>', ""),
     None, "value reference 5 is used by level, counter (FMI 3.0: every variable has its own value reference)"),
    # an exact output needs a start value
    (lambda x: x.replace('initial="exact" start="0"/>', 'initial="exact"/>'), None,
     "output 'counter' is declared initial=exact but has no start value"),
    # the resource file is part of the FMU
    (None, "resources/offset.txt", "does not instantiate"),
])
def test_real_violations_fail(edit, drop, problem, third_party, tmp_path):
    bad = _edited(third_party["C3Stair"], tmp_path, edit, drop)
    r = subprocess.run([sys.executable, "-m", "workbench", "validate", str(bad)], capture_output=True, text=True)
    assert r.returncode == 1
    assert any(problem in line for line in r.stdout.splitlines()), r.stdout


def test_exact_output_changed_by_initialisation_is_a_problem(third_party, tmp_path):
    # what the plant FMU did before: q declared exact with start 0, the plant at 0.25 m after initialisation
    bad = _edited(third_party["C2Ball"], tmp_path, lambda x: x.replace(
        'causality="output" variability="continuous" initial="approx">\n      <Real start="1" unit="m"/>',
        'causality="output" variability="continuous" initial="exact">\n      <Real start="2" unit="m"/>'))
    report = validate(bad)
    assert any("output 'h' is declared initial=exact with start 2 but is 1.0 at the end of initialisation" in p
               for p in report.problems), report.problems


def test_undeclared_log_category_is_a_problem(third_party, tmp_path):
    # C2Ball logs its missing resource under logStatusError; declare only another category
    bad = _edited(third_party["C2Ball"], tmp_path, lambda x: x.replace('<Category name="logStatusError"/>',
                                                                       '<Category name="logEvents"/>'),
                  "resources/gravity.txt")
    report = validate(bad)
    assert any("cannot read the resource" in p for p in report.problems)
    assert any("categories its model description does not declare: logStatusError (LogCategories: logEvents)" in p
               for p in report.problems)


def test_cli_one_line_per_problem_and_exit_status(third_party, tmp_path):
    bad = _edited(third_party["C3Stair"], tmp_path, lambda x: x.replace('initial="exact" start="0"/>',
                                                                        'initial="exact"/>'))
    r = subprocess.run([sys.executable, "-m", "workbench", "validate", str(bad)], capture_output=True, text=True)
    assert r.returncode == 1
    n = len(validate(bad).problems)
    assert n >= 1 and len(r.stdout.strip().splitlines()) == n
    r = subprocess.run([sys.executable, "-m", "workbench", "validate", str(tmp_path / "none.fmu")],
                       capture_output=True, text=True)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1


def test_missing_file_raises():
    with pytest.raises(FMUError):
        validate("/nonexistent/x.fmu")


@pytest.fixture(scope="module")
def built_fmus(tmp_path_factory):
    """Every FMU ``workbench build`` makes, built fresh into a temporary folder."""
    from workbench.fmu.builder import build_all

    d = tmp_path_factory.mktemp("built")
    build_all(d)
    return d


@pytest.mark.parametrize("name", ["trajectory", "sensor", "controller", "plant"])
def test_every_built_fmu_validates_clean(name, built_fmus):
    # fmpy's checks, a unit on every real input/output/parameter, start values, and one step with the
    # FMU's default parameters (the trajectory FMU stands at the home pose without a trajectory file)
    from workbench.fmu.builder import registry_names

    assert name in registry_names()
    report = validate(built_fmus / f"{name}.fmu")
    assert report.problems == [], report.problems


def test_trajectory_fmu_without_file_stands_at_home(built_fmus):
    from workbench.fmi import open_instance, read_model
    from workbench.robot import load_prototype

    model = read_model(built_fmus / "trajectory.fmu")
    inst = open_instance(model, "traj")
    inst.load()
    inst.instantiate()
    inst.setup_experiment(0.0)
    inst.enter_initialization_mode()
    inst.exit_initialization_mode()
    inst.do_step(0.0, 1e-3)
    by = {v.name: v for v in model.variables}
    home = load_prototype(1).geometry.home
    assert [inst.get(by[f"qd{i}"]) for i in (1, 2, 3)] == [home] * 3  # exact: the file's value, copied
    assert [inst.get(by[f"{p}{i}"]) for p in ("dqd", "ddqd") for i in (1, 2, 3)] == [0.0] * 6
    inst.terminate()
    inst.free()


def test_fmi3_alias_shares_its_variables_value_reference(third_party, tmp_path):
    """An FMI 3 ``<Alias>`` shares the value reference of its variable by definition: a note, not a problem."""
    fmu = _edited(third_party["C3Stair"], tmp_path, lambda x: x.replace(
        '<Float64 name="level" valueReference="4" causality="output" variability="discrete" initial="calculated"/>',
        '<Float64 name="level" valueReference="4" causality="output" variability="discrete" initial="calculated">'
        '<Alias name="level_alias" description="the level again"/></Float64>'))
    report = validate(fmu)
    assert report.problems == [], report.problems
    assert any("'level_alias' is an alias of 'level'" in n for n in report.notes), report.notes
