"""Exact integers, checked conversions, FMI 3 arrays and structural parameters, strings.

``Ints3`` (:mod:`cosim_faultfmus`) has Int64 and UInt64 outputs that count up by
``inc`` per step, an Int8 and an Int64 input echoed to outputs, a Float32 input and
a Float64 array output.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from cosim_faultfmus import build_fault_fmus
from cosim_testfmus import build_c_fmu, write
from workbench.fmi import ModelInfo, VariableInfo
from workbench.cosim.master import MasterOptions
from workbench.cosim.execution import simulate_scenario
from workbench.cosim.result_files import write_results
from workbench.cosim.check import check_against_models
from workbench.cosim.scenario_file import load_scenario
from workbench.errors import ScenarioError

BIG = 2**53 + 1  # the first integer float64 cannot hold
INC = 2**61 + 1


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    d = tmp_path_factory.mktemp("int_fmus")
    return {**build_fault_fmus(d), "CDahlquist": build_c_fmu("CDahlquist", d)}


def ints_scenario(path: Path, fmus, extra: str = "", params: str = "", record=None) -> Path:
    record = record or ["ints.i64", "ints.u64", "ints.i64_echo"]
    rec = ", ".join(f'"{r}"' for r in record)
    return write(path, f"""
        stop = 0.2
        step = 0.1
        record = [{rec}]
        [fmus.ints]
        fmu = "{fmus['Ints3']}"
        parameters = {{ i64_start = {BIG}, u64_start = {2**63 - 1}, inc = {INC}{params} }}
        {extra}
    """)


def test_int64_and_uint64_pass_exactly_into_results(fmus, tmp_path):
    sc = load_scenario(ints_scenario(tmp_path / "i.toml", fmus, extra="""
        [[connections]]
        from = "ints.i64"
        to = "ints.i64_in"
    """))
    r = simulate_scenario(sc, MasterOptions(build_missing=False))
    assert r.status == "ok", r.error
    i64 = [BIG + k * INC for k in range(3)]
    u64 = [2**63 - 1 + k * INC for k in range(3)]
    assert list(r.exact["ints.i64"]) == i64 and list(r.exact["ints.u64"]) == u64
    assert u64[-1] > 2**63  # beyond Int64: an unsigned value
    # the connection carried the exact Int64: the echo of step k is the output after step k - 1
    assert list(r.exact["ints.i64_echo"])[1:] == i64[:-1]
    write_results(r, tmp_path / "out")
    lines = (tmp_path / "out" / "results.csv").read_text().splitlines()
    assert lines[0] == "time,ints.i64,ints.u64,ints.i64_echo"
    for k, line in enumerate(lines[1:]):
        cells = line.split(",")
        assert int(cells[1]) == i64[k] and int(cells[2]) == u64[k]
    # the isolated path (a child process) gives the same exact integers
    r2 = simulate_scenario(sc, MasterOptions(build_missing=False, isolate=True))
    assert r2.status == "ok" and {k: list(v) for k, v in r2.exact.items()} == {k: list(v) for k, v in r.exact.items()}


def test_integer_connection_of_other_width_refused_at_load(fmus, tmp_path):
    sc = load_scenario(ints_scenario(tmp_path / "n.toml", fmus, extra="""
        [[connections]]
        from = "ints.i64"
        to = "ints.i8"
    """))
    from workbench.cosim.check import read_models
    from workbench.cosim.prepare import resolve_fmu_paths

    with pytest.raises(ScenarioError, match=r"connections\[0\]: integers of one type at both ends, ints.i64 is "
                                            r"Int64 and ints.i8 is Int8; add convert = \"checked\""):
        check_against_models(sc, read_models(sc, resolve_fmu_paths(sc, build=False)))


@pytest.mark.parametrize("start, ok", [(100, True), (-30000, False)])
def test_checked_integer_conversion_fails_out_of_range(start, ok, fmus, tmp_path):
    f = ints_scenario(tmp_path / "c.toml", fmus, record=["ints.i8_out"], extra="""
        [[connections]]
        from = "ints.i64"
        to = "ints.i8"
        convert = "checked"
    """)
    f.write_text(f.read_text().replace(f"i64_start = {BIG}", f"i64_start = {start}").replace(f"inc = {INC}", "inc = 1"))
    r = simulate_scenario(load_scenario(f), MasterOptions(build_missing=False))
    if ok:
        assert r.status == "ok", r.error
        # set before each step from the latest output: i8_out follows i64 one step behind
        assert list(r.exact["ints.i8_out"]) == [100, 100, 101]
    else:
        # -30000 into Int8 is not wrapped to -48: the run fails in one line
        assert r.status == "failed" and "\n" not in r.error
        assert "ints.i64 = -30000 is outside the range of Int8 input ints.i8 (-128 .. 127)" in r.error


def test_float64_into_float32_overflow_fails(fmus, tmp_path):
    sc = load_scenario(write(tmp_path / "f.toml", f"""
        stop = 0.2
        step = 0.1
        record = ["ints.f32_out"]
        [fmus.dahl]
        fmu = "{fmus['CDahlquist']}"
        parameters = {{ k = 0.0, x0 = 1e300 }}
        [fmus.ints]
        fmu = "{fmus['Ints3']}"
        [[connections]]
        from = "dahl.x"
        to = "ints.f32"
    """))
    r = simulate_scenario(sc, MasterOptions(build_missing=False))
    assert r.status == "failed"
    assert "value 1e+300 for Float32 input 'f32' is outside the Float32 range" in r.error and "'ints'" in r.error


def test_fmi3_array_recorded_and_a_shape_mismatch_refused_at_load(fmus, tmp_path):
    # a Float64 array is recorded whole (its elements, 1-based); into a scalar input it is refused
    r = simulate_scenario(load_scenario(ints_scenario(tmp_path / "r.toml", fmus, record=["ints.arr"])),
                          MasterOptions(build_missing=False))
    assert r.status == "ok" and r.names == ("ints.arr[1]", "ints.arr[2]", "ints.arr[3]")
    assert r["ints.arr"].tolist() == [[1.0, 2.0, 3.0]] * 3
    sc = load_scenario(ints_scenario(tmp_path / "a.toml", fmus, record=["ints.i64"],
                                     extra='[[connections]]\nfrom = "ints.arr"\nto = "ints.f32"\n'))
    from workbench.cosim.check import read_models
    from workbench.cosim.prepare import resolve_fmu_paths

    models = read_models(sc, resolve_fmu_paths(sc, build=False))
    with pytest.raises(ScenarioError, match=r"connections\[0\]: the same shape at both ends .*ints.arr is an array "
                                            r"of shape \(3,\) and ints.f32 is a scalar"):
        check_against_models(sc, models)


def test_star_record_takes_arrays_whole_and_the_scalars(fmus, tmp_path):
    r = simulate_scenario(load_scenario(ints_scenario(tmp_path / "s.toml", fmus, record=["ints.*"])),
                          MasterOptions(build_missing=False))
    assert r.status == "ok" and "ints.arr[3]" in r.names and "ints.i64" in r.names and len(r.time) == 3


def _model(*variables: VariableInfo) -> ModelInfo:
    return ModelInfo(path=Path("/x/M.fmu"), fmi_version="3.0", model_name="M", guid="g", model_identifier="M",
                     variables=variables)


def test_string_connections_and_structural_parameters_refused_in_one_line(tmp_path):
    a = _model(VariableInfo("s", 1, "output", "discrete", "String", "string"),
               VariableInfo("n", 2, "structuralParameter", "fixed", "UInt64", "integer"))
    b = _model(VariableInfo("s", 1, "input", "discrete", "String", "string"))
    (tmp_path / "a.fmu").write_bytes(b"")
    (tmp_path / "b.fmu").write_bytes(b"")
    sc = load_scenario(write(tmp_path / "s.toml", """
        stop = 1.0
        step = 0.1
        [fmus.a]
        fmu = "a.fmu"
        [fmus.b]
        fmu = "b.fmu"
        [[connections]]
        from = "a.s"
        to = "b.s"
    """), builtin_names=())
    with pytest.raises(ScenarioError, match=r"connections\[0\]: a real, integer or boolean variable at both ends, "
                                            r"a.s is String and b.s is String \(string connections are not supported\)"):
        check_against_models(sc, {"a": a, "b": b})
    sc2 = load_scenario(write(tmp_path / "p.toml", """
        stop = 1.0
        step = 0.1
        [fmus.a]
        fmu = "a.fmu"
        parameters = { n = 3 }
    """), builtin_names=())
    with pytest.raises(ScenarioError, match=r"fmus.a.parameters.n: a parameter the workbench can set, 'n' is a "
                                            r"structural parameter"):
        check_against_models(sc2, {"a": a})


@pytest.mark.parametrize("params, problem", [
    (", f32 = 1e39", r"parameters.f32: a value within the Float32 range \(magnitude at most 3.4028235e\+38\) "
                     r"for Float32 variable 'f32', got 1e\+39"),
    (", f32 = -3.5e38", "within the Float32 range"),
    (", i8 = 128", r"parameters.i8: a value within the Int8 range \[-128, 127\] for Int8 variable 'i8', got 128"),
    (", i8 = -129", "within the Int8 range"),
    (", f32 = 3.4e38, i8 = -128", None),  # at the edges: accepted
])
def test_parameters_range_checked_like_connections(params, problem, fmus, tmp_path):
    """A parameter outside its variable's type range is refused at load, as a connection's value is in the run."""
    from workbench.cosim.check import read_models
    from workbench.cosim.prepare import resolve_fmu_paths

    sc = load_scenario(ints_scenario(tmp_path / "p.toml", fmus, params=params))
    models = read_models(sc, resolve_fmu_paths(sc, build=False))
    if problem is None:
        check_against_models(sc, models)
    else:
        with pytest.raises(ScenarioError, match=problem):
            check_against_models(sc, models)
