"""Model descriptions as typed objects: :func:`read_model` gives a :class:`ModelInfo` of :class:`VariableInfo`.

What the workbench needs to know of an FMU (FMI 2.0 or 3.0, co-simulation)
before it loads it: its variables with their causality, variability, kind
(:data:`KINDS`) and unit. The FMI type names map onto the workbench's kinds
here, once; :func:`integer_range` gives the value range of an integer type.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

from workbench.errors import FMUError
from workbench.fmi.log import one_line

__all__ = ["KINDS", "VariableInfo", "ModelInfo", "read_model", "integer_range", "access_type"]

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
        An FMI 3 array variable (it has dimensions): not a scalar signal.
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
    """

    path: Path
    fmi_version: str
    model_name: str
    guid: str
    model_identifier: str
    variables: tuple[VariableInfo, ...]
    can_handle_variable_step: bool = True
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

    def outputs(self) -> list[VariableInfo]:
        """Return the variables with causality ``output``."""
        return [v for v in self.variables if v.causality == "output"]

    def inputs(self) -> list[VariableInfo]:
        """Return the variables with causality ``input``."""
        return [v for v in self.variables if v.causality == "input"]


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
        If the file is missing, is not an FMU, or has no co-simulation interface.
    """
    from fmpy import read_model_description

    path = Path(path)
    if not path.is_file():
        raise FMUError(f"{path}: FMU file not found")
    try:
        md = read_model_description(str(path), validate=False)
    except Exception as exc:  # fmpy raises plain exceptions on bad archives
        raise FMUError(f"{path}: modelDescription.xml: a readable FMI model description ({one_line(exc)})") from None
    if md.coSimulation is None:
        raise FMUError(f"{path}: coSimulation: an FMU with a co-simulation interface")
    variables = []
    for v in md.modelVariables:
        unit = v.unit
        if unit is None and v.declaredType is not None:
            unit = getattr(v.declaredType, "unit", None)
        # FMI 3 arrays are not scalar signals: the master neither reads nor connects them
        array = bool(getattr(v, "dimensions", None))
        variables.append(
            VariableInfo(
                name=v.name,
                value_reference=int(v.valueReference),
                causality=v.causality or "local",
                variability=v.variability or "continuous",
                type=v.type,
                kind="other" if array else _KIND_OF_TYPE.get(v.type, "other"),
                unit=unit,
                start=v.start,
                initial=v.initial,
                description=v.description,
                array=array,
            )
        )
    return ModelInfo(
        path=path.resolve(),
        fmi_version=md.fmiVersion,
        model_name=md.modelName,
        guid=md.guid,
        model_identifier=md.coSimulation.modelIdentifier,
        variables=tuple(variables),
        can_handle_variable_step=bool(getattr(md.coSimulation, "canHandleVariableCommunicationStepSize", True)),
    )
