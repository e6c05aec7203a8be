"""Matrix files: a base scenario plus axes to vary, expanded into validated runs.

A matrix file is TOML (paths relative to the matrix file)::

    name = "paper"                          # optional, default: the file's stem
    description = "..."                     # optional
    scenario = "base.toml"                  # the base scenario (required)

    [set]                                   # optional: overrides for every run
    stop = 10.0

    [axes.prototype]                        # an axis: one key, a list of values
    key = "fmus.plant.parameters.prototype" # (value names are the values as text)
    values = ["1", "2", "3"]

    [axes.trajectory]                       # one key, named values
    key = "fmus.traj.parameters.trajectory_file"
    values = { "1" = "file:../trajectories/test_1.toml", "2" = "file:../trajectories/test_2.toml" }

    [axes.model.values.complete]            # named values setting several keys
    "fmus.ctrl.parameters.variant" = "pdplus"
    "fmus.ctrl.parameters.model_file" = "file:../../models/identified/prototype{prototype}/complete.toml"
    [axes.model.values.pd]
    "fmus.ctrl.parameters.variant" = "pd"

    [axes.seed]
    key = "seed"
    values = [0, 1, 2]

    [[exclude]]                             # optional: drop the runs matching every listed axis
    model = ["true", "pd"]                  # (a value name or a list of them per axis)
    seed = ["1", "2"]

Keys are dotted paths into the scenario (``stop``, ``seed``,
``fmus.plant.parameters.prototype``, ``connections`` is not addressable). A
key must be one the base scenario (with what it extends) already has, or a
top-level scalar key of the scenario format (``start``, ``stop``, ``step``,
``seed``, ``algorithm``, ``record_every``). ``{axis}`` in a string value is
replaced by the name of that axis's value in the run (so a model file can
follow the prototype); ``{name}`` may also name a variable the caller
supplies (:func:`load_matrix`'s ``variables``: the study sets
``{identified}``, the folder of the models it identified). ``file:`` values are relative to the matrix file.

The runs are the cartesian product of the axes in file order (the last axis
varies fastest). Each run is the base scenario with the run's overrides (a
mapping, :func:`run_overrides`), loaded and validated by
:func:`~workbench.cosim.scenario_file.load_scenario`, and written (by tomli-w) as
the run's scenario file, which extends the base and sets them; its content hash (the
expanded scenario with the contents of every file it names) decides whether
an earlier result can be reused. Axes named ``prototype``, ``trajectory``,
``model`` and ``seed`` fill the columns of the batch's ``summary.csv``; a
``seed`` value is also the scenario's seed when the axis key is ``seed``.

Every problem is a :class:`~workbench.errors.ScenarioError` naming the file
and the key, raised before anything runs.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from workbench.errors import ScenarioError, WorkbenchError
from workbench.extends import load_extended
from workbench.inputs import MAX_NAME_LENGTH, a_value
from workbench.output_dirs import folder_name

__all__ = ["MAX_RUNS", "Axis", "RunSpec", "Matrix", "load_matrix", "run_overrides", "run_scenario_text", "write_run_scenarios",
           "scenario_hash", "STANDARD_AXES"]

#: Most runs a matrix may expand into (each writes a folder of results; the paper's study has 144).
MAX_RUNS = 10_000

#: Axes that have their own column in ``summary.csv``.
STANDARD_AXES = ("prototype", "trajectory", "model", "seed")

_TOP_KEYS = ("name", "description", "scenario", "set", "axes", "exclude")
_AXIS_KEYS = ("key", "values")
_SCALAR_TOP = ("start", "stop", "step", "seed", "algorithm", "record_every", "name", "description")
_PLACEHOLDER = re.compile(r"\{(\w+)\}")


@dataclass(frozen=True)
class Axis:
    """One axis of a matrix.

    Attributes
    ----------
    name : str
    names : tuple of str
        The value names, in file order.
    overrides : tuple of tuple of (str, value)
        For each value name, the dotted keys it sets.
    """

    name: str
    names: tuple[str, ...]
    overrides: tuple[tuple[tuple[str, Any], ...], ...]


@dataclass(frozen=True)
class RunSpec:
    """One run of a matrix (before it is written and validated).

    Attributes
    ----------
    run_id : str
        ``axis-value`` pairs joined by ``_``: a folder name (one longer than
        100 bytes is cut and given a hash suffix).
    coords : tuple of (str, str)
        Axis name and value name, in axis order.
    overrides : tuple of (str, value)
        Every dotted key the run sets (``[set]`` first, then the axes).
    """

    run_id: str
    coords: tuple[tuple[str, str], ...]
    overrides: tuple[tuple[str, Any], ...]

    def coord(self, axis: str, default: str = "") -> str:
        """The value name of ``axis`` in this run (``default`` when the matrix has no such axis)."""
        return dict(self.coords).get(axis, default)


@dataclass(frozen=True)
class Matrix:
    """A loaded, validated matrix file.

    Attributes
    ----------
    path : Path
    name, description : str
    base : Path
        The base scenario file.
    axes : tuple of Axis
    runs : tuple of RunSpec
        The cartesian product of the axes.
    """

    path: Path
    name: str
    description: str
    base: Path
    axes: tuple[Axis, ...]
    runs: tuple[RunSpec, ...]

    @property
    def axis_names(self) -> tuple[str, ...]:
        """Names of the axes, in file order."""
        return tuple(a.name for a in self.axes)


def _fail(path: Path, key: str | None, expected: str) -> ScenarioError:
    return ScenarioError(f"{path}: {key or '(file)'}: {expected}")


def _read(path: Path, referrer: Path | None, key: str, what: str = "scenario file") -> dict:
    from workbench.inputs import read_toml

    return read_toml(path, what, _fail, referrer=referrer, key=key if referrer else None)


def _raw_scenario(path: Path) -> dict:
    """The base scenario merged over what it ``extends`` (values unvalidated), by the rule of :mod:`workbench.extends`."""
    return load_extended(path, what="scenario file", fail=_fail).data


def _has_key(data: dict, dotted: str) -> bool:
    node: Any = data
    for part in dotted.split("."):
        if not isinstance(node, dict) or part not in node:
            return False
        node = node[part]
    return True


def _is_scalar(v: Any) -> bool:
    if isinstance(v, float):
        return math.isfinite(v)
    return isinstance(v, (int, str, bool))


def _check_key(path: Path, where: str, dotted: Any, base: dict, base_path: Path) -> str:
    if not isinstance(dotted, str) or not dotted or any(not p for p in dotted.split(".")):
        raise ScenarioError(f"{path}: {where}: a dotted scenario key such as 'fmus.plant.parameters.prototype', "
                            f"got {dotted!r}")
    if dotted in _SCALAR_TOP or _has_key(base, dotted):
        if dotted not in _SCALAR_TOP and isinstance(_lookup(base, dotted), (dict, list)):
            raise ScenarioError(f"{path}: {where}: a key holding a single value, {dotted} of {base_path.name} "
                                "is a table or list")
        return dotted
    raise ScenarioError(f"{path}: {where}: a key the base scenario {base_path.name} has, "
                        f"it has no {dotted!r}")


def _lookup(data: dict, dotted: str) -> Any:
    node: Any = data
    for part in dotted.split("."):
        node = node[part]
    return node


def _resolve_value(path: Path, key: str, value: Any) -> Any:
    """Make paths absolute: ``file:`` values and FMU paths are relative to the matrix file."""
    if isinstance(value, str):
        if value.startswith("file:"):
            return "file:" + str((path.parent / Path(value[5:]).expanduser()).resolve()) if "{" not in value else value
        if key.endswith(".fmu") and (value.endswith(".fmu") or "/" in value):
            return str((path.parent / value).resolve())
    return value


def _parse_axis(path: Path, name: str, spec: Any, base: dict, base_path: Path) -> Axis:
    where = f"axes.{name}"
    if not isinstance(spec, dict):
        raise ScenarioError(f"{path}: {where}: a table with key and values, or values = {{NAME = {{KEY = VALUE}}}}")
    for k in spec:
        if k not in _AXIS_KEYS:
            raise ScenarioError(f"{path}: {where}.{k}: a known key ({', '.join(_AXIS_KEYS)})")
    if "values" not in spec:
        raise ScenarioError(f"{path}: {where}.values: a non-empty list or table of values (required key is missing)")
    values = spec["values"]
    if not isinstance(values, (list, dict)) or not values:
        raise ScenarioError(f"{path}: {where}.values: a non-empty list or table of values (the axis is empty)")
    names: list[str] = []
    overrides: list[tuple[tuple[str, Any], ...]] = []
    if "key" in spec:
        key = _check_key(path, f"{where}.key", spec["key"], base, base_path)
        items = [(str(v), v) for v in values] if isinstance(values, list) else list(values.items())
        for i, (vname, v) in enumerate(items):
            vwhere = f"{where}.values[{i}]" if isinstance(values, list) else f"{where}.values.{vname}"
            if not _is_scalar(v):
                raise ScenarioError(f"{path}: {vwhere}: a number, boolean or string, got {a_value(v)}")
            names.append(vname)
            overrides.append(((key, _resolve_value(path, key, v)),))
    else:
        if not isinstance(values, dict):
            raise ScenarioError(f"{path}: {where}.key: a scenario key for a list of values (required key is missing)")
        for vname, sets in values.items():
            vwhere = f"{where}.values.{vname}"
            if not isinstance(sets, dict):  # empty: a value that only selects files through {axis} placeholders
                raise ScenarioError(f"{path}: {vwhere}: a table of KEY = VALUE overrides")
            ov = []
            for k, v in sets.items():
                key = _check_key(path, f"{vwhere}.{k}", k, base, base_path)
                if not _is_scalar(v):
                    raise ScenarioError(f"{path}: {vwhere}.{k}: a number, boolean or string, got {a_value(v)}")
                ov.append((key, _resolve_value(path, key, v)))
            names.append(vname)
            overrides.append(tuple(ov))
    if len(set(names)) != len(names):
        raise ScenarioError(f"{path}: {where}.values: distinct value names, got {names}")
    for n in names:
        if not re.fullmatch(r"[A-Za-z0-9.+-]+", n):
            raise ScenarioError(f"{path}: {where}.values: value names of letters, digits, '.', '+', '-', got {n!r}")
    return Axis(name, tuple(names), tuple(overrides))


def _substitute(path: Path, run_where: str, value: Any, coords: dict[str, str],
                variables: dict[str, str] | None = None) -> Any:
    if not isinstance(value, str) or "{" not in value:
        return value
    names = {**(variables or {}), **coords}

    def repl(m: re.Match) -> str:
        if m.group(1) not in names:
            hint = (" (set by `workbench study`: run this matrix with `workbench study --matrix FILE`)"
                    if m.group(1) == "identified" else "")
            raise ScenarioError(f"{path}: {run_where}: a placeholder naming an axis ({', '.join(coords)}), "
                                f"got {{{m.group(1)}}}{hint}")
        return names[m.group(1)]

    out = _PLACEHOLDER.sub(repl, value)
    if out.startswith("file:"):
        out = "file:" + str((path.parent / Path(out[5:]).expanduser()).resolve())
    return out


def load_matrix(path: str | Path, only: dict | None = None, variables: dict[str, str] | None = None,
                exclude: list[dict] | None = None) -> Matrix:
    """Read a matrix file and expand it into runs (not yet validated as scenarios).

    Parameters
    ----------
    path : path-like
    only : dict, optional
        Axis name -> value names to keep (``{"seed": ["0"]}``: one seed).
    exclude : list of dict, optional
        More ``[[exclude]]`` entries (axis name -> value name or list of
        them), as the file's own: the study drops the Model 2 runs of a seed
        without a Model 2.
    variables : dict, optional
        Values of ``{name}`` placeholders that are not axes (an axis of the
        same name takes precedence).

    Raises
    ------
    ScenarioError
        For an unknown key, an empty axis, an axis key the base scenario does
        not have, or a bad base scenario file.
    """
    from workbench.inputs import resolve_path

    path = resolve_path(path, _fail, what="matrix file")
    data = _read(path, None, "(file)", "matrix file")
    if "axes" not in data and "fmus" in data:
        raise ScenarioError(f"{path}: a matrix file, this is a scenario file (fmus): "
                            f"run it with 'workbench run {path.name}'")
    for k in data:
        if k not in _TOP_KEYS:
            raise ScenarioError(f"{path}: {k}: a known key ({', '.join(_TOP_KEYS)})")
    if not isinstance(data.get("scenario"), str) or not data["scenario"]:
        raise ScenarioError(f"{path}: scenario: the path of the base scenario file (required key is missing)")
    base_path = resolve_path(path.parent / data["scenario"], _fail, referrer=path, key="scenario", what="scenario file")
    if not base_path.is_file():
        raise ScenarioError(f"{path}: scenario: an existing scenario file, {base_path} not found")
    base = _raw_scenario(base_path)
    from workbench.inputs import check_name

    name = data.get("name", path.stem)
    problem = check_name(name)
    if problem:
        raise ScenarioError(f"{path}: name: {problem}")
    common = []
    sets = data.get("set", {})
    if not isinstance(sets, dict):
        raise ScenarioError(f"{path}: set: a table of KEY = VALUE overrides")
    for k, v in _flatten(sets):
        key = _check_key(path, f"set.{k}", k, base, base_path)
        if not _is_scalar(v):
            raise ScenarioError(f"{path}: set.{k}: a number, boolean or string, got {a_value(v)}")
        common.append((key, _resolve_value(path, key, v)))
    axes_t = data.get("axes")
    if not isinstance(axes_t, dict) or not axes_t:
        raise ScenarioError(f"{path}: axes: a table of axes ([axes.NAME] with key and values) (required key is missing)")
    axes = []
    for aname, spec in axes_t.items():
        if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", aname):
            raise ScenarioError(f"{path}: axes.{aname}: an axis name of letters, digits and underscores")
        axes.append(_parse_axis(path, aname, spec, base, base_path))
    setters: dict[str, str] = {}
    for a in axes:  # two axes setting one key: the later would silently override the earlier
        for key in dict.fromkeys(k for ov in a.overrides for k, _ in ov):
            if key in setters:
                raise ScenarioError(f"{path}: axes.{a.name}: keys no other axis sets, axes.{setters[key]} "
                                    f"sets {key} too")
            setters[key] = a.name
    excludes = _excludes(path, list(data.get("exclude", [])) + list(exclude or []), axes)  # checked against the whole axes
    for aname, keep in (only or {}).items():
        hit = [a for a in axes if a.name == aname]
        if not hit:
            raise ScenarioError(f"{path}: axes.{aname}: an axis of the matrix ({', '.join(a.name for a in axes)}) "
                                "for the selection")
        a = hit[0]
        missing = [v for v in keep if v not in a.names]
        if missing or not keep:
            raise ScenarioError(f"{path}: axes.{aname}.values: values of the axis ({', '.join(a.names)}), "
                                f"got {', '.join(missing) or 'none'}")
        idx = [a.names.index(v) for v in a.names if v in keep]
        axes[axes.index(a)] = Axis(a.name, tuple(a.names[i] for i in idx), tuple(a.overrides[i] for i in idx))
    total = math.prod(len(a.names) for a in axes)
    if total > MAX_RUNS:
        sizes = " x ".join(f"{len(a.names)} {a.name}" for a in axes)
        raise ScenarioError(f"{path}: axes: at most {MAX_RUNS} runs in a matrix, got {sizes} = {total} runs")
    runs = []
    for combo in itertools.product(*(range(len(a.names)) for a in axes)):
        coords = tuple((a.name, a.names[i]) for a, i in zip(axes, combo))
        cdict = dict(coords)
        if any(all(cdict[a] in vals for a, vals in ex.items()) for ex in excludes):
            continue
        run_id = folder_name("_".join(f"{a}-{v}" for a, v in coords), MAX_NAME_LENGTH)  # bounded: hash suffix
        ov = dict(common)
        for a, i in zip(axes, combo):
            for k, v in a.overrides[i]:
                ov[k] = _substitute(path, f"axes.{a.name}.values.{a.names[i]}.{k}", v, cdict, variables)
        runs.append(RunSpec(run_id, coords, tuple(ov.items())))
    if not runs:
        raise ScenarioError(f"{path}: exclude: a selection that leaves at least one run, the [[exclude]] "
                            f"entries remove all {total} runs")
    return Matrix(path, name, str(data.get("description", "")), base_path, tuple(axes), tuple(runs))


def _excludes(path: Path, spec: Any, axes: list[Axis]) -> list[dict[str, set[str]]]:
    """The ``[[exclude]]`` entries as axis -> value names, checked against the axes."""
    if not isinstance(spec, list) or not all(isinstance(e, dict) and e for e in spec):
        raise ScenarioError(f"{path}: exclude: a list of tables ([[exclude]] with AXIS = VALUE or [VALUES])")
    by = {a.name: a for a in axes}
    out = []
    for i, entry in enumerate(spec):
        ex = {}
        for aname, vals in entry.items():
            where = f"exclude[{i}].{aname}"
            if aname not in by:
                raise ScenarioError(f"{path}: {where}: an axis of the matrix ({', '.join(by)})")
            vals = vals if isinstance(vals, list) else [vals]
            names = [str(v) for v in vals]
            bad = [n for n in names if n not in by[aname].names]
            if bad or not names:
                raise ScenarioError(f"{path}: {where}: value names of the axis ({', '.join(by[aname].names)}), "
                                    f"got {', '.join(bad) or 'none'}")
            ex[aname] = set(names)
        out.append(ex)
    return out


def _flatten(d: dict, prefix: str = ""):
    for k, v in d.items():
        if isinstance(v, dict):
            yield from _flatten(v, f"{prefix}{k}.")
        else:
            yield f"{prefix}{k}", v


def run_overrides(run: RunSpec) -> dict[str, Any]:
    """The overrides of a run over the matrix's base scenario: its name and every key its axes and ``[set]`` give."""
    return {"name": run.run_id, **dict(run.overrides)}


def run_scenario_text(matrix: Matrix, run: RunSpec) -> str:
    """The run's scenario file, the record of what it runs: ``extends`` the base and sets :func:`run_overrides`.

    Written by tomli-w from the mapping; reading it gives the scenario
    ``load_scenario(matrix.base, overrides=run_overrides(run))`` gives.
    """
    import tomli_w

    from workbench.cosim.scenario_file import nest_overrides

    return (f"# run {run.run_id} of matrix {matrix.path}\n"
            + tomli_w.dumps({"extends": str(matrix.base), **nest_overrides(run_overrides(run))}))


def _file_digest(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


def scenario_hash(scenario) -> str:
    """SHA-256 of a loaded scenario's content (not its name or location).

    Covers the time grid, algorithm, seed, FMUs and their parameters,
    connections, recording and metrics, plus the contents of every file a
    parameter names and of every FMU given by path. The workbench's own FMUs
    count by name: a change of the workbench's code does not invalidate
    earlier results (``workbench batch --force`` reruns everything).
    """
    files: dict[str, str] = {}
    fmus = []
    for f in scenario.fmus:
        params = []
        for k, v in f.parameters:
            if isinstance(v, str) and len(v) < 4096 and Path(v).is_absolute() and Path(v).is_file():
                files[v] = _file_digest(Path(v))
            params.append([k, v])
        if not f.builtin:
            files[f.source] = _file_digest(Path(f.source))
        fmus.append([f.name, f.source, f.builtin, params, f.order if math.isfinite(f.order) else None])
    content = {
        "start": scenario.start, "stop": scenario.stop, "step": scenario.step, "algorithm": scenario.algorithm,
        "seed": scenario.seed, "fmus": fmus,
        "connections": [[c.src, c.dst, c.gain, c.offset] for c in scenario.connections],
        "record": list(scenario.record), "record_every": scenario.record_every,
        "metrics": None if scenario.metrics is None else [list(scenario.metrics.reference),
                                                          list(scenario.metrics.actual)],
        "files": files,
    }
    return hashlib.sha256(json.dumps(content, sort_keys=True).encode()).hexdigest()


def write_run_scenarios(matrix: Matrix, runs_dir: str | Path) -> dict[str, tuple[Path, Any, str]]:
    """Write every run's scenario file under ``runs_dir/<run_id>/`` and validate it.

    Returns
    -------
    dict
        run_id -> (scenario file, loaded Scenario, content hash).

    Raises
    ------
    ScenarioError
        Naming the matrix file, the run and the scenario's problem, before
        anything runs.
    """
    from workbench.cosim.scenario_file import load_scenario

    out: dict[str, tuple[Path, Any, str]] = {}
    root = Path(runs_dir)
    for run in matrix.runs:
        d = root / run.run_id
        d.mkdir(parents=True, exist_ok=True)
        f = d / "scenario.toml"
        text = run_scenario_text(matrix, run)
        if not f.is_file() or f.read_text() != text:
            f.write_text(text)
        try:
            sc = load_scenario(matrix.base, overrides=run_overrides(run))
        except WorkbenchError as exc:
            raise ScenarioError(f"{matrix.path}: run {run.run_id}: {exc}") from None
        out[run.run_id] = (f, sc, scenario_hash(sc))
    return out
