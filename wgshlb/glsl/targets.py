"""GLSL targets (vulkan, gl, trace): everything that depends on where the generated GLSL
runs - its dialect, the templates' `$name` values, the language rules, the stored-type
policy and the limits `target.check(shader)` enforces (README, "The target contract").
Every uniform block says std140, except the material block of GL_SHARED's dialect: the
default layout is what breaks on GL, where Mesa's `shared` is std430."""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from functools import cached_property
from types import MappingProxyType

from wgshlb.diagnostics import Diagnostic, at
from wgshlb.glsl import bindings
from wgshlb.glsl.scope import declared_names, function_macros
from wgshlb.glsl.templates import (
    FRAGMENT_TEMPLATE,
    MATERIAL_TEMPLATE,
    TRACE_SHADE_TEMPLATE,
    VERTEX_TEMPLATE,
    expand,
)
from wgshlb.language.model import Property, Shader
from wgshlb.language.reserved import reserved_reason
from wgshlb.language.rules import LanguageRules
from wgshlb.layout.block import BlockLayout, layout_block
from wgshlb.layout.storage import GLSL_STORAGE, NAGA_STORAGE, StoragePolicy

BLOCK_RULES = "std140"  # of every uniform block in every target
_WORD = re.compile(r"\b\w+\b")
_COMMENT = re.compile(r"//[^\n]*|/\*.*?\*/", re.S)


@dataclass(frozen=True)
class TextureSlots:
    """Where one texture property is bound: a group (None where there are none) and the
    binding of its texture, and of its sampler where samplers are separate (else None)."""

    group: int | None
    binding: int
    sampler_binding: int | None


@dataclass(frozen=True)
class Dialect:
    """How a dialect of GLSL 450 declares resources and reads the instance index."""

    name: str
    descriptor_sets: bool  # `set = N` in layout qualifiers (Vulkan); else bindings flatten
    instance_index: str  # the actor's index in the vertex stage
    instance_declarations: str  # what `instance_index` needs declared
    glslang_options: tuple[str, ...]  # glslangValidator's options for these semantics
    # How the material block is packed: std140, or GL's default `shared` layout (a port's
    # mistake, see OPENGL_SHARED_GLSL).
    material_packing: str = "std140"

    def texture_slots(self, index: int) -> TextureSlots:
        """Where a material's texture `index` (declaration order) is bound."""
        if self.descriptor_sets:
            return TextureSlots(bindings.MATERIAL_GROUP, bindings.texture_binding(index),
                                bindings.sampler_binding(index))
        return TextureSlots(None, bindings.texture_unit(index), None)

    def texture_declarations(self, index: int, texture: str, sampler: str) -> str:
        """The declarations of a material's texture `index`, named `texture` (and, with
        separate samplers, `sampler`)."""
        slots = self.texture_slots(index)
        if slots.group is None:
            return f"layout(binding = {slots.binding}) uniform sampler2D {texture};"
        return (f"layout(set = {slots.group}, binding = {slots.binding}) "
                f"uniform texture2D {texture};\n"
                f"layout(set = {slots.group}, binding = {slots.sampler_binding}) "
                f"uniform sampler {sampler};")

    def sampled(self, texture: str, sampler: str) -> str:
        """What `material.NAME` of a texture becomes in method code: a sampler2D."""
        return f"sampler2D({texture}, {sampler})" if self.descriptor_sets else texture

    def resource_layout(self, block: str) -> str:
        """The layout qualifier of one buffer of the binding contract."""
        resource = bindings.resource(block)
        packing = "std140" if resource.kind == "uniform" else "std430"
        if block == "MaterialBlock":
            packing = self.material_packing
        if self.descriptor_sets:
            return f"layout({packing}, set = {resource.group}, binding = {resource.binding})"
        return f"layout({packing}, binding = {bindings.flattened_binding(block)})"


VULKAN_GLSL = Dialect(
    name="Vulkan GLSL 4.50 (GL_KHR_vulkan_glsl)",
    descriptor_sets=True,
    instance_index="gl_InstanceIndex",
    instance_declarations="// gl_InstanceIndex counts from the draw's first instance.",
    glslang_options=("-V",),
)
OPENGL_GLSL = Dialect(
    name="GLSL 4.50 core for OpenGL 4.5",
    descriptor_sets=False,
    instance_index="gl_InstanceID + wgshlb_baseInstance",
    instance_declarations=(
        "// gl_InstanceID counts from 0 in every draw: the renderer sets the first instance.\n"
        f"layout(location = {bindings.BASE_INSTANCE_LOCATION}) uniform int wgshlb_baseInstance;"
    ),
    glslang_options=(),
)
# The GL dialect with the material block in GL's default layout, filled with std140 bytes
# anyway: the mistake a port makes, which `render --backend gl --gl-layout shared` and
# compare.py show.
OPENGL_SHARED_GLSL = replace(OPENGL_GLSL, name=f"{OPENGL_GLSL.name}, the material block shared",
                             material_packing="shared")


def _declarations(attributes: Sequence[bindings.Attribute], qualifier: str) -> str:
    return "\n".join(f"layout(location = {a.location}) "
                     f"{a.interpolation + ' ' if a.interpolation else ''}{qualifier} "
                     f"{a.glsl_type} {a.name};" for a in attributes)


@dataclass(frozen=True)
class Target:
    name: str  # as the command line names it
    description: str
    dialect: Dialect
    storage: StoragePolicy
    max_block_size: int  # bytes of the material block every implementation takes
    block_limit: str  # who guarantees max_block_size, for the message
    stage: str = "fragment"  # of the shader a material's GLSL is: "fragment" | "compute"
    shading_template: str = FRAGMENT_TEMPLATE  # the template a material's GLSL starts from
    # Whether light i reaches P along L (at distance d, 0: infinitely far) in lightVector:
    # always in a rasterizer; a ray tracer casts a shadow ray.
    light_reaches: str = "true"
    # viewVector(P): from the eye towards P in a rasterizer; a ray tracer's is the shaded
    # ray's own direction, which at a bounce comes from the mirror, not the eye.
    view_vector: str = "camera.projectionType == 0 ? normalize(P) : camera.viewDir"
    # What method code may not use here: a GLSL word -> why (a named error at its line).
    forbidden: Mapping[str, str] = field(default_factory=lambda: MappingProxyType({}))

    @cached_property
    def template_values(self) -> Mapping[str, str]:
        """Every `$name` of the templates, from the binding contract."""
        layout = self.dialect.resource_layout
        return MappingProxyType({
            "camera_layout": layout("Camera"),
            "lights_layout": layout("Lights"),
            "material_layout": layout("MaterialBlock"),
            "actors_layout": layout("Actors"),
            "max_lights": str(bindings.MAX_LIGHTS),
            "vertex_inputs": _declarations(bindings.VERTEX_ATTRIBUTES, "in"),
            "varyings_out": _declarations(bindings.VARYINGS, "out"),
            "varyings_in": _declarations(bindings.VARYINGS, "in"),
            "fragment_output_location": str(bindings.FRAGMENT_OUTPUT_LOCATION),
            "instance_index": self.dialect.instance_index,
            "instance_declarations": self.dialect.instance_declarations,
            "light_reaches": self.light_reaches,
            "view_vector": self.view_vector,
            "trace_workgroup": str(bindings.TRACE_WORKGROUP),
            "trace_stack": str(bindings.TRACE_STACK),
            **{f"{r.block.lower()}_layout": layout(r.block) for r in bindings.TRACE_RESOURCES},
        })

    def expand(self, template: str) -> str:
        """A template of this target, includes pasted and values filled, inserts left out."""
        return expand(template, self.template_values)

    def vertex_source(self) -> str:
        """The vertex stage every material shares."""
        return self.expand(VERTEX_TEMPLATE)

    @cached_property
    def scope_text(self) -> str:
        """The template code that shares the fragment stage's global scope with the
        user's methods."""
        return self.expand(self.shading_template) + self.expand(MATERIAL_TEMPLATE)

    @cached_property
    def language_rules(self) -> LanguageRules:
        """What the checker reserves for this target: its templates' global names. A
        function-like macro's name is left to properties (`material.texture` is never
        expanded); `check` refuses it as a function's name."""
        return LanguageRules(declared_names(self.scope_text) - {"MainShader"}
                             - self.function_rules.reserved_names)

    @cached_property
    def function_rules(self) -> LanguageRules:
        """What a function name may not be beyond `language_rules`: its templates'
        function-like macros, which would expand the function's declaration."""
        return LanguageRules(function_macros(self.scope_text))

    @property
    def validator(self) -> str:
        """What compiles this target's GLSL to check it (`wgshlb check`): "naga", through
        wgpu in the compile worker, for the Vulkan dialect wgpu runs; else "glslang"."""
        return "naga" if self.dialect is VULKAN_GLSL else "glslang"

    def layout(self, properties: Sequence[Property]) -> BlockLayout:
        """The material block as this target declares it."""
        return layout_block(properties, BLOCK_RULES, self.storage)

    def check(self, shader: Shader) -> list[Diagnostic]:
        """What this target refuses in a checked shader, each at its line: a name its
        templates declare (when the shader was checked under other rules) and a material
        block over its limit."""
        source, rules = shader.source, self.language_rules
        problems = []
        for prop in shader.properties:
            reason = reserved_reason(prop.name, rules)
            if reason:
                problems.append(at(source, prop.name_offset, f"property name {reason}"))
        for function in shader.functions:
            reason = reserved_reason(function.name, rules) \
                or reserved_reason(function.name, self.function_rules)
            if reason:
                problems.append(at(source, function.name_offset, f"function name {reason}"))
        for function in shader.functions:
            # Comments blanked, offsets kept: a word in a comment is no use of it.
            body = _COMMENT.sub(lambda m: " " * len(m[0]),
                                source.text[function.body_offset:function.end])
            for match in _WORD.finditer(body):
                reason = self.forbidden.get(match[0])
                # A member (`material.dFdx`, a property's name) is no use of the built-in.
                if reason and not body[:match.start()].rstrip().endswith("."):
                    problems.append(at(source, function.body_offset + match.start(),
                                       f"'{match[0]}' {reason} (target {self.name})"))
        if len(shader.textures) > bindings.MAX_MATERIAL_TEXTURES:
            problems.append(at(source, shader.textures[bindings.MAX_MATERIAL_TEXTURES].name_offset,
                               f"'{shader.name}' has {len(shader.textures)} texture properties; "
                               f"a material takes at most {bindings.MAX_MATERIAL_TEXTURES} "
                               f"(target {self.name})"))
        size = self.layout(shader.properties).size
        if size > self.max_block_size:
            problems.append(at(source, shader.name_offset, (
                f"the material block of '{shader.name}' needs {size} bytes; "
                f"{self.block_limit} {self.max_block_size} for a uniform buffer "
                f"(target {self.name})")))
        return sorted(problems, key=lambda d: (d.line, d.col))


VULKAN = Target(
    name="vulkan",
    description="wgpu through naga to SPIR-V (Vulkan, lavapipe): what wgshlb renders with",
    dialect=VULKAN_GLSL,
    storage=NAGA_STORAGE,
    max_block_size=65536,  # WebGPU's maxUniformBufferBindingSize default
    block_limit="WebGPU guarantees",
)
GL = Target(
    name="gl",
    description="GLSL 4.50 core for an OpenGL 4.5 context",
    dialect=OPENGL_GLSL,
    storage=GLSL_STORAGE,
    max_block_size=16384,  # OpenGL 4.5's minimum GL_MAX_UNIFORM_BLOCK_SIZE
    block_limit="OpenGL 4.5 guarantees",
)
# GL whose material block is packed `shared` (OPENGL_SHARED_GLSL); not a target of its own.
GL_SHARED = replace(GL, dialect=OPENGL_SHARED_GLSL)

_NO_PIXEL = ("is not ray-traceable: a compute shader has no neighbouring pixels to take "
             "derivatives from")
TRACE = Target(
    name="trace",
    description="a compute shader shading ray hits through wgpu/naga (render --raytrace)",
    dialect=VULKAN_GLSL,
    storage=NAGA_STORAGE,
    max_block_size=65536,
    block_limit="WebGPU guarantees",
    stage="compute",
    shading_template=TRACE_SHADE_TEMPLATE,
    light_reaches="wgshlb_unshadowed(P, L, d)",
    view_vector="wgshlb_incoming",
    forbidden=MappingProxyType({
        **dict.fromkeys(("dFdx", "dFdy", "fwidth", "dFdxFine", "dFdyFine", "dFdxCoarse",
                         "dFdyCoarse", "fwidthFine", "fwidthCoarse"), _NO_PIXEL),
        "discard": "is not ray-traceable: a compute shader has no fragment to discard",
        "gl_FragCoord": "is not ray-traceable: a ray's hit has no fragment coordinate",
    }),
)

TARGETS: Mapping[str, Target] = MappingProxyType({t.name: t for t in (VULKAN, GL, TRACE)})
DEFAULT_TARGET = VULKAN
