"""The one ``extends`` rule (workbench.extends), as scenarios and matrices both see it."""

import shutil
from pathlib import Path

import pytest

from workbench.errors import ScenarioError
from workbench.extends import MAX_EXTENDS, load_extended, merge_tables


def _fail(path, key, expected):
    return ScenarioError(f"{path}: {key or '(file)'}: {expected}")


@pytest.mark.parametrize("base, over, merged", [
    # tables merge key by key, recursively
    ({"a": {"x": 1, "y": 2}}, {"a": {"y": 3}}, {"a": {"x": 1, "y": 3}}),
    ({"a": {"b": {"x": 1}}}, {"a": {"b": {"y": 2}}}, {"a": {"b": {"x": 1, "y": 2}}}),
    # new keys are added
    ({"a": 1}, {"b": 2}, {"a": 1, "b": 2}),
    # lists are replaced whole, arrays of tables too
    ({"record": ["p.q1", "p.q2"]}, {"record": ["p.q3"]}, {"record": ["p.q3"]}),
    ({"connections": [{"from": "a.x", "to": "b.u"}]}, {"connections": []}, {"connections": []}),
    # a table meeting a non-table, either way round, replaces it
    ({"a": 1}, {"a": {"x": 1}}, {"a": {"x": 1}}),
    ({"a": {"x": 1}}, {"a": 1}, {"a": 1}),
    # scalars replace
    ({"stop": 1.0, "seed": 0}, {"stop": 2.0}, {"stop": 2.0, "seed": 0}),
])
def test_merge_rule(base, over, merged):
    before = repr(base), repr(over)
    assert merge_tables(base, over) == merged
    assert (repr(base), repr(over)) == before  # the arguments are not changed


def _write(folder: Path, name: str, text: str) -> Path:
    path = folder / name
    path.write_text(text)
    return path


def test_chain_order_and_origin(tmp_path):
    a = _write(tmp_path, "a.toml", 'stop = 1.0\n[fmus.p]\nfmu = "plant"\n[fmus.p.parameters]\nk = 1\nj = 2\n')
    b = _write(tmp_path, "b.toml", 'extends = "a.toml"\nstop = 2.0\n[fmus.p.parameters]\nk = 3\n')
    c = _write(tmp_path, "c.toml", 'extends = "b.toml"\n[fmus.p]\nparameters = 5\n')
    ext = load_extended(c, what="scenario file", fail=_fail)
    assert ext.files == (a.resolve(), b.resolve(), c)
    assert ext.data == {"stop": 2.0, "fmus": {"p": {"fmu": "plant", "parameters": 5}}}
    assert ext.origin["stop"] == b
    assert ext.origin["fmus"] == c  # a table is attributed to the last file that merged into it
    assert ext.origin["fmus.p.parameters"] == c
    # keys below a replaced value no longer name the file they came from
    assert "fmus.p.parameters.k" not in ext.origin and "fmus.p.parameters.j" not in ext.origin


def test_prepare_sees_each_file_with_its_depth(tmp_path):
    _write(tmp_path, "a.toml", "x = 1\n")
    b = _write(tmp_path, "b.toml", 'extends = "a.toml"\ny = 2\n')
    seen = []
    load_extended(b, what="scenario file", fail=_fail, prepare=lambda p, d, depth: seen.append((p.name, depth)))
    assert seen == [("b.toml", 0), ("a.toml", 1)]


@pytest.mark.parametrize("files, message", [
    ({"a.toml": 'extends = "a.toml"\n'}, r"a\.toml: extends: a scenario that does not extend itself \(cycle"),
    ({"a.toml": 'extends = "b.toml"\n', "b.toml": 'extends = "a.toml"\n'},
     r"b\.toml: extends: a scenario that does not extend itself \(cycle a\.toml -> b\.toml -> a\.toml\)"),
    ({"a.toml": "extends = 3\n"}, r"a\.toml: extends: a path \(string\) to another scenario file"),
    ({"a.toml": 'extends = ""\n'}, r"a\.toml: extends: a path \(string\) to another scenario file"),
    ({"a.toml": 'extends = "missing.toml"\n'}, r"a\.toml: extends: scenario file .*missing\.toml not found"),
])
def test_refused_chains(tmp_path, files, message):
    for name, text in files.items():
        _write(tmp_path, name, text)
    with pytest.raises(ScenarioError, match=message):
        load_extended(tmp_path / "a.toml", what="scenario file", fail=_fail)


@pytest.mark.parametrize("length, ok", [(MAX_EXTENDS, True), (MAX_EXTENDS + 1, False)])
def test_chain_length_limit(tmp_path, length, ok):
    _write(tmp_path, "f0.toml", "x = 0\n")
    for k in range(1, length):
        _write(tmp_path, f"f{k}.toml", f'extends = "f{k - 1}.toml"\nx = {k}\n')
    top = tmp_path / f"f{length - 1}.toml"
    if ok:
        assert load_extended(top, what="scenario file", fail=_fail).data == {"x": length - 1}
    else:
        with pytest.raises(ScenarioError, match=f"extends: a chain of at most {MAX_EXTENDS} files"):
            load_extended(top, what="scenario file", fail=_fail)


TRAJECTORY = Path(__file__).resolve().parents[1] / "scenarios" / "trajectories" / "demo_slow.toml"

SCENARIO_BASE = """
stop = 0.01
step = 0.001
[fmus.traj]
fmu = "trajectory"
[fmus.traj.parameters]
trajectory_file = "file:traj.toml"
"""


@pytest.mark.parametrize("override, stop", [("", 0.01), ("stop = 0.02\n", 0.02)])
def test_scenario_and_matrix_read_the_same_merge(tmp_path, override, stop):
    """A matrix may address a key its base scenario has only through ``extends``, and the run sees the merged value."""
    from workbench.batch.matrix import load_matrix
    from workbench.cosim.scenario_file import load_scenario

    _write(tmp_path, "base.toml", SCENARIO_BASE)
    shutil.copy(TRAJECTORY, tmp_path / "traj.toml")
    child = _write(tmp_path, "child.toml", 'extends = "base.toml"\n' + override)
    matrix = _write(tmp_path, "m.toml", 'scenario = "child.toml"\n[axes.seed]\nkey = "seed"\nvalues = [0]\n'
                                        '[axes.file]\nkey = "fmus.traj.parameters.trajectory_file"\n'
                                        'values = { t = "file:traj.toml" }\n')
    assert load_scenario(child, builtin_names=["trajectory"]).stop == stop
    m = load_matrix(matrix)
    assert [a.name for a in m.axes] == ["seed", "file"]
    with pytest.raises(ScenarioError, match="a key the base scenario child.toml has, it has no 'fmus.traj.nothing'"):
        load_matrix(_write(tmp_path, "bad.toml", 'scenario = "child.toml"\n[axes.x]\nkey = "fmus.traj.nothing"\n'
                                                 'values = [1]\n'))
