"""One name per concept: no two modules of the workbench share a file name, no two public functions or classes
share a name, and no module outside tests/ looks like a test file."""

import ast
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1] / "workbench"

#: The command modules' one shared name: the protocol cli/__init__.py calls on each of them.
PROTOCOL = {"add_subcommand"}


def _modules() -> list[Path]:
    return sorted(p for p in ROOT.rglob("*.py") if p.name != "__init__.py")


def test_no_two_modules_share_a_file_name():
    by_name = defaultdict(list)
    for p in _modules():
        by_name[p.name].append(str(p.relative_to(ROOT)))
    assert {n: ps for n, ps in by_name.items() if len(ps) > 1} == {}


def test_no_module_looks_like_a_test_file():
    assert [str(p.relative_to(ROOT)) for p in _modules() if p.name.startswith("test_")] == []


def test_no_two_public_functions_or_classes_share_a_name():
    where = defaultdict(list)
    for p in ROOT.rglob("*.py"):
        for node in ast.parse(p.read_text()).body:
            if isinstance(node, (ast.FunctionDef, ast.ClassDef)) and not node.name.startswith("_"):
                where[node.name].append(str(p.relative_to(ROOT)))
    assert {n: ps for n, ps in where.items() if len(ps) > 1 and n not in PROTOCOL} == {}


def test_no_library_module_reads_sys_argv():
    """Only the command line reads the command line (bench/ scripts are not the library)."""
    hits = [str(p.relative_to(ROOT)) for p in ROOT.rglob("*.py")
            if p.parent.name != "cli" and "sys.argv" in p.read_text()]
    assert hits == []
