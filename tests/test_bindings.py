"""The binding contract (wgshlb/glsl/bindings.py) against what glslang compiles.

For every target, the assembled fragment stage and the shared vertex stage are compiled by
glslang under the target's semantics (`-V`: Vulkan; `-G`: OpenGL) and read back from the
SPIR-V: every block's set and binding, the light array's length, the vertex inputs' and
the varyings' locations and types, the fragment output's location. Each must equal the
Python constant, which the templates never restate (checked below too). The Python-side
records (the lights record, the vertex dtype, the wgpu vertex layout) must agree with
the same constants.
"""

from __future__ import annotations

import re
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from glslang_oracle import Disassembly, missing_tools

from wgshlb.diagnostics import SourceFile
from wgshlb.glsl import bindings
from wgshlb.glsl.assemble import assemble_fragment
from wgshlb.glsl.pipeline_state import VERTEX_LAYOUT
from wgshlb.glsl.targets import GL, TARGETS, TRACE, VULKAN, Target
from wgshlb.glsl.templates import SHADERS_DIR, TRACE_RAYS_TEMPLATE
from wgshlb.language.library import parse_source
from wgshlb.language.model import Shader
from wgshlb.render.frame_data import LIGHTS_DTYPE
from wgshlb.scene import meshes

# Every property type, arrays too, and a method reading the material, the lights and
# the varyings, so nothing is optimised away.
SHADER = """Shader Contract {
    Property {
        float f {0.5} bool b {true} mat2 m vec3 v[3] mat3 n color c int i uvec2 u
        mat2 ms[2] float w[4] vec2 p
    }
    Method {
        color MainShader() {
            vec4 light = lights.props[0].color * float(lights.count) + camera.viewMatrix[0];
            return light + gColor + vec4(gPosition + gNormal, material.f);
        }
    }
}
"""

_NAME = re.compile(r'^\s*OpName (%\d+) "([^"]*)"$', re.M)
_DECORATE = re.compile(r"^\s*OpDecorate (%\d+) (\w+)(?: (\d+))?$", re.M)
_RESULT = re.compile(r"^\s*(%\d+) = (Op\w+)((?: \S+)*)$", re.M)


@pytest.fixture(scope="module", autouse=True)
def glslang_tools() -> None:
    reason = missing_tools()
    if reason is not None:
        print(f"\nskipped: {reason}")
        pytest.skip(reason)


def spirv_disassembly(source: str, stage: str, target: Target) -> str:
    """glslang's SPIR-V of one stage under the target's semantics, disassembled. GL has
    no SPIR-V of its own: `-G` is glslang's OpenGL-semantics SPIR-V (ARB_gl_spirv)."""
    client = "-V" if target.dialect.descriptor_sets else "-G"
    with tempfile.TemporaryDirectory(prefix="bindings-") as folder:
        path, spv = Path(folder) / f"stage.{stage}", Path(folder) / "stage.spv"
        path.write_text(source)
        compiled = subprocess.run(["glslangValidator", client, "-S", stage, str(path), "-o",
                                   str(spv)], capture_output=True, text=True, check=False)
        assert compiled.returncode == 0, compiled.stdout + compiled.stderr + source
        return subprocess.run(["spirv-dis", "--raw-id", str(spv)], capture_output=True,
                              text=True, check=True).stdout


@dataclass(frozen=True)
class Interface:
    """What one stage's SPIR-V says about its interface."""

    text: str

    def _results(self) -> dict[str, tuple[str, list[str]]]:
        return {m[1]: (m[2], m[3].split()) for m in _RESULT.finditer(self.text)}

    def _names(self) -> dict[str, str]:
        return {m[1]: m[2] for m in _NAME.finditer(self.text)}

    def decorations(self, result_id: str) -> dict[str, int | None]:
        return {m[2]: int(m[3]) if m[3] else None for m in _DECORATE.finditer(self.text)
                if m[1] == result_id}

    def glsl_type(self, type_id: str) -> str:
        """The GLSL name of a scalar or vector type id."""
        op, operands = self._results()[type_id]
        if op == "OpTypeFloat":
            return "float"
        if op == "OpTypeInt":
            return "int" if operands[1] == "1" else "uint"
        if op == "OpTypeVector":
            prefix = {"float": "", "int": "i", "uint": "u"}[self.glsl_type(operands[0])]
            return f"{prefix}vec{operands[1]}"
        raise AssertionError(f"unexpected type {op} {operands}")

    def variables(self, storage_class: str) -> dict[str, str]:
        """name -> result id of the variables of a storage class."""
        names, results = self._names(), self._results()
        return {names.get(v, ""): v for v, (op, operands) in results.items()
                if op == "OpVariable" and operands[1] == storage_class}

    def block_variable(self, block: str) -> str:
        """The variable whose type is a pointer to the block struct named `block`."""
        names, results = self._names(), self._results()
        structs = {i for i, name in names.items() if name == block}
        pointers = {i for i, (op, operands) in results.items()
                    if op == "OpTypePointer" and operands[1] in structs}
        (variable,) = [v for v, (op, operands) in results.items()
                       if op == "OpVariable" and operands[0] in pointers]
        return variable

    def locations(self, storage_class: str) -> dict[str, tuple[int, str]]:
        """name -> (location, GLSL type) of the user-declared in/out variables."""
        results = self._results()
        found = {}
        for name, variable in self.variables(storage_class).items():
            decorations = self.decorations(variable)
            if "Location" in decorations:
                pointee = results[results[variable][1][0]][1][1]
                found[name] = (decorations["Location"], self.glsl_type(pointee))
        return found

    def array_length(self, element_struct: str) -> int:
        """The length of the array type whose elements are struct `element_struct`."""
        names, results = self._names(), self._results()
        element = next(i for i, name in names.items() if name == element_struct
                       and results.get(i, ("",))[0] == "OpTypeStruct")
        (length_id,) = [operands[1] for op, operands in results.values()
                        if op == "OpTypeArray" and operands[0] == element]
        op, operands = results[length_id]
        assert op == "OpConstant"
        return int(operands[1])

    def builtins(self) -> set[str]:
        return {m[3] for m in re.finditer(r"OpDecorate (%\d+) (BuiltIn) (\w+)", self.text)}


def contract_shader() -> Shader:
    (shader,), diagnostics = parse_source(SourceFile("contract.shlb", SHADER))
    assert not diagnostics, [d.format() for d in diagnostics]
    return shader


RASTER_TARGETS = [t for t in TARGETS.values() if t.stage == "fragment"]
RASTER_RESOURCES = [r for r in bindings.RESOURCES if r not in bindings.TRACE_RESOURCES]


@pytest.fixture(scope="module", params=RASTER_TARGETS, ids=lambda target: target.name)
def stages(request: pytest.FixtureRequest) -> tuple[Target, Interface, Interface, str]:
    target: Target = request.param
    fragment = spirv_disassembly(assemble_fragment(contract_shader(), target).glsl, "frag",
                                 target)
    vertex = spirv_disassembly(target.vertex_source(), "vert", target)
    return target, Interface(fragment), Interface(vertex), fragment


def expected_binding(target: Target, resource: bindings.Resource) -> tuple[int, int]:
    """(set, binding) the contract gives a block in this target's dialect."""
    if target.dialect.descriptor_sets:
        return resource.group, resource.binding
    return 0, bindings.flattened_binding(resource.block)  # GL: no sets


def test_blocks_are_at_the_contract_bindings(stages: tuple[Target, Interface, Interface, str],
                                             ) -> None:
    target, fragment, vertex, _ = stages
    in_fragment = {"Camera", "Lights", "MaterialBlock"}
    for resource in RASTER_RESOURCES:
        for stage, present in ((fragment, resource.block in in_fragment),
                               (vertex, resource.block != "MaterialBlock")):
            if not present:
                continue
            decorations = stage.decorations(stage.block_variable(resource.block))
            found = (decorations.get("DescriptorSet"), decorations.get("Binding"))
            assert found == expected_binding(target, resource), (target.name, resource)


def test_gl_bindings_are_numbered_per_kind() -> None:
    # OpenGL counts uniform-block and storage-buffer binding points separately.
    assert [bindings.flattened_binding(r.block) for r in RASTER_RESOURCES] == [0, 1, 2, 0]


def test_the_ray_tracers_kernels_declare_the_contracts_bindings() -> None:
    """Both trace kernels (glslang's SPIR-V of them), every buffer of the trace group and
    the frame group at its contract binding; the shading kernel's material group too."""
    shading = Interface(spirv_disassembly(assemble_fragment(contract_shader(), TRACE).glsl,
                                          "comp", TRACE))
    rays = Interface(spirv_disassembly(TRACE.expand(TRACE_RAYS_TEMPLATE), "comp", TRACE))
    for kernel, blocks in ((shading, [*bindings.TRACE_RESOURCES,
                                      *(bindings.resource(b) for b in
                                        ("Camera", "Lights", "MaterialBlock"))]),
                           (rays, [r for r in bindings.TRACE_RESOURCES
                                   if r.group != bindings.DISPATCH_GROUP])):
        for resource in blocks:
            decorations = kernel.decorations(kernel.block_variable(resource.block))
            assert (decorations.get("DescriptorSet"), decorations.get("Binding")) == \
                (resource.group, resource.binding), resource


def test_light_array_holds_max_lights(stages: tuple[Target, Interface, Interface, str]) -> None:
    _, fragment, vertex, _ = stages
    assert fragment.array_length("Light") == vertex.array_length("Light") == bindings.MAX_LIGHTS
    assert LIGHTS_DTYPE["props"].shape == (bindings.MAX_LIGHTS,)


def test_vertex_inputs_and_varyings_follow_the_contract(
        stages: tuple[Target, Interface, Interface, str]) -> None:
    _, fragment, vertex, _ = stages
    inputs = {a.name: (a.location, a.glsl_type) for a in bindings.VERTEX_ATTRIBUTES}
    assert vertex.locations("Input") == inputs
    varyings = {a.name: (a.location, a.glsl_type) for a in bindings.VARYINGS}
    assert vertex.locations("Output") == varyings
    assert fragment.locations("Input") == varyings
    assert fragment.locations("Output") == {
        "fragColor": (bindings.FRAGMENT_OUTPUT_LOCATION, "vec4")}


def test_instance_index_per_dialect(stages: tuple[Target, Interface, Interface, str]) -> None:
    target, _, vertex, _ = stages
    if target is VULKAN:
        assert "InstanceIndex" in vertex.builtins()
    else:  # gl_InstanceID starts at 0 in every draw: plus the base instance uniform
        assert "InstanceId" in vertex.builtins() and "InstanceIndex" not in vertex.builtins()
        base = vertex.variables("UniformConstant")["wgshlb_baseInstance"]
        assert vertex.decorations(base)["Location"] == bindings.BASE_INSTANCE_LOCATION


def test_gl_material_block_is_laid_out_as_computed(
        stages: tuple[Target, Interface, Interface, str]) -> None:
    target, _, _, fragment_text = stages
    shader = contract_shader()
    glslang = Disassembly.parse(fragment_text).struct_layout("MaterialBlock")
    layout = target.layout(shader.properties)
    for member in layout.members:
        found = glslang[member.name]
        if member.converted:  # declared as vec4 columns: the column stride is the array's
            assert (found.offset, found.array_stride) == (member.offset, member.matrix_stride)
        else:
            assert (found.offset, found.array_stride, found.matrix_stride) == (
                member.offset, member.array_stride, member.matrix_stride), member.name
    # The bytes are the same in every target, so one Material buffer serves them all.
    assert [m.offset for m in layout.members] == [m.offset for m in
                                                  VULKAN.layout(shader.properties).members]
    assert layout.dtype() == VULKAN.layout(shader.properties).dtype()


def test_gl_declares_bool_and_mat2_as_written() -> None:
    declared = {m.name: m.glsl_type for m in GL.layout(contract_shader().properties).members}
    assert (declared["b"], declared["m"], declared["ms"]) == ("bool", "mat2", "mat2[2]")
    declared = {m.name: m.glsl_type for m in VULKAN.layout(contract_shader().properties).members}
    assert (declared["b"], declared["m"], declared["ms"]) == ("uint", "vec4[2]", "vec4[4]")


def test_vertex_format_is_one_definition() -> None:
    assert meshes.VERTEX_DTYPE is bindings.VERTEX_DTYPE
    assert bindings.vertex_buffer_layout() == VERTEX_LAYOUT
    components = {"float32x2": 2, "float32x3": 3, "float32x4": 4}
    attributes = VERTEX_LAYOUT["attributes"]
    for attribute, layout, field in zip(bindings.VERTEX_ATTRIBUTES, attributes,
                                        bindings.VERTEX_DTYPE.names, strict=True):
        dtype, offset = bindings.VERTEX_DTYPE.fields[field][:2]
        assert layout == {"format": attribute.wgpu_format, "offset": offset,
                          "shader_location": attribute.location}
        assert dtype.shape == (components[attribute.wgpu_format],) == (
            int(attribute.glsl_type[-1]),)
        assert dtype.base == np.dtype("<f4") and attribute.glsl_type.startswith("vec")
    assert VERTEX_LAYOUT["array_stride"] == bindings.VERTEX_DTYPE.itemsize


# Numbers of the contract a template may not write: they come from bindings.py.
_LITERALS = re.compile(r"\b(set|binding|location)\s*=\s*\d|props\[\d|\bin\s+\w+\s+(gPosition|"
                       r"gNormal|gColor|vertex\w+)\b")


def test_templates_write_no_number_of_the_contract() -> None:
    for path in sorted(SHADERS_DIR.glob("*.glsl")):
        for number, line in enumerate(path.read_text().splitlines(), 1):
            assert not _LITERALS.search(line), f"{path.name}:{number}: {line}"
