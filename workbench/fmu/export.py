"""Export of controller FMUs for other tools; the ``workbench export controller|ssp`` subcommands.

:func:`export_controller` builds a portable pythonfmu FMI 2.0 co-simulation
FMU of a control law (``pd``, ``pdplus``, ``computed_torque``) and a dynamic
model file. It runs the workbench's own law,
:class:`workbench.control.controller.Controller` with its
:class:`~workbench.control.evaluation.ModelEvaluator`, and carries everything
it needs except numpy: the modules of :data:`LAW_MODULES` and the workbench
modules they import (found by reading their import statements, transitively)
are copied into the FMU's resources as a package named ``wb3prs_<hash>``
(imports rewritten; the hash keeps two exported FMUs with different code
apart in one process, and apart from an installed workbench). The model's
values, the geometry and the gains are FMU parameters with units and
descriptions; units are added to the model description after pythonfmu
built it (pythonfmu writes none) and start values are written with 17
significant digits so that they round-trip exactly.

:func:`export_native_controller` (``--native``, ``--fmi 3`` for FMI 3.0)
writes the same law as a native C FMU with
:func:`workbench.fmu.native.write_native_controller`. Both exports have one
interface, :func:`controller_interface`: the same variables, value
references, start values, units and parameters, so one replaces the other
in a scenario or an SSP.

``workbench export ssp`` is :func:`workbench.cosim.ssp_export.export_ssp`.
"""

from __future__ import annotations

import ast
import hashlib
import json
import math
import os
import re
import shutil
import sys
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path

from workbench.errors import FMUError, ModelFileError, WorkbenchError

__all__ = [
    "CONTROLLER_INPUTS",
    "DEFAULT_GAINS",
    "LAW_MODULES",
    "ControllerExport",
    "NativeExport",
    "bundle_modules",
    "column_unit",
    "controller_interface",
    "controller_spec",
    "export_controller",
    "export_native_controller",
    "workbench_controller",
    "add_subcommand",
]

_PACKAGE_DIR = Path(__file__).resolve().parents[1]  # .../workbench
_SLAVE = Path(__file__).resolve().parent / "portable_controller_slave.py"

#: The workbench modules the portable slave imports (bundled with everything they import).
LAW_MODULES = ("workbench.control.controller", "workbench.control.spec", "workbench.robot.model",
               "workbench.robot.prototype")

_INERTIA_UNITS = ("kg", "kg.m", "kg.m", "kg.m", "kg.m2", "kg.m2", "kg.m2", "kg.m2", "kg.m2", "kg.m2")


def column_unit(column: str) -> str:
    """SI unit (FMI unit name) of a regressor column's parameter (``m1`` -> ``kg``, ``Fv2`` -> ``N.s/m``)."""
    if column.startswith("Fc"):
        return "N"
    if column.startswith("Fv"):
        return "N.s/m"
    if column.startswith("J"):
        return "kg"
    for k, prefix in enumerate(("m", "mx", "my", "mz", "Ixx", "Ixy", "Ixz", "Iyy", "Iyz", "Izz")):
        if column[: len(prefix)] == prefix and column[len(prefix):].isdigit():
            return _INERTIA_UNITS[k]
    raise ValueError(f"unknown regressor column {column!r}")

#: Default gains (Kp, Kd) per variant: the paper's 250 N/mm and 25 N s/mm for PD and PD+;
#: per unit mass (1/s^2, 1/s) for computed torque (a critically damped 50 rad/s).
DEFAULT_GAINS = {"pd": (2.5e5, 2.5e4), "pdplus": (2.5e5, 2.5e4), "computed_torque": (2500.0, 100.0)}

_BASE_UNITS = {  # FMI 2 BaseUnit exponents
    "m": {"m": 1}, "m/s": {"m": 1, "s": -1}, "m/s2": {"m": 1, "s": -2}, "N": {"kg": 1, "m": 1, "s": -2},
    "N/m": {"kg": 1, "s": -2}, "N.s/m": {"kg": 1, "s": -1}, "kg": {"kg": 1}, "kg.m": {"kg": 1, "m": 1},
    "kg.m2": {"kg": 1, "m": 2}, "1/s2": {"s": -2}, "1/s": {"s": -1}, "s": {"s": 1},
}

_INPUT_TEXT = {
    "qd": ("m", "reference position of slider {i} (m)"),
    "dqd": ("m/s", "reference velocity of slider {i} (m/s)"),
    "ddqd": ("m/s2", "reference acceleration of slider {i} (m/s2)"),
    "q": ("m", "measured position of slider {i} (m)"),
    "dq": ("m/s", "measured velocity of slider {i} (m/s)"),
}


@dataclass(frozen=True)
class ControllerExport:
    """What to export.

    Attributes
    ----------
    variant : str
        ``pd``, ``pdplus`` or ``computed_torque``.
    model : Path or None
        Dynamic model file (required except for ``pd``, which uses none).
    kp, kd : tuple of 3 floats or None
        Gains per joint; None: :data:`DEFAULT_GAINS`.
    prototype : str or None
        Prototype whose geometry the controller uses; default: the model's ``prototype``
        (``pd``: prototype 1's geometry, unused by the law but exposed).
    friction : str
        Friction compensation: ``"model"`` (the model's ``Fc, Fv`` columns) or ``"none"``;
        the prototype's own law (``"prototype"``) is not exported.
    """

    variant: str
    model: Path | None = None
    kp: tuple[float, float, float] | None = None
    kd: tuple[float, float, float] | None = None
    prototype: str | None = None
    friction: str = "model"


# -- bundling ----------------------------------------------------------------------


def _module_file(name: str) -> Path | None:
    parts = name.split(".")
    if parts[0] != "workbench":
        return None
    base = _PACKAGE_DIR.joinpath(*parts[1:])
    if (base / "__init__.py").is_file():
        return base / "__init__.py"
    f = base.with_suffix(".py")
    return f if f.is_file() else None


def _imports(path: Path, module: str) -> set[str]:
    tree = ast.parse(path.read_text(), str(path))
    pkg = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg.split(".")
                base = base[: len(base) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            found.add(mod)
            found.update(f"{mod}.{a.name}" for a in node.names)
    return {m for m in found if m.split(".")[0] == "workbench" and _module_file(m) is not None}


def bundle_modules(*root_modules: str) -> dict[str, Path]:
    """The workbench modules ``root_modules`` need: themselves, what they import (transitively), their packages.

    Returns
    -------
    dict
        Module name -> source file.
    """
    todo, out = list(root_modules), {}
    root_module = ", ".join(root_modules)
    while todo:
        m = todo.pop()
        if m in out:
            continue
        f = _module_file(m)
        if f is None:
            raise FMUError(f"{root_module}: import {m}: a module of the workbench package")
        out[m] = f
        parts = m.split(".")
        todo.extend(".".join(parts[:k]) for k in range(1, len(parts)))
        todo.extend(_imports(f, m))
    return dict(sorted(out.items()))


_IMPORT_WORD = re.compile(r"(?<![\w.])workbench(?=\.|\s|$|,)")


def _rewrite(source: str, new_name: str) -> str:
    tree = ast.parse(source)
    lines = source.splitlines(keepends=True)
    for node in ast.walk(tree):
        if isinstance(node, (ast.Import, ast.ImportFrom)) and not getattr(node, "level", 0):
            for ln in range(node.lineno - 1, node.end_lineno):
                lines[ln] = _IMPORT_WORD.sub(new_name, lines[ln])
    return "".join(lines)


def _write_bundle(modules: dict[str, Path], dest: Path, new_name: str) -> None:
    for name, f in modules.items():
        rel = Path(*name.split(".")[1:])
        target = dest / new_name / (rel / "__init__.py" if f.name == "__init__.py" else rel.with_suffix(".py"))
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_text(_rewrite(f.read_text(), new_name))


# -- the spec --------------------------------------------------------------------------


def _positive_gains(values, name: str, n: int = 3) -> tuple[float, ...]:
    vals = tuple(float(v) for v in values)
    if len(vals) == 1:
        vals = vals * n
    if len(vals) != n:
        raise WorkbenchError(f"--{name}: {n} gains (one per joint) or one for all, got {len(vals)}")
    for v in vals:
        if not (math.isfinite(v) and v > 0):
            raise WorkbenchError(f"--{name}: positive finite gains, got {v!r}")
    return vals


@dataclass(frozen=True)
class ResolvedExport:
    """An export request checked and loaded: the workbench's controller spec and the prototype.

    Attributes
    ----------
    spec : ControllerSpec
        Variant, gains, the loaded model and the friction compensation.
    prototype : Prototype
        The prototype whose geometry the controller uses.
    """

    spec: object
    prototype: object


def resolve_export(export: ControllerExport) -> ResolvedExport:
    """Check an export request and load its model and prototype.

    Raises
    ------
    WorkbenchError
        For a model that does not fit the variant, gains that are not positive, or a friction
        compensation that cannot be exported; one line each.
    """
    from workbench.control.spec import VARIANTS, ControllerSpec
    from workbench.robot import load_prototype
    from workbench.robot.model import load_model

    v = export.variant
    if v not in VARIANTS:
        raise WorkbenchError(f"--variant: one of {', '.join(VARIANTS)}, got {v!r}")
    if export.friction not in ("model", "none"):
        raise WorkbenchError(f"--friction: 'model' (the model's Fc, Fv columns) or 'none', got {export.friction!r} "
                             "(the prototype's own friction law is not exported)")
    model = None
    if v == "pd":
        if export.model is not None:
            raise WorkbenchError(f"{export.model}: --model: no model for variant pd (PD uses none); "
                                 "leave --model out or choose pdplus or computed_torque")
    else:
        if export.model is None:
            raise WorkbenchError(f"--model: a dynamic model file (models/identified/...) for variant {v}")
        # one parameter per regressor column: a simplified model (tied legs) multiplies weighted sums of
        # columns, which both exports (and their theta_<key> parameters) express column by column
        model = load_model(export.model).expanded()
        if not model.prototype and export.prototype is None:
            raise ModelFileError(export.model, "prototype", "the prototype whose geometry the model is for "
                                 "(or give --prototype)")
    dk, dd = DEFAULT_GAINS[v]
    kp = _positive_gains(export.kp if export.kp is not None else (dk,), "kp")
    kd = _positive_gains(export.kd if export.kd is not None else (dd,), "kd")
    proto_name = export.prototype or (model.prototype if model is not None else "1")
    try:
        proto = load_prototype(proto_name)
    except WorkbenchError as exc:
        where = f"{export.model}: prototype" if model is not None and export.prototype is None else "--prototype"
        raise WorkbenchError(f"{where}: a prototype whose geometry the controller uses ({exc})") from None
    return ResolvedExport(ControllerSpec(v, kp, kd, model, export.friction), proto)


def workbench_controller(export: ControllerExport):
    """The workbench's own :class:`~workbench.control.controller.Controller` an export runs (for comparisons)."""
    from workbench.control.controller import Controller

    r = resolve_export(export)
    return Controller(r.spec, r.prototype.geometry)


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


#: The inputs of both controller exports, in value-reference order (0..14), then tau1..3 (15..17).
CONTROLLER_INPUTS = ("q", "dq", "qd", "dqd", "ddqd")


def controller_interface(spec, geometry) -> dict:
    """The one interface of both controller exports (portable and native): variables, order, starts, units.

    Value references, in this order: the inputs ``q, dq, qd, dqd, ddqd``
    (joints 1..3 each; 0..14), the outputs ``tau1..3`` (15..17), the Real
    parameters in the order of ``parameters`` (18..), then the String
    parameters ``variant`` and ``friction_compensation``.

    Parameters
    ----------
    spec : ControllerSpec
    geometry : Geometry

    Returns
    -------
    dict
        ``variant``, ``variants`` (what the ``variant`` parameter accepts),
        ``friction``, ``parameters`` (name, value, unit, description; the
        gains, the geometry, the smoothing velocity and the model's values
        ``theta_<key>``), ``input_starts`` (the level home pose at rest),
        ``input_descriptions``, ``units`` (every Real's unit) and
        ``friction_columns`` (names of the model parameters of friction columns).
    """
    from workbench.control.spec import VARIANTS
    from workbench.robot import dynamics as dyn
    from workbench.robot.model import format_combination

    model = spec.model
    g = geometry
    gain_unit = ("1/s2", "1/s") if spec.variant == "computed_torque" else ("N/m", "N.s/m")
    params = []
    for i in (1, 2, 3):
        params.append({"name": f"Kp{i}", "value": float(spec.kp[i - 1]), "unit": gain_unit[0],
                       "description": f"proportional gain of joint {i} ({gain_unit[0]}), > 0"})
    for i in (1, 2, 3):
        params.append({"name": f"Kd{i}", "value": float(spec.kd[i - 1]), "unit": gain_unit[1],
                       "description": f"derivative gain of joint {i} ({gain_unit[1]}), > 0"})
    params += [
        {"name": "lb", "value": float(g.lb), "unit": "m", "description": "side of the base triangle of rails (m)"},
        {"name": "lm", "value": float(g.lm), "unit": "m", "description": "side of the platform's joint triangle (m)"},
        {"name": "lr", "value": float(g.lr), "unit": "m", "description": "rod length (m)"},
        {"name": "stroke_min", "value": float(g.stroke[0]), "unit": "m",
         "description": "lower end of the sliders' stroke (m): forward kinematics refuses q below it"},
        {"name": "stroke_max", "value": float(g.stroke[1]), "unit": "m",
         "description": "upper end of the sliders' stroke (m): forward kinematics refuses q above it"},
        {"name": "gravity", "value": float(g.gravity), "unit": "m/s2", "description": "gravity along -z (m/s2)"},
        {"name": "smoothing_velocity",
         "value": float(model.smoothing_velocity) if model is not None else 1e-3, "unit": "m/s",
         "description": "regularisation of sign(dq) in the Coulomb friction columns (m/s)"},
    ]
    friction_columns = []
    if model is not None:
        first_friction = dyn.FRICTION_SLICE.start
        for key, col, val, comb in zip(model.keys, model.columns, model.values, model.combinations):
            unit = column_unit(col)
            params.append({"name": f"theta_{key}", "value": float(val), "unit": unit,
                           "description": f"{model.kind} model parameter {key} = {format_combination(comb)} "
                                          f"({unit}), multiplies regressor column {col}"})
            if dyn.PARAMETER_NAMES.index(col) >= first_friction:
                friction_columns.append(f"theta_{key}")
    return {
        "variant": spec.variant,
        "variants": ["pd"] if model is None else list(VARIANTS),
        "friction": spec.friction,
        "parameters": params,
        "friction_columns": friction_columns,
        "input_descriptions": {k: _INPUT_TEXT[k][1] for k in CONTROLLER_INPUTS},
        # a valid pose (the level home pose) at rest by default, so that the FMU initialises as it is
        "input_starts": {"q": float(g.home), "dq": 0.0, "qd": float(g.home), "dqd": 0.0, "ddqd": 0.0},
        "units": {**{f"{k}{i}": _INPUT_TEXT[k][0] for k in CONTROLLER_INPUTS for i in (1, 2, 3)},
                  **{f"tau{i}": "N" for i in (1, 2, 3)},
                  **{p["name"]: p["unit"] for p in params}},
    }


def _check_output(path: Path) -> Path:
    path = Path(path)
    if path.suffix != ".fmu":
        raise WorkbenchError(f"{path}: -o: an output file name ending in .fmu")
    parent = path.resolve().parent
    if not parent.is_dir():
        raise WorkbenchError(f"{path}: -o: an output path in an existing folder ({parent} does not exist)")
    if path.is_dir() or not os.access(parent, os.W_OK) or (path.exists() and not os.access(path, os.W_OK)):
        raise WorkbenchError(f"{path}: -o: a writable output file")
    return path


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
        ET.SubElement(e, "BaseUnit", {k: str(x) for k, x in _BASE_UNITS[u].items()})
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
    out = _check_output(Path(output))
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

    with tempfile.TemporaryDirectory(prefix="wb_export_") as tmp:
        tmp = Path(tmp)
        stage = tmp / "stage"
        stage.mkdir()
        _write_bundle(modules, stage, pkg)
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


@dataclass(frozen=True)
class NativeExport:
    """A written native controller FMU and what its generated code costs.

    Attributes
    ----------
    path : Path
    columns : tuple of str
        Regressor columns of the model parameters the C code evaluates.
    operations : OperationCount
        Operations of the generated model forces (``W[:, columns] p``: M ddq + C + G + friction).
    fk_operations : OperationCount
        Operations of one Newton step of forward kinematics.
    """

    path: Path
    columns: tuple
    operations: object
    fk_operations: object


def export_native_controller(export: ControllerExport, output: str | os.PathLike, fmi_version: int = 2) -> NativeExport:
    """Build the native C controller FMU (:func:`workbench.fmu.native.write_native_controller`).

    ``fmi_version`` 2 writes FMI 2.0, 3 an FMI 3.0 co-simulation FMU with the
    same C core, variables and value references.

    Raises
    ------
    WorkbenchError
        For the bad inputs of :func:`resolve_export`, friction ``"prototype"`` (no native form),
        or an output that cannot be written; :class:`FMUError` when the C compiler fails.
    """
    from workbench.fmu.native import native_controller_source, write_native_controller

    out = _check_output(Path(output))
    if export.friction == "prototype":
        raise WorkbenchError("--friction: 'prototype' (the prototype's own nonlinear law) has no native form; "
                             "use 'model' or 'none'")
    r = resolve_export(export)
    gen = native_controller_source(r.spec, r.prototype.geometry)
    with tempfile.TemporaryDirectory(prefix="wb_export_native_") as tmp:
        built = write_native_controller(r.spec, r.prototype.geometry, Path(tmp) / "native.fmu", fmi_version=fmi_version)
        try:
            shutil.move(str(built), str(out))
        except OSError as exc:
            raise WorkbenchError(f"{out}: -o: a writable output file ({exc.strerror})") from None
    return NativeExport(out, gen.columns, gen.operations, gen.fk_operations)


# -- command line ------------------------------------------------------------------------


def add_subcommand(subparsers) -> None:
    """Add ``workbench export controller ...`` and ``workbench export ssp ...``."""
    p = subparsers.add_parser("export", help="export a controller FMU or a scenario as SSP for other tools",
                              description="Export the workbench's controller as a portable FMU, or a scenario as SSP.")
    sub = p.add_subparsers(dest="what", metavar="WHAT")
    c = sub.add_parser("controller", help="a portable FMI 2.0 co-simulation controller FMU (numpy only at run time)")
    c.add_argument("--variant", required=True, help="pd | pdplus | computed_torque")
    c.add_argument("--model", default=None, help="dynamic model file (e.g. models/identified/prototype2/reduced.toml)")
    c.add_argument("--gains", nargs=2, type=float, metavar=("KP", "KD"), default=None,
                   help="Kp and Kd for every joint (default: the paper's 2.5e5 N/m, 2.5e4 N s/m; "
                        "computed_torque: 2500 1/s2, 100 1/s)")
    c.add_argument("--kp", default=None, help="per-joint Kp, comma separated (overrides --gains)")
    c.add_argument("--kd", default=None, help="per-joint Kd, comma separated (overrides --gains)")
    c.add_argument("--prototype", default=None, help="prototype geometry (default: the model's prototype)")
    c.add_argument("--friction", default="model",
                   help="friction compensation: model (the model's Fc, Fv columns) | none (default: model)")
    c.add_argument("--native", action="store_true",
                   help="a native C FMU (generated from the model, compiled with gcc; no Python at run time)")
    c.add_argument("--fmi", type=int, choices=(2, 3), default=2,
                   help="FMI version of a --native FMU: 2 (default) or 3; the portable FMU is FMI 2.0")
    c.add_argument("-o", "--output", required=True, help="the .fmu file to write")
    c.set_defaults(func=_main_controller)
    s = sub.add_parser("ssp", help="a scenario as an SSP 1.0 archive (FMUs and files inside)")
    s.add_argument("scenario", help="scenario TOML file")
    s.add_argument("-o", "--output", required=True, help="the .ssp file to write")
    s.add_argument("--fmu-dir", default=None, help="where the workbench's FMUs are built (default: fmus/)")
    s.set_defaults(func=_main_ssp)
    p.set_defaults(func=lambda args: (p.print_help(), 1)[1])


def _floats(text: str | None, name: str) -> tuple[float, ...] | None:
    if text is None:
        return None
    try:
        return tuple(float(x) for x in text.split(","))
    except ValueError:
        raise WorkbenchError(f"--{name}: comma-separated numbers, got {text!r}") from None


def _main_controller(args) -> int:
    kp = _floats(args.kp, "kp") or (None if args.gains is None else (args.gains[0],))
    kd = _floats(args.kd, "kd") or (None if args.gains is None else (args.gains[1],))
    exp = ControllerExport(args.variant, Path(args.model) if args.model else None, kp, kd, args.prototype,
                           args.friction)
    if args.fmi == 3 and not args.native:
        raise WorkbenchError("--fmi 3: only with --native (the portable pythonfmu controller FMU is FMI 2.0)")
    if args.native:
        res = export_native_controller(exp, args.output, fmi_version=args.fmi)
        ops, fk = res.operations, res.fk_operations
        print(f"native controller FMU (FMI {args.fmi}.0, {args.variant}, {len(res.columns)} model parameters): "
              f"{res.path}")
        print(f"  model forces: {ops.additions} +/-, {ops.multiplications} x/div, {ops.functions} functions; "
              f"FK Newton step: {fk.additions} +/-, {fk.multiplications} x/div, {fk.functions} functions")
        return 0
    out = export_controller(exp, args.output)
    print(f"controller FMU ({args.variant}): {out}")
    return 0


def _main_ssp(args) -> int:
    from workbench.cosim.ssp_export import export_ssp

    out = export_ssp(args.scenario, args.output, fmu_dir=args.fmu_dir)
    print(f"SSP archive: {out}")
    return 0
