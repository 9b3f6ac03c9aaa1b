"""Properties of the codebase itself that a reader relies on."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_no_function_in_fmus_or_cosim_is_longer_than_60_lines():
    long = []
    for path in sorted((ROOT / "fmus").rglob("*.py")) + sorted((ROOT / "cosim").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                length = node.end_lineno - node.lineno + 1
                if length > 60:
                    long.append(f"{path.relative_to(ROOT)}:{node.lineno} {node.name} {length}")
    assert not long, long


def test_the_package_refers_to_nothing_outside_the_repository():
    for path in sorted((ROOT / "fmus").rglob("*.py")) + sorted((ROOT / "cosim").rglob("*.py")) + \
            sorted((ROOT / "cosim").rglob("*.toml")):
        text = path.read_text()
        for word in ("../shared", "DESIGN.md", "FMI-NOTES"):
            assert word not in text, (str(path.relative_to(ROOT)), word)
