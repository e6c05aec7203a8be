"""``workbench validate FMU``: what fmpy and the workbench find wrong in an FMU, in plain words.

:func:`validate` runs fmpy's own validation of the model description
(:func:`fmpy.validation.validate_fmu`) and then the workbench's checks:

* every Real input, output and parameter declares a unit (from the variable
  or its declared type), unless its description says it is dimensionless
  (``dimensionless``, ``(1)`` or ``(-)``);
* every input and parameter has a start value;
* outputs are declared consistently: ``initial="exact"`` with a start value,
  or ``calculated`` (the default) without one; never ``approx``;
* the FMU instantiates, initialises and steps once with its default
  parameters (step size: the default experiment's, else 1 ms);
* what the FMU logged on the way (warnings and errors are problems; a
  pythonfmu FMU that fails to instantiate logs the Python cause only with
  logging on, which the check uses).

Each problem is one line. The command exits 0 when there are none, 1 otherwise.
"""

from __future__ import annotations

import re
import sys
from dataclasses import dataclass, field
from pathlib import Path

from workbench.errors import FMUError

__all__ = ["ValidationReport", "validate", "add_subcommand"]

_DIMENSIONLESS = re.compile(r"dimensionless|\(1\)|\(-\)", re.IGNORECASE)


@dataclass(frozen=True)
class ValidationReport:
    """Outcome of :func:`validate`.

    Attributes
    ----------
    path : Path
    problems : list of str
        One plain-words line per problem; empty when the FMU is clean.
    notes : list of str
        What was checked and what the FMU logged below warning level.
    """

    path: Path
    problems: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """True when no problem was found."""
        return not self.problems


def _static_checks(model, problems: list[str]) -> None:
    for v in model.variables:
        where = f"{v.causality} '{v.name}'"
        if v.kind == "real" and v.causality in ("input", "output", "parameter") and not v.unit:
            if not _DIMENSIONLESS.search(v.description or ""):
                problems.append(f"{where} declares no unit (add unit=..., or say 'dimensionless' in its description)")
        if v.causality in ("input", "parameter") and v.start is None:
            problems.append(f"{where} has no start value (inputs and parameters need one)")
        if v.causality == "output":
            if v.initial == "approx":
                problems.append(f"output '{v.name}' is declared initial=approx; outputs must be exact or calculated")
            elif v.initial == "exact" and v.start is None:
                problems.append(f"output '{v.name}' is declared initial=exact but has no start value")
            elif v.initial in (None, "calculated") and v.start is not None:
                problems.append(f"output '{v.name}' is calculated but has a start value (declare initial=exact)")


def _run_once(model, problems: list[str], notes: list[str]) -> None:
    """Load, instantiate, initialise and step the FMU once in a child process (a crash is a finding)."""
    import shutil

    from workbench.cosim.isolate import call_isolated
    from workbench.cosim.master import extraction_dir

    tmp = extraction_dir()  # the parent's: removed even when the child dies
    try:
        out = call_isolated(_run_once_here, model, Path(tmp) / "fmu", timeout=RUN_TIMEOUT_S)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    if out.death is None:
        p, n = out.value
        problems.extend(p)
        notes.extend(n)
        return
    stage = out.notes[-1] if out.notes else "load"
    problems.append(f"the FMU ended the process while it was {_STAGE_WORDS.get(stage, stage)} with default "
                    f"parameters: {out.death}")


#: Seconds ``workbench validate`` lets an FMU take for load, initialisation and one step.
RUN_TIMEOUT_S = 60.0

_STAGE_WORDS = {"load": "loaded", "instantiate": "instantiated", "initialise": "initialised", "step": "stepped"}


def _run_once_here(note, model, unzip_dir: Path) -> tuple[list[str], list[str]]:
    from fmpy import read_model_description

    from workbench.cosim.fmi import FMUInstance

    problems: list[str] = []
    notes: list[str] = []

    md = read_model_description(str(model.path), validate=False)
    de = md.defaultExperiment
    h = float(de.stepSize) if de is not None and de.stepSize else 1e-3
    t0 = float(de.startTime) if de is not None and de.startTime else 0.0
    inst = FMUInstance(model, "validate", unzip_dir=unzip_dir)
    stage = "load"
    try:
        note(stage)
        inst.load()
        stage = "instantiate"
        note(stage)
        inst.instantiate(logging_on=True)
        stage = "initialise"
        note(stage)
        inst.setup_experiment(t0)
        inst.enter_initialization_mode()
        inst.exit_initialization_mode()
        stage = "step"
        note(stage)
        inst.do_step(t0, h)
        for v in model.outputs():
            if v.kind == "real":
                x = inst.get(v)
                if x != x or x in (float("inf"), float("-inf")):
                    problems.append(f"output '{v.name}' is {x} after one step with default parameters")
        inst.terminate()
        notes.append(f"instantiated, initialised and stepped once (h = {h:g} s) with default parameters")
    except FMUError as exc:
        verb = {"load": "does not load", "instantiate": "does not instantiate",
                "initialise": "does not initialise", "step": "does not step"}[stage]
        problems.append(f"the FMU {verb} with default parameters: {exc}")
    finally:
        for status, msg in list(inst.messages):
            label = ("ok", "warning", "discard", "error", "fatal", "pending")[status] if 0 <= status < 6 else status
            line = f"the FMU logged ({label}): {msg}"
            (problems if status >= 1 else notes).append(line)
        inst.free()
    return problems, notes


def validate(path: str | Path, *, run: bool = True) -> ValidationReport:
    """Validate an FMU.

    Parameters
    ----------
    path : path-like
        The ``.fmu`` file.
    run : bool
        Also instantiate, initialise and step it once.

    Returns
    -------
    ValidationReport

    Raises
    ------
    FMUError
        If the file is not a readable co-simulation FMU at all.
    """
    from fmpy.validation import validate_fmu

    from workbench.cosim.fmi import read_model

    path = Path(path)
    if not path.is_file():
        raise FMUError(f"{path}: FMU file not found")
    problems: list[str] = []
    notes: list[str] = []
    try:
        fmpy_problems = validate_fmu(str(path))
    except Exception as exc:  # fmpy raises on archives it cannot open
        fmpy_problems = [f"cannot be read ({exc})"]
    problems.extend(f"fmpy: {' '.join(str(p).split())}" for p in fmpy_problems)
    notes.append("fmpy validation: " + ("no problems" if not fmpy_problems else f"{len(fmpy_problems)} problem(s)"))
    model = read_model(path)
    _static_checks(model, problems)
    if run:
        _run_once(model, problems, notes)
    return ValidationReport(path, problems, notes)


def add_subcommand(subparsers) -> None:
    """Add ``workbench validate FMU``."""
    p = subparsers.add_parser("validate", help="what fmpy and the workbench find wrong in an FMU",
                              description="Validate an FMU: fmpy's checks, units, start values, "
                                          "initial values of outputs, and one step with default parameters.")
    p.add_argument("fmu", help="the .fmu file")
    p.add_argument("--no-run", action="store_true", help="only check the model description")
    p.add_argument("-v", "--verbose", action="store_true", help="also print what was checked")
    p.set_defaults(func=_main)


def _main(args) -> int:
    report = validate(args.fmu, run=not args.no_run)
    if args.verbose:
        for n in report.notes:
            print(f"note: {n}")
    for line in report.problems:
        print(f"{report.path.name}: {line}")
    if report.ok:
        print(f"{report.path.name}: no problems found")
        return 0
    return 1
