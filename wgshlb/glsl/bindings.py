"""The binding contract between Python and the shader templates, defined once.

Every number a template and the renderer must agree on lives here: the bind groups and
their bindings, the light count, the vertex format and the varyings between the stages.
The templates do not write these numbers: `$NAME` placeholders in wgshlb/shaders/ are
filled from `template_values()` (see templates.py), and tests/test_bindings.py checks
that the compiled shaders and the Python side agree.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Bind groups (Vulkan descriptor sets) and their bindings.
FRAME_GROUP = 0  # camera and lights, once per frame
CAMERA_BINDING = 0
LIGHTS_BINDING = 1
MATERIAL_GROUP = 1  # one material's uniform block, then its textures
MATERIAL_BINDING = 0
ACTORS_GROUP = 2  # per-actor records, indexed by instance
ACTORS_BINDING = 0
# The ray tracer (the trace target, compute): the scene's buffers in TRACE_GROUP, in
# place of the actors group, and in DISPATCH_GROUP what a shading dispatch shades.
TRACE_GROUP = 2
DISPATCH_GROUP = 3
# The trace group's buffers, by GLSL block name, in binding order (see TRACE_RESOURCES).
TRACE_STORAGE = ("Nodes", "Triangles", "Vertices", "Instances", "Rays", "Hits", "Colors")
TRACE_WRITTEN = ("Hits", "Colors")  # read-write: the kernels write them
TRACE_WORKGROUP = 64  # invocations of a trace kernel's workgroup, one ray each
TRACE_STACK = 64  # nodes a traversal stack holds: deeper BVHs are refused

MAX_LIGHTS = 8  # the length of `lights.props`; only lights that are on are sent
# WebGPU's default maxSampledTexturesPerShaderStage and maxSamplersPerShaderStage, and
# OpenGL 4.5's minimum GL_MAX_TEXTURE_IMAGE_UNITS: what every target takes.
MAX_MATERIAL_TEXTURES = 16


def texture_binding(index: int) -> int:
    """The binding of a material's texture `index` (declaration order) in the material
    group: after the block, each texture with its sampler, since naga (so wgpu) has no
    combined image samplers."""
    return MATERIAL_BINDING + 1 + 2 * index


def sampler_binding(index: int) -> int:
    """The binding of the sampler of a material's texture `index`."""
    return texture_binding(index) + 1


def texture_unit(index: int) -> int:
    """Where there are no groups (OpenGL) a texture is a combined sampler2D on a texture
    unit: units are their own binding points, counted from 0 in declaration order."""
    return index


@dataclass(frozen=True)
class Resource:
    """One buffer the shaders declare: its block name, kind, group and binding."""

    block: str  # the GLSL block name
    kind: str  # "uniform" (std140) | "storage" (a readonly std430 buffer)
    group: int
    binding: int


# Every buffer of the binding contract, in the order a target that flattens the groups
# (OpenGL: no descriptor sets) numbers them, per kind: see `flattened_binding`.
RESOURCES = (
    Resource("Camera", "uniform", FRAME_GROUP, CAMERA_BINDING),
    Resource("Lights", "uniform", FRAME_GROUP, LIGHTS_BINDING),
    Resource("MaterialBlock", "uniform", MATERIAL_GROUP, MATERIAL_BINDING),
    Resource("Actors", "storage", ACTORS_GROUP, ACTORS_BINDING),
    *(Resource(block, "storage", TRACE_GROUP, binding)
      for binding, block in enumerate(TRACE_STORAGE)),
    Resource("Trace", "uniform", TRACE_GROUP, len(TRACE_STORAGE)),
    Resource("Dispatch", "uniform", DISPATCH_GROUP, 0),
    Resource("Shaded", "storage", DISPATCH_GROUP, 1),
)
TRACE_RESOURCES = tuple(r for r in RESOURCES if r.group in (TRACE_GROUP, DISPATCH_GROUP)
                        and r.block != "Actors")


def resource(block: str) -> Resource:
    return next(r for r in RESOURCES if r.block == block)


def flattened_binding(block: str) -> int:
    """The binding point of a block where there are no groups (OpenGL). Uniform blocks and
    storage buffers have separate binding points in GL, so each kind counts from 0, in
    (group, binding) order: Camera 0, Lights 1, MaterialBlock 2; Actors 0."""
    target = resource(block)
    same_kind = sorted((r.group, r.binding) for r in RESOURCES if r.kind == target.kind)
    return same_kind.index((target.group, target.binding))


# OpenGL's gl_InstanceID starts at 0 in every draw, whatever its first instance; the GL
# vertex stage adds this uniform (at this location), which a GL renderer sets per draw.
BASE_INSTANCE_LOCATION = 0


@dataclass(frozen=True)
class Attribute:
    """One vertex input or stage varying: its location, GLSL type and name."""

    location: int
    glsl_type: str
    name: str
    wgpu_format: str  # the vertex format, for vertex inputs
    interpolation: str = ""  # "flat" for integers, which are not interpolated


# The interleaved vertex, one attribute a field of VERTEX_DTYPE, in order.
VERTEX_ATTRIBUTES = (
    Attribute(0, "vec3", "vertexPosition", "float32x3"),
    Attribute(1, "vec3", "vertexNormal", "float32x3"),
    Attribute(2, "vec4", "vertexColor", "float32x4"),
    Attribute(3, "vec2", "vertexTexCoord", "float32x2"),
)
VERTEX_DTYPE = np.dtype([("position", "<f4", 3), ("normal", "<f4", 3), ("color", "<f4", 4),
                         ("texcoord", "<f4", 2)])

# What the vertex stage writes and the fragment stage (and method code) reads.
VARYINGS = (
    Attribute(0, "vec3", "gPosition", ""),  # view-space position
    Attribute(1, "vec3", "gNormal", ""),  # interpolated normal, not normalized
    Attribute(2, "vec4", "gColor", ""),  # vertex color
    # Texture coordinates, OpenGL's convention: (0, 0) is the image's bottom-left corner.
    Attribute(3, "vec2", "gTexCoord", ""),
    # Batched materials: the index of the actor's material record in its draw's array.
    Attribute(4, "uint", "wgshlb_materialIndex", "", "flat"),
)
FRAGMENT_OUTPUT_LOCATION = 0


def vertex_buffer_layout() -> dict:
    """The wgpu vertex buffer layout of VERTEX_DTYPE."""
    return {
        "array_stride": VERTEX_DTYPE.itemsize,
        "step_mode": "vertex",
        "attributes": [
            {"format": attribute.wgpu_format, "offset": VERTEX_DTYPE.fields[field][1],
             "shader_location": attribute.location}
            for attribute, field in zip(VERTEX_ATTRIBUTES, VERTEX_DTYPE.names, strict=True)
        ],
    }
