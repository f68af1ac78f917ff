"""The layer rules of README "Layout", read from the import statements of every file (also the
imports inside functions): who may import whom follows from the folder, and no file-level
import circle exists among reconfig, envs and train."""

import ast
import graphlib
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("reconfig", "envs", "train")
#: Layer folder of reconfig -> the layer folders its modules may import (besides itself).
MAY_IMPORT = {
    "core": set(),
    "plan": {"core"},
    "arm": {"core"},
    "physics": {"core", "arm"},
    "view": {"core", "arm"},
}
LAYERS = (*MAY_IMPORT, "commands")


def _module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for pkg in PACKAGES for p in sorted((ROOT / pkg).rglob("*.py"))}


MODULES = _modules()


def _imports(path: Path) -> set[str]:
    """Modules of reconfig, envs and train that the file imports anywhere (``from a import b``
    counts as ``a.b`` when ``a.b`` is a module)."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [f"{node.module}.{a.name}" if f"{node.module}.{a.name}" in MODULES else node.module
                     for a in node.names]
        else:
            continue
        out.update(n for n in names if n.split(".")[0] in PACKAGES)
    return out


IMPORTS = {name: _imports(path) for name, path in MODULES.items()}


def _layer(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if parts[0] == "reconfig" and len(parts) > 2 and parts[1] in LAYERS else None


def test_every_module_of_reconfig_sits_in_a_layer_folder():
    # only the entry points stay at the top: the CLI, python -m reconfig and python -m reconfig.demo
    top = {m for m in MODULES if m.startswith("reconfig.") and m.count(".") == 1 and m.split(".")[1] not in LAYERS}
    assert top == {"reconfig.cli", "reconfig.__main__", "reconfig.demo"}


@pytest.mark.parametrize("module", sorted(m for m in MODULES if m.startswith("reconfig")))
def test_reconfig_reaches_envs_and_train_only_from_its_commands(module):
    layer = _layer(module)
    if layer == "commands":
        return
    wrong = sorted(i for i in IMPORTS[module] if i.split(".")[0] in ("envs", "train"))
    assert not wrong, f"{module} imports {wrong}; only reconfig.commands may"
    if layer is not None:
        allowed = MAY_IMPORT[layer] | {layer}
        wrong = sorted(i for i in IMPORTS[module] if i.startswith("reconfig.") and _layer(i) not in allowed
                       and i not in ("reconfig", f"reconfig.{_layer(i)}"))
        assert not wrong, f"{module} ({layer}) imports {wrong}; {layer} may import {sorted(allowed)}"


def test_the_arm_imports_nothing_of_physics():
    wrong = {m: sorted(i for i in IMPORTS[m] if i.startswith("reconfig.physics")) for m in MODULES
             if _layer(m) == "arm"}
    assert not any(wrong.values()), wrong


@pytest.mark.parametrize("package", ["envs", "train"])
def test_envs_and_train_use_the_library_not_the_cli(package):
    wrong = {m: sorted(i for i in IMPORTS[m] if i.startswith(("reconfig.commands", "reconfig.cli", "reconfig.demo")))
             for m in MODULES if m.split(".")[0] == package}
    assert not any(wrong.values()), wrong


def test_no_import_circle():
    graph = {m: {i for i in IMPORTS[m] if i in MODULES and i != m} for m in MODULES}
    try:
        list(graphlib.TopologicalSorter(graph).static_order())
    except graphlib.CycleError as err:
        pytest.fail(f"import circle: {' -> '.join(err.args[1])}")


def test_the_rules_see_the_imports():
    # the checks above read real edges: a wrong edge would be found
    assert "reconfig.arm.constants" in IMPORTS["reconfig.physics.mjmodel"]
    assert "train.policy_planner" in IMPORTS["reconfig.commands.planners"]
    assert _layer("reconfig.commands.planners") == "commands" and _layer("reconfig.cli") is None


def test_training_and_the_arm_import_without_mujoco():
    # a GPU machine without mujoco can train and plan arm motion: physics is the only user of it
    code = ("import sys; sys.modules['mujoco'] = None; import train.loop, reconfig.arm.handling, "
            "reconfig.arm.feasibility, reconfig.commands.planners")
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
