"""SSP 1.0 export and import of scenarios: ``workbench export ssp`` and ``workbench run X.ssp``.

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
* Enumerations are exported as enumerations: an ``ssc:Enumeration``
  connector naming a type defined in ``ssd:Enumerations`` (the FMU's items),
  and a parameter value as ``ssv:Enumeration`` with the item's name; the
  importer maps it back to the item's value. A value that is no item of its
  type is refused in one line.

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

:func:`load_ssp` reads an ``.ssp`` (extracted once into a bounded cache,
:func:`ssp_cache_dir`, keyed by the archive's hash; members are size-checked
before extraction, and a refused archive's extraction is removed), a folder holding ``SystemStructure.ssd``, or an
``.ssd`` file into a :class:`~workbench.cosim.scenario.Scenario`. A
connection to an undeclared component or connector, or an FMU missing from
the archive, is one :class:`~workbench.errors.ScenarioError` line. An SSD
without the workbench annotation runs Jacobi (the fixed-step scheme of other
SSP tools) and records every output.
"""

from __future__ import annotations

import hashlib
import io
import math
import os
import shutil
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

from workbench.errors import ScenarioError, WorkbenchError

__all__ = ["NS", "WB_ANNOTATION", "export_ssp", "load_ssp", "extract_ssp", "ssp_cache_dir", "MAX_MEMBER_BYTES",
           "MAX_TOTAL_BYTES", "MAX_MEMBERS", "SSP_CACHE_ENTRIES"]

#: XML namespaces of SSP 1.0, the OSP annotations and the workbench's annotation.
NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
    "wb": "https://github.com/3prs-workbench/ssp-annotation",
}
#: Type of the workbench's annotation.
WB_ANNOTATION = "org.3prs-workbench.scenario"

for _p, _u in NS.items():
    ET.register_namespace(_p, _u)


def _q(tag: str) -> str:
    p, _, t = tag.partition(":")
    return f"{{{NS[p]}}}{t}"


_KIND_TAG = {"real": "Real", "integer": "Integer", "boolean": "Boolean", "string": "String"}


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
    from workbench.cosim.master import MasterOptions, derived_seed, read_models, resolve_fmu_paths
    from workbench.cosim.scenario import check_against_models, load_scenario

    out = Path(output)
    if out.suffix != ".ssp":
        raise WorkbenchError(f"{out}: -o: an output file name ending in .ssp")
    if not out.resolve().parent.is_dir() or out.is_dir():
        raise WorkbenchError(f"{out}: -o: a writable output file in an existing folder")
    sc = load_scenario(scenario_file)
    paths = resolve_fmu_paths(sc, MasterOptions(fmu_dir=Path(fmu_dir) if fmu_dir else None))
    models = read_models(sc, paths)
    check_against_models(sc, models)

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

    root = ET.Element(_q("ssd:SystemStructureDescription"), {"name": sc.name, "version": "1.0"})
    system = ET.SubElement(root, _q("ssd:System"), {"name": sc.name})
    elements = ET.SubElement(system, _q("ssd:Elements"))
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
        comp = ET.SubElement(elements, _q("ssd:Component"), {
            "name": spec.name, "source": source, "type": "application/x-fmu-sharedlibrary"})
        conns = ET.SubElement(comp, _q("ssd:Connectors"))
        for v in model.variables:
            if v.causality not in ("input", "output", "parameter") or v.kind not in _KIND_TAG:
                continue
            c = ET.SubElement(conns, _q("ssd:Connector"), {"name": v.name, "kind": v.causality})
            enum = _enumeration_type(md_vars.get(v.name), types)
            if enum is not None:
                items = tuple((it.name, int(it.value)) for it in enum.items)
                if enums.setdefault(enum.name, (items, fmu_path.name))[0] != items:
                    raise WorkbenchError(f"{scenario_file}: fmus.{spec.name}: enumeration type '{enum.name}' "
                                         f"with the items of {enums[enum.name][1]}, got other items in {fmu_path.name}")
                ET.SubElement(c, _q("ssc:Enumeration"), {"name": enum.name})
                continue
            attrib = {}
            if v.kind == "real" and v.unit and defined.get(v.unit) is not None:
                base = defined[v.unit]
                if v.unit in units and _base_key(units[v.unit][0]) != _base_key(base):
                    raise WorkbenchError(f"{scenario_file}: fmus.{spec.name}: unit '{v.unit}' as "
                                         f"{units[v.unit][1]} defines it, {fmu_path.name} defines it otherwise")
                units.setdefault(v.unit, (base, fmu_path.name))
                attrib["unit"] = v.unit
            ET.SubElement(c, _q(f"ssc:{_KIND_TAG[v.kind]}"), attrib)
        if params:
            pb = ET.SubElement(ET.SubElement(comp, _q("ssd:ParameterBindings")), _q("ssd:ParameterBinding"))
            pv = ET.SubElement(pb, _q("ssd:ParameterValues"))
            pset = ET.SubElement(pv, _q("ssv:ParameterSet"), {"version": "1.0", "name": f"{spec.name}-parameters"})
            plist = ET.SubElement(pset, _q("ssv:Parameters"))
            for pname, value in params.items():
                v = model.variable(pname)
                e = ET.SubElement(plist, _q("ssv:Parameter"), {"name": pname})
                enum = _enumeration_type(md_vars.get(pname), types)
                if enum is not None:
                    item = next((it.name for it in enum.items if int(it.value) == int(value)), None)
                    if item is None:
                        raise WorkbenchError(f"{scenario_file}: fmus.{spec.name}.parameters.{pname}: an item of "
                                             f"enumeration '{enum.name}' "
                                             f"({', '.join(f'{it.value} {it.name}' for it in enum.items)}), got {value!r}")
                    ET.SubElement(e, _q("ssv:Enumeration"), {"value": item, "name": enum.name})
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
                ET.SubElement(e, _q(f"ssv:{_KIND_TAG[v.kind]}"), {"value": _fmt(value)})
    cons = ET.SubElement(system, _q("ssd:Connections"))
    for c in sc.connections:
        e = ET.SubElement(cons, _q("ssd:Connection"), {"startElement": c.src_fmu, "startConnector": c.src_var,
                                                        "endElement": c.dst_fmu, "endConnector": c.dst_var})
        if c.gain != 1.0 or c.offset != 0.0:
            ET.SubElement(e, _q("ssc:LinearTransformation"), {"factor": repr(c.gain), "offset": repr(c.offset)})
    if enums:
        en = ET.SubElement(root, _q("ssd:Enumerations"))
        for name, (items, _) in sorted(enums.items()):
            t = ET.SubElement(en, _q("ssc:Enumeration"), {"name": name})
            for item, value in items:
                ET.SubElement(t, _q("ssc:Item"), {"name": item, "value": str(value)})
    if units:
        ue = ET.SubElement(root, _q("ssd:Units"))
        for name, (base, _) in sorted(units.items()):
            u = ET.SubElement(ue, _q("ssc:Unit"), {"name": name})
            ET.SubElement(u, _q("ssc:BaseUnit"), _base_attributes(base))
    de = ET.SubElement(root, _q("ssd:DefaultExperiment"), {"startTime": repr(sc.start), "stopTime": repr(sc.stop)})
    ann = ET.SubElement(ET.SubElement(de, _q("ssd:Annotations")), _q("ssc:Annotation"),
                        {"type": "com.opensimulationplatform"})
    ET.SubElement(ET.SubElement(ann, _q("osp:Algorithm")), _q("osp:FixedStepAlgorithm"), {"baseStepSize": repr(sc.step)})
    top = ET.SubElement(ET.SubElement(root, _q("ssd:Annotations")), _q("ssc:Annotation"), {"type": WB_ANNOTATION})
    wb = ET.SubElement(top, _q("wb:Scenario"), {"algorithm": sc.algorithm, "seed": str(sc.seed), "step": repr(sc.step),
                                               "recordEvery": str(sc.record_every)})
    for r in sc.record:
        ET.SubElement(wb, _q("wb:Record"), {"variable": r})
    if sc.metrics is not None:
        m = ET.SubElement(wb, _q("wb:Metrics"))
        for ref, act in zip(sc.metrics.reference, sc.metrics.actual):
            ET.SubElement(m, _q("wb:Pair"), {"reference": ref, "actual": act})
    for comp, pname, where in file_params:
        ET.SubElement(wb, _q("wb:FileParameter"), {"component": comp, "parameter": pname, "in": where})
    ET.indent(root)
    ssd = b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8")

    fd, tmp = tempfile.mkstemp(prefix=".wb_ssp_", suffix=".ssp", dir=out.resolve().parent)
    os.close(fd)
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


# -- import ------------------------------------------------------------------------------


#: Limits on an archive's members, checked before anything is extracted: a member's size and
#: the total, uncompressed (the workbench's own FMUs are 1-20 MB), and the number of members.
MAX_MEMBER_BYTES = 512 * 1024 * 1024
MAX_TOTAL_BYTES = 2 * 1024 * 1024 * 1024
MAX_MEMBERS = 20_000

#: How many extracted archives the cache keeps (the least recently used go first).
SSP_CACHE_ENTRIES = 8


def ssp_cache_dir() -> Path:
    """Where extracted archives are kept: ``$WORKBENCH_CACHE/ssp``, else ``$XDG_CACHE_HOME/workbench-3prs/ssp``
    (``~/.cache`` by default); at most :data:`SSP_CACHE_ENTRIES` of them."""
    base = os.environ.get("WORKBENCH_CACHE")
    if base:
        return Path(base) / "ssp"
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path(os.path.expanduser("~")) / ".cache") / "workbench-3prs" / "ssp"


def _check_members(path: Path, z: zipfile.ZipFile) -> None:
    infos = z.infolist()
    if len(infos) > MAX_MEMBERS:
        raise ScenarioError(f"{path}: (file): an SSP archive of at most {MAX_MEMBERS} members, it has {len(infos)}")
    total = 0
    for info in infos:
        if info.file_size > MAX_MEMBER_BYTES:
            raise ScenarioError(f"{path}: {info.filename}: a member of at most {MAX_MEMBER_BYTES} bytes "
                                f"uncompressed, it declares {info.file_size}")
        total += info.file_size
    if total > MAX_TOTAL_BYTES:
        raise ScenarioError(f"{path}: (file): an SSP archive of at most {MAX_TOTAL_BYTES} bytes uncompressed, "
                            f"its members declare {total}")


def _prune_cache(cache: Path, keep: Path) -> None:
    entries = sorted((p for p in cache.iterdir() if p.is_dir() and p.name.startswith("wb_ssp_") and p != keep),
                     key=lambda p: p.stat().st_mtime, reverse=True)
    for old in entries[SSP_CACHE_ENTRIES - 1:]:
        shutil.rmtree(old, ignore_errors=True)


def extract_ssp(path: str | Path) -> Path:
    """Extract an ``.ssp`` archive once into the cache (:func:`ssp_cache_dir`), keyed by its hash; return the folder.

    Members are checked before anything is written: each within
    :data:`MAX_MEMBER_BYTES`, all within :data:`MAX_TOTAL_BYTES`, every path
    inside the archive.
    """
    path = Path(path)
    digest = hashlib.sha256(path.read_bytes()).hexdigest()[:16]
    cache = ssp_cache_dir()
    dest = cache / f"wb_ssp_{digest}"
    if (dest / "SystemStructure.ssd").is_file():
        os.utime(dest)
        return dest
    try:
        zf = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError):
        raise ScenarioError(f"{path}: (file): an SSP archive (a zip file)") from None
    with zf as z:
        _check_members(path, z)
        cache.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".wb_ssp_{digest}_", dir=cache))
        try:
            for n in z.namelist():
                target = (tmp / n).resolve()
                if not target.is_relative_to(tmp.resolve()):
                    raise ScenarioError(f"{path}: {n}: archive members inside the archive")
            z.extractall(tmp)
        except (ScenarioError, zipfile.BadZipFile, OSError, EOFError) as exc:
            shutil.rmtree(tmp, ignore_errors=True)
            if isinstance(exc, ScenarioError):
                raise
            raise ScenarioError(f"{path}: (file): an SSP archive that extracts ({_short(exc)})") from None
    if not (tmp / "SystemStructure.ssd").is_file():
        shutil.rmtree(tmp, ignore_errors=True)
        raise ScenarioError(f"{path}: SystemStructure.ssd: an SSP archive with a SystemStructure.ssd at its root")
    try:
        os.replace(tmp, dest)
    except OSError:  # extracted concurrently by another process
        shutil.rmtree(tmp, ignore_errors=True)
    _prune_cache(cache, dest)
    return dest


def _short(exc: BaseException) -> str:
    return str(exc).splitlines()[0] if str(exc) else type(exc).__name__


def _float_attr(e, name: str, where: str, file: Path, default: float | None = None) -> float:
    text = e.get(name) if e is not None else None
    if text is None:
        if default is None:
            raise ScenarioError(f"{file}: {where}.{name}: a number (attribute is missing)")
        return default
    try:
        x = float(text)
    except ValueError:
        raise ScenarioError(f"{file}: {where}.{name}: a number, got {text!r}") from None
    if not math.isfinite(x):
        raise ScenarioError(f"{file}: {where}.{name}: a finite number, got {text!r}")
    return x


def _enumerations(root) -> dict[str, dict[str, int]]:
    """``ssd:Enumerations``: type name -> {item name: value}."""
    out: dict[str, dict[str, int]] = {}
    for t in root.findall("ssd:Enumerations/ssc:Enumeration", NS):
        out[t.get("name")] = {it.get("name"): int(it.get("value")) for it in t.findall("ssc:Item", NS)}
    return out


def _parameters(comp, root_dir: Path, file: Path, where: str,
                enumerations: dict[str, dict[str, int]] | None = None) -> list[tuple[str, object]]:
    enumerations = enumerations or {}
    connector_enum = {c.get("name"): c.find("ssc:Enumeration", NS).get("name")
                      for c in comp.findall("ssd:Connectors/ssd:Connector", NS) if c.find("ssc:Enumeration", NS) is not None}
    out: list[tuple[str, object]] = []
    for k, pb in enumerate(comp.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS)):
        src = pb.get("source")
        if src is not None:
            ssv = root_dir / src
            if not ssv.is_file():
                raise ScenarioError(f"{file}: {where}.ParameterBinding[{k}].source: an existing .ssv file, "
                                    f"{src} is missing")
            try:
                pset = ET.parse(ssv).getroot()
            except ET.ParseError as exc:
                raise ScenarioError(f"{file}: {src}: a valid parameter-values file ({exc})") from None
        else:
            pset = pb.find("ssd:ParameterValues/ssv:ParameterSet", NS)
            if pset is None:
                continue
        for p in pset.findall("ssv:Parameters/ssv:Parameter", NS):
            name = p.get("name")
            en = p.find("ssv:Enumeration", NS)
            if en is not None:
                type_name = en.get("name") or connector_enum.get(name)
                items = enumerations.get(type_name)
                if items is None or en.get("value") not in items:
                    known = ", ".join(items) if items else "none defined in ssd:Enumerations"
                    raise ScenarioError(f"{file}: {where}.parameters.{name}: an item of enumeration "
                                        f"{type_name!r} ({known}), got {en.get('value')!r}")
                out.append((name, items[en.get("value")]))
                continue
            for tag in ("Real", "Integer", "Boolean", "String"):
                e = p.find(f"ssv:{tag}", NS)
                if e is None:
                    continue
                text = e.get("value", "")
                try:
                    value = {"Real": float, "Integer": int, "String": str,
                             "Boolean": lambda s: {"true": True, "false": False, "1": True, "0": False}[s]}[tag](text)
                except (ValueError, KeyError):
                    raise ScenarioError(f"{file}: {where}.parameters.{name}: {'an' if tag == 'Integer' else 'a'} {tag} value, got {text!r}") from None
                out.append((name, value))
                break
            else:
                raise ScenarioError(f"{file}: {where}.parameters.{name}: a Real, Integer, Boolean or String value")
    return out


def load_ssp(path: str | Path):
    """Read an SSP archive, an extracted SSP folder or an ``.ssd`` file into a Scenario.

    Returns
    -------
    workbench.cosim.scenario.Scenario
        With absolute FMU paths (in the extracted archive) and file parameters
        resolved to absolute paths.

    Raises
    ------
    ScenarioError
        One line naming the file, the element and what was expected.
    """
    from workbench.cosim.scenario import ALGORITHMS, Connection, FMUSpec, Metrics, Scenario, n_steps

    path = Path(path).resolve()
    if not path.exists():
        raise ScenarioError(f"{path}: SSP file not found; expected an .ssp archive, an SSP folder or an .ssd file")
    if path.is_dir():
        root_dir, ssd = path, path / "SystemStructure.ssd"
    elif path.suffix == ".ssd":
        root_dir, ssd = path.parent, path
    else:
        root_dir = extract_ssp(path)
        try:
            return _load_ssd(path, root_dir, root_dir / "SystemStructure.ssd")
        except ScenarioError:
            shutil.rmtree(root_dir, ignore_errors=True)  # a refused archive leaves nothing behind
            raise
    return _load_ssd(path, root_dir, ssd)


def _load_ssd(path: Path, root_dir: Path, ssd: Path):
    from workbench.cosim.scenario import ALGORITHMS, Connection, FMUSpec, Metrics, Scenario, n_steps

    if not ssd.is_file():
        raise ScenarioError(f"{path}: SystemStructure.ssd: an SSP with a SystemStructure.ssd")
    try:
        root = ET.parse(ssd).getroot()
    except ET.ParseError as exc:
        raise ScenarioError(f"{path}: SystemStructure.ssd: valid XML ({exc})") from None
    if root.tag != _q("ssd:SystemStructureDescription"):
        raise ScenarioError(f"{path}: SystemStructure.ssd: an ssd:SystemStructureDescription root element")
    system = root.find("ssd:System", NS)
    if system is None:
        raise ScenarioError(f"{path}: System: an ssd:System element")
    name = root.get("name") or system.get("name") or path.stem

    wb = root.find(f"ssd:Annotations/ssc:Annotation[@type='{WB_ANNOTATION}']/wb:Scenario", NS)
    de = root.find("ssd:DefaultExperiment", NS)
    start = _float_attr(de, "startTime", "DefaultExperiment", path, 0.0)
    if de is None or de.get("stopTime") is None:
        raise ScenarioError(f"{path}: DefaultExperiment.stopTime: a stop time (attribute is missing)")
    stop = _float_attr(de, "stopTime", "DefaultExperiment", path)
    fixed = de.find("ssd:Annotations/ssc:Annotation/osp:Algorithm/osp:FixedStepAlgorithm", NS)
    if wb is not None and wb.get("step") is not None:
        step = _float_attr(wb, "step", "Annotations.wb:Scenario", path)
    elif fixed is not None:
        step = _float_attr(fixed, "baseStepSize", "DefaultExperiment.osp:FixedStepAlgorithm", path)
    else:
        raise ScenarioError(f"{path}: DefaultExperiment: a communication step "
                            "(osp:FixedStepAlgorithm baseStepSize annotation)")
    if step <= 0 or stop <= start or n_steps(start, stop, step) < 1:
        raise ScenarioError(f"{path}: DefaultExperiment: start < stop and a step in (0, stop - start], "
                            f"got start {start:g}, stop {stop:g}, step {step:g}")
    algorithm = wb.get("algorithm", "jacobi") if wb is not None else "jacobi"
    if algorithm not in ALGORITHMS:
        raise ScenarioError(f"{path}: Annotations.wb:Scenario.algorithm: one of {', '.join(ALGORITHMS)}, got {algorithm!r}")
    try:
        seed = int(wb.get("seed", "0")) if wb is not None else 0
        record_every = int(wb.get("recordEvery", "1")) if wb is not None else 1
    except ValueError:
        raise ScenarioError(f"{path}: Annotations.wb:Scenario: integer seed and recordEvery") from None
    file_params = ({(e.get("component"), e.get("parameter")): e.get("in", "archive")
                    for e in wb.findall("wb:FileParameter", NS)} if wb is not None else {})
    enumerations = _enumerations(root)

    fmus, connectors = [], {}
    for i, comp in enumerate(system.findall("ssd:Elements/ssd:Component", NS)):
        cname = comp.get("name")
        where = f"Elements.Component[{i}]"
        if not cname or not cname.isidentifier():
            raise ScenarioError(f"{path}: {where}.name: a component name made of letters, digits and underscores, "
                                f"got {cname!r}")
        where = f"Elements.Component[{cname}]"
        if any(f.name == cname for f in fmus):
            raise ScenarioError(f"{path}: {where}.name: unique component names, {cname!r} appears twice")
        source = comp.get("source")
        if not source:
            raise ScenarioError(f"{path}: {where}.source: the FMU's path in the archive (attribute is missing)")
        fmu = (root_dir / source).resolve()
        if not fmu.is_relative_to(root_dir.resolve()):
            raise ScenarioError(f"{path}: {where}.source: an FMU inside the archive, {source} is outside it")
        if not fmu.is_file():
            raise ScenarioError(f"{path}: {where}.source: an FMU inside the archive, {source} is missing")
        connectors[cname] = {c.get("name") for c in comp.findall("ssd:Connectors/ssd:Connector", NS)}
        params = []
        for pname, value in _parameters(comp, root_dir, path, where, enumerations):
            kind = file_params.get((cname, pname))
            if kind == "fmu":  # inside the component's FMU, which resolves it in its own resources
                inside = f"resources/{value}"
                with zipfile.ZipFile(fmu) as z:
                    names = z.namelist()
                if inside not in names and not any(n.startswith(inside + "/") for n in names):
                    raise ScenarioError(f"{path}: {where}.parameters.{pname}: a file inside {source}, "
                                        f"{inside} is missing")
            elif kind is not None:
                f = (root_dir / str(value)).resolve()
                if not f.is_relative_to(root_dir.resolve()):
                    raise ScenarioError(f"{path}: {where}.parameters.{pname}: a file inside the archive, "
                                        f"{value} is outside it")
                if not f.exists():
                    raise ScenarioError(f"{path}: {where}.parameters.{pname}: a file inside the archive, "
                                        f"{value} is missing")
                value = str(f)
            params.append((pname, value))
        fmus.append(FMUSpec(cname, str(fmu), False, tuple(params), float(i),
                            tuple(p for c, p in file_params if c == cname)))
    if not fmus:
        raise ScenarioError(f"{path}: Elements: at least one ssd:Component")

    conns = []
    for k, c in enumerate(system.findall("ssd:Connections/ssd:Connection", NS)):
        key = f"Connections.Connection[{k}]"
        ends = []
        for side in ("start", "end"):
            el, co = c.get(f"{side}Element"), c.get(f"{side}Connector")
            if el is None or el not in connectors:
                raise ScenarioError(f"{path}: {key}.{side}Element: a declared component "
                                    f"({', '.join(sorted(connectors))}), got {el!r}")
            if co is None or (connectors[el] and co not in connectors[el]):
                raise ScenarioError(f"{path}: {key}.{side}Connector: a connector of component '{el}', got {co!r}")
            ends.append((el, co))
        lt = c.find("ssc:LinearTransformation", NS)
        gain = _float_attr(lt, "factor", f"{key}.LinearTransformation", path, 1.0) if lt is not None else 1.0
        offset = _float_attr(lt, "offset", f"{key}.LinearTransformation", path, 0.0) if lt is not None else 0.0
        conns.append(Connection(ends[0][0], ends[0][1], ends[1][0], ends[1][1], gain, offset, key))

    names = {f.name for f in fmus}

    def ref(text: str | None, where: str) -> str:
        fmu, _, var = (text or "").partition(".")
        if fmu not in names or not var:
            raise ScenarioError(f"{path}: {where}: 'component.variable' of a declared component, got {text!r}")
        return text

    if wb is not None and wb.findall("wb:Record", NS):
        record = tuple(ref(e.get("variable"), "Annotations.wb:Record") for e in wb.findall("wb:Record", NS))
    else:
        record = tuple(f"{f.name}.*" for f in fmus)
    metrics = None
    pairs = wb.findall("wb:Metrics/wb:Pair", NS) if wb is not None else []
    if pairs:
        metrics = Metrics(tuple(ref(p.get("reference"), "Annotations.wb:Metrics") for p in pairs),
                          tuple(ref(p.get("actual"), "Annotations.wb:Metrics") for p in pairs))
    return Scenario(path=path, name=name, start=start, stop=stop, step=step, algorithm=algorithm, seed=seed,
                    fmus=tuple(fmus), connections=tuple(conns), record=record, record_every=max(1, record_every),
                    metrics=metrics, files=(ssd,))
