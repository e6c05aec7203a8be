"""Model descriptions as typed objects: :func:`read_model` gives a :class:`ModelInfo` of :class:`VariableInfo`.

What the workbench needs to know of an FMU (FMI 2.0 or 3.0, co-simulation)
before it loads it: its variables with their causality, variability, kind
(:data:`KINDS`) and unit. :func:`read_model` refuses, in one line, what a run
depends on and fmpy's validation flags (:func:`description_problems`): two
variables of one name, a value reference outside 0 .. 2^32 - 1, a start value
that is not of the variable's type; it reads the file once, in linear time
(:mod:`workbench.fmi.description_reader`). The FMI type names map onto the workbench's kinds
here, once; :func:`integer_range` gives the value range of an integer type. An FMI 3
array variable has a ``shape``; its elements are named ``y[2]``, ``A[1,2]`` (1-based,
row major: :func:`element_names`, :meth:`ModelInfo.lookup`).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

from workbench.errors import FMUError
from workbench.fmi.log import one_line

__all__ = ["KINDS", "VariableInfo", "ModelInfo", "read_model", "model_from_description", "description_problems",
           "integer_range", "access_type", "MAX_VALUE_REFERENCE", "element_names", "split_element"]

#: Largest value reference (``fmi2ValueReference`` and ``fmi3ValueReference`` are unsigned 32-bit integers).
MAX_VALUE_REFERENCE = 2**32 - 1

#: Value kinds the workbench distinguishes (FMI 2 and FMI 3 types map onto these).
KINDS = ("real", "integer", "boolean", "string", "other")

_KIND_OF_TYPE = {
    "Real": "real",
    "Float64": "real",
    "Float32": "real",
    "Integer": "integer",
    "Enumeration": "integer",
    "Int8": "integer",
    "UInt8": "integer",
    "Int16": "integer",
    "UInt16": "integer",
    "Int32": "integer",
    "UInt32": "integer",
    "Int64": "integer",
    "UInt64": "integer",
    "Boolean": "boolean",
    "String": "string",
}

#: FMI 3 integer types by name; FMI 3 enumerations are Int64 values.
_FMI3_INT_TYPES = ("Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64", "UInt64")
_FMI3_ACCESS_TYPE = {**{t: t for t in _FMI3_INT_TYPES}, "Enumeration": "Int64", "Integer": "Int32",
                     "Float64": "Float64", "Float32": "Float32", "Real": "Float64"}

#: Value ranges of the FMI integer types (FMI 2 Integer and enumerations are Int32; FMI 3 enumerations Int64).
_INT_BITS = {"Int8": 8, "Int16": 16, "Int32": 32, "Int64": 64, "Integer": 32, "Enumeration": 64}


def access_type(type_name: str) -> str:
    """The FMI 3 get/set function family of a variable type (``Float64``, ``Int32``, ``UInt64``, ...)."""
    return _FMI3_ACCESS_TYPE.get(type_name, type_name)


def integer_range(type_name: str) -> tuple[int, int]:
    """(lowest, highest) value of an FMI integer type (``Int8`` .. ``UInt64``, ``Integer``, ``Enumeration``)."""
    if type_name.startswith("UInt"):
        return 0, 2 ** int(type_name[4:]) - 1
    bits = _INT_BITS.get(type_name, 64)
    return -(2 ** (bits - 1)), 2 ** (bits - 1) - 1


@dataclass(frozen=True)
class VariableInfo:
    """One variable of a model description.

    Attributes
    ----------
    name : str
        Variable name as in the model description.
    value_reference : int
        FMI value reference.
    causality : str
        ``parameter``, ``calculatedParameter``, ``input``, ``output``, ``local``,
        ``independent`` or ``structuralParameter``.
    variability : str
        ``constant``, ``fixed``, ``tunable``, ``discrete`` or ``continuous``.
    type : str
        FMI type name (``Real``, ``Integer``, ``Float64``, ``Int32``, ...).
    kind : str
        One of :data:`KINDS`.
    unit : str or None
        Unit, from the variable or its declared type.
    start : str or None
        Start value as written in the model description.
    initial : str or None
        ``exact``, ``approx``, ``calculated`` or None.
    description : str or None
    array : bool
        An FMI 3 array variable (it has dimensions); its kind is that of its elements.
    shape : tuple of int
        The array's shape (its ``Dimension`` elements, in order: a fixed ``start`` or the start
        value of the structural parameter it refers to); ``()`` for a scalar. Values are
        serialized row major (FMI 3.0, 2.2.6.1).
    """

    name: str
    value_reference: int
    causality: str
    variability: str
    type: str
    kind: str
    unit: str | None = None
    start: str | None = None
    initial: str | None = None
    description: str | None = None
    array: bool = False
    shape: tuple[int, ...] = ()

    @property
    def size(self) -> int:
        """Number of values: 1 for a scalar, the product of the shape for an array."""
        n = 1
        for d in self.shape:
            n *= d
        return n

    @property
    def settable(self) -> bool:
        """True if the master may set this variable before initialisation."""
        if self.variability == "constant":
            return False
        if self.causality in ("parameter", "input", "structuralParameter"):
            return True
        return self.causality == "local" and self.initial in ("exact", "approx")


@dataclass(frozen=True)
class ModelInfo:
    """What the workbench needs to know of an FMU before loading it.

    Attributes
    ----------
    path : Path
        The ``.fmu`` file.
    fmi_version : str
        ``"2.0"`` or ``"3.0"``.
    model_name, guid, model_identifier : str
        From the model description.
    variables : tuple of VariableInfo
        Every scalar variable, in model-description order.
    can_handle_variable_step : bool
        ``canHandleVariableCommunicationStepSize``.
    dependencies : tuple of (str, tuple of str or None)
        Per output of ``ModelStructure``: the variables it depends on directly
        (an input among them is a direct feedthrough); None where the model
        description does not say (FMI: then it may depend on every input).
    """

    path: Path
    fmi_version: str
    model_name: str
    guid: str
    model_identifier: str
    variables: tuple[VariableInfo, ...]
    can_handle_variable_step: bool = True
    dependencies: tuple[tuple[str, tuple[str, ...] | None], ...] = ()
    _by_name: dict[str, VariableInfo] = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self) -> None:
        self._by_name.update({v.name: v for v in self.variables})

    @property
    def fmi3(self) -> bool:
        """True for an FMI 3.0 model description."""
        return self.fmi_version.startswith("3")

    def variable(self, name: str) -> VariableInfo | None:
        """Return the variable called ``name``, or None."""
        return self._by_name.get(name)

    def lookup(self, name: str) -> tuple[VariableInfo, int | None] | None:
        """``(variable, None)`` of a variable's name, ``(array, flat offset)`` of an array element's, else None."""
        v = self._by_name.get(name)
        if v is not None:
            return v, None
        return self.element(name)

    def element(self, name: str) -> tuple[VariableInfo, int] | None:
        """``(array, flat offset)`` of an element name ``a[i]`` / ``a[i,j]`` of an array ``a`` (1-based), or None.

        None also for an index outside the shape or of the wrong rank (:func:`split_element` says which).
        A variable of that very name (an FMI 2 FMU's scalarised ``y[2]``) is :meth:`variable`'s, not an element.
        """
        split = split_element(name)
        if split is None:
            return None
        v = self._by_name.get(split[0])
        if v is None or not v.array or len(split[1]) != len(v.shape):
            return None
        offset = 0
        for i, d in zip(split[1], v.shape):
            if not 1 <= i <= d:
                return None
            offset = offset * d + (i - 1)
        return v, offset

    def outputs(self) -> list[VariableInfo]:
        """Return the variables with causality ``output``."""
        return [v for v in self.variables if v.causality == "output"]

    def feedthrough(self) -> dict[str, tuple[str, ...]]:
        """Output name -> the inputs it depends on directly, as declared (outputs that declare none left out)."""
        inputs = {v.name for v in self.variables if v.causality == "input"}
        return {o: tuple(d for d in deps if d in inputs) for o, deps in self.dependencies
                if deps and any(d in inputs for d in deps)}

    def inputs(self) -> list[VariableInfo]:
        """Return the variables with causality ``input``."""
        return [v for v in self.variables if v.causality == "input"]


def split_element(name: str) -> tuple[str, tuple[int, ...]] | None:
    """``("y", (2,))`` of ``"y[2]"``, ``("A", (1, 2))`` of ``"A[1,2]"``; None when ``name`` is not of that form."""
    if not name.endswith("]") or "[" not in name:
        return None
    base, _, rest = name[:-1].rpartition("[")
    parts = rest.split(",")
    if not base or not all(p.strip().isdigit() for p in parts):
        return None
    return base, tuple(int(p) for p in parts)


def element_names(v: VariableInfo) -> list[str]:
    """The names of an array's elements in serialization order (row major, 1-based): ``A[1,1]``, ``A[1,2]``, ..."""
    names = [""]
    for d in v.shape:
        names = [f"{n},{i}" if n else str(i) for n in names for i in range(1, d + 1)]
    return [f"{v.name}[{n}]" for n in names]


def _start_problem(v: VariableInfo) -> str | None:
    s = v.start
    if s is None or v.array or not isinstance(s, str):
        return None
    t = v.type
    try:
        if v.kind == "real":
            float(s)
        elif v.kind == "integer":
            x = int(s.strip())
            lo, hi = integer_range(t)
            if not lo <= x <= hi:
                return f"a start value in the range of {t} ({lo} .. {hi}), got {s!r}"
        elif v.kind == "boolean":
            if s.strip() not in ("true", "false", "1", "0"):
                raise ValueError
    except ValueError:
        return f"a start value of its type {t}, got {s!r}"
    return None


def description_problems(variables) -> list[str]:
    """What a run depends on that is wrong in a model description's variables, one line each (linear time).

    Two variables of one name; a value reference outside 0 .. :data:`MAX_VALUE_REFERENCE`;
    a start value that does not read as the variable's type (a Real ``"zero point five"``,
    an Int8 of 300, a Boolean ``"yes"``). fmpy's validation flags each (its uniqueness check,
    the schema's ``xs:unsignedInt`` and the start value's type).
    """
    problems = []
    seen: set[str] = set()
    for v in variables:
        if v.name in seen:
            problems.append(f"variable names that are unique, '{v.name}' appears more than once")
        seen.add(v.name)
        if not 0 <= v.value_reference <= MAX_VALUE_REFERENCE:
            problems.append(f"variable '{v.name}': a value reference in 0 .. {MAX_VALUE_REFERENCE}, "
                            f"got {v.value_reference}")
        why = _start_problem(v)
        if why:
            problems.append(f"variable '{v.name}': {why}")
    return problems


def read_model(path: str | os.PathLike) -> ModelInfo:
    """Read an FMU's model description into a :class:`ModelInfo`.

    Parameters
    ----------
    path : path-like
        A ``.fmu`` file (FMI 2.0 or 3.0 with co-simulation).

    Returns
    -------
    ModelInfo

    Raises
    ------
    FMUError
        If the file is missing, is not an FMU, has no co-simulation interface,
        or has a problem of :func:`description_problems` (the first named, and
        how many there are).
    """
    from workbench.fmi.description_reader import read_description

    path = Path(path)
    if not path.is_file():
        raise FMUError(f"{path}: FMU file not found")
    try:
        md = read_description(path)
    except Exception as exc:  # fmpy raises plain exceptions on bad archives
        raise FMUError(f"{path}: modelDescription.xml: a readable FMI model description ({one_line(exc)})") from None
    model = model_from_description(path, md)
    problems = description_problems(model.variables)
    if problems:
        more = f" (and {len(problems) - 1} more problem{'s' if len(problems) > 2 else ''})" if len(problems) > 1 else ""
        raise FMUError(f"{path}: modelDescription.xml: {problems[0]}{more}; `workbench validate` lists them")
    return model


def model_from_description(path: str | os.PathLike, md) -> ModelInfo:
    """A :class:`ModelInfo` of fmpy's parsed model description ``md`` of the FMU at ``path`` (no checks)."""
    path = Path(path)
    if md.coSimulation is None:
        raise FMUError(f"{path}: coSimulation: an FMU with a co-simulation interface")
    variables: list[VariableInfo] = []
    append = variables.append
    kind_of = _KIND_OF_TYPE.get
    for v in md.modelVariables:
        unit = v.unit
        if unit is None and v.declaredType is not None:
            unit = getattr(v.declaredType, "unit", None)
        # FMI 3 arrays: their shape as the reader resolved it (fixed sizes, or structural parameters' start values)
        array = bool(v.dimensions)
        shape = tuple(int(d) for d in (v.shape or ())) if array else ()
        # positional, in VariableInfo's field order (name, value_reference, causality, variability, type, kind,
        # unit, start, initial, description, array, shape): a model description may have 10^6 variables
        append(VariableInfo(v.name, int(v.valueReference), v.causality or "local", v.variability or "continuous",
                            v.type, kind_of(v.type, "other"), unit, v.start, v.initial, v.description, array, shape))
    return ModelInfo(
        path=path.resolve(),
        fmi_version=md.fmiVersion,
        model_name=md.modelName,
        guid=md.guid,
        model_identifier=md.coSimulation.modelIdentifier,
        variables=tuple(variables),
        can_handle_variable_step=bool(getattr(md.coSimulation, "canHandleVariableCommunicationStepSize", True)),
        dependencies=tuple((u.variable.name, None if u.dependencies is None else tuple(d.name for d in u.dependencies))
                           for u in (md.outputs or ()) if getattr(u, "variable", None) is not None),
    )
