"""The per-frame uniform data (camera and lights blocks of frame_blocks.glsl, std140) and
the transforms behind it, computed in float64 and stored as float32."""

from __future__ import annotations

import math

import numpy as np

from wgshlb.glsl.bindings import MAX_LIGHTS
from wgshlb.scene.model import FALLOFFS, LIGHT_TYPES, Camera, Light, Scene

# std140 offsets of frame_blocks.glsl; tests/test_frame_data.py checks them with glslang.
CAMERA_DTYPE = np.dtype({
    "names": ["viewMatrix", "projectionMatrix", "viewDir", "projectionType"],
    "formats": [("<f4", (4, 4)), ("<f4", (4, 4)), ("<f4", 3), "<i4"],
    "offsets": [0, 64, 128, 140],
    "itemsize": 144,
})
LIGHT_DTYPE = np.dtype({
    "names": ["type", "color", "position", "direction", "falloff", "range", "angle"],
    "formats": ["<i4", ("<f4", 4), ("<f4", 3), ("<f4", 3), "<i4", "<f4", "<f4"],
    "offsets": [0, 16, 32, 48, 60, 64, 68],
    "itemsize": 80,
})
LIGHTS_DTYPE = np.dtype({
    "names": ["ambient", "count", "props"],
    "formats": [("<f4", 4), "<i4", (LIGHT_DTYPE, (MAX_LIGHTS,))],
    "offsets": [0, 16, 32],
    "itemsize": 32 + 80 * MAX_LIGHTS,
})
# One record per drawn actor (vertex.glsl's Actor, std430 in a storage buffer: the struct
# is aligned as its matrices, so 132 bytes round up to 144).
ACTOR_DTYPE = np.dtype({
    "names": ["modelViewMatrix", "normalMatrix", "materialIndex"],
    "formats": [("<f4", (4, 4)), ("<f4", (4, 4)), "<u4"],
    "offsets": [0, 64, 128],
    "itemsize": 144,
})


def look_at(position: np.ndarray, target: np.ndarray, up: np.ndarray) -> np.ndarray:
    """World -> view: the camera at the origin looking down -Z, Y up (gluLookAt)."""
    forward = target - position
    forward = forward / np.linalg.norm(forward)
    side = np.cross(forward, up)
    if np.linalg.norm(side) < 1e-12:  # up parallel to the view: any perpendicular will do
        side = np.cross(forward, [1.0, 0.0, 0.0] if abs(forward[0]) < 0.9 else [0.0, 1.0, 0.0])
    side = side / np.linalg.norm(side)
    true_up = np.cross(side, forward)
    view = np.identity(4)
    view[0, :3], view[1, :3], view[2, :3] = side, true_up, -forward
    view[:3, 3] = -view[:3, :3] @ position
    return view


def view_matrix(camera: Camera) -> np.ndarray:
    """The camera's world -> view transform (look_at of its position, target and up)."""
    return look_at(*(np.asarray(v, dtype=np.float64)
                     for v in (camera.position, camera.target, camera.up)))


def projection_matrix(camera: Camera, aspect: float) -> np.ndarray:
    """View -> clip with reversed Z (near at depth 1, far at 0) for float depth precision."""
    near, far = camera.near, camera.far
    matrix = np.zeros((4, 4))
    if camera.projection == "perspective":
        f = 1.0 / math.tan(math.radians(camera.fov) / 2)
        matrix[0, 0], matrix[1, 1] = f / aspect, f
        matrix[2, 2], matrix[2, 3] = near / (far - near), near * far / (far - near)
        matrix[3, 2] = -1.0
    else:
        half_height = camera.height / 2
        matrix[0, 0], matrix[1, 1] = 1 / (half_height * aspect), 1 / half_height
        matrix[2, 2], matrix[2, 3] = 1 / (far - near), far / (far - near)
        matrix[3, 3] = 1.0
    return matrix


def pixel_size(camera: Camera, depths: np.ndarray, height_px: int) -> np.ndarray:
    """The world size of one pixel of a `height_px` high view at each view depth: the
    vertical extent that projection_matrix maps onto the view, over its pixels."""
    depths = np.asarray(depths, dtype=np.float64)
    if camera.projection == "parallel":
        return np.full_like(depths, camera.height / height_px)
    return 2 * depths * math.tan(math.radians(camera.fov) / 2) / height_px


def model_matrices(positions: np.ndarray, rotations: np.ndarray,
                   scales: np.ndarray) -> np.ndarray:
    """(N, 4, 4) model matrices: scale, then rotate about X, Y, Z (degrees), then move."""
    ax, ay, az = np.radians(rotations).T
    cx, sx, cy, sy, cz, sz = np.cos(ax), np.sin(ax), np.cos(ay), np.sin(ay), np.cos(az), np.sin(az)
    count = len(positions)
    rotation = np.empty((count, 3, 3))
    rotation[:, 0, 0] = cy * cz
    rotation[:, 0, 1] = sx * sy * cz - cx * sz
    rotation[:, 0, 2] = cx * sy * cz + sx * sz
    rotation[:, 1, 0] = cy * sz
    rotation[:, 1, 1] = sx * sy * sz + cx * cz
    rotation[:, 1, 2] = cx * sy * sz - sx * cz
    rotation[:, 2, 0] = -sy
    rotation[:, 2, 1] = sx * cy
    rotation[:, 2, 2] = cx * cy
    models = np.zeros((count, 4, 4))
    models[:, :3, :3] = rotation * scales[:, None, :]
    models[:, :3, 3] = positions
    models[:, 3, 3] = 1.0
    return models


# Where the inverse transpose is kept as it is: each of its largest components, squared
# by a shader's length() or normalize() in float32, neither overflows nor underflows.
_NORMAL_MAGNITUDES = (2.0**-60, 2.0**60)


def normal_matrices(linear: np.ndarray) -> np.ndarray:
    """(N, 3, 3) normal matrices of the (N, 3, 3) linear parts of model-view matrices.

    The cofactor matrix C (rows a1 x a2, a2 x a0, a0 x a1 of the rows a0, a1, a2) maps
    normals as the inverse transpose does, and stays right where the matrix is singular:
    a plane scaled to zero along its normal keeps that normal. Where det is usable, C / det
    is the inverse transpose itself, with Ds's magnitudes and the flip of a mirroring
    scale. Where det is 0, or C / det would not survive float32 shading, C is scaled to
    a largest component of 1 (keeping det's sign). A matrix of rank 1 or 0 has C = 0:
    its surface has no normal, and the shaders face a zero normal to the eye.
    """
    linear = np.asarray(linear, dtype=np.float64).reshape(-1, 3, 3)
    if not len(linear):
        return linear.copy()
    with np.errstate(all="ignore"):  # tiny products may underflow; `usable` decides
        # Scaled to a largest entry of 1 first, so that no product overflows.
        size = np.abs(linear).max(axis=(1, 2))
        size = np.where(size > 0, size, 1.0)
        unit = linear / size[:, None, None]
        a0, a1, a2 = unit[:, 0], unit[:, 1], unit[:, 2]
        cofactor = np.stack([np.cross(a1, a2), np.cross(a2, a0), np.cross(a0, a1)], axis=1)
        det = np.einsum("ni,ni->n", a0, cofactor[:, 0])  # det(linear) = det * size^3
        largest = np.abs(cofactor).max(axis=(1, 2))
        # inverse transpose = C(linear) / det(linear) = C(unit) / (det(unit) * size)
        divisor = det * size
        magnitude = largest / np.abs(np.where(det != 0, divisor, 1.0))
        low, high = _NORMAL_MAGNITUDES
        usable = (det != 0) & (magnitude >= low) & (magnitude <= high)
        # det 0: no orientation to keep (which side a zero scale mirrors is not in the
        # matrix); the shipped shaders face normals to the eye anyway.
        sign = np.where(det < 0, -1.0, 1.0)
        divisor = np.where(usable, divisor, sign * np.where(largest > 0, largest, 1.0))
        return cofactor / divisor[:, None, None]


def actor_records(view: np.ndarray, models: np.ndarray,
                  material_indices: np.ndarray | None = None,
                  model_normals: np.ndarray | None = None) -> np.ndarray:
    """Model-view and normal matrices (inverse transpose, Ds), column-major float32, and
    each actor's material record index (batched materials; 0 otherwise). `view` is rigid
    (look_at), so the normal matrix of view @ model is the view's rotation times the
    model's (`model_normals`, computed here when not given)."""
    model_view = view @ models
    records = np.zeros(len(models), ACTOR_DTYPE)
    if material_indices is not None:
        records["materialIndex"] = material_indices
    if model_normals is None:
        model_normals = normal_matrices(models[:, :3, :3])
    # numpy is row-major and GLSL column-major: store the transposes.
    records["modelViewMatrix"] = np.transpose(model_view, (0, 2, 1))
    normal = np.zeros_like(model_view)
    normal[:, :3, :3] = view[:3, :3] @ model_normals
    normal[:, 3, 3] = 1.0
    records["normalMatrix"] = np.transpose(normal, (0, 2, 1))
    return records


def camera_record(camera: Camera, view: np.ndarray, projection: np.ndarray) -> np.ndarray:
    record = np.zeros((), CAMERA_DTYPE)
    record["viewMatrix"] = view.T
    record["projectionMatrix"] = projection.T
    record["viewDir"] = (0.0, 0.0, -1.0)
    record["projectionType"] = 0 if camera.projection == "perspective" else 1
    return record


def lights_sent(scene: Scene) -> list[Light]:
    """The lights the shaders see: those on, at most 8; a scene without any light gets
    Ds's default, a white point light at the camera."""
    if not scene.lights:
        return [Light(type="point", position=scene.camera.position)]
    return [light for light in scene.lights if light.on][:MAX_LIGHTS]


def lights_record(scene: Scene, view: np.ndarray) -> np.ndarray:
    record = np.zeros((), LIGHTS_DTYPE)
    record["ambient"] = scene.ambient
    lights = lights_sent(scene)
    record["count"] = len(lights)
    for slot, light in zip(record["props"], lights, strict=False):
        direction = view[:3, :3] @ np.asarray(light.direction, dtype=np.float64)
        length = np.linalg.norm(direction)
        slot["type"] = LIGHT_TYPES.index(light.type)
        slot["color"] = light.color
        slot["position"] = (view @ np.append(light.position, 1.0))[:3]
        slot["direction"] = direction / length if length > 0 else (0.0, 0.0, -1.0)
        slot["falloff"] = FALLOFFS.index(light.falloff)
        slot["range"] = light.range
        slot["angle"] = light.angle
    return record


def frustum_planes(projection: np.ndarray) -> np.ndarray:
    """(6, 4) view-space planes (inside: n.p + d >= 0), unit normals (Gribb-Hartmann)."""
    rows = projection
    planes = np.array([
        rows[3] + rows[0], rows[3] - rows[0],  # left, right
        rows[3] + rows[1], rows[3] - rows[1],  # bottom, top
        rows[2], rows[3] - rows[2],            # far (depth 0), near (depth 1): reversed Z
    ])
    return planes / np.linalg.norm(planes[:, :3], axis=1, keepdims=True)
