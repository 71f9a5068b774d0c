"""The house rules that tools check: ruff's lint (pyproject.toml's [tool.ruff]) over the
whole tree, mypy over the typed modules pyproject.toml's [tool.mypy] names, and the size
limits: no module over 450 lines, no function over 80 lines unless a comment in it says
why it is long (``# Long: ...``)."""

from __future__ import annotations

import ast
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import parsed_source

REPO = Path(__file__).resolve().parents[1]
MAX_MODULE_LINES = 450
MAX_FUNCTION_LINES = 80


def _sources():
    return sorted((REPO / "misalign").rglob("*.py"))


def test_no_module_over_the_limit():
    long = [
        f"{path.relative_to(REPO)}: {n} lines"
        for path in _sources()
        if (n := len(parsed_source(path)[0].splitlines())) > MAX_MODULE_LINES
    ]
    assert not long, "split these along their seams:\n" + "\n".join(long)


def long_functions(
    source: str, name: str = "<source>", tree: ast.Module | None = None
) -> list[str]:
    """Functions over the limit whose body does not say why (a ``# Long:`` comment);
    ``tree`` is the source's, when it was parsed already."""
    lines = source.splitlines()
    found = []
    for node in ast.walk(tree or ast.parse(source)):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            length = node.end_lineno - node.lineno + 1
            body = "\n".join(lines[node.lineno - 1 : node.end_lineno])
            if length > MAX_FUNCTION_LINES and "# Long:" not in body:
                found.append(f"{name}:{node.lineno} {node.name}: {length} lines")
    return found


def test_no_long_function_without_a_reason():
    found = [
        entry
        for path in _sources()
        for entry in long_functions(
            parsed_source(path)[0], str(path.relative_to(REPO)), parsed_source(path)[1]
        )
    ]
    assert not found, "shorten these or say why they are long (# Long: ...):\n" + "\n".join(found)


def test_the_function_check_sees_a_long_function():
    body = "\n".join(f"    x{i} = {i}" for i in range(MAX_FUNCTION_LINES))
    assert long_functions(f"def f():\n{body}\n") == ["<source>:1 f: 81 lines"]
    assert long_functions(f"def f():\n    # Long: a table\n{body}\n") == []


def _tool(name):
    if shutil.which(name) is None and not _module_available(name):
        pytest.fail(f"{name} is not installed: pip install -e '.[test]' installs it")
    return [sys.executable, "-m", name]


def _module_available(name):
    import importlib.util

    return importlib.util.find_spec(name) is not None


def test_ruff_finds_nothing():
    result = subprocess.run(
        [*_tool("ruff"), "check", "--no-cache", "misalign", "tests", "bench"],
        cwd=REPO,
        capture_output=True,
        text=True,
    )
    assert result.returncode == 0, result.stdout + result.stderr


def test_the_code_is_as_ruff_formats_it():
    result = subprocess.run(
        [*_tool("ruff"), "format", "--check", "--no-cache", "misalign", "tests", "bench"],
        cwd=REPO,
        capture_output=True,
        text=True,
    )
    assert result.returncode == 0, "run `ruff format misalign tests bench`:\n" + result.stdout


def test_mypy_finds_nothing_in_the_typed_modules():
    # The files come from [tool.mypy] in pyproject.toml.
    result = subprocess.run([*_tool("mypy")], cwd=REPO, capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr
