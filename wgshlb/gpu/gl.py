"""OpenGL 4.5 core without a display: an EGL context through moderngl (Mesa's llvmpipe
here), for the GL backend (render/gl_renderer.py) and for asking the driver how it lays
out a uniform block, as the original C++ program did.

Where EGL, the driver or the Python packages are missing, `gl_context()` raises
GlUnavailable with the reason, and the callers say it instead of their GL results.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from functools import cache
from typing import Any

import numpy as np

# PyOpenGL picks its platform at import: EGL, as the moderngl context is.
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

REQUIRED_VERSION = 450


class GlUnavailable(RuntimeError):
    """No OpenGL 4.5 context can be made here; the message says why."""


@cache
def _context() -> Any:
    try:
        import moderngl
    except ImportError as error:
        raise GlUnavailable(f"moderngl is not installed ({error})") from None
    try:
        return moderngl.create_standalone_context(backend="egl", require=REQUIRED_VERSION)
    except Exception as error:  # EGL or the driver refused: any of their exceptions
        raise GlUnavailable(f"no OpenGL {REQUIRED_VERSION // 100}.{REQUIRED_VERSION % 100 // 10} "
                            f"context through EGL: {str(error).strip() or type(error).__name__}"
                            ) from None


def gl_context() -> Any:
    """The process's headless GL 4.5 core context (a moderngl.Context), made current:
    each use asks for it again, since creating a wgpu device after it (wgpu probes EGL)
    leaves no context current."""
    context = _context()
    context.__enter__()  # makes it current; there is nothing to go back to
    return context


def gl_functions() -> Any:
    """PyOpenGL's GL module, for the queries moderngl does not make; after gl_context()."""
    try:
        from OpenGL import GL
    except ImportError as error:
        raise GlUnavailable(f"PyOpenGL is not installed ({error})") from None
    return GL


@dataclass(frozen=True)
class DriverUniform:
    """One active uniform of a block as the driver reports it."""

    offset: int
    array_stride: int  # 0 when not an array
    matrix_stride: int  # 0 when not a matrix
    size: int  # GL_UNIFORM_SIZE: the array length, 1 otherwise


def block_uniforms(program: int, block: str) -> tuple[int, dict[str, DriverUniform]]:
    """The driver's layout of the uniform block named `block` in a linked program: its
    GL_UNIFORM_BLOCK_DATA_SIZE and its active uniforms by name as GL spells them (the
    block's name, not its instance's: `Block.member`, `Block.array[0]`,
    `Block.structs[1].field`). A member the driver dropped (packed) is not there."""
    GL = gl_functions()
    index = GL.glGetUniformBlockIndex(program, block)
    if index == GL.GL_INVALID_INDEX:
        return 0, {}
    size = np.zeros(1, np.int32)
    GL.glGetActiveUniformBlockiv(program, index, GL.GL_UNIFORM_BLOCK_DATA_SIZE, size)
    count = int(GL.glGetProgramiv(program, GL.GL_ACTIVE_UNIFORMS))
    indices = np.arange(count, dtype=np.uint32)
    properties = (GL.GL_UNIFORM_BLOCK_INDEX, GL.GL_UNIFORM_OFFSET, GL.GL_UNIFORM_ARRAY_STRIDE,
                  GL.GL_UNIFORM_MATRIX_STRIDE, GL.GL_UNIFORM_SIZE)
    values = []
    for prop in properties:
        column = np.zeros(count, np.int32)
        if count:
            GL.glGetActiveUniformsiv(program, count, indices, prop, column)
        values.append(column)
    uniforms = {}
    for i in range(count):
        if values[0][i] != index:
            continue
        length, text = GL.glGetActiveUniformName(program, i, 512)
        name = bytes(np.asarray(text, np.uint8)[:int(length)]).decode()
        uniforms[name] = DriverUniform(*(int(v[i]) for v in values[1:]))
    return int(size[0]), uniforms
