"""The picture the Python API returns (`Session.render`): the frame's float32 outputs, its
statistics, and `save`, which writes the PNG `wgshlb render` writes (render/output.py, the
one writer of both), byte for byte (README, "The Session")."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from wgshlb import files
from wgshlb.render.output import write_png
from wgshlb.render.raytracer import TraceStats
from wgshlb.render.renderer import RenderedFrame
from wgshlb.render.stats import FrameStats


@dataclass(frozen=True)
class RenderedImage:
    """One rendered frame. `array`: the shaders' outputs, float32, shape (H, W, 4), top row
    first (as the PNG); `stats`: the frame's statistics (what `render --stats` prints);
    `trace`: the ray tracer's counts, for a traced frame (else None)."""

    frame: RenderedFrame
    trace: TraceStats | None = None

    @property
    def array(self) -> np.ndarray:
        return self.frame.image

    @property
    def stats(self) -> FrameStats:
        return self.frame.stats

    @property
    def size(self) -> tuple[int, int]:
        """(width, height) in pixels."""
        height, width = self.frame.image.shape[:2]
        return width, height

    def save(self, path: Path | str) -> Path:
        """Write the PNG `wgshlb render -o` writes for the same frame, to exactly `path`,
        atomically; refused before any work where an existing target is not a regular
        file. Raises files.FileError (WriteError when the write fails)."""
        target = Path(path)
        files.check_output(target)
        write_png(target, self.frame.image, self.frame.coverage)
        return target
