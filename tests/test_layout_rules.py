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


# The layers of paper_repro, bottom first: a module may import from its own package or top-level module, and from a
# lower layer; never from its own layer's other packages (train and predict share one, so neither imports the
# other) nor from a layer above. "paper_repro" is the root package itself (its __version__). Imports under
# ``if TYPE_CHECKING:`` are not run and are not counted. A package not listed here fails the test: place it.
LAYERS: tuple[tuple[str, ...], ...] = (
    ("paper_repro", "errors"),
    ("arg_types", "atomic", "geometry", "log", "memory", "modalities", "native_stderr", "user_files"),
    ("reproducible", "tum"),
    ("texture_pools",),  # checked at config load: below the config, which imports it
    ("variants",),  # the method variants: the config's deviations read them; no config or TensorFlow import
    ("config",),
    ("imu", "motion", "paths", "synth"),
    ("methods",),
    ("data", "models"),
    ("scoring",),  # running a network over a sequence, loading a trained one, scoring it
    ("baselines", "predict", "train"),
    ("pretrain",),  # trains with train's Keras objects; train reads its encoders through variants/pretrained_encoders
    ("report",),
    ("bench",),
    ("cli",),
    ("__main__",),  # python -m paper_repro
)


def _unit(module: str) -> str:
    """The package or top-level module of paper_repro that ``module`` (dotted, under paper_repro) belongs to."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else parts[0]


def _is_type_checking(node: ast.AST) -> bool:
    return isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test)


def _kit_imports(tree: ast.AST, module: str, is_package: bool, submodules: set[str]) -> set[str]:
    """The paper_repro modules ``module`` imports at run time (anywhere in it, TYPE_CHECKING blocks left out)."""
    found: set[str] = set()

    def walk(node: ast.AST) -> None:
        for child in ast.iter_child_nodes(node):
            if _is_type_checking(child):
                continue
            if isinstance(child, ast.Import):
                found.update(a.name for a in child.names if a.name.split(".")[0] == "paper_repro")
            elif isinstance(child, ast.ImportFrom):
                base = child.module or ""
                if child.level:
                    anchor = module.split(".")[: len(module.split(".")) - child.level + (1 if is_package else 0)]
                    base = ".".join(anchor + ([base] if base else []))
                if base.split(".")[0] == "paper_repro":
                    for alias in child.names:
                        name = f"{base}.{alias.name}"
                        found.add(name if name in submodules else base)
            walk(child)

    walk(tree)
    return found


def layer_violations(imports: dict[str, set[str]], layers: tuple[tuple[str, ...], ...]) -> list[str]:
    """Each import of ``imports`` (module -> the modules it imports) that goes up or sideways in ``layers``."""
    level = {unit: i for i, layer in enumerate(layers) for unit in layer}
    out = []
    for module, imported in sorted(imports.items()):
        unit = _unit(module)
        if unit not in level:
            out.append(f"{module}: paper_repro.{unit} is in no layer (add it to LAYERS)")
            continue
        for target in sorted(imported):
            other = _unit(target)
            if other == unit:
                continue
            if other not in level:
                out.append(f"{module} -> {target}: paper_repro.{other} is in no layer (add it to LAYERS)")
            elif level[other] >= level[unit]:
                way = "sideways, within its layer" if level[other] == level[unit] else "up"
                out.append(f"{module} -> {target} ({way}: {unit} -> {other})")
    return out


def _package_imports() -> dict[str, set[str]]:
    modules = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = ("paper_repro", *path.relative_to(PACKAGE).with_suffix("").parts)
        is_package = parts[-1] == "__init__"
        modules[".".join(parts[:-1] if is_package else parts)] = (path, is_package)
    submodules = set(modules)
    return {
        name: _kit_imports(ast.parse(path.read_text()), name, is_package, submodules)
        for name, (path, is_package) in modules.items()
    }


def test_imports_go_down_the_layers():
    """No upward import and no import between the packages of one layer (train and predict above all): the order of
    the packages is LAYERS."""
    violations = layer_violations(_package_imports(), LAYERS)
    assert not violations, "imports against the layers (tests/test_layout_rules.py LAYERS):\n" + "\n".join(violations)


def test_every_layer_is_in_the_package():
    """LAYERS names only what exists: a package renamed or removed leaves no stale entry."""
    units = {_unit(name) for name in _package_imports()}
    assert {unit for layer in LAYERS for unit in layer} == units


def test_the_layer_checker_finds_upward_and_sideways_imports():
    layers = (("low",), ("left", "right"), ("top",))
    imports = {
        "paper_repro.left.a": {"paper_repro.low", "paper_repro.left.b"},  # down, and within its own package: fine
        "paper_repro.top": {"paper_repro.left.a", "paper_repro.low.x"},  # down: fine
        "paper_repro.low.x": {"paper_repro.top"},  # up
        "paper_repro.right": {"paper_repro.left.a"},  # sideways: as predict -> train
        "paper_repro.stray": set(),  # in no layer
    }
    assert layer_violations(imports, layers) == [
        "paper_repro.low.x -> paper_repro.top (up: low -> top)",
        "paper_repro.right -> paper_repro.left.a (sideways, within its layer: right -> left)",
        "paper_repro.stray: paper_repro.stray is in no layer (add it to LAYERS)",
    ]


def test_the_import_reader_resolves_packages_and_skips_type_checking():
    source = (
        "from typing import TYPE_CHECKING\n"
        "from paper_repro import geometry, __version__\n"
        "import paper_repro.tum.files\n"
        "from .sibling import thing\n"
        "if TYPE_CHECKING:\n"
        "    from paper_repro.config import ExperimentConfig\n"
        "def f():\n"
        "    from paper_repro.train.loop import train\n"
    )
    submodules = {"paper_repro.geometry", "paper_repro.tum.files", "paper_repro.predict.sibling"}
    found = _kit_imports(ast.parse(source), "paper_repro.predict.run", False, submodules)
    assert found == {
        "paper_repro",
        "paper_repro.geometry",
        "paper_repro.tum.files",
        "paper_repro.predict.sibling",
        "paper_repro.train.loop",
    }
