"""The layers point one way: one rule, :data:`MAY_IMPORT`, for every package and top-level module of ``workbench/``.

Every import is read with ``ast`` from the source, those inside functions
included, so that a lazy import cannot reach up unseen. The README's table
"what each layer may import" is this rule, row by row (checked here too).
"""

import ast
import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "workbench"
README = ROOT.parent / "README.md"

_BOTTOM = {"errors", "inputs", "extends", "tables", "output_dirs", "termination"}
_FMU = _BOTTOM | {"robot", "plant", "control", "fmi"}
_COSIM = _FMU | {"fmu"}
_EXPERIMENTS = _COSIM | {"cosim", "identification"}
_BATCH = _COSIM | {"cosim"}
_STUDY = _EXPERIMENTS | _BATCH | {"experiments", "batch"}
_API = _STUDY | {"study"}

#: Package (or top-level module; ``__init__`` is ``workbench/__init__.py``) -> the workbench packages it may
#: import besides itself. Bottom to top: data flows one way.
MAY_IMPORT = {
    "errors": set(),
    "inputs": {"errors"},
    "extends": {"errors", "inputs"},
    "tables": set(),
    "output_dirs": {"errors"},
    "termination": set(),
    "robot": _BOTTOM,
    "plant": _BOTTOM | {"robot"},
    "control": _BOTTOM | {"robot"},
    "identification": _BOTTOM | {"robot"},
    "fmi": {"errors"},
    "fmu": _FMU,
    "cosim": _COSIM,
    "experiments": _EXPERIMENTS,
    "batch": _BATCH,
    "study": _STUDY,
    "api": _API,
    "cli": _API | {"api", "__init__"},
    "__init__": {"errors", "api"},
    "__main__": {"cli"},
}

#: Third-party packages a layer may import, where the rule limits them (the standard library is always allowed).
MAY_IMPORT_THIRD_PARTY = {
    "errors": set(),
    "inputs": set(),
    "extends": set(),
    "output_dirs": set(),
    "termination": set(),
    "tables": {"pandas", "matplotlib"},
    "identification": {"numpy", "scipy", "cvxpy"},
    "fmi": {"numpy", "fmpy", "lxml"},
}

#: Modules of the engine that run a scenario once its FMU files are known: they never reach the builders.
MASTER_MODULES = ("master", "plan", "steps", "observers", "isolate", "check", "run_result", "scenario_types")


def _files(package: str) -> list[Path]:
    folder = ROOT / package
    return sorted(folder.rglob("*.py")) if folder.is_dir() else [ROOT / f"{package}.py"]


def imports_of(path: Path) -> set[str]:
    """Every module ``path`` imports, at module level or inside functions (relative imports made absolute)."""
    parts = ("workbench", *path.relative_to(ROOT).with_suffix("").parts)
    package = parts[:-1]  # what a relative import of level 1 starts from (for __init__.py: the package itself)
    found = set()
    tree = ast.parse(path.read_text(), str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and _is_dynamic_import(node.func) and node.args:
            found.update(_dynamic_targets(node.args[0], tree))
        elif isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - node.level + 1]
                found.add(".".join((*base, node.module) if node.module else base))
            else:
                found.add(node.module)
    return found


def _is_dynamic_import(func: ast.expr) -> bool:
    """``importlib.import_module``, a bare ``import_module`` or ``__import__``."""
    if isinstance(func, ast.Attribute):
        return func.attr == "import_module"
    return isinstance(func, ast.Name) and func.id in ("import_module", "__import__")


_DOTTED = re.compile(r"^workbench(\.\w+)*$")


def _dynamic_targets(arg: ast.expr, tree: ast.Module) -> set[str]:
    """The modules a dynamic import's argument can name.

    A string constant names itself; ``pkg + ".robot.kernels"`` (the bundled FMUs' package prefix, which is the
    workbench's own or its copy inside an FMU) names ``workbench.robot.kernels``; any other expression (a
    variable, a loop over a table) can name every ``"workbench..."`` string constant of the file, so each of
    them counts as imported.
    """
    if isinstance(arg, ast.Constant) and isinstance(arg.value, str):
        return {arg.value}
    if (isinstance(arg, ast.BinOp) and isinstance(arg.op, ast.Add) and isinstance(arg.right, ast.Constant)
            and isinstance(arg.right.value, str) and arg.right.value.startswith(".")):
        return {"workbench" + arg.right.value}
    return {n.value for n in ast.walk(tree)
            if isinstance(n, ast.Constant) and isinstance(n.value, str) and _DOTTED.match(n.value)}


def _workbench_target(module: str) -> str | None:
    p = module.split(".")
    if p[0] != "workbench":
        return None
    return p[1] if len(p) > 1 else "__init__"


def test_the_rule_names_every_package_and_module():
    """A new package or top-level module of ``workbench/`` is not left outside the rule."""
    present = {p.stem for p in ROOT.glob("*.py")} | {p.name for p in ROOT.iterdir() if (p / "__init__.py").is_file()}
    assert present == set(MAY_IMPORT)


@pytest.mark.parametrize("package", sorted(MAY_IMPORT))
def test_package_imports_only_the_layers_below(package):
    allowed = MAY_IMPORT[package] | {package}
    bad = sorted(f"{f.relative_to(ROOT.parent)} imports {m}" for f in _files(package) for m in imports_of(f)
                 if (t := _workbench_target(m)) is not None and t not in allowed)
    assert bad == []


def test_no_layer_imports_one_that_may_import_it():
    """The rule itself is one-way: no two layers may import each other, directly or through others."""
    def reach(package, seen=()):
        return {q for p in MAY_IMPORT[package] - set(seen) for q in {p} | reach(p, (*seen, package))}

    assert sorted(p for p in MAY_IMPORT if p in reach(p)) == []


@pytest.mark.parametrize("package", sorted(MAY_IMPORT_THIRD_PARTY))
def test_package_third_party_imports(package):
    allowed = MAY_IMPORT_THIRD_PARTY[package]
    bad = sorted(f"{f.relative_to(ROOT.parent)} imports {m}" for f in _files(package) for m in imports_of(f)
                 if m.split(".")[0] not in ("workbench", *sys.stdlib_module_names, *allowed))
    assert bad == []


def test_only_the_command_line_reads_the_command_line():
    """No module below ``cli`` imports argparse: the lower layers take typed options, not a Namespace."""
    bad = sorted(str(f.relative_to(ROOT.parent)) for p in MAY_IMPORT if p != "cli" for f in _files(p)
                 if "argparse" in imports_of(f))
    assert bad == []


def test_every_command_is_a_module_of_the_command_line():
    """``workbench COMMAND`` is parsed in ``workbench/cli/COMMAND.py``, and every such module is a command."""
    from workbench.cli import COMMAND_MODULES

    files = {f"workbench.cli.{f.stem}" for f in (ROOT / "cli").glob("*.py") if f.stem != "__init__"}
    assert sorted(COMMAND_MODULES) == sorted(files)


@pytest.mark.parametrize("name", MASTER_MODULES)
def test_the_master_does_not_reach_the_builders(name):
    """The master runs FMU files it is given; only ``cosim.prepare`` (FMU files resolved) calls ``fmu``."""
    imports = imports_of(ROOT / "cosim" / f"{name}.py")
    assert sorted(m for m in imports if m.startswith("workbench.fmu") or m == "workbench.cosim.prepare") == []


def _readme_rows() -> list[list[str]]:
    text = README.read_text()
    start = text.index("| layer | may import from the workbench |")
    rows = []
    for line in text[start:].splitlines()[2:]:
        if not line.startswith("|"):
            break
        rows.append([c.strip() for c in line.strip("|").split("|")])
    return rows


def _names(cell: str) -> set[str]:
    return set(re.findall(r"`([^`]+)`", cell))


def test_the_readme_table_is_the_rule():
    """README, "what each layer may import": one row per layer, the same sets as :data:`MAY_IMPORT`."""
    rows = _readme_rows()
    table = {next(iter(_names(r[0]))): _names(r[1]) for r in rows}
    assert [len(_names(r[0])) for r in rows] == [1] * len(rows)
    assert table == MAY_IMPORT
    third = {next(iter(_names(r[0]))): _names(r[2]) for r in rows if r[2] != "any"}
    assert third == MAY_IMPORT_THIRD_PARTY


def test_the_check_sees_imports_inside_functions(tmp_path, monkeypatch):
    """A lazy import inside a function is an import (the rule would be empty otherwise)."""
    monkeypatch.setattr(sys.modules[__name__], "ROOT", tmp_path)
    f = tmp_path / "identification" / "x.py"
    f.parent.mkdir()
    f.write_text("def f():\n    from workbench.cosim.master import run_scenario\n    from . import wls\n"
                 "    from ..plant import Plant\n")
    assert imports_of(f) == {"workbench.cosim.master", "workbench.identification", "workbench.plant"}
    allowed = MAY_IMPORT["identification"] | {"identification"}
    assert sorted(t for m in imports_of(f) if (t := _workbench_target(m)) not in allowed) == ["cosim", "plant"]


@pytest.mark.parametrize("source, expected", [
    ("import importlib\ndef f():\n    importlib.import_module('workbench.cosim.master')\n", ["cosim"]),
    ("def f():\n    __import__('workbench.batch.execute')\n", ["batch"]),
    ("from importlib import import_module\ndef f(pkg):\n    import_module(pkg + '.study.verdict')\n", ["study"]),
    ("import importlib\nTABLE = {'a': 'workbench.api'}\ndef f(k):\n    importlib.import_module(TABLE[k])\n", ["api"]),
])
def test_the_check_sees_dynamic_imports(tmp_path, monkeypatch, source, expected):
    """An upward import written with ``importlib.import_module`` or ``__import__`` is an import too."""
    monkeypatch.setattr(sys.modules[__name__], "ROOT", tmp_path)
    f = tmp_path / "identification" / "x.py"
    f.parent.mkdir()
    f.write_text(source)
    allowed = MAY_IMPORT["identification"] | {"identification", None}
    assert sorted(t for m in imports_of(f) if (t := _workbench_target(m)) not in allowed) == expected


def test_import_workbench_stays_light():
    """``import workbench`` imports none of the heavy libraries; the public names arrive on first use."""
    import subprocess

    code = ("import sys, workbench; heavy = {'exudyn', 'fmpy', 'pythonfmu', 'matplotlib', 'scipy', 'cvxpy', 'pandas'}; "
            "print(sorted(heavy & set(sys.modules))); "
            "from workbench import load_scenario, run_scenario, identify, run_batch, export_controller; "
            "print(all(map(callable, (load_scenario, run_scenario, identify, run_batch, export_controller))))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split("\n")
    assert out[0] == "[]"
    assert out[1] == "True"
