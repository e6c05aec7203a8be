"""Units on pythonfmu variables: a Real that writes ``unit=``, and the UnitDefinitions an FMU then needs.

pythonfmu 0.7 writes no units. A slave declares its real variables with
:class:`UnitReal` (``UnitReal("q1", unit="m", ...)``) and mixes
:class:`UnitsMixin` in before ``Fmi2Slave``; its model description then
carries the ``unit`` attributes and a ``UnitDefinitions`` element with the SI
base-unit exponents of every unit used (names from :data:`BASE_UNITS`), as
FMI 2.0 asks. Imported by the slave scripts (pythonfmu is imported here at
import time: the CLI does not import this module).
"""

from __future__ import annotations

from xml.etree.ElementTree import Element, SubElement

from pythonfmu import Real

__all__ = ["BASE_UNITS", "UnitReal", "UnitsMixin", "add_unit_definitions"]

#: FMI 2 unit names used by the workbench -> SI base-unit exponents.
BASE_UNITS: dict[str, dict[str, int]] = {
    "m": {"m": 1}, "m/s": {"m": 1, "s": -1}, "m/s2": {"m": 1, "s": -2},
    "rad": {"rad": 1}, "rad/s": {"rad": 1, "s": -1},
    "s": {"s": 1}, "N": {"kg": 1, "m": 1, "s": -2}, "N/m": {"kg": 1, "s": -2}, "N.s/m": {"kg": 1, "s": -1},
    "kg": {"kg": 1}, "kg.m": {"kg": 1, "m": 1}, "kg.m2": {"kg": 1, "m": 2},
    "1/s2": {"s": -2}, "1/s": {"s": -1}, "Hz": {"s": -1}, "deg": {"rad": 1, "factor": 0.017453292519943295},
    "1": {},
}


class UnitReal(Real):
    """A pythonfmu ``Real`` with a ``unit`` (a key of :data:`BASE_UNITS`)."""

    def __init__(self, name: str, unit: str, start=None, **kwargs):
        if unit not in BASE_UNITS:
            raise ValueError(f"{name}: unit {unit!r} is not one of {', '.join(BASE_UNITS)}")
        super().__init__(name, start=start, **kwargs)
        self.unit = unit

    def to_xml(self) -> Element:
        parent = super().to_xml()
        parent.find("Real").set("unit", self.unit)
        return parent


def add_unit_definitions(root: Element) -> Element:
    """Insert ``UnitDefinitions`` for every unit the model description's Real variables use."""
    used = sorted({r.get("unit") for r in root.iter("Real") if r.get("unit")})
    if not used or root.find("UnitDefinitions") is not None:
        return root
    ud = Element("UnitDefinitions")
    for u in used:
        e = SubElement(ud, "Unit", {"name": u})
        SubElement(e, "BaseUnit", {k: repr(v) if isinstance(v, float) else str(v)
                                   for k, v in BASE_UNITS.get(u, {}).items()})
    children = list(root)
    pos = 0
    while pos < len(children) and children[pos].tag in ("ModelExchange", "CoSimulation"):
        pos += 1
    root.insert(pos, ud)
    return root


class UnitsMixin:
    """Mix in before ``Fmi2Slave``: the model description gets its ``UnitDefinitions``."""

    def to_xml(self, model_options=None) -> Element:
        return add_unit_definitions(super().to_xml(model_options if model_options is not None else {}))
