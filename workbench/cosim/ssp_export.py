"""SSP 1.0 export of scenarios: ``workbench export ssp``.

:func:`export_ssp` writes a scenario as an SSP archive (a zip)::

    SystemStructure.ssd            components, connectors, connections, parameter values, units
    resources/<name>.fmu           every FMU (the workbench's own ones built first), carrying
                                   the files its parameters name in its own resources/files/
    resources/files/<k>_<name>     "file:" parameters of FMUs the workbench did not write

* Connections with a gain or offset carry ``ssc:LinearTransformation``
  (``to = factor * from + offset``).
* Parameters are inline ``ssv:ParameterSet`` values in each component's
  ``ssd:ParameterBindings`` (fmpy's ``simulate_ssp`` ignores them; libcosim
  applies them). An FMU with an integer ``seed`` parameter that the scenario
  does not set gets the seed the workbench's master would derive, so another
  tool draws the same noise.
* The time grid is ``ssd:DefaultExperiment`` plus the Open Simulation
  Platform's ``osp:FixedStepAlgorithm baseStepSize`` annotation (read by
  libcosim); the sweep algorithm, seed, recorded variables and metrics are a
  ``org.3prs-workbench.scenario`` annotation that other tools ignore.

* ``ssd:Units`` defines every unit a connector names, with its SI base-unit
  exponents (``ssc:BaseUnit``, from the FMU's own ``UnitDefinitions``; a
  unit an FMU uses without defining it is left off its connector).
* The connectors are the variables a host needs: inputs, outputs and
  parameters (no locals, no calculated parameters, no FMI 3 arrays, which
  SSP 1.0 has no connector for). An enumeration variable is an
  ``ssc:Integer`` connector and its parameter value an ``ssv:Integer`` (the
  item's value), as FMI accesses it: libcosim aborts on an
  ``ssc:Enumeration`` connector or an ``ssv:Enumeration`` value ("Don't know
  how to handle Enumeration type!", its ssp_parser.cpp), so an archive with
  them loads nowhere there. The types and their items are kept in
  ``ssd:Enumerations`` for the reader. A value that is no item of its type is
  refused in one line.

**Model files inside the archive, relative to the archive.** A pythonfmu FMU
receives a file parameter as a path string, so the archive cannot embed the
file's content in the parameter. For the workbench's own FMUs each such file
is copied into the FMU's own ``resources/files/`` (the FMU is repacked, one
copy per component that needs its own files) and the parameter holds the
path relative to that resources folder, which the FMU resolves itself
(:mod:`workbench.fmu.files`): the archive runs from any working directory,
extracted or as the ``.ssp`` zip, in any tool that extracts FMUs (libcosim
does). A file parameter of an FMU the workbench did not write goes to
``resources/files/`` of the archive, its value the path relative to the
folder holding SystemStructure.ssd, which that FMU opens relative to the
working directory (so such an archive runs from its extracted root only);
the workbench's importer resolves both kinds (the annotation lists them).
"""

from __future__ import annotations

import io
import os
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

from workbench.cosim.ssp_format import KIND_TAG, WB_ANNOTATION, q
from workbench.errors import ScenarioError, WorkbenchError

__all__ = ["export_ssp"]


def _fmt(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def export_ssp(scenario_file: str | Path, output: str | Path, *, fmu_dir: str | Path | None = None) -> Path:
    """Write a scenario as an SSP 1.0 archive.

    Parameters
    ----------
    scenario_file : path-like
        Scenario TOML file.
    output : path-like
        The ``.ssp`` file to write.
    fmu_dir : path-like, optional
        Where the workbench's own FMUs are built.

    Returns
    -------
    Path

    Raises
    ------
    ScenarioError
        For an invalid scenario; :class:`WorkbenchError` for an output that cannot be written.
    """
    from workbench.cosim.check import check_against_models, read_models
    from workbench.cosim.prepare import resolve_fmu_paths
    from workbench.cosim.scenario_file import load_scenario
    from workbench.cosim.scenario_types import derived_seed

    out = Path(output)
    if "\0" in str(out):
        raise WorkbenchError(f"{str(out)!r}: -o: an output file path without NUL characters")
    if out.suffix != ".ssp":
        raise WorkbenchError(f"{out}: -o: an output file name ending in .ssp")
    if not out.resolve().parent.is_dir() or out.is_dir():
        raise WorkbenchError(f"{out}: -o: a writable output file in an existing folder")
    from workbench.output_dirs import check_output_file

    check_output_file(out, "-o output file")  # a read-only mount, a device: found before the export
    sc = load_scenario(scenario_file)
    paths = resolve_fmu_paths(sc, fmu_dir=Path(fmu_dir) if fmu_dir else None)
    models = read_models(sc, paths)
    check_against_models(sc, models)
    for c in sc.connections:  # SSP 1.0 connectors are scalars: an FMI 3 array (or its element) has none
        for fmu, var, end in ((c.src_fmu, c.src_var, "from"), (c.dst_fmu, c.dst_var, "to")):
            if models[fmu].lookup(var)[0].array:
                raise WorkbenchError(f"{scenario_file}: {c.key}.{end}: a scalar variable (SSP 1.0 connectors are "
                                     f"scalars), {fmu}.{var} is an FMI 3 array or an element of one")

    from fmpy import read_model_description

    descriptions = {p: read_model_description(str(p), validate=False) for p in {Path(x).resolve() for x in paths.values()}}
    members: dict[str, Path] = {}  # archive name -> source file or folder
    embedded: dict[str, tuple[Path, dict[str, Path]]] = {}  # archive name -> (FMU, {its resources name: file})
    fmu_names: dict[Path, str] = {}

    def archive_name(stem: str) -> str:
        name, k = f"resources/{stem}.fmu", 1
        while name in members or name in embedded:
            k += 1
            name = f"resources/{stem}_{k}.fmu"
        return name

    file_names: dict[Path, str] = {}
    units: dict[str, tuple[object, str]] = {}  # unit name -> (BaseUnit, the FMU that defines it)
    enums: dict[str, tuple[tuple, str]] = {}  # enumeration type -> ((item name, value), ...), its FMU

    root = ET.Element(q("ssd:SystemStructureDescription"), {"name": sc.name, "version": "1.0"})
    system = ET.SubElement(root, q("ssd:System"), {"name": sc.name})
    elements = ET.SubElement(system, q("ssd:Elements"))
    file_params: list[tuple[str, str, str]] = []
    for spec in sc.fmus:
        model = models[spec.name]
        fmu_path = Path(paths[spec.name]).resolve()
        md = descriptions[fmu_path]
        defined = {u.name: u.baseUnit for u in md.unitDefinitions}
        types = {t.name: t for t in md.typeDefinitions}
        md_vars = {v.name: v for v in md.modelVariables}
        params = spec.parameter_dict()
        seed_var = model.variable("seed")
        if "seed" not in params and seed_var is not None and seed_var.kind == "integer" and seed_var.settable:
            params["seed"] = derived_seed(sc.seed, spec.name)
        file_values = {n for n, _ in (spec.parameters or ())}
        own_files = {pname: Path(value) for pname, value in params.items()
                     if model.variable(pname).kind == "string" and pname in file_values
                     and _is_file_param(sc, spec.name, pname)}
        if own_files and spec.builtin:  # the workbench's FMU: its files travel inside it
            source = archive_name(spec.source)
            embedded[source] = (fmu_path, {})
        else:
            if fmu_path not in fmu_names:
                fmu_names[fmu_path] = archive_name(spec.source if spec.builtin else fmu_path.stem)
                members[fmu_names[fmu_path]] = fmu_path
            source = fmu_names[fmu_path]
        comp = ET.SubElement(elements, q("ssd:Component"), {
            "name": spec.name, "source": source, "type": "application/x-fmu-sharedlibrary"})
        conns = ET.SubElement(comp, q("ssd:Connectors"))
        for v in model.variables:
            if v.causality not in ("input", "output", "parameter") or v.kind not in KIND_TAG or v.array:
                continue
            c = ET.SubElement(conns, q("ssd:Connector"), {"name": v.name, "kind": v.causality})
            enum = _enumeration_type(md_vars.get(v.name), types)
            if enum is not None:
                items = tuple((it.name, int(it.value)) for it in enum.items)
                if enums.setdefault(enum.name, (items, fmu_path.name))[0] != items:
                    raise WorkbenchError(f"{scenario_file}: fmus.{spec.name}: enumeration type '{enum.name}' "
                                         f"with the items of {enums[enum.name][1]}, got other items in {fmu_path.name}")
                ET.SubElement(c, q("ssc:Integer"))  # as FMI accesses it; libcosim has no Enumeration connector
                continue
            attrib = {}
            if v.kind == "real" and v.unit and defined.get(v.unit) is not None:
                base = defined[v.unit]
                if v.unit in units and _base_key(units[v.unit][0]) != _base_key(base):
                    raise WorkbenchError(f"{scenario_file}: fmus.{spec.name}: unit '{v.unit}' as "
                                         f"{units[v.unit][1]} defines it, {fmu_path.name} defines it otherwise")
                units.setdefault(v.unit, (base, fmu_path.name))
                attrib["unit"] = v.unit
            ET.SubElement(c, q(f"ssc:{KIND_TAG[v.kind]}"), attrib)
        if not len(conns):  # likewise Connectors: one or more Connector, or no element
            comp.remove(conns)
        if params:
            pb = ET.SubElement(ET.SubElement(comp, q("ssd:ParameterBindings")), q("ssd:ParameterBinding"))
            pv = ET.SubElement(pb, q("ssd:ParameterValues"))
            pset = ET.SubElement(pv, q("ssv:ParameterSet"), {"version": "1.0", "name": f"{spec.name}-parameters"})
            plist = ET.SubElement(pset, q("ssv:Parameters"))
            for pname, value in params.items():
                v = model.variable(pname)
                e = ET.SubElement(plist, q("ssv:Parameter"), {"name": pname})
                enum = _enumeration_type(md_vars.get(pname), types)
                if enum is not None:
                    item = next((it.name for it in enum.items if int(it.value) == int(value)), None)
                    if item is None:
                        raise WorkbenchError(f"{scenario_file}: fmus.{spec.name}.parameters.{pname}: an item of "
                                             f"enumeration '{enum.name}' "
                                             f"({', '.join(f'{it.value} {it.name}' for it in enum.items)}), got {value!r}")
                    ET.SubElement(e, q("ssv:Integer"), {"value": str(int(value))})  # the item's value (see above)
                    continue
                if pname in own_files:
                    src = own_files[pname]
                    if spec.builtin:
                        inside = embedded[source][1]
                        rel = f"files/{len(inside)}_{src.name}"
                        inside[rel] = src
                        value, where = rel, "fmu"
                    else:
                        if src not in file_names:
                            file_names[src] = f"resources/files/{len(file_names)}_{src.name}"
                            members[file_names[src]] = src
                        value, where = file_names[src], "archive"
                    file_params.append((spec.name, pname, where))
                if v.kind == "real":
                    value = float(value)
                ET.SubElement(e, q(f"ssv:{KIND_TAG[v.kind]}"), {"value": _fmt(value)})
    # SSP 1.0 gives Connections one or more Connection: a scenario without any writes none
    cons = ET.SubElement(system, q("ssd:Connections")) if sc.connections else None
    for c in sc.connections:
        e = ET.SubElement(cons, q("ssd:Connection"), {"startElement": c.src_fmu, "startConnector": c.src_var,
                                                        "endElement": c.dst_fmu, "endConnector": c.dst_var})
        if c.gain != 1.0 or c.offset != 0.0:
            ET.SubElement(e, q("ssc:LinearTransformation"), {"factor": repr(c.gain), "offset": repr(c.offset)})
    if enums:
        en = ET.SubElement(root, q("ssd:Enumerations"))
        for name, (items, _) in sorted(enums.items()):
            t = ET.SubElement(en, q("ssc:Enumeration"), {"name": name})
            for item, value in items:
                ET.SubElement(t, q("ssc:Item"), {"name": item, "value": str(value)})
    if units:
        ue = ET.SubElement(root, q("ssd:Units"))
        for name, (base, _) in sorted(units.items()):
            u = ET.SubElement(ue, q("ssc:Unit"), {"name": name})
            ET.SubElement(u, q("ssc:BaseUnit"), _base_attributes(base))
    de = ET.SubElement(root, q("ssd:DefaultExperiment"), {"startTime": repr(sc.start), "stopTime": repr(sc.stop)})
    ann = ET.SubElement(ET.SubElement(de, q("ssd:Annotations")), q("ssc:Annotation"),
                        {"type": "com.opensimulationplatform"})
    ET.SubElement(ET.SubElement(ann, q("osp:Algorithm")), q("osp:FixedStepAlgorithm"), {"baseStepSize": repr(sc.step)})
    top = ET.SubElement(ET.SubElement(root, q("ssd:Annotations")), q("ssc:Annotation"), {"type": WB_ANNOTATION})
    wb = ET.SubElement(top, q("wb:Scenario"), {"algorithm": sc.algorithm, "seed": str(sc.seed), "step": repr(sc.step),
                                               "recordEvery": str(sc.record_every)})
    for r in sc.record:
        ET.SubElement(wb, q("wb:Record"), {"variable": r})
    if sc.metrics is not None:
        m = ET.SubElement(wb, q("wb:Metrics"))
        for ref, act in zip(sc.metrics.reference, sc.metrics.actual):
            ET.SubElement(m, q("wb:Pair"), {"reference": ref, "actual": act})
    for comp, pname, where in file_params:
        ET.SubElement(wb, q("wb:FileParameter"), {"component": comp, "parameter": pname, "in": where})
    ET.indent(root)
    ssd = b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8")

    fd, tmp = tempfile.mkstemp(prefix=".wb_ssp_", suffix=".ssp", dir=out.resolve().parent)
    os.close(fd)
    umask = os.umask(0o022)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)  # mkstemp's 0600 is for the temporary name; the archive gets the user's umask
    try:
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr("SystemStructure.ssd", ssd)
            for name, (fmu, files) in embedded.items():
                z.writestr(name, _with_resources(fmu, files))
            for name, src in members.items():
                if src.is_dir():
                    for f in sorted(src.rglob("*")):
                        if f.is_file():
                            z.write(f, f"{name}/{f.relative_to(src).as_posix()}")
                else:
                    z.write(src, name)
        os.replace(tmp, out)
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        raise WorkbenchError(f"{out}: -o: a writable output file ({exc.strerror})") from None
    return out


def _enumeration_type(variable, types: dict):
    """The enumeration type (fmpy SimpleType with items) of a model variable, or None."""
    if variable is None or variable.type != "Enumeration":
        return None
    t = variable.declaredType if variable.declaredType is not None else types.get(getattr(variable, "declaredType", None))
    return t if t is not None and t.items else None


_BASE_FIELDS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


def _base_key(base) -> tuple:
    return tuple(getattr(base, f, 0) for f in _BASE_FIELDS) + (float(base.factor), float(base.offset))


def _base_attributes(base) -> dict[str, str]:
    """``ssc:BaseUnit`` attributes: the non-zero SI exponents, and factor and offset when not 1 and 0."""
    out = {f: str(int(getattr(base, f))) for f in _BASE_FIELDS if getattr(base, f, 0)}
    if float(base.factor) != 1.0:
        out["factor"] = repr(float(base.factor))
    if float(base.offset) != 0.0:
        out["offset"] = repr(float(base.offset))
    return out


def _with_resources(fmu: Path, files: dict[str, Path]) -> bytes:
    """The FMU archive with ``files`` (resources-relative name -> file or folder) added to its resources."""
    buf = io.BytesIO()
    with zipfile.ZipFile(fmu) as zin, zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            zout.writestr(item, zin.read(item.filename))
        for rel, src in files.items():
            if src.is_dir():
                for f in sorted(src.rglob("*")):
                    if f.is_file():
                        zout.write(f, f"resources/{rel}/{f.relative_to(src).as_posix()}")
            else:
                zout.write(src, f"resources/{rel}")
    return buf.getvalue()


def _is_file_param(sc, fmu: str, pname: str) -> bool:
    """Whether a string parameter was given as ``file:`` (only those are packed; a plain string never is).

    The workbench's own FMUs' file parameters were checked at load to be files
    of the expected kind. For other FMUs, only a regular file in the folder of
    the scenario (or of a file it extends), or below it, is packed: an export
    never takes arbitrary files of the machine into an archive.
    """
    spec = sc.fmu(fmu)
    if pname not in spec.file_parameters:
        return False
    value = Path(dict(spec.parameters)[pname])
    if not spec.builtin and not any(value.is_relative_to(Path(f).resolve().parent) for f in sc.files):
        raise ScenarioError(f"{sc.path}: fmus.{fmu}.parameters.{pname}: a file inside the scenario's folder "
                            f"to pack into the archive, {value} is outside it")
    return True


