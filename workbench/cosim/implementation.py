"""Which implementation of the workbench's FMUs runs: the Python FMU, or its native (C) form.

A scenario asks for the native form of one of the workbench's own FMUs with
``implementation = "native"`` in its ``[fmus.NAME]`` table (a matrix sets it
like any key: ``"fmus.ctrl.implementation" = "native"``).
:func:`apply_implementations` turns such a scenario into one whose FMUs are
the native ones, built (and cached) for the run's parameters:

* ``trajectory``: the series of the run's trajectory file in C
  (:func:`workbench.fmu.native_signals.build_native_trajectory`), the same
  parameters;
* ``sensor``: the seeded noise and quantisation in C
  (:func:`workbench.fmu.native_signals.build_native_sensor`), the same parameters;
* ``controller``: the C controller generated for the run's model
  (:func:`workbench.fmu.native_build.write_native_controller` with the laws
  traced as the Python controller evaluates them,
  :mod:`workbench.fmu.native_folded`; the ``"true"`` model with the
  prototype's own friction law included), parametric: the model's non-zero
  columns, its smoothing velocity, its friction compensation, the prototype
  and the geometry are folded into the FMU, the values of those columns are
  its ``theta_`` parameters, set for the run with the gains, ``variant`` and
  ``friction_compensation`` ("model" or "none"). So the runs of models with
  the same columns (a robustness study's draws, a matrix's identification
  seeds) share one compiled FMU: it is generated and compiled once per
  process and cached across processes by the hash of its source.

Each is equal to its Python FMU on the same inputs, bit for bit (the tests
check it), so a run gives the same results either way. Where the native form
cannot run, the Python FMU runs and the reason is given: no C compiler
(``$CC``, else ``cc``; said once per process through :mod:`logging`), a
controller with no native form (gains designed from ``bandwidth_hz``; a
scenario that records or connects one of the Python controller's report
outputs, such as ``ctrl.loop_stable`` or ``ctrl.*``), a trajectory FMU without a file. ``WORKBENCH_FMUS=python`` in the environment
runs the Python FMUs whatever a scenario asks for (a batch's workers inherit
it). :attr:`Implementations.used` says which ran,
per FMU; :func:`workbench.cosim.execution.simulate_scenario` writes it to the run's
summary (``implementations``).
"""

from __future__ import annotations

import functools
import hashlib
import logging
import os
from dataclasses import dataclass, replace
from pathlib import Path

from workbench.cosim.scenario_types import FMUSpec, Scenario
from workbench.errors import FMUError, WorkbenchError

__all__ = ["IMPLEMENTATIONS", "Implementations", "apply_implementations"]

#: What ``implementation`` may say.
IMPLEMENTATIONS = ("python", "native")

_LOG = logging.getLogger(__name__)
_SAID: set[str] = set()


@dataclass(frozen=True)
class Implementations:
    """A scenario with its native FMUs substituted, and what ran.

    Attributes
    ----------
    scenario : Scenario
        The scenario to run (native FMUs as ``.fmu`` paths).
    used : dict
        FMU name -> ``"native"`` or ``"python"``, for every workbench FMU of the scenario.
    notes : tuple of str
        Why a native form asked for did not run.
    """

    scenario: Scenario
    used: dict[str, str]
    notes: tuple[str, ...] = ()


def _say_once(message: str) -> None:
    """Log ``message`` once per process tree: the processes a batch starts after it was said keep quiet."""
    if message not in _SAID:
        _SAID.add(message)
        if os.environ.get("WORKBENCH_FMUS_SAID") != "1":
            os.environ["WORKBENCH_FMUS_SAID"] = "1"  # inherited by the batch's workers
            _LOG.warning("%s", message)


#: The Python controller's variables that its native form has too (the others are report outputs).
_CONTROLLER_SHARED = {f"{n}{i}" for n in ("q", "dq", "qd", "dqd", "ddqd", "tau", "Kp", "Kd") for i in (1, 2, 3)}


def _uses_report_outputs(scenario: Scenario, name: str) -> str:
    """The first record or connection of a Python controller's variable its native form lacks, or ''."""
    refs = [r for r in scenario.record if r.partition(".")[0] == name]
    refs += [c.src for c in scenario.connections if c.src_fmu == name]
    refs += [c.dst for c in scenario.connections if c.dst_fmu == name]
    return next((r for r in refs if r.partition(".")[2] not in _CONTROLLER_SHARED), "")


#: The native controllers this process has generated, by what their source depends on (:func:`_controller_key`).
#: Across processes, ``native-fmus/index/controller-<digest>`` names the FMU of a key (:func:`_key_digest`): a
#: process that finds it does not trace and generate the source again (about 0.15 s of CPU time per process).
_CONTROLLERS: dict = {}


def _controller_key(spec, template) -> tuple:
    """What a parametric controller's generated source depends on: the law, its gains, the columns and the plant."""
    laws = (spec.prototype.friction, spec.prototype.revolute_friction) if spec.friction == "prototype" else None
    return (spec.variant, spec.kp, spec.kd, spec.friction, template.kind, template.columns,
            float(template.smoothing_velocity), spec.prototype.geometry, laws)


@functools.lru_cache(maxsize=None)
def _sources_digest() -> bytes:
    """:func:`workbench.fmu.structure.package_digest`, once per process (the index is looked up once per run)."""
    from workbench.fmu.structure import package_digest

    return package_digest()


def _key_digest(key: tuple) -> str:
    """A digest of a controller's key and of the workbench's sources that generate its code.

    The key's values are pickled (exact: floats as their bits); the same key
    and sources give the same digest in every process, and an edited source
    (the laws, the tracer, the generator) another one.
    """
    import pickle

    return hashlib.sha256(pickle.dumps(key, protocol=4) + _sources_digest()).hexdigest()[:32]


def _indexed(index: Path) -> Path | None:
    """The native FMU an index entry names, when both exist."""
    try:
        target = index.parent.parent / index.read_text().strip()
    except OSError:
        return None
    return target if target.name and target.is_file() else None


def _index(index: Path, target: Path) -> None:
    """Write an index entry naming ``target`` (atomically; a cache that cannot be written is only slower)."""
    try:
        index.parent.mkdir(parents=True, exist_ok=True)
        part = index.with_name(f".{index.name}.{os.getpid()}")
        part.write_text(target.name + "\n")
        part.replace(index)
    except OSError as exc:
        _LOG.debug("native controller index %s not written: %s", index, exc)


def _native_controller(spec: FMUSpec) -> tuple[FMUSpec | None, str]:
    from workbench.control.spec import ControllerSpec
    from workbench.fmu.native_build import native_controller_source, write_native_controller
    from workbench.fmu.native_folded import parametric_model
    from workbench.fmu.native_signals import native_cache_dir, native_compiler

    p = spec.parameter_dict()
    if float(p.get("bandwidth_hz", 0.0)) > 0:
        return None, "gains designed from bandwidth_hz have no native form"
    friction_on = bool(p.get("friction_compensation", True))
    cspec = ControllerSpec(variant=str(p.get("variant", "pdplus")).strip(),
                           kp=tuple(float(p.get(f"Kp{i}", 2.5e5)) for i in (1, 2, 3)),
                           kd=tuple(float(p.get(f"Kd{i}", 2.5e4)) for i in (1, 2, 3)),
                           model=str(p.get("model", "true")), friction=None if friction_on else "none",
                           prototype=str(p.get("prototype", "1")))
    prototype = cspec.load_prototype()
    loaded = replace(cspec, model=cspec.load_model(prototype), prototype=prototype)
    # parametric: the model's values are the FMU's theta_ parameters, so every model of the same columns
    # (the draws of a robustness study, a matrix's identification seeds) runs one compiled FMU
    template, values = parametric_model(loaded.model, loaded.friction)
    generic = replace(loaded, model=template)
    key = (_controller_key(generic, template), native_cache_dir(), native_compiler())
    target = _CONTROLLERS.get(key)
    if target is None or not target.is_file():
        index = native_cache_dir() / "index" / f"controller-{_key_digest(key)}"
        target = _indexed(index)
        if target is None:
            gen = native_controller_source(generic, prototype.geometry, fold_model=True, parametric=True)
            digest = hashlib.sha256((gen.c_source + "\0" + gen.model_description).encode()).hexdigest()[:16]
            target = native_cache_dir() / f"controller-{digest}.fmu"
            if not target.is_file():
                target.parent.mkdir(parents=True, exist_ok=True)
                part = target.with_name(f".{target.name}.{os.getpid()}")
                write_native_controller(generic, prototype.geometry, part, compiler=native_compiler(), fold_model=True,
                                        parametric=True)
                part.replace(target)
            _index(index, target)
        _CONTROLLERS[key] = target
    params = [(k, v) for k, v in spec.parameters if k.startswith(("Kp", "Kd"))]
    params += [("variant", cspec.variant), ("friction_compensation", "model" if friction_on else "none")]
    params += [(f"theta_{k}", float(v)) for k, v in zip(template.keys, values)]
    return FMUSpec(spec.name, str(target), False, tuple(params), spec.order, ()), ""


def _native(spec: FMUSpec, scenario: Scenario) -> tuple[FMUSpec | None, str]:
    from workbench.fmu import native_signals

    if spec.source == "trajectory":
        file = spec.parameter_dict().get("trajectory_file", "")
        if not file:
            return None, "a trajectory FMU without a trajectory_file stands still in Python"
        path = native_signals.build_native_trajectory(file)
        return replace(spec, source=str(path), builtin=False), ""
    if spec.source == "sensor":
        return replace(spec, source=str(native_signals.build_native_sensor()), builtin=False), ""
    if spec.source == "controller":
        used = _uses_report_outputs(scenario, spec.name)
        if used:
            return None, f"{used} is a report output of the Python controller, which the native one does not have"
        return _native_controller(spec)
    return None, f"the workbench FMU {spec.source!r} has no native form"


def apply_implementations(scenario: Scenario) -> Implementations:
    """The scenario with the native FMUs it asks for substituted (built when missing), and what runs.

    The native FMUs are kept in :func:`workbench.fmu.native_signals.native_cache_dir`.

    Parameters
    ----------
    scenario : Scenario

    Returns
    -------
    Implementations
        Never raises for a native form that cannot be built: the Python FMU
        then runs, and :attr:`Implementations.notes` says why.
    """
    from workbench.fmu.native_signals import native_available

    used: dict[str, str] = {}
    notes: list[str] = []
    forced = os.environ.get("WORKBENCH_FMUS", "").strip().lower() == "python"
    fmus = []
    for spec in scenario.fmus:
        if not spec.builtin:
            fmus.append(spec)
            continue
        new = None
        if spec.implementation == "native" and not forced:
            if not native_available():
                note = "no C compiler: the workbench's Python FMUs run in place of the native ones"
                _say_once(note)
            else:
                try:
                    new, note = _native(spec, scenario)
                except (FMUError, WorkbenchError, OSError) as exc:
                    new, note = None, f"the native form failed to build ({exc})"
                if new is None:
                    _LOG.info("fmus.%s: the Python FMU runs: %s", spec.name, note)
            if new is None:
                notes.append(f"fmus.{spec.name}: {note}")
        used[spec.name] = "python" if new is None else "native"
        fmus.append(spec if new is None else new)
    return Implementations(replace(scenario, fmus=tuple(fmus)), used, tuple(notes))
