"""Artefacts flow one way: the import graph (module-level and function-level imports alike)
has no cycle, methods, analyses, transforms and losses never reach the trainer or the stage
layer, and transforms, losses and analyses never import a method (docs/architecture.md)."""

from __future__ import annotations

import ast
from pathlib import Path

from tests.conftest import ROOT

PACKAGES = ("infodist",)
#: What the loop's components may not import: the loop itself and the layers above it.
UPWARD = (
    "infodist.loop.trainer",
    "infodist.stages.cache",
    "infodist.stages.curriculum",
    "infodist.train",
)
COMPONENTS = (
    "infodist.methods",
    "infodist.analysis",
    "infodist.transforms",
    "infodist.losses",
)


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def first_party_imports(path: Path, modules: set[str]) -> set[str]:
    """Every first-party module ``path`` imports, anywhere in the file."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module] + [f"{node.module}.{alias.name}" for alias in node.names]
        else:
            continue
        found.update(name for name in names if name in modules)
    return found


def import_graph() -> dict[str, set[str]]:
    files = [p for package in PACKAGES for p in (ROOT / package).rglob("*.py")]
    modules = {module_name(p) for p in files}
    return {module_name(p): first_party_imports(p, modules) - {module_name(p)} for p in files}


def test_components_never_import_the_loop_or_the_stage_layer():
    offending = {
        module: sorted(i for i in imports if i in UPWARD)
        for module, imports in import_graph().items()
        if module.startswith(COMPONENTS)
    }
    assert {m: i for m, i in offending.items() if i} == {}


#: Generic components (what a method's config plugs together) and the analyses of any run.
GENERIC_COMPONENTS = ("infodist.transforms", "infodist.losses", "infodist.analysis")


def test_components_and_analyses_never_import_a_method():
    """A transform, loss or analysis that needs something of a method's (InfODist's proximity
    ensemble) defines the interface it takes (``ProximityModel``); the method implements it."""
    offending = {
        module: sorted(i for i in imports if i.startswith("infodist.methods"))
        for module, imports in import_graph().items()
        if module.startswith(GENERIC_COMPONENTS)
    }
    assert {m: i for m, i in offending.items() if i} == {}


#: The generic layers: the PPO loop and its collection, the envs, the run files and scores.
GENERIC = ("infodist.loop", "infodist.envs", "infodist.runs")
PLUGGED_IN = ("infodist.methods", "infodist.analysis", "infodist.transforms", "infodist.losses")


def test_the_loop_and_the_envs_know_no_method_or_analysis():
    """Methods and analyses reach the loop only through the config (hooks, transforms, a
    loss factory); the vector env steps whatever wrappers a hook declares."""
    offending = {
        module: sorted(i for i in imports if i.startswith(PLUGGED_IN))
        for module, imports in import_graph().items()
        if module.startswith(GENERIC)
    }
    assert {m: i for m, i in offending.items() if i} == {}


def test_the_import_graph_has_no_cycle():
    graph = import_graph()
    # a package's __init__ re-exporting its modules is not a dependency of those modules
    state: dict[str, int] = {}
    cycle: list[str] = []

    def visit(node: str, stack: list[str]) -> bool:
        state[node] = 1
        for nxt in sorted(graph.get(node, ())):
            if nxt.startswith(f"{node}.") or node.startswith(f"{nxt}.") and nxt in PACKAGES:
                continue
            if state.get(nxt) == 1:
                cycle.extend([*stack[stack.index(nxt) :], nxt] if nxt in stack else [node, nxt])
                return True
            if state.get(nxt) is None and visit(nxt, [*stack, nxt]):
                return True
        state[node] = 2
        return False

    for module in sorted(graph):
        if state.get(module) is None and visit(module, [module]):
            break
    assert not cycle, " -> ".join(cycle)


def test_only_infodist_is_installed_and_the_top_level_folders_are_its_own():
    """``pip install`` puts nothing top-level but ``infodist`` and Hydra's plugin namespace
    (one module naming the population launcher, which Hydra loads only from there) into
    site-packages; the design card's ``transforms/`` and ``losses/`` are the installed
    ``infodist.transforms`` and ``infodist.losses``, not packages of their own."""
    import tomllib

    project = tomllib.loads((ROOT / "pyproject.toml").read_text())
    found = project["tool"]["setuptools"]["packages"]["find"]["include"]
    assert found == ["infodist*", "hydra_plugins*"]
    shim = sorted(p.relative_to(ROOT).as_posix() for p in (ROOT / "hydra_plugins").rglob("*.py"))
    assert shim == ["hydra_plugins/infodist_population/__init__.py"]
    from hydra_plugins.infodist_population import PopulationLauncher
    from infodist.launcher import PopulationLauncher as Implementation

    assert PopulationLauncher.__bases__ == (Implementation,)
    for name in ("transforms", "losses"):
        assert (ROOT / name).resolve() == (ROOT / "infodist" / name).resolve()


#: What the lowest layers may import of the project: each other, the errors, the run files.
ENVS_MAY_IMPORT = ("infodist.envs", "infodist.errors", "infodist.devices")
REPORT_SIDE = ("infodist.runs", "infodist.report")
REPORT_MAY_IMPORT = ("infodist.runs", "infodist.errors", "infodist.cli", "infodist.report")
COMMANDS = (
    "infodist.train",
    "infodist.report",
    "infodist.evaluate",
    "infodist.reward_quality",
    "infodist.proximity_map",
    "infodist.visualize",
)


def imports_outside(prefixes: tuple[str, ...], allowed: tuple[str, ...]) -> dict[str, list[str]]:
    """Modules under ``prefixes`` importing a first-party module outside ``allowed``."""
    offending = {
        module: sorted(
            i for i in imports if not any(i == a or i.startswith(f"{a}.") for a in allowed)
        )
        for module, imports in import_graph().items()
        if any(module == p or module.startswith(f"{p}.") for p in prefixes)
    }
    return {m: i for m, i in offending.items() if i}


def test_the_envs_import_nothing_above_them():
    """Envs, the oracle and the state graph are the bottom layer: a new env needs nothing
    from the loop, the stages, a method or the run files."""
    assert imports_outside(("infodist.envs",), ENVS_MAY_IMPORT) == {}


def test_the_report_and_the_run_files_read_files_only():
    """The report and ``infodist.runs`` never import the loop, the envs, a method or a
    command that trains or loads policies: a copied run directory is all they need."""
    assert imports_outside(REPORT_SIDE, REPORT_MAY_IMPORT) == {}


def test_no_command_imports_another():
    """A command's logic lives in a module below it, which any command may share."""
    graph = import_graph()
    offending = {c: sorted(i for i in graph[c] if i in COMMANDS and i != c) for c in COMMANDS}
    assert {c: i for c, i in offending.items() if i} == {}


def test_the_loop_imports_only_the_envs_the_run_files_and_the_config():
    """The loop gets methods, analyses, transforms and losses through the config only, and
    never reaches the stage layer or a command above it."""
    allowed = ("infodist.loop", "infodist.envs", "infodist.runs", "infodist.errors")
    assert imports_outside(("infodist.loop",), (*allowed, "infodist.config")) == {}
