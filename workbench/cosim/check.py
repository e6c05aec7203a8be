"""Whether a scenario fits its FMUs: checked against their model descriptions before anything is instantiated.

:func:`read_models` reads every FMU's model description,
:func:`check_against_models` checks the scenario against them (unknown
variables, output-to-output links, inputs connected twice, incompatible
types, an algebraic loop under Gauss-Seidel: :func:`algebraic_loop`) and
:func:`expand_record` lists what is recorded. Every problem is a
:class:`~workbench.errors.ScenarioError` with one line
``"<file>: <key>: <what was expected>"``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping

from workbench.cosim.scenario_types import Scenario
from workbench.errors import FMUError, ScenarioError
from workbench.fmi.model_description import ModelInfo, element_names, read_model, split_element
from workbench.inputs import a_value

__all__ = ["read_models", "check_against_models", "expand_record", "algebraic_loop"]


def read_models(scenario: Scenario, paths: Mapping[str, Path]) -> dict[str, ModelInfo]:
    """Read every model description; a bad FMU file is a scenario error naming the key."""
    models = {}
    for spec in scenario.fmus:
        try:
            models[spec.name] = read_model(paths[spec.name])
        except FMUError as exc:
            raise ScenarioError(f"{scenario.path}: fmus.{spec.name}.fmu: a valid co-simulation FMU ({exc})") from None
    return models


def _a(word: str) -> str:
    """``word`` with its English indefinite article ("an integer", "a real", "an output")."""
    return ("an " if word[:1].lower() in "aeiou" else "a ") + word


def _int_type(v) -> str:
    """The integer type of a variable as FMI 3 names it (an FMI 2 Integer is an Int32)."""
    return "Int32" if v.type == "Integer" else v.type


#: Largest finite Float32 magnitude (what a Float32 variable can hold).
FLOAT32_MAX = 3.4028234663852886e38
#: The range of each FMI integer type (FMI 2's Integer is an Int32).
INT_RANGES = {f"{s}Int{b}": ((0, 2 ** b - 1) if s else (-(2 ** (b - 1)), 2 ** (b - 1) - 1))
              for s in ("", "U") for b in (8, 16, 32, 64)}


def _range_problem(v, value) -> str | None:
    """Why ``value`` does not fit the type of variable ``v`` (a Float32 or an integer), else None."""
    if v.kind == "real" and v.type == "Float32" and abs(float(value)) > FLOAT32_MAX and abs(float(value)) != float("inf"):
        return f"a value within the Float32 range (magnitude at most {FLOAT32_MAX:.8g})"
    if v.kind == "integer" and _int_type(v) in INT_RANGES:
        lo, hi = INT_RANGES[_int_type(v)]
        if not lo <= value <= hi:
            return f"a value within the {_int_type(v)} range [{lo}, {hi}]"
    return None


def _shape(v) -> str:
    """An array's shape as written in messages: ``(3,)``, ``(2, 3)``."""
    return str(tuple(v.shape))


def _shape_of(shape: tuple[int, ...]) -> str:
    """``a scalar`` or ``an array of shape (2, 3)``."""
    return f"an array of shape {tuple(shape)}" if shape else "a scalar"


def recordable(v) -> bool:
    """A variable the master can record whole: a real, integer or boolean scalar, or a Float64 array."""
    return v.kind in ("real", "integer", "boolean") and (not v.array or v.type == "Float64")


def _compatible(src_kind: str, dst_kind: str) -> bool:
    return src_kind == dst_kind and src_kind in ("real", "integer", "boolean") or (
        src_kind in ("integer", "boolean") and dst_kind == "real")


def check_against_models(scenario: Scenario, models: Mapping[str, ModelInfo]) -> None:
    """Check a scenario against its FMUs' model descriptions.

    Parameters
    ----------
    scenario : Scenario
    models : mapping of str to :class:`~workbench.fmi.model_description.ModelInfo`
        One entry per FMU of the scenario.

    Raises
    ------
    ScenarioError
        For an unknown variable, a parameter of the wrong type or that cannot
        be set, a connection whose source is not an output or whose target is
        not an input, an input connected twice, or incompatible types.
    """
    f = scenario.path

    def ref(ref_fmu: str, ref_var: str, key: str):
        """(variable, element offset or None) of ``ref_var``: a variable, or an element ``a[i]`` of an array."""
        found = models[ref_fmu].lookup(ref_var)
        if found is None:
            split = split_element(ref_var)
            base = models[ref_fmu].variable(split[0]) if split is not None else None
            if base is not None and base.array:
                raise ScenarioError(f"{f}: {key}: an element of array {ref_fmu}.{base.name} of shape {_shape(base)} "
                                    f"({len(base.shape)} indices, each from 1 to its size), got {ref_fmu}.{ref_var}")
            names = [x.name for x in models[ref_fmu].variables]
            known = ", ".join(names[:12]) + (", ..." if len(names) > 12 else "")
            raise ScenarioError(f"{f}: {key}: a variable of FMU '{ref_fmu}' ({known}), "
                                f"got {ref_fmu}.{ref_var!s}")
        return found

    def var(ref_fmu: str, ref_var: str, key: str):
        return ref(ref_fmu, ref_var, key)[0]

    def array_type(v, name: str, key: str) -> None:
        if v.array and v.type != "Float64":
            raise ScenarioError(f"{f}: {key}: a Float64 array or a scalar, {name} is an array of {v.type} "
                                "(arrays of other types are not supported)")

    for spec in scenario.fmus:
        for pname, value in spec.parameters:
            key = f"fmus.{spec.name}.parameters.{pname}"
            v, element = ref(spec.name, pname, key)
            if element is not None:
                raise ScenarioError(f"{f}: {key}: a scalar parameter, '{pname}' is an element of an FMI 3 array "
                                    "(array parameters are set by their start values)")
            if v.causality == "structuralParameter":
                raise ScenarioError(f"{f}: {key}: a parameter the workbench can set, '{pname}' is a structural "
                                    "parameter (FMI 3 Configuration Mode is not supported)")
            if v.array:
                raise ScenarioError(f"{f}: {key}: a scalar parameter, '{pname}' is an FMI 3 array "
                                    "(array parameters are set by their start values)")
            if not v.settable:
                raise ScenarioError(f"{f}: {key}: a parameter or input of '{spec.name}', "
                                    f"got {_a(v.causality)} {v.variability} variable")
            ok = {
                "real": isinstance(value, (int, float)) and not isinstance(value, bool),
                "integer": isinstance(value, int) and not isinstance(value, bool),
                "boolean": isinstance(value, bool),
                "string": isinstance(value, str),
            }.get(v.kind, False)
            if not ok:
                raise ScenarioError(f"{f}: {key}: {_a(v.kind)} value for {v.type} variable '{pname}', "
                                    f"got {a_value(value)} {value!r}")
            if (problem := _range_problem(v, value)) is not None:
                raise ScenarioError(f"{f}: {key}: {problem} for {v.type} variable '{pname}', got {value!r}")

    targets: dict[str, str] = {}
    for c in scenario.connections:
        s, s_el = ref(c.src_fmu, c.src_var, f"{c.key}.from")
        d, d_el = ref(c.dst_fmu, c.dst_var, f"{c.key}.to")
        array_type(s, c.src, f"{c.key}.from")
        array_type(d, c.dst, f"{c.key}.to")
        if s.causality != "output":
            raise ScenarioError(f"{f}: {c.key}.from: an output variable, {c.src} is {_a(s.causality)}")
        if d.causality != "input":
            raise ScenarioError(f"{f}: {c.key}.to: an input variable, {c.dst} is {_a(d.causality)}")
        s_shape = s.shape if s_el is None else ()
        d_shape = d.shape if d_el is None else ()
        if s_shape != d_shape:
            raise ScenarioError(f"{f}: {c.key}: the same shape at both ends (a whole array connects to an array of "
                                f"its shape, an element to a scalar or an element), {c.src} is {_shape_of(s_shape)} "
                                f"and {c.dst} is {_shape_of(d_shape)}")
        # an array input is connected element by element: each element once
        ends = [f"{c.dst_fmu}.{n}" for n in element_names(d)] if d.array and d_el is None else [
            f"{c.dst_fmu}.{element_names(d)[d_el]}" if d_el is not None else c.dst]
        for e in ends:
            if e in targets:
                raise ScenarioError(f"{f}: {c.key}.to: an input connected once, {e} is already "
                                    f"connected by {targets[e]}")
            targets[e] = c.key
        if s.kind == "string" or d.kind == "string":
            raise ScenarioError(f"{f}: {c.key}: a real, integer or boolean variable at both ends, {c.src} is "
                                f"{s.type} and {c.dst} is {d.type} (string connections are not supported)")
        if not _compatible(s.kind, d.kind):
            raise ScenarioError(f"{f}: {c.key}: compatible types, {c.src} is {s.type} and {c.dst} is {d.type}")
        if s.kind == d.kind == "integer" and _int_type(s) != _int_type(d) and c.convert is None:
            raise ScenarioError(f"{f}: {c.key}: integers of one type at both ends, {c.src} is {_int_type(s)} and "
                                f"{c.dst} is {_int_type(d)}; add convert = \"checked\" to convert them, "
                                "failing the run on a value outside the target's range")
        if (c.gain != 1.0 or c.offset != 0.0) and d.kind != "real":
            raise ScenarioError(f"{f}: {c.key}.gain: gain 1 and offset 0 for a non-real input {c.dst}")

    for i, rec in enumerate(scenario.record):
        fmu, _, name = rec.partition(".")
        if name != "*":
            v = var(fmu, name, f"record[{i}]")
            array_type(v, rec, f"record[{i}]")
            if v.kind not in ("real", "integer", "boolean"):
                raise ScenarioError(f"{f}: record[{i}]: a real, integer or boolean variable, {rec} is {v.type}")
        else:
            outs = models[fmu].outputs()
            if outs and not any(recordable(v) for v in outs):
                raise ScenarioError(f"{f}: record[{i}]: an FMU with scalar real, integer or boolean outputs, "
                                    f"the outputs of '{fmu}' are {', '.join(sorted({v.type + (' arrays' if v.array else '') for v in outs}))}")
    if scenario.algorithm == "gauss-seidel":
        loop = algebraic_loop(scenario, models)
        if loop is not None:
            raise ScenarioError(f"{f}: connections: no algebraic loop under Gauss-Seidel, {' -> '.join(loop)} "
                                "passes only direct feedthroughs (their model descriptions' ModelStructure "
                                "dependencies); this master does not iterate on it: break the loop, or run it with "
                                "algorithm = \"jacobi\" (each connection delayed by one step)")
    if scenario.metrics is not None:
        for key, refs in (("reference", scenario.metrics.reference), ("actual", scenario.metrics.actual)):
            for i, m_ref in enumerate(refs):
                fmu, _, name = m_ref.partition(".")
                v, el = ref(fmu, name, f"metrics.{key}[{i}]")
                if v.kind != "real" or (v.array and (el is None or v.type != "Float64")):
                    what = f"an array of {v.type}" if v.array and el is None else v.type
                    raise ScenarioError(f"{f}: metrics.{key}[{i}]: a scalar real variable or an element of a Float64 "
                                        f"array, {m_ref} is {what}")


def algebraic_loop(scenario: Scenario, models: Mapping[str, ModelInfo]) -> list[str] | None:
    """A loop of connections through direct feedthroughs the model descriptions declare, or None.

    The loop is the list of ``fmu.variable`` names it passes, back to the first. Such a loop has no order a Gauss-Seidel sweep can take: each
    FMU's output needs the other's in the same step (OMSimulator detects it
    the same way, from ``ModelStructure``, and solves it iteratively; this
    master does not iterate). Outputs whose dependencies are not declared
    are not assumed to feed through.
    """
    graph: dict[str, list[str]] = {}
    for spec in scenario.fmus:
        for out, ins in models[spec.name].feedthrough().items():
            for i in ins:
                graph.setdefault(f"{spec.name}.{i}", []).append(f"{spec.name}.{out}")
    def node(fmu: str, var: str) -> str:  # an array element is a node of its array (dependencies are per variable)
        found = models[fmu].lookup(var)
        return f"{fmu}.{found[0].name}" if found is not None else f"{fmu}.{var}"

    for c in scenario.connections:
        graph.setdefault(node(c.src_fmu, c.src_var), []).append(node(c.dst_fmu, c.dst_var))
    state: dict[str, int] = {}  # 1 on the path, 2 done
    for root in list(graph):
        if state.get(root):
            continue
        path, stack = [root], [iter(graph.get(root, ()))]
        state[root] = 1
        while stack:
            nxt = next(stack[-1], None)
            if nxt is None:
                state[path.pop()] = 2
                stack.pop()
                continue
            if state.get(nxt) == 1:
                return path[path.index(nxt):] + [nxt]
            if not state.get(nxt):
                state[nxt] = 1
                path.append(nxt)
                stack.append(iter(graph.get(nxt, ())))
    return None


def expand_record(scenario: Scenario, models: Mapping[str, ModelInfo]) -> list[str]:
    """Return the recorded ``"fmu.var"`` names: ``fmu.*`` expanded to that FMU's outputs, arrays to their elements.

    A whole array ``fmu.y`` of shape (3,) is recorded as ``fmu.y[1]``, ``fmu.y[2]``, ``fmu.y[3]`` (1-based,
    row major: ``fmu.A[1,1]``, ``fmu.A[1,2]``, ... for a matrix), as an element is named in a scenario.
    Metric variables are appended when not recorded already, so that the RMS
    error can be computed from the results. Order: as written, duplicates dropped.
    """
    out: list[str] = []

    def add(fmu: str, v) -> None:
        if v.array:
            out.extend(f"{fmu}.{n}" for n in element_names(v))
        else:
            out.append(f"{fmu}.{v.name}")

    for rec in scenario.record:
        fmu, _, name = rec.partition(".")
        if name == "*":
            for v in models[fmu].outputs():
                if recordable(v):
                    add(fmu, v)
        else:
            whole = models[fmu].variable(name)
            if whole is not None and whole.array:
                add(fmu, whole)
            else:
                out.append(rec)
    if scenario.metrics is not None:
        out.extend(scenario.metrics.reference)
        out.extend(scenario.metrics.actual)
    return list(dict.fromkeys(out))  # in order, each once
