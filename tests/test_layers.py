"""The package's layering is a checked rule: the import-linter contracts of pyproject.toml
hold, and the language knows nothing of GLSL targets, GPUs or rendering."""

from __future__ import annotations

import ast
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
LANGUAGE = ROOT / "wgshlb" / "language"
# What the language may not import: the target, the layout, and all above them.
FORBIDDEN = ("wgshlb.glsl", "wgshlb.layout", "wgshlb.render", "wgshlb.gpu", "wgshlb.scene",
             "wgshlb.material", "wgshlb.cli", "wgshlb.session", "wgpu")


def _lint_imports() -> str:
    found = shutil.which("lint-imports", path=str(Path(sys.executable).parent))
    if found is None:
        pytest.skip("lint-imports not installed: pip install -e .[test]")
    return found


def test_import_contracts_are_kept() -> None:
    result = subprocess.run([_lint_imports()], cwd=ROOT, capture_output=True, text=True,
                            timeout=300, check=False)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "0 broken" in result.stdout


def test_a_broken_layer_is_reported(tmp_path: Path) -> None:
    """The contract can fail: a copy of the package whose language imports the glsl
    package breaks it."""
    copy = tmp_path / "wgshlb"
    shutil.copytree(ROOT / "wgshlb", copy, ignore=shutil.ignore_patterns("__pycache__"))
    (copy / "language" / "leak.py").write_text("from wgshlb.glsl import targets  # noqa\n")
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    result = subprocess.run([_lint_imports()], cwd=tmp_path, capture_output=True, text=True,
                            timeout=300, check=False,
                            env={"PYTHONPATH": str(tmp_path), "PATH": "/usr/bin:/bin"})
    assert result.returncode == 1, result.stdout + result.stderr
    assert "wgshlb.language.leak -> wgshlb.glsl.targets" in result.stdout


def _imported_modules(path: Path) -> list[str]:
    """Every module a file imports, at any depth (in functions, under TYPE_CHECKING)."""
    names = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names += [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            assert node.level == 0, f"{path.name}: relative import"
            names += [node.module or ""] + [f"{node.module}.{a.name}" for a in node.names]
    return names


@pytest.mark.parametrize("path", sorted(LANGUAGE.glob("*.py")), ids=lambda path: path.name)
def test_language_imports_no_target(path: Path) -> None:
    leaks = [name for name in _imported_modules(path)
             if any(name == f or name.startswith(f + ".") for f in FORBIDDEN)]
    assert leaks == [], f"{path.name} imports {leaks}"


def test_language_reads_no_template() -> None:
    # Nor does it read the templates behind the target's back (as reserved.py once did).
    for path in sorted(LANGUAGE.glob("*.py")):
        assert not re.search(r"""["'/]shaders\b|\.glsl["']""", path.read_text()), path.name
