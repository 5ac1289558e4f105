"""The render pipeline every material shares but for its fragment shader."""

from __future__ import annotations

import numpy as np
import wgpu

from wgshlb.glsl.templates import expand

DEPTH_FORMAT = "depth32float"

# One interleaved vertex: position (vec3), normal (vec3), color (vec4).
VERTEX_DTYPE = np.dtype([("position", "<f4", 3), ("normal", "<f4", 3), ("color", "<f4", 4)])
VERTEX_LAYOUT = {
    "array_stride": VERTEX_DTYPE.itemsize,
    "step_mode": "vertex",
    "attributes": [
        {"format": "float32x3", "offset": VERTEX_DTYPE.fields["position"][1], "shader_location": 0},
        {"format": "float32x3", "offset": VERTEX_DTYPE.fields["normal"][1], "shader_location": 1},
        {"format": "float32x4", "offset": VERTEX_DTYPE.fields["color"][1], "shader_location": 2},
    ],
}


def vertex_module(device: wgpu.GPUDevice) -> wgpu.GPUShaderModule:
    return device.create_shader_module(code=expand("vertex.glsl"), label="actor_vert")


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
