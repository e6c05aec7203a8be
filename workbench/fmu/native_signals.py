"""Native trajectory and sensor FMUs: the Python FMUs' arithmetic as compiled C, bit for bit, no Python at run time.

* :func:`build_native_trajectory` generates, for one trajectory file, an FMI 2.0
  co-simulation FMU whose series is :meth:`~workbench.robot.trajectory.FourierTrajectory.program`
  rendered as C: the program the Python trajectory FMU compiles to Python,
  so the two give the same floats (the same IEEE operations in the same
  order; ``sin`` and ``cos`` of the same C math library). The FMU refuses a
  ``trajectory_file`` whose bytes are not those it was generated from.
* :func:`build_native_sensor` builds the sensor FMU in C (``native_sensor.c``):
  numpy's SeedSequence and PCG64 written out in C, and numpy's own normal
  sampler linked from the static library numpy ships
  (``numpy/random/lib/libnpyrandom.a``), so the noise is numpy's stream.
  The generator is reproduced rather than its numbers precomputed per seed:
  a run's length, and so the number of draws, is not known when the FMU is
  built.

Both have the Python FMU's model description (the same variables, value
references, start values, units and model structure: it is read from the
Python FMU's slave class and only its ``CoSimulation`` element and GUID are
rewritten), so one replaces the other in a scenario. The C is in
``native_trajectory.c``, ``native_sensor.c`` and ``native_signals_fmi2.c``
next to this file; only the small headers of per-FMU constants are written
here. FMUs are kept in :func:`native_cache_dir` under a name derived from a
hash of everything they are built from, so a second call (another worker,
another run) reuses them.

:func:`native_available` says whether a C compiler (``$CC``, else ``cc``)
is there; without one the Python FMUs run (the caller says so).
"""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import subprocess
import tempfile
import uuid
import zipfile
from functools import lru_cache
from pathlib import Path
from xml.etree import ElementTree

from workbench.errors import FMUError
from workbench.fmu.structure import GUID_NAMESPACE

__all__ = ["native_compiler", "native_available", "native_cache_dir", "sensor_library", "build_native_trajectory",
           "build_native_sensor", "build_native_all", "NATIVE_KINDS"]

_HERE = Path(__file__).resolve().parent
_FLAGS = ("-O2", "-std=c99", "-fPIC", "-shared", "-ffp-contract=off", "-fno-fast-math")

#: Workbench FMUs that have a native form built here (the controller's is :mod:`workbench.fmu.native_build`).
NATIVE_KINDS = ("trajectory", "sensor")


def native_compiler() -> str | None:
    """The C compiler the native FMUs are built with (``$CC``, else ``cc``), or None when there is none."""
    return shutil.which(os.environ.get("CC", "cc"))


def native_available() -> bool:
    """Whether native FMUs can be built here (a C compiler is on the PATH)."""
    return native_compiler() is not None


def sensor_library() -> tuple[Path, Path] | None:
    """numpy's random headers folder and static library (``libnpyrandom.a``), or None when numpy lacks them."""
    import numpy as np

    root = Path(np.__file__).resolve().parent
    lib = root / "random" / "lib" / "libnpyrandom.a"
    include = Path(np.get_include())
    if lib.is_file() and (include / "numpy" / "random" / "bitgen.h").is_file():
        return include, lib
    return None


def native_cache_dir() -> Path:
    """Where native FMUs are kept: ``$WORKBENCH_CACHE/native-fmus``, else ``~/.cache/workbench-3prs/native-fmus``."""
    base = os.environ.get("WORKBENCH_CACHE")
    if base:
        return Path(base) / "native-fmus"
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path(os.path.expanduser("~")) / ".cache") / "workbench-3prs" / "native-fmus"


@lru_cache(maxsize=None)
def _python_description(kind: str) -> str:
    """The model description the Python FMU ``kind`` has, from its slave class (no FMU is built)."""
    import importlib

    from pythonfmu import Fmi2Slave

    from workbench.fmu.builder import REGISTRY

    module = importlib.import_module(f"workbench.fmu.{REGISTRY[kind].script.stem}")
    cls = next(c for c in vars(module).values()
               if isinstance(c, type) and issubclass(c, Fmi2Slave) and c.__module__ == module.__name__)
    return ElementTree.tostring(cls(instance_name="description").to_xml(), encoding="unicode")


def _native_description(md: str, identifier: str, guid: str, what: str) -> str:
    md = re.sub(r'guid="[^"]*"', f'guid="{guid}"', md, count=1)
    md = re.sub(r'generationTool="[^"]*"', 'generationTool="3-PRS workbench (native C)"', md, count=1)
    md = re.sub(r'description="[^"]*"', f'description="{what}"', md, count=1)
    cosim = (f'<CoSimulation modelIdentifier="{identifier}" needsExecutionTool="false" '
             'canHandleVariableCommunicationStepSize="true" canInterpolateInputs="false" '
             'canBeInstantiatedOnlyOncePerProcess="false" canGetAndSetFMUstate="false" '
             'canSerializeFMUstate="false" canNotUseMemoryManagementFunctions="true"/>')
    return re.sub(r"<CoSimulation\b[^>]*/>", cosim, md, count=1)


def _value_references(md: str) -> dict[str, int]:
    root = ElementTree.fromstring(md)
    return {v.get("name"): int(v.get("valueReference")) for v in root.iter("ScalarVariable")}


def _fmi3_description(md2: str, identifier: str, token: str, description: str, vr_time: int) -> str:
    """The FMI 3.0 model description of the same variables (Float64/Int32/String, the same value references)."""
    from xml.etree.ElementTree import Element, SubElement

    root = ElementTree.fromstring(md2)
    keep = ("modelName", "author", "variableNamingConvention")
    out = Element("fmiModelDescription", {"fmiVersion": "3.0", **{k: root.get(k) for k in keep if root.get(k)},
                                          "description": description, "instantiationToken": token,
                                          "generationTool": "3-PRS workbench (native C)"})
    SubElement(out, "CoSimulation", {"modelIdentifier": identifier, "canHandleVariableCommunicationStepSize": "true",
                                     "canGetAndSetFMUState": "false", "canSerializeFMUState": "false",
                                     "canBeInstantiatedOnlyOncePerProcess": "false"})
    units = root.find("UnitDefinitions")
    if units is not None:
        out.append(units)
    cats = SubElement(out, "LogCategories")
    SubElement(cats, "Category", {"name": "logStatusError", "description": "Log messages with fmi3Error status."})
    mv = SubElement(out, "ModelVariables")
    SubElement(mv, "Float64", {"name": "time", "valueReference": str(vr_time), "causality": "independent",
                               "variability": "continuous", "description": "simulation time"})
    index_vr = {}
    for k, sv in enumerate(root.iter("ScalarVariable"), start=1):
        index_vr[k] = sv.get("valueReference")
        typ = sv[0]
        tag = {"Real": "Float64", "Integer": "Int32", "String": "String", "Boolean": "Boolean"}[typ.tag]
        attrs = {a: sv.get(a) for a in ("name", "valueReference", "description", "causality", "variability", "initial")
                 if sv.get(a) is not None}
        if tag == "String":
            el = SubElement(mv, "String", attrs)
            if typ.get("start") is not None:
                SubElement(el, "Start", {"value": typ.get("start")})
            continue
        for a in ("start", "unit"):
            if typ.get(a) is not None:
                attrs[a] = typ.get(a)
        SubElement(mv, tag, attrs)
    ms = SubElement(out, "ModelStructure")
    structure = root.find("ModelStructure")
    for kind2, kind3 in (("Outputs", "Output"), ("InitialUnknowns", "InitialUnknown")):
        node = structure.find(kind2) if structure is not None else None
        for u in (node if node is not None else ()):
            attrs = {"valueReference": index_vr[int(u.get("index"))]}
            deps = u.get("dependencies")
            if deps is not None:
                attrs["dependencies"] = " ".join(index_vr[int(d)] for d in deps.split())
            SubElement(ms, kind3, attrs)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ElementTree.tostring(out, encoding="unicode")


def _c_array(values) -> str:
    return "{" + ", ".join(str(v) for v in values) + "}"


def _compile_fmu(target: Path, identifier: str, sources: list[Path], header_name: str, header: str, md: str,
                 include: list[Path] = (), libraries: list[Path] = (), fmi_version: int = 2) -> Path:
    import fmpy

    cc = native_compiler()
    if cc is None:
        raise FMUError(f"native {identifier}: no C compiler ({os.environ.get('CC', 'cc')!r} is not on PATH)")
    target.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=f"wb_native_{identifier}_", dir=target.parent) as tmp:
        tmp = Path(tmp)
        (tmp / header_name).write_text(header)
        lib = tmp / f"{identifier}.so"
        cmd = [cc, *_FLAGS, "-I", str(tmp), "-I", str(_HERE), "-I", str(Path(fmpy.__file__).parent / "c-code"),
               *(f"-I{p}" for p in include), "-o", str(lib), *map(str, sources), *map(str, libraries), "-lm"]
        run = subprocess.run(cmd, capture_output=True, text=True)
        if run.returncode != 0:
            lines = run.stderr.strip().splitlines()
            raise FMUError(f"native {identifier}: {cc} failed: {lines[-1] if lines else run.returncode}")
        part = tmp / target.name
        with zipfile.ZipFile(part, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr("modelDescription.xml", md)
            z.write(lib, f"binaries/{fmpy.platform if fmi_version == 2 else fmpy.platform_tuple}/{identifier}.so")
            z.writestr(f"sources/{header_name}", header)
            for src in [*sources, _HERE / "native_signals.h"]:
                z.write(src, f"sources/{src.name}")
        os.replace(part, target)  # atomic: parallel workers see a whole FMU or none
    return target


def _digest(*parts: str | bytes) -> str:
    h = hashlib.sha256()
    for p in parts:
        h.update(p.encode() if isinstance(p, str) else p)
        h.update(b"\0")
    return h.hexdigest()


def build_native_trajectory(trajectory_file: str | os.PathLike, cache_dir: str | os.PathLike | None = None,
                            fmi_version: int = 2) -> Path:
    """The native trajectory FMU of one trajectory file (built when missing), in ``cache_dir``.

    Parameters
    ----------
    trajectory_file : path-like
        The trajectory TOML file (format in :mod:`workbench.robot.trajectory`).
    cache_dir : path-like, optional
        Where native FMUs are kept (default :func:`native_cache_dir`).
    fmi_version : int
        2 (FMI 2.0, what the workbench's scenarios run) or 3 (FMI 3.0: the same
        variables and value references, plus the independent variable ``time``).

    Raises
    ------
    FMUError
        When there is no compiler or it fails; ModelFileError for a bad trajectory file.
    """
    from workbench.robot.prototype import load_prototype
    from workbench.robot.trajectory import load_trajectory

    path = Path(trajectory_file)
    text = path.read_bytes()
    traj = load_trajectory(path)
    md_py = _python_description("trajectory")
    vrs = _value_references(md_py)
    outputs = [f"{p}{i}" for p in ("qd", "dqd", "ddqd") for i in range(1, traj.n_joints + 1)]
    root = ElementTree.fromstring(md_py)
    starts = {v.get("name"): float(v.find("Real").get("start", "0")) for v in root.iter("ScalarVariable")
              if v.find("Real") is not None}
    sources = [_HERE / "native_trajectory.c", _HERE / f"native_signals_fmi{fmi_version}.c"]
    series = traj.program().c_source("series")
    home = float(load_prototype(1).geometry.home)
    key = _digest(md_py, series, repr(home), text, *(s.read_bytes() for s in [*sources, _HERE / "native_signals.h"]))
    guid = "{" + str(uuid.uuid5(GUID_NAMESPACE, key)) + "}"
    identifier = "NativeTrajectory"
    what = "Reference slider trajectories, Fourier series of eq. (15) (native C, generated for one trajectory file)"
    vr_time = max(vrs.values()) + 1
    md = (_native_description(md_py, identifier, guid, what) if fmi_version == 2
          else _fmi3_description(md_py, identifier, guid, what, vr_time))
    name = path.name.replace("\\", "\\\\").replace('"', '\\"')
    header = "\n".join([
        "/* Generated by workbench/fmu/native_signals.py for one trajectory file. Do not edit. */",
        f"#define N_OUT {len(outputs)}",
        f"static const unsigned int VR_FILE = {vrs['trajectory_file']};",
        f"static const unsigned int VR_OUT[N_OUT] = {_c_array(vrs[o] for o in outputs)};",
        f"static const double START[N_OUT] = {_c_array(repr(starts[o]) for o in outputs)};",
        f"static const double HOME = {home!r};",
        f'static const char SOURCE_NAME[] = "{name}";',
        f"static const unsigned char SOURCE_TEXT[] = {_c_array(text or b'0')};",
        f"static const size_t SOURCE_LEN = {len(text)};",
        f'const char SIGNAL_GUID[] = "{guid}";',
        f"const unsigned int SIGNAL_VR_TIME = {vr_time};",
        series,
    ])
    target = Path(cache_dir or native_cache_dir()) / f"trajectory-{key[:16]}.fmu"
    if target.is_file():
        return target
    return _compile_fmu(target, identifier, sources, "trajectory_generated.h", header, md, fmi_version=fmi_version)


def build_native_sensor(cache_dir: str | os.PathLike | None = None, fmi_version: int = 2) -> Path:
    """The native sensor FMU (built when missing), in ``cache_dir`` (default :func:`native_cache_dir`).

    ``fmi_version`` 3 gives the same FMU as FMI 3.0 (as for :func:`build_native_trajectory`).

    Raises
    ------
    FMUError
        When there is no compiler, numpy lacks its random library, or the compiler fails.
    """
    import numpy as np

    from workbench.fmu.sensor_slave import N_CHANNELS

    lib = sensor_library()
    if lib is None:
        raise FMUError("native sensor: numpy has no random library (numpy/random/lib/libnpyrandom.a) to link")
    md_py = _python_description("sensor")
    vrs = _value_references(md_py)
    ks = range(1, N_CHANNELS + 1)
    sources = [_HERE / "native_sensor.c", _HERE / f"native_signals_fmi{fmi_version}.c"]
    key = _digest(md_py, f"numpy {np.__version__}", lib[1].read_bytes(),
                  *(s.read_bytes() for s in [*sources, _HERE / "native_signals.h"]))
    guid = "{" + str(uuid.uuid5(GUID_NAMESPACE, key)) + "}"
    identifier = "NativeSensor"
    what = "Seeded Gaussian noise and encoder quantisation on measured signals (native C)"
    vr_time = max(vrs.values()) + 1
    md = (_native_description(md_py, identifier, guid, what) if fmi_version == 2
          else _fmi3_description(md_py, identifier, guid, what, vr_time))
    header = "\n".join([
        "/* Generated by workbench/fmu/native_signals.py. Do not edit. */",
        f"#define N_CH {N_CHANNELS}",
        f"static const unsigned int VR_SEED = {vrs['seed']};",
        *(f"static const unsigned int VR_{p.upper()}[N_CH] = {_c_array(vrs[f'{v}{k}'] for k in ks)};"
          for p, v in (("u", "u"), ("y", "y"), ("sigma", "sigma"), ("res", "resolution"))),
        f'const char SIGNAL_GUID[] = "{guid}";',
        f"const unsigned int SIGNAL_VR_TIME = {vr_time};",
        "",
    ])
    target = Path(cache_dir or native_cache_dir()) / f"sensor-{key[:16]}.fmu"
    if target.is_file():
        return target
    return _compile_fmu(target, identifier, sources, "sensor_generated.h", header, md, include=[lib[0]],
                        libraries=[lib[1]], fmi_version=fmi_version)


def build_native_all() -> dict[str, Path | FMUError]:
    """Build the native sensor and the native trajectory of every committed trajectory (``workbench build``).

    Returns
    -------
    dict
        ``"native sensor"``, ``"native trajectory NAME"`` -> the FMU's path, or the
        :class:`FMUError` that stopped it; empty when there is no C compiler
        (:func:`native_available`: the caller says so).
    """
    from workbench.errors import WorkbenchError
    from workbench.robot.prototype import scenarios_dir

    if not native_available():
        return {}
    results: dict[str, Path | FMUError] = {}
    try:
        results["native sensor"] = build_native_sensor()
    except FMUError as exc:
        results["native sensor"] = exc
    for path in sorted((scenarios_dir() / "trajectories").glob("*.toml")):
        try:
            results[f"native trajectory {path.stem}"] = build_native_trajectory(path)
        except (FMUError, WorkbenchError) as exc:
            results[f"native trajectory {path.stem}"] = exc if isinstance(exc, FMUError) else FMUError(str(exc))
    return results
