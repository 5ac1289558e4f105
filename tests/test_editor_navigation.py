"""The editor's camera navigation and click picking, checked through the renderer's own
transforms (frame_data) and, for picking, against what the GPU draws."""

from __future__ import annotations

import math
import time
from dataclasses import replace

import numpy as np
import pytest

from wgshlb.diagnostics import SourceFile
from wgshlb.editor.navigation import frame, orbit, pan, world_bounds, zoom
from wgshlb.editor.picking import pick
from wgshlb.language.library import parse_source
from wgshlb.language.model import Shader
from wgshlb.material import Material
from wgshlb.render.frame_data import look_at, model_matrices, projection_matrix
from wgshlb.render.renderer import Renderer
from wgshlb.scene.build import RenderActor
from wgshlb.scene.meshes import builtin_mesh
from wgshlb.scene.model import Camera, Scene

W, H = 160, 120
CAMERAS = [
    Camera(),
    Camera(fov=70.0, position=(3.0, 2.0, -4.0), target=(0.5, -1.0, 1.0)),
    Camera(position=(1.0, -6.0, 2.0), target=(0.0, 0.0, 0.5), up=(0.0, 0.0, 1.0)),  # Z up
    Camera(projection="parallel", height=3.0, position=(2.0, 3.0, 4.0)),
    Camera(projection="parallel", height=0.5, position=(0.0, 5.0, 0.1),
           target=(0.0, 0.0, 0.0), up=(0.0, 0.0, 2.0)),  # not unit
]
FLAT = ("Shader Flat { Property { color Base {1,0,0,1} } "
        "Method { color MainShader() { return material.Base; } } }")


def vec(value: tuple[float, ...] | np.ndarray) -> np.ndarray:
    return np.asarray(value, dtype=np.float64)


def distance(camera: Camera) -> float:
    return float(np.linalg.norm(vec(camera.position) - vec(camera.target)))


def project(camera: Camera, points: np.ndarray, width: int = W,
            height: int = H) -> tuple[np.ndarray, np.ndarray]:
    """Pixel coordinates (origin top-left, y down) and NDC (x, y, depth) of world points,
    through the renderer's matrices."""
    view = look_at(vec(camera.position), vec(camera.target), vec(camera.up))
    clip = projection_matrix(camera, width / height) @ view
    points = np.atleast_2d(points)
    homogeneous = np.c_[points, np.ones(len(points))] @ clip.T
    ndc = homogeneous[:, :3] / homogeneous[:, 3:]
    pixels = np.c_[(ndc[:, 0] + 1) / 2 * width, (1 - ndc[:, 1]) / 2 * height]
    return pixels, ndc


def camera_right(camera: Camera) -> np.ndarray:
    return look_at(vec(camera.position), vec(camera.target), vec(camera.up))[0, :3]


# --------------------------------------------------------------------------- orbit


@pytest.mark.parametrize("camera", CAMERAS)
def test_orbit_keeps_the_distance_and_the_target_at_the_center(camera: Camera) -> None:
    before = replace(camera)
    for dx, dy in [(15.0, 0.0), (0.0, -40.0), (-120.0, 70.0), (3.5, 300.0)]:
        moved = orbit(camera, dx, dy)
        assert moved.target == camera.target
        assert distance(moved) == pytest.approx(distance(camera), rel=1e-12)
        pixels, _ = project(moved, vec(moved.target))
        np.testing.assert_allclose(pixels[0], [W / 2, H / 2], atol=1e-9)
    assert camera == before  # a new Camera each time


@pytest.mark.parametrize("camera", CAMERAS)
def test_a_thousand_random_orbits_never_flip(camera: Camera) -> None:
    rng = np.random.default_rng(7)
    up = vec(camera.up) / np.linalg.norm(camera.up)
    for dx, dy in rng.normal(0.0, 150.0, (1000, 2)):
        camera = orbit(camera, float(dx), float(dy))
        offset = vec(camera.position) - vec(camera.target)
        angle = math.degrees(math.acos(offset @ up / np.linalg.norm(offset)))
        assert 1 - 1e-9 <= angle <= 179 + 1e-9


def test_dragging_right_moves_the_camera_left_and_down_raises_it() -> None:
    for camera in CAMERAS:
        right = camera_right(camera)
        up = vec(camera.up) / np.linalg.norm(camera.up)
        step = vec(orbit(camera, 10.0, 0.0).position) - vec(camera.position)
        assert step @ right < 0
        assert abs(step @ up) < 1e-9  # a yaw about up: the height is kept
        rise = vec(orbit(camera, 0.0, 10.0).position) - vec(camera.position)
        assert rise @ up > 0
        assert orbit(camera, 0.0, 0.0).position == pytest.approx(camera.position, abs=1e-12)


def test_orbit_turns_by_the_degrees_per_pixel() -> None:
    camera = Camera(position=(0.0, 0.0, 5.0))
    moved = orbit(camera, 90.0, 0.0, degrees_per_pixel=1.0)  # a quarter turn, to the left
    np.testing.assert_allclose(moved.position, (-5.0, 0.0, 0.0), atol=1e-12)
    assert orbit(camera, 0.0, 1000.0).position[1] == pytest.approx(5 * math.sin(
        math.radians(89.0)), rel=1e-12)


# --------------------------------------------------------------------------- pan


@pytest.mark.parametrize("camera", CAMERAS)
@pytest.mark.parametrize("drag", [(12.0, 0.0), (0.0, -7.5), (-33.25, 41.0), (0.3, 0.2)])
def test_pan_moves_the_target_exactly_with_the_mouse(camera: Camera,
                                                      drag: tuple[float, float]) -> None:
    dx, dy = drag
    moved = pan(camera, dx, dy, H)
    pixels, _ = project(moved, vec(camera.target))
    np.testing.assert_allclose(pixels[0], [W / 2 + dx, H / 2 + dy], atol=1e-6)
    # A translation: the view direction and the distance stay.
    np.testing.assert_allclose(vec(moved.target) - vec(moved.position),
                               vec(camera.target) - vec(camera.position), atol=1e-12)


# --------------------------------------------------------------------------- zoom


@pytest.mark.parametrize("steps", [1.0, 3.0, -2.0, 0.5])
def test_zoom_dollies_by_the_factor_per_step(steps: float) -> None:
    camera = CAMERAS[1]
    moved = zoom(camera, steps)
    assert distance(moved) == pytest.approx(distance(camera) * 0.85**steps, rel=1e-12)
    assert moved.target == camera.target
    direction = vec(moved.position) - vec(moved.target)
    np.testing.assert_allclose(direction / np.linalg.norm(direction),
                               (vec(camera.position) - vec(camera.target)) / distance(camera),
                               atol=1e-12)


def test_zooming_in_never_reaches_the_target() -> None:
    camera = CAMERAS[1]
    offset = vec(camera.position) - vec(camera.target)
    for _ in range(500):
        camera = zoom(camera, 1.0)
        now = vec(camera.position) - vec(camera.target)
        assert now @ offset > 0  # still on the same side
        assert distance(camera) >= 2 * camera.near * (1 - 1e-12)
    assert distance(zoom(camera, 1000.0)) >= 2 * camera.near * (1 - 1e-12)
    close = replace(camera, position=(0.5, -1.0, 1.05))  # nearer than 2 * near already
    assert distance(zoom(close, 1.0)) == pytest.approx(distance(close), rel=1e-12)


def test_parallel_zoom_scales_the_height() -> None:
    camera = CAMERAS[3]
    moved = zoom(camera, 2.0)
    assert moved.height == pytest.approx(camera.height * 0.85**2, rel=1e-12)
    assert moved.position == camera.position and moved.target == camera.target


# --------------------------------------------------------------------------- frame


def sphere_points(center: np.ndarray, radius: float, count: int = 4000) -> np.ndarray:
    """Points spread evenly on a sphere (a Fibonacci lattice)."""
    i = np.arange(count) + 0.5
    z = 1 - 2 * i / count
    angle = math.pi * (1 + 5**0.5) * i
    ring = np.sqrt(1 - z**2)
    return center + radius * np.c_[ring * np.cos(angle), ring * np.sin(angle), z]


@pytest.mark.parametrize("camera", CAMERAS)
@pytest.mark.parametrize("aspect", [1.5, 1.0, 0.6])
@pytest.mark.parametrize("sphere", [((1.0, -2.0, 0.5), 0.8), ((0.0, 0.0, 0.0), 0.01),
                                    ((10.0, 5.0, -30.0), 80.0)])
def test_frame_fits_the_sphere_with_a_margin(camera: Camera, aspect: float,
                                             sphere: tuple[tuple[float, ...], float]) -> None:
    center, radius = vec(sphere[0]), sphere[1]
    framed = frame(camera, center, radius, aspect)
    assert framed.target == pytest.approx(tuple(center))
    old_forward = vec(camera.target) - vec(camera.position)
    new_forward = vec(framed.target) - vec(framed.position)
    np.testing.assert_allclose(new_forward / np.linalg.norm(new_forward),
                               old_forward / np.linalg.norm(old_forward), atol=1e-12)
    _, ndc = project(framed, sphere_points(center, radius), round(aspect * 100), 100)
    extent = np.abs(ndc[:, :2]).max()
    assert extent <= 1 / 1.1 + 1e-9  # the 10% margin
    assert extent >= 0.85  # and it fills the view, not tiny in it
    assert ((ndc[:, 2] > 0) & (ndc[:, 2] < 1)).all()  # between far (0) and near (1)
    if camera.projection == "parallel":
        assert framed.height == pytest.approx(2.2 * radius / min(1.0, aspect))
    assert framed.far / framed.near <= max(camera.far / camera.near, 1e5)


def test_frame_keeps_near_and_far_that_do_not_clip() -> None:
    camera = CAMERAS[0]
    framed = frame(camera, (1.0, 2.0, 3.0), 1.0, 1.0)
    assert (framed.near, framed.far) == (camera.near, camera.far)
    tiny = frame(camera, (0.0, 0.0, 0.0), 0.001, 1.0)
    assert tiny.near < camera.near and tiny.far == camera.far
    huge = frame(camera, (0.0, 0.0, 0.0), 500.0, 1.0)
    assert huge.far > camera.far and huge.near == camera.near


def test_world_bounds_hold_every_transformed_vertex() -> None:
    mesh = builtin_mesh("cylinder", 12)
    actor = RenderActor("a", mesh, "cylinder:12", Material(flat_shader()),
                        position=(1.0, -2.0, 3.0), rotation=(30.0, -45.0, 110.0),
                        scale=(0.5, -2.0, 1.5))
    center, radius = world_bounds(actor)
    model = model_matrices(vec([actor.position]), vec([actor.rotation]), vec([actor.scale]))[0]
    world = mesh.positions.astype(np.float64) @ model[:3, :3].T + model[:3, 3]
    assert radius == pytest.approx(mesh.radius * 2.0)
    assert np.linalg.norm(world - center, axis=1).max() <= radius * (1 + 1e-9)
    np.testing.assert_allclose(center, model[:3, :3] @ mesh.center + model[:3, 3])


# --------------------------------------------------------------------------- picking


def flat_shader() -> Shader:
    shaders, diagnostics = parse_source(SourceFile("Flat.shlb", FLAT))
    assert not diagnostics, [d.format() for d in diagnostics]
    return shaders[0]


def id_color(index: int) -> list[float]:
    """A colour that names actor `index` < 1024 (none is black, the background)."""
    return [(index % 32 + 1) / 33, (index // 32 + 1) / 33, 0.5, 1.0]


def actor(index: int, shader: Shader, kind: str, position: tuple[float, float, float],
          scale: tuple[float, float, float] = (1.0, 1.0, 1.0),
          rotation: tuple[float, float, float] = (0.0, 0.0, 0.0), tessellation: int | None = None,
          visible: bool = True) -> RenderActor:
    material = Material(shader)
    material["Base"] = id_color(index)
    return RenderActor(f"actor{index}", builtin_mesh(kind, tessellation),
                       f"{kind}:{tessellation}", material, position, rotation, scale, visible)


def showcase() -> list[RenderActor]:
    """Actors overlapping at different depths, each case a way picking could go wrong."""
    shader = flat_shader()
    specs = [
        ("sphere", (-1.5, 0.8, 0.0), (1.0, 1.0, 1.0), (0.0, 0.0, 0.0), 2, True),  # upper left
        ("box", (1.2, -0.5, 0.0), (0.6, 0.9, 0.5), (20.0, 30.0, 10.0), None, True),
        ("sphere", (2.0, -0.2, -2.0), (1.2, 1.2, 1.2), (0.0, 0.0, 0.0), 1, True),  # behind 1
        ("sphere", (-0.7, 0.3, 1.5), (0.5, 0.5, 0.5), (0.0, 0.0, 0.0), 3, True),  # before 0
        ("sphere", (0.0, 0.0, 2.0), (0.8, 0.8, 0.8), (0.0, 0.0, 0.0), 2, False),  # hidden
        ("sphere", (0.0, -0.2, -1.0), (0.9, 0.6, 0.9), (0.0, 0.0, 40.0), 2, True),  # behind 4
        # Wholly in front of the near plane: not drawn (in perspective it would cover most).
        ("sphere", (0.1, -0.1, 6.0), (0.2, 0.2, 0.2), (0.0, 0.0, 0.0), 2, True),
        # Its centre beyond the far plane: a cap drawn, its rim not.
        ("sphere", (1.0, -4.0, -16.5), (4.0, 4.0, 4.0), (0.0, 0.0, 0.0), 2, True),
        ("box", (-1.8, -1.3, 0.5), (0.8, 0.0, 0.8), (60.0, 20.0, 0.0), None, True),  # flat
        ("cylinder", (0.2, 1.4, 0.5), (-0.4, 0.3, 0.4), (30.0, 0.0, 45.0), 24, True),  # mirror
        ("torus", (2.6, 1.2, -1.0), (0.7, 0.7, 0.7), (70.0, 10.0, 0.0), 24, True),
    ]
    return [actor(i, shader, kind, position, scale, rotation, tessellation, visible)
            for i, (kind, position, scale, rotation, tessellation, visible) in enumerate(specs)]


def image_ids(image: np.ndarray, count: int) -> np.ndarray:
    """(H, W) actor index of each pixel from its colour, -1 for the background."""
    palette = np.array([[0.0, 0.0, 0.0]] + [id_color(i)[:3] for i in range(count)])
    difference = np.abs(image[:, :, None, :3] - palette[None, None]).max(axis=3)
    assert (difference.min(axis=2) < 1e-6).all(), "a pixel of no actor's colour"
    return difference.argmin(axis=2) - 1


def compare(camera: Camera, actors: list[RenderActor], ids: np.ndarray,
            pixels: list[tuple[int, int]]) -> tuple[int, int]:
    """pick at each pixel center against the drawn ids; returns (agreeing, compared) and
    fails on any disagreement where the 3x3 neighbourhood is all one actor."""
    height, width = ids.shape
    padded = np.pad(ids, 1, mode="edge")
    agree = 0
    for row, column in pixels:
        hit = pick(camera, actors, column + 0.5, row + 0.5, width, height)
        picked = -1 if hit is None else hit
        if picked == ids[row, column]:
            agree += 1
            continue
        block = padded[row:row + 3, column:column + 3]
        assert (block != block[0, 0]).any(), (
            f"pixel (x={column}, y={row}) is actor {ids[row, column]} inside, picked {hit}")
    return agree, len(pixels)


PERSPECTIVE = Camera(position=(0.0, 0.0, 6.5), near=1.0, far=20.0)
PARALLEL = Camera(projection="parallel", height=6.0, position=(0.5, 3.0, 8.0), near=3.5,
                  far=22.0)


@pytest.mark.parametrize("camera", [PERSPECTIVE, PARALLEL], ids=["perspective", "parallel"])
def test_pick_agrees_with_the_gpu_at_every_pixel(renderer: Renderer, camera: Camera) -> None:
    actors = showcase()
    image = renderer.render(Scene(camera=camera), actors, W, H).image
    ids = image_ids(image, len(actors))
    # Row 0 is the top: the upper-left sphere's centre is drawn where frame_data puts it.
    pixels, _ = project(camera, world_bounds(actors[0])[0])
    x, y = pixels[0]
    assert y < H / 2 and ids[int(y), int(x)] == 0
    drawn = set(np.unique(ids).tolist())
    assert {4, 6}.isdisjoint(drawn) and {-1, 0, 1, 2, 3, 5, 7, 8, 9, 10}.issubset(drawn)
    agree, total = compare(camera, actors, ids, [(r, c) for r in range(H) for c in range(W)])
    print(f"\n{camera.projection}: pick agrees with the GPU at {agree} of {total} pixels")
    assert agree >= 0.95 * total


def crowd(shader: Shader) -> tuple[Camera, list[RenderActor]]:
    """1,000 spheres of 80 triangles on a 10 x 10 x 10 grid, all in view."""
    grid = np.stack(np.meshgrid(*[np.arange(10)] * 3, indexing="ij"), -1).reshape(-1, 3)
    actors = [actor(i, shader, "sphere", tuple((p - 4.5) * 0.8), (0.3, 0.3, 0.3),
                    tessellation=1) for i, p in enumerate(grid.astype(float))]
    camera = Camera(position=(6.0, 5.0, 14.0), near=0.5, far=50.0)
    return camera, actors


def test_pick_agrees_with_the_gpu_in_a_crowd(renderer: Renderer) -> None:
    camera, actors = crowd(flat_shader())
    ids = image_ids(renderer.render(Scene(camera=camera), actors, W, H).image, len(actors))
    pixels = [(r, c) for r in range(0, H, 3) for c in range(0, W, 3)]
    agree, total = compare(camera, actors, ids, pixels)
    print(f"\ncrowd: pick agrees with the GPU at {agree} of {total} pixels")
    assert agree >= 0.9 * total  # many small spheres: many silhouette pixels


def test_pick_time_for_a_thousand_actors() -> None:
    camera, actors = crowd(flat_shader())
    rng = np.random.default_rng(3)
    points = rng.uniform((0, 0), (W, H), (300, 2))
    start = time.perf_counter()
    pick(camera, actors, W / 2, H / 2, W, H)
    first = time.perf_counter() - start
    times, hits = [], 0
    for x, y in points:
        start = time.perf_counter()
        hits += pick(camera, actors, float(x), float(y), W, H) is not None
        times.append(time.perf_counter() - start)
    ms = np.array(times) * 1e3
    print(f"\npick among 1,000 actors of 80 triangles: first {first * 1e3:.2f} ms, then "
          f"median {np.median(ms):.2f} ms, mean {ms.mean():.2f} ms, max {ms.max():.2f} ms "
          f"({hits} of {len(points)} clicks hit)")
    assert hits > 0


def test_pick_without_actors_or_with_all_hidden_is_none() -> None:
    assert pick(PERSPECTIVE, [], 10.0, 10.0, W, H) is None
    hidden = [replace(a, visible=False) for a in showcase()]
    assert pick(PERSPECTIVE, hidden, W / 2, H / 2, W, H) is None


def test_pick_ignores_triangles_before_the_near_plane() -> None:
    """A box cut open by the near plane shows what is inside it, and its far side."""
    shader = flat_shader()
    camera = Camera(position=(0.0, 0.0, 0.0), target=(0.0, 0.0, -1.0), near=1.0)
    actors = [actor(0, shader, "box", (0.0, 0.0, -1.2), (0.5, 0.5, 0.5)),  # front at 0.7
              actor(1, shader, "sphere", (0.0, 0.0, -1.2), (0.2, 0.2, 0.2))]
    assert pick(camera, actors, W / 2, H / 2, W, H) == 1
    assert pick(camera, actors, W / 2 + 30, H / 2, W, H) == 0  # the box's back face
    assert pick(replace(camera, near=0.5), actors, W / 2, H / 2, W, H) == 0
