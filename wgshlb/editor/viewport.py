"""The editor's raw wgpu calls: the window's surface (configured without sRGB, cleared
before imgui draws, read back for a screenshot) and the viewport's texture, which the
Renderer draws the scene into and imgui shows. See README, "The editor"."""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np
import wgpu

from wgshlb.editor.navigation import fitted
from wgshlb.render.renderer import FrameTarget, Renderer
from wgshlb.render.targets import read_image
from wgshlb.scene.build import RenderActor
from wgshlb.scene.model import Camera, Scene

if TYPE_CHECKING:
    from imgui_bundle import imgui
    from wgpu.utils.imgui import ImguiRenderer

# The viewport's texture: filterable (imgui samples it), and wider than 8 bits.
VIEWPORT_FORMAT = "rgba16float"
CLEAR_COLOR = (0.1, 0.1, 0.12, 1.0)  # the window behind the panels


def surface_format(context: object, adapter: wgpu.GPUAdapter) -> str:
    """The canvas's preferred format without sRGB: on an -srgb surface imgui's backend
    would apply gamma to everything, the scene included."""
    return context.get_preferred_format(adapter).removesuffix("-srgb")  # type: ignore[attr-defined]


class Surface:
    """The window's surface, on `canvas` (a rendercanvas canvas)."""

    def __init__(self, canvas: object, device: wgpu.GPUDevice) -> None:
        self.device = device
        self.context = canvas.get_wgpu_context()  # type: ignore[attr-defined]
        self.format = surface_format(self.context, device.adapter)
        self.context.configure(device=device, format=self.format,
                               usage=wgpu.TextureUsage.RENDER_ATTACHMENT
                               | wgpu.TextureUsage.COPY_SRC)

    def begin_frame(self) -> wgpu.GPUTexture:
        """This frame's texture, cleared: imgui's pass loads what is there."""
        texture = self.context.get_current_texture()
        encoder = self.device.create_command_encoder()
        encoder.begin_render_pass(color_attachments=[{
            "view": texture.create_view(), "clear_value": CLEAR_COLOR,
            "load_op": "clear", "store_op": "store"}]).end()
        self.device.queue.submit([encoder.finish()])
        return texture

    def read(self, texture: wgpu.GPUTexture) -> np.ndarray:
        """The window's pixels, as the 8-bit surface holds them."""
        return np.round(read_image(self.device, texture) * 255).astype(np.uint8)


class Viewport:
    """The texture the scene is drawn into and imgui shows: made again when its size
    changes, drawn again only when `dirty` (something it shows changed)."""

    def __init__(self, renderer: Renderer, gui: ImguiRenderer) -> None:
        self.renderer = renderer
        self.gui = gui
        self.target: FrameTarget | None = None
        self.texture_ref: imgui.ImTextureRef | None = None  # the texture, for imgui.image
        self.dirty = True

    def resize(self, width: int, height: int) -> imgui.ImTextureRef:
        """The texture of this size for imgui to show, made again only when the size
        changes."""
        target = self.target
        if target is None or (target.width, target.height) != (width, height):
            texture = self.renderer.device.create_texture(
                size=(width, height, 1), format=VIEWPORT_FORMAT,
                usage=wgpu.TextureUsage.RENDER_ATTACHMENT | wgpu.TextureUsage.TEXTURE_BINDING
                | wgpu.TextureUsage.COPY_SRC)
            if self.texture_ref is not None:
                self.gui.backend.unregister_texture(self.texture_ref)
            self.target = FrameTarget.of_texture(texture)
            self.texture_ref = self.gui.backend.register_texture(self.target.view)
            self.dirty = True
        assert self.texture_ref is not None
        return self.texture_ref

    def draw(self, scene: Scene, actors: list[RenderActor]) -> None:
        """Render the scene into the texture if something it shows changed, framed as
        the scene's image (`camera`)."""
        if self.dirty and self.target is not None:
            self.dirty = False
            shown = replace(scene, camera=self.camera(scene))
            plan = self.renderer.prepare(shown, actors, self.target.width, self.target.height)
            self.renderer.execute(plan, self.target)

    def camera(self, scene: Scene) -> Camera:
        """The camera the viewport draws (and picks) with: the scene's, fitted to the
        texture's aspect (navigation.fitted)."""
        if self.target is None:
            return scene.camera
        width, height = scene.size
        return fitted(scene.camera, width / height, self.target.width / self.target.height)
