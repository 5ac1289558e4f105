"""Finding which material produced NaN or Inf in a frame, on how many pixels, where."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from wgshlb.material import Material
from wgshlb.render.renderer import FrameSource
from wgshlb.scene.build import RenderActor
from wgshlb.scene.model import Scene


@dataclass(frozen=True)
class NonFiniteReport:
    material: str
    shader: str
    pixels: int
    box: tuple[int, int, int, int]  # x0, y0, x1, y1, inclusive
    first: tuple[int, int]  # (x, y) of the first such pixel in reading order

    def format(self) -> str:
        x0, y0, x1, y1 = self.box
        return (f"material '{self.material}' (shader {self.shader}): {self.pixels} pixel(s) "
                f"with NaN or Inf, within x {x0}..{x1}, y {y0}..{y1} "
                f"(first at x={self.first[0]}, y={self.first[1]})")


def non_finite_pixels(image: np.ndarray) -> np.ndarray:
    return ~np.isfinite(image).all(axis=-1)


def each_material_alone(actors: list[RenderActor]) -> Iterator[tuple[Material,
                                                                    list[RenderActor]]]:
    """Each material in view, in order, with its actors only: drawn so, a material's own
    output shows even where another actor hides it in the full frame."""
    for material in dict.fromkeys(a.material for a in actors if a.visible):
        yield material, [a for a in actors if a.material is material]


def check_non_finite(renderer: FrameSource, scene: Scene, actors: list[RenderActor],
                     materials: dict[str, Material], width: int,
                     height: int) -> list[NonFiniteReport]:
    """Draw each material's actors alone, so that every material's own NaN shows, even
    where another actor hides it in the full frame."""
    names = {id(m): name for name, m in materials.items()}
    reports = []
    for material, own in each_material_alone(actors):
        bad = non_finite_pixels(renderer.render(scene, own, width, height).image)
        if bad.any():
            ys, xs = np.nonzero(bad)
            reports.append(NonFiniteReport(
                names.get(id(material), "?"), material.shader.name, int(bad.sum()),
                (int(xs.min()), int(ys.min()), int(xs.max()), int(ys.max())),
                (int(xs[0]), int(ys[0]))))
    return reports
