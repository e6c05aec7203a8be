"""The FMI import layer sits at the bottom, and the master builds nothing: checked on the import statements.

Every ``import`` and ``from ... import`` of a module is read from its source
(module level and inside functions alike), so an import that runs only on
some path counts too.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from cosim_testfmus import build_c_fmu
from cosim_testfmus3 import build_fmi3_fmu
from workbench.fmi import open_instance, read_model
from workbench.fmi.fmi2 import FMI2Instance
from workbench.fmi.fmi3 import FMI3Instance

PACKAGE = Path(__file__).resolve().parents[1] / "workbench"

#: The engine's modules that run a scenario once its FMU files are known.
MASTER_MODULES = ("master", "plan", "steps", "isolate", "check", "outcome", "scenario_types")


def workbench_imports(path: Path) -> set[str]:
    """The ``workbench.*`` modules a source file imports."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            out.add(node.module)
    return {m for m in out if m == "workbench" or m.startswith("workbench.")}


@pytest.mark.parametrize("path", sorted((PACKAGE / "fmi").glob("*.py")), ids=lambda p: p.name)
def test_the_fmi_layer_imports_only_itself_and_the_errors(path):
    others = {m for m in workbench_imports(path) if not (m == "workbench.errors" or m.startswith("workbench.fmi"))}
    assert not others, f"{path.name} imports {sorted(others)}"


@pytest.mark.parametrize("name", MASTER_MODULES)
def test_the_master_does_not_reach_the_builders(name):
    imports = workbench_imports(PACKAGE / "cosim" / f"{name}.py")
    assert not {m for m in imports if m.startswith("workbench.fmu") or m == "workbench.cosim.prepare"}, imports


def test_open_instance_picks_the_fmi_version_of_the_model(tmp_path):
    two, three = read_model(build_c_fmu("CGain", tmp_path)), read_model(build_fmi3_fmu(tmp_path))
    assert (two.fmi_version, three.fmi_version) == ("2.0", "3.0")
    assert type(open_instance(two, "g")) is FMI2Instance
    assert type(open_instance(three, "d")) is FMI3Instance
