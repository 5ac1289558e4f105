"""scripts/check_structure.py, which scripts/test.sh runs: it finds cycles made by every kind
of import (module level, function level, TYPE_CHECKING, relative), classes over 400 lines and
functions over 80, in a package made here; and the real package passes it."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / "scripts/check_structure.py"


def check(root: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, str(SCRIPT), str(root)], capture_output=True,
                          text=True, timeout=120)


def package(root: Path, modules: dict[str, str]) -> Path:
    for name, text in modules.items():
        path = root / "wgshlb" / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return root


def test_the_package_has_no_cycle_and_no_oversized_class_or_function() -> None:
    result = check(ROOT)
    assert result.returncode == 0, result.stdout
    assert result.stdout.strip().endswith("0 problem(s)")


def test_every_kind_of_import_closes_a_cycle(tmp_path: Path) -> None:
    root = package(tmp_path, {
        "__init__.py": "",
        "a.py": "def f():\n    from wgshlb import b\n",
        "b.py": "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from wgshlb.c import x\n",
        "c.py": "from . import a\nx = 1\n",
        "d/__init__.py": "",
        "d/e.py": "from ..d import f\n",
        "d/f.py": "import wgshlb.d.e\n",
        "g.py": "import wgshlb.a\n",  # imports into a cycle, is not in one
    })
    result = check(root)
    assert result.returncode == 1
    assert "import cycle: wgshlb.a <-> wgshlb.b <-> wgshlb.c" in result.stdout
    assert "import cycle: wgshlb.d.e <-> wgshlb.d.f" in result.stdout
    assert "wgshlb.g" not in result.stdout
    assert "2 problem(s)" in result.stdout


def test_sizes_past_the_limits_are_named_at_their_lines(tmp_path: Path) -> None:
    long_function = "def long():\n" + "    x = 1\n" * 80  # 81 lines
    fine_function = "def fine():\n" + "    x = 1\n" * 79  # 80 lines
    long_class = "class Big:\n" + "    x = 1\n" * 400  # 401 lines
    root = package(tmp_path, {"__init__.py": "",
                              "m.py": f"{fine_function}\n\n{long_function}\n\n{long_class}"})
    result = check(root)
    assert result.returncode == 1
    lines = result.stdout.splitlines()
    assert "wgshlb/m.py:83: function long is 81 lines (at most 80)" in lines
    assert any(line.startswith("wgshlb/m.py:166: class Big is 401 lines") for line in lines)
    assert "fine" not in result.stdout
