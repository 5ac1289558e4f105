"""`wgshlb compare SCENE`: the same scene through Vulkan (wgpu) and OpenGL, the whole frame
and each material's actors alone (nan_check.each_material_alone, as --check-nan draws
them, so a material hidden behind another still shows its own difference), with a heat
map of the difference."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wgshlb.material import Material
from wgshlb.render.gl_renderer import GlRenderer
from wgshlb.render.nan_check import each_material_alone
from wgshlb.render.renderer import Renderer
from wgshlb.scene.build import RenderActor
from wgshlb.scene.model import Scene

STEP = 1 / 255  # one 8-bit step: the default tolerance
# The verdict's second number: the share of the frame's pixels that may differ by more than
# the tolerance. Texture derivatives round differently in the two drivers, so a mip level
# changes at some texels' edges (13 of 307,200 pixels, 0.004%, in textured.toml); a layout
# difference moves whole materials (8.8% in layouts.toml under --gl-layout shared).
MAX_FRACTION_OVER = 0.001


def step_text(tolerance: float) -> str:
    """A tolerance as the rows name it: `1/255` for one 8-bit step."""
    return "1/255" if tolerance == STEP else f"{tolerance:.3g}"


@dataclass(frozen=True)
class Difference:
    max_abs: float
    rmse: float
    pixels_over: int  # pixels where some channel differs by more than the tolerance
    pixels: int  # of the frame
    tolerance: float

    @property
    def fraction_over(self) -> float:
        return self.pixels_over / self.pixels if self.pixels else 0.0

    def passes(self, max_fraction_over: float) -> bool:
        """Whether at most that share of the frame's pixels is over the tolerance (0: none,
        which is `max_abs <= tolerance`)."""
        return self.fraction_over <= max_fraction_over

    def rows(self, prefix: str) -> list[tuple[str, float | int]]:
        return [(f"{prefix} max abs diff", self.max_abs), (f"{prefix} rmse", self.rmse),
                (f"{prefix} pixels over {step_text(self.tolerance)}", self.pixels_over)]


def difference(a: np.ndarray, b: np.ndarray, tolerance: float = STEP) -> Difference:
    diff = np.abs(a.astype(np.float64) - b.astype(np.float64))
    largest = diff.max(axis=-1)
    return Difference(float(diff.max(initial=0.0)), float(np.sqrt(np.mean(diff**2)))
                      if diff.size else 0.0, int((largest > tolerance).sum()), largest.size,
                      tolerance)


def heat_map(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The largest channel difference per pixel as black (equal) through red (4 steps)
    and yellow (16) to white (64 or more), log-scaled: small and large both show."""
    diff = np.abs(a - b).max(axis=-1) / STEP
    level = np.clip(np.log2(np.maximum(diff, 1.0)) / 6.0, 0.0, 1.0)  # 1 step .. 64 steps
    image = np.zeros((*diff.shape, 4), np.float32)
    image[..., 0] = np.clip(level * 3.0, 0.0, 1.0)
    image[..., 1] = np.clip(level * 3.0 - 1.0, 0.0, 1.0)
    image[..., 2] = np.clip(level * 3.0 - 2.0, 0.0, 1.0)
    image[..., 3] = 1.0
    return image


@dataclass(frozen=True)
class BackendComparison:
    overall: Difference
    materials: dict[str, Difference]  # by the scene's material name
    heat: np.ndarray


def compare_backends(vulkan: Renderer, gl: GlRenderer, scene: Scene, actors: list[RenderActor],
                     materials: dict[str, Material], width: int, height: int,
                     tolerance: float = STEP) -> BackendComparison:
    """`materials`: the scene's, by name (the names the rows show); pixels are counted
    over `tolerance`."""
    names = {id(m): name for name, m in materials.items()}

    def both(drawn: list[RenderActor]) -> tuple[np.ndarray, np.ndarray]:
        return (vulkan.render(scene, drawn, width, height).image,
                gl.render(scene, drawn, width, height).image)

    whole = both(actors)
    found = {}
    for material, own in each_material_alone(actors):
        found[names.get(id(material), material.shader.name)] = difference(*both(own), tolerance)
    return BackendComparison(difference(*whole, tolerance), found, heat_map(*whole))
