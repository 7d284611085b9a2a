"""The package layout by concern (controller/*/__init__.py): lower packages never import higher ones.

Read from the source with ``ast`` (every ``import`` and ``from … import`` of every module, functions'
deferred imports included), and checked once more by importing the paper's maths in a fresh interpreter.
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "controller"

#: What each part of ``controller`` may import from the others (besides itself).
ALLOWED: dict[str, set[str]] = {
    "errors": set(),
    "wbc": {"errors", "_native"},
    "robot": {"errors"},
    "baselines": {"errors", "wbc"},
    "scenarios": {"errors", "wbc", "baselines", "robot"},
    "runtime": {"errors", "wbc", "baselines", "robot", "scenarios"},
    "bus": {"errors", "wbc", "baselines", "robot", "scenarios", "runtime"},
    "bench": {"errors", "wbc", "baselines", "robot", "scenarios", "runtime", "bus"},
}
#: Third-party packages a part must not import.
FORBIDDEN: dict[str, set[str]] = {
    "wbc": {"zenoh", "viser", "mujoco", "threading", "multiprocessing", "matplotlib"},
    "robot": {"zenoh", "viser", "threading", "multiprocessing"},
    "baselines": {"zenoh", "viser", "mujoco", "threading", "multiprocessing"},
    "scenarios": {"zenoh", "viser", "threading", "multiprocessing"},
    "runtime": {"zenoh", "viser"},
}


def _part(module: Path) -> str:
    relative = module.relative_to(PACKAGE).with_suffix("")
    return relative.parts[0]


def _imports(module: Path) -> set[str]:
    """Every module named by an import statement of ``module`` (absolute names)."""
    names: set[str] = set()
    for node in ast.walk(ast.parse(module.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module is not None and node.level == 0:
            names.add(node.module)
            if node.module == "controller":  # from controller import x
                names.update(f"controller.{alias.name}" for alias in node.names)
    return names


def test_every_module_lives_in_a_part_of_the_layout() -> None:
    """A new top-level module or package has to be placed in the layering on purpose."""
    tops = {_part(m) for m in PACKAGE.rglob("*.py")} - {"__init__"}
    assert tops <= set(ALLOWED) | {"cli"}, f"not in the layering: {sorted(tops - set(ALLOWED) - {'cli'})}"


def test_lower_parts_never_import_higher_ones() -> None:
    broken: list[str] = []
    for module in sorted(PACKAGE.rglob("*.py")):
        part = _part(module)
        if part in ("cli", "__init__"):
            continue
        for name in sorted(_imports(module)):
            top = name.split(".")[0]
            if top == "controller" and "." in name:
                target = name.split(".")[1]
                if target != part and target not in ALLOWED[part]:
                    where = module.relative_to(ROOT)
                    broken.append(f"{where} imports {name} ({part} may not import {target})")
            elif top in FORBIDDEN.get(part, set()):
                broken.append(f"{module.relative_to(ROOT)} imports {name} ({part} may not import {top})")
    assert not broken, "\n".join(broken)


def test_the_maths_imports_neither_the_runtime_nor_the_bus_nor_the_web() -> None:
    """``import controller.wbc`` and all its modules, in a fresh interpreter: what else came with it."""
    probe = (
        "import importlib, json, pkgutil, sys\n"
        "import controller.wbc\n"
        "for m in pkgutil.walk_packages(controller.wbc.__path__, 'controller.wbc.'):\n"
        "    importlib.import_module(m.name)\n"
        "print(json.dumps(sorted(sys.modules)))\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", probe], cwd=ROOT, capture_output=True, text=True, timeout=120, check=True
    )
    loaded = set(json.loads(result.stdout))
    assert "controller.wbc.step" in loaded  # the probe did import the maths
    ours = sorted(m for m in loaded if m.startswith("controller.") and not m.startswith("controller.wbc"))
    assert set(ours) <= {"controller.errors", "controller._native"}, ours
    foreign = sorted(m for m in loaded if m.split(".")[0] in {"zenoh", "viser", "mujoco", "matplotlib"})
    assert not foreign, foreign
