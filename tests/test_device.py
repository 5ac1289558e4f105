"""Adapter choice: Vulkan only, WGSHLB_ADAPTER by name, one clear sentence when none."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from conftest import require_adapter

from wgshlb.gpu.device import choose_adapter

ROOT = Path(__file__).resolve().parent.parent


def render(tmp_path: Path, **environment: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "wgshlb.cli", "render", "assets/scenes/demo.toml", "-o",
         str(tmp_path / "demo.png"), "--size", "48", "20"],
        cwd=ROOT, capture_output=True, text=True, timeout=300,
        env={**os.environ, **environment})


def test_no_vulkan_driver_gives_the_install_hint(tmp_path: Path) -> None:
    # The Vulkan loader finds no driver; wgpu still offers OpenGL, which must not be used.
    nowhere = str(tmp_path / "no-driver.json")
    result = render(tmp_path, VK_ICD_FILENAMES=nowhere, VK_DRIVER_FILES=nowhere)
    assert result.returncode == 1
    (line,) = [x for x in result.stderr.splitlines() if x.startswith("wgshlb:")]
    assert line == ("wgshlb: no Vulkan adapter found: install a Vulkan driver (Debian/Ubuntu: "
                    "apt-get install mesa-vulkan-drivers for the lavapipe software driver)")
    assert "Traceback" not in result.stderr and not (tmp_path / "demo.png").exists()


def test_wgshlb_adapter_selects_by_name(tmp_path: Path) -> None:
    require_adapter()
    result = render(tmp_path, WGSHLB_ADAPTER="no such gpu")
    assert result.returncode == 1
    assert "WGSHLB_ADAPTER='no such gpu' matches no adapter (found: " in result.stderr
    name = choose_adapter().info["device"]
    result = render(tmp_path, WGSHLB_ADAPTER=name.upper())  # case does not matter
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "demo.png").exists()
