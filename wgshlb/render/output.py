"""Writing rendered frames: 8-bit PNG (Pillow) and the exact float32 outputs (.npy), each
to exactly the path given and atomically (files.write_atomic); errors are WriteError."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
from PIL import Image

from wgshlb import files


def to_8bit(image: np.ndarray) -> np.ndarray:
    """The shader color as a unorm8 framebuffer stores it: clamped, rounded to nearest."""
    clean = np.nan_to_num(image, nan=0.0, posinf=1.0, neginf=0.0)
    return np.round(np.clip(clean, 0.0, 1.0) * 255).astype(np.uint8)


def png_pixels(image: np.ndarray, coverage: np.ndarray | None) -> np.ndarray:
    """The 8-bit pixels of a frame's PNG. Nothing blends yet, so its alpha is the frame's
    coverage (RenderedFrame.coverage: opaque where something was drawn, the background's
    alpha elsewhere), not the shaders' alpha, which only --float keeps. Without coverage
    (an image that is no frame, a heat map) the image's own alpha."""
    if coverage is not None:
        image = np.concatenate([image[..., :3], coverage[..., None]], axis=-1)
    return to_8bit(image)


def write_png(path: Path, image: np.ndarray, coverage: np.ndarray | None = None) -> None:
    encoded = io.BytesIO()
    # The format is named: a file object has no suffix for Pillow to go by.
    Image.fromarray(png_pixels(image, coverage), "RGBA").save(encoded, format="PNG")
    files.write_atomic(path, encoded.getbuffer())


def write_float(path: Path, image: np.ndarray) -> None:
    encoded = io.BytesIO()
    # To a file object np.save appends no `.npy`, so exactly `path` is written.
    np.save(encoded, image.astype(np.float32))
    files.write_atomic(path, encoded.getbuffer())
