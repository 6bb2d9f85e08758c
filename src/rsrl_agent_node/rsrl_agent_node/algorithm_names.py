"""The registered algorithm names without importing torch (for command lines that must start fast).

Reads the @register("name", ...) decorators of the modules in algorithms/ (agents.py first, then
the others by file name: the order registry.discover() imports them in), so it lists exactly what
rsrl_agent_node.algorithms.ALGORITHMS lists once torch is imported; tests/test_ros2_cli.py checks.
"""
from __future__ import annotations

import ast
from pathlib import Path
from typing import Tuple

ALGORITHMS_DIR = Path(__file__).resolve().parent / "algorithms"


def _registered(path: Path) -> list:
    names = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.ClassDef):
            for decorator in node.decorator_list:
                if (isinstance(decorator, ast.Call) and getattr(decorator.func, "id", None) == "register"
                        and decorator.args and isinstance(decorator.args[0], ast.Constant)):
                    names.append(str(decorator.args[0].value))
    return names


def algorithm_names() -> Tuple[str, ...]:
    files = sorted(p for p in ALGORITHMS_DIR.glob("*.py") if not p.name.startswith("_"))
    files.sort(key=lambda p: p.name != "agents.py")
    return tuple(name for path in files for name in _registered(path))
