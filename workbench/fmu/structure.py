"""Truthful model descriptions: model structure, content-derived GUIDs, and outputs calculated during initialisation.

pythonfmu 0.7 writes every output into ``ModelStructure/Outputs`` without a
``dependencies`` attribute (FMI 2.0: the output then depends directly on
every input), writes no ``InitialUnknowns``, a time-based GUID (``uuid1``)
and the build time. The functions here rewrite that part of a model
description from what the FMU actually does; the workbench's slaves use them
through :class:`StructureMixin`, the exports (:mod:`workbench.fmu.portable_export`,
:mod:`workbench.fmu.native_build`) call :func:`set_model_structure` and
:func:`content_guid` directly.

* ``Outputs``: one ``Unknown`` per output with the inputs it depends on
  *directly* (a change of the input changes the output without a
  ``doStep``). Our co-simulation outputs change only in ``doStep``, so they
  declare ``dependencies=""``.
* ``InitialUnknowns``: every output with ``initial="approx"`` or
  ``"calculated"`` (and every calculated parameter), in index order, with
  the knowns (inputs and ``initial="exact"`` parameters) it is computed from
  during initialisation when the slave says so; without that list FMI 2.0
  reads "depends on all knowns", which is never wrong.
* GUID: a UUID (version 5) of the model description's text with its
  ``guid`` and ``generationDateAndTime`` left out, and of any other content
  the caller adds (the archive's other files): the same content gives the
  same GUID, any change of a variable, a start value or a bundled file gives
  another.

:class:`InitialOutputsMixin` is the run-time half for pythonfmu slaves whose
outputs follow from parameters and inputs already in initialisation mode
(FMI 2.0: ``fmi2GetReal`` of a calculated or approx output is allowed in
Initialization Mode): any ``set`` before ``exitInitializationMode`` marks
them stale; the next ``get`` recomputes them through the slave's
``_compute_initial_outputs()``. A failure there is kept and raised by
:meth:`InitialOutputsMixin._refresh_initial` with ``final=True`` (the
slave's ``exit_initialization_mode``), so a host that reads outputs before
it has set every parameter is not stopped by an intermediate state.
"""

from __future__ import annotations

import hashlib
import uuid
from collections.abc import Iterable, Mapping
from xml.etree.ElementTree import Element, SubElement, tostring

__all__ = ["GUID_NAMESPACE", "InitialOutputsMixin", "StructureMixin", "content_guid", "package_digest",
           "set_model_structure"]

#: Namespace of the workbench's content-derived GUIDs (a fixed UUID, so that they are reproducible).
GUID_NAMESPACE = uuid.UUID("6b1f0d3e-3a5c-5d0e-9c1e-3f2a7c9b8d41")


def set_model_structure(root: Element, output_dependencies: Mapping[str, Iterable[str]] | None = None,
                        initial_dependencies: Mapping[str, Iterable[str] | None] | None = None) -> Element:
    """Rewrite ``ModelStructure`` (FMI 2.0) of a model description in place.

    Parameters
    ----------
    root : Element
        ``fmiModelDescription``.
    output_dependencies : mapping, optional
        Output name -> names of the inputs it depends on directly. An output
        not named depends on none (``dependencies=""``).
    initial_dependencies : mapping, optional
        Name of an initial unknown -> names of the knowns it is calculated
        from during initialisation; not named or None: the attribute is
        left out (all knowns).

    Returns
    -------
    Element
        ``root``.
    """
    output_dependencies = dict(output_dependencies or {})
    initial_dependencies = dict(initial_dependencies or {})
    variables = list(root.find("ModelVariables"))
    index = {sv.get("name"): k for k, sv in enumerate(variables, 1)}
    for name in list(output_dependencies) + list(initial_dependencies):
        if name not in index:
            raise ValueError(f"model structure: no variable {name!r}")

    def deps(names) -> str:
        ks = sorted(index[n] for n in names)
        for n in names:
            if n not in index:
                raise ValueError(f"model structure: no variable {n!r}")
        return " ".join(str(k) for k in ks)

    old = root.find("ModelStructure")
    pos = list(root).index(old) if old is not None else len(root)
    if old is not None:
        root.remove(old)
    ms = Element("ModelStructure")
    outputs = [sv for sv in variables if sv.get("causality") == "output"]
    if outputs:
        node = SubElement(ms, "Outputs")
        for sv in outputs:
            SubElement(node, "Unknown", {"index": str(index[sv.get("name")]),
                                         "dependencies": deps(output_dependencies.get(sv.get("name"), ()))})
    initial = [sv for sv in variables
               if (sv.get("causality") == "output" and sv.get("initial", "calculated") in ("approx", "calculated"))
               or sv.get("causality") == "calculatedParameter"]
    if initial:
        node = SubElement(ms, "InitialUnknowns")
        for sv in initial:
            attrib = {"index": str(index[sv.get("name")])}
            known = initial_dependencies.get(sv.get("name"))
            if known is not None:
                attrib["dependencies"] = deps(known)
            SubElement(node, "Unknown", attrib)
    root.insert(pos, ms)
    return root


def content_guid(root: Element, *extra: bytes) -> str:
    """A GUID derived from a model description's content (and ``extra`` bytes), set on ``root`` and returned.

    ``generationDateAndTime`` is removed (it would make every build differ).
    """
    root.attrib.pop("generationDateAndTime", None)
    root.set("guid", "")
    h = hashlib.sha256(tostring(root, encoding="utf-8"))
    for chunk in extra:
        h.update(len(chunk).to_bytes(8, "little"))
        h.update(chunk)
    guid = "{" + str(uuid.uuid5(GUID_NAMESPACE, h.hexdigest())) + "}"
    root.set("guid", guid)
    return guid


class StructureMixin:
    """Mix in before ``Fmi2Slave`` (after :class:`~workbench.fmu.units.UnitsMixin`): truthful ``ModelStructure``, content GUID.

    A slave may set ``_output_dependencies`` and ``_initial_dependencies``
    (see :func:`set_model_structure`). The GUID covers the model description
    and the workbench package's Python sources, which the slave runs (the
    same files the build's source hash covers).
    """

    _output_dependencies: Mapping | None = None
    _initial_dependencies: Mapping | None = None

    def to_xml(self, model_options=None):
        root = super().to_xml(model_options if model_options is not None else {})
        set_model_structure(root, self._output_dependencies, self._initial_dependencies)
        guid = content_guid(root, package_digest())
        self.guid = guid.strip("{}")
        return root


def package_digest() -> bytes:
    """SHA-256 of the workbench package's Python sources (relative path and content of each).

    What code generated from the workbench depends on: a built FMU's GUID,
    its build's source hash (:func:`workbench.fmu.builder.source_hash`), the
    native controllers' index (:mod:`workbench.cosim.implementation`).
    """
    from pathlib import Path

    pkg = Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    for f in sorted(pkg.rglob("*.py")):
        h.update(str(f.relative_to(pkg)).encode() + b"\0" + f.read_bytes() + b"\0")
    return h.digest()


class InitialOutputsMixin:
    """Mix in first: outputs recomputed in initialisation mode after any ``set`` (see the module's text).

    The slave implements ``_compute_initial_outputs()`` (raise on a fault;
    it should cache what did not change) and calls
    ``self._refresh_initial(final=True)`` in ``exit_initialization_mode``.
    """

    _before_exit = True  # until exit_initialization_mode: outputs follow the parameters and inputs
    _initial_stale = True
    _initial_error: Exception | None = None

    def _compute_initial_outputs(self) -> None:  # pragma: no cover - every slave defines it
        raise NotImplementedError

    def _refresh_initial(self, final: bool = False) -> None:
        """Recompute the initial outputs if a value was set since; with ``final``, raise a kept fault and stop tracking."""
        if self._initial_stale:
            try:
                self._compute_initial_outputs()
                self._initial_error = None
            except Exception as exc:  # kept for exit_initialization_mode (a later set may cure it)
                self._initial_error = exc
            self._initial_stale = False
        if final:
            self._before_exit = False
            # from now on the host's calls go straight to the next implementation (pythonfmu looks
            # the methods up by name on the instance): no cost in the step loop
            for name in ("set_real", "set_integer", "set_boolean", "set_string", "get_real", "get_integer",
                         "get_boolean"):
                setattr(self, name, getattr(super(InitialOutputsMixin, self), name))
            if self._initial_error is not None:
                raise self._initial_error

    def set_real(self, vrs, values):
        if self._before_exit:
            self._initial_stale = True
        return super().set_real(vrs, values)

    def set_integer(self, vrs, values):
        if self._before_exit:
            self._initial_stale = True
        return super().set_integer(vrs, values)

    def set_boolean(self, vrs, values):
        if self._before_exit:
            self._initial_stale = True
        return super().set_boolean(vrs, values)

    def set_string(self, vrs, values):
        if self._before_exit:
            self._initial_stale = True
        return super().set_string(vrs, values)

    def get_real(self, vrs):
        if self._before_exit:
            self._refresh_initial()
        return super().get_real(vrs)

    def get_integer(self, vrs):
        if self._before_exit:
            self._refresh_initial()
        return super().get_integer(vrs)

    def get_boolean(self, vrs):
        if self._before_exit:
            self._refresh_initial()
        return super().get_boolean(vrs)
