"""Where frames are drawn: a caller's color view (FrameTarget), the renderer's own
offscreen targets and depth buffers (one size kept per kind), and reading an image back."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import wgpu

from wgshlb.glsl.pipeline_state import DEPTH_FORMAT
from wgshlb.gpu.device import deferred_interrupts

OFFSCREEN_FORMAT = "rgba32float"  # exact shader outputs; not multisampleable in WebGPU
MSAA_FORMAT = "rgba16float"  # the float format that multisamples and resolves

# How read_back turns each readable format's texels into float32 RGBA.
_READABLE = {
    "rgba32float": (16, np.float32),
    "rgba16float": (8, np.float16),
    "rgba8unorm": (4, np.uint8),
    "bgra8unorm": (4, np.uint8),
}


@dataclass(frozen=True)
class FrameTarget:
    """A color attachment to draw into, owned by the caller or by the renderer.

    `view` is what the pass draws to: with `sample_count` > 1, `resolve_view` (single
    sampled) receives the resolved image. `depth_view` may be given (its sample count
    must match); without one the renderer uses its own. For an editor that shows the
    frame through `wgpu.utils.imgui`'s `register_texture`, create the texture with
    RENDER_ATTACHMENT | TEXTURE_BINDING (| COPY_SRC to read it back) in a filterable
    format: rgba16float, or rgba32float on a device with `float32-filterable`.
    """

    view: wgpu.GPUTextureView
    format: str
    width: int
    height: int
    sample_count: int = 1
    resolve_view: wgpu.GPUTextureView | None = None
    depth_view: wgpu.GPUTextureView | None = None

    @classmethod
    def of_texture(cls, texture: wgpu.GPUTexture,
                   resolve: wgpu.GPUTexture | None = None) -> FrameTarget:
        """The target drawing into `texture` (resolved into `resolve` if multisampled)."""
        return cls(texture.create_view(), texture.format, texture.width, texture.height,
                   texture.sample_count, resolve.create_view() if resolve else None)

    @property
    def image(self) -> wgpu.GPUTexture:
        """The texture that holds the finished image: the resolve target if any."""
        return (self.resolve_view or self.view).texture


def read_image(device: wgpu.GPUDevice, texture: wgpu.GPUTexture) -> np.ndarray:
    """(H, W, 4) float32 RGBA of a single-sampled texture made with COPY_SRC; 8-bit
    formats come back as value / 255."""
    if texture.format not in _READABLE:
        raise ValueError(f"cannot read back a {texture.format} texture (readable: "
                         f"{', '.join(_READABLE)})")
    if not texture.usage & wgpu.TextureUsage.COPY_SRC:
        raise ValueError("cannot read back a texture created without COPY_SRC usage")
    pixel_bytes, dtype = _READABLE[texture.format]
    width, height = texture.width, texture.height
    with deferred_interrupts():  # the map's answer comes through a callback
        data = device.queue.read_texture(
            {"texture": texture}, {"bytes_per_row": width * pixel_bytes}, (width, height, 1))
    image = np.frombuffer(data, dtype).reshape(height, width, 4)
    if dtype is np.uint8:
        image = image.astype(np.float32) / 255
        return image[..., [2, 1, 0, 3]] if texture.format.startswith("bgra") else image
    return image.astype(np.float32)


class TargetPool:
    """The renderer's offscreen targets, one per (format, sample count), and its depth
    buffers, one per sample count: each only at the size last asked for, so that a
    resized viewport releases the old textures instead of keeping one per size."""

    def __init__(self, device: wgpu.GPUDevice) -> None:
        self.device = device
        self._offscreen: dict[tuple[str, int], FrameTarget] = {}
        self._depth: dict[int, wgpu.GPUTextureView] = {}

    def offscreen(self, width: int, height: int, sample_count: int = 1) -> FrameTarget:
        """rgba32float without MSAA (exact outputs); rgba16float resolved with MSAA."""
        color_format = OFFSCREEN_FORMAT if sample_count == 1 else MSAA_FORMAT
        target = self._offscreen.get((color_format, sample_count))
        if target is not None and (target.width, target.height) == (width, height):
            return target
        size = (width, height, 1)
        readable = wgpu.TextureUsage.RENDER_ATTACHMENT | wgpu.TextureUsage.COPY_SRC
        if sample_count == 1:
            target = FrameTarget.of_texture(self.device.create_texture(
                size=size, format=color_format, usage=readable))
        else:
            target = FrameTarget.of_texture(
                self.device.create_texture(size=size, format=color_format,
                                           sample_count=sample_count,
                                           usage=wgpu.TextureUsage.RENDER_ATTACHMENT),
                self.device.create_texture(size=size, format=color_format, usage=readable))
        self._offscreen[(color_format, sample_count)] = target
        return target

    def depth(self, width: int, height: int, sample_count: int) -> wgpu.GPUTextureView:
        view = self._depth.get(sample_count)
        if view is None or (view.texture.width, view.texture.height) != (width, height):
            view = self._depth[sample_count] = self.device.create_texture(
                size=(width, height, 1), format=DEPTH_FORMAT, sample_count=sample_count,
                usage=wgpu.TextureUsage.RENDER_ATTACHMENT).create_view()
        return view

    def counts(self) -> dict[str, int]:
        return {"targets": len(self._offscreen), "depth_buffers": len(self._depth)}

    def clear(self) -> None:
        self._offscreen.clear()
        self._depth.clear()
