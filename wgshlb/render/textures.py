"""The GPU side of texture properties: one texture per image (and color space and mip
choice), shared by every material that names it; one sampler per Sampling; and the
material group's layout for each count of textures.

Images are uploaded bottom row first, so texture coordinates follow OpenGL's convention
((0, 0) is the picture's bottom-left corner, as OBJ files mean it). A texture lives while
its Image object does (a finalizer drops it, as meshes are dropped).
"""

from __future__ import annotations

import weakref
from collections.abc import Sequence

import numpy as np
import wgpu

from wgshlb.glsl.bindings import MATERIAL_BINDING, sampler_binding, texture_binding
from wgshlb.render.stats import FrameStats
from wgshlb.texture.images import Image, mip_chain
from wgshlb.texture.texture import Sampling, Texture

_ADDRESS_MODES = {"repeat": "repeat", "clamp": "clamp-to-edge", "mirror": "mirror-repeat"}
_TEXEL_BYTES = 4  # RGBA8
_UPLOAD_BYTES = 4 * 1024 * 1024  # texel bytes written to the queue at a time


def material_layout_entries(textures: int,
                            visibility: int = wgpu.ShaderStage.FRAGMENT) -> list[dict]:
    """The material group: its uniform block, then each texture with its sampler, seen by
    the stages `visibility` names (the fragment stage; the ray tracer's compute kernels)."""
    entries: list[dict] = [{"binding": MATERIAL_BINDING, "visibility": visibility,
                            "buffer": {"type": "uniform"}}]
    for index in range(textures):
        entries.append({"binding": texture_binding(index), "visibility": visibility,
                        "texture": {"sample_type": "float", "view_dimension": "2d"}})
        entries.append({"binding": sampler_binding(index), "visibility": visibility,
                        "sampler": {"type": "filtering"}})
    return entries


class MaterialLayouts:
    """The material group's bind group layout for each count of textures, made once:
    call it with the count."""

    def __init__(self, device: wgpu.GPUDevice,
                 visibility: int = wgpu.ShaderStage.FRAGMENT) -> None:
        self.device = device
        self.visibility = visibility
        self._layouts: dict[int, wgpu.GPUBindGroupLayout] = {}

    def __call__(self, textures: int) -> wgpu.GPUBindGroupLayout:
        layout = self._layouts.get(textures)
        if layout is None:
            layout = self._layouts[textures] = self.device.create_bind_group_layout(
                entries=material_layout_entries(textures, self.visibility))
        return layout


def _drop_image(views: dict[tuple[int, bool, bool], wgpu.GPUTextureView], watched: set[int],
                image_id: int) -> None:
    """An Image died: its GPU textures go. The finalizer holds the cache's containers, not
    the cache, so a closed renderer's textures are not kept by an image still cached."""
    watched.discard(image_id)
    for key in [k for k in views if k[0] == image_id]:
        del views[key]


class TextureCache:
    """GPU textures by (Image, sRGB, mipmaps) and samplers by Sampling."""

    def __init__(self, device: wgpu.GPUDevice) -> None:
        self.device = device
        self._views: dict[tuple[int, bool, bool], wgpu.GPUTextureView] = {}
        self._watched: set[int] = set()  # ids of the Images with a finalizer
        self._samplers: dict[Sampling, wgpu.GPUSampler] = {}

    def material_group(self, layout: wgpu.GPUBindGroupLayout, buffer: wgpu.GPUBuffer,
                       textures: Sequence[Texture], stats: FrameStats) -> wgpu.GPUBindGroup:
        """A material group: the block's buffer, then each texture's view and sampler in
        declaration order (the layout of material_layout_entries(len(textures)))."""
        entries: list[dict] = [{"binding": MATERIAL_BINDING, "resource": {"buffer": buffer}}]
        for index, texture in enumerate(textures):
            view = self.view(texture.image, texture.srgb, texture.sampling.mipmaps, stats)
            entries.append({"binding": texture_binding(index), "resource": view})
            entries.append({"binding": sampler_binding(index),
                            "resource": self.sampler(texture.sampling)})
        return self.device.create_bind_group(layout=layout, entries=entries)

    def view(self, image: Image, srgb: bool, mipmaps: bool, stats: FrameStats,
             ) -> wgpu.GPUTextureView:
        key = (id(image), srgb, mipmaps)
        view = self._views.get(key)
        if view is None:
            view = self._views[key] = self._upload(image, srgb, mipmaps, stats)
            if id(image) not in self._watched:
                self._watched.add(id(image))
                weakref.finalize(image, _drop_image, self._views, self._watched,
                                 id(image)).atexit = False
        return view

    def _upload(self, image: Image, srgb: bool, mipmaps: bool,
                stats: FrameStats) -> wgpu.GPUTextureView:
        levels = mip_chain(image.pixels, srgb) if mipmaps else [image.pixels]
        texture = self.device.create_texture(
            size=(image.width, image.height, 1), mip_level_count=len(levels),
            format="rgba8unorm-srgb" if srgb else "rgba8unorm",
            usage=wgpu.TextureUsage.TEXTURE_BINDING | wgpu.TextureUsage.COPY_DST,
            label=image.source)
        staged = 0
        for level, pixels in enumerate(levels):
            height, width = pixels.shape[:2]
            rows = max(1, _UPLOAD_BYTES // (width * _TEXEL_BYTES))
            for top in range(0, height, rows):
                bottom = min(height, top + rows)
                # Bottom row first (OpenGL's (0, 0)), a band at a time: a flipped copy of
                # a whole level would double the memory of a large image's upload.
                data = np.ascontiguousarray(pixels[top:bottom][::-1])
                self.device.queue.write_texture(
                    {"texture": texture, "mip_level": level, "origin": (0, height - bottom, 0)},
                    data, {"offset": 0, "bytes_per_row": width * _TEXEL_BYTES,
                           "rows_per_image": bottom - top}, (width, bottom - top, 1))
                stats.texture_bytes += data.nbytes
                staged += data.nbytes
                if staged >= _UPLOAD_BYTES:
                    # wgpu keeps written data in a staging buffer until the next submit
                    # (host memory on lavapipe): without one, a whole chain waits there.
                    self.device.queue.submit([])
                    staged = 0
        stats.textures_uploaded += 1
        return texture.create_view()

    def sampler(self, sampling: Sampling) -> wgpu.GPUSampler:
        sampler = self._samplers.get(sampling)
        if sampler is None:
            mode = _ADDRESS_MODES[sampling.wrap]
            sampler = self._samplers[sampling] = self.device.create_sampler(
                address_mode_u=mode, address_mode_v=mode, mag_filter=sampling.filter,
                min_filter=sampling.filter, mipmap_filter=sampling.filter,
                label=f"{sampling.filter} {sampling.wrap}")
        return sampler

    def __len__(self) -> int:
        return len(self._views)

    def clear(self) -> None:
        self._views.clear()
        self._watched.clear()
        self._samplers.clear()
