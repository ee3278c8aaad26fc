"""chronos_py.core stays pure numpy maths: no I/O, no clocks, no zenoh/torch imports."""

import ast
from pathlib import Path

import chronos_py.core as core

FORBIDDEN_MODULES = {"zenoh", "torch", "time", "datetime", "socket", "os", "pathlib", "io",
                     "subprocess", "threading", "asyncio", "mcap", "rerun", "pygame", "yaml", "json"}
FORBIDDEN_CALLS = {"open", "print", "input"}


def _core_files():
    return sorted(Path(core.__file__).parent.glob("*.py"))


def test_core_imports_only_numpy_and_stdlib_maths():
    for path in _core_files():
        tree = ast.parse(path.read_text(), filename=str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                names = [a.name.split(".")[0] for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                names = [(node.module or "").split(".")[0]] if node.level == 0 else []
            else:
                continue
            bad = FORBIDDEN_MODULES.intersection(names)
            assert not bad, f"{path.name}:{node.lineno} imports {bad}"


def test_core_does_no_io():
    for path in _core_files():
        tree = ast.parse(path.read_text(), filename=str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Name):
                assert node.func.id not in FORBIDDEN_CALLS, f"{path.name}:{node.lineno} calls {node.func.id}()"
