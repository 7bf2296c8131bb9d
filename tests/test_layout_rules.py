"""Rules of the package layout: imports at module level (except at the CLI edge), and a light command line."""

from __future__ import annotations

import ast
import subprocess
import sys

import pytest

from .conftest import REPO

PACKAGE = REPO / "paper_repro"

# Files that may still import inside a function, each with why. Everything else outside paper_repro/cli/ may not:
# a function-local import hides a dependency (and an import cycle) from the module's head.
LOCAL_IMPORTS_ALLOWED: dict[str, str] = {}  # none today


def _allowed(relative: str) -> bool:
    return any(relative == key or (key.endswith("/") and relative.startswith(key)) for key in LOCAL_IMPORTS_ALLOWED)


def _function_local_imports(tree: ast.AST) -> list[tuple[int, str]]:
    found = []

    def walk(node: ast.AST, in_function: bool) -> None:
        for child in ast.iter_child_nodes(node):
            if in_function and isinstance(child, ast.Import | ast.ImportFrom):
                found.append((child.lineno, ast.unparse(child)))
            walk(child, in_function or isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda))

    walk(tree, False)
    return found


def test_no_function_local_imports_outside_the_cli():
    offenders = []
    for path in sorted(PACKAGE.rglob("*.py")):
        relative = path.relative_to(PACKAGE).as_posix()
        if relative.startswith("cli/") or _allowed(relative):
            continue
        offenders += [
            f"paper_repro/{relative}:{line}: {text}"
            for line, text in _function_local_imports(ast.parse(path.read_text()))
        ]
    assert not offenders, "imports inside functions (move them to the module's head):\n" + "\n".join(offenders)


def test_the_checker_finds_a_local_import():
    source = "import os\n\ndef f():\n    import json\n    return json\n\nclass C:\n    def m(self):\n"
    tree = ast.parse(source + "        from x import y\n")
    assert [line for line, _ in _function_local_imports(tree)] == [4, 9]


def _imported(module: str) -> set[str]:
    code = f"import sys, {module}; print(' '.join(sorted(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, check=True).stdout
    return set(out.split())


HEAVY = {"tensorflow", "keras", "matplotlib", "cv2", "trimesh"}


@pytest.mark.parametrize(
    ("module", "not_loaded"),
    [
        ("paper_repro.cli", HEAVY | {"scipy", "pandas", "evo"}),  # paper-repro --help and the parser
        ("paper_repro.report.table2", HEAVY | {"evo"}),  # table2
        ("paper_repro.report.check", HEAVY),  # check --committed
        ("paper_repro.scoring.trajectory_errors", HEAVY),  # evaluate
        ("paper_repro.scoring.gains", HEAVY),  # check --committed reads calibration.json
        ("paper_repro.scoring.shipped_weights", HEAVY),  # check --committed verifies the shipped weights
        ("paper_repro.tum.sequences", HEAVY | {"scipy"}),  # download
    ],
)
def test_light_commands_do_not_load_heavy_libraries(module, not_loaded):
    assert not _imported(module) & not_loaded


# Where a print() may stand: the command line prints, and the bench (outside the core: its tables and progress).
PRINTS_ALLOWED = ("cli/", "bench/")


def test_library_code_logs_instead_of_printing():
    """Library functions return results and report progress through logging (paper_repro.log); only the command line
    and the bench print."""
    offenders = []
    for path in sorted(PACKAGE.rglob("*.py")):
        relative = path.relative_to(PACKAGE).as_posix()
        if relative.startswith(PRINTS_ALLOWED):
            continue
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "print":
                offenders.append(f"{relative}:{node.lineno}")
    assert offenders == [], offenders
