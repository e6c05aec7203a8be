"""Scenario files: read, merge (``extends``) and validate a TOML scenario into an immutable spec.

A scenario says which FMUs take part, with which parameters, how their
variables are connected, what is recorded, and the time grid. :func:`load_scenario`
reads it into a frozen :class:`~workbench.cosim.scenario_types.Scenario` before anything is loaded
(:func:`~workbench.cosim.check.check_against_models` then checks it against the FMUs' model
descriptions before anything is instantiated); an SSP file is read by
:mod:`workbench.cosim.ssp_import`. Every problem is a
:class:`~workbench.errors.ScenarioError` with one line
``"<file>: <key>: <what was expected>"``.

File format (all times in s)::

    name = "pd-baseline"          # optional, default: the file's stem
    extends = "base.toml"         # optional, relative to this file; keys here override
    start = 0.0                   # optional, default 0
    stop = 2.0                    # required, > start
    step = 0.001                  # required, > 0: the communication step
    algorithm = "gauss-seidel"    # or "jacobi"
    seed = 0                      # int >= 0
    record = ["plant.q1", "traj.*"]   # "fmu.*" = every output of that FMU
    record_every = 1              # keep every n-th communication point

    [fmus.traj]
    fmu = "trajectory"            # a workbench FMU name, or a path to any .fmu
    order = 1                     # optional position in the Gauss-Seidel sweep
    implementation = "native"     # optional: "python" (default) or "native" (C, when a compiler is there)
    [fmus.traj.parameters]
    trajectory_file = "file:../trajectories/slow1.toml"   # "file:" = path relative to this file

    [[connections]]
    from = "traj.qd1"
    to = "ctrl.qd1"
    gain = 1.0                    # optional; to = gain * from + offset
    offset = 0.0                  # optional

    [metrics]                     # optional: RMS error of eq. (16)
    reference = ["traj.qd1", "traj.qd2", "traj.qd3"]
    actual = ["plant.q1", "plant.q2", "plant.q3"]

``extends`` merges by the one rule of :mod:`workbench.extends` (tables key by
key, any other value, lists included, replaced by the extending file's value).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Iterable, Mapping

from workbench.cosim.scenario_types import (ALGORITHMS, CONVERSIONS, FILE_PARAMETERS, MAX_STEPS, Connection, FMUSpec,
                                            Metrics, Scenario, n_steps, stop_problem)
from workbench.errors import ScenarioError
from workbench.extends import MAX_EXTENDS, load_extended, merge_tables
from workbench.inputs import a_value

__all__ = [
    "nest_overrides",
    "MAX_EXTENDS",
    "check_file_kind",
    "load_scenario",
]

_TOP_KEYS = ("name", "extends", "start", "stop", "step", "algorithm", "seed",
             "fmus", "connections", "record", "record_every", "metrics", "description")
_FMU_KEYS = ("fmu", "parameters", "order", "implementation")
_CONN_KEYS = ("from", "to", "gain", "offset", "convert")

_METRIC_KEYS = ("reference", "actual")


# -- reading and merging -----------------------------------------------------------


class _Src:
    """Provenance: which file set each dotted key (for error messages)."""

    def __init__(self, top: Path):
        self.top = top
        self.where: dict[str, Path] = {}

    def file(self, key: str) -> Path:
        k = key
        while k:
            if k in self.where:
                return self.where[k]
            k = k.rpartition(".")[0]
        return self.top

    def fail(self, key: str, expected: str) -> None:
        raise ScenarioError(f"{self.file(key)}: {key}: {expected}")


def _scenario_fail(path: Path, key: str | None, expected: str) -> ScenarioError:
    return ScenarioError(f"{path}: {key or '(file)'}: {expected}")


class _PathValue:
    """A relative path string together with the directory it is relative to."""

    __slots__ = ("text", "base", "origin")

    def __init__(self, text: str, base: Path, origin: Path):
        self.text, self.base, self.origin = text, base, origin

    def resolve(self, key: str | None = None) -> Path:
        from workbench.inputs import resolve_path

        text = self.text
        if not text.startswith("~") and not Path(text).is_absolute():
            text = str(self.base / text)
        return resolve_path(text, _scenario_fail, referrer=self.origin, key=key)


def _annotate_paths(data: dict, path: Path) -> None:
    """Wrap strings that are paths (FMU files, ``file:`` parameters) with their base dir."""
    fmus = data.get("fmus")
    if not isinstance(fmus, dict):
        return
    for spec in fmus.values():
        if not isinstance(spec, dict):
            continue
        fmu = spec.get("fmu")
        if isinstance(fmu, str) and _looks_like_path(fmu):
            spec["fmu"] = _PathValue(fmu, path.parent, path)
        params = spec.get("parameters")
        if isinstance(params, dict):
            for k, v in params.items():
                if isinstance(v, str) and v.startswith("file:"):
                    params[k] = _PathValue(v[5:], path.parent, path)


def _looks_like_path(text: str) -> bool:
    return text.endswith(".fmu") or "/" in text or "\\" in text


def _load_merged(path: Path, src: _Src) -> tuple[dict, list[Path]]:
    def prepare(file: Path, data: dict, depth: int) -> None:
        if depth == 0:
            _refuse_matrix(file, data)
        _annotate_paths(data, file)

    ext = load_extended(path, what="scenario file", fail=_scenario_fail, prepare=prepare)
    src.where.update(ext.origin)
    return ext.data, list(ext.files)


def _refuse_matrix(path: Path, data: dict) -> None:
    """Another kind of workbench file given where a scenario is expected: say what it is (and its command)."""
    if "fmus" in data:
        return
    if "axes" in data or "scenario" in data:
        # a study matrix names the models the study identifies ({identified}); any other runs as a batch
        command = "workbench study --matrix" if "{identified}" in repr(data.get("axes")) else "workbench batch"
        raise ScenarioError(f"{path}: (file): a scenario file, this is a matrix file (axes, scenario): "
                            f"run it with '{command} {path.name}'")
    for kind, keys in (("prototype", ("geometry", "bodies")), ("model", ("kind", "parameters")),
                       ("trajectory", ("nH", "q0"))):
        if all(k in data for k in keys):
            raise ScenarioError(f"{path}: (file): a scenario file, this is a {kind} file ({', '.join(keys)}); "
                                f"a scenario names it as a file: parameter of an FMU")


def check_file_kind(path: Path, kind: str) -> str | None:
    """Why ``path`` is not a readable file of ``kind`` (``trajectory``, ``prototype``, ``model``), or None."""
    from workbench.errors import WorkbenchError

    try:
        if kind == "trajectory":
            from workbench.robot.trajectory import load_trajectory

            load_trajectory(path)
        elif kind == "prototype":
            from workbench.robot.prototype import load_prototype

            load_prototype(path)
        elif kind == "model":
            from workbench.robot.dynamic_model import load_model
            from workbench.robot.physical import model_geometry, physical_problem

            problem, _ = physical_problem(model := load_model(path), model_geometry(model))
            if problem:
                return f"{path}: {problem}"
    except WorkbenchError as exc:
        return str(exc)
    return None


# -- validation of the file's own content --------------------------------------------


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _number(d: dict, key: str, src: _Src, default: float | None = None, required: bool = False) -> float:
    if key not in d:
        if required:
            src.fail(key, "a number (required key is missing)")
        return default  # type: ignore[return-value]
    v = d[key]
    if not _is_number(v):
        src.fail(key, f"a finite number, got {v!r}")
    return float(v)


def nest_overrides(overrides: Mapping[str, Any]) -> dict[str, Any]:
    """Dotted keys (``"fmus.ctrl.parameters.Kp1"``) and their values as nested tables, as TOML would read them."""
    out: dict[str, Any] = {}
    for key, value in overrides.items():
        *heads, last = key.split(".")
        table = out
        for h in heads:
            table = table.setdefault(h, {})
        table[last] = value
    return out


def load_scenario(path: str | Path, *, builtin_names: Iterable[str] | None = None,
                  overrides: Mapping[str, Any] | None = None) -> Scenario:
    """Read and validate a scenario file (and the files it extends), with typed overrides.

    Parameters
    ----------
    path : path-like
        The scenario TOML file.
    builtin_names : iterable of str, optional
        Names of the workbench's own FMUs; defaults to the registry of
        :mod:`workbench.fmu.builder`.
    overrides : mapping of str to value, optional
        Dotted keys and their values (``{"stop": 2.0, "fmus.ctrl.parameters.Kp1": 2.5e5}``) set over the
        file's, as a scenario that extends it would set them (the one way generated runs are made:
        identification experiments, batch runs). ``file:`` values are taken relative to ``path``'s folder;
        an error in an override names ``path`` and the key.

    Returns
    -------
    Scenario

    Raises
    ------
    ScenarioError
        On the first problem found, naming file, key and what was expected.
    """
    from workbench.inputs import resolve_path

    path = resolve_path(path, _scenario_fail, what="scenario file")
    if path.suffix in (".ssp", ".ssd") or (path / "SystemStructure.ssd").is_file():  # an SSP (workbench.cosim.ssp_import)
        from workbench.cosim.ssp_import import load_ssp

        return load_ssp(path)
    if builtin_names is None:
        from workbench.fmu.builder import registry_names

        builtin_names = registry_names()
    builtin = tuple(builtin_names)
    src = _Src(path)
    data, files = _load_merged(path, src)
    if overrides:
        over = nest_overrides(overrides)
        _annotate_paths(over, path)
        data = merge_tables(data, over)

    for k in data:
        if k not in _TOP_KEYS:
            src.fail(k, f"a known key ({', '.join(_TOP_KEYS)})")

    from workbench.inputs import check_name

    name = data.get("name", path.stem)
    problem = check_name(name)
    if problem:
        src.fail("name", problem)
    start = _number(data, "start", src, default=0.0)
    stop = _number(data, "stop", src, required=True)
    step = _number(data, "step", src, required=True)
    if step <= 0:
        src.fail("step", f"a communication step > 0 s, got {step:g}")
    if stop <= start:
        src.fail("stop", f"a stop time after start ({start:g} s), got {stop:g}")
    if n_steps(start, stop, step) < 1:
        src.fail("step", f"a step no longer than stop - start ({stop - start:g} s), got {step:g}")
    if n_steps(start, stop, step) > MAX_STEPS:
        src.fail("step", f"at most {MAX_STEPS:.0e} communication steps, (stop - start) / step = "
                         f"{(stop - start) / step:.4g}")
    if (problem := stop_problem(start, stop, step)) is not None:
        src.fail("stop", problem)
    algorithm = data.get("algorithm", "gauss-seidel")
    if algorithm not in ALGORITHMS:
        src.fail("algorithm", f"one of {', '.join(repr(a) for a in ALGORITHMS)}, got {algorithm!r}")
    seed = data.get("seed", 0)
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        src.fail("seed", f"an integer >= 0, got {seed!r}")
    record_every = data.get("record_every", 1)
    if not isinstance(record_every, int) or isinstance(record_every, bool) or record_every < 1:
        src.fail("record_every", f"an integer >= 1, got {record_every!r}")

    fmus = _parse_fmus(data, src, builtin)
    names = {f.name for f in fmus}
    connections = _parse_connections(data, src, names)
    record = _parse_refs(data, "record", src, names, allow_star=True)
    metrics = None
    if "metrics" in data:
        m = data["metrics"]
        if not isinstance(m, dict):
            src.fail("metrics", "a table with 'reference' and 'actual' lists")
        for k in m:
            if k not in _METRIC_KEYS:
                src.fail(f"metrics.{k}", "a known key (reference, actual)")
        ref = _parse_refs(m, "reference", src, names, prefix="metrics.", required=True)
        act = _parse_refs(m, "actual", src, names, prefix="metrics.", required=True)
        if len(ref) != len(act) or not ref:
            src.fail("metrics.actual", f"as many variables as metrics.reference ({len(ref)}), got {len(act)}")
        metrics = Metrics(ref, act)

    return Scenario(
        path=path, name=name, start=start, stop=stop, step=step, algorithm=algorithm,
        seed=seed, fmus=fmus, connections=connections, record=record,
        record_every=record_every, metrics=metrics, files=tuple(files),
    )


def _parse_fmus(data: dict, src: _Src, builtin: tuple[str, ...]) -> tuple[FMUSpec, ...]:
    fmus = data.get("fmus")
    if fmus is None:
        src.fail("fmus", "a table of FMUs ([fmus.NAME] with fmu = ...) (required key is missing)")
    if not isinstance(fmus, dict) or not fmus:
        src.fail("fmus", "a non-empty table of FMUs ([fmus.NAME] with fmu = ...)")
    specs = []
    for i, (name, spec) in enumerate(fmus.items()):
        key = f"fmus.{name}"
        if not name.isidentifier():
            src.fail(key, "an FMU name made of letters, digits and underscores")
        if not isinstance(spec, dict):
            src.fail(key, "a table with fmu = NAME or PATH")
        for k in spec:
            if k not in _FMU_KEYS:
                src.fail(f"{key}.{k}", f"a known key ({', '.join(_FMU_KEYS)})")
        if "fmu" not in spec:
            src.fail(f"{key}.fmu", "a workbench FMU name or a path to a .fmu file (required key is missing)")
        fmu = spec["fmu"]
        if isinstance(fmu, _PathValue):
            p = fmu.resolve(f"{key}.fmu")
            if not p.is_file():
                raise ScenarioError(f"{fmu.origin}: {key}.fmu: an existing .fmu file, {p} not found")
            source, is_builtin = str(p), False
        elif isinstance(fmu, str):
            if fmu not in builtin:
                src.fail(f"{key}.fmu", f"a workbench FMU name ({', '.join(builtin) or 'none registered'}) "
                                       f"or a path to a .fmu file, got {fmu!r}")
            source, is_builtin = fmu, True
        else:
            src.fail(f"{key}.fmu", f"a string (workbench FMU name or path), got {fmu!r}")
        order = spec.get("order", math.inf)
        if "order" in spec and not _is_number(order):
            src.fail(f"{key}.order", f"a number, got {order!r}")
        implementation = spec.get("implementation", "python")
        if implementation not in ("python", "native") or ("implementation" in spec and not is_builtin):
            src.fail(f"{key}.implementation", f"'python' or 'native' for a workbench FMU, got {implementation!r}")
        params = spec.get("parameters", {})
        if not isinstance(params, dict):
            src.fail(f"{key}.parameters", "a table of name = value")
        resolved = []
        file_params = []
        for pname, value in params.items():
            pkey = f"{key}.parameters.{pname}"
            if isinstance(value, _PathValue):
                p = value.resolve(pkey)
                if not p.exists():
                    raise ScenarioError(f"{value.origin}: {pkey}: an existing file, {p} not found")
                if not p.is_file():
                    raise ScenarioError(f"{value.origin}: {pkey}: a regular file, {p} is not one")
                kind = FILE_PARAMETERS.get((source, pname)) if is_builtin else None
                if kind is not None:
                    problem = check_file_kind(p, kind)
                    if problem:
                        raise ScenarioError(f"{value.origin}: {pkey}: a {kind} file ({problem})")
                value = str(p)
                file_params.append(pname)
            elif isinstance(value, dict) or isinstance(value, list):
                src.fail(pkey, f"a number, boolean or string, got {a_value(value)}")
            elif isinstance(value, float) and not math.isfinite(value):
                src.fail(pkey, f"a finite number, got {value!r}")
            elif not isinstance(value, (int, float, bool, str)):
                src.fail(pkey, f"a number, boolean or string, got {a_value(value)}")
            resolved.append((pname, value))
        specs.append((float(order), i, FMUSpec(name, source, is_builtin, tuple(resolved), float(order),
                                               tuple(file_params), implementation)))
    specs.sort(key=lambda t: (t[0], t[1]))
    return tuple(s for _, _, s in specs)


def _split_ref(text: Any, key: str, src: _Src, names: set[str], allow_star: bool = False) -> tuple[str, str]:
    if not isinstance(text, str) or "." not in text:
        src.fail(key, f"a string 'fmu.variable', got {text!r}")
    fmu, _, var = text.partition(".")
    if fmu not in names:
        src.fail(key, f"a variable of a declared FMU ({', '.join(sorted(names))}), got {text!r}")
    if not var or (var == "*" and not allow_star):
        src.fail(key, f"a string 'fmu.variable', got {text!r}")
    return fmu, var


def _parse_refs(d: dict, name: str, src: _Src, names: set[str], prefix: str = "",
                allow_star: bool = False, required: bool = False) -> tuple[str, ...]:
    key = prefix + name
    if name not in d:
        if required:
            src.fail(key, "a list of 'fmu.variable' strings (required key is missing)")
        return ()
    v = d[name]
    if not isinstance(v, list):
        src.fail(key, f"a list of 'fmu.variable' strings, got {a_value(v)}")
    for i, item in enumerate(v):
        _split_ref(item, f"{key}[{i}]", src, names, allow_star)
    return tuple(v)


def _parse_connections(data: dict, src: _Src, names: set[str]) -> tuple[Connection, ...]:
    conns = data.get("connections", [])
    if not isinstance(conns, list):
        src.fail("connections", "a list of tables {from = 'fmu.var', to = 'fmu.var'}")
    out = []
    for i, c in enumerate(conns):
        key = f"connections[{i}]"
        if not isinstance(c, dict):
            src.fail(key, "a table {from = 'fmu.var', to = 'fmu.var', gain = 1.0, offset = 0.0}")
        for k in c:
            if k not in _CONN_KEYS:
                src.fail(f"{key}.{k}", f"a known key ({', '.join(_CONN_KEYS)})")
        for k in ("from", "to"):
            if k not in c:
                src.fail(f"{key}.{k}", "a string 'fmu.variable' (required key is missing)")
        sf, sv = _split_ref(c["from"], f"{key}.from", src, names)
        df, dv = _split_ref(c["to"], f"{key}.to", src, names)
        gain = _number(c, "gain", _Prefixed(src, key), default=1.0)
        offset = _number(c, "offset", _Prefixed(src, key), default=0.0)
        convert = c.get("convert")
        if convert is not None and convert not in CONVERSIONS:
            src.fail(f"{key}.convert", f"one of {', '.join(repr(x) for x in CONVERSIONS)}, got {convert!r}")
        out.append(Connection(sf, sv, df, dv, gain, offset, key, convert))
    return tuple(out)


class _Prefixed:
    """A :class:`_Src` view that prefixes keys (for nested tables)."""

    def __init__(self, src: _Src, prefix: str):
        self.src, self.prefix = src, prefix

    def fail(self, key: str, expected: str) -> None:
        self.src.fail(f"{self.prefix}.{key}", expected)
