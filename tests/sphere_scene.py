"""The one-sphere scene the accuracy checks share (tests/test_render.py,
scripts/bench_accuracy.py), and the mask of pixels where a comparison is fair."""

from __future__ import annotations

import numpy as np

from wgshlb.scene.model import Camera, Light

LIGHTS = [
    Light(type="point", color=(0.8, 0.7, 0.6, 1.0), position=(-3.0, 3.0, 4.0),
          falloff="linear", range=0.0),
    Light(type="spot", color=(0.5, 0.6, 0.9, 1.0), position=(2.0, 1.0, 5.0),
          direction=(-0.35, -0.2, -1.0), angle=35.0),
    Light(type="directional", color=(0.3, 0.3, 0.3, 1.0), direction=(1.0, -0.5, -0.3)),
]
CAMERAS = {
    "perspective": Camera(fov=30.0, position=(0.3, 0.5, 6.0), near=0.5, far=50.0),
    "parallel": Camera(projection="parallel", height=2.6, position=(0.0, 0.0, 6.0)),
}
AMBIENT = (0.1, 0.1, 0.12, 1.0)
BACKGROUND = (0.0, 0.0, 0.0, 1.0)
JUMP = 0.03  # a second difference above this is a jump, not a shading gradient


def continuous(image: np.ndarray, jump: float = JUMP) -> np.ndarray:
    """Pixels at least one pixel away from a jump in the reference (a toon band, the edge
    of a spot cone), where a sub-pixel shift of the geometry changes the whole value.

    A jump shows as a large second difference between neighbours; smooth shading, even a
    sharp highlight, has a small one."""
    padded = np.pad(image, ((1, 1), (1, 1), (0, 0)), mode="edge")
    centre = padded[1:-1, 1:-1]
    across = np.abs(padded[1:-1, :-2] - 2 * centre + padded[1:-1, 2:]).max(axis=-1)
    down = np.abs(padded[:-2, 1:-1] - 2 * centre + padded[2:, 1:-1]).max(axis=-1)
    jumps = np.pad((across > jump) | (down > jump), 1)
    height, width = image.shape[:2]
    near = np.zeros((height, width), bool)
    for dy in range(3):
        for dx in range(3):
            near |= jumps[dy : dy + height, dx : dx + width]
    return ~near


def interior(reference: np.ndarray, image: np.ndarray) -> np.ndarray:
    """The pixels both renders cover (alpha > 0), one pixel in from either outline."""
    covered = (reference[..., 3] > 0) & (image[..., 3] > 0)
    inner = covered.copy()
    inner[1:] &= covered[:-1]
    inner[:-1] &= covered[1:]
    inner[:, 1:] &= covered[:, :-1]
    inner[:, :-1] &= covered[:, 1:]
    return inner


def fair(reference: np.ndarray, image: np.ndarray) -> np.ndarray:
    """Where two renders of the same geometry at different tessellations compare fairly:
    the interior, away from jumps in either (an inner contour moves with the
    tessellation, as the outline does)."""
    return (interior(reference, image) & continuous(reference[..., :3])
            & continuous(image[..., :3]))
