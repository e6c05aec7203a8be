"""SSP 1.0 import: ``workbench run X.ssp`` reads an SSP archive, folder or ``.ssd`` file into a Scenario.

:func:`load_ssp` reads an ``.ssp`` (extracted once into a bounded cache,
:func:`ssp_cache_dir`, keyed by the archive's hash; members are size-checked
before extraction, and a refused archive's extraction is removed), a folder holding ``SystemStructure.ssd``, or an
``.ssd`` file into a :class:`~workbench.cosim.scenario_types.Scenario`. A
connection to an undeclared component or connector, or an FMU missing from
the archive, is one :class:`~workbench.errors.ScenarioError` line. An SSD
without the workbench annotation runs Jacobi (the fixed-step scheme of other
SSP tools) and records every output.
"""

from __future__ import annotations

import hashlib
import math
import os
import shutil
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

from workbench.cosim.ssp_format import NS, WB_ANNOTATION, q
from workbench.cosim.scenario_types import (ALGORITHMS, MAX_STEPS, Connection, FMUSpec, Metrics, Scenario, n_steps,
                                            stop_problem)
from workbench.errors import ScenarioError

__all__ = ["load_ssp", "extract_ssp", "discard_extraction", "ssp_cache_dir", "MAX_MEMBER_BYTES", "MAX_TOTAL_BYTES", "MAX_MEMBERS",
           "SSP_CACHE_ENTRIES"]


#: Limits on an archive's members, checked before anything is extracted: a member's size and
#: the total, uncompressed (the workbench's own FMUs are 1-20 MB), and the number of members.
MAX_MEMBER_BYTES = 512 * 1024 * 1024
MAX_TOTAL_BYTES = 2 * 1024 * 1024 * 1024
MAX_MEMBERS = 20_000

#: How many extracted archives the cache keeps (the least recently used go first).
SSP_CACHE_ENTRIES = 8

#: Extractions this process made, by archive (resolved path) -> folder: a refused archive's is removed.
_FRESH: dict[str, Path] = {}


def discard_extraction(scenario) -> None:
    """Remove the cache entry this process extracted for ``scenario``'s archive (a run refused after loading it).

    A no-op for a scenario that is not an ``.ssp`` archive, or whose archive
    was already in the cache before this process.
    """
    path = getattr(scenario, "path", None)
    folder = _FRESH.pop(str(path), None) if path is not None else None
    if folder is not None:
        shutil.rmtree(folder, ignore_errors=True)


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
    import stat

    try:
        st = path.stat()
    except OSError as exc:
        raise ScenarioError(f"{path}: (file): an SSP archive that can be read ({exc.strerror})") from None
    if not stat.S_ISREG(st.st_mode):
        raise ScenarioError(f"{path}: (file): an SSP archive, this is not a regular file (a device, a FIFO?)")
    if st.st_size > MAX_TOTAL_BYTES:
        raise ScenarioError(f"{path}: (file): an SSP archive of at most {MAX_TOTAL_BYTES} bytes, it has {st.st_size}")
    h = hashlib.sha256()
    try:
        with open(path, "rb") as fh:
            for chunk in iter(lambda: fh.read(1 << 20), b""):
                h.update(chunk)
    except OSError as exc:
        raise ScenarioError(f"{path}: (file): an SSP archive that can be read ({exc.strerror})") from None
    digest = h.hexdigest()[:16]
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
        _FRESH[str(path.resolve())] = dest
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
    workbench.cosim.scenario_types.Scenario
        With absolute FMU paths (in the extracted archive) and file parameters
        resolved to absolute paths.

    Raises
    ------
    ScenarioError
        One line naming the file, the element and what was expected.
    """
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
            _FRESH.pop(str(path), None)
            raise
    return _load_ssd(path, root_dir, ssd)


def _load_ssd(path: Path, root_dir: Path, ssd: Path):
    if not ssd.is_file():
        raise ScenarioError(f"{path}: SystemStructure.ssd: an SSP with a SystemStructure.ssd")
    try:
        root = ET.parse(ssd).getroot()
    except ET.ParseError as exc:
        raise ScenarioError(f"{path}: SystemStructure.ssd: valid XML ({exc})") from None
    if root.tag != q("ssd:SystemStructureDescription"):
        raise ScenarioError(f"{path}: SystemStructure.ssd: an ssd:SystemStructureDescription root element")
    system = root.find("ssd:System", NS)
    if system is None:
        raise ScenarioError(f"{path}: System: an ssd:System element")
    # a label: a folder name is derived from it where one is needed (workbench.output_dirs.folder_name)
    name = root.get("name") or system.get("name") or path.stem
    from workbench.inputs import check_label

    problem = check_label(name)
    if problem:
        raise ScenarioError(f"{path}: SystemStructure.ssd: name: {problem}")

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
    if n_steps(start, stop, step) > MAX_STEPS:
        raise ScenarioError(f"{path}: DefaultExperiment: at most {MAX_STEPS:.0e} communication steps, "
                            f"(stop - start) / step = {(stop - start) / step:.4g}")
    if (problem := stop_problem(start, stop, step)) is not None:
        raise ScenarioError(f"{path}: DefaultExperiment.stopTime: {problem}")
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
