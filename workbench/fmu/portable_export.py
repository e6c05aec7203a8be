"""The portable controller FMU: the workbench's own control law as a pythonfmu FMI 2.0 co-simulation FMU.

:func:`export_controller` builds a portable FMU of a control law (``pd``,
``pdplus``, ``computed_torque``) and a dynamic model file. It runs the
workbench's own law, :class:`workbench.control.controller.Controller` with
its :class:`~workbench.control.evaluation.ModelEvaluator`, and carries
everything it needs except numpy: the modules of :data:`LAW_MODULES` and the
workbench modules they import (:mod:`workbench.fmu.bundle`) are copied into
the FMU's resources as a package named ``wb3prs_<hash>`` (the hash keeps two
exported FMUs with different code apart in one process, and apart from an
installed workbench). The model's values, the geometry and the gains are FMU
parameters with units and descriptions
(:func:`~workbench.fmu.controller_interface.controller_interface`, shared
with the native export); units are added to the model description after
pythonfmu built it (pythonfmu writes none) and start values are written
with 17 significant digits so that they round-trip exactly.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import sys
import tempfile
import zipfile
from pathlib import Path

from workbench.errors import FMUError, WorkbenchError
from workbench.fmi.extract import temp_prefix
from workbench.fmu.bundle import bundle_modules, write_bundle
from workbench.fmu.controller_interface import BASE_UNITS, controller_interface
from workbench.fmu.export_request import ControllerExport, resolve_export, writable_output

__all__ = ["LAW_MODULES", "controller_spec", "export_controller"]

_SLAVE = Path(__file__).resolve().parent / "portable_controller_slave.py"

#: The workbench modules the portable slave imports (bundled with everything they import).
LAW_MODULES = ("workbench.control.controller", "workbench.control.spec", "workbench.robot.dynamic_model",
               "workbench.robot.prototype")


def controller_spec(export: ControllerExport, package: str) -> dict:
    """The JSON spec the portable slave reads: variant, parameters with units and values, the model's columns.

    Parameters
    ----------
    export : ControllerExport
    package : str
        Name of the bundled copy of the workbench package inside the FMU.

    Raises
    ------
    WorkbenchError
        See :func:`resolve_export`.
    """
    r = resolve_export(export)
    spec, proto = r.spec, r.prototype
    model = spec.model
    out = controller_interface(spec, proto.geometry)
    out.update({
        "package": package,
        "model": None if model is None else {"name": model.name, "kind": model.kind, "keys": list(model.keys),
                                             "columns": list(model.columns), "prototype": model.prototype},
        "prototype": proto.name,
        "home": float(proto.geometry.home),
    })
    return out


def _fix_model_description(xml: bytes, spec: dict, content: bytes = b"") -> bytes:
    """Add unit definitions and units; write start values of parameters with 17 digits; the true model
    structure (tau without direct feedthrough) and a GUID derived from the content (the description and
    ``content``, the digest of the archive's other files)."""
    import xml.etree.ElementTree as ET

    from workbench.fmu.structure import content_guid, set_model_structure

    root = ET.fromstring(xml)
    units = spec["units"]
    starts = {p["name"]: p["value"] for p in spec["parameters"]}
    starts.update({f"{k}{i}": v for k, v in spec["input_starts"].items() for i in (1, 2, 3)})
    used = sorted(set(units.values()))
    ud = ET.Element("UnitDefinitions")
    for u in used:
        e = ET.SubElement(ud, "Unit", {"name": u})
        ET.SubElement(e, "BaseUnit", {k: str(x) for k, x in BASE_UNITS[u].items()})
    children = list(root)
    pos = next(i for i, c in enumerate(children) if c.tag in ("CoSimulation", "ModelExchange")) + 1
    while pos < len(children) and children[pos].tag in ("CoSimulation", "ModelExchange"):
        pos += 1
    root.insert(pos, ud)
    for sv in root.iter("ScalarVariable"):
        name = sv.get("name")
        real = sv.find("Real")
        if real is None:
            continue
        if name in units:
            real.set("unit", units[name])
        if name in starts:
            real.set("start", repr(float(starts[name])))
    set_model_structure(root)  # tau changes only in doStep; at initialisation it follows every known
    ET.indent(root)
    content_guid(root, content)
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8")


def _archive_digest(zin: zipfile.ZipFile, skip: str = "modelDescription.xml") -> bytes:
    """SHA-256 over the names and contents of an archive's files other than ``skip``."""
    h = hashlib.sha256()
    for name in sorted(zin.namelist()):
        if name != skip:
            h.update(name.encode() + b"\0" + zin.read(name) + b"\0")
    return h.digest()


def export_controller(export: ControllerExport, output: str | os.PathLike) -> Path:
    """Build the portable controller FMU.

    Parameters
    ----------
    export : ControllerExport
    output : path-like
        The ``.fmu`` file to write (replaced atomically).

    Returns
    -------
    Path

    Raises
    ------
    WorkbenchError
        For a model that does not fit the variant, bad gains, or an output that cannot be written;
        :class:`FMUError` when pythonfmu fails.
    """
    out = writable_output(Path(output))
    resolve_export(export)  # bad input first, before any bundling
    modules = bundle_modules(*LAW_MODULES)
    h = hashlib.sha256()
    for name, f in modules.items():
        h.update(name.encode() + b"\0" + f.read_bytes() + b"\0")
    h.update(_SLAVE.read_bytes())
    tag = h.hexdigest()[:10]
    pkg = f"wb3prs_{tag}"
    spec = controller_spec(export, pkg)
    spec["bundle_hash"] = tag
    from pythonfmu import FmuBuilder

    with tempfile.TemporaryDirectory(prefix=temp_prefix("export")) as tmp:
        tmp = Path(tmp)
        stage = tmp / "stage"
        stage.mkdir()
        write_bundle(modules, stage, pkg)
        (stage / "controller_spec.json").write_text(json.dumps(spec, indent=1))
        script = tmp / f"wb3prs_controller_{tag}.py"
        shutil.copy2(_SLAVE, script)
        built_dir = tmp / "built"
        sys.modules.pop(script.stem, None)
        try:
            built = FmuBuilder.build_FMU(script, dest=built_dir / "ctrl.fmu",
                                         project_files=[stage / pkg, stage / "controller_spec.json"])
        except Exception as exc:
            msg = " | ".join(str(exc).splitlines()) or type(exc).__name__
            raise FMUError(f"{_SLAVE}: export controller: a pythonfmu slave that builds ({msg})") from None
        finally:
            sys.modules.pop(script.stem, None)
            for m in [m for m in sys.modules if m == pkg or m.startswith(pkg + ".")]:
                del sys.modules[m]
        final = tmp / "final.fmu"
        with zipfile.ZipFile(built) as zin, zipfile.ZipFile(final, "w", zipfile.ZIP_DEFLATED) as zout:
            content = _archive_digest(zin)
            for item in zin.infolist():
                data = zin.read(item.filename)
                if item.filename == "modelDescription.xml":
                    data = _fix_model_description(data, spec, content)
                zout.writestr(item, data)
        try:
            shutil.move(str(final), str(out))
        except OSError as exc:
            raise WorkbenchError(f"{out}: -o: a writable output file ({exc.strerror})") from None
    return out
