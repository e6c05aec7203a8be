"""Registry and builder of the workbench's own FMUs (``workbench build``: :mod:`workbench.cli.build`).

Each registered FMU is a pythonfmu slave script in ``workbench/fmu/`` (a .py
file defining one ``Fmi2Slave`` subclass) plus optional project files.
:func:`build_fmu` builds ``OUT/NAME.fmu`` with pythonfmu's ``FmuBuilder`` and
rebuilds only when the hash of its sources changed: the script, its project
files and every ``workbench/**/*.py`` (the slaves import the workbench at run
time, so any change of the package may change their behaviour). The hash is
stored beside the FMU in ``OUT/NAME.fmu.hash``.

To add an FMU, add one line to the registry block below::

    register("controller", "controller_slave.py", description="PD / PD+ / computed torque")
"""

from __future__ import annotations

import fcntl
import hashlib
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
]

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


def registry_names() -> tuple[str, ...]:
    """Names of every registered FMU (whether or not its script exists yet)."""
    return tuple(REGISTRY)


def default_fmu_dir() -> Path:
    """Where built FMUs go: ``$WORKBENCH_FMU_DIR`` or the repository's ``fmus/``."""
    env = os.environ.get("WORKBENCH_FMU_DIR")
    return Path(env) if env else _PACKAGE_DIR.parent / "fmus"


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
    """SHA-256 over the FMU's script, project files, the workbench's .py files and pythonfmu's version."""
    entry = _entry(name)
    from importlib.metadata import version

    h = hashlib.sha256()
    h.update(f"pythonfmu {version('pythonfmu')}\n".encode())
    files = [entry.script, *sorted(_PACKAGE_DIR.rglob("*.py"))]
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
            _build(entry, name, out, target, hash_file, digest)
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)
    return target


def _build(entry, name: str, out: Path, target: Path, hash_file: Path, digest: str) -> None:
    from pythonfmu import FmuBuilder

    with tempfile.TemporaryDirectory(prefix=f"wb_build_{name}_", dir=out) as tmp:
        tmp_target = Path(tmp) / f"{name}.fmu"
        project_files = [str(p) for p in entry.project_files]
        if FmuBuilder.has_binary():
            try:
                built = FmuBuilder.build_FMU(entry.script, dest=tmp_target, project_files=project_files)
            except Exception as exc:
                msg = " | ".join(str(exc).splitlines()) or type(exc).__name__
                raise FMUError(f"{entry.script}: {name}: a pythonfmu slave script that builds ({msg})") from None
        else:
            # The pythonfmu this process imported has no FMI binaries next to it:
            # it is the copy embedded in an FMU that a slave loaded here (a slave
            # imports pythonfmu from its FMU's resources when the process had not
            # imported it yet), perhaps already deleted with that FMU's unpacked
            # folder. Building with it gives an FMU without binaries, so build in
            # a fresh interpreter, which finds the installed pythonfmu.
            built = tmp_target
            r = subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", str(entry.script),
                                "-d", str(tmp_target), *project_files], capture_output=True, text=True)
            if r.returncode != 0 or not tmp_target.is_file():
                lines = [line for line in (r.stderr or r.stdout).strip().splitlines() if line.strip()]
                raise FMUError(f"{entry.script}: {name}: a pythonfmu slave script that builds "
                               f"({lines[-1] if lines else 'pythonfmu build failed'})")
        _check_built(built, entry, name)
        os.replace(built, target)  # atomic: a concurrent reader never sees half an FMU
    tmp_hash = hash_file.with_suffix(f".hash.{os.getpid()}")
    tmp_hash.write_text(digest + "\n")
    os.replace(tmp_hash, hash_file)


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
