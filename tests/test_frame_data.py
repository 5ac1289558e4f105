"""The camera, lights and per-actor records Python writes, against glslang's offsets for
the template blocks, and the transforms against their definitions."""

from __future__ import annotations

import numpy as np
import pytest
from glslang_oracle import Disassembly, compile_to_disassembly, missing_tools

from wgshlb.glsl.targets import VULKAN
from wgshlb.render.frame_data import (
    ACTOR_DTYPE,
    CAMERA_DTYPE,
    LIGHT_DTYPE,
    LIGHTS_DTYPE,
    frustum_planes,
    look_at,
    model_matrices,
    projection_matrix,
)
from wgshlb.scene.model import Camera


@pytest.fixture(scope="module")
def vertex_stage() -> Disassembly:
    reason = missing_tools()
    if reason is not None:
        print(f"\nskipped: {reason}")
        pytest.skip(reason)
    # glslang's -S frag would reject the vertex stage's outputs; compile it as a vertex one.
    source = VULKAN.vertex_source()
    return Disassembly.parse(compile_to_disassembly(source, stage="vert"))


@pytest.mark.parametrize(("block", "dtype"), [
    ("Camera", CAMERA_DTYPE), ("Light", LIGHT_DTYPE), ("Lights", LIGHTS_DTYPE),
    ("Actor", ACTOR_DTYPE),
])
def test_record_offsets_match_glslang(vertex_stage: Disassembly, block: str,
                                      dtype: np.dtype) -> None:
    layout = vertex_stage.struct_layout(block)
    assert list(layout) == list(dtype.names)
    for name, member in layout.items():
        assert dtype.fields[name][1] == member.offset, name
    if block == "Lights":
        assert layout["props"].array_stride == LIGHT_DTYPE.itemsize


def test_look_at_maps_eye_to_origin_and_target_down_minus_z() -> None:
    view = look_at(np.array([1.0, 2.0, 3.0]), np.array([1.0, 2.0, -7.0]), np.array([0, 1.0, 0]))
    assert np.allclose(view @ [1.0, 2.0, 3.0, 1.0], [0, 0, 0, 1])
    assert np.allclose(view @ [1.0, 2.0, -7.0, 1.0], [0, 0, -10, 1])


@pytest.mark.parametrize("projection", ["perspective", "parallel"])
def test_reversed_z_puts_near_at_1_and_far_at_0(projection: str) -> None:
    camera = Camera(projection=projection, near=0.5, far=80.0)
    matrix = projection_matrix(camera, 1.5)
    for z, depth in ((-0.5, 1.0), (-80.0, 0.0)):
        clip = matrix @ [0.0, 0.0, z, 1.0]
        assert clip[2] / clip[3] == pytest.approx(depth)
    planes = frustum_planes(matrix)
    inside = np.array([0.0, 0.0, -10.0])
    assert (planes[:, :3] @ inside + planes[:, 3] > 0).all()
    behind = np.array([0.0, 0.0, 1.0])
    assert (planes[:, :3] @ behind + planes[:, 3] < 0).any()


def test_model_matrices_scale_then_rotate_xyz_then_move() -> None:
    (model,) = model_matrices(np.array([[1.0, 2.0, 3.0]]), np.array([[90.0, 0.0, 90.0]]),
                              np.array([[2.0, 1.0, 1.0]]))
    # x scaled by 2, then X by 90 (x stays), then Z by 90: x -> y; then moved.
    assert np.allclose(model @ [1.0, 0.0, 0.0, 1.0], [1.0, 4.0, 3.0, 1.0])
    # y: X by 90 takes it to z, Z by 90 keeps z.
    assert np.allclose(model @ [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0])
