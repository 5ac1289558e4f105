"""Camera navigation for the editor's viewport: orbit, pan, zoom and frame, each returning
a new Camera (the one given is never changed). Pure numpy: the view axes come from
frame_data's look_at, so a move agrees with what the renderer shows."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from wgshlb.render import frame_data
from wgshlb.render.frame_data import model_matrices, view_matrix
from wgshlb.scene.build import RenderActor
from wgshlb.scene.model import Camera

# How far the turntable's pitch may go from the horizon: short of the up axis, where
# look_at has no side vector and the view would spin or flip.
MAX_PITCH = 89.0
ZOOM_FACTOR = 0.85  # what one wheel step in multiplies the distance (or parallel height) by
# What `frame` leaves around the sphere: its diameter spans 1 / MARGIN of the view.
MARGIN = 1.1
# The largest far / near `frame` makes when it has to move a plane: reversed Z keeps
# float depth precise far beyond this, but a wider range buys nothing.
MAX_DEPTH_RATIO = 1e5


def _vec(value: tuple[float, float, float] | np.ndarray) -> np.ndarray:
    return np.asarray(value, dtype=np.float64)


def _tuple(value: np.ndarray) -> tuple[float, float, float]:
    return (float(value[0]), float(value[1]), float(value[2]))


def _axes(camera: Camera) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World-space right, up and forward of the camera's view, as the renderer builds it."""
    view = view_matrix(camera)
    return view[0, :3], view[1, :3], -view[2, :3]


def orbit(camera: Camera, dx: float, dy: float, degrees_per_pixel: float = 0.4) -> Camera:
    """Turntable orbit about the target by a mouse drag of (dx, dy) pixels, y down.

    As in Blender and Unity the drag turns the scene: dragging right turns the scene
    right (the camera goes left around the target, about `up`); dragging down tilts the
    scene's near side down (the camera rises, looking more from above). The distance to
    the target is kept, and the camera stays within MAX_PITCH degrees of the horizon.
    """
    target = _vec(camera.target)
    offset = _vec(camera.position) - target
    distance = float(np.linalg.norm(offset))
    up = _vec(camera.up) / np.linalg.norm(camera.up)
    right, _, _ = _axes(camera)
    # right x up is the horizontal direction from the target to the camera; built from
    # look_at's side vector it exists even when the camera looks along `up`.
    horizontal = np.cross(right, up)
    horizontal /= np.linalg.norm(horizontal)
    pitch = math.atan2(float(offset @ up), float(offset @ horizontal))
    limit = math.radians(MAX_PITCH)
    pitch = min(max(pitch + math.radians(dy * degrees_per_pixel), -limit), limit)
    # A positive turn about `up` moves the camera to its right: dragging right turns by -dx.
    yaw = math.radians(-dx * degrees_per_pixel)
    horizontal = horizontal * math.cos(yaw) + np.cross(up, horizontal) * math.sin(yaw)
    direction = horizontal * math.cos(pitch) + up * math.sin(pitch)
    position = target + direction / np.linalg.norm(direction) * distance
    return replace(camera, position=_tuple(position))


def fitted(camera: Camera, image_aspect: float, panel_aspect: float) -> Camera:
    """The scene's camera framing the scene's image (`image_aspect`, width / height) in a
    panel of `panel_aspect`: as it is where the panel is as wide or wider (the vertical
    field of view kept), widened vertically where it is narrower, so that the horizontal
    field of view is the scene's and nothing the scene's image shows is cut."""
    if panel_aspect >= image_aspect:
        return camera
    stretch = image_aspect / panel_aspect
    if camera.projection == "perspective":
        half = math.atan(math.tan(math.radians(camera.fov) / 2) * stretch)
        return replace(camera, fov=math.degrees(2 * half))
    return replace(camera, height=camera.height * stretch)


def pixel_size(camera: Camera, viewport_height: int) -> float:
    """World size of one pixel at the target's depth."""
    distance = np.linalg.norm(_vec(camera.target) - _vec(camera.position))
    return float(frame_data.pixel_size(camera, distance, viewport_height))


def pan(camera: Camera, dx: float, dy: float, viewport_height: int) -> Camera:
    """Move position and target in the view plane by a drag of (dx, dy) pixels, y down,
    so that the point at the target's depth stays under the mouse."""
    right, true_up, _ = _axes(camera)
    size = pixel_size(camera, viewport_height)
    # The scene follows the mouse, so the camera moves against it (screen y is down).
    shift = (-dx * right + dy * true_up) * size
    return replace(camera, position=_tuple(_vec(camera.position) + shift),
                   target=_tuple(_vec(camera.target) + shift))


def zoom(camera: Camera, steps: float) -> Camera:
    """A mouse wheel of `steps` (positive: in). Perspective dollies toward the target,
    the distance times ZOOM_FACTOR ** steps, stopping at twice `near` from it (or where
    it already is, if nearer); parallel scales `height` instead."""
    factor = ZOOM_FACTOR ** steps
    if camera.projection == "parallel":
        return replace(camera, height=camera.height * factor)
    target = _vec(camera.target)
    offset = _vec(camera.position) - target
    distance = float(np.linalg.norm(offset))
    closest = min(distance, 2 * camera.near)  # zooming in never moves the camera back
    new_distance = max(distance * factor, closest)
    return replace(camera, position=_tuple(target + offset * (new_distance / distance)))


def frame(camera: Camera, center: tuple[float, float, float] | np.ndarray, radius: float,
          aspect: float) -> Camera:
    """Frame a sphere (the F key): the view direction kept, the target at `center`, the
    sphere fitting both the height and the width of the view with MARGIN around it.
    `near` and `far` change only where they would clip the sphere."""
    center = _vec(center)
    _, _, forward = _axes(camera)
    distance = float(np.linalg.norm(_vec(camera.target) - _vec(camera.position)))
    framed = camera  # a point (radius 0) is centred at the same distance and size
    if radius > 0 and camera.projection == "parallel":
        framed = replace(camera, height=2 * MARGIN * radius / min(1.0, aspect))
        # Any distance shows the same picture: keep the camera's, unless inside the sphere.
        distance = max(distance, MARGIN * radius + camera.near)
    elif radius > 0:
        # A centred sphere's silhouette is a circle, seen under the tangent-cone angle
        # asin(radius / distance): make its tangent 1 / MARGIN of the narrower half-view.
        half = math.tan(math.radians(camera.fov) / 2) * min(1.0, aspect)
        distance = radius / math.sin(math.atan(half / MARGIN))
    position = center - forward * distance
    near, far = _planes(camera.near, camera.far, distance - radius, distance + radius)
    return replace(framed, position=_tuple(position), target=_tuple(center), near=near,
                   far=far)


def _planes(near: float, far: float, front: float, back: float) -> tuple[float, float]:
    """near and far, moved only where they would clip depths front .. back (front > 0);
    the other plane follows where the move would leave more than MAX_DEPTH_RATIO."""
    if near > front:
        near = front / MARGIN
        if far > near * MAX_DEPTH_RATIO:
            far = max(near * MAX_DEPTH_RATIO, back * MARGIN)
    if far < back:
        far = back * MARGIN
        if near < far / MAX_DEPTH_RATIO:
            near = min(far / MAX_DEPTH_RATIO, front / MARGIN)
    return near, far


def world_bounds(actor: RenderActor) -> tuple[np.ndarray, float]:
    """The actor's bounding sphere in world space, as the renderer's culling computes it."""
    model = model_matrices(_vec([actor.position]), _vec([actor.rotation]),
                           _vec([actor.scale]))[0]
    center = model[:3, :3] @ actor.mesh.center + model[:3, 3]
    return center, actor.mesh.radius * float(np.abs(_vec(actor.scale)).max())
