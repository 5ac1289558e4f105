"""Writing rendered frames: 8-bit PNG (Pillow) and the exact float32 outputs (.npy)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image


def to_8bit(image: np.ndarray) -> np.ndarray:
    """The shader color as a unorm8 framebuffer stores it: clamped, rounded to nearest."""
    clean = np.nan_to_num(image, nan=0.0, posinf=1.0, neginf=0.0)
    return np.round(np.clip(clean, 0.0, 1.0) * 255).astype(np.uint8)


def write_png(path: Path, image: np.ndarray) -> None:
    Image.fromarray(to_8bit(image), "RGBA").save(path)


def write_float(path: Path, image: np.ndarray) -> None:
    np.save(path, image.astype(np.float32))
