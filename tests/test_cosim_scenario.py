"""Scenario files: broken files give one line naming file, key and expectation; extends merges."""

from __future__ import annotations

from pathlib import Path
import math

import pytest

from cosim_testfmus import build_test_fmus, run_cli, write
from workbench.cosim.scenario_file import load_scenario
from workbench.errors import ScenarioError


@pytest.fixture(scope="session")
def fmus(tmp_path_factory):
    return build_test_fmus(tmp_path_factory.mktemp("cosim_fmus"))


def base(fmus, extra_top: str = "", extra: str = "", dahl_params: str = "k = -1.0") -> str:
    return f"""
        name = "t"
        stop = 1.0
        step = 0.01
        {extra_top}
        [fmus.dahl]
        fmu = "{fmus['CDahlquist']}"
        parameters = {{ {dahl_params} }}
        [fmus.gain]
        fmu = "{fmus['PyGain']}"
        {extra}
    """


CONN = '''
[[connections]]
from = "{a}"
to = "{b}"
'''

# (id, scenario text builder, key expected in the message, words of the expectation)
CASES = [
    ("missing-stop", lambda f: base(f).replace("stop = 1.0", ""), "stop", "required"),
    ("missing-step", lambda f: base(f).replace("step = 0.01", ""), "step", "required"),
    ("missing-fmus", lambda f: 'stop = 1.0\nstep = 0.1\n', "fmus", "required"),
    ("missing-fmu-key", lambda f: base(f).replace(f'fmu = "{f["PyGain"]}"', 'parameters = {}'), "fmus.gain.fmu",
     "required"),
    ("step-wrong-type", lambda f: base(f).replace("step = 0.01", 'step = "fast"'), "step", "number"),
    # a stop between two steps would end the run early and silently: refused, naming the stops that fit
    ("stop-not-whole-steps", lambda f: base(f).replace("stop = 1.0", "stop = 1.005"), "stop",
     "a whole number of steps of 0.01 s after start (0 s); 1.005 s is 100.5 steps: use stop = 1 or 1.01"),
    ("zero-step", lambda f: base(f).replace("step = 0.01", "step = 0.0"), "step", "> 0"),
    ("negative-step", lambda f: base(f).replace("step = 0.01", "step = -0.01"), "step", "> 0"),
    ("stop-before-start", lambda f: base(f, "start = 2.0"), "stop", "after start"),
    ("bad-algorithm", lambda f: base(f, 'algorithm = "newton"'), "algorithm", "gauss-seidel"),
    ("bad-seed", lambda f: base(f, "seed = -3"), "seed", "integer >= 0"),
    ("bad-record-every", lambda f: base(f, "record_every = 0"), "record_every", ">= 1"),
    ("unknown-top-key", lambda f: base(f, "stpo = 3"), "stpo", "known key"),
    ("unknown-fmu-name", lambda f: base(f).replace(f'"{f["PyGain"]}"', '"no_such_fmu"'), "fmus.gain.fmu",
     "workbench FMU name"),
    ("missing-fmu-file", lambda f: base(f).replace(f'"{f["PyGain"]}"', '"missing/gain.fmu"'), "fmus.gain.fmu",
     "existing .fmu"),
    ("missing-model-file", lambda f: base(f, extra='parameters = { g = "file:models/none.toml" }'),
     "fmus.gain.parameters.g", "existing file"),
    ("parameter-wrong-type", lambda f: base(f, dahl_params='k = "minus one"'), "fmus.dahl.parameters.k", "real"),
    ("parameter-table", lambda f: base(f, dahl_params="k = { a = 1 }"), "fmus.dahl.parameters.k",
     "number, boolean or string"),
    ("unknown-parameter", lambda f: base(f, dahl_params="kk = 1.0"), "fmus.dahl.parameters.kk", "variable"),
    ("unknown-variable", lambda f: base(f) + CONN.format(a="dahl.xx", b="gain.u"), "connections[0].from", "variable"),
    ("unknown-fmu-in-connection", lambda f: base(f) + CONN.format(a="nope.x", b="gain.u"), "connections[0].from",
     "declared FMU"),
    ("output-to-output", lambda f: base(f) + CONN.format(a="dahl.x", b="gain.y"), "connections[0].to",
     "input variable"),
    ("input-as-source", lambda f: base(f) + CONN.format(a="gain.u", b="dahl.u"), "connections[0].from",
     "output variable"),
    ("input-connected-twice", lambda f: base(f) + CONN.format(a="dahl.x", b="gain.u") + CONN.format(a="gain.y", b="gain.u"),
     "connections[1].to", "connected once"),
    ("incompatible-types", lambda f: base(f) + CONN.format(a="dahl.x", b="gain.count"), "connections[0]",
     "compatible types"),
    ("connection-not-table", lambda f: base(f, 'connections = ["dahl.x -> gain.u"]'), "connections[0]", "table"),
    ("record-unknown", lambda f: base(f, 'record = ["dahl.q"]'), "record[0]", "variable"),
    ("bad-toml", lambda f: "stop = = 1", "(file)", "valid TOML"),
]


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_broken_scenario_one_line_naming_file_key_expectation(tmp_path, fmus, case):
    name, text, key, words = case
    path = write(tmp_path / f"{name}.toml", text(fmus))
    # in-process: the exception message
    with pytest.raises(ScenarioError) as info:
        from workbench.cosim.check import check_against_models, read_models
        from workbench.cosim.prepare import resolve_fmu_paths

        sc = load_scenario(path)
        check_against_models(sc, read_models(sc, resolve_fmu_paths(sc, build=False)))
    msg = str(info.value)
    assert "\n" not in msg
    assert msg.startswith(f"{path}: {key}"), msg
    assert words in msg, msg


@pytest.mark.parametrize("case", [c for c in CASES if c[0] in
                                  ("missing-stop", "zero-step", "output-to-output", "incompatible-types",
                                   "missing-model-file", "unknown-fmu-name")], ids=lambda c: c[0])
def test_broken_scenario_cli_exits_nonzero_without_traceback(tmp_path, fmus, case):
    name, text, key, words = case
    path = write(tmp_path / f"{name}.toml", text(fmus))
    p = run_cli("run", str(path), "-o", str(tmp_path / "out"), "--no-plots", fmu_dir=tmp_path / "wbfmus")
    assert p.returncode != 0
    assert "Traceback" not in p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1, p.stderr
    assert f"{path}: {key}" in lines[0] and words in lines[0]
    assert not (tmp_path / "out" / "results.csv").exists()  # validated before anything ran


def test_extends_overrides_and_merges_tables(tmp_path, fmus):
    write(tmp_path / "models" / "m.toml", "x = 1\n")
    write(tmp_path / "base" / "base.toml", f"""
        name = "base"
        stop = 1.0
        step = 0.01
        seed = 1
        record = ["dahl.x"]
        [fmus.dahl]
        fmu = "{fmus['CDahlquist']}"
        parameters = {{ k = -1.0, x0 = 2.0 }}
    """)
    child = write(tmp_path / "child.toml", """
        extends = "base/base.toml"
        name = "child"
        stop = 2.0
        [fmus.dahl.parameters]
        k = -3.0
    """)
    sc = load_scenario(child)
    assert sc.name == "child" and sc.stop == 2.0 and sc.step == 0.01 and sc.seed == 1
    assert sc.fmu("dahl").parameter_dict() == {"k": -3.0, "x0": 2.0}
    assert sc.files == ((tmp_path / "base" / "base.toml").resolve(), child.resolve())
    assert sc.record == ("dahl.x",)
    assert math.isinf(sc.fmu("dahl").order)


def test_file_parameters_resolve_relative_to_the_file_that_names_them(tmp_path, fmus):
    # a real trajectory file: a file: parameter of the trajectory FMU must load as one
    real = Path(__file__).resolve().parents[1] / "scenarios" / "trajectories" / "demo_slow.toml"
    traj = write(tmp_path / "base" / "traj" / "t.toml", real.read_text())
    write(tmp_path / "base" / "base.toml", """
        stop = 1.0
        step = 0.01
        [fmus.traj]
        fmu = "trajectory"
        parameters = { trajectory_file = "file:traj/t.toml" }
    """)
    child = write(tmp_path / "child.toml", 'extends = "base/base.toml"\nseed = 4\n')
    sc = load_scenario(child)
    assert sc.fmu("traj").parameter_dict()["trajectory_file"] == str(traj.resolve())
    assert sc.fmu("traj").builtin


def test_extends_cycle(tmp_path):
    a = write(tmp_path / "a.toml", 'extends = "b.toml"\nstop = 1.0\n')
    write(tmp_path / "b.toml", 'extends = "a.toml"\nstep = 0.1\n')
    with pytest.raises(ScenarioError, match=r"extends: a scenario that does not extend itself"):
        load_scenario(a)
    p = run_cli("run", str(a))
    assert p.returncode != 0 and "Traceback" not in p.stderr and "extends" in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1


def test_extends_missing_file(tmp_path):
    a = write(tmp_path / "a.toml", 'extends = "nope.toml"\nstop = 1.0\n')
    with pytest.raises(ScenarioError, match=r"a.toml: extends: scenario file .*nope.toml not found"):
        load_scenario(a)


@pytest.mark.parametrize("start, stop, step", [(0.0, 1.0, 0.001), (0.0, 2.0, 0.01), (0.1, 0.3, 0.1),
                                               (0.0, 10.0, 1e-3), (0.0, 0.7, 0.1)])
def test_stop_a_whole_number_of_steps_loads(tmp_path, fmus, start, stop, step):
    """Stops that are whole numbers of steps (within float rounding: 0.7 / 0.1 = 6.999...) load as before."""
    text = base(fmus).replace("stop = 1.0", f"start = {start}\nstop = {stop}").replace("step = 0.01", f"step = {step}")
    sc = load_scenario(write(tmp_path / "ok.toml", text))
    assert sc.stop == stop
