"""`wgshlb compare`'s verdict: a pixel is over when a channel differs by more than
--tolerance, and the scene fails when more than --max-fraction-over of the frame's pixels
are over, overall or for one material alone (README, "GL and Vulkan side by side"). Every
shipped scene passes at its own size; a real layout difference (blocks declared `shared`,
filled std140) fails. The heat map is written only where -o asks for it."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from test_gl_compare import oracles_here  # noqa: F401 (a fixture: Vulkan, GL and tools here)

from wgshlb.render.gl_renderer import GlRenderer
from wgshlb.render.renderer import Renderer
from wgshlb.session import Session

ROOT = Path(__file__).resolve().parent.parent
SCENES = ROOT / "assets/scenes"
LAYOUTS = SCENES / "layouts.toml"
TEXTURED = SCENES / "textured.toml"
VERDICT = re.compile(r"error: the backends differ by more than the tolerance 1/255 in (\d+) of "
                     r"(\d+) pixels \(([\d.]+)%\), over --max-fraction-over ([\d.e-]+)")


def compare(*args: str, cwd: Path = ROOT) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "wgshlb", "compare", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=300)


def rows(result: subprocess.CompletedProcess[str]) -> dict[str, str]:
    return dict(line.strip().rsplit(None, 1) for line in result.stdout.splitlines()
                if line.startswith("  "))


def assert_clean(result: subprocess.CompletedProcess[str], code: int) -> None:
    assert result.returncode == code, (result.stdout, result.stderr)
    assert "Traceback" not in result.stderr and "internal error" not in result.stderr


def pixels_over(scene: Path, layout: str, width: int, height: int) -> int:
    """The reference count: pixels where some channel of the two backends' float32 outputs
    differs by more than 1/255, in float64."""
    session = Session.open(scene, None, None)
    vulkan = Renderer(isolate=False).render(session.scene, session.actors, width, height).image
    gl = GlRenderer(layout).render(session.scene, session.actors, width, height).image
    difference = np.abs(vulkan.astype(np.float64) - gl.astype(np.float64)).max(axis=-1)
    return int((difference > 1 / 255).sum())


@pytest.mark.parametrize("scene", sorted(p.name for p in SCENES.glob("*.toml")))
def test_every_shipped_scene_passes_at_its_own_size(oracles_here: None,  # noqa: F811
                                                    tmp_path: Path, scene: str) -> None:
    result = compare(str(SCENES / scene), cwd=tmp_path)  # a folder without out/
    assert_clean(result, 0)
    assert result.stderr == ""
    assert "wrote" not in result.stdout and list(tmp_path.iterdir()) == []  # no -o: no map


def test_texture_edges_pass_by_fraction_not_by_the_largest_difference(
        oracles_here: None) -> None:  # noqa: F811
    width, height = 400, 225
    found = pixels_over(TEXTURED, "std140", width, height)
    assert 0 < found <= 0.001 * width * height  # the drivers' mip levels at a few texel edges
    result = compare(str(TEXTURED), "--size", str(width), str(height))
    assert_clean(result, 0)
    assert int(rows(result)["overall pixels over 1/255"]) == found
    assert float(rows(result)["overall max abs diff"]) > 1 / 255
    strict = compare(str(TEXTURED), "--size", str(width), str(height),
                     "--max-fraction-over", "0")  # the old rule: no pixel over
    assert_clean(strict, 1)
    match = VERDICT.search(strict.stderr)
    assert match and strict.stderr.startswith(f"{TEXTURED}: error:")
    assert (int(match[1]), int(match[2])) == (found, width * height)


def test_a_layout_difference_still_fails(oracles_here: None, tmp_path: Path) -> None:  # noqa: F811
    width, height = 160, 80
    found = pixels_over(LAYOUTS, "shared", width, height)
    heat = tmp_path / "heat.png"
    result = compare(str(LAYOUTS), "--gl-layout", "shared", "--size", str(width), str(height),
                     "-o", str(heat))
    assert_clean(result, 1)
    match = VERDICT.search(result.stderr)
    assert match and result.stderr.startswith(f"{LAYOUTS}: error:"), result.stderr
    assert (int(match[1]), int(match[2])) == (found, width * height)
    assert found / (width * height) > 0.01  # whole materials move, not a few edges
    assert "(materials: probe)" in result.stderr
    assert np.asarray(Image.open(heat))[..., 0].max() == 255  # written where -o asked
    # The same frames pass once the allowed share is above what differs: the fraction,
    # not the largest difference, decides.
    allowed = f"{found / (width * height) + 0.001:.4f}"
    assert_clean(compare(str(LAYOUTS), "--gl-layout", "shared", "--size", str(width),
                         str(height), "--max-fraction-over", allowed), 0)


@pytest.mark.parametrize("value", ["2", "-0.1", "nan", "x"])
def test_max_fraction_over_outside_0_to_1_is_a_usage_error(value: str) -> None:
    result = compare(str(LAYOUTS), "--max-fraction-over", value)
    assert_clean(result, 2)
    assert "--max-fraction-over" in result.stderr
