"""A model description read in one pass into light records that fmpy's validation and the workbench both take.

fmpy's :func:`fmpy.read_model_description` builds an ``attrs`` object of
some forty fields per variable (and a dictionary of types inside its loop),
which is most of the time ``workbench validate`` and a run's load took on a
model description of many variables (about 25 us a variable). :func:`read_description`
gives the same :class:`fmpy.model_description.ModelDescription`, with fmpy's
own objects for everything but the variables, which are :class:`LightVariable`
records (``__slots__``, the fields fmpy's validation, the workbench's
:func:`workbench.fmi.model_description.model_from_description` and its
checks read), read from one lxml parse:

* the header, interfaces, log categories, default experiment, units and
  types are fmpy's: fmpy reads a copy of the document without its
  variables and model structure (a few elements);
* the variables follow fmpy's reader rule for rule: the value element (FMI 2)
  or the variable (FMI 3) gives the type, the defaults of ``causality``,
  ``variability`` and ``initial`` are FMI's table, a declared type must be
  defined, FMI 3 aliases become variables of their own (``alias`` set) after
  the others, dimensions and derivatives are resolved, and the same
  exceptions with fmpy's messages are raised;
* the model structure is fmpy's :class:`~fmpy.model_description.Unknown` per entry.

So :func:`fmpy.validation.validate_model_description` runs unchanged on the
result (the same checks and messages), in linear time. FMI 1.0 is read by fmpy
itself (the workbench runs FMI 2 and 3 only). The parsed root is returned as
well, for the schema check, so that the file is parsed once.
"""

from __future__ import annotations

import io
import os
import zipfile
from copy import deepcopy
from dataclasses import dataclass
from typing import Any

__all__ = ["LightVariable", "ParsedDescription", "parse_fmu_xml", "read_description"]

_INITIAL_DEFAULTS: dict[str, dict[str, str | None]] = {
    "constant": {"output": "exact", "local": "exact"},
    "fixed": {"structuralParameter": "exact", "parameter": "exact", "calculatedParameter": "calculated",
              "local": "calculated"},
    "tunable": {"structuralParameter": "exact", "parameter": "exact", "calculatedParameter": "calculated",
                "local": "calculated"},
    "discrete": {"input": "exact", "output": "calculated", "local": "calculated"},
    "continuous": {"input": "exact", "output": "calculated", "local": "calculated", "independent": None},
}
_VALUE_TAGS = frozenset({"Real", "Integer", "Boolean", "String", "Enumeration"})
_KNOWN_TYPES = frozenset({"Real", "Integer", "Enumeration", "Boolean", "String", "Float32", "Float64", "Int8", "UInt8",
                          "Int16", "UInt16", "Int32", "UInt32", "Int64", "UInt64", "Binary", "Clock"})
_REAL = frozenset({"Real", "Float32", "Float64"})
_PARAMETERS = frozenset({"parameter", "calculatedParameter", "structuralParameter"})
_NO_ALIASES: tuple = ()


class LightVariable:
    """One model variable with the fields of :class:`fmpy.model_description.ModelVariable` that are read here.

    ``name``, ``valueReference``, ``type``, ``description``, ``causality``,
    ``variability``, ``initial``, ``start``, ``unit``, ``displayUnit``,
    ``declaredType``, ``derivative``, ``dimensions``, ``shape``, ``clocks``,
    ``aliases``, ``alias`` and ``sourceline``, with fmpy's meanings. Equality
    is identity, as fmpy's (``eq=False``).
    """

    __slots__ = ("name", "valueReference", "type", "description", "causality", "variability", "initial", "start",
                 "unit", "displayUnit", "declaredType", "derivative", "dimensions", "shape", "clocks", "aliases",
                 "alias", "sourceline")

    name: str
    valueReference: int
    type: str
    description: str | None
    causality: str
    variability: str
    initial: str | None
    start: str | None
    unit: str | None
    displayUnit: str | None
    declaredType: Any
    derivative: Any
    dimensions: Any
    shape: tuple
    clocks: Any
    aliases: Any
    alias: "LightVariable | None"
    sourceline: int | None

    def copy(self) -> "LightVariable":
        """A shallow copy (fmpy's ``evolve`` for an FMI 3 alias)."""
        c = LightVariable.__new__(LightVariable)
        for s in LightVariable.__slots__:
            setattr(c, s, getattr(self, s))
        return c

    def __repr__(self) -> str:
        return f"LightVariable(name={self.name!r}, type={self.type!r})"


@dataclass(frozen=True)
class ParsedDescription:
    """A model description parsed once.

    Attributes
    ----------
    root : lxml element
        The document's root (for the schema check).
    version : str
        Its ``fmiVersion``.
    """

    root: Any
    version: str


def parse_fmu_xml(path: str | os.PathLike) -> ParsedDescription:
    """Parse ``modelDescription.xml`` of the FMU at ``path`` (a ``.fmu`` file or an extracted folder) once.

    Raises what :mod:`zipfile` and lxml raise on what they cannot read.
    """
    from lxml import etree

    if os.path.isdir(path):
        with open(os.path.join(path, "modelDescription.xml"), "rb") as f:
            xml = f.read()
    else:
        with zipfile.ZipFile(path) as zf:
            xml = zf.read("modelDescription.xml")
    # base_url: lxml's messages name the file as fmpy's do
    root = etree.fromstring(xml, parser=etree.XMLParser(huge_tree=True), base_url="modelDescription.xml")
    return ParsedDescription(root, root.get("fmiVersion") or "")


def read_description(path: str | os.PathLike, parsed: ParsedDescription | None = None):
    """fmpy's ``read_model_description(path, validate=False)`` with light variables (see the module's text).

    Parameters
    ----------
    path : path-like
        The FMU (a ``.fmu`` file or an extracted folder).
    parsed : ParsedDescription, optional
        Its model description parsed already (:func:`parse_fmu_xml`).

    Returns
    -------
    fmpy.model_description.ModelDescription
    """
    from fmpy import read_model_description

    parsed = parse_fmu_xml(path) if parsed is None else parsed
    root, version = parsed.root, parsed.version
    is_fmi2, is_fmi3 = version == "2.0", version.startswith("3.")
    if not (is_fmi2 or is_fmi3):  # FMI 1.0 (or what fmpy refuses, in its words)
        return read_model_description(str(path), validate=False)
    md = read_model_description(_skeleton(root), validate=False)
    types = {t.name: t for t in md.typeDefinitions}
    types[None] = None
    variables = md.modelVariables
    append = variables.append
    for element in root.iterfind("ModelVariables/*"):
        name = element.get("name")
        if name is None:
            continue
        v = LightVariable.__new__(LightVariable)
        v.name = name
        v.valueReference = int(element.get("valueReference"))
        if is_fmi2:
            value = None
            for child in element.iterchildren():
                if child.tag in _VALUE_TAGS:
                    value = child
                    break
            if value is None:  # fmpy fails here too (on the variable of the previous loop, or unbound)
                raise Exception(f'Variable "{name}" (line {element.sourceline}) has no type element.')
            v.clocks = None
            v.aliases = _NO_ALIASES
        else:
            value = element
            clocks = element.get("clocks")
            v.clocks = clocks
            v.aliases = [_alias(a) for a in element.iterchildren("Alias")] or _NO_ALIASES
        t = value.tag
        if t not in _KNOWN_TYPES:
            raise KeyError(t)  # fmpy's type_map lookup
        v.type = t
        v.description = element.get("description")
        v.causality = causality = element.get("causality", "local")
        variability = element.get("variability")
        v.initial = initial = element.get("initial")
        v.sourceline = element.sourceline
        if element.tag in ("Binary", "String"):  # FMI 3 <Start value=...>
            s = element.find("Start")
            v.start = s.get("value") if s is not None else None
        else:
            v.start = value.get("start")
        if t in _REAL:
            v.unit = value.get("unit")
            v.displayUnit = value.get("displayUnit")
            v.derivative = value.get("derivative")
        else:
            v.unit = v.displayUnit = v.derivative = None
        declared = value.get("declaredType")
        if declared not in types:
            raise Exception('Variable "%s" (line %s) has declaredType="%s" which has not been defined.'
                            % (name, v.sourceline, declared))
        v.declaredType = types[declared]
        if variability is None:
            if is_fmi2:
                variability = "continuous"
            elif causality in _PARAMETERS:
                variability = "fixed"
            elif t in ("Float32", "Float64"):
                variability = "continuous"
            else:
                variability = "discrete"
        v.variability = variability
        if initial is None:
            try:
                v.initial = _INITIAL_DEFAULTS[variability][causality]
            except KeyError:
                raise Exception(f'Variable "{name}" (line {v.sourceline}) has an illegal combination of '
                                f'causality="{causality}" and variability="{variability}".') from None
        v.dimensions = _dimensions(element) if is_fmi3 else _NO_ALIASES
        v.shape = ()
        v.alias = None
        append(v)
    _resolve(md, root, is_fmi2)
    return md


def _alias(a):
    from fmpy.model_description import VariableAlias

    return VariableAlias(name=a.get("name"), description=a.get("description"), displayUnit=a.get("displayUnit"))


def _dimensions(element) -> list | tuple:
    from fmpy.model_description import Dimension

    dims = []
    for d in element.iterchildren("Dimension"):
        start, vr = d.get("start"), d.get("valueReference")
        dims.append(Dimension(start=int(start) if start is not None else None,
                              valueReference=int(vr) if vr is not None else None))
    return dims or _NO_ALIASES


def _skeleton(root) -> io.BytesIO:
    """An in-memory FMU whose model description is ``root`` without variables and model structure."""
    from lxml import etree

    top = etree.Element(root.tag, dict(root.attrib), nsmap=root.nsmap)
    for child in root:
        if not isinstance(child.tag, str):  # comments, processing instructions
            continue
        if child.tag == "ModelVariables":
            etree.SubElement(top, "ModelVariables")
        elif child.tag != "ModelStructure":
            top.append(deepcopy(child))
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        z.writestr("modelDescription.xml", etree.tostring(top, xml_declaration=True, encoding="UTF-8"))
    buf.seek(0)
    return buf


def _resolve(md, root, is_fmi2: bool) -> None:
    """Dimensions, model structure, derivatives and FMI 3 aliases, as fmpy resolves them."""
    from fmpy.model_description import Unknown, ValidationError

    variables = md.modelVariables
    by_vr = {v.valueReference: v for v in variables}
    for v in variables:
        if v.dimensions:
            shape = []
            for d in v.dimensions:
                if d.start is not None:
                    shape.append(int(d.start))
                else:
                    d.variable = by_vr[d.valueReference]
                    shape.append(int(d.variable.start))
            v.shape = tuple(shape)
    if is_fmi2:
        md.numberOfContinuousStates = len(root.findall("ModelStructure/Derivatives/Unknown"))
        for target, element in ((md.outputs, "Outputs"), (md.derivatives, "Derivatives"),
                                (md.initialUnknowns, "InitialUnknowns")):
            for u in root.iterfind("ModelStructure/" + element + "/Unknown"):
                unknown = Unknown()
                unknown.sourceline = u.sourceline
                unknown.variable = variables[int(u.get("index")) - 1]
                deps = u.get("dependencies")
                if deps is not None:
                    unknown.dependencies = [variables[int(k) - 1] for k in deps.strip().split(" ")] if deps else []
                kinds = u.get("dependenciesKind")
                if kinds is not None:
                    unknown.dependenciesKind = kinds.strip().split(" ") if kinds else []
                target.append(unknown)
        for v in variables:
            if v.derivative is not None:
                index = int(v.derivative)
                if index == 0 or index > len(variables):
                    raise ValidationError(problems=[
                        f"The derivative attribute of model variable {v.name} (line {v.sourceline}) references model "
                        f"variable index {index} which does not exist."])
                v.derivative = variables[index - 1]
        return
    aliases = []
    for v in variables:
        for a in v.aliases:
            av = v.copy()
            av.name, av.alias = a.name, v
            if a.description:
                av.description = a.description
            if a.displayUnit:
                av.displayUnit = a.displayUnit
            aliases.append(av)
    variables += aliases
    for target, element in ((md.outputs, "Output"), (md.derivatives, "ContinuousStateDerivative"),
                            (md.clockedStates, "ClockedState"), (md.initialUnknowns, "InitialUnknown"),
                            (md.eventIndicators, "EventIndicator")):
        for u in root.iterfind("ModelStructure/" + element):
            unknown = Unknown()
            unknown.sourceline = u.sourceline
            unknown.variable = by_vr[int(u.get("valueReference"))]
            if "dependencies" in u.attrib:
                deps = u.get("dependencies").strip()
                unknown.dependencies = [by_vr[int(k)] for k in deps.split(" ")] if deps else []
            if "dependenciesKind" in u.attrib:
                kinds = u.get("dependenciesKind").strip()
                unknown.dependenciesKind = kinds.split(" ") if kinds else []
            target.append(unknown)
    for v in variables:
        if v.derivative is not None:
            vr = int(v.derivative)
            if vr not in by_vr:
                raise ValidationError(problems=[
                    f"The derivative attribute of model variable {v.name} (line {v.sourceline}) references value "
                    f"reference {vr} which does not exist."])
            v.derivative = by_vr[vr]
        if v.clocks is not None and isinstance(v.clocks, str):
            v.clocks = [by_vr[int(k)] for k in v.clocks.strip().split(" ")]
    import numpy as np

    for unknown in md.derivatives:
        md.numberOfContinuousStates += int(np.prod(unknown.variable.shape))
    for unknown in md.eventIndicators:
        md.numberOfEventIndicators += int(np.prod(unknown.variable.shape))
