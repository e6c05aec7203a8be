"""Registry and builder of the workbench's own FMUs (``workbench build``: :mod:`workbench.cli.build`).

Each registered FMU is a pythonfmu slave script in ``workbench/fmu/`` (a .py
file defining one ``Fmi2Slave`` subclass) plus optional project files.
:func:`build_fmu` builds ``OUT/NAME.fmu`` with pythonfmu's ``FmuBuilder`` and
rebuilds only when the hash of its sources changed: the script, its project
files and every ``workbench/**/*.py`` (the slaves import the workbench at run
time, so any change of the package may change their behaviour). The hash is
stored beside the FMU in ``OUT/NAME.fmu.hash``.

Every built FMU is self-contained (:func:`stage_self_contained`): it carries, in
its resources, a copy of the workbench modules its slave imports (found by
:func:`workbench.fmu.bundle.bundle_modules`) and the prototype files, as a
package ``wb3prs_<hash>`` that its slave script imports instead of the
workbench, so it runs in a host Python where the workbench is not installed,
and an installed workbench of another version never stands in for its copy.
A host needs what :data:`HOST_NEEDS` names for each FMU.

To add an FMU, add one line to the registry block below::

    register("controller", "controller_slave.py", description="PD / PD+ / computed torque")
"""

from __future__ import annotations

import fcntl
import hashlib
import logging
import os
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

from workbench.errors import FMUError

__all__ = [
    "FMUEntry",
    "REGISTRY",
    "register",
    "registry_names",
    "default_fmu_dir",
    "source_hash",
    "build_fmu",
    "build_all",
    "fmu_path",
    "HOST_NEEDS",
    "stage_self_contained",
    "host_note",
]

_log = logging.getLogger(__name__)
_FMU_DIR = Path(__file__).resolve().parent
_PACKAGE_DIR = _FMU_DIR.parent


@dataclass(frozen=True)
class FMUEntry:
    """One of the workbench's own FMUs.

    Attributes
    ----------
    name : str
        Registry name, as used in scenario files (``fmu = "trajectory"``).
    script : Path
        The pythonfmu slave script.
    project_files : tuple of Path
        Extra files or folders packed into the FMU's resources.
    description : str
    """

    name: str
    script: Path
    project_files: tuple[Path, ...] = ()
    description: str = ""


#: name -> entry, in registration order.
REGISTRY: dict[str, FMUEntry] = {}


def register(name: str, script: str, *project_files: str, description: str = "") -> FMUEntry:
    """Register an FMU; paths are relative to ``workbench/fmu/``."""
    entry = FMUEntry(name, _FMU_DIR / script, tuple(_FMU_DIR / p for p in project_files), description)
    REGISTRY[name] = entry
    return entry


# -- the registry: one line per FMU -------------------------------------------------
register("trajectory", "trajectory_slave.py", description="reference trajectories of eq. (15)")
register("sensor", "sensor_slave.py", description="seeded Gaussian noise and encoder quantisation")
register("plant", "plant_slave.py", description="Exudyn virtual prototype of the 3-PRS")
register("controller", "controller_slave.py", description="PD / PD+ (eq. 13) / computed torque")
register("rig_plant", "rig_plant_slave.py", description="Exudyn rig prototype: elastic transmission, ripple, payload")
register("drive", "drive_slave.py", description="rig drives: computation delay, current limit, quantisation, current lag")
register("encoder", "encoder_slave.py", description="rig motor-side encoders: counts, velocity by difference")
# -----------------------------------------------------------------------------------

#: What a host needs to run each built FMU, beyond the FMU itself: CPython 3.11 (its shared
#: library, ``libpython3.11.so``, which pythonfmu's binary loads) with these packages installed.
#: pythonfmu's Python part travels inside every FMU (``resources/pythonfmu``), and the workbench
#: modules too (see :func:`stage_self_contained`).
HOST_NEEDS: dict[str, tuple[str, ...]] = {
    "trajectory": ("numpy",),
    "sensor": ("numpy",),
    "plant": ("numpy", "exudyn>=1.13.6,<1.14"),
    "controller": ("numpy", "control>=0.10.1,<0.11 (python-control, with its scipy)"),
    "rig_plant": ("numpy", "exudyn>=1.13.6,<1.14"),
    "drive": ("numpy",),
    "encoder": ("numpy",),
}


def registry_names() -> tuple[str, ...]:
    """Names of every registered FMU (whether or not its script exists yet)."""
    return tuple(REGISTRY)


def default_fmu_dir() -> Path:
    """Where built FMUs go: ``$WORKBENCH_FMU_DIR``; in a source checkout its ``fmus/``; else a cache.

    Installed from a wheel, the cache is ``$WORKBENCH_CACHE/fmus``, else
    ``$XDG_CACHE_HOME/workbench-3prs/fmus`` (``~/.cache`` by default), never the install's folder.
    """
    env = os.environ.get("WORKBENCH_FMU_DIR")
    if env:
        return Path(env)
    if (_PACKAGE_DIR.parent / "pyproject.toml").is_file():  # a source checkout (editable install)
        return _PACKAGE_DIR.parent / "fmus"
    base = os.environ.get("WORKBENCH_CACHE")
    if base:
        return Path(base) / "fmus"
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "workbench-3prs" / "fmus"


def fmu_path(name: str, out_dir: str | os.PathLike | None = None) -> Path:
    """Path of the built FMU ``name`` in ``out_dir`` (default :func:`default_fmu_dir`)."""
    return Path(out_dir or default_fmu_dir()) / f"{name}.fmu"


def _entry(name: str) -> FMUEntry:
    try:
        entry = REGISTRY[name]
    except KeyError:
        raise FMUError(f"fmu: {name}: a registered workbench FMU ({', '.join(REGISTRY)})") from None
    if not entry.script.is_file():
        raise FMUError(f"{entry.script}: {name}: a slave script (this FMU is registered but not written yet)")
    return entry


def source_hash(name: str) -> str:
    """SHA-256 over the FMU's script, project files, the workbench's .py files, pythonfmu's version and the
    interpreter's bytecode tag (the FMU carries this interpreter's bytecode: :func:`_finish_archive`)."""
    entry = _entry(name)
    from importlib.metadata import version

    from workbench.fmu.structure import package_digest

    h = hashlib.sha256()
    h.update(f"pythonfmu {version('pythonfmu')}\n{sys.implementation.cache_tag}\n".encode())
    h.update(package_digest())  # the workbench's .py files
    files = [entry.script, *_carried_data()]
    for p in entry.project_files:
        files.extend(sorted(q for q in p.rglob("*") if q.is_file()) if p.is_dir() else [p])
    for f in files:
        h.update(str(f.relative_to(_PACKAGE_DIR.parent) if f.is_relative_to(_PACKAGE_DIR.parent) else f).encode())
        h.update(b"\0")
        h.update(f.read_bytes())
        h.update(b"\0")
    return h.hexdigest()


def build_fmu(name: str, out_dir: str | os.PathLike | None = None, force: bool = False) -> Path:
    """Build the workbench FMU ``name`` into ``out_dir/NAME.fmu`` unless it is up to date.

    Parameters
    ----------
    name : str
        A registered name (see :data:`REGISTRY`).
    out_dir : path-like, optional
        Destination folder; default :func:`default_fmu_dir`.
    force : bool
        Rebuild even when the stored source hash matches.

    Returns
    -------
    Path
        The FMU file.

    Raises
    ------
    FMUError
        If the name is unknown, the script missing, or pythonfmu fails.
    """
    entry = _entry(name)
    out = Path(out_dir or default_fmu_dir())
    out.mkdir(parents=True, exist_ok=True)
    target = out / f"{name}.fmu"
    hash_file = out / f"{name}.fmu.hash"
    digest = source_hash(name)

    def up_to_date() -> bool:
        return not force and target.is_file() and hash_file.is_file() and hash_file.read_text().strip() == digest

    if up_to_date():
        return target
    # one builder at a time per FMU, across processes (batch workers, a test run
    # beside a CLI run): the others wait, then find it up to date
    with open(out / f"{name}.fmu.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            if up_to_date():
                return target
            _log.info("building the workbench FMUs (first call, or their sources changed): %s into %s",
                      name, out)
            _build(entry, name, out, target, hash_file, digest)
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)
    return target


def _build(entry, name: str, out: Path, target: Path, hash_file: Path, digest: str) -> None:
    from pythonfmu import FmuBuilder

    with tempfile.TemporaryDirectory(prefix=f"wb_build_{name}_", dir=out) as tmp:
        tmp_target = Path(tmp) / f"{name}.fmu"
        script, bundled = stage_self_contained(entry, Path(tmp) / "stage")
        project_files = [str(p) for p in (*entry.project_files, bundled)]
        if FmuBuilder.has_binary():
            try:
                built = FmuBuilder.build_FMU(script, dest=tmp_target, project_files=project_files)
            except Exception as exc:
                msg = " | ".join(str(exc).splitlines()) or type(exc).__name__
                raise FMUError(f"{entry.script}: {name}: a pythonfmu slave script that builds ({msg})") from None
            finally:
                _forget_stage(script, bundled)
        else:
            # The pythonfmu this process imported has no FMI binaries next to it:
            # it is the copy embedded in an FMU that a slave loaded here (a slave
            # imports pythonfmu from its FMU's resources when the process had not
            # imported it yet), perhaps already deleted with that FMU's unpacked
            # folder. Building with it gives an FMU without binaries, so build in
            # a fresh interpreter, which finds the installed pythonfmu.
            built = tmp_target
            r = subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", str(script),
                                "-d", str(tmp_target), *project_files], capture_output=True, text=True)
            if r.returncode != 0 or not tmp_target.is_file():
                lines = [line for line in (r.stderr or r.stdout).strip().splitlines() if line.strip()]
                raise FMUError(f"{entry.script}: {name}: a pythonfmu slave script that builds "
                               f"({lines[-1] if lines else 'pythonfmu build failed'})")
        _check_built(built, entry, name)
        _finish_archive(built, name)
        os.replace(built, target)  # atomic: a concurrent reader never sees half an FMU
    tmp_hash = hash_file.with_suffix(f".hash.{os.getpid()}")
    tmp_hash.write_text(digest + "\n")
    os.replace(tmp_hash, hash_file)


def _carried_data() -> list[Path]:
    """The data files every built FMU carries: the prototype files (a prototype parameter ``"1"`` finds them)."""
    from workbench.robot.prototype import models_dir

    return sorted((models_dir() / "prototypes").glob("*.toml"))


def stage_self_contained(entry: FMUEntry, stage: Path) -> tuple[Path, Path]:
    """Stage a self-contained copy of an FMU's slave: its script and the workbench modules it imports.

    The modules the script imports (transitively; :func:`~workbench.fmu.bundle.bundle_modules`),
    with the prototype files in ``_data/models/prototypes`` (where
    :func:`~workbench.robot.prototype.data_dir` finds them), are copied into
    ``stage/wb3prs_<hash>`` (the hash of their sources), their imports renamed; the script is
    copied into ``stage`` under its own name, importing that package instead of the workbench.

    Parameters
    ----------
    entry : FMUEntry
    stage : Path
        An empty or missing folder.

    Returns
    -------
    tuple of Path
        The staged script (what pythonfmu builds) and the bundled package's folder (a project
        file: it goes into the FMU's resources, which pythonfmu puts on ``sys.path``).
    """
    import shutil

    from workbench.fmu.bundle import bundle_modules, rewrite_imports, write_bundle

    module = f"workbench.fmu.{entry.script.stem}"
    modules = bundle_modules(module)
    data = _carried_data()
    h = hashlib.sha256()
    for mod, f in modules.items():
        h.update(mod.encode() + b"\0" + f.read_bytes() + b"\0")
    for f in data:
        h.update(f.name.encode() + b"\0" + f.read_bytes() + b"\0")
    pkg = f"wb3prs_{h.hexdigest()[:10]}"
    stage.mkdir(parents=True, exist_ok=True)
    write_bundle(modules, stage, pkg)
    target = stage / pkg / "_data" / "models" / "prototypes"
    target.mkdir(parents=True, exist_ok=True)
    for f in data:
        shutil.copy2(f, target / f.name)
    script = stage / entry.script.name
    # Every carried module is imported with the script, while this extraction of the FMU exists: a
    # host that frees an instance and deletes its extraction keeps the modules imported, and a later
    # instance's lazy import of a module not yet loaded would look for it in the deleted folder.
    eager = "".join(f"import {pkg}{m[len('workbench'):]}  # noqa: E402,F401\n" for m in modules)
    script.write_text(rewrite_imports(entry.script.read_text(), pkg)
                      + "\n\n# -- the carried modules, imported now (workbench.fmu.builder.stage_self_contained)\n"
                      + eager)
    return script, stage / pkg


def host_note(name: str) -> str:
    """One sentence: what a host needs to run the built FMU ``name`` (:data:`HOST_NEEDS`)."""
    needs = HOST_NEEDS.get(name, ("numpy",))
    return (f"Host: CPython 3.11 (its shared library) with {', '.join(needs)} installed; the workbench "
            "modules this FMU runs and pythonfmu's Python part travel in its resources, so the workbench "
            "itself need not be installed.")


def _finish_archive(path: Path, name: str) -> None:
    """Complete a built FMU in place: the host note and the bytecode of its Python sources.

    :func:`host_note` goes into the model description and
    ``documentation/index.html``. Every ``.py`` file of the resources gets its
    bytecode beside it (``__pycache__/<name>.cpython-311.pyc``, this
    interpreter's tag, checked against the source's hash: an edited source is
    compiled again, and an unpacking that does not keep file times does not
    invalidate it). pythonfmu leaves bytecode out, so every process that
    loaded the plant FMU compiled its 45 Python files again: its import took
    0.12 s of CPU time, 0.06 s with the bytecode (bench/identification.py's
    workers); another Python ignores the files (their tag is not its own).
    """
    import html
    import importlib.util
    import py_compile
    import xml.etree.ElementTree as ET
    import zipfile

    note = host_note(name)
    rewritten = path.with_suffix(".doc.fmu")
    with (zipfile.ZipFile(path) as zin, zipfile.ZipFile(rewritten, "w", zipfile.ZIP_DEFLATED) as zout,
          tempfile.TemporaryDirectory(prefix="wb_pyc_") as tmp):
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml":
                root = ET.fromstring(data)
                text = root.get("description", "").strip()
                root.set("description", f"{text}. {note}" if text else note)
                data = b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8")
            zout.writestr(item, data)
            if item.filename.startswith("resources/") and item.filename.endswith(".py"):
                source, compiled = Path(tmp) / "module.py", Path(tmp) / "module.pyc"
                source.write_bytes(data)
                try:
                    py_compile.compile(str(source), cfile=str(compiled), dfile=item.filename, doraise=True,
                                       invalidation_mode=py_compile.PycInvalidationMode.CHECKED_HASH)
                except py_compile.PyCompileError as exc:
                    raise FMUError(f"{name}: {item.filename} does not compile ({exc.msg.strip()})") from None
                zout.writestr(importlib.util.cache_from_source(item.filename), compiled.read_bytes())
        body = (f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{html.escape(name)}</title></head>"
                f"<body><h1>{html.escape(name)}: the 3-PRS workbench's FMU</h1><p>{html.escape(note)}</p>"
                "</body></html>\n")
        zout.writestr("documentation/index.html", body)
    os.replace(rewritten, path)


def _forget_stage(script: Path, bundled: Path) -> None:
    """Undo what building imported: the staged modules and the stage folder pythonfmu put on ``sys.path``.

    Left there, the deleted stage folder (and its cached finder) would stand before the FMU's own
    resources when this process later loads the FMU, and its bundle would be looked for there.
    """
    import importlib

    for m in [m for m in sys.modules if m in (script.stem, bundled.name) or m.startswith(bundled.name + ".")]:
        del sys.modules[m]
    stage = str(script.parent)
    while stage in sys.path:
        sys.path.remove(stage)
    sys.path_importer_cache.pop(stage, None)
    importlib.invalidate_caches()


def _check_built(path: Path, entry, name: str) -> None:
    """Refuse an archive that lacks what every workbench FMU needs to load (no half-built FMU is installed)."""
    import zipfile

    from fmpy import platform

    try:
        names = zipfile.ZipFile(path).namelist()
    except (OSError, zipfile.BadZipFile) as exc:
        raise FMUError(f"{entry.script}: {name}: pythonfmu wrote no readable FMU ({exc})") from None
    missing = [what for what, ok in (
        ("modelDescription.xml", "modelDescription.xml" in names),
        (f"binaries/{platform}/*", any(n.startswith(f"binaries/{platform}/") for n in names)),
        ("resources/pythonfmu/", any(n.startswith("resources/pythonfmu/") for n in names)),
    ) if not ok]
    if missing:
        raise FMUError(f"{entry.script}: {name}: pythonfmu built an incomplete FMU, without {', '.join(missing)}; "
                       f"nothing was installed")


def build_all(out_dir: str | os.PathLike | None = None, force: bool = False) -> dict[str, Path | FMUError]:
    """Build every registered FMU whose script exists.

    Returns
    -------
    dict
        name -> built path, or the :class:`FMUError` that stopped it.
    """
    results: dict[str, Path | FMUError] = {}
    for name, entry in REGISTRY.items():
        if not entry.script.is_file():
            continue
        try:
            results[name] = build_fmu(name, out_dir, force)
        except FMUError as exc:
            results[name] = exc
    return results
