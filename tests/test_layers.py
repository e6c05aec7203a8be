"""The layers point one way: each package imports only the packages below it (README, "What is where").

Every import is read with ``ast`` from the source, those inside functions
included, so that a lazy import cannot reach up unseen. The rule is checked
for the packages listed in :data:`MAY_IMPORT`.
"""

import ast
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "workbench"

_BELOW_ROBOT = {"errors", "inputs", "extends", "tables"}
#: The engine: the robot model, the laws, the plant, the FMI import layer ("fmi"), our FMUs and the master.
_ENGINE = _BELOW_ROBOT | {"robot", "control", "plant", "fmi", "fmu", "cosim"}

#: Package (or top-level module) -> the workbench packages it may import (its own always).
MAY_IMPORT = {
    "errors": set(),
    "inputs": {"errors"},
    "extends": {"errors", "inputs"},
    "tables": set(),
    "identification": {"errors", "robot"},
    "experiments": _ENGINE | {"identification"},
    "batch": _ENGINE,
    "study": _ENGINE | {"identification", "experiments", "batch"},
    "api": _ENGINE | {"identification", "experiments", "batch"},
    "cli": _ENGINE | {"identification", "experiments", "batch", "study", "api", "__init__"},
}

#: Third-party packages a package may import, where the rule limits them.
MAY_IMPORT_THIRD_PARTY = {
    "identification": {"numpy", "scipy", "cvxpy"},
    "errors": set(),
    "inputs": set(),
    "extends": set(),
    "tables": {"pandas", "matplotlib"},
}


def _files(package: str) -> list[Path]:
    folder = ROOT / package
    return sorted(folder.rglob("*.py")) if folder.is_dir() else [ROOT / f"{package}.py"]


def imports_of(path: Path) -> set[str]:
    """Every module ``path`` imports, at module level or inside functions (relative imports made absolute)."""
    parts = ("workbench", *path.relative_to(ROOT).with_suffix("").parts)
    package = parts[:-1]  # what a relative import of level 1 starts from (for __init__.py: the package itself)
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - node.level + 1]
                found.add(".".join((*base, node.module) if node.module else base))
            else:
                found.add(node.module)
    return found


def _workbench_target(module: str) -> str | None:
    p = module.split(".")
    if p[0] != "workbench":
        return None
    return p[1] if len(p) > 1 else "__init__"


@pytest.mark.parametrize("package", sorted(MAY_IMPORT))
def test_package_imports_only_the_layers_below(package):
    allowed = MAY_IMPORT[package] | {package}
    bad = sorted(f"{f.relative_to(ROOT.parent)} imports {m}" for f in _files(package) for m in imports_of(f)
                 if (t := _workbench_target(m)) is not None and t not in allowed)
    assert bad == []


@pytest.mark.parametrize("package", sorted(MAY_IMPORT_THIRD_PARTY))
def test_package_third_party_imports(package):
    allowed = MAY_IMPORT_THIRD_PARTY[package]
    bad = sorted(f"{f.relative_to(ROOT.parent)} imports {m}" for f in _files(package) for m in imports_of(f)
                 if m.split(".")[0] not in ("workbench", *sys.stdlib_module_names, *allowed))
    assert bad == []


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
