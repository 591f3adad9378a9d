"""The package structure (docs/design.md, "Layers"): imports run one way, and functions stay
short enough to read in one screen."""

from __future__ import annotations

import ast
import pathlib
import shutil
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
MAX_FUNCTION_LINES = 100
# Functions still over the limit, with their length: each is to be split, never extended. The
# test fails when one grows, when one drops under the limit (strike it off), or for a new one.
LONG_FUNCTIONS: dict[str, int] = {}


def test_import_contracts_hold():
  """`lint-imports` (the contracts in pyproject.toml: layers, no circles) passes."""
  exe = shutil.which("lint-imports") or str(pathlib.Path(sys.executable).parent / "lint-imports")
  if not pathlib.Path(exe).exists():
    pytest.skip("import-linter is not installed (pip install -e .[test])")
  out = subprocess.run([exe], cwd=ROOT, capture_output=True, text=True, timeout=300)
  assert out.returncode == 0, out.stdout + out.stderr


def test_library_never_imports_experiments():
  """Nothing under impjax/ or envs_mjx/ imports experiments/ (also inside functions)."""
  bad = []
  for path in _library_files():
    for node in ast.walk(ast.parse(path.read_text())):
      names = []
      if isinstance(node, ast.Import):
        names = [a.name for a in node.names]
      elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
        names = [node.module]
      bad += [
        f"{path.relative_to(ROOT)}:{node.lineno}" for n in names if n.split(".")[0] == "experiments"
      ]
  assert bad == []


def test_no_function_longer_than_the_limit():
  found = {}
  for path in _library_files():
    for node in ast.walk(ast.parse(path.read_text())):
      if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
        lines = node.end_lineno - node.lineno + 1
        if lines > MAX_FUNCTION_LINES:
          found[f"{path.relative_to(ROOT)}:{node.name}"] = lines
  grown = {k: n for k, n in found.items() if n > LONG_FUNCTIONS.get(k, MAX_FUNCTION_LINES)}
  fixed = sorted(set(LONG_FUNCTIONS) - set(found))
  assert grown == {} and fixed == [], (
    f"over {MAX_FUNCTION_LINES} lines: {grown}; now short: {fixed}"
  )


def _library_files() -> list[pathlib.Path]:
  return sorted(p for pkg in ("impjax", "envs_mjx") for p in (ROOT / pkg).rglob("*.py"))
