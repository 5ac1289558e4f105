"""The GLSL template files in wgshlb/shaders/."""

from __future__ import annotations

from functools import cache
from pathlib import Path

SHADERS_DIR = Path(__file__).resolve().parent.parent / "shaders"

# Every template whose global names a user's code shares a scope with.
TEMPLATE_NAMES = (
    "frame_blocks.glsl",
    "material_block.glsl",
    "fragment_inputs.glsl",
    "lighting.glsl",
    "fragment.glsl",
)


@cache
def template_text(name: str) -> str:
    return (SHADERS_DIR / name).read_text(encoding="utf-8")
