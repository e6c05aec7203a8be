"""FMI 3 arrays in the engine: recorded whole and by element, connected whole and by element, equal to fmpy.

The test FMU is ``StateSpace3`` (:mod:`statespace3`, C source compiled at test time): ``x' = A x + B u``,
``y = C x + D u`` with array input ``u``, state ``x`` and output ``y``, matrix parameters and the sizes as
structural parameters. Two builds: ``SS3a`` (2 inputs, 2 states, 3 outputs) and ``SS3b`` (3 inputs, 2 states,
2 outputs), so that ``SS3a.y`` fits ``SS3b.u`` and not ``SS3a.u``.

Every comparison with fmpy's ``simulate_fmu`` is exact (rtol = atol = 0): the FMU does all the arithmetic
(one explicit Euler step per communication step, ``y`` evaluated when read), the two masters only pass its
doubles along, and the communication step is 2**-7 s. That step matters: fmpy steps by the difference of two
grid points, ``(n + 1) h - n h``, and the workbench by ``h``; with a dyadic ``h`` both are ``h`` exactly (the grid
points are exact binary fractions), with ``h = 0.01`` they differ by an ulp of ``t`` and the results by a few
1e-16 (the last test states that tolerance). Elements are addressed 1-based, ``y[1]`` the first, row major
(``A[1,2]``): FMI 3 serializes arrays row major and counts element indices from 1 (``fmi3GetVariableDependencies``,
the structured naming convention it takes from Modelica); fmpy itself records arrays only whole, as a numpy
field of the array's shape, which is what ``RunResult["fmu.y"]`` gives.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cosim_testfmus import build_c_fmu, write
from statespace3 import build_statespace_fmu
from workbench.cli import main as cli_main
from workbench.cosim.execution import simulate_scenario
from workbench.cosim.master import MasterOptions
from workbench.cosim.scenario_file import load_scenario
from workbench.errors import ScenarioError
from workbench.fmi import read_model

G = 0.75  # the gain FMU's gain
H = 2.0 ** -7  # a dyadic step: the same step in both masters (see the module docstring)
STOP = 1.0

A1 = [[-1.0, 0.5], [-0.5, -2.0]]
B1 = [[1.0, 0.0], [0.5, 1.0]]
C1 = [[1.0, 0.0], [0.0, 1.0], [1.0, -1.0]]
D1 = [[0.1, 0.0], [0.0, 0.2], [0.3, 0.3]]
X01, U01 = [1.0, -1.0], [0.5, 0.25]

A2 = [[-0.3, 1.0], [-1.0, -0.3]]
B2 = [[1.0, 0.0, -1.0], [0.0, 2.0, 0.5]]
C2 = [[1.0, 2.0], [-1.0, 0.5]]
D2 = [[0.5, 0.0, 0.25], [0.0, -0.5, 1.0]]
X02, U02 = [0.0, 2.0], [0.1, 0.2, 0.3]


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    d = tmp_path_factory.mktemp("ss3")
    return {"a": build_statespace_fmu(d, "SS3a", A1, B1, C1, D1, X01, U01),
            "b": build_statespace_fmu(d, "SS3b", A2, B2, C2, D2, X02, U02),
            "gain": build_c_fmu("CGain", d)}


def fmpy_run(fmu: Path, output, start_values=None, step_finished=None):
    from fmpy import simulate_fmu

    return simulate_fmu(str(fmu), stop_time=STOP, step_size=H, output_interval=H, output=output,
                        start_values=start_values or {}, step_finished=step_finished)


def run(path: Path, text: str, **options):
    r = simulate_scenario(load_scenario(write(path, text)), MasterOptions(build_missing=False, **options))
    assert r.status == "ok", r.error
    return r


def test_array_variables_are_read_with_their_shapes(fmus):
    m = read_model(fmus["a"])
    shapes = {v.name: (v.shape, v.kind, v.causality) for v in m.variables if v.array}
    assert shapes == {"A": ((2, 2), "real", "parameter"), "B": ((2, 2), "real", "parameter"),
                      "C": ((3, 2), "real", "parameter"), "D": ((3, 2), "real", "parameter"),
                      "x0": ((2,), "real", "parameter"), "u": ((2,), "real", "input"),
                      "y": ((3,), "real", "output"), "x": ((2,), "real", "local")}
    assert m.lookup("C[3,2]") == (m.variable("C"), 5)  # row major, 1-based
    assert m.lookup("y[1]") == (m.variable("y"), 0)
    assert m.lookup("y[0]") is None and m.lookup("y[4]") is None and m.lookup("C[1]") is None


@pytest.mark.parametrize("isolate", [False, True])
def test_recorded_arrays_equal_fmpy(tmp_path, fmus, isolate):
    r = run(tmp_path / "one.toml", f"""
        name = "one"
        stop = {STOP}
        step = {H}
        record = ["ss.y", "ss.x", "ss.y_sum", "ss.y[2]", "ss.C[3,1]"]

        [fmus.ss]
        fmu = "{fmus['a']}"
    """, isolate=isolate)
    assert r.names == ("ss.y[1]", "ss.y[2]", "ss.y[3]", "ss.x[1]", "ss.x[2]", "ss.y_sum", "ss.C[3,1]")
    ref = fmpy_run(fmus["a"], ["y", "x", "y_sum", "C"])
    np.testing.assert_array_equal(r.time, ref["time"])
    assert r["ss.y"].shape == ref["y"].shape == (len(ref), 3)
    np.testing.assert_allclose(r["ss.y"], ref["y"], rtol=0, atol=0)
    np.testing.assert_allclose(r["ss.x"], ref["x"], rtol=0, atol=0)
    np.testing.assert_allclose(r["ss.y_sum"], ref["y_sum"], rtol=0, atol=0)
    np.testing.assert_allclose(r["ss.y[2]"], ref["y"][:, 1], rtol=0, atol=0)
    np.testing.assert_allclose(r["ss.C[3,1]"], ref["C"][:, 2, 0], rtol=0, atol=0)
    # the run is not trivially constant: the state moves
    assert np.ptp(r["ss.x[1]"]) > 0.1


@pytest.mark.parametrize("isolate", [False, True])
def test_whole_array_connection_equals_fmpy(tmp_path, fmus, isolate):
    # a.y (3,) into b.u (3,) under Jacobi: b steps from t with a.y(t), the scheme fmpy can be driven
    # through (its step_finished callback sets b.u after it recorded the point)
    r = run(tmp_path / "chain.toml", f"""
        name = "chain"
        stop = {STOP}
        step = {H}
        algorithm = "jacobi"
        record = ["a.y", "b.y", "b.x"]

        [fmus.a]
        fmu = "{fmus['a']}"

        [fmus.b]
        fmu = "{fmus['b']}"

        [[connections]]
        from = "a.y"
        to = "b.u"
    """, isolate=isolate)
    ya = fmpy_run(fmus["a"], ["y"])["y"]
    np.testing.assert_allclose(r["a.y"], ya, rtol=0, atol=0)
    k = iter(range(1, len(ya)))

    def feed(time, recorder):
        recorder.fmu.setFloat64([9], list(ya[next(k)]))  # b.u (value reference 9) = a.y at this point
        return True

    ref = fmpy_run(fmus["b"], ["y", "x"], start_values={"u": list(ya[0])}, step_finished=feed)
    np.testing.assert_allclose(r["b.y"], ref["y"], rtol=0, atol=0)
    np.testing.assert_allclose(r["b.x"], ref["x"], rtol=0, atol=0)
    # the input went through: b alone, with its start input, ends elsewhere
    alone = fmpy_run(fmus["b"], ["y"])["y"]
    assert np.abs(alone[-1] - r["b.y"][-1]).max() > 1e-2


def test_element_connections_equal_fmpy(tmp_path, fmus):
    # elements into elements, with a gain and an offset, and a scalar into an element; b.u[3] is not
    # connected and keeps its start value
    r = run(tmp_path / "elements.toml", f"""
        name = "elements"
        stop = {STOP}
        step = {H}
        algorithm = "jacobi"
        record = ["b.y", "a.y[3]"]

        [fmus.a]
        fmu = "{fmus['a']}"

        [fmus.b]
        fmu = "{fmus['b']}"

        [[connections]]
        from = "a.y[3]"
        to = "b.u[1]"
        gain = 0.5
        offset = 0.25

        [[connections]]
        from = "a.y_sum"
        to = "b.u[2]"
    """)
    a = fmpy_run(fmus["a"], ["y", "y_sum"])
    k = iter(range(1, len(a)))

    def u_of(j: int) -> list[float]:
        return [0.5 * a["y"][j, 2] + 0.25, a["y_sum"][j], U02[2]]

    def feed(time, recorder):
        recorder.fmu.setFloat64([9], u_of(next(k)))
        return True

    ref = fmpy_run(fmus["b"], ["y"], start_values={"u": u_of(0)}, step_finished=feed)
    np.testing.assert_allclose(r["a.y[3]"], a["y"][:, 2], rtol=0, atol=0)
    np.testing.assert_allclose(r["b.y"], ref["y"], rtol=0, atol=0)


def test_element_into_a_scalar_input_gauss_seidel(tmp_path, fmus):
    # an array element feeds an FMI 2 FMU's scalar input; under Gauss-Seidel the gain (after a in the sweep)
    # sees a.y[2] of the same point: gain.y = g * a.y[2] exactly
    r = run(tmp_path / "scalar.toml", f"""
        name = "scalar"
        stop = {STOP}
        step = {H}
        record = ["a.y", "gain.y"]

        [fmus.a]
        fmu = "{fmus['a']}"

        [fmus.gain]
        fmu = "{fmus['gain']}"
        parameters = {{ g = {G} }}

        [[connections]]
        from = "a.y[2]"
        to = "gain.u"
    """)
    np.testing.assert_allclose(r["a.y"], fmpy_run(fmus["a"], ["y"])["y"], rtol=0, atol=0)
    np.testing.assert_allclose(r["gain.y"], G * r["a.y[2]"], rtol=0, atol=0)


def test_non_dyadic_step_within_an_ulp_of_fmpy(tmp_path, fmus):
    # h = 0.01: fmpy steps by (n + 1) h - n h, within an ulp of t of h; over 100 steps of |dx| < 5 the
    # results stay within a few 1e-16 (1e-14 leaves room, a wrong input or a lag is 1e-3 or more)
    from fmpy import simulate_fmu

    r = run(tmp_path / "h.toml", f"""
        name = "h"
        stop = 1.0
        step = 0.01
        record = ["ss.y"]

        [fmus.ss]
        fmu = "{fmus['a']}"
    """)
    ref = simulate_fmu(str(fmus["a"]), stop_time=1.0, step_size=0.01, output_interval=0.01, output=["y"])
    np.testing.assert_allclose(r["ss.y"], ref["y"], rtol=0, atol=1e-14)


CASES = {
    "shape mismatch": ('[[connections]]\nfrom = "a.y"\nto = "a2.u"', "connections[0]",
                       "a.y is an array of shape (3,) and a2.u is an array of shape (2,)"),
    "array into scalar": ('[[connections]]\nfrom = "a.y"\nto = "gain.u"', "connections[0]",
                          "a.y is an array of shape (3,) and gain.u is a scalar"),
    "element out of range": ('record = ["a.y[4]"]', "record[0]", "an element of array a.y of shape (3,)"),
    "element zero": ('record = ["a.y[0]"]', "record[0]", "each from 1 to its size"),
    "wrong rank": ('record = ["a.C[2]"]', "record[0]", "an element of array a.C of shape (3, 2) (2 indices"),
    "structural parameter": ("[fmus.a.parameters]\nn = 3", "fmus.a.parameters.n", "structural parameter"),
    "array parameter": ("[fmus.a.parameters]\nA = 1.0", "fmus.a.parameters.A", "is an FMI 3 array"),
    "element connected twice": ('[[connections]]\nfrom = "a.y[1]"\nto = "b.u[2]"\n[[connections]]\nfrom = "a.y"\nto = "b.u"',
                                "connections[1].to", "b.u[2] is already connected by connections[0]"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_array_mistakes_are_refused_at_load(tmp_path, fmus, case):
    extra, key, expected = CASES[case]
    top = extra if extra.startswith("record") else 'record = ["a.y"]'
    tail = "" if extra.startswith("record") else extra
    path = write(tmp_path / "bad.toml", "")
    path.write_text(f"""name = "bad"
stop = 0.125
step = {H}
{top}

[fmus.a]
fmu = "{fmus['a']}"

[fmus.a2]
fmu = "{fmus['a']}"

[fmus.b]
fmu = "{fmus['b']}"

[fmus.gain]
fmu = "{fmus['gain']}"

{tail}
""")
    with pytest.raises(ScenarioError) as err:
        simulate_scenario(load_scenario(path), MasterOptions(build_missing=False))
    msg = str(err.value)
    assert "\n" not in msg and msg.startswith(f"{path}: {key}:"), msg
    assert expected in msg, msg


def test_cli_refuses_a_shape_mismatch_in_one_line(tmp_path, fmus, capsys):
    path = write(tmp_path / "bad.toml", f"""
        name = "bad"
        stop = 0.125
        step = {H}

        [fmus.a]
        fmu = "{fmus['a']}"

        [fmus.b]
        fmu = "{fmus['a']}"

        [[connections]]
        from = "a.y"
        to = "b.u"
    """)
    assert cli_main(["run", str(path), "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "connections[0]" in err[0] and "(3,)" in err[0] and "(2,)" in err[0], err
