"""The render pipeline every material shares but for its fragment shader."""

from __future__ import annotations

import wgpu

from wgshlb.glsl.bindings import vertex_buffer_layout
from wgshlb.glsl.targets import VULKAN

DEPTH_FORMAT = "depth32float"
VERTEX_LAYOUT = vertex_buffer_layout()


def vertex_module(device: wgpu.GPUDevice) -> wgpu.GPUShaderModule:
    """The vulkan target's vertex stage: wgpu runs only that target."""
    return device.create_shader_module(code=VULKAN.vertex_source(), label="actor_vert")


def create_material_pipeline(
    device: wgpu.GPUDevice,
    vertex: wgpu.GPUShaderModule,
    fragment: wgpu.GPUShaderModule,
    color_format: str,
    sample_count: int,
    layout: wgpu.GPUPipelineLayout | str = "auto",
) -> wgpu.GPURenderPipeline:
    """Reversed Z: depth cleared to 0, nearer fragments have greater depth."""
    return device.create_render_pipeline(
        layout=layout,
        vertex={"module": vertex, "entry_point": "main", "buffers": [VERTEX_LAYOUT]},
        primitive={"topology": "triangle-list", "cull_mode": "none"},
        depth_stencil={
            "format": DEPTH_FORMAT,
            "depth_write_enabled": True,
            "depth_compare": "greater",
        },
        multisample={"count": sample_count},
        fragment={"module": fragment, "entry_point": "main",
                  "targets": [{"format": color_format}]},
    )
