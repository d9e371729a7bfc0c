"""The layer rules: a plugin imports the public API and the core libraries, never another
plugin's module; a notebook imports no plugin module; the data model imports no algorithm."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PLUGIN_PACKAGE = "workbench_plugins"
ALGORITHMS = ("workbench.vision", "workbench.robotics", "workbench.segmentation",
              "workbench.trajectory", "workbench.simulation", "workbench.framework")  # fmt: skip


def imported_modules(path: Path) -> set[str]:
    """Every module a file imports (absolute names; relative imports resolved to the package)."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.add(node.module)
            found.update(f"{node.module}.{alias.name}" for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level:
            found.add(".relative")
    return found


def plugin_of(path: Path) -> str:
    """The default plugin a file under plugins/ belongs to: its top-level module or package."""
    return path.relative_to(ROOT / "plugins").parts[0].removesuffix(".py")


def foreign_plugin_imports(path: Path) -> list[str]:
    """The modules of other default plugins that a plugin file imports (relative imports
    count: a plugin names what it imports in full)."""
    own = plugin_of(path)
    return sorted(
        name
        for name in imported_modules(path)
        if name == ".relative"
        or (name.startswith(f"{PLUGIN_PACKAGE}.") and name.split(".")[1] != own)
    )


def test_no_plugin_imports_another_plugin() -> None:
    offending = {
        str(path.relative_to(ROOT)): foreign
        for path in sorted((ROOT / "plugins").rglob("*.py"))
        if (foreign := foreign_plugin_imports(path))
    }
    assert offending == {}


def modules_importing(folder: str, prefixes: str | tuple[str, ...]) -> dict[str, list[str]]:
    """Each module under `folder` (from the root) that imports modules starting with one of
    `prefixes`, with those imports."""
    found = {
        str(path.relative_to(ROOT)): sorted(
            name for name in imported_modules(path) if name.startswith(prefixes)
        )
        for path in sorted((ROOT / folder).rglob("*.py"))
    }
    return {name: names for name, names in found.items() if names}


def test_no_notebook_imports_a_plugin_module() -> None:
    assert modules_importing("notebooks", PLUGIN_PACKAGE) == {}


def test_the_model_imports_no_algorithm() -> None:
    assert modules_importing("workbench/model", ALGORITHMS) == {}


def test_the_core_imports_no_plugin() -> None:
    assert modules_importing("workbench", PLUGIN_PACKAGE) == {}


def test_the_foreign_import_check_sees_one() -> None:
    """The check itself: a planner module importing the bundle plugin is caught."""
    probe = ROOT / "plugins" / "planning" / "_probe_for_layers_test.py"
    probe.write_text("from workbench_plugins.bundle import EnergySelector\n", encoding="utf-8")
    try:
        assert foreign_plugin_imports(probe) == [
            "workbench_plugins.bundle",
            "workbench_plugins.bundle.EnergySelector",
        ]
    finally:
        probe.unlink()


def test_no_source_module_over_600_lines() -> None:
    long = {
        str(path.relative_to(ROOT)): count
        for folder in ("workbench", "plugins", "notebooks", "benchmarks", "tests")
        for path in sorted((ROOT / folder).rglob("*.py"))
        if (count := len(path.read_text(encoding="utf-8").splitlines())) > 600
    }
    assert long == {}
