"""What fmpy and the workbench find wrong in an FMU, in plain words.

:func:`validate` runs fmpy's own validation of the model description
(:func:`fmpy.validation.validate_fmu`'s checks, on one parse of the model
description: linear in the number of variables) and then the workbench's checks:

* what the workbench refuses at load (:func:`workbench.fmi.model_description.description_problems`:
  unique names, value references in range, start values of the declared type);

* every input and parameter (and FMI 3 structural parameter) has a start
  value, as FMI requires;
* outputs are declared consistently: ``initial="exact"`` or ``"approx"``
  (both legal for outputs in FMI 2.0 and 3.0) with a start value, or
  ``calculated`` (the default) without one;
* value references: in FMI 3.0 each variable has its own, its ``<Alias>`` names aside (a shared one is a
  problem); in FMI 2.0 variables of one base type sharing a value reference
  are aliases, which is legal (a note names them);
* the FMU instantiates, initialises and steps once with its default
  parameters (step size: the default experiment's, else 1 ms), and each real
  output declared ``initial="exact"`` has its start value at the end of
  initialisation (relative 1e-9: a start written with fewer digits than a
  double is not a violation);
* what the FMU logged on the way (warnings and errors are problems; a
  pythonfmu FMU that fails to instantiate logs the Python cause only with
  logging on, which the check uses), and under which categories: a category
  the model description's ``LogCategories`` does not declare is a problem.

Notes, not problems, since FMI does not require them or they are legal:
Real variables without a unit (the workbench's own FMUs declare one
everywhere, but FMI does not ask for it), FMI 2 aliases, FMI 3 array
variables (the workbench's master neither connects nor records them) and
structural parameters (kept at their start values).

Each problem and note is one line. ``workbench validate FMU``
(:mod:`workbench.cli.validate`) prints them.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

from workbench.errors import FMUError

__all__ = ["ValidationReport", "validate"]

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


def _static_checks(model, md, problems: list[str], notes: list[str]) -> None:
    fmi3 = model.fmi_version.startswith("3")
    no_unit = [v.name for v in model.variables
               if v.kind == "real" and v.causality in ("input", "output", "parameter") and not v.unit
               and not _DIMENSIONLESS.search(v.description or "")]
    if no_unit:
        shown = ", ".join(no_unit[:8]) + (f" and {len(no_unit) - 8} more" if len(no_unit) > 8 else "")
        notes.append(f"{len(no_unit)} real input(s), output(s) or parameter(s) declare no unit "
                     f"(FMI does not require one): {shown}")
    for v in model.variables:
        if v.causality in ("input", "parameter", "structuralParameter") and v.start is None:
            problems.append(f"{v.causality} '{v.name}' has no start value (inputs and parameters need one)")
        if v.causality == "output":
            if v.initial in ("exact", "approx") and v.start is None:
                problems.append(f"output '{v.name}' is declared initial={v.initial} but has no start value")
            elif v.initial in (None, "calculated") and v.start is not None:
                problems.append(f"output '{v.name}' is calculated but has a start value (declare initial=exact)")
        if v.causality == "structuralParameter":
            notes.append(f"structural parameter '{v.name}' (start {v.start}): the workbench keeps its start value")
    by_vr: dict = {}
    # an FMI 3 <Alias> shares its variable's value reference by definition (fmpy lists it as a variable
    # of its own, with .alias set to the variable it names)
    aliases = {v.name: v.alias.name for v in md.modelVariables if getattr(v, "alias", None) is not None}
    for name, of in sorted(aliases.items()):
        notes.append(f"'{name}' is an alias of '{of}' (FMI 3.0 <Alias>: the same value reference)")
    for v in model.variables:
        if fmi3 and v.name in aliases:
            continue
        family = "any" if fmi3 else v.type  # FMI 2: value references are unique per base type
        key = (family, v.value_reference)
        names = by_vr.get(key)
        if names is None:
            by_vr[key] = v.name  # one name: no list (the usual case, kept cheap)
        elif isinstance(names, list):
            names.append(v.name)
        else:
            by_vr[key] = [names, v.name]
    shared = sorted(((k, names) for k, names in by_vr.items() if isinstance(names, list)),
                    key=lambda kv: (kv[0][1], kv[0][0]))
    for (family, vr), names in shared:
        if fmi3:
            problems.append(f"value reference {vr} is used by {', '.join(names)} "
                            f"(FMI 3.0: every variable has its own value reference)")
        else:
            notes.append(f"value reference {vr} ({family}) is shared by {', '.join(names)}: aliases, legal in FMI 2.0")
    for v in md.modelVariables:
        dims = getattr(v, "dimensions", None)
        if dims:
            sizes = ["?" if d.start is None and d.variable is None else
                     (str(d.start) if d.start is not None else f"'{d.variable.name}'") for d in dims]
            if v.type == "Float64":
                notes.append(f"array variable '{v.name}' [{' x '.join(sizes)}]: the master records and connects it "
                             f"whole or by element ('{v.name}[1]', 1-based, row major)")
            else:
                notes.append(f"array variable '{v.name}' [{' x '.join(sizes)}]: checked here, not connected or "
                             f"recorded by the workbench's master (Float64 arrays only)")


def _run_once(model, problems: list[str], notes: list[str]) -> None:
    """Load, instantiate, initialise and step the FMU once in a child process (a crash is a finding)."""
    import shutil

    from workbench.fmi.child import call_isolated
    from workbench.fmi.extract import extraction_dir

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
    from workbench.fmi.description_reader import read_description
    from workbench.fmi.instance import STATUS_LABELS, open_instance

    problems: list[str] = []
    notes: list[str] = []

    md = read_description(model.path)
    declared = {c.name for c in md.logCategories}
    de = md.defaultExperiment
    h = float(de.stepSize) if de is not None and de.stepSize else 1e-3
    t0 = float(de.startTime) if de is not None and de.startTime else 0.0
    inst = open_instance(model, "validate", unzip_dir=unzip_dir)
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
        for v in model.outputs():  # an exact start value is the value at the end of initialisation
            if v.kind == "real" and not v.array and v.initial == "exact" and v.start is not None:
                x, start = inst.get(v), float(v.start)
                if not (x == start or abs(x - start) <= 1e-9 * max(abs(x), abs(start))):
                    problems.append(f"output '{v.name}' is declared initial=exact with start {v.start} but is {x!r} "
                                    f"at the end of initialisation (declare initial=approx or calculated)")
        stage = "step"
        note(stage)
        inst.do_step(t0, h)
        for v in model.outputs():
            if v.kind == "real" and not v.array:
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
        used = {c for c in inst.log_categories if c}
        if "" in inst.log_categories:  # pythonfmu's own "Fatal py exception" comes that way
            notes.append("the FMU logged messages without a category")
        if declared and used - declared:
            problems.append(f"the FMU logged under categories its model description does not declare: "
                            f"{', '.join(sorted(used - declared))} (LogCategories: {', '.join(sorted(declared))})")
        elif used and not declared:
            notes.append(f"the FMU logged under categories {', '.join(sorted(used))} and declares no LogCategories")
        for status, msg in list(inst.messages):
            label = STATUS_LABELS[status] if 0 <= status < len(STATUS_LABELS) else status
            line = f"the FMU logged ({label}): {msg}"
            (problems if status >= 1 else notes).append(line)
        inst.free()
    return problems, notes


def _fmpy_validation(path: Path):
    """fmpy's validation (:func:`fmpy.validation.validate_fmu`, the same checks in the same order) on one parse
    of the model description: (the parsed description or None, fmpy's problems).

    fmpy's own ``validate_fmu`` parses the file once for the schema and its
    checks, and the workbench needed it twice more. Here the file is parsed once
    and read into light variables (:mod:`workbench.fmi.description_reader`), on
    which fmpy's :func:`~fmpy.validation.validate_model_description` runs
    unchanged: linear in the number of variables, about 10 us a variable.
    """
    import os
    import zipfile

    from fmpy.validation import validate_model_description

    from workbench.fmi.description_reader import parse_fmu_xml, read_description

    problems: list[str] = []
    try:
        with zipfile.ZipFile(path) as zf:
            problems += [f'The file path "{f.orig_filename}" contains a backslash.' for f in zf.filelist
                         if "\\" in f.orig_filename]
        parsed = parse_fmu_xml(path)
    except (zipfile.BadZipFile, KeyError, OSError) as exc:
        return None, [f"cannot be read ({exc})"]
    except Exception as exc:  # lxml's syntax errors
        return None, [*problems, str(exc)]
    try:
        from lxml import etree

        folder = os.path.join(os.path.dirname(validate_model_description.__code__.co_filename), "schema")
        xsd = {"1": ("fmi1", "fmiModelDescription.xsd"), "2": ("fmi2", "fmi2ModelDescription.xsd"),
               "3": ("fmi3", "fmi3ModelDescription.xsd")}.get(parsed.version[:1])
        if xsd is not None:
            schema = etree.XMLSchema(file=os.path.join(folder, *xsd))
            if not schema.validate(parsed.root):
                problems += ["%s (line %d, column %d): %s" % (e.level_name, e.line, e.column, e.message)
                             for e in schema.error_log]
        md = read_description(path, parsed)
    except Exception as exc:  # fmpy and lxml raise plain exceptions on what they cannot read
        return None, [*problems, str(exc)]
    if problems:  # fmpy stops at the schema's findings
        return md, problems
    try:
        problems += validate_model_description(md, validate_variable_names=True, validate_model_structure=True)
    except Exception as exc:  # noqa: BLE001 - a check that cannot run on this description is its finding
        problems.append(str(exc))
    return md, problems


_EXPECTED_SET = re.compile(r"does not contain the expected set of variables\. Expected \{(.*)\} but was \{(.*)\}\.")


def _alias_false_alarm(problem: str, md) -> bool:
    """fmpy 0.3 asks an FMI 3 ``<Alias>`` of an output to be listed in ModelStructure, where FMI 3 lists none.

    True when the only names fmpy misses in such a set are aliases (they share their variable's
    value reference, which is listed).
    """
    m = _EXPECTED_SET.search(problem)
    if m is None or md is None:
        return False
    aliases = {v.name for v in md.modelVariables if getattr(v, "alias", None) is not None}
    expected = {s.strip() for s in m.group(1).split(",") if s.strip()}
    found = {s.strip() for s in m.group(2).split(",") if s.strip()}
    missing, extra = expected - found, found - expected
    return bool(missing) and missing <= aliases and not extra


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
    from workbench.fmi.model_description import description_problems, model_from_description

    path = Path(path)
    if not path.is_file():
        raise FMUError(f"{path}: FMU file not found")
    problems: list[str] = []
    notes: list[str] = []
    md, fmpy_problems = _fmpy_validation(path)
    fmpy_problems = [p for p in (" ".join(str(p).split()) for p in fmpy_problems)
                     if not _alias_false_alarm(p, md)]
    problems.extend(f"fmpy: {' '.join(str(p).split())}" for p in fmpy_problems)
    notes.append("fmpy validation: " + ("no problems" if not fmpy_problems else f"{len(fmpy_problems)} problem(s)"))
    if md is None:
        raise FMUError(f"{path}: modelDescription.xml: a readable FMI model description "
                       f"({fmpy_problems[0] if fmpy_problems else 'unreadable'})")
    model = model_from_description(path, md)
    load = description_problems(model.variables)
    problems.extend(f"refused by the workbench at load: {p}" for p in load)
    _static_checks(model, md, problems, notes)
    if load:  # a run would not start: nothing to instantiate
        run = False
    if run:
        _run_once(model, problems, notes)
    return ValidationReport(path, problems, notes)
