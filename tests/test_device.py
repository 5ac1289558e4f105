"""Adapter choice: Vulkan only, WGSHLB_ADAPTER by name, one clear sentence when none."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

from conftest import require_adapter
from wgpu.backends.wgpu_native._ffi import ffi

from wgshlb.gpu import ffi_types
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


def test_the_fast_c_types_are_the_parsers_own() -> None:
    """Every simple form of every typedef of webgpu.h gets the model cffi's own parser
    builds (so the same ctype), in a fraction of the time."""
    names = [n for n in ffi.list_types()[0] if n.startswith("WGPU")]
    cdecls = [form.format(n) for n in names for form in ("{} *", "{}[]", "{} *[]", "{}")]
    cdecls += ["char []", "char *", "WGPUChainedStruct * "]
    start = time.perf_counter()
    fast = [ffi_types.simple_model(ffi, c) for c in cdecls]
    built = time.perf_counter() - start
    assert all(model is not None for model in fast)
    start = time.perf_counter()
    parsed = [ffi._parser.parse_type(c) for c in cdecls[:40]]
    parsing = time.perf_counter() - start
    assert fast[:40] == parsed
    assert all(f == ffi._parser.parse_type(c) for f, c in zip(fast[40::37], cdecls[40::37],
                                                               strict=True))
    assert ffi_types.simple_model(ffi, "void(WGPUDevice, void *)") is None  # to cffi
    assert ffi_types.simple_model(ffi, "NotAType *") is None
    assert ffi_types.install(ffi)  # installed at import, and again is a no-op
    print(f"\n{len(cdecls)} types built in {built * 1000:.1f} ms; cffi parsed 40 in "
          f"{parsing * 1000:.0f} ms")
